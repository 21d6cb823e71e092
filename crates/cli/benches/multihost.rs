//! `cargo bench --workspace --bench multihost` (after `cargo build --release
//! --workspace --bins`, which builds `atitude-bridge`): the loop on one host
//! next to the same loop split over two hosts (two iceoryx2 domains joined
//! only by Zenoh on TCP loopback), in one run:
//!
//! - lockstep: simulated seconds per wall second, median of 3;
//! - realtime: per-hop and end-to-end latency percentiles, plant period
//!   jitter, deadline misses, and the bridge hops alone (receive time on
//!   one side − publish time on the other: one clock, since both "hosts"
//!   are this machine).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use serde_json::Value;

// the bridges' TCP port, as in tests/multihost.rs
#[path = "../../../tests/common/port.rs"]
mod port;
use port::free_port;

const LOCKSTEP_S: f64 = 3000.0;
const REPEATS: usize = 3;
const REALTIME_S: f64 = 1000.0;
const PACE: f64 = 50.0;

fn atitude() -> Command {
    Command::new(env!("CARGO_BIN_EXE_atitude"))
}

/// The scenario: nominal, one host or two, lockstep or realtime.
fn scenario(dir: &Path, name: &str, two_hosts: bool, realtime: bool, duration_s: f64) -> PathBuf {
    let mut s = format!(
        "name = \"{name}\"\nseed = 101\nduration_s = {duration_s}\n[controller]\nlaw = \"C\"\nperiod_s = 1.0\nrho = 1.0\n"
    );
    if realtime {
        s = format!("clock = \"realtime\"\n{s}[runtime]\npace = {PACE}\n");
    }
    if two_hosts {
        let port = free_port();
        s += &format!(
            "[hosts.sim]\nroles = [\"recorder\", \"plant\", \"gyro\", \"horizon\", \"sun\"]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n\
             [hosts.fsw]\nroles = [\"estimator\", \"controller\"]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n\
             [bridge]\nkey = \"atitude-bench/{}/{name}\"\n",
            std::process::id()
        );
    }
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, s).expect("scenario written");
    p
}

fn start(sc: &Path, out: &Path, host: Option<&str>) -> Child {
    let mut c = atitude();
    c.arg("run").arg(sc).arg("--out").arg(out);
    if let Some(h) = host {
        c.args(["--host", h]);
    }
    c.stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("atitude run")
}

fn wait(c: Child, what: &str) {
    let o = c.wait_with_output().expect("atitude run ends");
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Run one host or both; the run folder of the plant's host.
fn run(dir: &Path, sc: &Path, name: &str, two_hosts: bool) -> PathBuf {
    let out = dir.join(name);
    let _ = std::fs::remove_dir_all(&out);
    if two_hosts {
        let fsw = start(sc, &out.join("fsw"), Some("fsw"));
        let sim = start(sc, &out.join("sim"), Some("sim"));
        wait(sim, "host sim");
        wait(fsw, "host fsw");
        out.join("sim")
    } else {
        wait(start(sc, &out, None), "one host");
        out
    }
}

/// The plant's loop rate, from its log line.
fn loop_rate(run: &Path) -> f64 {
    let log = std::fs::read_to_string(run.join("logs/plant.log")).expect("plant log");
    log.split("sim_s_per_wall_s=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse::<f64>().ok())
        .expect("the plant reports its loop rate")
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn latency(run: &Path) -> Value {
    let o = atitude()
        .arg("latency")
        .arg(run)
        .arg("--json")
        .output()
        .expect("atitude latency");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("latency json")
}

fn rows(v: &Value, key: &str) -> Vec<Value> {
    v[key].as_array().cloned().unwrap_or_default()
}

fn cell(r: Option<&Value>) -> String {
    match r {
        Some(r) => format!(
            "{:>8.0} {:>8.0} {:>8.0} {:>8.0}",
            r["p50_us"].as_f64().unwrap_or(f64::NAN),
            r["p90_us"].as_f64().unwrap_or(f64::NAN),
            r["p99_us"].as_f64().unwrap_or(f64::NAN),
            r["max_us"].as_f64().unwrap_or(f64::NAN)
        ),
        None => format!("{:>35}", "—"),
    }
}

fn side_by_side(one: &Value, two: &Value, key: &str) {
    for r in rows(one, key) {
        let name = r["name"].as_str().unwrap_or_default().to_string();
        let other = rows(two, key)
            .into_iter()
            .find(|x| x["name"] == name.as_str());
        println!("  {name:<42} {}   {}", cell(Some(&r)), cell(other.as_ref()));
    }
}

fn main() {
    if !Path::new(env!("CARGO_BIN_EXE_atitude"))
        .with_file_name("atitude-bridge")
        .exists()
    {
        eprintln!(
            "atitude-bridge is not built: run `cargo build --release --workspace --bins` first"
        );
        std::process::exit(2);
    }
    let dir = std::env::temp_dir().join(format!("atitude-bench-mh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");

    println!(
        "lockstep, nominal scenario, {LOCKSTEP_S} s simulated, median of {REPEATS} (plant's loop rate)"
    );
    let mut rates = [Vec::new(), Vec::new()];
    for _ in 0..REPEATS {
        for (i, two) in [false, true].into_iter().enumerate() {
            let name = if two { "ls-two" } else { "ls-one" };
            let sc = scenario(&dir, name, two, false, LOCKSTEP_S);
            rates[i].push(loop_rate(&run(&dir, &sc, name, two)));
        }
    }
    let (one, two) = (median(rates[0].clone()), median(rates[1].clone()));
    println!(
        "  {:<42} {:>12} {:>18}",
        "", "one host", "two hosts (Zenoh)"
    );
    println!(
        "  {:<42} {one:>12.0} {two:>18.0}   ({:.1}× slower)",
        "simulated s per wall s",
        one / two
    );
    println!(
        "  {:<42} {:>12.1} {:>18.1}",
        "wall µs per base step",
        1e6 * 0.1 / one,
        1e6 * 0.1 / two
    );

    println!(
        "\nrealtime, nominal scenario, pace {PACE} (base period {:.0} µs wall), {REALTIME_S} s simulated",
        0.1 / PACE * 1e6
    );
    let sc1 = scenario(&dir, "rt-one", false, true, REALTIME_S);
    let one = latency(&run(&dir, &sc1, "rt-one", false));
    let sc2 = scenario(&dir, "rt-two", true, true, REALTIME_S);
    let two_dir = run(&dir, &sc2, "rt-two", true);
    let two = latency(&two_dir);
    println!(
        "  {:<42} {:>35}   {:>35}",
        "µs", "one host: p50 p90 p99 max", "two hosts: p50 p90 p99 max"
    );
    side_by_side(&one, &two, "hops");
    side_by_side(&one, &two, "end_to_end");
    side_by_side(&one, &two, "jitter");
    let misses = |v: &Value| -> String {
        rows(v, "deadline_misses")
            .iter()
            .map(|m| {
                format!(
                    "{} {}/{}",
                    m["component"].as_str().unwrap_or_default(),
                    m["misses"],
                    m["of"]
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!("  deadline misses, one host:  {}", misses(&one));
    println!("  deadline misses, two hosts: {}", misses(&two));
    println!("\n  the bridge hops alone (receive on one host − publish on the other), µs:");
    println!(
        "  {:<42} {:>8} {:>8} {:>8} {:>8}",
        "", "p50", "p90", "p99", "max"
    );
    for (host, run) in [
        ("fsw", two_dir.with_file_name("fsw")),
        ("sim", two_dir.clone()),
    ] {
        let j: Value = serde_json::from_str(
            &std::fs::read_to_string(run.join("logs/bridge-latency.json")).expect("bridge stats"),
        )
        .expect("json");
        for t in rows(&j, "inbound") {
            let name = format!("{} → {host}", t["topic"].as_str().unwrap_or_default());
            println!("  {name:<42} {}", cell(Some(&t)));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
