//! Helpers shared by the workspace-level tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use atitude_sim::summary::Summary;
use atitude_sim::{Accumulator, Components, Scenario};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("repository root")
}

/// Load a shipped scenario by its path relative to the root.
pub fn scenario(rel: &str) -> Scenario {
    Scenario::load(&root().join(rel)).unwrap_or_else(|e| panic!("{e}"))
}

/// Run a scenario in process for each seed and pool the statistics.
pub fn pooled(sc: &Scenario, seeds: impl IntoIterator<Item = u64>) -> (Summary, Vec<Summary>) {
    let mut pool: Option<Accumulator> = None;
    let mut each = Vec::new();
    for seed in seeds {
        let mut s = sc.clone();
        s.seed = seed;
        let mut c = Components::new(&s).expect("components");
        let mut acc = Accumulator::new(&s.summary, s.n_steps() as usize + 1);
        atitude_sim::run(&mut c, s.n_steps(), &mut acc);
        each.push(acc.clone().summary());
        match &mut pool {
            None => pool = Some(acc),
            Some(p) => p.merge(&acc),
        }
    }
    (pool.expect("at least one seed").summary(), each)
}

/// Processes still running whose command line mentions `needle`.
pub fn processes_mentioning(needle: &str) -> Vec<(u32, String)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(needle) && pid != std::process::id() && !cmd.contains("multiprocess-") {
                v.push((pid, cmd));
            }
        }
    }
    v
}

/// iceoryx2 files of the domain a launcher with this pid created.
pub fn leftovers(launcher_pid: u32) -> Vec<String> {
    let prefix = format!("at{launcher_pid}x");
    let mut v: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.retain(|n| n.starts_with(&prefix));
    if let Ok(rd) = std::fs::read_dir(atitude_runtime::domain::ROOT_BASE) {
        v.extend(
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix)),
        );
    }
    v
}
