//! `cargo bench --workspace --bench telemetry`: the size of one orbit's
//! flight log and the time of the whole `atitude run` of it (nominal,
//! lockstep), where that time goes, against the targets of issue 20:
//!
//! - `flight.mcap` at most a third of the `record.log` the same run wrote
//!   before (69.0 MB, measured with the bincode log of the previous
//!   release on this machine);
//! - the whole command at least as fast as Basilisk's one-orbit
//!   `ExecuteSimulation` on this machine: 5 200 simulated s per wall s, as
//!   measured there (no Basilisk install in this bench: its wheels are not
//!   on the registries this machine reaches).
//!
//! Phases come from the launcher's debug lines (`ATITUDE_LOG=
//! info,atitude_launch=debug`); the loop's own time from the plant's log
//! line.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

const ORBIT_S: f64 = 6180.0;
const REPEATS: usize = 3;
/// `record.log` of one orbit of the nominal loop before the MCAP log, bytes.
const RECORD_LOG_BYTES: f64 = 69.0e6;
/// Basilisk's one-orbit `ExecuteSimulation` on this machine, sim s / wall s.
const BASILISK_SIM_S_PER_WALL_S: f64 = 5200.0;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One `atitude run` of an orbit: (whole wall s, loop wall s, phases (name,
/// s) from the launcher, flight.mcap bytes, trajectory.csv bytes).
fn once(dir: &Path, i: usize) -> (f64, f64, Vec<(String, f64)>, u64, u64) {
    let sc = dir.join("orbit.toml");
    std::fs::write(
        &sc,
        format!("name = \"nominal\"\nseed = 101\nduration_s = {ORBIT_S}\n"),
    )
    .expect("scenario");
    let out = dir.join(format!("run{i}"));
    let t0 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_atitude"))
        .arg("run")
        .arg(&sc)
        .arg("--out")
        .arg(&out)
        .env("ATITUDE_LOG", "info,atitude_launch=debug")
        .output()
        .expect("atitude run");
    let wall = t0.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plant = std::fs::read_to_string(out.join("logs/plant.log")).expect("plant log");
    let rate: f64 = plant
        .split("sim_s_per_wall_s=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .expect("the plant reports its loop rate");
    let stderr = String::from_utf8_lossy(&o.stderr);
    let phases = [
        "log read",
        "log compacted",
        "summary and trajectory",
        "latency",
        "report",
    ]
    .iter()
    .filter_map(|name| {
        // `2026-…Z DEBUG log read s=0.26`
        let tag = format!(" DEBUG {name} s=");
        let line = stderr.lines().find(|l| l.contains(&tag))?;
        let s = line
            .split(&tag)
            .nth(1)?
            .split_whitespace()
            .next()?
            .parse()
            .ok()?;
        Some((name.to_string(), s))
    })
    .collect();
    let size = |f: &str| std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
    (
        wall,
        ORBIT_S / rate,
        phases,
        size("flight.mcap"),
        size("trajectory.csv"),
    )
}

fn main() {
    let dir = std::env::temp_dir().join(format!("atitude-bench-telemetry-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("bench dir");
    let runs: Vec<_> = (0..REPEATS).map(|i| once(&dir, i)).collect();
    let wall = median(runs.iter().map(|r| r.0).collect());
    let loop_s = median(runs.iter().map(|r| r.1).collect());
    let mcap = runs[0].3 as f64;
    let csv = runs[0].4 as f64;
    println!("one orbit ({ORBIT_S} s) of the nominal loop, lockstep, median of {REPEATS}");
    println!();
    println!("| what | value | target | met |");
    println!("|---|---:|---:|:---:|");
    println!(
        "| flight.mcap | {:.1} MB ({:.0} % of record.log's {:.1} MB) | ≤ {:.1} MB (a third) | {} |",
        mcap / 1e6,
        100.0 * mcap / RECORD_LOG_BYTES,
        RECORD_LOG_BYTES / 1e6,
        RECORD_LOG_BYTES / 3e6,
        if mcap <= RECORD_LOG_BYTES / 3.0 {
            "yes"
        } else {
            "no"
        }
    );
    println!("| trajectory.csv | {:.1} MB | — | |", csv / 1e6);
    println!(
        "| whole `atitude run` | {wall:.2} s ({:.0} sim s / wall s) | ≤ {:.2} s ({BASILISK_SIM_S_PER_WALL_S:.0}, Basilisk) | {} |",
        ORBIT_S / wall,
        ORBIT_S / BASILISK_SIM_S_PER_WALL_S,
        if ORBIT_S / wall >= BASILISK_SIM_S_PER_WALL_S {
            "yes"
        } else {
            "no"
        }
    );
    println!(
        "| the loop alone (seven processes) | {loop_s:.2} s ({:.0} sim s / wall s) | | |",
        ORBIT_S / loop_s
    );
    println!();
    println!("where the rest goes (the launcher, median):");
    println!();
    println!("| phase | s |");
    println!("|---|---:|");
    // a phase the launcher did not report counts as 0
    let phase = |name: &str| {
        let v: Vec<f64> = runs
            .iter()
            .filter_map(|r| r.2.iter().find(|p| p.0 == name).map(|p| p.1))
            .collect();
        if v.is_empty() { 0.0 } else { median(v) }
    };
    let (read, compact, summary, latency) = (
        phase("log read"),
        phase("log compacted"),
        phase("summary and trajectory"),
        phase("latency"),
    );
    println!("| the loop (seven processes) | {loop_s:.2} |");
    println!("| reading flight.mcap | {read:.2} |");
    println!("| compacting it (zstd, derived channels), beside the next three | {compact:.2} |");
    println!("| summary and trajectory.csv | {summary:.2} |");
    println!("| latency analysis | {latency:.2} |");
    let report = phase("report");
    println!("| report.md and its 9 plots | {report:.2} |");
    println!(
        "| start-up and shutdown of the processes, the rest | {:.2} |",
        wall - loop_s - read - compact.max(summary + latency + report)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
