//! Helpers shared by the workspace-level tests.
#![allow(dead_code)]

pub mod port;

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

/// A fresh scratch folder for test `name` of this process.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atitude-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch");
    d
}

/// Run `atitude ARGS` to its end: its output, and the pid it ran as (the
/// name of the iceoryx2 domain it made, for [`leftovers`]).
pub fn atitude_cmd(args: &[&str]) -> (std::process::Output, u32) {
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_atitude"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("atitude");
    let pid = child.id();
    (child.wait_with_output().expect("ends"), pid)
}

/// `atitude run SCENARIO --out OUT`, which must succeed: its stdout and pid.
pub fn run_ok(scenario: &Path, out: &Path) -> (String, u32) {
    let (o, pid) = atitude_cmd(&[
        "run",
        scenario.to_str().expect("utf-8 path"),
        "--out",
        out.to_str().expect("utf-8 path"),
    ]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "atitude run {}:\n{text}\n{}",
        scenario.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    (text, pid)
}

/// A JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("json file")).expect("valid json")
}

/// No iceoryx2 file of the launcher `pid` and no process mentioning `out`
/// is left.
pub fn nothing_left(pid: u32, out: &Path) {
    assert!(
        leftovers(pid).is_empty(),
        "iceoryx2 files left: {:?}",
        leftovers(pid)
    );
    let procs = processes_mentioning(&out.to_string_lossy());
    assert!(procs.is_empty(), "processes left: {procs:?}");
}
