//! The flight log is MCAP that tools other than atitude read: the Python
//! `mcap` package with `mcap-ros2-support` (installed by launch/setup.sh,
//! no atitude code) decodes every message of every channel, and what it
//! decodes is what the run computed, to the last bit. A recorder killed
//! mid-run, or a disk that fills up, leaves a file both readers read up to
//! at most a second of simulated time before the end.

mod common;

use std::path::Path;
use std::process::Command;

use atitude_msgs::Role;
use atitude_msgs::graph::{LOOP, Rate};
use common::{exported, nothing_left, python, root, scratch, wait_or_kill};
use serde_json::Value;

/// One multi-process run at a time (2 cores).
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// What tests/python/mcap_check.py reads in `log` (and, with the files of
/// its run folder, how it compares with the trajectory and whether the
/// layout's paths resolve).
fn independent_read(log: &Path, run_dir: Option<&Path>) -> Value {
    let mut cmd = Command::new(python());
    cmd.arg(root().join("tests/python/mcap_check.py")).arg(log);
    if let Some(d) = run_dir {
        cmd.arg(d.join("trajectory.csv"))
            .arg(d.join(atitude_analysis::layout::FILE));
    }
    let o = common::output(&mut cmd, "tests/python/mcap_check.py");
    assert!(
        o.status.success(),
        "mcap_check.py {}: {}",
        log.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("mcap_check.py prints JSON")
}

fn count(v: &Value, channel: &str) -> u64 {
    v["channels"][channel]["count"].as_u64().unwrap_or(0)
}

/// 300 s of the nominal loop in lockstep. The independent reader finds one
/// channel per logged topic with its ros2msg schema and CDR, as many
/// messages on each as the run made (3001 per base-step topic, 301
/// commands) and as the recorder says it received, the log and publish
/// times of every message equal to its header's simulated time and
/// monotonic stamp, the frames orbit → body and orbit → body_estimated,
/// every path of the Foxglove layout, and the run's metadata; the truth angles, estimated angles and applied
/// commands it decodes equal trajectory.csv bit for bit.
#[test]
fn an_independent_decoder_reads_every_channel_as_the_run_computed_it() {
    let _one = serial();
    let dir = scratch("telemetry-read");
    let out = dir.join("run");
    let (code, stdout, stderr, pid) = common::run_args(
        &root().join("launch/nominal.toml"),
        &out,
        &["--seed", "7", "--duration", "300"],
    );
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    nothing_left(pid, &out);
    let v = independent_read(&out.join("flight.mcap"), Some(&out));

    let (n_steps, n_ctl) = (3000u64, 300u64);
    let mut logged_total = 0;
    for t in LOOP.logged() {
        let ch = format!("/atitude/{}", t.short());
        let expected = match t.spec().rate {
            Rate::Step => n_steps + 1,
            Rate::Control => n_ctl + 1,
            Rate::Signal => unreachable!("signals are not logged"),
        };
        assert_eq!(count(&v, &ch), expected, "{ch}");
        let recorded = &v["metadata"]["atitude.recorded"];
        assert_eq!(
            recorded[t.short()].as_str(),
            Some(expected.to_string().as_str()),
            "the recorder's count of {ch}"
        );
        assert_eq!(recorded[format!("{}.lost", t.short())].as_str(), Some("0"));
        let c = &v["channels"][&ch];
        assert_eq!(c["schema_encoding"], "ros2msg", "{ch}");
        assert_eq!(c["message_encoding"], "cdr", "{ch}");
        assert_eq!(c["last_log_time_s"].as_f64(), Some(300.0), "{ch}");
        logged_total += expected;
    }
    // the derived channels: a transform and an error per estimate, the
    // latency per control period
    assert_eq!(count(&v, "/atitude/tf"), n_steps + 1);
    assert_eq!(count(&v, "/atitude/figures"), n_steps + 1);
    assert_eq!(count(&v, "/atitude/latency"), n_ctl + 1);
    assert_eq!(
        v["channels"]["/atitude/tf"]["schema"],
        "tf2_msgs/msg/TFMessage"
    );
    assert_eq!(
        v["channels"].as_object().map(|c| c.len()),
        Some(LOOP.logged().len() + 3),
        "one channel per logged topic and three derived"
    );
    assert_eq!(v["stamped"].as_u64(), Some(logged_total));
    assert_eq!(v["stamps_match"].as_u64(), Some(logged_total));
    assert_eq!(
        v["tf_frames"],
        serde_json::json!([["orbit", "body"], ["orbit", "body_estimated"]])
    );
    assert!(v["tail_error"].is_null(), "{}", v["tail_error"]);

    // the Foxglove layout plots fields the decoder finds
    assert!(
        v["layout_paths"].as_u64() >= Some(20),
        "{}",
        v["layout_paths"]
    );
    assert_eq!(v["layout_unresolved"], serde_json::json!([]));

    let meta = &v["metadata"]["atitude"];
    assert_eq!(meta["seed"], "7");
    assert_eq!(meta["clock"], "lockstep");
    assert_eq!(meta["iceoryx2_version"], "0.10.0");
    assert_eq!(
        meta["layout_fingerprint"].as_str(),
        Some(format!("{:016x}", atitude_msgs::layout_fingerprint()).as_str())
    );
    let text = meta["scenario"].as_str().expect("the scenario text");
    let sc = atitude_sim::Scenario::parse(text, Path::new("flight.mcap")).expect("it parses");
    assert_eq!((sc.seed, sc.duration_s), (7, 300.0));

    // the values: every row, every axis, to the bit
    let cmp = &v["compare"];
    assert_eq!(cmp["rows"].as_u64(), Some(n_steps + 1));
    for what in ["truth_angles", "estimated_angles"] {
        assert_eq!(
            cmp[what]["compared"].as_u64(),
            Some(3 * (n_steps + 1)),
            "{what}"
        );
        assert_eq!(
            cmp[what]["different"].as_u64(),
            Some(0),
            "{what}: {}",
            cmp["first_difference"]
        );
    }
    // the command applied over every step after the first (each base step
    // of a period holds its command); no wheel reaches its limit here
    assert_eq!(cmp["commands"]["compared"].as_u64(), Some(3 * n_steps));
    assert_eq!(cmp["commands"]["momentum_limited"].as_u64(), Some(0));
    assert_eq!(
        cmp["commands"]["different"].as_u64(),
        Some(0),
        "{}",
        cmp["first_difference"]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The last simulated second (s) of the truth `atitude export` reads from
/// `log`.
fn exported_truth_end_ns(log: &Path) -> u64 {
    let rows = exported(log, "truth", &["header_t_sim_ns"]);
    rows.iter().map(|r| r[0]).max().unwrap_or(0)
}

/// The newest truth message the independent reader found in `v`, ns (the
/// log time as an integer: seconds printed two ways, `ns × 1e-9` and
/// `ns / 1e9`, differ in the last digit at 308.7 s).
fn independent_truth_end_ns(v: &Value) -> u64 {
    v["channels"]["/atitude/truth"]["last_log_time_ns"]
        .as_u64()
        .unwrap_or(0)
}

/// The recorder SIGKILLed at 300 s of a 6000 s lockstep run (a `kill`
/// fault): the run stops naming the recorder alone, and both atitude's
/// reader and the independent one read the truth up to at least 299 s.
#[test]
fn a_recorder_killed_at_300_s_leaves_a_log_read_to_299_s() {
    let _one = serial();
    let dir = scratch("telemetry-kill");
    let out = dir.join("run");
    let scenario = dir.join("kill-recorder.toml");
    let nominal = std::fs::read_to_string(root().join("launch/nominal.toml")).expect("nominal");
    std::fs::write(
        &scenario,
        format!("{nominal}\n[[faults]]\nkind = \"kill\"\nrole = \"recorder\"\nat_s = 300.0\n"),
    )
    .expect("scenario");
    let (code, stdout, stderr, pid) = common::run_args(&scenario, &out, &["--duration", "6000"]);
    assert_eq!(
        code,
        Some(Role::Recorder.spec().exit_code as i32),
        "{stdout}\n{stderr}"
    );
    assert!(
        stderr.contains("role `recorder` failed") && stderr.contains("SIGKILL"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("stalled"),
        "only the recorder is named: {stderr}"
    );
    nothing_left(pid, &out);
    // the launcher kills the recorder once its progress says it has
    // written every topic up to 300 s; the line says how far it had got
    let events = std::fs::read_to_string(out.join("events.log")).expect("events.log");
    let logged_s: f64 = events
        .lines()
        .find_map(|l| l.split("logged up to t = ").nth(1))
        .and_then(|r| r.strip_suffix(" s)"))
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no injected-fault line in events.log:\n{events}"));
    // (the launcher polls every millisecond while a fault is pending, and
    // the loop goes on meanwhile: how far, depends on how busy the machine
    // is; before the run's end in any case)
    assert!(
        (300.0..6000.0).contains(&logged_s),
        "killed at {logged_s} s"
    );
    let log = out.join("flight.mcap");
    let ours = exported_truth_end_ns(&log);
    let v = independent_read(&log, None);
    let theirs = independent_truth_end_ns(&v);
    for (who, end_ns) in [("atitude export", ours), ("the mcap package", theirs)] {
        let end = atitude_model::ns_to_s(end_ns);
        // at most a second (one chunk) before what it had written
        assert!(
            end >= 299.0 && end >= logged_s - 1.0 && end < 6000.0,
            "{who} reads the truth up to {end} s, the recorder had logged {logged_s} s"
        );
    }
    assert_eq!(ours, theirs, "both readers stop at the same message");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The recorder SIGKILLed at 22 moments drawn with a seeded RNG, half in
/// lockstep runs (at 0.5–1500 s of 2000 s) and half in realtime ×50 runs
/// (at 0.5–30 s of 40 s): wherever the kill lands in the recorder's
/// writing, the file it leaves (kept as `flight.cut.mcap`) reads to its
/// last whole record in three stream readers that share no code: the
/// Python `mcap` package's `StreamReader` (it ends in `EndOfFile`, never
/// in another error), `@mcap/core`'s `McapStreamReader`, which Foxglove and
/// Lichtblick use (no exception), and `atitude export`. All three read the
/// same messages. The launcher's repaired `flight.mcap` reads in the Python
/// indexed reader (summary, chunk index, footer) with every one of them.
/// The run names the recorder and says where the loop was and where the
/// log ends (`summary.json` `flight_log`), beside the summary and the
/// trajectory of what the log holds (`atitude report` works on the
/// folder); in lockstep the log ends at most
/// (recorder_lag_periods + 1) control periods before the loop, which the
/// plant's wait for the recorder's on-disk progress bounds however loaded
/// the machine is (docs/runtime.md §4). The realtime loss depends on the
/// machine and is printed: the bench `recorder_kill` gives its distribution.
#[test]
fn a_recorder_killed_at_any_moment_leaves_a_log_every_reader_reads() {
    use rand::{RngExt, SeedableRng};
    let _one = serial();
    let dir = scratch("telemetry-cuts");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let text = |rel: &str| std::fs::read_to_string(root().join(rel)).expect("scenario");
    let (lockstep, realtime) = (text("launch/nominal.toml"), text("launch/realtime.toml"));
    let sc = common::scenario("launch/nominal.toml");
    let bound_steps = (sc.runtime.recorder_lag_periods + 1) * sc.ctl_steps();
    let mut runs = Vec::new();
    for i in 0..22 {
        let rt = i % 2 == 1;
        let (base, duration, at_s) = if rt {
            (&realtime, "40", rng.random_range(0.5..30.0))
        } else {
            (&lockstep, "2000", rng.random_range(0.5..1500.0))
        };
        let scenario = dir.join(format!("kill-{i}.toml"));
        std::fs::write(
            &scenario,
            format!("{base}\n[[faults]]\nkind = \"kill\"\nrole = \"recorder\"\nat_s = {at_s}\n"),
        )
        .expect("scenario");
        let out = dir.join(format!("run-{i}"));
        let (code, _, stderr, pid) = common::run_args(&scenario, &out, &["--duration", duration]);
        let what = format!(
            "run {i} ({}, kill at {at_s:.2} s)",
            if rt { "realtime" } else { "lockstep" }
        );
        assert_eq!(
            code,
            Some(Role::Recorder.spec().exit_code as i32),
            "{what}: {stderr}"
        );
        assert!(
            stderr.contains("role `recorder` failed"),
            "{what}: {stderr}"
        );
        nothing_left(pid, &out);
        runs.push((out, rt, what));
    }
    let files = |name: &str| -> Vec<String> {
        runs.iter()
            .map(|(out, _, _)| out.join(name).to_string_lossy().into_owned())
            .collect()
    };
    let (cut, repaired) = (files("flight.cut.mcap"), files("flight.mcap"));
    let (py_cut, py_repaired) = (
        common::mcap_cut("stream", &cut),
        common::mcap_cut("indexed", &repaired),
    );
    let js = common::mcap_stream(&cut);
    println!(
        "run                                  messages  log ends (s)  loop at (s)  not logged (s)"
    );
    let mut worst = [0.0f64; 2];
    for (i, (out, rt, what)) in runs.iter().enumerate() {
        let end = &common::json(&out.join("summary.json"))["flight_log"];
        assert_eq!(end["cut"].as_str(), Some(cut[i].as_str()), "{what}: {end}");
        assert_eq!(
            end["repaired"].as_str(),
            Some(repaired[i].as_str()),
            "{what}: {end}"
        );
        let n = end["messages"].as_u64().expect("messages");
        assert!(n > 0, "{what}: {end}");
        // the Python stream reader: whole records, then the end of the file
        let p = &py_cut[i];
        assert_eq!(p["end"], "end of file", "{what}: {p}");
        assert_eq!(
            p["messages"].as_u64(),
            Some(n),
            "{what}: Python {p}, atitude {end}"
        );
        // @mcap/core: no exception, nothing left over but a record cut short
        let j = &js[i];
        assert!(j["error"].is_null(), "{what}: @mcap/core {j}");
        assert_eq!(j["messages"].as_u64(), Some(n), "{what}: @mcap/core {j}");
        assert_eq!(j["last_log_time_ns"], p["last_log_time_ns"], "{what}");
        // atitude export reads the same, and says where the cut file ends
        let o = common::output(
            common::atitude()
                .arg("export")
                .arg(&cut[i])
                .arg("--out")
                .arg(out.join("export-cut")),
            "atitude export",
        );
        let said = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{what}: {said}");
        let rows: u64 = said
            .lines()
            .filter_map(|l| {
                l.rsplit_once(" (")?
                    .1
                    .strip_suffix(" rows)")?
                    .parse::<u64>()
                    .ok()
            })
            .sum();
        assert_eq!(rows, n, "{what}: {said}");
        assert!(said.contains(&format!("({n} messages)")), "{what}: {said}");
        // the repaired log: indexed, every message of the cut one
        let r = &py_repaired[i];
        assert!(r["error"].is_null(), "{what}: indexed {r}");
        assert_eq!(r["messages"].as_u64(), Some(n), "{what}: indexed {r}");
        assert_eq!(r["last_log_time_ns"], p["last_log_time_ns"], "{what}: {r}");
        assert!(r["chunks"].as_u64() > Some(0), "{what}: {r}");
        let (loop_step, logged) = (
            end["loop_step"].as_u64().expect("loop_step"),
            end["logged_step"].as_u64().expect("logged_step"),
        );
        assert!(loop_step >= logged, "{what}: {end}");
        if !rt {
            assert!(
                loop_step - logged <= bound_steps,
                "{what}: the log ends {} steps before the loop, more than (lag + 1) control periods ({bound_steps} steps): {end}",
                loop_step - logged
            );
        }
        // and what the log holds, summarised as after a run that went well
        let v = common::json(&out.join("summary.json"));
        assert_eq!(v["outcome"], "failed", "{what}");
        assert_eq!(v["failed_role"], "recorder", "{what}");
        assert!(v["pointing_p997_deg"].is_array(), "{what}: {v}");
        let traj = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
        let last_t: f64 = traj
            .lines()
            .last()
            .and_then(|l| l.split(',').next()?.parse().ok())
            .expect("a row");
        assert!(
            last_t <= end["logged_t_s"].as_f64().unwrap_or(0.0),
            "{what}: {last_t}"
        );
        if i == 0 {
            let o = common::output(common::atitude().arg("report").arg(out), "atitude report");
            assert!(
                o.status.success(),
                "{what}: report: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        let lost = end["lost_s"].as_f64().expect("lost_s");
        worst[*rt as usize] = worst[*rt as usize].max(lost);
        println!(
            "{what:<36} {n:>8}  {:>12.1}  {:>11.1}  {lost:>14.1}",
            end["logged_t_s"].as_f64().unwrap_or(0.0),
            end["loop_t_s"].as_f64().unwrap_or(0.0),
        );
    }
    println!(
        "largest loss: lockstep {:.1} s, realtime ×50 {:.1} s of simulated time",
        worst[0], worst[1]
    );
    // a kill inside a `write` of several pages leaves the file cut where
    // the kernel stopped copying it, at a page boundary (a kill lands there
    // rarely, so such cuts are made here): every one is a record boundary,
    // and the stream readers read each such file to its end
    let page = atitude_runtime::log::PAGE;
    let mut paged = Vec::new();
    for (i, (out, rt, _)) in runs.iter().enumerate() {
        if *rt || paged.len() >= 40 {
            continue;
        }
        let bytes = std::fs::read(&cut[i]).expect("cut log");
        for _ in 0..4 {
            let at = rng.random_range(1..bytes.len() as u64 / page) * page;
            let f = out.join(format!("flight.page-{at}.mcap"));
            std::fs::write(&f, &bytes[..at as usize]).expect("a copy");
            paged.push((f.to_string_lossy().into_owned(), at));
        }
    }
    assert!(paged.len() >= 20, "{} page cuts", paged.len());
    let files: Vec<&String> = paged.iter().map(|(f, _)| f).collect();
    let (py, js) = (
        common::mcap_cut("stream", &files),
        common::mcap_stream(&files),
    );
    // (the Python reader reads a message cut short as a shorter one, so
    // `@mcap/core`, which keeps it as bytes remaining, says whether the
    // file ends at a record boundary)
    for (((f, at), p), j) in paged.iter().zip(&py).zip(&js) {
        assert_eq!(p["end"], "end of file", "{f}: {p}");
        assert_eq!(p["size"].as_u64(), Some(*at), "{f}: {p}");
        assert!(p["messages"].as_u64() > Some(0), "{f}: {p}");
        assert!(j["error"].is_null(), "{f}: @mcap/core {j}");
        assert_eq!(j["bytes_remaining"], 0, "{f}: @mcap/core {j}");
        assert_eq!(
            j["messages"], p["messages"],
            "{f}: @mcap/core {j}, Python {p}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every process of a run SIGKILLed at once, the launcher with them (as
/// `kill -9 -PGID` or a crash of the machine's session would), at 4 moments
/// of realtime ×50 runs drawn with a seeded RNG: no one is left to repair
/// the log, and the file the recorder left reads to its last whole record
/// in the Python `mcap` and `@mcap/core` stream readers and in `atitude
/// export`, the same messages in each. The moment is the launcher's: when
/// it says it sent a SIGSTOP (a hang of the Sun, at the drawn time; the
/// loop and the recorder go on without it), the test kills the process
/// group. `atitude clean` then removes what iceoryx2 left of the dead
/// processes, and nothing is left; `atitude repair` then writes the log
/// again with its index, which the Python indexed reader reads whole.
#[test]
fn every_process_killed_at_once_leaves_a_log_the_stream_readers_read() {
    use rand::{RngExt, SeedableRng};
    use std::io::BufRead as _;
    let _one = serial();
    let dir = scratch("telemetry-all");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(47);
    let realtime = std::fs::read_to_string(root().join("launch/realtime.toml")).expect("scenario");
    let mut logs = Vec::new();
    for i in 0..4 {
        let at_s: f64 = rng.random_range(1.0..30.0);
        let scenario = dir.join(format!("all-{i}.toml"));
        std::fs::write(
            &scenario,
            format!("{realtime}\n[[faults]]\nkind = \"hang\"\nrole = \"sun\"\nat_s = {at_s}\n"),
        )
        .expect("scenario");
        let out = dir.join(format!("run-{i}"));
        let mut child = common::spawn(
            common::atitude()
                .arg("run")
                .arg(&scenario)
                .arg("--out")
                .arg(&out)
                .args(["--duration", "40"]),
            "atitude run",
        );
        let pid = child.id();
        // the launcher's event lines, until the one of the hang (or its end)
        let stdout = child.stdout.take().expect("piped");
        let said = std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
            .any(|l| l.contains("injected fault: SIGSTOP"));
        // SAFETY: the group is the launcher's own (common::spawn), with every
        // process it started
        unsafe { libc::kill(-(pid as i32), libc::SIGKILL) };
        let o = wait_or_kill(child, common::DEADLINE, "the killed run");
        assert!(
            said,
            "run {i}: no hang was injected: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let c = common::output(common::atitude().arg("clean"), "atitude clean");
        assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
        nothing_left(pid, &out);
        logs.push(out.join("flight.mcap").to_string_lossy().into_owned());
    }
    let (py, js) = (
        common::mcap_cut("stream", &logs),
        common::mcap_stream(&logs),
    );
    for (i, log) in logs.iter().enumerate() {
        let (p, j) = (&py[i], &js[i]);
        assert_eq!(p["end"], "end of file", "{log}: Python {p}");
        assert!(j["error"].is_null(), "{log}: @mcap/core {j}");
        let n = j["messages"].as_u64().expect("messages");
        assert!(n > 0, "{log}: {j}");
        assert_eq!(
            p["messages"].as_u64(),
            Some(n),
            "{log}: Python {p}, @mcap/core {j}"
        );
        assert_eq!(p["last_log_time_ns"], j["last_log_time_ns"], "{log}");
        let o = common::output(
            common::atitude()
                .arg("export")
                .arg(log)
                .arg("--out")
                .arg(dir.join(format!("export-{i}"))),
            "atitude export",
        );
        let said = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{log}: {said}");
        assert!(said.contains(&format!("({n} messages)")), "{log}: {said}");
        // `atitude repair` does what the launcher could not: the same
        // messages, indexed; and a repaired log is left as it is
        for whole in [false, true] {
            let o = common::output(common::atitude().arg("repair").arg(log), "atitude repair");
            let said = String::from_utf8_lossy(&o.stdout);
            assert!(
                o.status.success(),
                "{log}: {said}{}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert_eq!(said.contains("nothing to repair"), whole, "{log}: {said}");
        }
        let r = &common::mcap_cut("indexed", &[log])[0];
        assert!(r["error"].is_null(), "{log}: indexed {r}");
        assert_eq!(r["messages"].as_u64(), Some(n), "{log}: indexed {r}");
        let cut = Path::new(log).with_file_name("flight.cut.mcap");
        assert!(cut.exists(), "{}", cut.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `unshare -m` works here (root, or a user namespace): a private mount
/// namespace for a small tmpfs.
fn can_unshare() -> bool {
    common::tool_runs(Command::new("unshare").args([
        "-m",
        "sh",
        "-c",
        "mount -t tmpfs -o size=1m tmpfs /mnt",
    ]))
}

/// The run folder on a 4 MiB tmpfs (in a private mount namespace), which
/// the log fills at about 350 s of simulated time: the run stops with the
/// recorder's error naming `flight.mcap` and the full disk, no other role
/// is blamed, and what was written reads in both readers.
#[test]
fn a_full_disk_names_the_log_and_what_was_written_stays_readable() {
    let _one = serial();
    if !common::prerequisite(
        "a_full_disk_names_the_log_and_what_was_written_stays_readable",
        can_unshare(),
        "`unshare -m` with a tmpfs mount is not allowed here (needs root or user namespaces)",
    ) {
        return;
    }
    let dir = scratch("telemetry-full");
    let mnt = dir.join("small");
    let kept = dir.join("kept");
    std::fs::create_dir_all(&mnt).expect("mount point");
    let script = r#"mount -t tmpfs -o size=4m tmpfs "$1" || exit 90
"$2" run "$3" --out "$1/run" --duration 1000 >"$5.stdout" 2>"$5.stderr" &
echo $! >"$5.pid"
wait $!
rc=$?
cp -a "$1/run" "$4"
exit $rc"#;
    let child = common::spawn(
        Command::new("unshare")
            .args(["-m", "sh", "-c", script, "sh"])
            .arg(&mnt)
            .arg(env!("CARGO_BIN_EXE_atitude"))
            .arg(root().join("launch/nominal.toml"))
            .arg(&kept)
            .arg(dir.join("run")),
        "unshare",
    );
    let o = wait_or_kill(child, common::DEADLINE, "the full-disk run");
    let stderr = std::fs::read_to_string(dir.join("run.stderr")).unwrap_or_default();
    let stdout = std::fs::read_to_string(dir.join("run.stdout")).unwrap_or_default();
    assert_eq!(
        o.status.code(),
        Some(Role::Recorder.spec().exit_code as i32),
        "{stdout}\n{stderr}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stderr.contains("role `recorder` failed")
            && stderr.contains("flight.mcap")
            && stderr.contains("No space left on device"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("stalled"),
        "only the recorder is named: {stderr}"
    );
    let pid: u32 = std::fs::read_to_string(dir.join("run.pid"))
        .expect("pid")
        .trim()
        .parse()
        .expect("a pid");
    nothing_left(pid, &kept);
    let log = kept.join("flight.mcap");
    let ours = exported_truth_end_ns(&log);
    let v = independent_read(&log, None);
    let theirs = independent_truth_end_ns(&v);
    assert!(
        (100_000_000_000..1_000_000_000_000).contains(&ours),
        "atitude export reads to {ours} ns"
    );
    assert_eq!(ours, theirs, "both readers stop at the same message");
    let _ = std::fs::remove_dir_all(&dir);
}

/// What tests/node/foxglove_live.mjs (`FoxgloveClient` of
/// `@foxglove/ws-protocol` 0.8.0, offering `foxglove.websocket.v1` only)
/// got from the live view: a handshake with a protocol the server does not
/// speak refused with HTTP 400 and a text naming it and the ones it speaks;
/// then the connection under the protocol's first name, the `time`
/// capability, the channels the Python client saw, every message decoded
/// with its advertised schema, time messages in simulated time (base-step
/// multiples, never going back, up to where the truth it got had come: the
/// viewer sends each with the truth of its time, on the same socket), and
/// close code 1000 in answer to its close.
fn foxglove_client_was_served(o: &std::process::Output, advertised: &[&str]) {
    assert!(
        o.status.success(),
        "FoxgloveClient: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let c: Value = serde_json::from_slice(&o.stdout).expect("the FoxgloveClient's JSON");
    assert_eq!(c["refused"]["status"], 400, "{}", c["refused"]);
    let text = c["refused"]["text"].as_str().unwrap_or("");
    assert!(
        text.contains("mqtt") && text.contains("foxglove.sdk.v1") && !text.contains("Missing"),
        "{text}"
    );
    assert_eq!(c["subprotocol"], "foxglove.websocket.v1");
    assert!(!c["timed_out"].as_bool().unwrap_or(true), "{c}");
    let caps = c["capabilities"].as_array().expect("capabilities");
    assert!(caps.iter().any(|x| x == "time"), "{caps:?}");
    let mut theirs: Vec<&str> = c["advertised"]
        .as_array()
        .expect("advertised")
        .iter()
        .filter_map(|a| a["topic"].as_str())
        .collect();
    let mut ours = advertised.to_vec();
    theirs.sort_unstable();
    ours.sort_unstable();
    assert_eq!(theirs, ours);
    assert_eq!(c["undecodable"], serde_json::json!([]), "{c}");
    let decoded = |t: &str| c["decoded"][t].as_u64().unwrap_or(0);
    assert!(decoded("/atitude/estimate") >= 100, "{}", c["decoded"]);
    for t in ["/atitude/truth", "/atitude/gyro", "/atitude/tf"] {
        assert!(decoded(t) > 0, "{t}: {}", c["decoded"]);
    }
    let ns = |key: &str| -> Vec<u64> {
        c[key]
            .as_array()
            .expect(key)
            .iter()
            .filter_map(|x| x.as_str()?.parse().ok())
            .collect()
    };
    let (times, truth) = (ns("times_ns"), ns("truth_t_ns"));
    let step_ns = common::scenario("launch/realtime.toml")
        .params()
        .base_step_ns();
    assert!(times.len() >= 10, "{times:?}");
    assert!(times.windows(2).all(|w| w[1] >= w[0]), "{times:?}");
    assert!(times.last() > times.first(), "{times:?}");
    assert!(
        times
            .iter()
            .all(|t| t % step_ns == 0 && *t <= 300_000_000_000),
        "{times:?}"
    );
    let (newest_time, newest_truth) = (times[times.len() - 1], *truth.iter().max().expect("truth"));
    assert!(
        newest_time.abs_diff(newest_truth) <= 20_000_000_000,
        "time {newest_time} ns, truth {newest_truth} ns"
    );
    assert_eq!(c["close_code"], 1000, "{c}");
}

/// `atitude run --live` answers a real client: a Python program that knows
/// only the Foxglove WebSocket protocol (the `websockets` package) and the
/// ROS 2 decoder connects during a realtime run (paced 20×, 15 s of wall
/// time), subscribes to the estimate and the frames, decodes at least 100
/// messages of each and disconnects while the run goes on; beside it the
/// `FoxgloveClient` of `@foxglove/ws-protocol` does all of
/// [`foxglove_client_was_served`]. The run ends well, and the viewer
/// counts what it sent the clients. In lockstep the
/// viewer changes nothing: the trajectory is the same to the byte. (What
/// the viewer costs the realtime loop's deadlines is the telemetry
/// bench's, `cargo bench --workspace --bench telemetry`: a test cannot
/// tell it from a busy machine.)
#[test]
fn the_live_view_answers_a_foxglove_client_and_holds_nobody() {
    let _one = serial();
    let dir = scratch("telemetry-live");
    // the shipped realtime scenario at pace 20 (a 5 ms tick): at pace 50 on
    // two cores, ten processes and the Python client decoding compete for
    // them, and the misses say more about the client than the viewer
    let realtime = dir.join("realtime-20.toml");
    let text = std::fs::read_to_string(root().join("launch/realtime.toml")).expect("realtime");
    std::fs::write(&realtime, text.replace("pace = 50.0", "pace = 20.0")).expect("scenario");
    let short = ["--duration", "300"];

    let port = common::port::free_port();
    let addr = format!("127.0.0.1:{port}");
    let with = dir.join("with");
    let child = common::spawn(
        common::atitude()
            .arg("run")
            .arg(&realtime)
            .arg("--out")
            .arg(&with)
            .args(short)
            .args(["--live", &addr]),
        "atitude run --live",
    );
    let pid = child.id();
    // beside it, the client Foxglove and Lichtblick are built on
    let js = common::spawn(
        common::node()
            .arg("foxglove_live.mjs")
            .arg(format!("ws://{addr}"))
            .arg("100"),
        "tests/node/foxglove_live.mjs",
    );
    let client = common::output(
        Command::new(python())
            .arg(root().join("tests/python/foxglove_client.py"))
            .arg(format!("ws://{addr}"))
            .arg("100")
            .args(["/atitude/estimate", "/atitude/tf"]),
        "the Foxglove client",
    );
    let js = wait_or_kill(js, common::DEADLINE, "the FoxgloveClient");
    let o = wait_or_kill(child, common::DEADLINE, "atitude run --live");
    let (stdout, stderr) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(
        client.status.success(),
        "client: {}",
        String::from_utf8_lossy(&client.stderr)
    );
    nothing_left(pid, &with);
    let c: Value = serde_json::from_slice(&client.stdout).expect("the client's JSON");
    assert_eq!(c["subprotocol"], "foxglove.sdk.v1");
    // every stream and the derived channels are advertised, ROS 2 / CDR
    let advertised: Vec<&str> = c["advertised"]
        .as_array()
        .expect("advertised")
        .iter()
        .filter_map(|a| a["topic"].as_str())
        .collect();
    for t in LOOP.logged() {
        assert!(advertised.contains(&format!("/atitude/{}", t.short()).as_str()));
    }
    for t in ["/atitude/tf", "/atitude/figures", "/atitude/latency"] {
        assert!(advertised.contains(&t), "{t} not in {advertised:?}");
    }
    assert!(
        c["advertised"]
            .as_array()
            .expect("advertised")
            .iter()
            .all(|a| a["encoding"] == "cdr" && a["schemaEncoding"] == "ros2msg")
    );
    let decoded = |t: &str| c["decoded"][t].as_u64().unwrap_or(0);
    assert!(decoded("/atitude/estimate") >= 100, "{c}");
    assert!(decoded("/atitude/tf") >= 100, "{c}");
    assert_eq!(
        c["frames"],
        serde_json::json!([["orbit", "body"], ["orbit", "body_estimated"]])
    );
    // the estimates in order, and the client gone before the end
    let steps: Vec<u64> = c["estimate_steps"]
        .as_array()
        .expect("steps")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    assert!(steps.windows(2).all(|w| w[1] > w[0]), "{steps:?}");
    // (it left before the run's last step, so that the viewer saw a client
    // go while the loop ran)
    assert!(
        steps.last() < Some(&3000),
        "the client left at step {:?}",
        steps.last()
    );
    // the viewer's account of it
    foxglove_client_was_served(&js, &advertised);
    let v = common::json(&with.join("viewer.json"));
    assert_eq!(v["clients_total"].as_u64(), Some(2));
    let got = decoded("/atitude/estimate") + decoded("/atitude/tf");
    assert!(v["clients"][0]["sent"].as_u64() >= Some(got), "{v}");
    assert!(stdout.contains("live view: 2 client(s)"), "{stdout}");

    // lockstep: the same trajectory with and without the viewer
    let nominal = root().join("launch/nominal.toml");
    let lock = ["--seed", "7", "--duration", "300"];
    let (code, out1, err1, _) = common::run_args(&nominal, &dir.join("lock"), &lock);
    assert_eq!(code, Some(0), "{out1}\n{err1}");
    let addr = format!("127.0.0.1:{}", common::port::free_port());
    let live_lock = [&lock[..], &["--live", &addr]].concat();
    let (code, out2, err2, pid) = common::run_args(&nominal, &dir.join("lock-live"), &live_lock);
    assert_eq!(code, Some(0), "{out2}\n{err2}");
    nothing_left(pid, &dir.join("lock-live"));
    let a = std::fs::read(dir.join("lock/trajectory.csv")).expect("trajectory");
    let b = std::fs::read(dir.join("lock-live/trajectory.csv")).expect("trajectory");
    assert!(a == b, "the viewer changed the lockstep trajectory");
    let _ = std::fs::remove_dir_all(&dir);
}
