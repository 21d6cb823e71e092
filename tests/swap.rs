//! Swapping a component: the controller role played by a Python program
//! (iceoryx2 Python package, ctypes mirrors of the ICD) and by a Rust PD a
//! user could have written (examples/), selected from a scenario with no
//! change to the rest; and `atitude replay`, which feeds one role its
//! recorded inputs and compares its outputs with the recorded ones.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::root;

use common::atitude;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atitude-swap-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// One multi-process run at a time: on a 2-core machine, a realtime run
/// beside two lockstep ones would miss its deadlines for no fault of its own.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("json")
}

/// `atitude run` of a shipped scenario (or of an absolute path) into
/// `out`; the launcher's pid and output.
fn run(scenario: &str, out: &Path) -> (u32, Output) {
    let child = common::spawn(
        atitude()
            .arg("run")
            .arg(root().join(scenario))
            .arg("--out")
            .arg(out),
        &format!("atitude run {scenario}"),
    );
    let pid = child.id();
    (
        pid,
        common::wait_or_kill(child, common::DEADLINE, "atitude run"),
    )
}

/// The ctypes structures of examples/python/atitude_msgs.py have the Rust
/// layouts: type name, size, alignment, and every field's offset and size,
/// as Python's ctypes computes them.
#[test]
fn python_ctypes_layouts_match_the_rust_layouts() {
    let script = r#"
import ctypes, json, sys
sys.path.insert(0, sys.argv[1])
import atitude_msgs as m
out = {}
for name, t in m.TOPICS.items():
    c = t["type"]
    fields = []
    for f, ft in c._fields_:
        off = getattr(c, f).offset
        if f == "header":
            for hf, _ in m.Header._fields_:
                d = getattr(m.Header, hf)
                fields.append(["header." + hf, off + d.offset, d.size])
        else:
            fields.append([f, off, getattr(c, f).size])
    out[name] = dict(type_name=c.type_name(), size=ctypes.sizeof(c), align=ctypes.alignment(c), fields=fields)
print(json.dumps(out))
"#;
    let Some(py) = common::python_for("python_ctypes_layouts_match_the_rust_layouts") else {
        return;
    };
    let o = common::output(
        Command::new(py)
            .arg("-c")
            .arg(script)
            .arg(root().join("examples/python")),
        "python: the ctypes layouts",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let py: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let layouts = atitude_msgs::layouts();
    assert_eq!(py.as_object().map(|m| m.len()), Some(layouts.len()));
    for l in layouts {
        let p = &py[l.topic.name];
        assert_eq!(p["type_name"], l.type_name, "{}", l.topic.name);
        assert_eq!(p["size"], l.size, "{}", l.type_name);
        assert_eq!(p["align"], l.align, "{}", l.type_name);
        let fields = p["fields"].as_array().expect("fields");
        assert_eq!(fields.len(), l.fields.len(), "{}", l.type_name);
        for (f, pf) in l.fields.iter().zip(fields) {
            assert_eq!(pf[0], f.name, "{}", l.type_name);
            assert_eq!(pf[1], f.offset, "{}.{}", l.type_name, f.name);
            assert_eq!(pf[2], f.size(), "{}.{}", l.type_name, f.name);
        }
    }
}

/// The nominal loop with the controller played by the Python PD
/// (launch/python-controller.toml) and by the Rust PD example
/// (launch/rust-pd-controller.toml): both run to the end, meet the §8
/// pointing and rate requirements (p99.7 ≤ 1° and ≤ 3e-3/3e-3/5e-3 °/s over
/// 500–1500 s), give the same trajectory byte for byte (the same law in
/// IEEE double arithmetic), and leave nothing behind.
#[test]
fn python_and_rust_pd_controllers_run_the_loop() {
    let _one_at_a_time = serial();
    if common::python_for("python_and_rust_pd_controllers_run_the_loop").is_none() {
        return;
    }
    let dir = scratch("pd");
    let mut trajectories = Vec::new();
    for (scenario, out) in [
        ("launch/python-controller.toml", dir.join("python")),
        ("launch/rust-pd-controller.toml", dir.join("rust")),
    ] {
        let (pid, o) = run(scenario, &out);
        let stdout = String::from_utf8_lossy(&o.stdout);
        println!("{scenario}:\n{stdout}");
        assert!(
            o.status.success(),
            "{scenario}: {:?}\n{}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        );
        let s = json(&out.join("summary.json"));
        common::assert_requirements_json(&s);
        for i in 0..3 {
            let p = s["pointing_p997_deg"][i].as_f64().expect("number");
            let r = s["rate_p997_deg_s"][i].as_f64().expect("number");
            assert!(
                p <= 1.0 && r <= [3e-3, 3e-3, 5e-3][i],
                "{scenario}: axis {i}: {p} deg, {r} deg/s"
            );
        }
        common::nothing_left(pid, &out);
        trajectories.push(std::fs::read(out.join("trajectory.csv")).expect("trajectory"));
    }
    let log = std::fs::read_to_string(dir.join("python/logs/controller.log")).expect("log");
    assert!(
        log.contains("Python PD"),
        "the Python controller ran: {log}"
    );
    assert!(
        trajectories[0] == trajectories[1],
        "Python and Rust PD trajectories differ"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The Python controller in realtime (×25, 700 s), the estimator killed at
/// 300 s and restarted: the Python input takes the restarted publisher's
/// sequence, which starts again, as the Rust roles do (it used to fail on
/// the gap), the run goes to its end, the requirements hold over 500–700 s,
/// and the controller's last line counts the one estimator restart.
#[test]
fn the_python_controller_rides_out_an_estimator_restart_in_realtime() {
    let _one_at_a_time = serial();
    if common::python_for("the_python_controller_rides_out_an_estimator_restart_in_realtime")
        .is_none()
    {
        return;
    }
    let dir = scratch("py-restart");
    let sc = dir.join("py-restart.toml");
    std::fs::write(
        &sc,
        format!(
            "name = \"py-restart\"\nseed = 101\nduration_s = 700.0\nclock = \"realtime\"\n\
             [runtime]\npace = 25.0\n[summary]\nsteady_state_start_s = 500.0\n\
             [roles.controller]\nexec = \"{}\"\n[roles.estimator]\non_failure = \"restart\"\n\
             [[faults]]\nkind = \"kill\"\nrole = \"estimator\"\nat_s = 300.0\n",
            root().join("examples/python/pd-controller").display()
        ),
    )
    .expect("scenario");
    let out = dir.join("run");
    let (pid, o) = run(sc.to_str().expect("utf-8"), &out);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let log = std::fs::read_to_string(out.join("logs/controller.log")).expect("controller log");
    assert!(
        o.status.success(),
        "{stdout}\n{}\ncontroller.log:\n{log}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        log.contains("Python PD"),
        "the Python controller ran: {log}"
    );
    assert!(
        log.contains("publisher restarted") && log.contains("estimator restarts 1"),
        "{log}"
    );
    let s = json(&out.join("summary.json"));
    common::assert_requirements_realtime(&s, &out.join("logs/estimator.log"));
    common::nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `atitude replay`: every role whose outputs the log holds (all six but
/// the recorder, from the loop's graph), fed its recorded inputs by the
/// shipped program, reproduces every recorded output bit for bit; the PD
/// example in place of the controller gives a table of differences.
#[test]
fn replay_reproduces_the_recorded_outputs_bit_for_bit() {
    let _one_at_a_time = serial();
    let dir = scratch("replay");
    let out = dir.join("run");
    let o = common::output(
        atitude()
            .arg("run")
            .arg(root().join("launch/nominal.toml"))
            .args(["--duration", "600", "--out"])
            .arg(&out),
        "atitude run",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let log = out.join("flight.mcap");
    let roles: Vec<_> = atitude_msgs::LOOP
        .roles()
        .iter()
        .filter(|r| r.kind != atitude_msgs::graph::Kind::Recorder)
        .collect();
    assert_eq!(roles.len(), 6);
    for spec in roles {
        let role = spec.name;
        let j = dir.join(format!("{role}.json"));
        let o = common::output(
            atitude()
                .arg("replay")
                .arg(&log)
                .args(["--role", role, "--json"])
                .arg(&j),
            "atitude replay",
        );
        let stdout = String::from_utf8_lossy(&o.stdout);
        println!("{stdout}");
        assert!(
            o.status.success(),
            "{role}: {stdout}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let r = json(&j);
        assert_eq!(r["identical"], true, "{r}");
        // every logged output of the role: 6001 steps, commands at 601
        // control instants
        let outs = r["outputs"].as_array().expect("outputs");
        let logged: Vec<_> = spec
            .publishes
            .iter()
            .filter(|t| atitude_msgs::LOOP.logged().contains(t))
            .collect();
        assert_eq!(outs.len(), logged.len(), "{role}: {r}");
        for (o, t) in outs.iter().zip(logged) {
            let n = if t.spec().rate == atitude_msgs::graph::Rate::Control {
                601
            } else {
                6001
            };
            assert_eq!(o["topic"], t.name(), "{role}");
            assert_eq!(o["recorded"], n, "{role}: {o}");
            assert_eq!(o["replayed"], n, "{role}: {o}");
            assert_eq!(o["identical"], true, "{role}: {o}");
        }
    }
    // another implementation: the differences, and exit 1 with --check
    let pd = root().join("target/release/pd-controller");
    assert!(pd.exists(), "build it: cargo build --release --workspace");
    let j = dir.join("pd.json");
    let o = common::output(
        atitude()
            .arg("replay")
            .arg(&log)
            .args(["--role", "controller", "--with"])
            .arg(&pd)
            .arg("--json")
            .arg(&j)
            .arg("--check"),
        "atitude replay --with pd-controller",
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    println!("{stdout}");
    assert_eq!(o.status.code(), Some(1), "{stdout}");
    let r = json(&j);
    assert_eq!(r["identical"], false);
    let cmd = &r["outputs"][0];
    assert_eq!(cmd["missing"], 0);
    let fields: Vec<&str> = cmd["fields"]
        .as_array()
        .expect("fields")
        .iter()
        .filter_map(|f| f["field"].as_str())
        .collect();
    assert!(fields.contains(&"torque_b_nm"), "{fields:?}");
    assert!(
        stdout.contains("torque_b_nm") && stdout.contains("max |Δ|"),
        "{stdout}"
    );
    // a role with nothing in the log to compare is refused, naming those
    // that can be replayed
    let o = common::output(
        atitude()
            .arg("replay")
            .arg(&log)
            .args(["--role", "recorder"]),
        "atitude replay --role recorder",
    );
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("plant (→ truth)") && err.contains("gyro (→ gyro, gyro_truth)"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
