//! A role that answers several inputs of the same step: the estimator,
//! which steps when it has the gyro sample of step k and the horizon and
//! Sun messages (samples or empty markers) of the same step.
//!
//! The input-alignment policy:
//! - lockstep: every input at the same step, in order; anything else is an
//!   error naming the topic and both steps;
//! - realtime: the gyro drives; observations of steps whose gyro sample
//!   never came are dropped, and once the gyro has moved a step on, a
//!   horizon or Sun message that has not come (its process is late or
//!   down) is no observation.

use atitude_model::types::{Estimate as EstimateV, GyroSample, HorizonSample, SunSample};
use atitude_msgs::{Estimate, FLAG_LAST, Gyro, Header, Horizon, Message, Sun, TopicId};

use super::relay::answer;
use super::{Ctx, Ipc, RoleError};
use crate::convert::Wire;
use crate::cycle::{Flow, RunError, cycle};
use crate::port::Input;

/// What the estimator's loop counted.
#[derive(Debug, Clone, Copy, Default)]
pub struct JoinStats {
    /// Horizon and Sun messages dropped because they came after the gyro
    /// sample of a later step (realtime).
    pub late: u64,
}

/// The estimator's loop: `step(gyro, horizon, sun)` for every step, in
/// order, its estimate published for that step.
pub fn estimator_role(
    ctx: Ctx,
    mut step: impl FnMut(&GyroSample, Option<&HorizonSample>, Option<&SunSample>) -> EstimateV,
) -> Result<JoinStats, RoleError> {
    estimator_role_wire(ctx, |g, h, s, answer| {
        Ok(step(
            &GyroSample::from_msg(g),
            h.map(HorizonSample::from_msg).as_ref(),
            s.map(SunSample::from_msg).as_ref(),
        )
        .to_msg(answer))
    })
}

/// [`estimator_role`] on the messages themselves, for a filter in another
/// language (`atitude-ffi`): `step(gyro, horizon, sun, header)` returns the
/// estimate of the gyro's step with `header` (or an error, which ends the
/// role); horizon and Sun are `None` where the step has an empty marker.
pub fn estimator_role_wire(
    ctx: Ctx,
    mut step: impl FnMut(&Gyro, Option<&Horizon>, Option<&Sun>, Header) -> Result<Estimate, RunError>,
) -> Result<JoinStats, RoleError> {
    let mut gyro_in = ctx.reader::<Gyro>()?;
    let mut hor_in = ctx.reader::<Horizon>()?;
    let mut sun_in = ctx.reader::<Sun>()?;
    let mut out = ctx.output::<Estimate>()?;
    let (lg, lh, ls) = (
        ctx.listener::<Gyro>()?,
        ctx.listener::<Horizon>()?,
        ctx.listener::<Sun>()?,
    );
    let all = [&lg, &lh, &ls];
    if let Some(r) = ctx.rejoin()? {
        r.feed(&ctx, &mut gyro_in)?;
        r.feed(&ctx, &mut hor_in)?;
        r.feed(&ctx, &mut sun_in)?;
        super::rejoin::resuming(&r, r.resume(&mut out));
    } else {
        ctx.announce_until(Gyro::TOPIC, &all, || {
            let n = gyro_in.drain().map_err(|e| ctx.port(e))?
                + hor_in.drain().map_err(|e| ctx.port(e))?
                + sun_in.drain().map_err(|e| ctx.port(e))?;
            Ok(n > 0)
        })?;
    }
    let realtime = ctx.realtime();
    let mut k = 0u64;
    let mut stats = JoinStats::default();
    cycle(&ctx.cfg, &all, || {
        let mut progressed = gyro_in.drain().map_err(|e| ctx.port(e))? > 0;
        progressed |= hor_in.drain().map_err(|e| ctx.port(e))? > 0;
        progressed |= sun_in.drain().map_err(|e| ctx.port(e))? > 0;
        loop {
            let missing = if realtime {
                if let Some(g) = gyro_in.front() {
                    k = g.header.step;
                    stats.late += drop_before(&mut hor_in, k) + drop_before(&mut sun_in, k);
                }
                if gyro_in.front().is_none() {
                    Some(Gyro::TOPIC)
                } else if gyro_in.queued() >= 2 {
                    None
                } else {
                    first_missing(&hor_in, &sun_in)
                }
            } else if gyro_in.front().is_none() {
                Some(Gyro::TOPIC)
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
                for (topic, got) in [
                    (Gyro::TOPIC, gyro_in.next_step()),
                    (Horizon::TOPIC, hor_in.next_step()),
                    (Sun::TOPIC, sun_in.next_step()),
                ] {
                    if got != k {
                        return Err(ctx.fail(format!(
                            "topic `{topic}`: expected step {k}, got step {got}"
                        )));
                    }
                }
            }
            let g = gyro_in.pop().expect("front checked");
            let h = hor_in.take_step(k).flatten();
            let s = sun_in.take_step(k).flatten();
            let e = step(&g, h.as_ref(), s.as_ref(), answer(&g.header))?;
            out.publish(e).map_err(|e| ctx.port(e))?;
            progressed = true;
            k += 1;
            if g.header.flags & FLAG_LAST != 0 {
                out.flush().map_err(|e| ctx.port(e))?;
                return Ok(Flow::Done);
            }
        }
    })?;
    if stats.late > 0 {
        tracing::warn!(
            late = stats.late,
            "horizon/Sun messages dropped: they came after the gyro sample of a later step"
        );
    }
    Ok(stats)
}

/// The first of the horizon and Sun inputs with nothing queued.
fn first_missing(h: &Input<Ipc, Horizon>, s: &Input<Ipc, Sun>) -> Option<TopicId> {
    if h.front().is_none() {
        Some(Horizon::TOPIC)
    } else if s.front().is_none() {
        Some(Sun::TOPIC)
    } else {
        None
    }
}

/// Drop the queued messages of steps before `k`; how many.
fn drop_before<T: Message>(inp: &mut Input<Ipc, T>, k: u64) -> u64 {
    let mut n = 0;
    while inp.front().is_some_and(|m| m.header().step < k) {
        inp.pop();
        n += 1;
    }
    n
}
