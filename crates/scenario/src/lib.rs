//! Scenario files: TOML, typed, defaults = the method.md §8 baseline,
//! unknown keys rejected, every error naming the file, the key and the
//! line.
//!
//! A scenario has two kinds of sections, kept apart here:
//! - the **physics** ([`physics`]): orbit, spacecraft, disturbances,
//!   initial state, plant, sensors, estimator, controller, open loop and
//!   the sensor faults, the same whether the loop runs in one process or
//!   in seven; and the statistics settings ([`summary`]);
//! - the **deployment** ([`deployment`]): the clock, `[runtime]`,
//!   `[roles.*]`, `[hosts.*]`, `[bridge]` and the process faults (kill,
//!   hang, delay), checked against the loop's graph
//!   ([`atitude_msgs::graph`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use atitude_model::params::{self, ParamError, Params};
use serde::{Deserialize, Serialize};

pub mod deployment;
pub mod physics;
pub mod summary;

pub use deployment::{
    BridgeCfg, Clock, Crossing, Host, OWN_EXIT_CODES, OnFailure, RoleCfg, RuntimeCfg,
};
pub use physics::OpenLoop;
pub use summary::SummaryCfg;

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
    /// How each role is played in `atitude run` (`[roles.<name>]`).
    pub roles: BTreeMap<String, RoleCfg>,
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

    /// Check every value: the physics and the statistics settings, then
    /// the deployment against the loop's graph (the shipped roles and the
    /// scenario's own, [`Scenario::graph`]).
    pub fn validate(&self) -> Result<(), ParamError> {
        self.validate_physics()?;
        self.summary.validate()?;
        self.validate_deployment(&self.graph()?)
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

impl Scenario {
    /// The scenario as the processes of a run read it (`scenario.toml` of
    /// the run folder): overrides applied, every path absolute.
    pub fn resolved_toml(&self) -> Result<String, toml::ser::Error> {
        let mut sc = self.clone();
        if let Some(ol) = &mut sc.open_loop {
            ol.torque_profile = self.absolute(&ol.torque_profile);
        }
        for role in sc.roles.values_mut() {
            if let Some(exe) = &role.exec
                && exe.components().count() > 1
            {
                role.exec = Some(self.absolute(exe));
            }
        }
        toml::to_string(&sc)
    }

    /// `p` made absolute against the scenario file's folder.
    pub fn absolute(&self, p: &Path) -> PathBuf {
        let joined = if p.is_absolute() {
            p.to_owned()
        } else {
            self.base_dir.join(p)
        };
        joined.canonicalize().unwrap_or(joined)
    }
}

/// A value error of `key` (`section.key`): its value and why it is wrong.
pub(crate) fn bad(key: &str, value: String, reason: &str) -> ParamError {
    ParamError {
        key: key.into(),
        value,
        reason: reason.into(),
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

    pub(crate) fn parse(t: &str) -> Result<Scenario, ScenarioError> {
        Scenario::parse(t, Path::new("test.toml"))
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
    fn wrong_type_is_a_parse_error() {
        let e = parse("[horizon]\nnoise_deg = \"0.1 deg\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2"), "{e}");
    }
}
