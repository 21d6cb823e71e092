//! The role toolkit: what every process of the loop shares. Each role
//! binary is its model component wired to one of the loops here:
//!
//! - [`setup`]: arguments, the scenario, the domain, the node, the loop
//!   settings, the realtime policy;
//! - [`relay`]: a role that answers one stream input (the sensors, the
//!   controller), [`join`]: one that answers several inputs of the same
//!   step (the estimator);
//! - [`clock`]: the clock role's start-up barrier and its two drivers,
//!   lockstep and realtime;
//! - [`record`]: the recorder's streams, one per logged topic of the graph;
//! - [`main_with`]: the outcome as an exit code.
//!
//! Lockstep protocol (docs/runtime.md): every stream topic carries one
//! message per base step k, in order (a sensor slower than the base step
//! sends empty step markers in between); the command topic carries one
//! message per control instant. A role handles step k when it has step k
//! from every input that drives it, marks its outputs of the last step with
//! FLAG_LAST, then exits.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use atitude_model::faults::topic_delays;
use atitude_model::params::ParamError;
use atitude_model::types::Truth as TruthV;
use atitude_msgs::graph::{Kind, LOOP, RoleSpec};
use atitude_msgs::{Message, Ready, TopicId};
use atitude_scenario::{Clock, Scenario, ScenarioError};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

use crate::cycle::{CycleCfg, Flow, RunError, cycle};
use crate::domain::{Domain, DomainError};
use crate::exit;
use crate::port::{Check, Input, Output, PortError};
use crate::sched::SchedError;

pub mod clock;
pub mod join;
pub mod record;
pub mod rejoin;
pub mod relay;

pub use join::{estimator_role, estimator_role_wire};
pub use relay::{Steps, answer, controller_role, marker, relay_role, sensor_role, try_relay_role};

/// The service type of the processes.
pub type Ipc = ipc::Service;

/// Environment variable in which the launcher names the roles of the run
/// that announce themselves (comma-separated), for the clock's start-up
/// barrier: the roles of the graph it runs, which may be more than the
/// shipped loop's.
pub const ROLES_ENV: &str = "ATITUDE_ROLES";

/// Environment variable in which the launcher names the roles of the run
/// that publish no stream (comma-separated, [`Graph::sinks`]): the lockstep
/// clock holds back for how far each has read (`consumed`).
///
/// [`Graph::sinks`]: atitude_msgs::graph::Graph::sinks
pub const SINKS_ENV: &str = "ATITUDE_SINKS";

/// Environment variable in which the launcher tells each process the role
/// it starts it for: a program that plays another role (a swapped
/// component's wrong entry point, `exec` under the wrong `[roles.NAME]`)
/// is refused at start-up, naming both, instead of leaving the loop to
/// wait for a role that never comes up.
pub const ROLE_ENV: &str = "ATITUDE_ROLE";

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

/// Why a role could not run.
#[derive(Debug, thiserror::Error)]
pub enum RoleError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A bad argument of the role's own.
    #[error("{0}")]
    Usage(String),
    #[error("{file}: command line: {source}")]
    Override {
        file: PathBuf,
        #[source]
        source: ParamError,
    },
    #[error(
        "{file}: runtime.realtime_priority = {top} ({role} at {priority}); without the key the loop runs at the default policy"
    )]
    Priority {
        file: PathBuf,
        top: i32,
        role: &'static str,
        priority: i32,
        #[source]
        source: SchedError,
    },
    #[error(transparent)]
    Domain(#[from] DomainError),
    #[error(transparent)]
    Run(#[from] RunError),
    /// A failure of a process's own work (the bridge's Zenoh side, say).
    #[error("{role}")]
    Failed {
        role: &'static str,
        #[source]
        source: crate::port::Cause,
    },
    #[error("{role}: {what}")]
    Setup {
        role: &'static str,
        what: String,
        #[source]
        source: Option<crate::port::Cause>,
    },
}

impl RoleError {
    /// The process exit code of this error ([`exit`]).
    pub fn exit_code(&self) -> u8 {
        match self {
            RoleError::Scenario(_)
            | RoleError::Usage(_)
            | RoleError::Override { .. }
            | RoleError::Priority { .. } => exit::CONFIG,
            RoleError::Domain(DomainError::BadName(_)) => exit::CONFIG,
            RoleError::Run(RunError::Terminated { .. }) => exit::INTERRUPTED,
            _ => exit::FAILED,
        }
    }
}

/// Everything a role needs after start-up.
pub struct Ctx {
    pub role: &'static RoleSpec,
    pub sc: Scenario,
    pub domain: Domain,
    pub node: Node<Ipc>,
    /// Base steps the queues are sized for (see [`queue_steps`]).
    pub queue: usize,
    /// Index of the last base step.
    pub n_steps: u64,
    /// Loop settings while running.
    pub cfg: CycleCfg,
    /// Loop settings while waiting for the first input.
    pub startup: CycleCfg,
}

/// The unit of queue depth, in base steps: a control period in lockstep
/// (no producer runs further ahead than that); in realtime, where nobody
/// waits, at least a quarter of a wall second of messages, so that a
/// consumer descheduled that long loses nothing.
pub fn queue_steps(sc: &Scenario) -> usize {
    let ctl = sc.ctl_steps() as usize;
    match sc.clock {
        Clock::Lockstep => ctl,
        Clock::Realtime => {
            let ticks_per_wall_s = sc.plant.rate_hz * sc.runtime.pace;
            ctl.max((0.25 * ticks_per_wall_s).ceil() as usize)
        }
    }
}

/// Load the scenario and create the node of `role`.
pub fn setup(role: &'static RoleSpec, a: &CommonArgs) -> Result<Ctx, RoleError> {
    crate::init_tracing(role.name);
    if let Some(slot) = std::env::var_os(ROLE_ENV)
        && slot != role.name
    {
        return Err(RoleError::Usage(format!(
            "this program plays the role `{}`, but the launcher started it as `{}` (the scenario's [roles.{}] exec): name it under [roles.{}], or, for a component on the C library, call the entry point of `{}`",
            role.name,
            slot.to_string_lossy(),
            slot.to_string_lossy(),
            role.name,
            slot.to_string_lossy(),
        )));
    }
    let sc = Scenario::load(&a.scenario)?;
    let sc = sc
        .with_overrides(a.seed, a.duration)
        .map_err(|source| RoleError::Override {
            file: a.scenario.clone(),
            source,
        })?;
    // a role the scenario declares plays the scenario's row, which the
    // launcher and the clock go by (a program built with a row of its own
    // that opens other ports is refused when it opens them)
    let role = match sc.own_role(role.name) {
        Ok(Some(own)) => own,
        _ => role,
    };
    let domain = Domain::from_arg_or_env(a.domain.as_deref())?;
    let node = domain.node::<Ipc>(role.name)?;
    let rt = &sc.runtime;
    // a role whose output is delayed wakes every millisecond to send what
    // has become due
    let delayed = role
        .output()
        .is_some_and(|t| !topic_delays(&sc.faults, t.short()).is_empty());
    // the recorder waits longest: when the lockstep loop stalls, the role
    // that waits for the stalled one names it (the recorder only sees the
    // whole loop stop)
    let patience = if role.kind == Kind::Recorder {
        1.5
    } else {
        1.0
    };
    let cfg = CycleCfg {
        role: role.name.to_string(),
        timeout: Duration::from_secs_f64(rt.timeout_s * patience),
        spin: Duration::from_micros(sc.spin_us()),
        tick: delayed.then(|| Duration::from_millis(1)),
    };
    // the clock judges whether every role came up within startup_timeout_s
    // and names the missing ones; the others wait a loop timeout longer for
    // their first input, so that the clock's message is the one a user sees
    let first_input_s = if role.kind == Kind::Clock {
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
    let (exec_policy, exec_priority) = crate::sched::current();
    if let Some(priority) = sc.role_priority(role) {
        realtime(&sc, &a.scenario, role.name, priority)?;
    }
    let (policy, priority) = crate::sched::current();
    let cpus =
        crate::sched::allowed_cpus().map_or_else(|e| e.to_string(), |c| crate::sched::cpu_list(&c));
    tracing::info!(role = role.name, domain = domain.name(), scenario = %a.scenario.display(), seed = sc.seed, policy, priority, exec_policy, exec_priority, cpus, "started");
    Ok(Ctx {
        role,
        queue: queue_steps(&sc),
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
fn realtime(
    sc: &Scenario,
    file: &Path,
    role: &'static str,
    priority: i32,
) -> Result<(), RoleError> {
    crate::sched::fifo(priority).map_err(|source| RoleError::Priority {
        file: file.to_owned(),
        top: sc.runtime.realtime_priority.unwrap_or(priority),
        role,
        priority,
        source,
    })?;
    if let Err(e) = crate::sched::lock_memory() {
        tracing::warn!(role, "{e}; page faults may add latency");
    }
    Ok(())
}

impl Ctx {
    /// Open an output of this role, with the scenario's delay faults on its
    /// topic.
    pub fn output<T: Message>(&self) -> Result<Output<Ipc, T>, RunError> {
        self.named(T::TOPIC, true)?;
        let mut out = Output::open(&self.node, self.queue).map_err(|e| self.port(e))?;
        out.set_delays(topic_delays(&self.sc.faults, T::TOPIC.short()));
        Ok(out)
    }

    /// Open an input that checks messages as `check` says. In realtime it
    /// counts gaps instead of failing on them and accepts a publisher that
    /// starts again (a restarted role rejoining the loop).
    pub fn input<T: Message>(&self, check: Check) -> Result<Input<Ipc, T>, RunError> {
        self.named(T::TOPIC, false)?;
        let mut input = Input::open(&self.node, self.queue, check).map_err(|e| self.port(e))?;
        if self.realtime() && check != Check::Any {
            input.tolerate_gaps();
        }
        Ok(input)
    }

    /// Open an input checked as its topic's rate says: a stream (one
    /// message per step, in order), or sparse (control instants).
    pub fn reader<T: Message>(&self) -> Result<Input<Ipc, T>, RunError> {
        self.input(Check::of(T::spec()))
    }

    /// The loop runs on the realtime clock.
    pub fn realtime(&self) -> bool {
        self.sc.clock == Clock::Realtime
    }

    /// A listener on `T`'s event.
    pub fn listener<T: Message>(&self) -> Result<Listener<Ipc>, RunError> {
        self.named(T::TOPIC, false)?;
        Input::<Ipc, T>::listener(&self.node).map_err(|e| self.port(e))
    }

    /// A port on `topic` is one the role's row of the graph names (what it
    /// reads, or `publish`es), or the role is refused at start-up, naming
    /// the topic: a role that opened another would otherwise be found only
    /// by a time-out. The bridge carries every topic, and any role may read
    /// the recorder's progress (a restart in lockstep waits for it).
    fn named(&self, topic: TopicId, publish: bool) -> Result<(), RunError> {
        let named = if publish {
            self.role.publishes_topic(topic)
        } else {
            self.role.reads_topic(topic) || topic == TopicId::Progress
        };
        if named || self.role.kind == Kind::Bridge {
            return Ok(());
        }
        let (verb, list) = if publish {
            (
                "publish",
                self.role
                    .publishes
                    .iter()
                    .map(|t| t.short())
                    .collect::<Vec<_>>(),
            )
        } else {
            (
                "read",
                self.role.reads.iter().map(|(t, _)| t.short()).collect(),
            )
        };
        Err(self.fail(format!(
            "opens a port to {verb} `{topic}`, which its row of the graph does not name (it may {verb} {}): name the topic in the role's row (a role of your own: `roles.{}.reads`)",
            if list.is_empty() { "nothing".to_string() } else { list.join(", ") },
            self.role.name
        )))
    }

    /// Wrap a port error.
    pub fn port(&self, e: PortError) -> RunError {
        RunError::port(self.role.name, e)
    }

    /// An error of this role's own logic.
    pub fn fail(&self, reason: String) -> RunError {
        RunError::Component {
            role: self.role.name.to_string(),
            reason,
        }
    }

    /// Announce readiness (all ports exist) until `first` reports that the
    /// first input has arrived. The announcement is repeated on a short
    /// tick, so a clock that starts later still sees it.
    pub fn announce_until(
        &self,
        input_topic: TopicId,
        listeners: &[&Listener<Ipc>],
        mut first: impl FnMut() -> Result<bool, RunError>,
    ) -> Result<(), RunError> {
        let mut ready: Output<Ipc, Ready> =
            Output::open(&self.node, 1).map_err(|e| self.port(e))?;
        let msg = ready_msg(self.role.name);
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

/// The announcement of role `name`.
pub fn ready_msg(name: &str) -> Ready {
    let mut msg = Ready::zeroed();
    msg.role = crate::convert::role_field(name);
    msg.pid = std::process::id();
    msg
}

/// The role name carried by a Ready message.
pub fn ready_role(r: &Ready) -> String {
    role_text(&r.role)
}

/// A NUL-padded role name field as text.
pub fn role_text(field: &[u8; 16]) -> String {
    let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
    String::from_utf8_lossy(&field[..end]).into_owned()
}

/// A truth sample standing for step `k` (base step `step_ns`), for
/// advancing a model over steps it did not see (its noise streams, its
/// drift walk).
pub fn placeholder_truth(k: u64, step_ns: u64) -> TruthV {
    TruthV {
        k,
        t_ns: k.saturating_mul(step_ns),
        ..TruthV::default()
    }
}

/// The `main` of a role that takes only the [`CommonArgs`]: parses them
/// (its `--help` is its row of the graph), sets it up and runs `body`.
pub fn main(spec: &'static RoleSpec, body: impl FnOnce(Ctx) -> Result<(), RoleError>) -> ExitCode {
    use clap::{Args, FromArgMatches};
    // once per process: the name and text live as long as it
    let name: &'static str = Box::leak(format!("atitude-{}", spec.name).into_boxed_str());
    // the text after the arguments: they bring a description of their own
    let cmd = CommonArgs::augment_args(clap::Command::new(name))
        .version(env!("CARGO_PKG_VERSION"))
        .about(&*Box::leak(about(spec).into_boxed_str()));
    let a = CommonArgs::from_arg_matches(&cmd.get_matches()).unwrap_or_else(|e| e.exit());
    main_with(spec, || body(setup(spec, &a)?))
}

/// The row of the role of the scenario's own that this process plays: the
/// one the launcher names in [`ROLE_ENV`], declared by the scenario's
/// `[roles.NAME]` with `exec` and `reads` (docs/swapping.md, "A role of
/// your own").
pub fn declared(a: &CommonArgs) -> Result<&'static RoleSpec, RoleError> {
    let Some(name) = std::env::var_os(ROLE_ENV) else {
        return Err(RoleError::Usage(format!(
            "a role of your own learns its name from ${ROLE_ENV}, which `atitude run` sets: declare it in the scenario as [roles.NAME] with `exec` and `reads`, and run the scenario"
        )));
    };
    let name = name.to_string_lossy();
    let sc = Scenario::load(&a.scenario)?;
    let own = sc.own_role(&name).map_err(|source| RoleError::Override {
        file: a.scenario.clone(),
        source,
    })?;
    match own {
        Some(row) => Ok(row),
        None if LOOP.role(&name).is_some() => Err(RoleError::Usage(format!(
            "`{name}` is a role of the shipped loop, not one of your own: a component in its place uses that role's entry point (atitude_{name}_main)"
        ))),
        None => Err(RoleError::Usage(format!(
            "{}: the scenario declares no role `{name}` of your own ([roles.{name}] with `exec` and `reads`)",
            a.scenario.display()
        ))),
    }
}

/// The `main` of a role of the scenario's own ([`declared`]): the
/// arguments, the set-up, then `body`.
pub fn own_main(body: impl FnOnce(Ctx) -> Result<(), RoleError>) -> ExitCode {
    use clap::{Args, FromArgMatches};
    let cmd = CommonArgs::augment_args(clap::Command::new("atitude-role"))
        .version(env!("CARGO_PKG_VERSION"))
        .about(OWN_ABOUT);
    let a = CommonArgs::from_arg_matches(&cmd.get_matches()).unwrap_or_else(|e| e.exit());
    let spec = match declared(&a) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {}", exit::chain(&e));
            return ExitCode::from(e.exit_code());
        }
    };
    main_with(spec, || body(setup(spec, &a)?))
}

/// The `--help` text of a role of the scenario's own.
pub const OWN_ABOUT: &str = "A role of your own in the atitude loop: the scenario's [roles.NAME] names its program (`exec`) and the streams it reads (`reads`); `atitude run` starts it with its name in $ATITUDE_ROLE, in the iceoryx2 domain given by --domain or $ATITUDE_DOMAIN. It reads every message of its input in order and publishes how far it has read.";

/// The loop of a role of the scenario's own ([`declared`]) that reads one
/// stream: every message of it, in order, as bytes of its topic's type
/// (`step` gets the topic, the message and whether it is the run's last);
/// publishes how far it has read (`consumed`). A row that reads more than
/// one stream is refused.
pub fn sink_role(
    ctx: Ctx,
    step: impl FnMut(TopicId, &[u8], bool) -> Result<(), RunError>,
) -> Result<(), RoleError> {
    let reads: Vec<TopicId> = ctx.role.drives().collect();
    let [topic] = reads[..] else {
        return Err(RoleError::Setup {
            role: ctx.role.name,
            what: format!(
                "a role of your own reads one stream here, and `roles.{}.reads` names {}",
                ctx.role.name,
                reads.len()
            ),
            source: None,
        });
    };
    struct V<F>(Ctx, F);
    impl<F: FnMut(TopicId, &[u8], bool) -> Result<(), RunError>> atitude_msgs::graph::Visit for V<F> {
        type Out = Result<(), RoleError>;
        fn visit<T: Message>(self) -> Self::Out {
            let V(ctx, mut step) = self;
            relay::try_relay_role::<T, ()>(ctx, |m, last| step(T::TOPIC, m.as_bytes(), last))
        }
    }
    topic.visit(V(ctx, step))
}

/// The `--help` text of a role: what it does (its graph row), and where.
pub fn about(spec: &RoleSpec) -> String {
    format!(
        "{} (the `{}` role of the atitude loop). Runs in lockstep or realtime (the scenario's clock) in the iceoryx2 domain given by --domain or $ATITUDE_DOMAIN; `atitude run` starts it.",
        spec.doc.trim_ascii().trim_end_matches('.'),
        spec.name
    )
}

/// Run a role's body and turn its outcome into the process's exit code
/// ([`exit`]): 0 done, 1 runtime failure, 2 configuration error, 130
/// terminated by a signal. The error is printed with its causes.
pub fn main_with(role: &RoleSpec, body: impl FnOnce() -> Result<(), RoleError>) -> ExitCode {
    ExitCode::from(run_with(role, body))
}

/// [`main_with`], the exit code as a number (for `atitude-ffi`, whose
/// entry points return it to C's `main`).
pub fn run_with(role: &RoleSpec, body: impl FnOnce() -> Result<(), RoleError>) -> u8 {
    match body() {
        Ok(()) => {
            tracing::info!(role = role.name, "finished");
            exit::DONE
        }
        Err(e) => {
            let code = e.exit_code();
            let text = exit::chain(&e);
            match code {
                exit::INTERRUPTED => eprintln!("{text}"),
                exit::FAILED => {
                    tracing::error!("{text}");
                    eprintln!("error: {text}");
                }
                _ => eprintln!("{}: error: {text}", role.name),
            }
            code
        }
    }
}
