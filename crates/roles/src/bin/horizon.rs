//! atitude-horizon: the horizon sensor: roll and pitch of B relative to O,
//! white noise and optional bias, at its own rate (empty step markers in
//! between).

use atitude_msgs::Role;
use atitude_runtime::role;

fn main() -> std::process::ExitCode {
    role::main(Role::Horizon.spec(), |ctx| {
        let mut sensor = atitude_sim::harness::horizon(&ctx.sc.params(), ctx.sc.seed);
        role::sensor_role(ctx, |t| sensor.sample(t))
    })
}
