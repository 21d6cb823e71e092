//! atitude-estimator: the 6-state kinematic Kalman filter. Handles step k
//! when it has the gyro, horizon and Sun messages of step k; publishes the
//! estimate of step k.

use atitude::app::{CommonArgs, Ctx, Fail, main_with};
use atitude_model::estimator::EstimatorModel;
use atitude_model::types::{GyroSample, HorizonSample, SunSample};
use atitude_msgs::{Estimate, FLAG_LAST, Gyro, Horizon, Sun};
use atitude_runtime::convert::{Wire, header};
use atitude_runtime::cycle::{Flow, RunError, cycle};
use atitude_runtime::port::Input;
use clap::Parser;

/// The estimator: propagates on the gyro, updates on horizon and Sun
/// observations (roll, pitch, yaw), estimates the gyro drifts. Runs in
/// lockstep or realtime (the scenario's clock) in the domain given by
/// --domain or $ATITUDE_DOMAIN.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    main_with("estimator", || {
        run(atitude::app::setup("estimator", &args.common)?)
    })
}

fn run(ctx: Ctx) -> Result<(), Fail> {
    let mut est = EstimatorModel::new(&ctx.sc.params());
    let mut gyro_in = ctx.stream::<Gyro>()?;
    let mut hor_in = ctx.stream::<Horizon>()?;
    let mut sun_in = ctx.stream::<Sun>()?;
    let mut out = ctx.output::<Estimate>()?;
    let (lg, lh, ls) = (
        ctx.listener::<Gyro>()?,
        ctx.listener::<Horizon>()?,
        ctx.listener::<Sun>()?,
    );
    let ls_all = [&lg, &lh, &ls];
    ctx.announce_until("atitude/gyro", &ls_all, || {
        let n = gyro_in.drain().map_err(|e| ctx.port(e))?
            + hor_in.drain().map_err(|e| ctx.port(e))?
            + sun_in.drain().map_err(|e| ctx.port(e))?;
        Ok(n > 0)
    })?;
    let realtime = ctx.realtime();
    let mut k = 0u64;
    let mut late = 0u64;
    cycle(&ctx.cfg, &ls_all, || {
        let mut progressed = gyro_in.drain().map_err(|e| ctx.port(e))? > 0;
        progressed |= hor_in.drain().map_err(|e| ctx.port(e))? > 0;
        progressed |= sun_in.drain().map_err(|e| ctx.port(e))? > 0;
        loop {
            let missing = if realtime {
                // realtime: the gyro drives; observations of steps whose gyro
                // sample never came are dropped, and once the gyro has moved
                // a step on, a horizon or Sun message that has not come (its
                // process is late or down) is no observation
                if let Some(g) = gyro_in.front() {
                    k = g.header.step;
                    late += drop_before(&mut hor_in, k) + drop_before(&mut sun_in, k);
                }
                if gyro_in.front().is_none() {
                    Some("atitude/gyro")
                } else if gyro_in.queued() >= 2 {
                    None
                } else {
                    first_missing(&hor_in, &sun_in)
                }
            } else if gyro_in.front().is_none() {
                Some("atitude/gyro")
            } else {
                first_missing(&hor_in, &sun_in)
            };
            if let Some(topic) = missing {
                out.flush().map_err(|e| ctx.port(e))?;
                return Ok(Flow::Wait {
                    topic,
                    step: k,
                    progressed,
                });
            }
            if !realtime {
                // lockstep: every input at the same step, in order
                for (topic, step) in [
                    ("atitude/gyro", gyro_in.next_step()),
                    ("atitude/horizon", hor_in.next_step()),
                    ("atitude/sun", sun_in.next_step()),
                ] {
                    if step != k {
                        return Err(RunError::Component {
                            role: "estimator".into(),
                            reason: format!("topic `{topic}`: expected step {k}, got step {step}"),
                        });
                    }
                }
            }
            let g = gyro_in.pop().expect("front checked");
            let h = hor_in.take_step(k).flatten();
            let s = sun_in.take_step(k).flatten();
            let e = est.step(
                &GyroSample::from_msg(&g),
                h.map(|m| HorizonSample::from_msg(&m)).as_ref(),
                s.map(|m| SunSample::from_msg(&m)).as_ref(),
            );
            log_rejections(k, e.status);
            let last = g.header.flags & FLAG_LAST != 0;
            out.publish(e.to_msg(header(
                k,
                g.header.t_sim_ns,
                g.header.t_origin_mono_ns,
                g.header.flags & FLAG_LAST,
            )))
            .map_err(|e| ctx.port(e))?;
            progressed = true;
            k += 1;
            if last {
                out.flush().map_err(|e| ctx.port(e))?;
                return Ok(Flow::Done);
            }
        }
    })?;
    if late > 0 {
        tracing::warn!(
            late,
            "horizon/Sun messages dropped: they came after the gyro sample of a later step"
        );
    }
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
        "inputs rejected: {}",
        r.total()
    );
    Ok(())
}

/// The first of the horizon and Sun inputs with nothing queued.
fn first_missing(
    h: &Input<atitude::app::Ipc, Horizon>,
    s: &Input<atitude::app::Ipc, Sun>,
) -> Option<&'static str> {
    if h.front().is_none() {
        Some("atitude/horizon")
    } else if s.front().is_none() {
        Some("atitude/sun")
    } else {
        None
    }
}

/// Drop the queued messages of steps before `k`; how many.
fn drop_before<T: atitude_msgs::Message>(inp: &mut Input<atitude::app::Ipc, T>, k: u64) -> u64 {
    let mut n = 0;
    while inp.front().is_some_and(|m| m.header().step < k) {
        inp.pop();
        n += 1;
    }
    n
}

/// One log line per rejected input: topic, step and reason (the status
/// bits of the estimate say which input; `EstimatorModel::rejected` says why).
fn log_rejections(k: u64, st: u32) {
    use atitude_model::types::status;
    for (bit, topic, what) in [
        (
            status::GYRO_REJECTED,
            "atitude/gyro",
            "not a finite rate within ±1 rad/s: propagated with the last good sample",
        ),
        (
            status::HORIZON_REJECTED,
            "atitude/horizon",
            "not finite, out of range, or outside the NIS gate",
        ),
        (
            status::SUN_REJECTED,
            "atitude/sun",
            "not finite, out of range, or outside the NIS gate",
        ),
    ] {
        if st & bit != 0 {
            tracing::warn!(topic, step = k, "input rejected: {what}");
        }
    }
}
