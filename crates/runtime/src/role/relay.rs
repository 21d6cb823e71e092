//! Roles that answer one stream input: every message of the input, in
//! order, becomes what the role publishes for that step (the sensors, the
//! controller).

use atitude_model::types::{Estimate as EstimateV, TorqueCmd, Truth as TruthV};
use atitude_msgs::{Command, Consumed, Estimate, FLAG_EMPTY, FLAG_LAST, Header, Message, Truth};

use super::rejoin::{Replay, resuming};
use super::{Ctx, Ipc, RoleError, placeholder_truth};
use crate::convert::{Wire, header};
use crate::cycle::{Flow, RunError, cycle};
use crate::port::Output;

/// What a relay publishes for one input message: one output
/// ([`Option`]: nothing at this step), or one message on each of two.
pub trait Outputs: Sized {
    /// What the role makes of one input message.
    type Msgs;
    fn open(ctx: &Ctx) -> Result<Self, RunError>;
    fn publish(&mut self, ctx: &Ctx, m: Self::Msgs) -> Result<(), RunError>;
    fn flush(&mut self, ctx: &Ctx) -> Result<(), RunError>;
    /// Continue after what a dead process published ([`Replay::resume`]);
    /// the step of its last output.
    fn resume(&mut self, r: &Replay) -> Option<u64>;
}

impl<O: Message> Outputs for Output<Ipc, O> {
    type Msgs = Option<O>;
    fn open(ctx: &Ctx) -> Result<Self, RunError> {
        ctx.output()
    }
    fn publish(&mut self, ctx: &Ctx, m: Option<O>) -> Result<(), RunError> {
        m.map_or(Ok(()), |m| {
            Output::publish(self, m).map_err(|e| ctx.port(e))
        })
    }
    fn flush(&mut self, ctx: &Ctx) -> Result<(), RunError> {
        Output::flush(self).map_err(|e| ctx.port(e))
    }
    fn resume(&mut self, r: &Replay) -> Option<u64> {
        r.resume(self)
    }
}

/// A role that publishes nothing (a monitor).
impl Outputs for () {
    type Msgs = ();
    fn open(_: &Ctx) -> Result<Self, RunError> {
        Ok(())
    }
    fn publish(&mut self, _: &Ctx, _: ()) -> Result<(), RunError> {
        Ok(())
    }
    fn flush(&mut self, _: &Ctx) -> Result<(), RunError> {
        Ok(())
    }
    fn resume(&mut self, _: &Replay) -> Option<u64> {
        None
    }
}

impl<A: Message, B: Message> Outputs for (Output<Ipc, A>, Output<Ipc, B>) {
    type Msgs = (A, B);
    fn open(ctx: &Ctx) -> Result<Self, RunError> {
        Ok((ctx.output()?, ctx.output()?))
    }
    fn publish(&mut self, ctx: &Ctx, (a, b): (A, B)) -> Result<(), RunError> {
        self.0.publish(a).map_err(|e| ctx.port(e))?;
        self.1.publish(b).map_err(|e| ctx.port(e))
    }
    fn flush(&mut self, ctx: &Ctx) -> Result<(), RunError> {
        self.0.flush().map_err(|e| ctx.port(e))?;
        self.1.flush().map_err(|e| ctx.port(e))
    }
    fn resume(&mut self, r: &Replay) -> Option<u64> {
        let a = r.resume(&mut self.0);
        let b = r.resume(&mut self.1);
        a.min(b)
    }
}

/// The loop of a role with one stream input: reads every message of `I`
/// in order and publishes what `map` makes of it; announces itself first,
/// flushes once per batch, and ends after the message flagged last (whose
/// answer `map` must flag last too).
pub fn relay_role<I: Message, P: Outputs>(
    ctx: Ctx,
    mut map: impl FnMut(&I, bool) -> P::Msgs,
) -> Result<(), RoleError> {
    try_relay_role::<I, P>(ctx, |m, last| Ok(map(m, last)))
}

/// [`relay_role`] with a `map` that may fail (a component in another
/// language, `atitude-ffi`): its error ends the role.
pub fn try_relay_role<I: Message, P: Outputs>(
    ctx: Ctx,
    mut map: impl FnMut(&I, bool) -> Result<P::Msgs, RunError>,
) -> Result<(), RoleError> {
    let mut inp = ctx.reader::<I>()?;
    let mut out = P::open(&ctx)?;
    let mut read = Read::open(&ctx)?;
    let l = ctx.listener::<I>()?;
    if let Some(r) = ctx.rejoin()? {
        r.feed(&ctx, &mut inp)?;
        resuming(&r, out.resume(&r));
    } else {
        ctx.announce_until(I::TOPIC, &[&l], || {
            Ok(inp.drain().map_err(|e| ctx.port(e))? > 0)
        })?;
    }
    cycle(&ctx.cfg, &[&l], || {
        let mut progressed = inp.drain().map_err(|e| ctx.port(e))? > 0;
        while let Some(m) = inp.pop() {
            let last = m.header().flags & FLAG_LAST != 0;
            out.publish(&ctx, map(&m, last)?)?;
            progressed = true;
            if last {
                out.flush(&ctx)?;
                read.say(&ctx, m.header(), true)?;
                return Ok(Flow::Done);
            }
            read.say(&ctx, m.header(), false)?;
        }
        out.flush(&ctx)?;
        read.flush(&ctx)?;
        Ok(Flow::Wait {
            topic: I::TOPIC,
            step: inp.next_step(),
            progressed,
        })
    })?;
    Ok(())
}

/// How far a role that publishes no stream has read (`consumed`, when its
/// row publishes it): the lockstep clock holds back for it. Said once per
/// control period (the clock's gates are at control instants, so no more
/// is needed), and at the last step.
struct Read {
    out: Option<Output<Ipc, Consumed>>,
    role: [u8; 16],
    ctl: u64,
    said: Option<u64>,
    pending: bool,
}

impl Read {
    fn open(ctx: &Ctx) -> Result<Self, RunError> {
        let out = if ctx.role.publishes_topic(Consumed::TOPIC) {
            Some(ctx.output::<Consumed>()?)
        } else {
            None
        };
        Ok(Self {
            out,
            role: crate::convert::role_field(ctx.role.name),
            ctl: ctx.sc.ctl_steps().max(1),
            said: None,
            pending: false,
        })
    }

    /// The role has read every input up to `h.step`.
    fn say(&mut self, ctx: &Ctx, h: &Header, last: bool) -> Result<(), RunError> {
        let Some(out) = self.out.as_mut() else {
            return Ok(());
        };
        let k = h.step;
        let period = |s: u64| s / self.ctl;
        if !last && self.said.is_some_and(|s| period(s) >= period(k)) {
            return Ok(());
        }
        let mut c = Consumed::zeroed();
        c.header = header(k, h.t_sim_ns, h.t_origin_mono_ns, h.flags & FLAG_LAST);
        c.role = self.role;
        out.publish(c).map_err(|e| ctx.port(e))?;
        self.said = Some(k);
        self.pending = true;
        if last {
            self.flush(ctx)?;
        }
        Ok(())
    }

    fn flush(&mut self, ctx: &Ctx) -> Result<(), RunError> {
        match self.out.as_mut() {
            Some(out) if self.pending => {
                self.pending = false;
                out.flush().map_err(|e| ctx.port(e))
            }
            _ => Ok(()),
        }
    }
}

/// The steps a role has seen. A model that draws noise at every step is
/// advanced over the steps it did not see (it was restarted, or messages
/// were lost in realtime) on placeholders, so that its noise streams stay
/// those of the scenario's seed at every step.
#[derive(Debug, Clone)]
pub struct Steps {
    next: u64,
    n_steps: u64,
    step_ns: u64,
}

impl Steps {
    /// For the run of `ctx`.
    pub fn new(ctx: &Ctx) -> Self {
        Self {
            next: 0,
            n_steps: ctx.n_steps,
            step_ns: ctx.sc.params().base_step_ns(),
        }
    }

    /// Call `advance` with a placeholder truth for every step before `step`
    /// not seen yet (bounded by the run's last step whatever the message
    /// says), and move past `step`.
    pub fn catch_up(&mut self, step: u64, mut advance: impl FnMut(&TruthV)) {
        for j in missed_steps(&mut self.next, step, self.n_steps) {
            advance(&placeholder_truth(j, self.step_ns));
        }
    }
}

/// The steps before `step` not seen since `*next` (a restart, or realtime
/// losses), bounded by the run's last step whatever the message says; moves
/// `*next` past `step`.
pub fn missed_steps(next: &mut u64, step: u64, n_steps: u64) -> std::ops::Range<u64> {
    let missed = *next..step.min(n_steps);
    *next = step.saturating_add(1);
    missed
}

/// An empty step marker of `O` answering header `h`.
pub fn marker<O: Message>(h: &Header, last: bool) -> O {
    let mut e = O::zeroed();
    *e.header_mut() = header(
        h.step,
        h.t_sim_ns,
        h.t_origin_mono_ns,
        FLAG_EMPTY | if last { FLAG_LAST } else { 0 },
    );
    e
}

/// The header of an answer to a message with header `h`: same step, time
/// and chain origin, the last-of-run flag carried over.
pub fn answer(h: &Header) -> Header {
    header(h.step, h.t_sim_ns, h.t_origin_mono_ns, h.flags & FLAG_LAST)
}

/// The loop of a sensor that samples the truth at its own instants: one
/// message per truth step, the sample or an empty step marker; steps it did
/// not see are sampled on placeholders and dropped ([`Steps`]).
pub fn sensor_role<V: Wire>(
    ctx: Ctx,
    mut sample: impl FnMut(&TruthV) -> Option<V>,
) -> Result<(), RoleError> {
    let mut steps = Steps::new(&ctx);
    relay_role::<Truth, Output<Ipc, V::Msg>>(ctx, move |m, last| {
        let h = m.header;
        steps.catch_up(h.step, |t| {
            sample(t);
        });
        Some(match sample(&TruthV::from_msg(m)) {
            Some(s) => s.to_msg(answer(&h)),
            None => marker(&h, last),
        })
    })
}

/// The loop of a controller: reads every estimate in order, publishes what
/// `law` returns (a command at control instants, `None` between them), a
/// `FLAG_EMPTY | FLAG_LAST` marker at the last step if that is not a
/// control instant, and ends after the last estimate. The shipped
/// controller and the PD example (`examples/rust-pd-controller`) both run it.
pub fn controller_role(
    ctx: Ctx,
    mut law: impl FnMut(&EstimateV) -> Option<TorqueCmd>,
) -> Result<(), RoleError> {
    relay_role::<Estimate, Output<Ipc, Command>>(ctx, |m, last| {
        let h = m.header;
        match law(&EstimateV::from_msg(m)) {
            Some(c) => Some(c.to_msg(answer(&h))),
            None if last => Some(marker(&h, true)),
            None => None,
        }
    })
}
