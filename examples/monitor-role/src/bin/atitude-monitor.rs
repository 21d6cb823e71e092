//! atitude-monitor: the example role of `examples/monitor-role`. Reads every
//! estimate in order; at the end logs how many were beyond 1° of pointing.

use atitude_example_monitor::{MONITOR, Tally};
use atitude_msgs::Estimate;
use atitude_runtime::role;

/// The pointing limit, deg.
const LIMIT_DEG: f64 = 1.0;

fn main() -> std::process::ExitCode {
    role::main(&MONITOR, |ctx| {
        let mut tally = Tally::default();
        role::relay_role::<Estimate, ()>(ctx, |m, _| tally.add(m.angles_rad, LIMIT_DEG))?;
        tracing::info!(
            estimates = tally.estimates,
            beyond = tally.beyond,
            max_angle_deg = tally.max_angle_deg,
            limit_deg = LIMIT_DEG,
            "monitor summary"
        );
        Ok(())
    })
}
