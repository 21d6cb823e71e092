//! atitude-gyro: the three-axis gyro block. For every truth sample publishes
//! the measured rate (topic `gyro`) and the true drift (topic `gyro_truth`,
//! for the recorder).

use atitude_model::types::Truth as TruthV;
use atitude_msgs::{Gyro, GyroTruth, Role, Truth};
use atitude_runtime::convert::Wire;
use atitude_runtime::port::Output;
use atitude_runtime::role::relay::answer;
use atitude_runtime::role::{self, Ipc, Steps};

type Outputs = (Output<Ipc, Gyro>, Output<Ipc, GyroTruth>);

fn main() -> std::process::ExitCode {
    role::main(Role::Gyro.spec(), |ctx| {
        let mut gyro = atitude_sim::harness::gyro(&ctx.sc.params(), ctx.sc.seed);
        // steps not seen (a restart, or realtime losses): the model advances
        // over them on placeholders, so its noise and drift walk stay the seed's
        let mut steps = Steps::new(&ctx);
        role::relay_role::<Truth, Outputs>(ctx, move |m, _| {
            steps.catch_up(m.header.step, |t| {
                gyro.sample(t);
            });
            let (g, gt) = gyro.sample(&TruthV::from_msg(m));
            let h = answer(&m.header);
            (g.to_msg(h), gt.to_msg(h))
        })
    })
}
