//! The deployment sections of a scenario: how the loop runs as processes.
//! The clock, `[runtime]` (timeouts, pacing, priorities, CPUs), `[roles.*]`
//! (executables, restart policy), `[hosts.*]` and `[bridge]` (a loop that
//! spans machines), and the process faults (kill, hang, delay). Every role
//! and topic named here is checked against the loop's graph.

use std::path::PathBuf;

use atitude_model::faults::Fault;
use atitude_model::params::ParamError;
use atitude_msgs::TopicId;
use atitude_msgs::graph::{BRIDGE, Graph, Kind, LOOP, Rate, RoleSpec, Use, VIEWER};
use serde::{Deserialize, Serialize};

use crate::{Scenario, bad};

/// The shortest `runtime.timeout_s` of a realtime run: the launcher's hang
/// watchdog names a role silent for max(timeout_s / 2, 0.5 s) and restarts
/// it, which must come before the readers' own time-out.
pub const MIN_REALTIME_TIMEOUT_S: f64 = 1.0;

/// The exit code of `atitude run` when the first role a scenario declares
/// of its own fails; the next one has the next code, and so on.
pub const OWN_EXIT_CODES: u8 = 20;

/// The graph row of a role a scenario declares ([`Scenario::graph`]). Rows
/// are made once per name, inputs and exit code, and kept for the process
/// (a row holds `'static` text, as the shipped ones do).
fn own_role(name: &str, reads: &[TopicId], exit_code: u8) -> &'static RoleSpec {
    static MADE: std::sync::Mutex<Vec<&'static RoleSpec>> = std::sync::Mutex::new(Vec::new());
    let mut made = MADE.lock().unwrap_or_else(|e| e.into_inner());
    let same = |r: &&&RoleSpec| {
        r.name == name && r.exit_code == exit_code && r.drives().eq(reads.iter().copied())
    };
    if let Some(r) = made.iter().find(same) {
        return r;
    }
    let row: &'static RoleSpec = Box::leak(Box::new(RoleSpec {
        name: Box::leak(name.to_owned().into_boxed_str()),
        doc: "A role of the scenario's own (`[roles.NAME]` with `reads`): driven by the streams it reads; publishes how far it has read.",
        kind: Kind::Loop,
        reads: Box::leak(
            reads
                .iter()
                .map(|t| (*t, Use::Drives))
                .collect::<Box<[_]>>(),
        ),
        publishes: &[TopicId::Consumed, TopicId::Ready],
        restartable: true,
        exit_code,
        priority_below: None,
    }));
    made.push(row);
    row
}

/// Which clock drives the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// The plant owns simulated time; deterministic, as fast as possible.
    #[default]
    Lockstep,
    /// The plant paces itself to the wall clock.
    Realtime,
}

/// Settings of the multi-process runtime.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeCfg {
    /// A component that makes no progress for this long fails, naming the
    /// topic and step it waited for, s.
    pub timeout_s: f64,
    /// Time allowed for every component to come up, s.
    pub startup_timeout_s: f64,
    /// After progress, keep polling (yielding the CPU between polls) this
    /// long before blocking on the WaitSet, µs. A hop that arrives within it
    /// costs a memory read instead of a ~40 µs wake-up; 0 = always block.
    /// Default: 50 in lockstep, 0 in realtime.
    pub spin_us: Option<u64>,
    /// Realtime: simulated seconds per wall second (1 = real time).
    pub pace: f64,
    /// The plant stays at most this many control periods ahead of the recorder.
    pub recorder_lag_periods: u64,
    /// Bound on the whole multi-process run, s (`None` = none).
    pub run_timeout_s: Option<f64>,
    /// Realtime: run the loop's roles at `SCHED_FIFO` with their memory
    /// locked; the plant at this priority, the controller one below, the
    /// estimator two below, the sensors three below (4–99). The recorder
    /// and the bridge keep the default policy. `None` = default policy.
    pub realtime_priority: Option<i32>,
    /// Realtime: the plant sleeps until this long before each tick and
    /// then polls the clock, yielding the CPU, until the tick, µs. A tick
    /// then needs no timer interrupt on time, which a virtual machine's
    /// host does not always deliver; the price is the CPU's idle time.
    /// 0 = sleep to the tick (the default).
    pub plant_spin_us: u64,
    /// Run the loop's roles (plant, sensors, estimator, controller, a
    /// swapped-in component too) and the bridge on these CPUs only; the
    /// recorder and the launcher move to the launcher's other CPUs. The
    /// same numbers on every host. `None` = anywhere.
    pub cpus: Option<Vec<usize>>,
}

impl Default for RuntimeCfg {
    fn default() -> Self {
        Self {
            timeout_s: 10.0,
            startup_timeout_s: 30.0,
            spin_us: None,
            pace: 1.0,
            recorder_lag_periods: 2,
            run_timeout_s: None,
            realtime_priority: None,
            plant_spin_us: 0,
            cpus: None,
        }
    }
}

/// What the launcher does when a role's process exits with an error or
/// is killed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnFailure {
    /// Stop the whole run and report which role failed, how (the default).
    #[default]
    Stop,
    /// Start the role again; it rejoins the running loop (realtime only).
    Restart,
}

/// How one role is played in a multi-process run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoleCfg {
    /// Executable (default: the shipped `atitude-<role>` next to `atitude`).
    pub exec: Option<PathBuf>,
    /// Extra arguments.
    pub args: Vec<String>,
    /// Policy when the process fails.
    pub on_failure: OnFailure,
    /// With `on_failure = "restart"`: restarts allowed before the run stops.
    pub max_restarts: u32,
    /// A role of your own (a name that is not a shipped role): the streams
    /// that drive it, by short name (`["estimate"]`). It publishes no stream:
    /// it says how far it has read (`consumed`), and the lockstep loop holds
    /// back for it ([`Scenario::graph`]).
    pub reads: Vec<String>,
}

impl Default for RoleCfg {
    fn default() -> Self {
        Self {
            exec: None,
            args: Vec::new(),
            on_failure: OnFailure::Stop,
            max_restarts: 3,
            reads: Vec::new(),
        }
    }
}

/// One host of a loop that spans hosts (`[hosts.<name>]`): the roles it
/// runs and how its bridge reaches the others over Zenoh.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Host {
    /// Roles this host runs (every role on exactly one host).
    pub roles: Vec<String>,
    /// Zenoh endpoints its bridge listens on, e.g. `tcp/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// Zenoh endpoints its bridge connects to, e.g. `tcp/sim-host:7447`.
    pub connect: Vec<String>,
}

/// Settings of the Zenoh bridge (`[bridge]`, docs/multihost.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeCfg {
    /// Zenoh key prefix of the run: two runs on one Zenoh network need
    /// different keys. Default `atitude/<scenario name>`.
    pub key: Option<String>,
    /// Zenoh multicast scouting (finds peers on the LAN without `connect`;
    /// a host still needs a `listen` endpoint to be reachable).
    pub multicast_scouting: bool,
    /// Policy when a host's bridge fails: stop the run (the default), or,
    /// in realtime, start it again while both hosts go on (what crossed
    /// meanwhile is lost, and counted).
    pub on_failure: OnFailure,
    /// With `on_failure = "restart"`: restarts allowed per host.
    pub max_restarts: u32,
}

impl Default for BridgeCfg {
    fn default() -> Self {
        Self {
            key: None,
            multicast_scouting: false,
            on_failure: OnFailure::Stop,
            max_restarts: 3,
        }
    }
}

/// The topics a host's bridge carries.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Crossing {
    /// Published here, read on another host.
    pub outbound: Vec<TopicId>,
    /// Published on another host, read here.
    pub inbound: Vec<TopicId>,
}

impl Scenario {
    /// How `role` is played (its `[roles.<name>]`, or the defaults).
    pub fn role_cfg(&self, role: &str) -> RoleCfg {
        self.roles.get(role).cloned().unwrap_or_default()
    }

    /// Realtime: the wall time between the plant's ticks, δt/pace, ns.
    pub fn tick_period_ns(&self) -> u64 {
        (self.params().base_step_ns() as f64 / self.runtime.pace).round() as u64
    }

    /// The spin before blocking, µs: the scenario's, else 50 in lockstep
    /// and 0 in realtime.
    pub fn spin_us(&self) -> u64 {
        self.runtime.spin_us.unwrap_or(match self.clock {
            Clock::Lockstep => 50,
            Clock::Realtime => 0,
        })
    }

    /// The `SCHED_FIFO` priority of `role` under `runtime.realtime_priority`
    /// P: P less the role's offset in the graph (downstream above upstream,
    /// so that a message is taken up as soon as it is published, and the
    /// clock above all). `None` for the default policy (lockstep, no
    /// priority set, a role without an offset).
    pub fn role_priority(&self, role: &RoleSpec) -> Option<i32> {
        let p = self.runtime.realtime_priority?;
        if self.clock != Clock::Realtime {
            return None;
        }
        role.priority_below.map(|d| p - d)
    }

    /// The host that runs `role` (multi-host scenarios).
    pub fn host_of(&self, role: &str) -> Option<&str> {
        self.hosts
            .iter()
            .find(|(_, h)| h.roles.iter().any(|r| r == role))
            .map(|(n, _)| n.as_str())
    }

    /// The host of the clock (and the recorder): it writes the run folder.
    pub fn primary_host(&self, graph: &Graph) -> Option<&str> {
        self.host_of(graph.clock()?.name)
    }

    /// The Zenoh key prefix of the run.
    pub fn bridge_key(&self) -> String {
        self.bridge.key.clone().unwrap_or_else(|| {
            let name: String = self
                .name
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            format!("{}/{name}", atitude_msgs::graph::NAMESPACE)
        })
    }

    /// The topics the bridge of `host` carries out and in: a topic goes out
    /// when a role here publishes it and a role elsewhere reads it, and in
    /// the other way round (topic-table order).
    pub fn crossing(&self, graph: &Graph, host: &str) -> Crossing {
        let here = |role: &RoleSpec| self.host_of(role.name) == Some(host);
        let mut c = Crossing::default();
        for &t in TopicId::ALL {
            let published_here = graph.publishers(t).any(here);
            let published_elsewhere = graph.publishers(t).any(|r| !here(r));
            let read_here = graph.readers(t).any(here);
            let read_elsewhere = graph.readers(t).any(|r| !here(r));
            if published_here && read_elsewhere {
                c.outbound.push(t);
            }
            if published_elsewhere && read_here {
                c.inbound.push(t);
            }
        }
        c
    }

    /// The roles that `host` runs, in start order (all of them without
    /// hosts).
    pub fn roles_on<'g>(&self, graph: &'g Graph, host: Option<&str>) -> Vec<&'g RoleSpec> {
        graph
            .roles()
            .iter()
            .filter(|r| host.is_none() || self.host_of(r.name) == host)
            .collect()
    }

    /// The loop this scenario runs: the shipped roles ([`LOOP`]), then the
    /// roles of its own that `[roles.NAME]` declares with `reads` and
    /// `exec`, in name order, with exit codes from [`OWN_EXIT_CODES`] on.
    /// Such a role is driven by the streams it reads and publishes no stream:
    /// it says how far it has read (`consumed`, which holds the lockstep
    /// clock back for it), and announces itself.
    pub fn graph(&self) -> Result<Graph, ParamError> {
        let mut graph = LOOP;
        for r in self.own_roles()? {
            graph = graph.with(*r);
        }
        graph.check().map_err(|e| bad("roles", String::new(), &e))?;
        Ok(graph)
    }

    /// The row of the role of its own that this scenario declares as
    /// `name`, if it does ([`Scenario::graph`]).
    pub fn own_role(&self, name: &str) -> Result<Option<&'static RoleSpec>, ParamError> {
        Ok(self.own_roles()?.into_iter().find(|r| r.name == name))
    }

    /// The rows of the roles of its own that this scenario declares.
    fn own_roles(&self) -> Result<Vec<&'static RoleSpec>, ParamError> {
        let mut rows = Vec::new();
        let streams: Vec<&str> = TopicId::ALL
            .iter()
            .filter(|t| t.spec().rate != Rate::Signal)
            .map(|t| t.short())
            .collect();
        let mut own = 0u8;
        for (name, cfg) in &self.roles {
            let key = |k: &str| format!("roles.{name}.{k}");
            let shipped = LOOP.role(name).is_some() || name == VIEWER.name;
            if shipped || cfg.reads.is_empty() {
                if shipped && !cfg.reads.is_empty() {
                    return Err(bad(
                        &key("reads"),
                        format!("{:?}", cfg.reads),
                        "the inputs of a shipped role are the loop's; `reads` declares a role of your own, under a name of your own",
                    ));
                }
                continue;
            }
            if name.is_empty()
                || name.len() > 16
                || name == BRIDGE.name
                || !name
                    .bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
            {
                return Err(bad(
                    &format!("roles.{name}"),
                    name.clone(),
                    "a role of your own is named with 1 to 16 of a-z, 0-9, _ and - (the `ready` message carries 16 bytes), and not `bridge`",
                ));
            }
            if cfg.exec.is_none() {
                return Err(bad(
                    &key("exec"),
                    String::new(),
                    "a role of your own needs its program: `exec = \"path/to/it\"` (relative to the scenario file)",
                ));
            }
            let mut reads = Vec::new();
            for r in &cfg.reads {
                match TopicId::from_name(r).filter(|t| t.spec().rate != Rate::Signal) {
                    Some(t) if !reads.contains(&t) => reads.push(t),
                    Some(_) => {
                        return Err(bad(&key("reads"), r.clone(), "named twice"));
                    }
                    None => {
                        return Err(bad(
                            &key("reads"),
                            r.clone(),
                            &format!("not a stream of the loop ({})", streams.join(", ")),
                        ));
                    }
                }
            }
            rows.push(own_role(name, &reads, OWN_EXIT_CODES.saturating_add(own)));
            own = own.saturating_add(1);
        }
        Ok(rows)
    }

    /// The deployment against `graph`: process faults, `[runtime]`,
    /// `[roles.*]`, `[hosts.*]`, `[bridge]`.
    pub fn validate_deployment(&self, graph: &Graph) -> Result<(), ParamError> {
        self.validate_process_faults(graph)?;
        self.validate_runtime()?;
        self.validate_roles(graph)?;
        self.validate_hosts(graph)
    }

    fn validate_process_faults(&self, graph: &Graph) -> Result<(), ParamError> {
        let names = graph.names().join(", ");
        // a delay applies to the output of a role that answers its inputs
        // (the clock's truth is paced by its own clock)
        let delayable: Vec<&str> = graph
            .roles()
            .iter()
            .filter(|r| r.kind == Kind::Loop)
            .filter_map(|r| r.output())
            .map(|t| t.short())
            .collect();
        for (i, f) in self.faults.iter().enumerate() {
            match f {
                // the bridge of the plant's host, in a multi-host run
                Fault::Kill { role, .. } | Fault::Hang { role, .. }
                    if role == BRIDGE.name && !self.hosts.is_empty() => {}
                Fault::Kill { role, .. } | Fault::Hang { role, .. }
                    if graph.role(role).is_none() =>
                {
                    return Err(bad(
                        &format!("faults[{i}].role"),
                        role.clone(),
                        &format!("not a role of the loop ({names})"),
                    ));
                }
                Fault::Delay { topic, .. } if !delayable.contains(&topic.as_str()) => {
                    return Err(bad(
                        &format!("faults[{i}].topic"),
                        topic.clone(),
                        &format!("a delay applies to one of {}", delayable.join(", ")),
                    ));
                }
                Fault::Delay { delay_ms, .. } if *delay_ms >= 1e3 * self.runtime.timeout_s => {
                    return Err(bad(
                        &format!("faults[{i}].delay_ms"),
                        format!("{delay_ms}"),
                        &format!(
                            "must be shorter than runtime.timeout_s ({} s), or the role waiting for the topic times out",
                            self.runtime.timeout_s
                        ),
                    ));
                }
                _ => {}
            }
        }
        Ok(())
    }

    fn validate_runtime(&self) -> Result<(), ParamError> {
        let rt = &self.runtime;
        for (key, v) in [
            ("runtime.timeout_s", rt.timeout_s),
            ("runtime.startup_timeout_s", rt.startup_timeout_s),
        ] {
            if !(v.is_finite() && (0.01..=3600.0).contains(&v)) {
                return Err(bad(key, format!("{v}"), "must be between 0.01 and 3600 s"));
            }
        }
        // realtime: the hang watchdog names a silent role after
        // max(timeout_s / 2, 0.5 s) and restarts it; its readers must not
        // time out first
        if self.clock == Clock::Realtime && rt.timeout_s < MIN_REALTIME_TIMEOUT_S {
            return Err(bad(
                "runtime.timeout_s",
                format!("{}", rt.timeout_s),
                "is too short for the hang watchdog of a realtime run: it names a silent role after max(timeout_s / 2, 0.5 s) of silence and restarts it, and the roles that read it must not time out before; raise runtime.timeout_s to at least 1 s",
            ));
        }
        if let Some(s) = rt.spin_us.filter(|&s| s > 100_000) {
            return Err(bad(
                "runtime.spin_us",
                format!("{s}"),
                "must be at most 100000 µs",
            ));
        }
        if !(rt.pace.is_finite() && (0.01..=10_000.0).contains(&rt.pace)) {
            return Err(bad(
                "runtime.pace",
                format!("{}", rt.pace),
                "must be between 0.01 and 10000 simulated s per wall s",
            ));
        }
        if let Some(t) = rt.run_timeout_s.filter(|t| !(t.is_finite() && *t > 0.0)) {
            return Err(bad(
                "runtime.run_timeout_s",
                format!("{t}"),
                "must be a positive number of seconds",
            ));
        }
        if let Some(p) = rt.realtime_priority {
            if !(4..=99).contains(&p) {
                return Err(bad(
                    "runtime.realtime_priority",
                    format!("{p}"),
                    "must be between 4 and 99 (the roles run at P down to P - 3)",
                ));
            }
            if self.clock != Clock::Realtime {
                return Err(bad(
                    "runtime.realtime_priority",
                    format!("{p}"),
                    "needs clock = \"realtime\": in lockstep every role waits for the others anyway",
                ));
            }
            if self.spin_us() > 0 {
                return Err(bad(
                    "runtime.realtime_priority",
                    format!("{p}"),
                    "cannot be combined with runtime.spin_us > 0: a role spinning at a realtime priority starves the roles below it",
                ));
            }
        }
        if rt.plant_spin_us > 0 {
            let v = format!("{}", rt.plant_spin_us);
            if rt.plant_spin_us > 1_000_000 {
                return Err(bad(
                    "runtime.plant_spin_us",
                    v,
                    "must be at most 1000000 µs",
                ));
            }
            if self.clock != Clock::Realtime {
                return Err(bad(
                    "runtime.plant_spin_us",
                    v,
                    "needs clock = \"realtime\": in lockstep the plant does not wait for the clock",
                ));
            }
            if rt.realtime_priority.is_some() {
                return Err(bad(
                    "runtime.plant_spin_us",
                    v,
                    "cannot be combined with runtime.realtime_priority: a plant spinning at a realtime priority starves the roles below it on its CPU",
                ));
            }
        }
        if let Some(cpus) = &rt.cpus {
            let v = format!("{cpus:?}");
            if cpus.is_empty() {
                return Err(bad(
                    "runtime.cpus",
                    v,
                    "must name at least one CPU (leave the key out to run anywhere)",
                ));
            }
            if let Some(c) = cpus.iter().find(|&&c| c >= 1024) {
                return Err(bad(
                    "runtime.cpus",
                    v,
                    &format!("CPU {c}: CPU numbers must be below 1024"),
                ));
            }
            let mut seen = cpus.clone();
            seen.sort_unstable();
            seen.dedup();
            if seen.len() != cpus.len() {
                return Err(bad("runtime.cpus", v, "names a CPU twice"));
            }
        }
        Ok(())
    }

    fn validate_roles(&self, graph: &Graph) -> Result<(), ParamError> {
        let names = graph.names().join(", ");
        for (r, role) in &self.roles {
            let Some(spec) = graph.role(r) else {
                return Err(bad(
                    &format!("roles.{r}"),
                    r.clone(),
                    &format!(
                        "unknown role; roles are {names} (a role of your own names its program and the streams it reads: `exec = \"...\"`, `reads = [\"estimate\"]`)"
                    ),
                ));
            };
            if role.on_failure == OnFailure::Restart {
                let key = format!("roles.{r}.on_failure");
                match self.clock {
                    // a restarted role rebuilds its state from the log, so
                    // anything but the log's writer (and a viewer) may restart
                    Clock::Lockstep if matches!(spec.kind, Kind::Recorder | Kind::Viewer) => {
                        return Err(bad(
                            &key,
                            "restart".into(),
                            "the recorder cannot be restarted: a restarted role of a lockstep run rebuilds its state from the recorder's log",
                        ));
                    }
                    // a monitor: the loop does not wait for it, so it never
                    // goes idle for the new process to read the log
                    Clock::Lockstep if spec.output().is_none() => {
                        return Err(bad(
                            &key,
                            "restart".into(),
                            "in lockstep only a role the loop waits for can restart (the new process rebuilds its state while the loop waits for it); this one publishes nothing",
                        ));
                    }
                    Clock::Lockstep
                        if self.host_of(r).is_some()
                            && self.host_of(r) != self.primary_host(graph) =>
                    {
                        return Err(bad(
                            &key,
                            "restart".into(),
                            &format!(
                                "in lockstep a restarted role rebuilds its state from the flight log, which is on host {}, not on host {}: restart it in realtime, or run it on the recorder's host",
                                self.primary_host(graph).unwrap_or("?"),
                                self.host_of(r).unwrap_or("?")
                            ),
                        ));
                    }
                    Clock::Lockstep => {}
                    Clock::Realtime if !spec.restartable => {
                        let can: Vec<&str> = graph.restartable().map(|r| r.name).collect();
                        return Err(bad(
                            &key,
                            "restart".into(),
                            &format!(
                                "in realtime only {} can be restarted (the plant owns time, the recorder the log); in lockstep every role but the recorder can",
                                can.join(", ")
                            ),
                        ));
                    }
                    Clock::Realtime => {}
                }
                if role.max_restarts == 0 || role.max_restarts > 100 {
                    return Err(bad(
                        &format!("roles.{r}.max_restarts"),
                        format!("{}", role.max_restarts),
                        "must be between 1 and 100",
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_hosts(&self, graph: &Graph) -> Result<(), ParamError> {
        if self.hosts.is_empty() {
            return Ok(());
        }
        let names = graph.names().join(", ");
        let name_ok = |n: &str| {
            !n.is_empty()
                && n.len() <= 32
                && n.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        };
        for (name, h) in &self.hosts {
            if !name_ok(name) {
                return Err(bad(
                    &format!("hosts.{name}"),
                    name.clone(),
                    "a host name is 1 to 32 characters of [A-Za-z0-9_-]",
                ));
            }
            if h.roles.is_empty() {
                return Err(bad(
                    &format!("hosts.{name}.roles"),
                    "[]".into(),
                    "a host runs at least one role (the others would wait for its bridge at the end)",
                ));
            }
            for r in &h.roles {
                if h.roles.iter().filter(|x| *x == r).count() > 1 {
                    return Err(bad(
                        &format!("hosts.{name}.roles"),
                        r.clone(),
                        &format!("role `{r}` is listed twice"),
                    ));
                }
                if graph.role(r).is_none() {
                    return Err(bad(
                        &format!("hosts.{name}.roles"),
                        r.clone(),
                        &format!("not a role of the loop ({names})"),
                    ));
                }
                let on: Vec<&str> = self
                    .hosts
                    .iter()
                    .filter(|(_, o)| o.roles.contains(r))
                    .map(|(n, _)| n.as_str())
                    .collect();
                if on.len() > 1 {
                    return Err(bad(
                        &format!("hosts.{name}.roles"),
                        r.clone(),
                        &format!("role `{r}` is on more than one host ({})", on.join(", ")),
                    ));
                }
            }
            for (what, list) in [("listen", &h.listen), ("connect", &h.connect)] {
                if let Some(e) = list.iter().find(|e| !e.contains('/')) {
                    return Err(bad(
                        &format!("hosts.{name}.{what}"),
                        e.clone(),
                        "a Zenoh endpoint looks like `tcp/192.168.1.10:7447`",
                    ));
                }
            }
        }
        if let Some(r) = graph
            .names()
            .into_iter()
            .find(|r| self.host_of(r).is_none())
        {
            return Err(bad(
                "hosts",
                r.to_string(),
                &format!("role `{r}` is on no host: list every role under one [hosts.<name>]"),
            ));
        }
        let recorder = graph.recorder().map_or("", |r| r.name);
        if self.host_of(recorder) != self.primary_host(graph) {
            return Err(bad(
                "hosts",
                recorder.into(),
                "the recorder must run on the plant's host (the plant waits for its progress, and that host writes the run folder)",
            ));
        }
        if self.hosts.values().all(|h| h.listen.is_empty()) {
            return Err(bad(
                "hosts",
                String::new(),
                "no host listens: give one host `listen = [\"tcp/0.0.0.0:7447\"]` and the others `connect`",
            ));
        }
        if let Some(k) = &self.bridge.key
            && (k.is_empty()
                || k.starts_with('/')
                || k.ends_with('/')
                || k.contains(['*', '$', '#', '?', ' ']))
        {
            return Err(bad(
                "bridge.key",
                k.clone(),
                "a Zenoh key like `lab/atitude/run1`, without wildcards",
            ));
        }
        if self.bridge.on_failure == OnFailure::Restart {
            if self.clock != Clock::Realtime {
                return Err(bad(
                    "bridge.on_failure",
                    "restart".into(),
                    "needs clock = \"realtime\": in lockstep every message must cross, and one lost while a bridge is down cannot be given again (the run stops, naming the bridge and its host)",
                ));
            }
            if self.bridge.max_restarts == 0 || self.bridge.max_restarts > 100 {
                return Err(bad(
                    "bridge.max_restarts",
                    format!("{}", self.bridge.max_restarts),
                    "must be between 1 and 100",
                ));
            }
        }
        let primary = self.primary_host(graph).unwrap_or_default();
        for (i, f) in self.faults.iter().enumerate() {
            if let Fault::Kill { role, .. } | Fault::Hang { role, .. } = f
                && role != BRIDGE.name
                && self.host_of(role) != Some(primary)
            {
                return Err(bad(
                    &format!("faults[{i}].role"),
                    role.clone(),
                    &format!(
                        "kill and hang faults need the role on the plant's host `{primary}` (its launcher follows the recorder)"
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ScenarioError;
    use crate::tests::parse;
    use atitude_msgs::{LOOP, Role};

    const TWO_HOSTS: &str = "[hosts.sim]\nroles = [\"recorder\", \"plant\", \"gyro\", \"horizon\", \"sun\"]\nlisten = [\"tcp/127.0.0.1:7447\"]\n[hosts.fsw]\nroles = [\"estimator\", \"controller\"]\nconnect = [\"tcp/127.0.0.1:7447\"]\n";

    /// A role of your own: declared by `exec` and `reads`, appended to the
    /// graph with its exit code, a sink the lockstep clock waits for; and
    /// each wrong declaration named by its key.
    #[test]
    fn a_role_of_your_own_is_declared_in_the_scenario() {
        let own = "[roles.watch]\nexec = \"watch\"\nreads = [\"estimate\", \"command\"]\n[roles.alarm]\nexec = \"alarm\"\nreads = [\"sun\"]\n";
        let s = parse(own).unwrap();
        let g = s.graph().unwrap();
        assert_eq!(g.roles().len(), LOOP.roles().len() + 2);
        let watch = g.role("watch").unwrap();
        assert_eq!(
            watch.drives().collect::<Vec<_>>(),
            [TopicId::Estimate, TopicId::Command]
        );
        assert_eq!(watch.publishes, [TopicId::Consumed, TopicId::Ready]);
        // in name order: alarm first
        assert_eq!(g.role("alarm").unwrap().exit_code, OWN_EXIT_CODES);
        assert_eq!(watch.exit_code, OWN_EXIT_CODES + 1);
        assert_eq!(
            g.sinks().map(|r| r.name).collect::<Vec<_>>(),
            ["alarm", "watch"]
        );
        assert!(g.awaited().any(|r| r.name == "watch"));
        assert_eq!(
            s.own_role("watch").unwrap(),
            Some(s.own_role("watch").unwrap().unwrap())
        );
        assert_eq!(s.own_role("gyro").unwrap(), None);
        // a fault may name it
        parse(&format!(
            "{own}[[faults]]\nkind = \"kill\"\nrole = \"watch\"\nat_s = 10.0\n"
        ))
        .unwrap();
        let err = |text: &str| match parse(text) {
            Err(ScenarioError::Value { source, .. }) => (source.key, source.reason),
            other => panic!("{other:?}"),
        };
        let (key, why) = err("[roles.gyro]\nreads = [\"truth\"]\n");
        assert_eq!(key, "roles.gyro.reads");
        assert!(why.contains("shipped role"), "{why}");
        let (key, why) = err("[roles.watch]\nexec = \"w\"\nreads = [\"ready\"]\n");
        assert_eq!(key, "roles.watch.reads");
        assert!(
            why.starts_with("not a stream of the loop (truth, gyro,"),
            "{why}"
        );
        let (key, _) = err("[roles.watch]\nexec = \"w\"\nreads = [\"sun\", \"sun\"]\n");
        assert_eq!(key, "roles.watch.reads");
        let (key, why) = err("[roles.watch]\nreads = [\"sun\"]\n");
        assert_eq!(key, "roles.watch.exec");
        assert!(why.contains("needs its program"), "{why}");
        let (key, _) = err("[roles.Watch]\nexec = \"w\"\nreads = [\"sun\"]\n");
        assert_eq!(key, "roles.Watch");
        // names: 1 to 16 of a-z 0-9 _ -, and not the bridge's
        parse("[roles.a_b-1]\nexec = \"w\"\nreads = [\"sun\"]\n").unwrap();
        parse("[roles.abcdefghijklmnop]\nexec = \"w\"\nreads = [\"sun\"]\n").unwrap();
        for bad in ["abcdefghijklmnopq", "bridge", "w.x"] {
            let (key, _) = err(&format!(
                "[roles.\"{bad}\"]\nexec = \"w\"\nreads = [\"sun\"]\n"
            ));
            assert_eq!(key, format!("roles.{bad}"));
        }
        // a row is the declaration's: the same name with other inputs or
        // another exit code is another row
        let sun = parse("[roles.watch]\nexec = \"w\"\nreads = [\"sun\"]\n").unwrap();
        let row = sun.own_role("watch").unwrap().unwrap();
        assert_eq!(row.drives().collect::<Vec<_>>(), [TopicId::Sun]);
        assert_eq!(row.exit_code, OWN_EXIT_CODES);
        assert_eq!(
            s.own_role("watch")
                .unwrap()
                .unwrap()
                .drives()
                .collect::<Vec<_>>(),
            [TopicId::Estimate, TopicId::Command]
        );
        let second = parse("[roles.a]\nexec = \"a\"\nreads = [\"sun\"]\n[roles.watch]\nexec = \"w\"\nreads = [\"sun\"]\n").unwrap();
        assert_eq!(
            second.own_role("watch").unwrap().unwrap().exit_code,
            OWN_EXIT_CODES + 1
        );
        assert_eq!(
            sun.own_role("watch").unwrap().unwrap().exit_code,
            OWN_EXIT_CODES
        );
        let (key, why) = err("[roles.watch]\nexec = \"w\"\n");
        assert_eq!(key, "roles.watch");
        assert!(why.contains("`reads = [\"estimate\"]`"), "{why}");
    }

    #[test]
    fn the_topics_that_cross_follow_the_roles() {
        use TopicId as T;
        let s = parse(TWO_HOSTS).unwrap();
        let sim = s.crossing(&LOOP, "sim");
        assert_eq!(sim.outbound, [T::Gyro, T::Horizon, T::Sun]);
        assert_eq!(sim.inbound, [T::Estimate, T::Command, T::Ready]);
        let fsw = s.crossing(&LOOP, "fsw");
        assert_eq!(fsw.outbound, sim.inbound);
        assert_eq!(fsw.inbound, sim.outbound);
        assert_eq!(s.primary_host(&LOOP), Some("sim"));
        assert_eq!(s.bridge_key(), "atitude/test");
        // the gyro on the flight computer: truth crosses, the gyro does not
        let t = TWO_HOSTS
            .replace("\"gyro\", \"horizon\"", "\"horizon\"")
            .replace("[\"estimator\"", "[\"gyro\", \"estimator\"");
        let s = parse(&t).unwrap();
        assert_eq!(
            s.crossing(&LOOP, "sim").outbound,
            [T::Truth, T::Horizon, T::Sun]
        );
        assert_eq!(
            s.crossing(&LOOP, "sim").inbound,
            [T::Gyro, T::GyroTruth, T::Estimate, T::Command, T::Ready]
        );
    }

    /// A realtime time-out the hang watchdog cannot act within is refused,
    /// naming the key and what to raise it to; lockstep (no watchdog) and
    /// 1 s are taken.
    #[test]
    fn a_realtime_timeout_too_short_for_the_watchdog_is_refused() {
        let e = parse("clock = \"realtime\"\n[runtime]\ntimeout_s = 0.8\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("runtime.timeout_s = 0.8")
                && e.contains("raise runtime.timeout_s to at least 1 s"),
            "{e}"
        );
        assert!(parse("clock = \"realtime\"\n[runtime]\ntimeout_s = 1.0\n").is_ok());
        assert!(parse("[runtime]\ntimeout_s = 0.8\n").is_ok());
    }

    #[test]
    fn a_bad_host_split_is_refused_naming_the_key() {
        let cases = [
            (
                TWO_HOSTS.replace("[\"estimator\"", "[\"sun\", \"estimator\""),
                "hosts.fsw.roles = sun: role `sun` is on more than one host (fsw, sim)",
            ),
            (
                TWO_HOSTS.replace(", \"controller\"", ""),
                "role `controller` is on no host",
            ),
            (
                TWO_HOSTS.replace("[\"estimator\"", "[\"estimator\", \"estimator\""),
                "hosts.fsw.roles = estimator: role `estimator` is listed twice",
            ),
            (
                format!("{TWO_HOSTS}[hosts.gse]\nroles = []\n"),
                "hosts.gse.roles = []: a host runs at least one role",
            ),
            (
                TWO_HOSTS
                    .replace("[\"recorder\", ", "[")
                    .replace("[\"estimator\"", "[\"recorder\", \"estimator\""),
                "the recorder must run on the plant's host",
            ),
            (
                TWO_HOSTS.replace("listen", "connect = []\n#"),
                "no host listens",
            ),
            (
                TWO_HOSTS.replace("tcp/127.0.0.1:7447\"]\n[hosts.fsw]", "7447\"]\n[hosts.fsw]"),
                "hosts.sim.listen = 7447: a Zenoh endpoint looks like",
            ),
            (
                format!("{TWO_HOSTS}[bridge]\nkey = \"lab/*\"\n"),
                "bridge.key = lab/*",
            ),
            (
                format!(
                    "{TWO_HOSTS}[[faults]]\nkind = \"kill\"\nrole = \"estimator\"\nat_s = 10.0\n"
                ),
                "kill and hang faults need the role on the plant's host `sim`",
            ),
        ];
        for (text, want) in cases {
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.contains(want), "want `{want}` in: {e}\n{text}");
        }
    }

    #[test]
    fn realtime_priorities_put_downstream_above_upstream() {
        let s = parse("clock = \"realtime\"\n[runtime]\nrealtime_priority = 80\n").unwrap();
        let got: Vec<_> = Role::ALL
            .iter()
            .map(|r| (r.name(), s.role_priority(r.spec())))
            .collect();
        assert_eq!(
            got,
            [
                ("recorder", None),
                ("plant", Some(80)),
                ("gyro", Some(77)),
                ("horizon", Some(77)),
                ("sun", Some(77)),
                ("estimator", Some(78)),
                ("controller", Some(79)),
            ]
        );
        assert_eq!(s.role_priority(&atitude_msgs::graph::BRIDGE), None);
        let plain = parse("clock = \"realtime\"\n").unwrap();
        assert_eq!(plain.role_priority(Role::Plant.spec()), None);
        for (text, want) in [
            (
                "clock = \"realtime\"\n[runtime]\nrealtime_priority = 3\n",
                "runtime.realtime_priority = 3: must be between 4 and 99",
            ),
            (
                "clock = \"realtime\"\n[runtime]\nrealtime_priority = 100\n",
                "runtime.realtime_priority = 100: must be between 4 and 99",
            ),
            (
                "[runtime]\nrealtime_priority = 50\n",
                "runtime.realtime_priority = 50: needs clock = \"realtime\"",
            ),
            (
                "clock = \"realtime\"\n[runtime]\nrealtime_priority = 50\nspin_us = 20\n",
                "cannot be combined with runtime.spin_us > 0",
            ),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(want), "want `{want}` in: {e}\n{text}");
        }
    }

    #[test]
    fn plant_spin_and_cpus_are_checked() {
        let s =
            parse("clock = \"realtime\"\n[runtime]\nplant_spin_us = 1000\ncpus = [0]\n").unwrap();
        assert_eq!(s.runtime.plant_spin_us, 1000);
        assert_eq!(s.runtime.cpus.as_deref(), Some(&[0][..]));
        for (text, want) in [
            (
                "[runtime]\nplant_spin_us = 100\n",
                "runtime.plant_spin_us = 100: needs clock = \"realtime\"",
            ),
            (
                "clock = \"realtime\"\n[runtime]\nplant_spin_us = 1000001\n",
                "runtime.plant_spin_us = 1000001: must be at most 1000000",
            ),
            (
                "clock = \"realtime\"\n[runtime]\nplant_spin_us = 100\nrealtime_priority = 50\n",
                "cannot be combined with runtime.realtime_priority",
            ),
            (
                "[runtime]\ncpus = []\n",
                "runtime.cpus = []: must name at least one CPU",
            ),
            ("[runtime]\ncpus = [0, 0]\n", "names a CPU twice"),
            (
                "[runtime]\ncpus = [2000]\n",
                "CPU 2000: CPU numbers must be below 1024",
            ),
            ("[runtime]\ncpus = [-1]\n", "line 2, column 9"),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(want), "want `{want}` in: {e}\n{text}");
        }
    }

    #[test]
    fn restart_policy_needs_a_restartable_role() {
        let e = parse("seed = 3\n\n[roles.recorder]\non_failure = \"restart\"\n").unwrap_err();
        match &e {
            ScenarioError::Value { line, source, .. } => {
                assert_eq!(*line, 4, "{e}");
                assert_eq!(source.key, "roles.recorder.on_failure");
                assert!(source.reason.contains("recorder's log"), "{e}");
            }
            other => panic!("{other}"),
        }
        let e = parse("clock = \"realtime\"\n[roles.plant]\non_failure = \"restart\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("roles.plant.on_failure") && e.contains("owns time"),
            "{e}"
        );
        // in lockstep the plant may restart: its state is a function of its commands
        let ok = parse("[roles.plant]\non_failure = \"restart\"\n").expect("valid");
        assert_eq!(ok.roles["plant"].on_failure, OnFailure::Restart);
        // but not a role away from the log
        let hosts = "[hosts.sim]\nroles = [\"recorder\", \"plant\", \"gyro\", \"horizon\", \"sun\"]\n\
                     listen = [\"tcp/127.0.0.1:17447\"]\n\
                     [hosts.fsw]\nroles = [\"estimator\", \"controller\"]\nconnect = [\"tcp/127.0.0.1:17447\"]\n";
        let e = parse(&format!(
            "{hosts}[roles.estimator]\non_failure = \"restart\"\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("flight log, which is on host sim, not on host fsw"),
            "{e}"
        );
        parse(&format!("{hosts}[roles.gyro]\non_failure = \"restart\"\n")).expect("valid");
        // the bridge restarts in realtime only; a kill of it is the plant's host's
        let e = parse(&format!("{hosts}[bridge]\non_failure = \"restart\"\n"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bridge.on_failure") && e.contains("realtime"),
            "{e}"
        );
        let ok = parse(&format!(
            "clock = \"realtime\"\n{hosts}[bridge]\non_failure = \"restart\"\n\
             [[faults]]\nkind = \"kill\"\nrole = \"bridge\"\nat_s = 5.0\n"
        ))
        .expect("valid");
        assert_eq!(ok.bridge.max_restarts, 3);
        let e = parse("[[faults]]\nkind = \"kill\"\nrole = \"bridge\"\nat_s = 5.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("faults[0].role") && e.contains("not a role"),
            "{e}"
        );
        let ok = parse(
            "clock = \"realtime\"\n[roles.estimator]\non_failure = \"restart\"\nmax_restarts = 5\n",
        )
        .expect("valid");
        assert_eq!(ok.roles["estimator"].max_restarts, 5);
        let e = parse("[[faults]]\nkind = \"delay\"\ntopic = \"truth\"\ndelay_ms = 5.0\nstart_s = 1.0\nend_s = 2.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("faults[0].topic") && e.contains("command"),
            "{e}"
        );
    }
}
