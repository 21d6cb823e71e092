//! atitude-sun: the Sun sensor reduced to a yaw observation, invalid in
//! eclipse, at its own rate (empty step markers in between).

use atitude_msgs::Role;
use atitude_runtime::role;

fn main() -> std::process::ExitCode {
    role::main(Role::Sun.spec(), |ctx| {
        let mut sensor = atitude_sim::harness::sun(&ctx.sc.params(), ctx.sc.seed);
        role::sensor_role(ctx, |t| sensor.sample(t))
    })
}
