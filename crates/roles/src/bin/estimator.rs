//! atitude-estimator: the 6-state kinematic Kalman filter. Handles step k
//! when it has the gyro, horizon and Sun messages of step k (the runtime's
//! join, `atitude_runtime::role::join`); publishes the estimate of step k.

use atitude_model::estimator::{EstimatorModel, IntegrityAlarm};
use atitude_model::types::status;
use atitude_msgs::{Gyro, Horizon, Message, Role, Sun};
use atitude_runtime::role;

/// The log line of each rejected input: its status bit, its topic, why.
const REJECTED: [(u32, atitude_msgs::TopicId, &str); 3] = [
    (
        status::GYRO_REJECTED,
        Gyro::TOPIC,
        "not a finite rate within ±1 rad/s: propagated with the last good sample",
    ),
    (
        status::HORIZON_REJECTED,
        Horizon::TOPIC,
        "not finite, out of range, or outside the NIS gate",
    ),
    (
        status::SUN_REJECTED,
        Sun::TOPIC,
        "not finite, out of range, or outside the NIS gate",
    ),
];

/// `x/y/z` of variances, in the unit whose size is `unit`.
fn triple(v: [f64; 3], unit: f64) -> String {
    v.map(|x| format!("{:.3e}", x / (unit * unit))).join("/")
}

fn main() -> std::process::ExitCode {
    role::main(Role::Estimator.spec(), |ctx| {
        let mut est = EstimatorModel::new(&ctx.sc.params());
        role::estimator_role(ctx, |g, h, s| {
            let e = est.step(g, h, s);
            if e.status & status::INTEGRITY_ALARM != 0 {
                match est.last_alarm {
                    Some((_, IntegrityAlarm::Window(a))) => tracing::warn!(
                        step = e.k,
                        t_s = atitude_model::ns_to_s(e.t_ns),
                        "integrity monitor: over the last {} updates ({:.0} s, {} dof) Σ NIS = {:.1} (bound {:.1}), mean test |Σ ν/√S|/√n = {} (bound {:.2}); covariance inflated: angles by {} deg², drifts by {} (deg/h)²",
                        a.updates,
                        a.window_s,
                        a.dof,
                        a.nis_sum,
                        a.bound,
                        a.mean_z.map(|z| format!("{z:.2}")).join("/"),
                        a.mean_bound,
                        triple(a.angle_var_added_rad2, atitude_model::DEG),
                        triple(a.drift_var_added_rps2, atitude_model::DEG_PER_H),
                    ),
                    Some((_, IntegrityAlarm::Step(a))) => tracing::warn!(
                        step = e.k,
                        t_s = atitude_model::ns_to_s(e.t_ns),
                        "integrity monitor: step test |d|/√C = {:.2} (bound {:.2}): a {} gyro drift step of {:+.3} ± {:.3} deg/h from about t = {:.0} s; {}",
                        a.z.abs(),
                        a.bound,
                        ["x", "y", "z"][a.axis],
                        a.step_rps / atitude_model::DEG_PER_H,
                        a.step_var_rps2.sqrt() / atitude_model::DEG_PER_H,
                        atitude_model::ns_to_s(a.onset_ns),
                        if a.corrected {
                            "state corrected by it"
                        } else {
                            "too large for a drift (estimator.integrity_step_max_deg_h): covariance inflated by it instead"
                        },
                    ),
                    None => {}
                }
            }
            for (bit, topic, what) in REJECTED.iter().filter(|r| e.status & r.0 != 0) {
                tracing::warn!(
                    topic = topic.name(),
                    step = e.k,
                    bit,
                    "input rejected: {what}"
                );
            }
            e
        })?;
        let r = est.rejected;
        tracing::info!(
            gyro_invalid = r.gyro_invalid,
            horizon_invalid = r.horizon_invalid,
            sun_invalid = r.sun_invalid,
            horizon_gated = r.horizon_gated,
            sun_gated = r.sun_gated,
            reacquired = r.reacquired,
            gyro_missing_steps = r.gyro_missing_steps,
            restarted = r.restarted,
            integrity_alarms = r.integrity_alarms,
            "inputs rejected: {}",
            r.total()
        );
        Ok(())
    })
}
