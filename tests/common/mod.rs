//! Helpers shared by the workspace-level tests.
#![allow(dead_code)]

pub mod port;
pub mod soak;

use std::path::{Path, PathBuf};

use atitude_sim::summary::Summary;
use atitude_sim::{Accumulator, Components, Scenario};

/// The number after `name` on this program's command line (a bench's
/// `-- --runs N`).
pub fn arg(name: &str) -> Option<u64> {
    let a: Vec<String> = std::env::args().collect();
    a.iter()
        .position(|x| x == name)
        .and_then(|i| a.get(i + 1))
        .and_then(|v| v.parse().ok())
}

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

/// The pointing requirement of method.md §8, per axis (3σ, here p99.7), deg.
/// The tests judge against these, not against a scenario's own `[summary]`
/// limits, which a scenario could loosen.
pub const POINTING_LIMIT_DEG: [f64; 3] = [1.0; 3];
/// The residual-rate requirement of method.md §8, per axis, deg/s.
pub const RATE_LIMIT_DEG_S: [f64; 3] = [3.0e-3, 3.0e-3, 5.0e-3];

/// Per axis: the pointing and rate p99.7 within method.md's limits.
pub fn within_limits(pointing_deg: [f64; 3], rate_deg_s: [f64; 3]) -> ([bool; 3], [bool; 3]) {
    (
        std::array::from_fn(|i| pointing_deg[i] <= POINTING_LIMIT_DEG[i]),
        std::array::from_fn(|i| rate_deg_s[i] <= RATE_LIMIT_DEG_S[i]),
    )
}

/// The summary meets method.md's requirements (and judged something).
pub fn assert_requirements(s: &Summary) {
    assert!(
        s.steady_state_samples > 0,
        "no sample in the steady-state window: {s}"
    );
    let (p, r) = within_limits(s.pointing_p997_deg, s.rate_p997_deg_s);
    assert!(
        p.iter().chain(&r).all(|&ok| ok),
        "requirements not met: pointing p99.7 {:?} deg (limit 1), rate p99.7 {:?} deg/s (limits {RATE_LIMIT_DEG_S:?})\n{s}",
        s.pointing_p997_deg,
        s.rate_p997_deg_s
    );
}

/// [`assert_requirements`] on a `summary.json`.
pub fn assert_requirements_json(v: &serde_json::Value) {
    let three = |k: &str| -> [f64; 3] {
        std::array::from_fn(|i| {
            v[k][i]
                .as_f64()
                .unwrap_or_else(|| panic!("summary.json: no number {k}[{i}]: {v}"))
        })
    };
    assert!(
        v["steady_state_samples"].as_u64().is_some_and(|n| n > 0),
        "no sample in the steady-state window: {v}"
    );
    let (p, r) = within_limits(three("pointing_p997_deg"), three("rate_p997_deg_s"));
    assert!(
        p.iter().chain(&r).all(|&ok| ok),
        "requirements not met (method.md limits): {v}"
    );
}

/// The horizon and Sun samples the estimator whose log is `estimator_log`
/// dropped because they came after the gyro sample of a later step, summed
/// over its processes (a restarted one logs its own line).
pub fn dropped_as_late(estimator_log: &Path) -> u64 {
    let log = std::fs::read_to_string(estimator_log)
        .unwrap_or_else(|e| panic!("{}: {e}", estimator_log.display()));
    log.lines()
        .filter(|l| l.contains("came after the gyro sample of a later step"))
        .filter_map(|l| l.split(" late=").nth(1))
        .filter_map(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .map(|n| n.parse::<u64>().expect("a count"))
        .sum()
}

/// The requirements of a realtime run (`summary.json`), whose estimator
/// logged to `estimator_log`. In realtime the estimator drops a horizon or
/// Sun sample that comes after the gyro sample of a later step (it has
/// published that step's estimate already): on a machine too busy to keep
/// the loop's pace, it flies on fewer observations, and its rate error can
/// exceed the limits while nothing is wrong with the loop. So the pointing
/// requirement (1°, 20× the worst seen starved) is asserted always, and the
/// rate requirement when at most 20 % of the steps lost an observation that
/// way, as the run itself logged. Measured beside `stress-ng --cpu 2`: the
/// rate requirement held in every realtime test run with up to 11 % of the
/// steps late, and failed with 45 % (the one-CPU example sharing its CPU
/// with the load). The figures of a starved loop are the realtime bench's
/// (`cargo bench --workspace --bench realtime`).
pub fn assert_requirements_realtime(v: &serde_json::Value, estimator_log: &Path) {
    let late = dropped_as_late(estimator_log);
    let steps = v["latency"]["hops"]
        .as_array()
        .and_then(|h| h.iter().find(|h| h["name"] == "truth → gyro"))
        .and_then(|h| h["count"].as_u64())
        .unwrap_or_else(|| panic!("summary.json: no truth → gyro hop: {v}"));
    if late * 5 <= steps {
        return assert_requirements_json(v);
    }
    let pointing: [f64; 3] = std::array::from_fn(|i| {
        v["pointing_p997_deg"][i]
            .as_f64()
            .unwrap_or_else(|| panic!("summary.json: no pointing_p997_deg[{i}]: {v}"))
    });
    let (p, _) = within_limits(pointing, [0.0; 3]);
    assert!(
        p.iter().all(|&ok| ok),
        "pointing requirement not met (method.md limits): {v}"
    );
    use std::io::Write as _;
    let _ = writeln!(
        std::io::stderr(),
        "NOTE: rate requirement not judged: {late} observations of {steps} steps came late (the machine could not keep the loop's pace)"
    );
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

/// The Python of the environment launch/setup.sh makes (with the iceoryx2,
/// mcap, mcap-ros2-support and websockets packages).
pub fn python() -> PathBuf {
    let p = root().join("target/pyenv/bin/python");
    assert!(
        p.exists(),
        "{} missing: run launch/setup.sh (launch/test.sh does)",
        p.display()
    );
    p
}

/// `node` with the packages of tests/node (launch/setup.sh installs both;
/// without them the test fails, as without [`python`]), in tests/node so
/// that its scripts find their `node_modules`.
pub fn node() -> std::process::Command {
    let dir = root().join("tests/node");
    assert!(
        dir.join("node_modules/@mcap/core").exists(),
        "{} missing: run launch/setup.sh (launch/test.sh does)",
        dir.join("node_modules").display()
    );
    let mut cmd = std::process::Command::new("node");
    cmd.current_dir(dir);
    cmd
}

/// One JSON object per line of a reader's output (it must have succeeded).
pub fn json_lines(o: &std::process::Output, what: &str) -> Vec<serde_json::Value> {
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{what}: {e}: {l}")))
        .collect()
}

/// What tests/python/mcap_cut.py reads in each of `files` (`how`:
/// `stream`, the Python `mcap` stream reader, or `indexed`, its indexed
/// reader), one object per file, in order.
pub fn mcap_cut<P: AsRef<std::ffi::OsStr>>(how: &str, files: &[P]) -> Vec<serde_json::Value> {
    let o = output(
        std::process::Command::new(python())
            .arg(root().join("tests/python/mcap_cut.py"))
            .arg(how)
            .args(files),
        "tests/python/mcap_cut.py",
    );
    json_lines(&o, "tests/python/mcap_cut.py")
}

/// What tests/node/mcap_stream.mjs (`@mcap/core`'s `McapStreamReader`)
/// reads in each of `files`, one object per file, in order.
pub fn mcap_stream<P: AsRef<std::ffi::OsStr>>(files: &[P]) -> Vec<serde_json::Value> {
    let o = output(
        node().arg("mcap_stream.mjs").args(files),
        "tests/node/mcap_stream.mjs",
    );
    json_lines(&o, "tests/node/mcap_stream.mjs")
}

/// [`python`] for `test`, or `None` after [`prerequisite`] has said why it
/// is missing (a failure in CI).
pub fn python_for(test: &str) -> Option<PathBuf> {
    let p = root().join("target/pyenv/bin/python");
    prerequisite(
        test,
        p.exists(),
        &format!("{} is missing (launch/setup.sh makes it)", p.display()),
    )
    .then_some(p)
}

/// This run is CI's: `CI` is set to anything but `false` or `0`
/// (`.ci/run` sets `CI=true`, as CI services do).
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false" && v != "0")
}

/// Whether `test` can run: `ok` says its prerequisite (a tool, a
/// permission, a package) is there. When it is not, the test fails in CI,
/// where launch/setup.sh installs everything, and elsewhere prints one
/// `SKIPPED: <test>: <why>` line past the harness's capture, which
/// launch/test.sh counts; the caller then returns.
pub fn prerequisite(test: &str, ok: bool, why: &str) -> bool {
    if ok {
        return true;
    }
    assert!(
        !in_ci(),
        "{test}: cannot run: {why} (CI=true: launch/setup.sh installs what the tests need)"
    );
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr(), "SKIPPED: {test}: {why}");
    false
}

/// A fresh scratch folder for test `name` of this process.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atitude-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch");
    d
}

/// Start `atitude run SCENARIO --out OUT`, its output piped.
pub fn spawn_run(scenario: &Path, out: &Path) -> std::process::Child {
    let mut cmd = atitude();
    cmd.arg("run").arg(scenario).arg("--out").arg(out);
    spawn(&mut cmd, "atitude run")
}

/// `cmd` starts and succeeds within a minute (a tool the tests need is
/// there and works).
pub fn tool_runs(cmd: &mut std::process::Command) -> bool {
    use std::os::unix::process::CommandExt;
    cmd.stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .process_group(0);
    match cmd.spawn() {
        Ok(c) => matches!(
            wait_within(c, std::time::Duration::from_secs(60)),
            Some(Ok(o)) if o.status.success()
        ),
        Err(_) => false,
    }
}

/// `atitude` (the command under test), not yet started.
pub fn atitude() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_atitude"))
}

/// Start `cmd` with its output piped, no input, in a process group of its
/// own (so that [`wait_within`] can stop it with everything it started).
pub fn spawn(cmd: &mut std::process::Command, what: &str) -> std::process::Child {
    use std::os::unix::process::CommandExt;
    cmd.stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .process_group(0)
        .spawn()
        .unwrap_or_else(|e| panic!("{what} does not start: {e}"))
}

/// How long a test waits for one command, at most: a liveness bound,
/// never a speed target (a one-orbit lockstep run takes seconds; a loaded
/// 2-core machine may take ten times as long).
pub const DEADLINE: std::time::Duration = std::time::Duration::from_secs(600);

/// Run `cmd` to its end ([`spawn`]), at most [`DEADLINE`]: its output.
/// Past that it is killed with what it started, and the test fails naming
/// `what`.
pub fn output(cmd: &mut std::process::Command, what: &str) -> std::process::Output {
    output_within(cmd, DEADLINE, what)
}

/// [`output`] with another deadline.
pub fn output_within(
    cmd: &mut std::process::Command,
    within: std::time::Duration,
    what: &str,
) -> std::process::Output {
    wait_or_kill(spawn(cmd, what), within, what)
}

/// Run `atitude ARGS` to its end: its output, and the pid it ran as (the
/// name of the iceoryx2 domain it made, for [`leftovers`]).
pub fn atitude_cmd(args: &[&str]) -> (std::process::Output, u32) {
    let what = format!("atitude {}", args.join(" "));
    let child = spawn(atitude().args(args), &what);
    let pid = child.id();
    (wait_or_kill(child, DEADLINE, &what), pid)
}

/// `atitude CMD SCENARIO --out OUT` (`run` or `sim`) to its end: its
/// output and pid.
pub fn on_scenario(cmd: &str, scenario: &Path, out: &Path) -> (std::process::Output, u32) {
    atitude_cmd(&[
        cmd,
        scenario.to_str().expect("utf-8 path"),
        "--out",
        out.to_str().expect("utf-8 path"),
    ])
}

/// `atitude run SCENARIO --out OUT`, which must succeed: its stdout and pid.
pub fn run_ok(scenario: &Path, out: &Path) -> (String, u32) {
    let (o, pid) = on_scenario("run", scenario, out);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "atitude run {}:\n{text}\n{}",
        scenario.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    (text, pid)
}

/// `atitude run SCENARIO --out OUT ARGS…` to its end (or killed at
/// [`DEADLINE`]): exit code, stdout, stderr, the launcher's pid.
pub fn run_args(scenario: &Path, out: &Path, args: &[&str]) -> (Option<i32>, String, String, u32) {
    let child = spawn(
        atitude()
            .arg("run")
            .arg(scenario)
            .arg("--out")
            .arg(out)
            .args(args),
        "atitude run",
    );
    let pid = child.id();
    let o = wait_or_kill(child, DEADLINE, "atitude run");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        pid,
    )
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

/// `atitude export LOG` into `LOG/../export`, then the integer columns
/// `cols` of `<topic>.csv`, row by row.
pub fn exported(log: &Path, topic: &str, cols: &[&str]) -> Vec<Vec<u64>> {
    let o = output(atitude().arg("export").arg(log), "atitude export");
    assert!(
        o.status.success(),
        "export: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let dir = log.parent().expect("a run folder").join("export");
    let text = std::fs::read_to_string(dir.join(format!("{topic}.csv"))).expect("exported CSV");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let idx: Vec<usize> = cols
        .iter()
        .map(|c| {
            head.iter()
                .position(|h| h == c)
                .unwrap_or_else(|| panic!("no column {c}"))
        })
        .collect();
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            idx.iter()
                .map(|&i| v[i].parse().expect("an integer"))
                .collect()
        })
        .collect()
}

/// Pixels of `img` in exactly the colour `rgb`.
pub fn pixels_of(img: &image::RgbImage, rgb: [u8; 3]) -> usize {
    img.pixels().filter(|p| p.0 == rgb).count()
}

/// The colours a plot draws its series in (roll, pitch, yaw or x, y, z).
pub fn axis_colours() -> [[u8; 3]; 3] {
    atitude_analysis::plot::COLORS.map(|c| [c.0, c.1, c.2])
}

/// Wait for `child` to end, at most `within`: its output, or `None` once
/// it has been killed past that.
pub fn wait_within(
    child: std::process::Child,
    within: std::time::Duration,
) -> Option<std::io::Result<std::process::Output>> {
    let pid = child.id();
    let (tx, rx) = std::sync::mpsc::channel();
    let waiter = std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    let r = rx.recv_timeout(within).ok();
    if r.is_none() {
        // SAFETY: SIGKILL to our own child, which has not been reaped
        // (the waiter thread still waits for it), and to the process
        // group it leads when [`spawn`] started it (a no-op otherwise).
        unsafe {
            libc::kill(-(pid as i32), libc::SIGKILL);
            libc::kill(pid as i32, libc::SIGKILL);
        }
    }
    let _ = waiter.join();
    r
}

/// Wait for `child` to end, at most `within`: its output, or, past that,
/// it is killed and the test fails naming `what` (a hang must not stall
/// the suite).
pub fn wait_or_kill(
    child: std::process::Child,
    within: std::time::Duration,
    what: &str,
) -> std::process::Output {
    match wait_within(child, within) {
        Some(o) => o.expect("the child's output"),
        None => panic!("{what}: still running after {within:?}: killed"),
    }
}
