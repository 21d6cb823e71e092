//! `cargo bench --workspace --bench rejoin [-- --repeat R]`: restart in
//! lockstep (issue 22, point 1). For each role but the recorder, a SIGKILL
//! at 300 s of a 1000 s run and at 6000 s of a 7000 s run, each
//! `on_failure = "restart"`, R times (default 3): the recovery time the
//! launcher reports (from the death until the loop is past the step where
//! it had stalled without the role), the new process's wait for the
//! recorder and its read of the log, and whether trajectory.csv is
//! byte-identical to `atitude sim` of the same scenario
//! (docs/reliability.md).

use std::path::Path;

#[path = "../../../tests/common/mod.rs"]
mod common;

const ROLES: [&str; 6] = ["plant", "gyro", "horizon", "sun", "estimator", "controller"];

fn scenario(dir: &Path, role: &str, duration_s: f64, at_s: f64) -> std::path::PathBuf {
    let p = dir.join(format!("{role}-{at_s}.toml"));
    std::fs::write(
        &p,
        format!(
            "name = \"rejoin-{role}\"\nseed = 101\nduration_s = {duration_s:.1}\n[roles.{role}]\non_failure = \"restart\"\n\
             [[faults]]\nkind = \"kill\"\nrole = \"{role}\"\nat_s = {at_s:.1}\n"
        ),
    )
    .expect("scenario");
    p
}

/// `key=value` of the role log's rejoin line.
fn logged(log: &str, key: &str) -> f64 {
    log.lines()
        .find(|l| l.contains("rejoining the run"))
        .and_then(|l| l.split(&format!("{key}=")).nth(1))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

fn main() {
    let repeat = common::arg("--repeat").unwrap_or(3) as usize;
    let dir = std::env::temp_dir().join(format!("atitude-bench-rejoin-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    println!(
        "| killed | at / of (s) | records replayed | wait for the recorder (ms) | log read (ms) | recovery (s), each run | byte-identical to sim |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (duration, at) in [(1000.0, 300.0), (7000.0, 6000.0)] {
        let sim_sc = scenario(&dir, "gyro", duration, at);
        let (o, _) = common::on_scenario("sim", &sim_sc, &dir.join("sim"));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let want = std::fs::read(dir.join("sim/trajectory.csv")).expect("trajectory");
        for role in ROLES {
            let sc = scenario(&dir, role, duration, at);
            let mut rec = Vec::new();
            let (mut records, mut wait, mut read) = (0.0, 0.0, 0.0);
            let mut same = 0;
            for i in 0..repeat {
                let out = dir.join(format!("{role}-{at}-{i}"));
                let (o, _) = common::on_scenario("run", &sc, &out);
                if !o.status.success() {
                    rec.push(format!(
                        "failed: {}",
                        String::from_utf8_lossy(&o.stderr).trim()
                    ));
                    continue;
                }
                let v = common::json(&out.join("summary.json"));
                let r = v["restarts"][0]["recovery_s"].as_f64().unwrap_or(f64::NAN);
                rec.push(format!("{r:.3}"));
                let log = std::fs::read_to_string(out.join(format!("logs/{role}.log")))
                    .unwrap_or_default();
                records = logged(&log, "records");
                wait = logged(&log, "waited_ms");
                read = logged(&log, "read_ms");
                same +=
                    (std::fs::read(out.join("trajectory.csv")).ok() == Some(want.clone())) as usize;
                let _ = std::fs::remove_dir_all(&out);
            }
            println!(
                "| {role} | {at:.0} / {duration:.0} | {records:.0} | {wait:.1} | {read:.0} | {} | {same} of {repeat} |",
                rec.join(", ")
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
