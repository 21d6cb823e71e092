//! atitude-plant: the truth dynamics (rigid body, reaction wheels, gravity
//! gradient, disturbances, orbit, Sun). Owns simulated time. In lockstep it
//! publishes the truth of step k and, at control instants, waits for the
//! command of step k (and for the recorder to be within its lag) before
//! integrating to k+1. In realtime it ticks on CLOCK_MONOTONIC and applies
//! the latest command it has (zero-order hold). The drivers are the
//! runtime's clock role (`atitude_runtime::role::clock`).

use atitude_msgs::Role;
use atitude_runtime::role;

fn main() -> std::process::ExitCode {
    role::main(Role::Plant.spec(), |ctx| {
        let plant = atitude_sim::harness::plant(&ctx.sc.params(), ctx.sc.seed);
        role::clock::run(&ctx, plant).map(|_| ())
    })
}
