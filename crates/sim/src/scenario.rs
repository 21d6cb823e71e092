//! Scenario files: TOML, typed, defaults = the method.md §8 baseline,
//! unknown keys rejected. A scenario also names the executable of each role
//! for the multi-process launcher.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use atitude_model::params::{self, ParamError, Params};
use serde::{Deserialize, Serialize};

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

/// Statistics settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SummaryCfg {
    /// Start of the steady-state window, s.
    pub steady_state_start_s: f64,
    /// End of the steady-state window, s (`None` = end of run).
    pub steady_state_end_s: Option<f64>,
    /// Pointing requirement per axis (3σ), deg.
    pub pointing_limit_deg: [f64; 3],
    /// Residual-rate requirement per axis (3σ), deg/s.
    pub rate_limit_deg_s: [f64; 3],
    /// Settling threshold on every |angle|, deg.
    pub settling_threshold_deg: f64,
}

impl Default for SummaryCfg {
    fn default() -> Self {
        Self {
            steady_state_start_s: 500.0,
            steady_state_end_s: None,
            pointing_limit_deg: [1.0; 3],
            rate_limit_deg_s: [3.0e-3, 3.0e-3, 5.0e-3],
            settling_threshold_deg: 0.1,
        }
    }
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

/// Open-loop mode: a torque profile replaces the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenLoop {
    /// CSV `t_s,ux_Nm,uy_Nm,uz_Nm` (body torque, zero-order hold), relative
    /// to the scenario file.
    pub torque_profile: PathBuf,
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
pub struct Role {
    /// Executable (default: the shipped `atitude-<role>` next to `atitude`).
    pub exec: Option<PathBuf>,
    /// Extra arguments.
    pub args: Vec<String>,
    /// Policy when the process fails.
    pub on_failure: OnFailure,
    /// With `on_failure = "restart"`: restarts allowed before the run stops.
    pub max_restarts: u32,
}

impl Default for Role {
    fn default() -> Self {
        Self {
            exec: None,
            args: Vec::new(),
            on_failure: OnFailure::Stop,
            max_restarts: 3,
        }
    }
}

/// Roles that can be restarted: not the plant (it owns simulated time and
/// the truth) and not the recorder (it owns the log).
pub const RESTARTABLE: [&str; 5] = ["gyro", "horizon", "sun", "estimator", "controller"];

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
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeCfg {
    /// Zenoh key prefix of the run: two runs on one Zenoh network need
    /// different keys. Default `atitude/<scenario name>`.
    pub key: Option<String>,
    /// Zenoh multicast scouting (finds peers on the LAN without `connect`;
    /// a host still needs a `listen` endpoint to be reachable).
    pub multicast_scouting: bool,
}

/// Who publishes each topic and who reads it: what decides which topics
/// cross between hosts. `*` = every role but the plant.
pub const FLOWS: [(&str, &str, &[&str]); 9] = [
    (
        "atitude/truth",
        "plant",
        &["gyro", "horizon", "sun", "recorder"],
    ),
    ("atitude/gyro", "gyro", &["estimator", "recorder"]),
    ("atitude/gyro_truth", "gyro", &["recorder"]),
    ("atitude/horizon", "horizon", &["estimator", "recorder"]),
    ("atitude/sun", "sun", &["estimator", "recorder"]),
    ("atitude/estimate", "estimator", &["controller", "recorder"]),
    ("atitude/command", "controller", &["plant", "recorder"]),
    ("atitude/ready", "*", &["plant"]),
    ("atitude/progress", "recorder", &["plant"]),
];

/// The topics a host's bridge carries.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Crossing {
    /// Published here, read on another host.
    pub outbound: Vec<&'static str>,
    /// Published on another host, read here.
    pub inbound: Vec<&'static str>,
}

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Short name (default: the file stem).
    pub name: String,
    /// What this scenario is for.
    pub description: String,
    /// Master seed; each component's stream is derived from it and its name.
    pub seed: u64,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Clock mode.
    pub clock: Clock,
    pub orbit: params::Orbit,
    pub spacecraft: params::Spacecraft,
    pub disturbance: params::Disturbance,
    pub initial: params::Initial,
    pub plant: params::Plant,
    pub gyro: params::Gyro,
    pub horizon: params::Horizon,
    pub sun: params::Sun,
    pub estimator: params::Estimator,
    pub controller: params::Controller,
    pub summary: SummaryCfg,
    pub open_loop: Option<OpenLoop>,
    pub runtime: RuntimeCfg,
    /// Executable per role, for `atitude run`.
    pub roles: BTreeMap<String, Role>,
    /// Injected faults (`[[faults]]`, docs/reliability.md).
    pub faults: Vec<atitude_model::faults::Fault>,
    /// Hosts of a loop that spans machines (empty: one host).
    pub hosts: BTreeMap<String, Host>,
    /// The Zenoh bridge between hosts.
    pub bridge: BridgeCfg,
    /// Directory of the scenario file (for relative paths); not a key.
    #[serde(skip)]
    pub base_dir: PathBuf,
}

impl Default for Scenario {
    fn default() -> Self {
        let p = Params::default();
        Self {
            name: "baseline".into(),
            description: String::new(),
            seed: 1,
            duration_s: 1500.0,
            clock: Clock::Lockstep,
            orbit: p.orbit,
            spacecraft: p.spacecraft,
            disturbance: p.disturbance,
            initial: p.initial,
            plant: p.plant,
            gyro: p.gyro,
            horizon: p.horizon,
            sun: p.sun,
            estimator: p.estimator,
            controller: p.controller,
            summary: SummaryCfg::default(),
            open_loop: None,
            runtime: RuntimeCfg::default(),
            roles: BTreeMap::new(),
            faults: Vec::new(),
            hosts: BTreeMap::new(),
            bridge: BridgeCfg::default(),
            base_dir: PathBuf::from("."),
        }
    }
}

/// Why a scenario could not be loaded. Every variant names the file; the
/// parse and value errors also the key and the line.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}:{line}: {source}")]
    Value {
        path: PathBuf,
        line: usize,
        source: ParamError,
    },
}

/// The roles of the loop, in start order.
pub const ROLES: [&str; 7] = [
    "recorder",
    "plant",
    "gyro",
    "horizon",
    "sun",
    "estimator",
    "controller",
];

impl Scenario {
    /// Read and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parse and validate scenario text; `path` is used in messages and for
    /// relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let mut sc: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.to_owned(),
            message: e.to_string().trim_end().replace('\n', "\n  "),
        })?;
        if sc.name.is_empty() || sc.name == "baseline" && !text.contains("name") {
            sc.name = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scenario".into());
        }
        sc.base_dir = path.parent().map(Path::to_owned).unwrap_or_default();
        sc.validate().map_err(|source| ScenarioError::Value {
            path: path.to_owned(),
            line: find_line(text, &source.key),
            source,
        })?;
        Ok(sc)
    }

    /// The model parameters.
    pub fn params(&self) -> Params {
        Params {
            orbit: self.orbit.clone(),
            spacecraft: self.spacecraft.clone(),
            disturbance: self.disturbance.clone(),
            initial: self.initial.clone(),
            plant: self.plant.clone(),
            gyro: self.gyro.clone(),
            horizon: self.horizon.clone(),
            sun: self.sun.clone(),
            estimator: self.estimator.clone(),
            controller: self.controller.clone(),
            faults: self.faults.clone(),
        }
    }

    /// Number of base steps in the run.
    pub fn n_steps(&self) -> u64 {
        (self.duration_s * self.plant.rate_hz).round() as u64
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
    /// P: downstream above upstream, so that a message is taken up as soon
    /// as it is published, and the plant, which owns time, above all. `None`
    /// for the default policy (lockstep, no priority set, the recorder, the
    /// bridge, any other role).
    pub fn role_priority(&self, role: &str) -> Option<i32> {
        let p = self.runtime.realtime_priority?;
        if self.clock != Clock::Realtime {
            return None;
        }
        match role {
            "plant" => Some(p),
            "controller" => Some(p - 1),
            "estimator" => Some(p - 2),
            "gyro" | "horizon" | "sun" => Some(p - 3),
            _ => None,
        }
    }

    /// Base steps per control period (1 in open loop: the profile is
    /// sampled at every step).
    pub fn ctl_steps(&self) -> u64 {
        if self.open_loop.is_some() {
            1
        } else {
            ((self.controller.period_s * 1e9).round() as u64 / self.params().base_step_ns()).max(1)
        }
    }

    /// Check every value.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |key: &str, v: String, reason: &str| ParamError {
            key: key.into(),
            value: v,
            reason: reason.into(),
        };
        for (i, f) in self.faults.iter().enumerate() {
            if let atitude_model::faults::Fault::Kill { role, .. }
            | atitude_model::faults::Fault::Hang { role, .. } = f
                && !ROLES.contains(&role.as_str())
            {
                return Err(bad(
                    &format!("faults[{i}].role"),
                    role.clone(),
                    &format!("not a role of the loop ({})", ROLES.join(", ")),
                ));
            }
            if let atitude_model::faults::Fault::Delay { delay_ms, .. } = f
                && *delay_ms >= 1e3 * self.runtime.timeout_s
            {
                return Err(bad(
                    &format!("faults[{i}].delay_ms"),
                    format!("{delay_ms}"),
                    &format!(
                        "must be shorter than runtime.timeout_s ({} s), or the role waiting for the topic times out",
                        self.runtime.timeout_s
                    ),
                ));
            }
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 1e7) {
            return Err(bad(
                "duration_s",
                format!("{}", self.duration_s),
                "must be between 0 and 1e7 s",
            ));
        }
        self.params().validate()?;
        let s = &self.summary;
        if !(s.steady_state_start_s.is_finite() && s.steady_state_start_s >= 0.0) {
            return Err(bad(
                "summary.steady_state_start_s",
                format!("{}", s.steady_state_start_s),
                "must be >= 0 s",
            ));
        }
        let rt = &self.runtime;
        for (key, v) in [
            ("runtime.timeout_s", rt.timeout_s),
            ("runtime.startup_timeout_s", rt.startup_timeout_s),
        ] {
            if !(v.is_finite() && (0.01..=3600.0).contains(&v)) {
                return Err(bad(key, format!("{v}"), "must be between 0.01 and 3600 s"));
            }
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
        if rt.recorder_lag_periods == 0 {
            return Err(bad(
                "runtime.recorder_lag_periods",
                "0".into(),
                "must be at least 1",
            ));
        }
        for (r, role) in &self.roles {
            if !ROLES.contains(&r.as_str()) {
                return Err(bad(
                    &format!("roles.{r}"),
                    r.clone(),
                    &format!("unknown role; roles are {}", ROLES.join(", ")),
                ));
            }
            if role.on_failure == OnFailure::Restart {
                let key = format!("roles.{r}.on_failure");
                if !RESTARTABLE.contains(&r.as_str()) {
                    return Err(bad(
                        &key,
                        "restart".into(),
                        &format!(
                            "only {} can be restarted (the plant owns time, the recorder the log)",
                            RESTARTABLE.join(", ")
                        ),
                    ));
                }
                if self.clock != Clock::Realtime {
                    return Err(bad(
                        &key,
                        "restart".into(),
                        "needs clock = \"realtime\": in lockstep the loop waits for the dead role's step, which a new process cannot give",
                    ));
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
        self.validate_hosts()
    }

    /// The host that runs `role` (multi-host scenarios).
    pub fn host_of(&self, role: &str) -> Option<&str> {
        self.hosts
            .iter()
            .find(|(_, h)| h.roles.iter().any(|r| r == role))
            .map(|(n, _)| n.as_str())
    }

    /// The host of the plant and the recorder: it writes the run folder.
    pub fn primary_host(&self) -> Option<&str> {
        self.host_of("plant")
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
            format!("atitude/{name}")
        })
    }

    /// The topics the bridge of `host` carries out and in.
    pub fn crossing(&self, host: &str) -> Crossing {
        let here = |role: &str| self.host_of(role) == Some(host);
        let publishers = |p: &'static str| -> Vec<&'static str> {
            if p == "*" {
                ROLES.iter().copied().filter(|r| *r != "plant").collect()
            } else {
                vec![p]
            }
        };
        let mut c = Crossing::default();
        for (topic, publisher, readers) in FLOWS {
            let pubs = publishers(publisher);
            let out = pubs.iter().any(|p| here(p)) && readers.iter().any(|r| !here(r));
            let inb = pubs.iter().any(|p| !here(p)) && readers.iter().any(|r| here(r));
            if out {
                c.outbound.push(topic);
            }
            if inb {
                c.inbound.push(topic);
            }
        }
        c
    }

    fn validate_hosts(&self) -> Result<(), ParamError> {
        if self.hosts.is_empty() {
            return Ok(());
        }
        let bad = |key: &str, v: String, reason: &str| ParamError {
            key: key.into(),
            value: v,
            reason: reason.into(),
        };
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
                if !ROLES.contains(&r.as_str()) {
                    return Err(bad(
                        &format!("hosts.{name}.roles"),
                        r.clone(),
                        &format!("not a role of the loop ({})", ROLES.join(", ")),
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
        if let Some(r) = ROLES.iter().find(|r| self.host_of(r).is_none()) {
            return Err(bad(
                "hosts",
                r.to_string(),
                &format!("role `{r}` is on no host: list every role under one [hosts.<name>]"),
            ));
        }
        if self.host_of("recorder") != self.primary_host() {
            return Err(bad(
                "hosts",
                "recorder".into(),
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
        let primary = self.primary_host().unwrap_or_default();
        for (i, f) in self.faults.iter().enumerate() {
            if let atitude_model::faults::Fault::Kill { role, .. }
            | atitude_model::faults::Fault::Hang { role, .. } = f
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

    /// Override the seed, duration.
    pub fn with_overrides(
        mut self,
        seed: Option<u64>,
        duration_s: Option<f64>,
    ) -> Result<Self, ParamError> {
        if let Some(s) = seed {
            self.seed = s;
        }
        if let Some(d) = duration_s {
            self.duration_s = d;
        }
        self.validate()?;
        Ok(self)
    }
}

/// The 1-based line of a dotted key (`section.key` or `key`) in TOML text,
/// or 0 if not found (the value came from a default).
pub fn find_line(text: &str, dotted: &str) -> usize {
    let key = dotted.split('[').next().unwrap_or(dotted);
    let (section, leaf) = match key.rsplit_once('.') {
        Some((s, l)) => (s, l),
        None => ("", key),
    };
    let mut current = String::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.starts_with('[') {
            current = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            continue;
        }
        let Some((k, _)) = l.split_once('=') else {
            continue;
        };
        let k = k.trim();
        if (current == section && k == leaf) || (current.is_empty() && k == key) {
            return i + 1;
        }
    }
    0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(t: &str) -> Result<Scenario, ScenarioError> {
        Scenario::parse(t, Path::new("test.toml"))
    }

    const TWO_HOSTS: &str = "[hosts.sim]\nroles = [\"recorder\", \"plant\", \"gyro\", \"horizon\", \"sun\"]\nlisten = [\"tcp/127.0.0.1:7447\"]\n[hosts.fsw]\nroles = [\"estimator\", \"controller\"]\nconnect = [\"tcp/127.0.0.1:7447\"]\n";

    #[test]
    fn the_topics_that_cross_follow_the_roles() {
        let s = parse(TWO_HOSTS).unwrap();
        let sim = s.crossing("sim");
        assert_eq!(
            sim.outbound,
            ["atitude/gyro", "atitude/horizon", "atitude/sun"]
        );
        assert_eq!(
            sim.inbound,
            ["atitude/estimate", "atitude/command", "atitude/ready"]
        );
        let fsw = s.crossing("fsw");
        assert_eq!(fsw.outbound, sim.inbound);
        assert_eq!(fsw.inbound, sim.outbound);
        assert_eq!(s.primary_host(), Some("sim"));
        assert_eq!(s.bridge_key(), "atitude/test");
        // the gyro on the flight computer: truth crosses, the gyro does not
        let t = TWO_HOSTS
            .replace("\"gyro\", \"horizon\"", "\"horizon\"")
            .replace("[\"estimator\"", "[\"gyro\", \"estimator\"");
        let s = parse(&t).unwrap();
        assert_eq!(
            s.crossing("sim").outbound,
            ["atitude/truth", "atitude/horizon", "atitude/sun"]
        );
        assert_eq!(
            s.crossing("sim").inbound,
            [
                "atitude/gyro",
                "atitude/gyro_truth",
                "atitude/estimate",
                "atitude/command",
                "atitude/ready"
            ]
        );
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
        let got: Vec<_> = ROLES.iter().map(|r| (*r, s.role_priority(r))).collect();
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
        assert_eq!(s.role_priority("bridge"), None);
        let plain = parse("clock = \"realtime\"\n").unwrap();
        assert_eq!(plain.role_priority("plant"), None);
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
    fn empty_file_is_the_baseline() {
        let s = parse("").unwrap();
        assert_eq!(s.params(), Params::default());
        assert_eq!(s.name, "test");
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let e = parse("seed = 3\n[gyro]\narw = 1e-6\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("test.toml"), "{e}");
        assert!(e.contains("line 3"), "{e}");
        assert!(e.contains("arw"), "{e}");
    }

    #[test]
    fn out_of_range_value_is_named_with_its_line() {
        let e = parse("seed = 3\n\n[controller]\nperiod_s = -1.0\n").unwrap_err();
        match &e {
            ScenarioError::Value { line, source, .. } => {
                assert_eq!(*line, 4);
                assert_eq!(source.key, "controller.period_s");
            }
            other => panic!("{other}"),
        }
        assert!(
            e.to_string()
                .starts_with("test.toml:4: controller.period_s = -1"),
            "{e}"
        );
    }

    #[test]
    fn restart_policy_needs_realtime_and_a_restartable_role() {
        let e = parse("seed = 3\n\n[roles.gyro]\non_failure = \"restart\"\n").unwrap_err();
        match &e {
            ScenarioError::Value { line, source, .. } => {
                assert_eq!(*line, 4, "{e}");
                assert_eq!(source.key, "roles.gyro.on_failure");
                assert!(source.reason.contains("realtime"), "{e}");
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

    #[test]
    fn wrong_type_is_a_parse_error() {
        let e = parse("[horizon]\nnoise_deg = \"0.1 deg\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2"), "{e}");
    }
}
