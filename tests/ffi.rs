//! Components in C (crates/ffi, docs/c-api.md): the generated header is
//! valid C99, C11 and C++17 and agrees with the Rust layouts as a C
//! compiler lays them out; the C99 filter of examples/c-estimator flies the
//! nominal loop bit for bit, replays bit for bit, and rejoins bit for bit
//! after a SIGKILL; a C component that fails (an error code, a NaN, a
//! crash, a hang) is named with its cause; bad use of the API returns a
//! status. `launch/test.sh` builds the C programs with CMake
//! (target/c-estimator, target/c-tests); a missing compiler or program
//! fails in CI.

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::{atitude, nothing_left, root, scratch};

fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// A C program that launch/test.sh builds, or `None` after saying why not.
fn program(test: &str, rel: &str) -> Option<PathBuf> {
    let p = root().join(rel);
    common::prerequisite(
        test,
        p.exists(),
        &format!(
            "{} is missing (launch/test.sh builds it with CMake)",
            p.display()
        ),
    )
    .then_some(p)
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
    let args = ["--seed", "7", "--duration", "1000"];
    let mut trajectories = Vec::new();
    let killed = dir.join("killed.toml");
    std::fs::write(
        &killed,
        format!(
            "{}\n[[faults]]\nkind = \"kill\"\nrole = \"estimator\"\nat_s = 300.0\n",
            std::fs::read_to_string(root().join("launch/c-estimator.toml"))
                .expect("scenario")
                .replace(
                    "exec = \"../target/c-estimator/atitude-c-estimator\"",
                    &format!("exec = \"{}\"\non_failure = \"restart\"", c.display()),
                )
        ),
    )
    .expect("scenario");
    for (name, scenario) in [
        ("rust", root().join("launch/nominal.toml")),
        ("c", root().join("launch/c-estimator.toml")),
        ("c-killed", killed),
    ] {
        let out = dir.join(name);
        let (code, stdout, stderr, pid) = common::run_args(&scenario, &out, &args);
        assert_eq!(code, Some(0), "{name}: {stdout}\n{stderr}");
        nothing_left(pid, &out);
        let log = std::fs::read_to_string(out.join("logs/estimator.log")).expect("estimator log");
        assert_eq!(
            log.contains("C estimator: the 6-state kinematic filter"),
            name != "rust",
            "{name}: the estimator that ran:\n{log}"
        );
        if name == "c-killed" {
            assert!(
                stdout.contains("restarting `estimator`"),
                "{name}: {stdout}"
            );
            assert!(
                log.contains("rejoining the run: replaying the log"),
                "{name}: {log}"
            );
        }
        trajectories.push(std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv"));
    }
    assert!(
        trajectories[0].len() > 100_000,
        "{} bytes",
        trajectories[0].len()
    );
    assert!(
        trajectories[1] == trajectories[0],
        "the C estimator's trajectory differs from the Rust estimator's"
    );
    assert!(
        trajectories[2] == trajectories[0],
        "the trajectory of the C estimator killed at 300 s differs"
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
        let scenario = dir.join(format!("{mode}.toml"));
        std::fs::write(
            &scenario,
            format!(
                "{nominal}\n[roles.estimator]\nexec = \"{}\"\nargs = [\"{mode}\", \"50\"]\n",
                faulty.display()
            ),
        )
        .expect("scenario");
        let out = dir.join(mode);
        let (code, stdout, stderr, pid) = common::run_args(&scenario, &out, &["--duration", "100"]);
        assert_ne!(code, Some(0), "{mode}: {stdout}\n{stderr}");
        if mode != "hang" {
            assert!(
                stderr.contains("role `estimator` failed"),
                "{mode}: {stderr}"
            );
        }
        let log = std::fs::read_to_string(out.join("logs/estimator.log")).unwrap_or_default();
        assert!(
            stderr.contains(cause) || log.contains(cause),
            "{mode}: `{cause}` in neither\n{stderr}\nestimator.log:\n{log}"
        );
        nothing_left(pid, &out);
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
    assert_eq!(checks.len(), 10, "{out}");
    assert!(checks.iter().all(|l| l.starts_with("ok: ")), "{out}");
    for said in [
        "atitude_param_f64: a NULL argument",
        "atitude_estimator_main: the step function is NULL",
        "atitude_estimator_main: argv is NULL",
        "atitude_estimator_main: called again after the role's run",
        "atitude_controller_main: called again after the role's run",
        "atitude_log: the text is NULL",
    ] {
        assert!(err.contains(said), "`{said}` not said:\n{err}");
    }
}
