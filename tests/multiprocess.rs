//! The loop as separate processes, through the launcher (`atitude run`):
//! lockstep results equal the in-process run bit for bit, parallel runs do
//! not cross-talk, a killed component stops the run with a clear error, and
//! nothing (process or iceoryx2 file) is left behind.

mod common;

use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

use atitude_sim::trajectory::Trajectory;
use atitude_sim::{Accumulator, Components, Scenario};
use common::{processes_mentioning, root};

/// The tests of this file run one at a time: the realtime test measures a
/// loop paced to the wall clock, and on 2 cores another loop running beside
/// it stalls the plant for tens of milliseconds.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

use common::atitude;

/// A fresh folder for one test's runs.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atitude-mp-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn start_run(scenario: &str, out: &Path, extra: &[&str]) -> Child {
    let mut cmd = atitude();
    cmd.arg("run")
        .arg(root().join(scenario))
        .arg("--out")
        .arg(out)
        .args(extra);
    common::spawn(&mut cmd, &format!("atitude run {scenario}"))
}

/// The in-process trajectory file of the same scenario, seed and duration.
fn in_process_trajectory(scenario: &str, seed: u64, duration_s: f64) -> Vec<u8> {
    let sc = Scenario::load(&root().join(scenario))
        .expect("scenario")
        .with_overrides(Some(seed), Some(duration_s))
        .expect("valid");
    let mut c = Components::new(&sc).expect("components");
    let acc = Accumulator::new(&sc.summary, 16);
    let traj = Trajectory::new(BufWriter::new(Vec::new())).expect("header");
    let mut obs = (acc, traj);
    atitude_sim::run(&mut c, sc.n_steps(), &mut obs);
    obs.1
        .finish()
        .expect("in memory")
        .into_inner()
        .expect("flushed")
}

fn finish(child: Child) -> (u32, Output) {
    let pid = child.id();
    (
        pid,
        common::wait_or_kill(child, common::DEADLINE, "atitude run"),
    )
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("json")
}

/// The `started` line of `role`'s log in the run folder `out`.
fn started_line(out: &Path, role: &str) -> String {
    let log = std::fs::read_to_string(out.join("logs").join(format!("{role}.log")))
        .unwrap_or_else(|e| panic!("{role}.log: {e}"));
    log.lines()
        .find(|l| l.contains(" started "))
        .unwrap_or_else(|| panic!("no start line in {role}.log:\n{log}"))
        .to_string()
}

fn assert_clean(pid: u32, out: &Path) {
    common::nothing_left(pid, out);
}

/// 1000 s of the nominal scenario in lockstep, seven processes: the
/// requirements hold, the trajectory equals the in-process run byte for
/// byte, every process exited 0, nothing is left behind.
#[test]
fn lockstep_loop_equals_the_in_process_run_bit_for_bit() {
    let _one_at_a_time = serial();
    let dir = scratch("lockstep");
    let out = dir.join("run");
    let (pid, o) = finish(start_run(
        "launch/nominal.toml",
        &out,
        &["--duration", "1000"],
    ));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "atitude run failed: {stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let multi = std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv");
    let single = in_process_trajectory("launch/nominal.toml", 101, 1000.0);
    assert_eq!(multi.len(), single.len(), "trajectory sizes differ");
    assert!(
        multi == single,
        "multi-process trajectory differs from the in-process one"
    );
    let s = summary(&out);
    common::assert_requirements_json(&s);
    // every role wrote "finished" (exit 0 is checked by the launcher's status)
    for role in atitude_msgs::LOOP.names() {
        let log = std::fs::read_to_string(out.join("logs").join(format!("{role}.log")))
            .expect("process log");
        assert!(log.contains("finished"), "{role}: {log}");
    }
    assert_clean(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two runs launched at the same time, different seeds: each gets its own
/// domain and its own correct result.
#[test]
fn two_parallel_runs_do_not_cross_talk() {
    let _one_at_a_time = serial();
    let dir = scratch("parallel");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let ca = start_run(
        "launch/nominal.toml",
        &a,
        &["--duration", "300", "--seed", "7"],
    );
    let cb = start_run(
        "launch/nominal.toml",
        &b,
        &["--duration", "300", "--seed", "8"],
    );
    let (pa, oa) = finish(ca);
    let (pb, ob) = finish(cb);
    assert!(
        oa.status.success(),
        "{}",
        String::from_utf8_lossy(&oa.stderr)
    );
    assert!(
        ob.status.success(),
        "{}",
        String::from_utf8_lossy(&ob.stderr)
    );
    let ta = std::fs::read(a.join("trajectory.csv")).expect("a");
    let tb = std::fs::read(b.join("trajectory.csv")).expect("b");
    assert!(
        ta == in_process_trajectory("launch/nominal.toml", 7, 300.0),
        "run a differs"
    );
    assert!(
        tb == in_process_trajectory("launch/nominal.toml", 8, 300.0),
        "run b differs"
    );
    assert!(ta != tb);
    assert_clean(pa, &a);
    assert_clean(pb, &b);
    let _ = std::fs::remove_dir_all(&dir);
}

/// SIGKILL of the estimator mid-run: `atitude run` stops within the
/// timeout, exits with the estimator's code (8) and names it; the log up to
/// that moment is readable by `atitude export`.
#[test]
fn killed_component_stops_the_run_and_the_log_stays_readable() {
    let _one_at_a_time = serial();
    let dir = scratch("kill");
    let out = dir.join("run");
    let child = start_run("launch/nominal.toml", &out, &["--duration", "200000"]);
    // wait until the loop is well under way: the log holds > 2 MB (≈ 180 s)
    let log = out.join("flight.mcap");
    let t0 = Instant::now();
    while std::fs::metadata(&log).map(|m| m.len()).unwrap_or(0) < 2_000_000 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the run did not get going"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let est = processes_mentioning(&out.to_string_lossy())
        .into_iter()
        .find(|(_, cmd)| cmd.contains("atitude-estimator"))
        .expect("estimator process");
    let killed_at = Instant::now();
    // SAFETY: SIGKILL to the estimator process found above.
    unsafe { libc::kill(est.0 as i32, libc::SIGKILL) };
    let (pid, o) = finish(child);
    let took = killed_at.elapsed();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(8),
        "exit status {:?}: {stderr}",
        o.status
    );
    assert!(
        stderr.contains("estimator") && stderr.contains("SIGKILL"),
        "{stderr}"
    );
    // a liveness bound, not a speed target: the launcher sees the exit at
    // once and stops the rest within its grace (2 s)
    assert!(took < Duration::from_secs(60), "took {took:?} to stop");
    assert_clean(pid, &out);
    let e = common::output(atitude().arg("export").arg(&log), "atitude export");
    let text = String::from_utf8_lossy(&e.stdout);
    assert!(
        e.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&e.stderr)
    );
    let rows = std::fs::read_to_string(out.join("export").join("truth.csv"))
        .expect("truth.csv")
        .lines()
        .count();
    assert!(rows > 1000, "only {rows} truth rows exported: {text}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A bad scenario is refused before anything starts: exit code 2, with the
/// file, key and line.
#[test]
fn bad_scenario_is_refused_with_file_key_and_line() {
    let _one_at_a_time = serial();
    let dir = scratch("bad");
    let f = dir.join("bad.toml");
    std::fs::write(&f, "seed = 1\n[controller]\nperiod_s = 0.35\n").expect("write");
    let o = common::output(
        atitude()
            .arg("run")
            .arg(&f)
            .arg("--out")
            .arg(dir.join("run")),
        "atitude run bad.toml",
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml:3") && err.contains("controller.period_s"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Realtime: the nominal scenario paced at 50 simulated s per wall s for
/// 24 s of wall time (1200 s simulated, 500 ticks per wall second): the
/// pointing and rate requirements hold after settling, every hop has latency
/// statistics, the plant's deadline misses are those its own tick stamps
/// give, and `atitude report` draws every plot with its series in it.
/// Nothing is left behind. (How fast the loop is, is the realtime bench's:
/// `cargo bench --workspace --bench realtime`.)
#[test]
fn realtime_loop_meets_requirements_with_latency_statistics_and_report() {
    let _one_at_a_time = serial();
    let dir = scratch("realtime");
    let sc = dir.join("rt.toml");
    std::fs::write(
        &sc,
        "name = \"rt\"\nseed = 101\nduration_s = 1200.0\nclock = \"realtime\"\n[runtime]\npace = 50.0\n",
    )
    .expect("scenario");
    let out = dir.join("run");
    let (pid, o) = finish(start_run(sc.to_str().expect("utf-8"), &out, &[]));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = summary(&out);
    common::assert_requirements_realtime(&s, &out.join("logs/estimator.log"));
    let lat = &s["latency"];
    assert_eq!(lat["clock"], "realtime");
    let hops = lat["hops"].as_array().expect("hops");
    assert_eq!(hops.len(), 8, "{lat}");
    for h in hops {
        assert!(
            h["count"].as_u64().expect("count") > 0,
            "hop without samples: {h}"
        );
    }
    let e2e = &lat["end_to_end"][0];
    assert!(e2e["count"].as_u64().expect("count") >= 1000, "{e2e}");
    let misses = lat["deadline_misses"].as_array().expect("deadline misses");
    assert_eq!(misses.len(), 6, "{misses:?}");
    for m in misses {
        let (n, of) = (
            m["misses"].as_u64().expect("misses"),
            m["of"].as_u64().expect("of"),
        );
        let stalls = m["stalls"].as_u64().expect("stalls");
        // every miss belongs to one stall, and a stall has at least one miss
        assert!(
            of > 0 && n <= of && stalls <= n && (stalls > 0) == (n > 0),
            "{m}"
        );
    }
    // the plant's misses and worst lateness, recomputed from its own tick
    // stamps in the log: the schedule s0 + k·P with s0 the earliest
    // consistent with every tick, a miss more than one period behind it
    let period_ns = 2_000_000i128; // 0.1 s / pace 50
    let ticks: Vec<(i128, i128)> = common::exported(
        &out.join("flight.mcap"),
        "truth",
        &["header_step", "tick_mono_ns"],
    )
    .into_iter()
    .map(|r| (r[0] as i128, r[1] as i128))
    .collect();
    assert_eq!(ticks.len(), 12_001);
    let s0 = ticks
        .iter()
        .map(|(k, t)| t - k * period_ns)
        .min()
        .expect("ticks");
    let behind: Vec<i128> = ticks.iter().map(|(k, t)| t - k * period_ns - s0).collect();
    let late = behind.iter().filter(|&&b| b > period_ns).count() as u64;
    let worst_us = *behind.iter().max().expect("ticks") as f64 / 1e3;
    assert_eq!(misses[0]["misses"].as_u64(), Some(late), "{}", misses[0]);
    let reported = misses[0]["worst_behind_us"]
        .as_f64()
        .expect("plant worst behind");
    assert!(
        (reported - worst_us).abs() < 0.01,
        "worst behind {reported} µs, the ticks say {worst_us} µs"
    );
    // the report: every plot exists, and shows its series in their own
    // colours (the axes, the hops), not only axes and labels
    let axes = common::axis_colours();
    let hop_colours: Vec<[u8; 3]> = (0..10)
        .map(|i| {
            let c = atitude_analysis::plot::palette(i);
            [c.0, c.1, c.2]
        })
        .collect();
    for (f, colours) in [
        ("fig2_angles.png", axes.to_vec()),
        ("fig3_rates.png", axes.to_vec()),
        ("fig4_roll_error.png", vec![axes[0]]),
        ("fig4_pitch_error.png", vec![axes[1]]),
        ("fig4_yaw_error.png", vec![axes[2]]),
        ("drifts.png", axes.to_vec()),
        ("wheels.png", axes.to_vec()),
        ("requirements.png", axes.to_vec()),
        ("latency.png", hop_colours),
    ] {
        let img = image::open(out.join(f))
            .unwrap_or_else(|e| panic!("{f}: {e}"))
            .to_rgb8();
        assert!(
            img.width() >= 800 && img.height() >= 400,
            "{f}: {}×{}",
            img.width(),
            img.height()
        );
        for c in colours {
            // more than its legend's sample line (20 × 2 px) draws
            let n = common::pixels_of(&img, c);
            assert!(n > 200, "{f}: only {n} pixels of the series colour {c:?}");
        }
    }
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(
        md.contains("fig4_yaw_error.png") && md.contains("Latency"),
        "{md}"
    );
    assert_clean(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `runtime.realtime_priority = 20`: the loop's roles run at SCHED_FIFO,
/// downstream above upstream (plant 20, controller 19, estimator 18,
/// sensors 17), the recorder keeps the default policy, and the latency
/// report says so. Where SCHED_FIFO is not permitted, the run is refused
/// naming the key and the limit to raise.
#[test]
fn realtime_priority_runs_the_roles_at_sched_fifo() {
    let _one_at_a_time = serial();
    let dir = scratch("fifo");
    let sc = dir.join("fifo.toml");
    std::fs::write(
        &sc,
        "name = \"fifo\"\nseed = 101\nduration_s = 200.0\nclock = \"realtime\"\n[runtime]\npace = 50.0\nrealtime_priority = 20\n",
    )
    .expect("scenario");
    let out = dir.join("run");
    let (pid, o) = finish(start_run(sc.to_str().expect("utf-8"), &out, &[]));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let permitted = std::thread::spawn(|| atitude_runtime::sched::fifo(20).is_ok())
        .join()
        .expect("probe thread");
    if !permitted {
        // the refusal is what a user without the right sees; the test of
        // the policies themselves could not run (a failure in CI)
        assert_eq!(o.status.code(), Some(2), "{stdout}\n{stderr}");
        assert!(
            stderr.contains("runtime.realtime_priority = 20") && stderr.contains("ulimit -r"),
            "{stderr}"
        );
        assert!(!out.exists(), "nothing should have started");
        let _ = std::fs::remove_dir_all(&dir);
        common::prerequisite(
            "realtime_priority_runs_the_roles_at_sched_fifo",
            false,
            "SCHED_FIFO is not permitted here; only the refusal was checked",
        );
        return;
    }
    assert!(o.status.success(), "{stdout}\n{stderr}");
    // each role's own policy, and the one the launcher gave it before exec
    // (what a swapped-in component in another language gets)
    for (role, policy, priority) in [
        ("plant", "SCHED_FIFO", 20),
        ("controller", "SCHED_FIFO", 19),
        ("estimator", "SCHED_FIFO", 18),
        ("gyro", "SCHED_FIFO", 17),
        ("horizon", "SCHED_FIFO", 17),
        ("sun", "SCHED_FIFO", 17),
        ("recorder", "SCHED_OTHER", 0),
    ] {
        let want = format!(
            "policy=\"{policy}\" priority={priority} exec_policy=\"{policy}\" exec_priority={priority}"
        );
        let started = started_line(&out, role);
        assert!(started.contains(&want), "{role}: want {want} in {started}");
    }
    assert_eq!(summary(&out)["latency"]["realtime_priority"], 20);
    assert!(
        stdout.contains("SCHED_FIFO (plant at priority 20)"),
        "{stdout}"
    );
    assert_clean(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `launch/realtime-1khz.toml`, the shipped one-CPU example: the nominal
/// scenario at pace 100 (a 1 ms wall tick, 15 s of wall time) with the
/// loop's roles on CPU 0 and the plant spinning to each tick. The
/// requirements hold (the rate requirement where the run kept its pace:
/// `assert_requirements_realtime`; beside `stress-ng --cpu 2` the one CPU
/// left the plant late at 11,236 of 15,001 ticks and the estimator without
/// two thirds of its horizon samples); the plant, the sensors, the estimator and the
/// controller ran on CPU 0 only, the recorder on the other CPUs; the
/// plant ticked every step, none before its 1 ms schedule; every
/// deadline-miss count is present (zero is not assumed).
#[test]
fn the_one_cpu_example_runs_the_loop_on_cpu_0_and_meets_the_requirements() {
    let _one_at_a_time = serial();
    let dir = scratch("one-cpu");
    let out = dir.join("run");
    let (pid, o) = finish(start_run("launch/realtime-1khz.toml", &out, &[]));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = summary(&out);
    common::assert_requirements_realtime(&s, &out.join("logs/estimator.log"));
    // the recorder goes to the launcher's other CPUs, if it has any
    let mine = atitude_runtime::sched::allowed_cpus().expect("this process's CPUs");
    let others: Vec<usize> = mine.iter().copied().filter(|&c| c != 0).collect();
    let off_loop =
        atitude_runtime::sched::cpu_list(if others.is_empty() { &mine } else { &others });
    for r in atitude_msgs::LOOP.roles() {
        let (role, cpus) = match r.kind {
            atitude_msgs::graph::Kind::Recorder => (r.name, off_loop.as_str()),
            _ => (r.name, "0"),
        };
        let started = started_line(&out, role);
        let want = format!("cpus=\"{cpus}\"");
        assert!(started.contains(&want), "{role}: want {want} in {started}");
    }
    let lat = &s["latency"];
    // the plant ticked once per base step, in order, on a 1 ms schedule
    // (0.1 s simulated / pace 100), which it never ran ahead of: tick k
    // wakes at t0 + k·1 ms or later, and tick 0 at most its logged worst
    // lateness after t0. How close to the schedule it kept is the realtime
    // bench's (`cargo bench --workspace --bench realtime`), not a test's: a
    // busy machine makes any tick late.
    let plant = std::fs::read_to_string(out.join("logs/plant.log")).expect("plant.log");
    let line = plant
        .lines()
        .find(|l| l.contains("realtime ticks"))
        .unwrap_or_else(|| panic!("no `realtime ticks` line in plant.log:\n{plant}"));
    let field = |name: &str| -> f64 {
        line.split(&format!("{name}="))
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|x| x.parse().ok())
            .unwrap_or_else(|| panic!("no {name} in: {line}"))
    };
    assert_eq!(field("period_us"), 1000.0, "{line}");
    assert_eq!(field("ticks"), 15_001.0, "{line}");
    let worst_late_ns = (field("max_lateness_us") * 1e3).ceil() as u64;
    let ticks = common::exported(
        &out.join("flight.mcap"),
        "truth",
        &["header_step", "tick_mono_ns"],
    );
    assert_eq!(ticks.len(), 15_001);
    let t_first = ticks[0][1];
    for (k, r) in ticks.iter().enumerate() {
        assert_eq!(r[0], k as u64, "steps in order");
        assert!(
            r[1] - t_first + worst_late_ns >= k as u64 * 1_000_000,
            "step {k} ticked {} ns after the first: ahead of its schedule",
            r[1] - t_first
        );
    }
    let misses = lat["deadline_misses"].as_array().expect("deadline misses");
    assert_eq!(misses.len(), 6, "{misses:?}");
    assert!(
        misses[0]["of"].as_u64().expect("plant ticks") == 15_001,
        "{}",
        misses[0]
    );
    assert_clean(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `runtime.cpus` naming a CPU the machine does not have: `atitude run`
/// refuses before starting anything, exit 2, naming the key and the CPU.
#[test]
fn a_cpu_the_machine_lacks_is_one_error_before_anything_starts() {
    let dir = scratch("no-cpu");
    let sc = dir.join("cpus.toml");
    std::fs::write(
        &sc,
        "name = \"cpus\"\nduration_s = 20.0\nclock = \"realtime\"\n[runtime]\ncpus = [1023]\n",
    )
    .expect("scenario");
    let out = dir.join("run");
    let o = common::output(
        atitude().arg("run").arg(&sc).arg("--out").arg(&out),
        "atitude run cpus.toml",
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("cpus.toml: runtime.cpus = [1023]: CPU 1023 cannot run a process here"),
        "{stderr}"
    );
    assert!(!out.exists(), "nothing should have started");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same scenario without the right to SCHED_FIFO (rtprio limit 0, and
/// for root CAP_SYS_NICE dropped with util-linux `setpriv`): `atitude run` refuses before
/// starting anything, exit 2, naming the file, the key and the limit.
#[test]
fn a_refused_realtime_priority_is_one_error_before_anything_starts() {
    let dir = scratch("fifo-refused");
    let sc = dir.join("fifo.toml");
    std::fs::write(
        &sc,
        "name = \"fifo\"\nduration_s = 20.0\nclock = \"realtime\"\n[runtime]\nrealtime_priority = 20\n",
    )
    .expect("scenario");
    let out = dir.join("run");
    // root keeps CAP_SYS_NICE unless it is dropped; anyone else only needs
    // the rtprio limit lowered
    // SAFETY: geteuid has no preconditions.
    let root_user = unsafe { libc::geteuid() } == 0;
    let has_setpriv = common::tool_runs(Command::new("setpriv").arg("--version"));
    if !common::prerequisite(
        "a_refused_realtime_priority_is_one_error_before_anything_starts",
        !root_user || has_setpriv,
        "root keeps CAP_SYS_NICE without util-linux `setpriv` to drop it",
    ) {
        return;
    }
    let mut cmd = if root_user {
        let mut c = Command::new("setpriv");
        c.args(["--bounding-set=-sys_nice", "--inh-caps=-sys_nice", "sh"]);
        c
    } else {
        Command::new("sh")
    };
    let o = common::output(
        cmd.arg("-c")
            .arg("ulimit -r 0 && exec \"$0\" run \"$1\" --out \"$2\"")
            .arg(env!("CARGO_BIN_EXE_atitude"))
            .arg(&sc)
            .arg(&out),
        "atitude run fifo.toml without the right to SCHED_FIFO",
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    for want in [
        "fifo.toml: runtime.realtime_priority = 20: cannot run at SCHED_FIFO priority 20",
        "ulimit -r",
    ] {
        assert!(stderr.contains(want), "want `{want}` in: {stderr}");
    }
    assert!(
        !out.exists(),
        "nothing should have started: {}",
        out.display()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
