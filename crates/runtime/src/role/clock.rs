//! The clock role (the plant): owns simulated time. It waits at start-up
//! until every role that announces itself has its ports (the barrier),
//! then drives the loop:
//!
//! - [`lockstep`]: publish the truth of step k; at control instants wait
//!   for the command of step k, and for the recorder and every role that
//!   publishes no stream (a monitor) to be within their lag, then integrate
//!   to k+1;
//! - [`realtime`]: tick k at `t0 + k·δt/pace` on CLOCK_MONOTONIC, publish
//!   the truth, take the latest command (zero-order hold), integrate; never
//!   wait for anyone.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use atitude_model::plant::PlantModel;
use atitude_msgs::graph::LOOP;
use atitude_msgs::{
    Command, Consumed, FLAG_EMPTY, FLAG_LAST, Header, Message, Progress, Ready, Truth,
};
use iceoryx2::prelude::*;

use super::{Ctx, Ipc, ROLES_ENV, RoleError, SINKS_ENV, ready_role, role_text};
use crate::convert::{Wire, header};
use crate::cycle::{Flow, RunError, cycle};
use crate::monotonic_ns;
use crate::port::{Cause, Check, Input, Output};

/// What the clock drives: the truth dynamics, one base step at a time
/// ([`PlantModel`], or a plant written in C, crates/ffi).
pub trait Plant {
    /// The base step the plant is at.
    fn k(&self) -> u64;
    /// The simulated time of that step, ns.
    fn t_ns(&self) -> u64;
    /// The truth of that step, with header `h` (the clock sets the tick and
    /// command fields after).
    fn truth_msg(&self, h: Header) -> Truth;
    /// Integrate one base step holding the body torque `torque_b_nm`.
    fn advance(&mut self, torque_b_nm: &[f64; 3]) -> Result<(), RunError>;
}

impl Plant for PlantModel {
    fn k(&self) -> u64 {
        PlantModel::k(self)
    }
    fn t_ns(&self) -> u64 {
        PlantModel::t_ns(self)
    }
    fn truth_msg(&self, h: Header) -> Truth {
        self.truth().to_msg(h)
    }
    fn advance(&mut self, torque_b_nm: &[f64; 3]) -> Result<(), RunError> {
        self.step(torque_b_nm);
        Ok(())
    }
}

/// Run the clock role with `plant`: the barrier, then the loop of the
/// scenario's clock. Returns the plant at the end of the run.
pub fn run<P: Plant>(ctx: &Ctx, plant: P) -> Result<P, RoleError> {
    let mut truth_out = ctx.output::<Truth>()?;
    let mut ready_in = ctx.input::<Ready>(Check::Any)?;
    let l_ready = ctx.listener::<Ready>()?;
    // the command ports of lockstep; in realtime a thread of its own owns them
    let mut ports = if ctx.realtime() {
        Drive::Realtime(CommandThread::start(ctx)?)
    } else {
        Drive::Lockstep(Box::new(LockstepPorts {
            cmd: ctx.reader::<Command>()?,
            progress: ctx.input::<Progress>(Check::Any)?,
            l_cmd: ctx.listener::<Command>()?,
            l_prog: ctx.listener::<Progress>()?,
            consumed: ctx.input::<Consumed>(Check::Any)?,
            l_consumed: ctx.listener::<Consumed>()?,
        }))
    };
    match (ctx.rejoin()?, &mut ports) {
        (Some(r), Drive::Lockstep(p)) => {
            // restarted: the other roles are running, waiting for this one
            r.feed(ctx, &mut p.cmd)?;
            super::rejoin::resuming(&r, r.resume(&mut truth_out));
        }
        _ => {
            barrier(ctx, &mut ready_in, &l_ready)?;
            tracing::info!("all roles ready, starting at step 0");
        }
    }
    let t0 = std::time::Instant::now();
    let plant = match ports {
        Drive::Lockstep(p) => lockstep(ctx, plant, truth_out, *p)?,
        Drive::Realtime(cmds) => realtime(ctx, plant, truth_out, cmds)?,
    };
    let wall = t0.elapsed().as_secs_f64();
    tracing::info!(
        steps = ctx.n_steps + 1,
        wall_s = wall,
        sim_s_per_wall_s = atitude_model::ns_to_s(Plant::t_ns(&plant)) / wall,
        "loop finished"
    );
    Ok(plant)
}

enum Drive {
    Lockstep(Box<LockstepPorts>),
    Realtime(CommandThread),
}

/// The roles the clock waits for at start-up: those the launcher names in
/// [`ROLES_ENV`] (the announcing roles of the graph it runs, on every
/// host), else those of the shipped loop.
pub fn awaited() -> BTreeSet<String> {
    match std::env::var(ROLES_ENV) {
        Ok(list) if !list.is_empty() => list.split(',').map(str::to_string).collect(),
        _ => LOOP.awaited().map(|r| r.name.to_string()).collect(),
    }
}

/// The roles that publish no stream, whose `consumed` the lockstep clock
/// waits for: those the launcher names in [`SINKS_ENV`], else those of the
/// shipped loop (none).
pub fn sinks() -> BTreeSet<String> {
    match std::env::var(SINKS_ENV) {
        Ok(list) => list
            .split(',')
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect(),
        Err(_) => LOOP.sinks().map(|r| r.name.to_string()).collect(),
    }
}

/// The start-up barrier: wait until every role the clock waits for
/// ([`awaited`]) has announced itself. A timeout names the missing roles
/// and, for roles of another host, the host.
fn barrier(
    ctx: &Ctx,
    ready_in: &mut Input<Ipc, Ready>,
    l_ready: &iceoryx2::port::listener::Listener<Ipc>,
) -> Result<(), RoleError> {
    let graph = &LOOP;
    let expected = awaited();
    let mut seen = BTreeSet::new();
    cycle(&ctx.startup, &[l_ready], || {
        ready_in.drain().map_err(|e| ctx.port(e))?;
        let mut n = 0;
        while let Some(r) = ready_in.pop() {
            // progress = a role not seen before (they repeat their announcement)
            n += seen.insert(ready_role(&r)) as usize;
        }
        if expected.iter().all(|r| seen.contains(r)) {
            return Ok(Flow::Done);
        }
        Ok(Flow::Wait {
            topic: Ready::TOPIC,
            step: 0,
            progressed: n > 0,
        })
    })
    .map_err(|e| match e {
        RunError::Timeout { .. } => {
            let missing: Vec<&str> = expected
                .iter()
                .filter(|r| !seen.contains(*r))
                .map(String::as_str)
                .collect();
            // roles of another host come through the bridge: say which host
            let here = ctx.sc.primary_host(graph);
            let mut remote: Vec<&str> = missing
                .iter()
                .filter_map(|r| ctx.sc.host_of(r))
                .filter(|h| Some(*h) != here)
                .collect();
            remote.sort_unstable();
            remote.dedup();
            let hint = if remote.is_empty() {
                String::new()
            } else {
                format!(
                    " (they run on host {}: is `atitude run SCENARIO --host {}` running there, and can the two bridges reach each other?)",
                    remote.join(", "),
                    remote[0]
                )
            };
            RoleError::Setup {
                role: ctx.role.name,
                what: format!(
                    "roles {} did not come up within {} s{hint}",
                    missing.join(", "),
                    ctx.sc.runtime.startup_timeout_s
                ),
                source: None,
            }
        }
        e => RoleError::Run(e),
    })
}

struct LockstepPorts {
    cmd: Input<Ipc, Command>,
    progress: Input<Ipc, Progress>,
    l_cmd: iceoryx2::port::listener::Listener<Ipc>,
    l_prog: iceoryx2::port::listener::Listener<Ipc>,
    consumed: Input<Ipc, Consumed>,
    l_consumed: iceoryx2::port::listener::Listener<Ipc>,
}

/// Lockstep: publish truth k; at control instants wait for the command of
/// step k, for the recorder and for every sink ([`sinks`]); integrate to
/// k+1.
fn lockstep<P: Plant>(
    ctx: &Ctx,
    mut plant: P,
    mut truth_out: Output<Ipc, Truth>,
    ports: LockstepPorts,
) -> Result<P, RoleError> {
    let LockstepPorts {
        cmd: mut cmd_in,
        progress: mut progress_in,
        l_cmd,
        l_prog,
        consumed: mut consumed_in,
        l_consumed,
    } = ports;
    let n = ctx.n_steps;
    let ctl = ctx.sc.ctl_steps();
    let lag = ctx.sc.runtime.recorder_lag_periods * ctl;
    let mut held = [0.0; 3];
    let mut applied = Applied::default();
    let mut published = false;
    let mut have_cmd = false;
    let mut recorded: Option<u64> = None;
    // how far each sink has read (none yet: it waits for every one)
    let mut read: BTreeMap<String, Option<u64>> = sinks().into_iter().map(|r| (r, None)).collect();
    let done = cycle(&ctx.cfg, &[&l_cmd, &l_prog, &l_consumed], || {
        let mut progressed = false;
        progressed |= cmd_in.drain().map_err(|e| ctx.port(e))? > 0;
        progress_in.drain().map_err(|e| ctx.port(e))?;
        while let Some(pr) = progress_in.pop() {
            recorded = Some(pr.header.step);
        }
        consumed_in.drain().map_err(|e| ctx.port(e))?;
        while let Some(c) = consumed_in.pop() {
            if let Some(r) = read.get_mut(&role_text(&c.role)) {
                *r = Some(c.header.step);
            }
        }
        loop {
            let k = plant.k();
            if !published {
                let flags = if k == n { FLAG_LAST } else { 0 };
                truth_out
                    .publish(applied.stamp(&plant, k, flags, 0))
                    .map_err(|e| ctx.port(e))?;
                published = true;
                progressed = true;
                if k == n {
                    truth_out.flush().map_err(|e| ctx.port(e))?;
                    return Ok(Flow::Done);
                }
            }
            if k.is_multiple_of(ctl) {
                if !have_cmd {
                    match cmd_in.front() {
                        Some(c) if c.header.step == k => {
                            if c.header.flags & FLAG_EMPTY == 0 {
                                held = c.torque_b_nm;
                            }
                            applied = Applied::of(c, monotonic_ns());
                            cmd_in.pop();
                            have_cmd = true;
                        }
                        Some(c) => {
                            return Err(ctx.fail(format!(
                                "topic `{}`: expected the command of step {k}, got step {}",
                                Command::TOPIC,
                                c.header.step
                            )));
                        }
                        None => {
                            truth_out.flush().map_err(|e| ctx.port(e))?;
                            return Ok(Flow::Wait {
                                topic: Command::TOPIC,
                                step: k,
                                progressed,
                            });
                        }
                    }
                }
                if k >= lag && recorded.is_none_or(|r| r < k - lag) {
                    truth_out.flush().map_err(|e| ctx.port(e))?;
                    return Ok(Flow::Wait {
                        topic: Progress::TOPIC,
                        step: k - lag,
                        progressed,
                    });
                }
                if k >= lag && read.values().any(|r| r.is_none_or(|r| r < k - lag)) {
                    truth_out.flush().map_err(|e| ctx.port(e))?;
                    return Ok(Flow::Wait {
                        topic: Consumed::TOPIC,
                        step: k - lag,
                        progressed,
                    });
                }
            }
            plant.advance(&held)?;
            published = false;
            have_cmd = false;
        }
    });
    match done {
        // name the sinks that hold the loop, and how far they had read
        Err(RunError::Timeout {
            topic,
            step,
            waited_s,
            ..
        }) if topic == Consumed::TOPIC => {
            let behind: Vec<String> = read
                .iter()
                .filter(|(_, r)| r.is_none_or(|r| r < step))
                .map(|(name, r)| match r {
                    Some(r) => format!("`{name}` had read to step {r}"),
                    None => format!("`{name}` had read nothing"),
                })
                .collect();
            Err(ctx.fail(format!(
                "the loop waits for the roles that publish no stream to read step {step}, and {} (no `{}` within {waited_s:.1} s: is it alive?)",
                behind.join(", "),
                Consumed::TOPIC
            ))
            .into())
        }
        Err(e) => Err(e.into()),
        Ok(()) => Ok(plant),
    }
}

/// The command in force and where it came from.
#[derive(Debug, Clone, Copy)]
struct Applied {
    step: u64,
    recv_ns: u64,
    origin_ns: u64,
}

impl Default for Applied {
    fn default() -> Self {
        Self {
            step: atitude_msgs::bits::NO_COMMAND,
            recv_ns: 0,
            origin_ns: 0,
        }
    }
}

impl Applied {
    fn of(c: &Command, recv_ns: u64) -> Self {
        Self {
            step: c.header.step,
            recv_ns,
            origin_ns: c.header.t_origin_mono_ns,
        }
    }

    /// The truth message of the plant's current step.
    fn stamp(&self, plant: &impl Plant, k: u64, flags: u32, tick_ns: u64) -> Truth {
        let mut m = plant.truth_msg(header(k, plant.t_ns(), monotonic_ns(), flags));
        m.tick_mono_ns = tick_ns;
        m.cmd_step = self.step;
        m.cmd_recv_mono_ns = self.recv_ns;
        m.cmd_origin_mono_ns = self.origin_ns;
        m
    }
}

/// Base steps past its control period that the realtime plant still holds a
/// command, waiting for the next one, before it applies zero torque. A law
/// C command is computed for one control period (the torque that brings
/// the next instant's attitude and rate to the reference): held for longer,
/// it spins the body up. Held for 3 periods, it did so to twice the rate
/// limit, before the outage had even begun (docs/reliability.md).
const WATCHDOG_GRACE_STEPS: u64 = 1;

/// Why the realtime command thread failed.
#[derive(Debug, thiserror::Error)]
enum ThreadError {
    #[error(transparent)]
    Domain(#[from] crate::domain::DomainError),
    #[error(transparent)]
    Port(#[from] crate::port::PortError),
    #[error("the command thread's {what}")]
    Wait {
        what: &'static str,
        #[source]
        source: Cause,
    },
}

/// Realtime: the command subscriber lives in a thread of its own that wakes
/// on every command and stamps its arrival; the tick loop takes the latest.
struct CommandThread {
    latest: Arc<Mutex<Option<(Command, u64)>>>,
    stop: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<Result<(), ThreadError>>>,
}

impl CommandThread {
    fn start(ctx: &Ctx) -> Result<Self, RoleError> {
        let latest = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let (l2, s2) = (latest.clone(), stop.clone());
        let (dom, q) = (ctx.domain.clone(), ctx.queue);
        let (tx, rx) = std::sync::mpsc::channel();
        let werr = |what| move |e: Cause| ThreadError::Wait { what, source: e };
        let handle = std::thread::spawn(move || -> Result<(), ThreadError> {
            let node = dom.node::<Ipc>("plant-commands")?;
            let mut input = Input::<Ipc, Command>::open(&node, q, Check::Sparse)?;
            // a restarted controller starts its sequence again
            input.tolerate_gaps();
            let listener = Input::<Ipc, Command>::listener(&node)?;
            let ws = WaitSetBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<Ipc>()
                .map_err(|e| werr("WaitSet")(Box::new(e)))?;
            let _g = ws
                .attach_notification(&listener)
                .map_err(|e| werr("WaitSet attachment")(Box::new(e)))?;
            let _ = tx.send(());
            while !s2.load(Ordering::Relaxed) {
                ws.wait_and_process_once_with_timeout(
                    |_| CallbackProgression::Continue,
                    Duration::from_millis(100),
                )
                .map_err(|e| werr("wait")(Box::new(e)))?;
                let _ = listener.try_wait(|_| {});
                input.drain()?;
                let now = monotonic_ns();
                while let Some(c) = input.pop() {
                    *l2.lock().expect("not poisoned") = Some((c, now));
                }
            }
            Ok(())
        });
        rx.recv_timeout(Duration::from_secs(10))
            .map_err(|_| RoleError::Setup {
                role: ctx.role.name,
                what: "the command thread did not start".into(),
                source: None,
            })?;
        Ok(Self {
            latest,
            stop,
            handle: Some(handle),
        })
    }

    fn take(&self) -> Option<(Command, u64)> {
        self.latest.lock().expect("not poisoned").take()
    }

    fn finish(mut self, ctx: &Ctx) -> Result<(), RoleError> {
        self.stop.store(true, Ordering::Relaxed);
        let fail = |what: &str, source: Option<Cause>| RoleError::Setup {
            role: ctx.role.name,
            what: what.into(),
            source,
        };
        match self.handle.take().map(|h| h.join()) {
            Some(Ok(Ok(()))) | None => Ok(()),
            Some(Ok(Err(e))) => Err(fail("command thread", Some(Box::new(e)))),
            Some(Err(_)) => Err(fail("the command thread panicked", None)),
        }
    }
}

/// Realtime: tick k at `t0 + k·δt/pace` on CLOCK_MONOTONIC (slept to, or
/// the last `runtime.plant_spin_us` spun to): publish truth k, take the
/// latest command (zero-order hold), integrate to k+1. Never waits for
/// anyone; ticks more than a period late are counted. A command is held for
/// its control period; one that is older than that by more than
/// [`WATCHDOG_GRACE_STEPS`] base steps (its controller, or the estimator
/// before it, is down or late) is replaced by zero torque until a fresh one
/// comes.
fn realtime<P: Plant>(
    ctx: &Ctx,
    mut plant: P,
    mut truth_out: Output<Ipc, Truth>,
    cmds: CommandThread,
) -> Result<P, RoleError> {
    let n = ctx.n_steps;
    let period = ctx.sc.tick_period_ns();
    let mut held = [0.0; 3];
    let mut applied = Applied::default();
    let (mut late, mut max_late) = (0u64, 0u64);
    let watchdog_steps = ctx.sc.ctl_steps() + WATCHDOG_GRACE_STEPS;
    let (mut stale, mut stale_ticks) = (false, 0u64);
    let spin_ns = ctx.sc.runtime.plant_spin_us * 1_000;
    let t0 = monotonic_ns() + 2 * period.max(1_000_000);
    for k in 0..=n {
        let target = t0 + k * period;
        crate::wait_until(target, spin_ns);
        let woke = monotonic_ns();
        if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
            let _ = cmds.finish(ctx);
            return Err(RunError::Terminated {
                role: ctx.role.name.into(),
            }
            .into());
        }
        let lateness = woke - target;
        max_late = max_late.max(lateness);
        if lateness > period {
            late += 1;
        }
        let flags = if k == n { FLAG_LAST } else { 0 };
        truth_out
            .publish(applied.stamp(&plant, k, flags, woke))
            .map_err(|e| ctx.port(e))?;
        truth_out.flush().map_err(|e| ctx.port(e))?;
        if k == n {
            break;
        }
        if let Some((c, recv)) = cmds.take() {
            if c.header.flags & FLAG_EMPTY == 0 {
                held = c.torque_b_nm;
            }
            applied = Applied::of(&c, recv);
        }
        let old = applied.step != atitude_msgs::bits::NO_COMMAND
            && k > applied.step.saturating_add(watchdog_steps);
        if old != stale {
            stale = old;
            if stale {
                tracing::warn!(
                    step = k,
                    last_command_step = applied.step,
                    "command watchdog: no command for a control period and {WATCHDOG_GRACE_STEPS} base step(s), applying zero torque"
                );
            } else {
                tracing::info!(step = k, "command watchdog: commands again");
            }
        }
        if stale {
            stale_ticks += 1;
            held = [0.0; 3];
        }
        if let Err(e) = plant.advance(&held) {
            let _ = cmds.finish(ctx);
            return Err(e.into());
        }
    }
    cmds.finish(ctx)?;
    tracing::info!(
        ticks = n + 1,
        period_us = period as f64 / 1e3,
        late_ticks = late,
        max_lateness_us = max_late as f64 / 1e3,
        watchdog_ticks = stale_ticks,
        "realtime ticks"
    );
    Ok(plant)
}
