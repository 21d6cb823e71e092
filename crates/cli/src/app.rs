//! What the seven processes share: arguments, start-up, the readiness
//! announcement, exit codes. Each `src/bin/*.rs` is one thin process that
//! wires one model component to its ports and runs the common cycle.
//!
//! Lockstep protocol (docs/runtime.md): every stream topic carries one
//! message per base step k, in order (a 1 Hz sensor sends empty step markers
//! in between); the command topic carries one message per control instant.
//! A component handles step k when it has step k from every input, and
//! marks its outputs of the last step with FLAG_LAST, then exits.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use atitude_model::faults::topic_delays;
use atitude_model::types::{Estimate as EstimateV, TorqueCmd, Truth as TruthV};
use atitude_msgs::{Command, Estimate, FLAG_EMPTY, FLAG_LAST, Message, Ready, Truth};
use atitude_runtime::convert::{Wire, header};
use atitude_runtime::cycle::{CycleCfg, Flow, RunError, cycle};
use atitude_runtime::domain::Domain;
use atitude_runtime::port::{Check, Input, Output};
use atitude_sim::Scenario;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

/// The service type of the processes.
pub type Ipc = ipc::Service;

/// The topic (short name) each answering role publishes, for delay faults.
const ROLE_TOPIC: [(&str, &str); 5] = [
    ("gyro", "gyro"),
    ("horizon", "horizon"),
    ("sun", "sun"),
    ("estimator", "estimate"),
    ("controller", "command"),
];

/// `atitude/gyro` → `gyro`.
pub fn short_topic(name: &str) -> &str {
    name.strip_prefix("atitude/").unwrap_or(name)
}

/// Arguments every process takes.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Scenario file (the launcher passes the run's resolved copy).
    #[arg(long)]
    pub scenario: PathBuf,
    /// iceoryx2 domain of the run [default: $ATITUDE_DOMAIN, else "default"].
    #[arg(long)]
    pub domain: Option<String>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the scenario's duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
}

/// Everything a role needs after start-up.
pub struct Ctx {
    pub role: &'static str,
    pub sc: Scenario,
    pub domain: Domain,
    pub node: Node<Ipc>,
    /// Base steps the queues are sized for (see [`queue_steps`]).
    pub ctl_steps: usize,
    /// Index of the last base step.
    pub n_steps: u64,
    /// Loop settings while running.
    pub cfg: CycleCfg,
    /// Loop settings while waiting for the first input.
    pub startup: CycleCfg,
}

/// A start-up failure: exit code 2 (configuration) or 1.
pub enum Fail {
    Config(String),
    Run(RunError),
    Other(String),
}

impl From<RunError> for Fail {
    fn from(e: RunError) -> Self {
        Fail::Run(e)
    }
}

/// The unit of queue depth, in base steps: a control period in lockstep
/// (no producer runs further ahead than that); in realtime, where nobody
/// waits, at least a quarter of a wall second of messages, so that a
/// consumer descheduled that long loses nothing.
pub fn queue_steps(sc: &Scenario) -> usize {
    let ctl = sc.ctl_steps() as usize;
    match sc.clock {
        atitude_sim::scenario::Clock::Lockstep => ctl,
        atitude_sim::scenario::Clock::Realtime => {
            let ticks_per_wall_s = sc.plant.rate_hz * sc.runtime.pace;
            ctl.max((0.25 * ticks_per_wall_s).ceil() as usize)
        }
    }
}

/// Load the scenario and create the node.
pub fn setup(role: &'static str, a: &CommonArgs) -> Result<Ctx, Fail> {
    atitude_runtime::init_tracing(role);
    let sc = Scenario::load(&a.scenario).map_err(|e| Fail::Config(e.to_string()))?;
    let sc = sc
        .with_overrides(a.seed, a.duration)
        .map_err(|e| Fail::Config(format!("{}: command line: {e}", a.scenario.display())))?;
    let domain =
        Domain::from_arg_or_env(a.domain.as_deref()).map_err(|e| Fail::Config(e.to_string()))?;
    let node = domain
        .node::<Ipc>(role)
        .map_err(|e| Fail::Other(e.to_string()))?;
    let rt = &sc.runtime;
    // a role whose output is delayed wakes every millisecond to send what
    // has become due
    let delayed = ROLE_TOPIC
        .iter()
        .any(|(r, t)| *r == role && !topic_delays(&sc.faults, t).is_empty());
    let cfg = CycleCfg {
        role: role.to_string(),
        timeout: Duration::from_secs_f64(rt.timeout_s),
        spin: Duration::from_micros(sc.spin_us()),
        tick: delayed.then(|| Duration::from_millis(1)),
    };
    // the plant judges whether every role came up within startup_timeout_s
    // and names the missing ones; the others wait a loop timeout longer for
    // their first input, so that the plant's message is the one a user sees
    let first_input_s = if role == "plant" {
        rt.startup_timeout_s
    } else {
        rt.startup_timeout_s + rt.timeout_s
    };
    let startup = CycleCfg {
        timeout: Duration::from_secs_f64(first_input_s),
        spin: Duration::ZERO,
        tick: Some(Duration::from_millis(20)),
        ..cfg.clone()
    };
    // the policy the launcher gave this process before exec, then its own
    let (exec_policy, exec_priority) = atitude_runtime::sched::current();
    if let Some(priority) = sc.role_priority(role) {
        realtime(&sc, &a.scenario, role, priority)?;
    }
    let (policy, priority) = atitude_runtime::sched::current();
    let cpus = atitude_runtime::sched::allowed_cpus()
        .map_or_else(|e| e.to_string(), |c| atitude_runtime::sched::cpu_list(&c));
    tracing::info!(role, domain = domain.name(), scenario = %a.scenario.display(), seed = sc.seed, policy, priority, exec_policy, exec_priority, cpus, "started");
    Ok(Ctx {
        role,
        ctl_steps: queue_steps(&sc),
        n_steps: sc.n_steps(),
        sc,
        domain,
        node,
        cfg,
        startup,
    })
}

/// `runtime.realtime_priority`: this process at `SCHED_FIFO` `priority`
/// with its memory locked. A refused priority fails the role (the figures
/// of a run would not be what the scenario asked for); memory that cannot
/// be locked is only warned about.
fn realtime(sc: &Scenario, file: &Path, role: &str, priority: i32) -> Result<(), Fail> {
    atitude_runtime::sched::fifo(priority).map_err(|e| {
        Fail::Config(format!(
            "{}: runtime.realtime_priority = {} ({role} at {priority}): {e}; without the key the loop runs at the default policy",
            file.display(),
            sc.runtime.realtime_priority.unwrap_or(priority)
        ))
    })?;
    if let Err(e) = atitude_runtime::sched::lock_memory() {
        tracing::warn!(role, "{e}; page faults may add latency");
    }
    Ok(())
}

impl Ctx {
    /// Open an output of this role, with the scenario's delay faults on its
    /// topic.
    pub fn output<T: Message>(&self) -> Result<Output<Ipc, T>, Fail> {
        let mut out =
            Output::open(&self.node, self.ctl_steps).map_err(|e| RunError::port(self.role, e))?;
        out.set_delays(topic_delays(&self.sc.faults, short_topic(T::TOPIC.name)));
        Ok(out)
    }

    /// Open an input that checks messages as `check` says. In realtime it
    /// counts gaps instead of failing on them and accepts a publisher that
    /// starts again (a restarted role rejoining the loop).
    pub fn input<T: Message>(&self, check: Check) -> Result<Input<Ipc, T>, Fail> {
        let mut input = Input::open(&self.node, self.ctl_steps, check)
            .map_err(|e| RunError::port(self.role, e))?;
        if self.realtime() && check != Check::Any {
            input.tolerate_gaps();
        }
        Ok(input)
    }

    /// The loop runs on the realtime clock.
    pub fn realtime(&self) -> bool {
        self.sc.clock == atitude_sim::scenario::Clock::Realtime
    }

    /// A truth sample standing for step `k`, for advancing a model over
    /// steps it did not see (its noise streams, its drift walk).
    pub fn placeholder_truth(&self, k: u64) -> TruthV {
        placeholder_truth(k, self.sc.params().base_step_ns())
    }

    /// Open a stream input (one message per step, checked in order).
    pub fn stream<T: Message>(&self) -> Result<Input<Ipc, T>, Fail> {
        self.input(Check::Stream)
    }

    /// Open a sparse input (one publisher, not every step).
    pub fn sparse<T: Message>(&self) -> Result<Input<Ipc, T>, Fail> {
        self.input(Check::Sparse)
    }

    /// A listener on `T`'s event.
    pub fn listener<T: Message>(&self) -> Result<Listener<Ipc>, Fail> {
        Input::<Ipc, T>::listener(&self.node).map_err(|e| RunError::port(self.role, e).into())
    }

    /// Wrap a port error.
    pub fn port(&self, e: atitude_runtime::port::PortError) -> RunError {
        RunError::port(self.role, e)
    }

    /// Announce readiness (all ports exist) until `first` reports that the
    /// first input has arrived. The announcement is repeated on a short
    /// tick, so a plant that starts later still sees it.
    pub fn announce_until(
        &self,
        input_topic: &'static str,
        listeners: &[&Listener<Ipc>],
        mut first: impl FnMut() -> Result<bool, RunError>,
    ) -> Result<(), RunError> {
        let mut ready: Output<Ipc, Ready> =
            Output::open(&self.node, 1).map_err(|e| self.port(e))?;
        let mut msg = Ready::zeroed();
        for (i, b) in self.role.bytes().take(16).enumerate() {
            msg.role[i] = b;
        }
        msg.pid = std::process::id();
        let mut polls = 0u64;
        cycle(&self.startup, listeners, || {
            if first()? {
                return Ok(Flow::Done);
            }
            // announce on the first poll and then on every tick
            polls += 1;
            ready.publish(msg).map_err(|e| self.port(e))?;
            ready.flush().map_err(|e| self.port(e))?;
            Ok(Flow::Wait {
                topic: input_topic,
                step: 0,
                progressed: polls == 1,
            })
        })
    }
}

/// The loop of a role with one stream input: reads every message of `I`
/// in order and publishes what `map` makes of it (`None`: nothing at this
/// step); announces itself first, flushes once per batch, and ends after
/// the message flagged last (whose answer `map` must flag last too).
pub fn relay_role<I: Message, O: Message>(
    ctx: Ctx,
    mut map: impl FnMut(&I, bool) -> Option<O>,
) -> Result<(), Fail> {
    let mut inp = ctx.stream::<I>()?;
    let mut out = ctx.output::<O>()?;
    let l = ctx.listener::<I>()?;
    ctx.announce_until(I::TOPIC.name, &[&l], || {
        Ok(inp.drain().map_err(|e| ctx.port(e))? > 0)
    })?;
    cycle(&ctx.cfg, &[&l], || {
        let mut progressed = inp.drain().map_err(|e| ctx.port(e))? > 0;
        while let Some(m) = inp.pop() {
            let last = m.header().flags & FLAG_LAST != 0;
            if let Some(o) = map(&m, last) {
                out.publish(o).map_err(|e| ctx.port(e))?;
            }
            progressed = true;
            if last {
                out.flush().map_err(|e| ctx.port(e))?;
                return Ok(Flow::Done);
            }
        }
        out.flush().map_err(|e| ctx.port(e))?;
        Ok(Flow::Wait {
            topic: I::TOPIC.name,
            step: inp.next_step(),
            progressed,
        })
    })?;
    Ok(())
}

/// The steps before `step` not seen since `*next` (a restart, or realtime
/// losses), bounded by the run's last step whatever the message says; moves
/// `*next` past `step`.
pub fn missed_steps(next: &mut u64, step: u64, n_steps: u64) -> std::ops::Range<u64> {
    let missed = *next..step.min(n_steps);
    *next = step.saturating_add(1);
    missed
}

/// A truth sample standing for step `k` (base step `step_ns`).
fn placeholder_truth(k: u64, step_ns: u64) -> TruthV {
    TruthV {
        k,
        t_ns: k.saturating_mul(step_ns),
        ..TruthV::default()
    }
}

/// An empty step marker of `O` answering header `h`.
fn marker<O: Message>(h: &atitude_msgs::Header, last: bool) -> O {
    let mut e = O::zeroed();
    *e.header_mut() = header(h.step, h.t_sim_ns, h.t_origin_mono_ns, empty_flags(last));
    e
}

/// The loop of a sensor that samples the truth at its own instants: one
/// message per truth step, the sample or an empty step marker. Steps it did
/// not see (it was restarted, or messages were lost in realtime) are
/// sampled on placeholders and dropped, so its noise streams stay those of
/// the scenario's seed at every step.
pub fn sensor_role<V: Wire>(
    ctx: Ctx,
    mut sample: impl FnMut(&TruthV) -> Option<V>,
) -> Result<(), Fail> {
    let mut next = 0u64;
    let step_ns = ctx.sc.params().base_step_ns();
    let n_steps = ctx.n_steps;
    relay_role::<Truth, V::Msg>(ctx, move |m, last| {
        let h = m.header;
        for j in missed_steps(&mut next, h.step, n_steps) {
            sample(&placeholder_truth(j, step_ns));
        }
        Some(match sample(&TruthV::from_msg(m)) {
            Some(s) => s.to_msg(header(
                h.step,
                h.t_sim_ns,
                h.t_origin_mono_ns,
                h.flags & FLAG_LAST,
            )),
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
) -> Result<(), Fail> {
    relay_role::<Estimate, Command>(ctx, |m, last| {
        let h = m.header;
        match law(&EstimateV::from_msg(m)) {
            Some(c) => Some(c.to_msg(header(
                h.step,
                h.t_sim_ns,
                h.t_origin_mono_ns,
                h.flags & FLAG_LAST,
            ))),
            None if last => Some(marker(&h, true)),
            None => None,
        }
    })
}

/// The role name carried by a Ready message.
pub fn ready_role(r: &Ready) -> String {
    let end = r.role.iter().position(|&b| b == 0).unwrap_or(r.role.len());
    String::from_utf8_lossy(&r.role[..end]).into_owned()
}

/// A header for an empty step marker.
pub fn empty_flags(last: bool) -> u32 {
    FLAG_EMPTY | if last { atitude_msgs::FLAG_LAST } else { 0 }
}

/// Run a role's body and turn its outcome into an exit code: 0 done,
/// 1 runtime failure, 2 configuration error, 130 terminated by a signal.
pub fn main_with(role: &'static str, body: impl FnOnce() -> Result<(), Fail>) -> ExitCode {
    match body() {
        Ok(()) => {
            tracing::info!(role, "finished");
            ExitCode::SUCCESS
        }
        Err(Fail::Config(m)) => {
            eprintln!("{role}: error: {m}");
            ExitCode::from(2)
        }
        Err(Fail::Run(e @ RunError::Terminated { .. })) => {
            eprintln!("{e}");
            ExitCode::from(130)
        }
        Err(Fail::Run(e)) => {
            tracing::error!("{e}");
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
        Err(Fail::Other(m)) => {
            eprintln!("{role}: error: {m}");
            ExitCode::from(1)
        }
    }
}
