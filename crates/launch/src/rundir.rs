//! The folder of a run and its files (docs/architecture.md §5).

use std::path::{Path, PathBuf};

/// The folder of a run.
#[derive(Debug, Clone)]
pub struct RunDir {
    pub dir: PathBuf,
}

impl RunDir {
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_owned(),
        }
    }
    /// The recorder's log.
    pub fn log(&self) -> PathBuf {
        self.dir.join("flight.mcap")
    }
    /// The recorder's log as it was cut (a crash), kept beside the
    /// repaired `flight.mcap`.
    pub fn cut_log(&self) -> PathBuf {
        atitude_runtime::log::cut_path(&self.log())
    }
    /// The scenario as every process reads it.
    pub fn scenario(&self) -> PathBuf {
        self.dir.join("scenario.toml")
    }
    /// The folder of the process logs.
    pub fn logs(&self) -> PathBuf {
        self.dir.join("logs")
    }
    /// The stdout and stderr of `role`'s process.
    pub fn process_log(&self, role: &str) -> PathBuf {
        self.logs().join(format!("{role}.log"))
    }
    /// What the live viewer sent and dropped (`atitude run --live`).
    pub fn viewer_stats(&self) -> PathBuf {
        self.dir.join("viewer.json")
    }
    /// The bridge's latency across hosts (multi-host runs).
    pub fn bridge_latency(&self) -> PathBuf {
        self.logs().join("bridge-latency.json")
    }
    /// Every line the launcher said during the run (exits, restarts,
    /// injected faults, cleanups), as it said them.
    pub fn events(&self) -> PathBuf {
        self.dir.join("events.log")
    }
}
