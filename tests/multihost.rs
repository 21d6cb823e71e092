//! The loop across two hosts, on one machine: two launchers, each with its
//! own iceoryx2 domain (standing for a host), joined only by their Zenoh
//! bridges over TCP loopback. Lockstep is bit for bit the in-process run; a
//! host that goes away stops the other with an error naming it; nothing is
//! left behind.

mod common;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::port::free_port;
use common::{json, nothing_left, root, scratch};

/// One multi-host loop at a time: each one is six to eight processes on
/// two cores.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// The shipped two-host scenario with this test's own port and Zenoh key
/// (so parallel test runs never meet), written to `dir`. `extra` goes on
/// top; with `fsw_listens` the flight host listens and the plant's host
/// connects (the other way round from the shipped file).
fn two_hosts(dir: &Path, name: &str, extra: &str, fsw_listens: bool) -> PathBuf {
    let bridge = Path::new(env!("CARGO_BIN_EXE_atitude")).with_file_name("atitude-bridge");
    assert!(
        bridge.exists(),
        "{} is not built: run `cargo build --release --workspace --bins` first",
        bridge.display()
    );
    let mut text = std::fs::read_to_string(root().join("launch/multihost/two-hosts.toml"))
        .expect("two-hosts.toml")
        .replace("17447", &free_port().to_string());
    if fsw_listens {
        text = text
            .replace("listen =", "LISTEN =")
            .replace("connect =", "listen =")
            .replace("LISTEN =", "connect =");
    }
    let text = format!(
        "{extra}\n{text}\n[bridge]\nkey = \"atitude-test/{}/{name}\"\n",
        std::process::id()
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).expect("scenario written");
    p
}

/// A host's launcher, in a process group of its own: a test can kill the
/// whole host, and a test that fails kills it on the way out, so that no
/// process is left running.
struct Host(Option<Child>);

impl Drop for Host {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take()
            && c.try_wait().ok().flatten().is_none()
        {
            // SAFETY: kill(2) on the process group this test created.
            unsafe { libc::kill(-(c.id() as i32), libc::SIGKILL) };
            let _ = c.wait();
        }
    }
}

impl Host {
    fn id(&self) -> u32 {
        self.0.as_ref().map_or(0, Child::id)
    }
}

/// `atitude run SCENARIO --host HOST --out OUT ARGS`.
fn host(scenario: &Path, host: &str, out: &Path, args: &[&str]) -> Host {
    Host(Some(
        Command::new(env!("CARGO_BIN_EXE_atitude"))
            .arg("run")
            .arg(scenario)
            .args(["--host", host, "--out"])
            .arg(out)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .expect("atitude run starts"),
    ))
}

/// Both hosts of `sc` to their end, the flight host started first (its
/// bridge waits for the other) unless `sim_first`, each with `--duration
/// duration`: (pid, success, output) of sim, then of fsw.
fn both(
    sc: &Path,
    outs: (&Path, &Path),
    duration: &str,
    sim_first: bool,
) -> ((u32, bool, String), (u32, bool, String)) {
    let args = ["--duration", duration];
    let (sim, fsw) = if sim_first {
        let sim = host(sc, "sim", outs.0, &args);
        (sim, host(sc, "fsw", outs.1, &args))
    } else {
        let fsw = host(sc, "fsw", outs.1, &args);
        (host(sc, "sim", outs.0, &args), fsw)
    };
    (output(sim), output(fsw))
}

fn output(mut h: Host) -> (u32, bool, String) {
    let child = h.0.take().expect("a running host");
    let pid = child.id();
    let o = common::wait_or_kill(child, common::DEADLINE, "a host's atitude run");
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (pid, o.status.success(), text)
}

/// What the bridge of the host whose run folder is `out` measured of the
/// inbound `topic` (`logs/bridge-latency.json`).
fn bridge_hop(out: &Path, topic: &str) -> serde_json::Value {
    let j = json(&out.join("logs/bridge-latency.json"));
    j["inbound"]
        .as_array()
        .and_then(|v| v.iter().find(|t| t["topic"] == topic).cloned())
        .unwrap_or_else(|| panic!("no latency of {topic}: {j}"))
}

/// Acceptance (issue 8): plant and sensors on host `sim`, estimator and
/// controller on host `fsw`, 1000 s of lockstep joined only by Zenoh on
/// loopback: the trajectory equals the in-process run byte for byte, every
/// topic crossed whole both ways, and nothing is left behind.
#[test]
fn lockstep_across_two_hosts_equals_the_in_process_run() {
    let _one = serial();
    let dir = scratch("mh-lockstep");
    let sc = two_hosts(&dir, "lockstep", "", false);
    let (sim_out, fsw_out) = (dir.join("sim"), dir.join("fsw"));
    // the flight-software host first: its bridge waits for the other
    let ((sim_pid, sim_ok, sim_text), (fsw_pid, fsw_ok, fsw_text)) =
        both(&sc, (&sim_out, &fsw_out), "1000", false);
    assert!(sim_ok, "host sim failed:\n{sim_text}");
    assert!(fsw_ok, "host fsw failed:\n{fsw_text}");
    assert!(
        sim_text.contains("carries out: gyro, horizon, sun; in: estimate, command, ready"),
        "{sim_text}"
    );
    assert!(
        fsw_text.contains("carries out: estimate, command, ready; in: gyro, horizon, sun"),
        "{fsw_text}"
    );
    let (o, _) = common::atitude_cmd(&[
        "sim",
        sc.to_str().expect("utf-8"),
        "--duration",
        "1000",
        "--out",
        dir.join("ref").to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "atitude sim failed");
    let multi = std::fs::read(sim_out.join("trajectory.csv")).expect("trajectory.csv");
    let single = std::fs::read(dir.join("ref/trajectory.csv")).expect("reference trajectory");
    assert_eq!(multi.len(), single.len(), "trajectory sizes differ");
    assert!(
        multi == single,
        "the two-host trajectory differs from the in-process one"
    );
    common::assert_requirements_json(&json(&sim_out.join("summary.json")));

    // every message of every crossing topic arrived, once: 10 001 steps,
    // 1001 commands (one per 1 s control period)
    let count = |out: &Path, topic: &str| bridge_hop(out, topic)["count"].as_u64();
    for t in ["atitude/gyro", "atitude/horizon", "atitude/sun"] {
        assert_eq!(count(&fsw_out, t), Some(10_001), "{t} into fsw");
    }
    assert_eq!(count(&sim_out, "atitude/estimate"), Some(10_001));
    assert_eq!(count(&sim_out, "atitude/command"), Some(1_001));

    nothing_left(sim_pid, &sim_out);
    nothing_left(fsw_pid, &fsw_out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Realtime across the bridge (pace 50: a 2 ms base period, a 20 ms
/// control period of wall time): the requirements hold after settling,
/// every hop has latency statistics (the ones that cross include the way
/// over Zenoh), the end to end is measured for every command, and the
/// deadline-miss counts are reported (not assumed zero: 2 cores, 9
/// processes).
#[test]
fn realtime_across_two_hosts_meets_requirements_with_hop_latencies() {
    let _one = serial();
    let dir = scratch("mh-realtime");
    // the other way round: the flight host listens, the plant's host
    // connects to it and starts first
    let sc = two_hosts(&dir, "realtime", "clock = \"realtime\"", true);
    let text = std::fs::read_to_string(&sc).expect("scenario");
    std::fs::write(&sc, format!("{text}\n[runtime]\npace = 50.0\n")).expect("scenario written");
    let (sim_out, fsw_out) = (dir.join("sim"), dir.join("fsw"));
    let ((sim_pid, sim_ok, sim_text), (fsw_pid, fsw_ok, fsw_text)) =
        both(&sc, (&sim_out, &fsw_out), "700", true);
    assert!(sim_ok, "host sim failed:\n{sim_text}");
    assert!(fsw_ok, "host fsw failed:\n{fsw_text}");
    common::assert_requirements_realtime(
        &json(&sim_out.join("summary.json")),
        &fsw_out.join("logs/estimator.log"),
    );
    let (o, _) = common::atitude_cmd(&["latency", sim_out.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success());
    let l: serde_json::Value = serde_json::from_slice(&o.stdout).expect("latency json");
    let hops = l["hops"].as_array().expect("hops");
    assert_eq!(hops.len(), 8, "{l}");
    // the steps the plant's host left out of its summary (a truth, gyro or
    // estimate missing from its log): none in a run where nothing failed,
    // and said when there are
    let left_out: u64 = sim_text
        .split(" of 7001 steps lack")
        .next()
        .filter(|_| sim_text.contains(" of 7001 steps lack"))
        .and_then(|t| t.rsplit(['\n', ' ']).next())
        .map_or(0, |n| n.parse().expect("a count"));
    // the graph's hops (input → role) and the rate of what each role
    // answers with; then the command's way to the plant
    let mut rates: Vec<(String, atitude_msgs::graph::Rate)> = atitude_msgs::LOOP
        .hops()
        .into_iter()
        .map(|(i, role, o)| (format!("{} → {role}", i.short()), o.spec().rate))
        .collect();
    rates.push(("command → plant".into(), atitude_msgs::graph::Rate::Control));
    // the horizon and Sun samples the estimator dropped because they came
    // after the gyro sample of a later step: it had published that step's
    // estimate already, so those steps have no latency (output before input)
    let late = common::dropped_as_late(&fsw_out.join("logs/estimator.log"));
    // the plant takes the newest command at each tick: a command is left
    // unapplied (superseded) only when it or the plant's tick came late,
    // which the run's deadline-miss counts bound
    let misses_of = |who: &str| -> u64 {
        l["deadline_misses"]
            .as_array()
            .expect("deadline misses")
            .iter()
            .filter(|m| m["component"].as_str().is_some_and(|c| c.starts_with(who)))
            .filter_map(|m| m["misses"].as_u64())
            .sum()
    };
    let superseded = misses_of("controller") + misses_of("plant");
    for h in hops {
        // each hop has a latency for every step of the run (7001; the 1 Hz
        // commands 701; the last command, at the last step, may be left
        // unapplied by the plant) but those left out, for the estimator's
        // horizon and Sun inputs those it dropped as late, and for the
        // command's way to the plant those superseded
        let name = h["name"].as_str().unwrap_or_default();
        let rate = rates
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, r)| *r)
            .unwrap_or_else(|| panic!("hop `{name}` is not in the graph: {rates:?}"));
        let n: u64 = if rate == atitude_msgs::graph::Rate::Control {
            700
        } else {
            7001
        };
        let dropped = if name == "horizon → estimator" || name == "sun → estimator" {
            late
        } else if name == "command → plant" {
            superseded
        } else {
            0
        };
        let count = h["count"].as_u64().unwrap_or(0);
        assert!(
            count + left_out + dropped >= n && count <= n + 1,
            "{h} (left out {left_out}, dropped as late {dropped})"
        );
        assert!(h["p99_us"].as_f64().unwrap_or(f64::NAN) > 0.0, "{h}");
    }
    // the chain's latency figures are the multihost bench's (`cargo bench
    // --workspace --bench multihost`); here: measured, once per command
    let e2e = &l["end_to_end"][0];
    assert_eq!(e2e["name"], "truth → command received by the plant");
    let e2e_count = e2e["count"].as_u64().unwrap_or(0);
    assert!(
        e2e_count + left_out + superseded >= 700 && e2e_count <= 701,
        "{e2e} (left out {left_out}, superseded at most {superseded})"
    );
    assert!(e2e["p99_us"].as_f64().unwrap_or(f64::NAN) > 0.0, "{e2e}");
    let misses = l["deadline_misses"].as_array().expect("deadline misses");
    assert_eq!(misses.len(), 6, "{l}");
    // the bridges measured their own hops: every crossing topic, both ways
    for (out, topic) in [
        (&fsw_out, "atitude/gyro"),
        (&fsw_out, "atitude/horizon"),
        (&fsw_out, "atitude/sun"),
        (&sim_out, "atitude/estimate"),
        (&sim_out, "atitude/command"),
    ] {
        // every message published crossed, or is counted lost (a gap in
        // its sequence): 7001 per step topic, 701 commands
        let t = bridge_hop(out, topic);
        let n: u64 = if topic.ends_with("command") {
            701
        } else {
            7001
        };
        let (count, lost) = (
            t["count"].as_u64().unwrap_or(0),
            t["lost"].as_u64().unwrap_or(0),
        );
        assert_eq!(count + lost, n, "{t}");
        assert!(t["p50_us"].as_f64().unwrap_or(0.0) > 0.0, "{t}");
    }
    nothing_left(sim_pid, &sim_out);
    nothing_left(fsw_pid, &fsw_out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The flight-software host is killed (launcher and processes, SIGKILL)
/// while the loop runs: the plant's host stops within seconds with an error
/// that names the host that went away, its log stays readable, and
/// `atitude clean` removes what the killed host left.
#[test]
fn a_host_that_goes_away_stops_the_other_naming_it() {
    let _one = serial();
    let dir = scratch("mh-gone");
    let sc = two_hosts(&dir, "gone", "", false);
    let (sim_out, fsw_out) = (dir.join("sim"), dir.join("fsw"));
    let fsw = host(&sc, "fsw", &fsw_out, &["--duration", "100000"]);
    let sim = host(&sc, "sim", &sim_out, &["--duration", "100000"]);
    // wait until the loop runs: the recorder has logged a few hundred kB
    let log = sim_out.join("flight.mcap");
    let t0 = Instant::now();
    while std::fs::metadata(&log).map_or(0, |m| m.len()) < 150_000 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the two-host loop did not start"
        );
        // look again in a while: the condition, not the pause, is the sync
        std::thread::sleep(Duration::from_millis(20));
    }
    let fsw_pid = fsw.id();
    // the whole host, launcher and processes, at once (Host's drop)
    drop(fsw);
    let stopped = Instant::now();
    let (sim_pid, sim_ok, sim_text) = output(sim);
    assert!(
        !sim_ok,
        "the sim host ended well without its peer:\n{sim_text}"
    );
    // a liveness bound (the bridge's grace is 1 s), not a speed target
    assert!(
        stopped.elapsed() < Duration::from_secs(60),
        "the sim host took {:?} to stop",
        stopped.elapsed()
    );
    assert!(
        sim_text.contains("role `bridge` of host `sim` failed")
            && sim_text.contains("host `fsw` is gone"),
        "{sim_text}"
    );
    let (o, _) = common::atitude_cmd(&["export", log.to_str().expect("utf-8")]);
    assert!(
        o.status.success(),
        "the log of the stopped run is unreadable"
    );
    nothing_left(sim_pid, &sim_out);
    // the killed host left its domain behind: clean finds it (its launcher is dead)
    let (o, _) = common::atitude_cmd(&["clean"]);
    assert!(o.status.success());
    nothing_left(fsw_pid, &fsw_out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A host that never comes up: the plant names the missing roles and the
/// host they run on.
#[test]
fn a_host_that_never_comes_up_is_named() {
    let _one = serial();
    let dir = scratch("mh-absent");
    let sc = two_hosts(&dir, "absent", "", false);
    let text = std::fs::read_to_string(&sc).expect("scenario");
    std::fs::write(&sc, format!("{text}\n[runtime]\nstartup_timeout_s = 2.0\n"))
        .expect("scenario written");
    let out = dir.join("sim");
    let (pid, ok, text) = output(host(&sc, "sim", &out, &[]));
    assert!(!ok, "{text}");
    assert!(
        text.contains("roles controller, estimator did not come up within 2 s")
            && text.contains("they run on host fsw"),
        "{text}"
    );
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A multi-host scenario without --host, and a --host the scenario lacks,
/// are refused before anything starts (exit code 2).
#[test]
fn host_arguments_are_checked() {
    let dir = scratch("mh-args");
    let sc = two_hosts(&dir, "args", "", false);
    let s = sc.to_str().expect("utf-8");
    let (o, _) = common::atitude_cmd(&["run", s]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--host NAME"), "{err}");
    let (o, _) = common::atitude_cmd(&["run", s, "--host", "gse"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no [hosts.gse] (hosts: fsw, sim)"), "{err}");
    let (o, _) = common::atitude_cmd(&[
        "run",
        root().join("launch/nominal.toml").to_str().expect("utf-8"),
        "--host",
        "sim",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 22, the bridge under supervision: the plant's host's bridge is
/// SIGKILLed mid-run (`kind = "kill"`, `role = "bridge"`). In realtime with
/// `[bridge] on_failure = "restart"` its launcher starts it again, the
/// other host's bridge waits for it (its token comes back), both hosts go
/// on and end normally, and the gap is counted on both sides: the messages
/// that never crossed by the flight host's bridge, the steps left out by the
/// plant's host. In lockstep, where a lost message cannot be given again,
/// the run stops instead, naming the bridge and its host on one side and
/// the host that went away on the other.
#[test]
fn a_killed_bridge_is_restarted_in_realtime_and_stops_a_lockstep_run_naming_its_host() {
    let _one = serial();
    let dir = scratch("mh-bridge");
    let kill = "[[faults]]\nkind = \"kill\"\nrole = \"bridge\"\nat_s = 120.0\n";
    let sc = two_hosts(&dir, "bridge-rt", "clock = \"realtime\"", false);
    let text = std::fs::read_to_string(&sc).expect("scenario");
    // the harness ends the file in [bridge]
    std::fs::write(
        &sc,
        format!("{text}on_failure = \"restart\"\n[runtime]\npace = 25.0\n{kill}"),
    )
    .expect("scenario written");
    let (sim_out, fsw_out) = (dir.join("sim"), dir.join("fsw"));
    let ((sim_pid, sim_ok, sim_text), (fsw_pid, fsw_ok, fsw_text)) =
        both(&sc, (&sim_out, &fsw_out), "300", false);
    assert!(sim_ok, "host sim failed:\n{sim_text}");
    assert!(fsw_ok, "host fsw failed:\n{fsw_text}");
    let events = std::fs::read_to_string(sim_out.join("events.log")).expect("events.log");
    assert!(
        events.contains("injected fault: SIGKILL to `bridge` at t ≥ 120 s")
            && events.contains("bridge: killed by signal 9 (SIGKILL)")
            && events.contains("restarting `bridge` (restart 1 of 3"),
        "{events}"
    );
    let fsw_bridge = std::fs::read_to_string(fsw_out.join("logs/bridge.log")).expect("log");
    assert!(
        fsw_bridge.contains("host is back") && fsw_bridge.contains("peer=\"sim\""),
        "{fsw_bridge}"
    );
    // the gap, counted: what never crossed to the flight host, and the
    // plant's host's steps without the flight software's answer; a restart
    // costs about a wall second (25 simulated s), bounded here at a
    // quarter of the run
    for topic in ["atitude/gyro", "atitude/horizon", "atitude/sun"] {
        let lost = bridge_hop(&fsw_out, topic)["lost"].as_u64().unwrap_or(0);
        assert!((1..750).contains(&lost), "{topic}: {lost} lost");
    }
    let left_out: u64 = sim_text
        .split(" of 3001 steps lack")
        .next()
        .and_then(|t| t.rsplit(['\n', ' ']).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no gap counted:\n{sim_text}"));
    assert!((1..750).contains(&left_out), "{left_out} steps left out");
    nothing_left(sim_pid, &sim_out);
    nothing_left(fsw_pid, &fsw_out);

    let sc = two_hosts(&dir, "bridge-ls", "", false);
    let text = std::fs::read_to_string(&sc).expect("scenario");
    std::fs::write(&sc, format!("{text}{kill}")).expect("scenario written");
    let (sim_out, fsw_out) = (dir.join("sim-ls"), dir.join("fsw-ls"));
    let ((sim_pid, sim_ok, sim_text), (fsw_pid, fsw_ok, fsw_text)) =
        both(&sc, (&sim_out, &fsw_out), "6000", false);
    assert!(!sim_ok && !fsw_ok, "{sim_text}\n{fsw_text}");
    assert!(
        sim_text.contains("role `bridge` of host `sim` failed: killed by signal 9"),
        "{sim_text}"
    );
    assert!(fsw_text.contains("host `sim` is gone"), "{fsw_text}");
    nothing_left(sim_pid, &sim_out);
    nothing_left(fsw_pid, &fsw_out);
    let _ = std::fs::remove_dir_all(&dir);
}
