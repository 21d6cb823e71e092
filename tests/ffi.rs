//! Components in C and C++ (crates/ffi, docs/c-api.md): the generated
//! header is valid C99, C11 and C++17 and agrees with the Rust layouts as a
//! C compiler lays them out; the C99 filter of examples/c-estimator flies
//! the nominal loop bit for bit, replays bit for bit, and rejoins bit for
//! bit after a SIGKILL; so does the C++17 law C of examples/cpp-controller; noise-free C sensors (horizon, gyro) match the
//! Rust models with zero noise; a program on the wrong entry point is
//! refused; a C component that fails (an error code, a NaN, a
//! crash, a hang) is named with its cause; bad use of the API returns a
//! status; the C programs run clean under ASan and UBSan. `launch/test.sh`
//! builds them with CMake (target/c-estimator, target/cpp-controller,
//! target/c-tests, target/c-asan); a missing compiler or program
//! fails in CI.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{atitude, nothing_left, root, scratch};

fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A C program that launch/test.sh builds, or `None` after saying why not:
/// it is missing, or older than the library or the header it is built on
/// (a build that failed, or `cargo test` without launch/test.sh after a
/// change), and would test old code.
fn program(test: &str, rel: &str) -> Option<PathBuf> {
    let p = root().join(rel);
    let modified = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let newest_input = [
        "target/release/libatitude_ffi.a",
        "crates/ffi/include/atitude.h",
    ]
    .iter()
    .filter_map(|f| modified(&root().join(f)))
    .max();
    let why = match (modified(&p), newest_input) {
        (None, _) => "is missing",
        (Some(built), Some(input)) if built < input => {
            "is older than libatitude_ffi.a or atitude.h"
        }
        _ => "",
    };
    common::prerequisite(
        test,
        why.is_empty(),
        &format!(
            "{} {why} (launch/test.sh builds it with CMake)",
            p.display()
        ),
    )
    .then_some(p)
}

/// A finished run of `atitude run SCENARIO --out OUT ARGS…`: what it
/// printed, the log of one of its roles, its `trajectory.csv`.
struct Flown {
    stdout: String,
    log: String,
    trajectory: Vec<u8>,
}

/// `atitude run` that must end well and leave nothing behind (`what`
/// names it in a failure), with the log of `role`.
fn fly(
    scenario: &std::path::Path,
    out: &std::path::Path,
    args: &[&str],
    role: &str,
    what: &str,
) -> Flown {
    let (code, stdout, stderr, pid) = common::run_args(scenario, out, args);
    assert_eq!(code, Some(0), "{what}: {stdout}\n{stderr}");
    nothing_left(pid, out);
    let log = std::fs::read_to_string(out.join(format!("logs/{role}.log")))
        .unwrap_or_else(|e| panic!("{what}: logs/{role}.log: {e}"));
    let trajectory = std::fs::read(out.join("trajectory.csv"))
        .unwrap_or_else(|e| panic!("{what}: trajectory.csv: {e}"));
    Flown {
        stdout,
        log,
        trajectory,
    }
}

/// `launch/c-<role>.toml` (the program `c` under `[roles.<role>]`) and the
/// same scenario with the role killed at 300 s and restarted, against
/// `launch/nominal.toml`, lockstep, seed 7, 1000 s: the role's log says
/// `banner` in the C runs only, the killed one restarts and rejoins from
/// the log, and all three `trajectory.csv` are the same bytes.
fn swapped_is_bit_for_bit_and_rejoins(c: &Path, role: &str, banner: &str, dir: &Path) {
    let name = c
        .file_name()
        .expect("a program")
        .to_string_lossy()
        .into_owned();
    let scenario = root().join(format!("launch/c-{role}.toml"));
    let text = std::fs::read_to_string(&scenario).expect("scenario");
    let exec = format!("exec = \"../target/c-{role}/{name}\"");
    assert!(text.contains(&exec), "{}: {exec}", scenario.display());
    let killed = dir.join("killed.toml");
    std::fs::write(
        &killed,
        format!(
            "{}\n[[faults]]\nkind = \"kill\"\nrole = \"{role}\"\nat_s = 300.0\n",
            text.replace(
                &exec,
                &format!("exec = \"{}\"\non_failure = \"restart\"", c.display())
            )
        ),
    )
    .expect("scenario");
    let args = ["--seed", "7", "--duration", "1000"];
    let mut trajectories = Vec::new();
    for (what, scenario) in [
        ("rust", root().join("launch/nominal.toml")),
        ("c", scenario),
        ("c-killed", killed),
    ] {
        let Flown {
            stdout,
            log,
            trajectory,
        } = fly(&scenario, &dir.join(what), &args, role, what);
        assert_eq!(
            log.contains(banner),
            what != "rust",
            "{what}: the {role} that ran:\n{log}"
        );
        if what == "c-killed" {
            assert!(
                stdout.contains(&format!("restarting `{role}`")),
                "{what}: {stdout}"
            );
            assert!(
                log.contains("rejoining the run: replaying the log"),
                "{what}: {log}"
            );
        }
        trajectories.push(trajectory);
    }
    assert!(
        trajectories[0].len() > 100_000,
        "{} bytes",
        trajectories[0].len()
    );
    assert!(
        trajectories[1] == trajectories[0],
        "the C {role}'s trajectory differs from the Rust {role}'s"
    );
    assert!(
        trajectories[2] == trajectories[0],
        "the trajectory of the C {role} killed at 300 s differs"
    );
}

/// The header compiles as strict C99, C11 and C++17 with every warning an
/// error, and a program built with it prints each message's size and each
/// field's offset as the C compiler lays them out: the Rust layouts'.
#[test]
fn the_header_is_valid_c99_c11_and_cpp17_and_lays_the_messages_out_as_rust_does() {
    let test = "the_header_is_valid_c99_c11_and_cpp17_and_lays_the_messages_out_as_rust_does";
    let have = |cc: &str| {
        Command::new(cc)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !common::prerequisite(
        test,
        have("gcc") && have("g++"),
        "gcc and g++ are missing (launch/setup.sh installs them)",
    ) {
        return;
    }
    let dir = scratch("ffi-header");
    let include = root().join("crates/ffi/include");
    let mut src = String::from("#include <stdio.h>\n#include \"atitude.h\"\nint main(void) {\n");
    let mut want = String::new();
    for l in atitude_msgs::layouts() {
        let name = atitude_msgs::c::struct_name(l.rust_name);
        src += &format!("    printf(\"{name} %u\\n\", (unsigned)sizeof({name}));\n");
        want += &format!("{name} {}\n", l.size);
        for f in l.fields.iter().filter(|f| !f.name.starts_with("header.")) {
            src += &format!(
                "    printf(\"{name}.{0} %u\\n\", (unsigned)offsetof({name}, {0}));\n",
                f.name
            );
            want += &format!("{name}.{} {}\n", f.name, f.offset);
        }
    }
    src += "    return 0;\n}\n";
    for (cc, std, ext) in [
        ("gcc", "c99", "c"),
        ("gcc", "c11", "c"),
        ("g++", "c++17", "cpp"),
    ] {
        let file = dir.join(format!("layout-{std}.{ext}"));
        std::fs::write(&file, &src).expect("source");
        let exe = dir.join(format!("layout-{std}"));
        let o = common::output(
            Command::new(cc)
                .arg(format!("-std={std}"))
                .args(["-Wall", "-Wextra", "-pedantic", "-Werror", "-I"])
                .arg(&include)
                .arg(&file)
                .arg("-o")
                .arg(&exe),
            cc,
        );
        assert!(
            o.status.success(),
            "{cc} -std={std}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let o = common::output(&mut Command::new(&exe), "the layout program");
        assert_eq!(String::from_utf8_lossy(&o.stdout), want, "{cc} -std={std}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The C99 filter in place of the Rust estimator, lockstep, seed 7, 1000 s:
/// `trajectory.csv` is byte for byte the Rust loop's; `atitude replay
/// --with` it on the Rust loop's log finds every estimate identical; and
/// killed at 300 s and restarted, it rejoins from the log and the
/// trajectory is still the same bytes.
#[test]
fn the_c_estimator_flies_the_loop_bit_for_bit_and_rejoins_after_a_kill() {
    let _one = serial();
    let test = "the_c_estimator_flies_the_loop_bit_for_bit_and_rejoins_after_a_kill";
    let Some(c) = program(test, "target/c-estimator/atitude-c-estimator") else {
        return;
    };
    let dir = scratch("ffi-estimator");
    swapped_is_bit_for_bit_and_rejoins(
        &c,
        "estimator",
        "C estimator: the 6-state kinematic filter",
        &dir,
    );
    let o = common::output(
        atitude()
            .arg("replay")
            .arg(dir.join("rust/flight.mcap"))
            .args(["--role", "estimator", "--with"])
            .arg(&c)
            .arg("--check"),
        "atitude replay",
    );
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && said.contains("10001 published: identical"),
        "{said}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The plant in C99 (examples/c-plant, `launch/c-plant.toml`), the clock of
/// the loop: with seed 7 over 1000 s its `trajectory.csv` is byte for byte
/// the Rust plant's; killed at 300 s and restarted, it rejoins from the log
/// (the plant integrates again from step 0 on the logged commands) and the
/// trajectory is still the same bytes; in realtime (×50, 60 s) it ticks 601
/// times and the log holds each truth step once and in order (but what the
/// recorder says it lost); and with eclipses and 4 RK4 sub-steps it is the
/// Rust plant's bit for bit too.
#[test]
fn the_c_plant_flies_the_loop_bit_for_bit_rejoins_after_a_kill_and_ticks_in_realtime() {
    let _one = serial();
    let test = "the_c_plant_flies_the_loop_bit_for_bit_rejoins_after_a_kill_and_ticks_in_realtime";
    let Some(c) = program(test, "target/c-plant/atitude-c-plant") else {
        return;
    };
    let dir = scratch("ffi-plant");
    swapped_is_bit_for_bit_and_rejoins(
        &c,
        "plant",
        "C plant: the truth dynamics of examples/c-plant",
        &dir,
    );
    let scenario = std::fs::read_to_string(root().join("launch/c-plant.toml")).expect("scenario");
    let exec = "exec = \"../target/c-plant/atitude-c-plant\"";
    // realtime: the C plant owns the clock; 60 s at ×50 is 601 base steps
    let realtime = dir.join("realtime.toml");
    std::fs::write(
        &realtime,
        format!(
            "clock = \"realtime\"\n{}\n[runtime]\npace = 50.0\n",
            scenario.replace(exec, &format!("exec = \"{}\"", c.display()))
        ),
    )
    .expect("scenario");
    let Flown { log, .. } = fly(
        &realtime,
        &dir.join("realtime"),
        &["--seed", "7", "--duration", "60"],
        "plant",
        "realtime",
    );
    assert!(
        log.contains("C plant: the truth dynamics of examples/c-plant")
            && log.contains("realtime ticks ticks=601"),
        "realtime: the C plant's 601 ticks:\n{log}"
    );
    // what the recorder logged of the truth stream, and what it says it
    // lost (overwritten in its queues before it read them: possible in
    // realtime on a busy machine; all streams)
    let recorder =
        std::fs::read_to_string(dir.join("realtime/logs/recorder.log")).expect("recorder.log");
    let lost: usize = recorder
        .lines()
        .find(|l| l.contains("log complete"))
        .and_then(|l| l.split(" lost=").nth(1))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no `log complete ... lost=N` in recorder.log:\n{recorder}"));
    let steps: Vec<u64> =
        common::exported(&dir.join("realtime/flight.mcap"), "truth", &["header_step"])
            .into_iter()
            .map(|r| r[0])
            .collect();
    assert!(
        steps.first() == Some(&0)
            && steps.last() == Some(&600)
            && steps.windows(2).all(|w| w[0] < w[1])
            && steps.len() + lost >= 601,
        "realtime: the truth of steps 0..=600 (60 s at δt = 0.1 s) logged each once and in \
         order, all but the {lost} message(s) the recorder lost: {} logged",
        steps.len()
    );
    // the plant's other paths, bit for bit: eclipses (the Sun sensor's
    // outage, launch/robustness/eclipse.toml: the shadow from about 2040 s)
    // and four RK4 sub-steps per base step, over 2500 s
    let eclipse = std::fs::read_to_string(root().join("launch/robustness/eclipse.toml"))
        .expect("scenario")
        + "\n[plant]\nsubsteps = 4\n";
    let mut trajectories = Vec::new();
    for (name, text) in [
        ("eclipse-rust", eclipse.clone()),
        (
            "eclipse-c",
            format!("{eclipse}\n[roles.plant]\nexec = \"{}\"\n", c.display()),
        ),
    ] {
        let sc = dir.join(format!("{name}.toml"));
        std::fs::write(&sc, text).expect("scenario");
        let f = fly(
            &sc,
            &dir.join(name),
            &["--seed", "7", "--duration", "2500"],
            "plant",
            name,
        );
        assert_eq!(
            f.log.contains("C plant: the truth dynamics"),
            name == "eclipse-c",
            "{name}: {}",
            f.log
        );
        trajectories.push(f.trajectory);
    }
    assert!(
        trajectories[0] == trajectories[1],
        "with eclipses and 4 sub-steps the C plant's trajectory differs from the Rust plant's"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A role that is not in the shipped loop, in C++ (examples/cpp-monitor),
/// declared in `launch/cpp-monitor.toml` (`[roles.monitor]` with `exec` and
/// `reads`) and launched by `atitude run` with nothing rebuilt: it reads
/// every estimate of the run (the lockstep loop waits for it), its counts
/// and alarms are those of the in-process run's estimates, and the loop
/// computes the nominal trajectory, bit for bit.
#[test]
fn a_cpp_role_of_your_own_is_declared_in_the_scenario_and_reads_every_estimate() {
    let _one = serial();
    let test = "a_cpp_role_of_your_own_is_declared_in_the_scenario_and_reads_every_estimate";
    if program(test, "target/cpp-monitor/atitude-cpp-monitor").is_none() {
        return;
    }
    let dir = scratch("ffi-monitor");
    let path = root().join("launch/cpp-monitor.toml");
    let declared = common::scenario("launch/cpp-monitor.toml");
    let graph = declared.graph().expect("its graph");
    assert_eq!(
        graph.sinks().map(|r| r.name).collect::<Vec<_>>(),
        ["monitor"]
    );
    let f = fly(
        &path,
        &dir.join("run"),
        &["--seed", "7", "--duration", "600"],
        "monitor",
        "the C++ monitor",
    );
    assert!(f.stdout.contains("8 processes"), "{}", f.stdout);
    // the same run in process, with the monitor's counts as an observer
    #[derive(Default)]
    struct Counts {
        estimates: u64,
        beyond: u64,
        alarms: u64,
        was_beyond: bool,
    }
    impl atitude_sim::Observer for Counts {
        fn on_step(&mut self, rec: &atitude_sim::StepRecord<'_>) {
            let worst = rec
                .estimate
                .angles_rad
                .iter()
                .map(|a| a.abs().to_degrees())
                .fold(0.0, f64::max);
            let beyond = worst > 1.0;
            self.estimates += 1;
            self.beyond += u64::from(beyond);
            self.alarms += u64::from(beyond != self.was_beyond);
            self.was_beyond = beyond;
            let alarm = atitude_msgs::bits::estimate_status::INTEGRITY_ALARM;
            self.alarms += u64::from(rec.estimate.status & alarm != 0);
        }
    }
    let mut sc = common::scenario("launch/nominal.toml");
    sc.seed = 7;
    sc.duration_s = 600.0;
    let (single, want) = {
        let mut c = atitude_sim::Components::new(&sc).expect("components");
        let t = atitude_sim::trajectory::Trajectory::new(Vec::new()).expect("header");
        let mut obs = (t, Counts::default());
        atitude_sim::run(&mut c, sc.n_steps(), &mut obs);
        (obs.0.finish().expect("flush"), obs.1)
    };
    assert_eq!(want.estimates, 6001);
    // the initial errors are 3°: beyond the limit at first, then within it
    assert!(want.beyond > 0 && want.beyond < 6001 && want.alarms >= 2);
    let summary = f
        .log
        .lines()
        .find(|l| l.contains("monitor summary"))
        .unwrap_or_else(|| panic!("no summary in: {}", f.log));
    assert!(
        summary.contains(&format!(
            "estimates={} beyond={} alarms={} ",
            want.estimates, want.beyond, want.alarms
        )),
        "{summary}: the in-process run gives {} estimates, {} beyond, {} alarms",
        want.estimates,
        want.beyond,
        want.alarms
    );
    let alarms = f
        .log
        .lines()
        .filter(|l| l.contains(" alarm: ") || l.contains(" alarm cleared: "))
        .count() as u64;
    assert_eq!(alarms, want.alarms, "{}", f.log);
    assert!(
        f.trajectory == single,
        "the trajectory changed with the monitor"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The C++17 law C in place of the Rust controller, lockstep, seed 7: the
/// nominal loop (1000 s), the gyro-averaging variant
/// (launch/law-c-averaging.toml, 600 s) and the nominal loop with the C++
/// controller killed at 300 s and restarted give `trajectory.csv` byte for
/// byte the Rust loop's, and `atitude replay --with` it on the Rust log
/// finds every command identical.
#[test]
fn the_cpp_controller_flies_the_loop_bit_for_bit() {
    let _one = serial();
    let test = "the_cpp_controller_flies_the_loop_bit_for_bit";
    let Some(cpp) = program(test, "target/cpp-controller/atitude-cpp-controller") else {
        return;
    };
    let dir = scratch("ffi-controller");
    let killed = dir.join("killed.toml");
    std::fs::write(
        &killed,
        format!(
            "{}\n[[faults]]\nkind = \"kill\"\nrole = \"controller\"\nat_s = 300.0\n",
            std::fs::read_to_string(root().join("launch/cpp-controller.toml"))
                .expect("scenario")
                .replace(
                    "exec = \"../target/cpp-controller/atitude-cpp-controller\"",
                    &format!("exec = \"{}\"\non_failure = \"restart\"", cpp.display()),
                )
        ),
    )
    .expect("scenario");
    let averaging = dir.join("averaging.toml");
    std::fs::write(
        &averaging,
        format!(
            "{}\n[roles.controller]\nexec = \"{}\"\n",
            std::fs::read_to_string(root().join("launch/law-c-averaging.toml")).expect("scenario"),
            cpp.display()
        ),
    )
    .expect("scenario");
    for (what, rust, cpp_sc, duration) in [
        (
            "nominal",
            root().join("launch/nominal.toml"),
            root().join("launch/cpp-controller.toml"),
            "1000",
        ),
        (
            "gyro averaging",
            root().join("launch/law-c-averaging.toml"),
            averaging,
            "600",
        ),
        // killed at 300 s and restarted: it rejoins from the log
        ("killed", root().join("launch/nominal.toml"), killed, "1000"),
    ] {
        let args = ["--seed", "7", "--duration", duration];
        let mut trajectories = Vec::new();
        for (name, sc) in [("rust", &rust), ("cpp", &cpp_sc)] {
            let Flown {
                stdout,
                log,
                trajectory,
            } = fly(
                sc,
                &dir.join(format!("{what}-{name}")),
                &args,
                "controller",
                &format!("{what}, {name}"),
            );
            assert_eq!(
                log.contains("C++ controller: law C"),
                name == "cpp",
                "{what}, {name}: the controller that ran:\n{log}"
            );
            if what == "killed" && name == "cpp" {
                assert!(
                    stdout.contains("restarting `controller`")
                        && log.contains("rejoining the run: replaying the log"),
                    "{stdout}\n{log}"
                );
            }
            trajectories.push(trajectory);
        }
        assert!(
            trajectories[0] == trajectories[1],
            "{what}: the C++ controller's trajectory differs from the Rust controller's"
        );
    }
    let o = common::output(
        atitude()
            .arg("replay")
            .arg(dir.join("nominal-rust/flight.mcap"))
            .args(["--role", "controller", "--with"])
            .arg(&cpp)
            .arg("--check"),
        "atitude replay",
    );
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && said.contains("1001 published: identical"),
        "{said}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The sensor and relay entry points: a noise-free horizon sensor, Sun
/// sensor and gyro block in C (tests/c/horizon.c, sun.c, gyro.c), each
/// against the Rust model with the same noise set to zero (horizon: a bias
/// of 0.02/−0.01°; Sun: over an eclipse, 4000 s; gyro: a constant drift of
/// 1/−0.5/0.7 °/h), lockstep, seed 7, 600 s: `trajectory.csv` byte for byte.
#[test]
fn c_sensors_play_the_horizon_the_sun_and_the_gyro_bit_for_bit() {
    let _one = serial();
    let test = "c_sensors_play_the_horizon_the_sun_and_the_gyro_bit_for_bit";
    let (Some(horizon), Some(sun), Some(gyro)) = (
        program(test, "target/c-tests/atitude-c-horizon"),
        program(test, "target/c-tests/atitude-c-sun"),
        program(test, "target/c-tests/atitude-c-gyro"),
    ) else {
        return;
    };
    let dir = scratch("ffi-sensors");
    let nominal = std::fs::read_to_string(root().join("launch/nominal.toml")).expect("scenario");
    for (role, exe, keys, said) in [
        (
            "horizon",
            &horizon,
            "[horizon]\nnoise_deg = 0.0\nbias_deg = [0.02, -0.01]\n[estimator]\nhorizon_noise_deg = 0.1\n",
            "C horizon: noise-free",
        ),
        (
            "sun",
            &sun,
            "[sun]\nnoise_deg = 0.0\neclipse = true\n[estimator]\nsun_noise_deg = 0.2\n",
            "C sun: noise-free",
        ),
        (
            "gyro",
            &gyro,
            "[gyro]\narw_rad_sqrt_s = 0.0\ndrift_rw_rad_s15 = 0.0\ninitial_drift_deg_h = [1.0, -0.5, 0.7]\n\
             [estimator]\narw_rad_sqrt_s = 1e-6\ndrift_rw_rad_s15 = 1e-9\n",
            "C gyro: noise-free",
        ),
    ] {
        let mut trajectories = Vec::new();
        for swapped in [false, true] {
            let sc = dir.join(format!("{role}-{swapped}.toml"));
            let exec = if swapped {
                format!("[roles.{role}]\nexec = \"{}\"\n", exe.display())
            } else {
                String::new()
            };
            std::fs::write(&sc, format!("{nominal}\n{keys}{exec}")).expect("scenario");
            let out = dir.join(format!("{role}-{swapped}"));
            // the Sun's case over an eclipse
            let duration = if role == "sun" { "4000" } else { "600" };
            let flown = fly(
                &sc,
                &out,
                &["--seed", "7", "--duration", duration],
                role,
                &format!("{role}, swapped {swapped}"),
            );
            let log = flown.log;
            assert_eq!(log.contains(said), swapped, "{role}: {log}");
            if role == "sun" && swapped {
                let valid: Vec<u64> = common::exported(&out.join("flight.mcap"), "sun", &["valid"])
                    .into_iter()
                    .map(|r| r[0])
                    .collect();
                assert!(
                    valid.contains(&0) && valid.contains(&1),
                    "the run has no eclipse and no Sun in view both"
                );
            }
            trajectories.push(flown.trajectory);
        }
        assert!(
            trajectories[0] == trajectories[1],
            "the C {role}'s trajectory differs from the Rust {role}'s"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A C estimator whose step returns an error code, publishes a NaN, dies of
/// SIGSEGV or never returns, at step 50 of a 100 s lockstep run: the run
/// stops with the role named and the cause (a hang: when its readers' input
/// time-out strikes, 10 s), and nothing is left running.
#[test]
fn a_failing_c_component_is_named_with_its_cause() {
    let _one = serial();
    let test = "a_failing_c_component_is_named_with_its_cause";
    let Some(faulty) = program(test, "target/c-tests/atitude-c-faulty") else {
        return;
    };
    let dir = scratch("ffi-faults");
    let nominal = std::fs::read_to_string(root().join("launch/nominal.toml")).expect("scenario");
    for (mode, cause) in [
        ("plant-error", "the component's step returned 7 at step 50"),
        (
            "plant-nan",
            "the component's truth of step 50 is not finite: omega_bi_b_rps[2] = NaN",
        ),
        ("error", "the component's step returned 7 at step 50"),
        (
            "nan",
            "the component's estimate of step 50 is not finite: angles_rad[1] = NaN",
        ),
        ("segv", "SIGSEGV"),
        // in lockstep its readers time out, and the launcher names the
        // process that stopped answering
        (
            "hang",
            "the loop stalled at `estimator`: it was still running but published nothing",
        ),
    ] {
        let role = if mode.starts_with("plant-") {
            "plant"
        } else {
            "estimator"
        };
        let scenario = dir.join(format!("{mode}.toml"));
        std::fs::write(
            &scenario,
            format!(
                "{nominal}\n[roles.{role}]\nexec = \"{}\"\nargs = [\"{mode}\", \"50\"]\n",
                faulty.display()
            ),
        )
        .expect("scenario");
        let out = dir.join(mode);
        let (code, stdout, stderr, pid) = common::run_args(&scenario, &out, &["--duration", "100"]);
        assert_ne!(code, Some(0), "{mode}: {stdout}\n{stderr}");
        if mode != "hang" {
            assert!(
                stderr.contains(&format!("role `{role}` failed")),
                "{mode}: {stderr}"
            );
        }
        let log = std::fs::read_to_string(out.join(format!("logs/{role}.log"))).unwrap_or_default();
        assert!(
            stderr.contains(cause) || log.contains(cause),
            "{mode}: `{cause}` in neither\n{stderr}\n{role}.log:\n{log}"
        );
        nothing_left(pid, &out);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A program that calls the entry point of another role than the one the
/// scenario names it for (the C++ controller under `[roles.estimator]`) is
/// refused at start-up with both roles named, not found by a time-out.
#[test]
fn the_wrong_entry_point_for_the_role_is_refused_at_start_up() {
    let _one = serial();
    let test = "the_wrong_entry_point_for_the_role_is_refused_at_start_up";
    let Some(cpp) = program(test, "target/cpp-controller/atitude-cpp-controller") else {
        return;
    };
    let dir = scratch("ffi-wrong-role");
    let sc = dir.join("wrong.toml");
    std::fs::write(
        &sc,
        format!(
            "{}\n[roles.estimator]\nexec = \"{}\"\n",
            std::fs::read_to_string(root().join("launch/nominal.toml")).expect("scenario"),
            cpp.display()
        ),
    )
    .expect("scenario");
    let out = dir.join("run");
    let (code, stdout, stderr, pid) = common::run_args(&sc, &out, &["--duration", "50"]);
    assert_ne!(code, Some(0), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("role `estimator` failed: exit code 2")
            && stderr.contains(
                "this program plays the role `controller`, but the launcher started it as `estimator`"
            ),
        "{stderr}"
    );
    // found by the program itself at start-up, not by the clock's wait for
    // a role that never comes up
    assert!(!stderr.contains("did not come up within"), "{stderr}");
    nothing_left(pid, &out);
    // the entry point of a role of your own, for a shipped role
    if let Some(monitor) = program(test, "target/cpp-monitor/atitude-cpp-monitor") {
        std::fs::write(
            &sc,
            format!(
                "{}\n[roles.gyro]\nexec = \"{}\"\n",
                std::fs::read_to_string(root().join("launch/nominal.toml")).expect("scenario"),
                monitor.display()
            ),
        )
        .expect("scenario");
        let out = dir.join("run-monitor");
        let (code, stdout, stderr, pid) = common::run_args(&sc, &out, &["--duration", "50"]);
        assert_ne!(code, Some(0), "{stdout}\n{stderr}");
        assert!(
            stderr.contains("role `gyro` failed: exit code 2")
                && stderr.contains("`gyro` is a role of the shipped loop, not one of your own"),
            "{stderr}"
        );
        nothing_left(pid, &out);
        // by hand, without the name `atitude run` gives it
        let o = common::output(
            Command::new(&monitor)
                .env_remove("ATITUDE_ROLE")
                .args(["--scenario"])
                .arg(root().join("launch/cpp-monitor.toml")),
            "the C++ monitor by hand",
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("learns its name from $ATITUDE_ROLE"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// NULL pointers, a missing step function, a call after the role's run:
/// each returns its status and says what was wrong.
#[test]
fn bad_use_of_the_c_api_returns_a_status_and_says_why() {
    let test = "bad_use_of_the_c_api_returns_a_status_and_says_why";
    let Some(faulty) = program(test, "target/c-tests/atitude-c-faulty") else {
        return;
    };
    let o = common::output(
        Command::new(&faulty)
            .arg("api")
            .arg("--scenario")
            .arg(root().join("launch/nominal.toml")),
        "atitude-c-faulty api",
    );
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "{out}\n{err}");
    let checks: Vec<&str> = out
        .lines()
        .filter(|l| l.starts_with("ok: ") || l.starts_with("FAILED: "))
        .collect();
    assert_eq!(checks.len(), 11, "{out}");
    assert!(checks.iter().all(|l| l.starts_with("ok: ")), "{out}");
    for said in [
        "atitude_param_f64: a NULL argument",
        "atitude_estimator_main: the step function is NULL",
        "atitude_plant_main: the step function is NULL",
        "atitude_plant_params_get: a NULL argument",
        "atitude_estimator_main: argv is NULL",
        "atitude_estimator_main: called again after the role's run",
        "atitude_controller_main: called again after the role's run",
        "atitude_log: the text is NULL",
    ] {
        assert!(err.contains(said), "`{said}` not said:\n{err}");
    }
}

/// The C estimator and plant, the C++ controller and monitor, and the API
/// checks built with AddressSanitizer and UndefinedBehaviorSanitizer (leak
/// detection on, any finding fatal): the API checks pass, a 300 s lockstep
/// run with the four instrumented components ends well with its trajectory
/// the Rust loop's and the monitor's summary logged, and none of them says
/// a word of a sanitizer finding.
#[test]
fn the_c_programs_run_clean_under_address_and_undefined_behaviour_sanitizers() {
    let _one = serial();
    let test = "the_c_programs_run_clean_under_address_and_undefined_behaviour_sanitizers";
    let (Some(api), Some(est), Some(plant), Some(ctl), Some(mon)) = (
        program(test, "target/c-asan/atitude-c-faulty"),
        program(test, "target/c-asan/atitude-c-estimator"),
        program(test, "target/c-asan/atitude-c-plant"),
        program(test, "target/c-asan/atitude-cpp-controller"),
        program(test, "target/c-asan/atitude-cpp-monitor"),
    ) else {
        return;
    };
    let sanitizers = [
        ("ASAN_OPTIONS", "detect_leaks=1:halt_on_error=1:exitcode=99"),
        ("UBSAN_OPTIONS", "print_stacktrace=1:halt_on_error=1"),
    ];
    let finding = |text: &str| text.contains("Sanitizer") || text.contains("runtime error:");
    let o = common::output(
        Command::new(&api)
            .arg("api")
            .arg("--scenario")
            .arg(root().join("launch/nominal.toml"))
            .envs(sanitizers),
        "atitude-c-faulty api (sanitized)",
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && !finding(&err), "{err}");
    let dir = scratch("ffi-asan");
    let scenario = dir.join("asan.toml");
    std::fs::write(
        &scenario,
        std::fs::read_to_string(root().join("launch/c-estimator.toml"))
            .expect("scenario")
            .replace(
                "exec = \"../target/c-estimator/atitude-c-estimator\"",
                &format!("exec = \"{}\"", est.display()),
            )
            + &format!(
                "\n[roles.plant]\nexec = \"{}\"\n\n[roles.controller]\nexec = \"{}\"\n\n[roles.monitor]\nexec = \"{}\"\nreads = [\"estimate\"]\n",
                plant.display(),
                ctl.display(),
                mon.display()
            ),
    )
    .expect("scenario");
    let args = ["--seed", "7", "--duration", "300"];
    let mut trajectories = Vec::new();
    for (name, sc) in [
        ("c", scenario),
        ("rust", root().join("launch/nominal.toml")),
    ] {
        let out = dir.join(name);
        let child = common::spawn(
            atitude()
                .arg("run")
                .arg(&sc)
                .arg("--out")
                .arg(&out)
                .args(args)
                .envs(sanitizers),
            "atitude run",
        );
        let pid = child.id();
        let o = common::wait_or_kill(child, common::DEADLINE, "atitude run");
        let log = std::fs::read_to_string(out.join("logs/estimator.log")).expect("estimator log");
        assert!(
            o.status.success(),
            "{name}: {}\n{log}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!finding(&log), "{name}: {log}");
        if name == "c" {
            for role in ["plant", "controller", "monitor"] {
                let log = std::fs::read_to_string(out.join(format!("logs/{role}.log")))
                    .unwrap_or_else(|e| panic!("{role}.log: {e}"));
                assert!(!finding(&log), "{role}: {log}");
                if role == "monitor" {
                    assert!(log.contains("monitor summary estimates="), "{log}");
                }
            }
        }
        nothing_left(pid, &out);
        trajectories.push(std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv"));
    }
    assert!(
        trajectories[0] == trajectories[1],
        "the sanitized C estimator's trajectory differs from the Rust estimator's"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
