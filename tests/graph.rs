//! The loop's graph is declared once, and everything is derived from it:
//! a walk over the graph checks that every consumer agrees with it, and a
//! role added as one row and one binary (`examples/monitor-role`) runs in
//! the loop with nothing else changed (docs/architecture.md, "Add a role").

mod common;

use std::collections::BTreeSet;

use atitude_example_monitor::MONITOR;
use atitude_launch::specs::{process_specs, roles_here};
use atitude_launch::watchdog::watched;
use atitude_launch::{Outcome, rundir::RunDir};
use atitude_msgs::graph::{Kind, LOOP, Rate, TOPICS};
use atitude_msgs::{Role, TopicId};
use atitude_runtime::domain::Domain;
use common::{nothing_left, root, scenario, scratch};

/// Every consumer of the graph agrees with it: the launcher starts one
/// process per role, the clock waits for every role that announces itself,
/// the recorder logs every stream, the watchdog watches every role's output
/// with the inputs that drive it, the topics that cross between hosts are
/// those published on one host and read on another, the latency hops are
/// the graph's edges, and the ICD and the Python mirror list every role.
#[test]
fn every_consumer_agrees_with_the_graph() {
    let sc = scenario("launch/nominal.toml");
    let here = roles_here(&LOOP, &sc, None).expect("one host");
    assert_eq!(
        here.iter().map(|r| r.name).collect::<Vec<_>>(),
        LOOP.names()
    );
    let dir = scratch("graph-specs");
    let specs = process_specs(
        &LOOP,
        &sc,
        &here,
        None,
        &RunDir::new(&dir),
        &Domain::unique(),
        None,
    )
    .expect("specs (build first: cargo build --release --workspace)");
    for (spec, role) in specs.iter().zip(LOOP.roles()) {
        assert_eq!(spec.role, role.name);
        assert!(
            spec.exe.ends_with(format!("atitude-{}", role.name)),
            "{:?}",
            spec.exe
        );
        let awaited = spec
            .env
            .iter()
            .find(|(k, _)| k == atitude_runtime::role::ROLES_ENV)
            .map(|(_, v)| v.split(',').map(str::to_string).collect::<BTreeSet<_>>())
            .expect("the roles the clock waits for");
        let want: BTreeSet<String> = LOOP
            .roles()
            .iter()
            .filter(|r| r.kind != Kind::Clock)
            .map(|r| r.name.to_string())
            .collect();
        assert_eq!(awaited, want, "{}", role.name);
        assert_eq!(
            spec.args.iter().any(|a| a == "--log"),
            role.kind == Kind::Recorder
        );
    }
    // the recorder logs every topic that carries steps, and nothing else
    let streams: Vec<TopicId> = TOPICS
        .iter()
        .filter(|t| t.rate != Rate::Signal)
        .map(|t| t.id)
        .collect();
    assert_eq!(LOOP.logged(), streams);
    // the watchdog: one entry per role output, in the loop's order
    let w = watched(&LOOP);
    let outputs: Vec<TopicId> = TopicId::ALL
        .iter()
        .copied()
        .filter(|t| LOOP.owner(*t).is_some())
        .collect();
    assert_eq!(w.iter().map(|x| x.topic).collect::<Vec<_>>(), outputs);
    for x in &w {
        let role = LOOP.role(x.role).expect("a role of the graph");
        assert_eq!(role.output(), Some(x.topic));
        for i in &x.inputs {
            assert!(role.drives().any(|d| d == *i), "{}: {i}", x.role);
        }
    }
    // every split of the roles over two hosts: a topic crosses exactly when
    // it is published on one and read on the other
    let names = LOOP.names();
    for mask in 1..(1u32 << names.len()) - 1 {
        let on_a = |r: &str| mask & (1 << names.iter().position(|n| *n == r).unwrap()) != 0;
        let (a, b): (Vec<&str>, Vec<&str>) = names.iter().partition(|r| on_a(r));
        if !on_a(Role::Plant.name()) || !on_a(Role::Recorder.name()) {
            continue;
        }
        let text = format!(
            "[hosts.a]\nroles = {a:?}\nlisten = [\"tcp/127.0.0.1:1\"]\n[hosts.b]\nroles = {b:?}\nconnect = [\"tcp/127.0.0.1:1\"]\n"
        );
        let sc = atitude_scenario::Scenario::parse(&text, std::path::Path::new("split.toml"))
            .expect("a valid split");
        let c = sc.crossing(&LOOP, "a");
        for &t in TopicId::ALL {
            let pub_a = LOOP.publishers(t).any(|r| on_a(r.name));
            let read_b = LOOP.readers(t).any(|r| !on_a(r.name));
            assert_eq!(
                c.outbound.contains(&t),
                pub_a && read_b,
                "{a:?} | {b:?}: {t}"
            );
        }
    }
    // the ICD and the Python mirror name every role and every bit
    let icd = atitude_msgs::icd_markdown();
    let py = atitude_msgs::python::python_module();
    for r in LOOP.roles() {
        assert!(icd.contains(&format!("| `{}` |", r.name)), "{}", r.name);
        assert!(py.contains(&format!("\"{}\": dict(", r.name)), "{}", r.name);
    }
    for f in atitude_msgs::bits::BIT_FIELDS {
        for b in f.bits {
            assert!(icd.contains(&format!("| `{}` | `{}` |", f.field, b.name)));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A role added as one graph row (`MONITOR`, in the example's lib) and one
/// binary (`atitude-monitor`) runs in the lockstep loop: the launcher
/// starts it, the clock waits for it, it reads every estimate, and the
/// trajectory is the in-process one, bit for bit.
#[test]
fn a_role_added_as_one_row_and_one_binary_runs_in_the_loop() {
    let graph = LOOP.clone().with(MONITOR);
    graph.check().expect("the extended graph is sound");
    assert!(
        root().join("target/release/atitude-monitor").exists(),
        "build it: cargo build --release --workspace"
    );
    let dir = scratch("graph-monitor");
    let mut sc = scenario("launch/nominal.toml");
    sc.duration_s = 300.0;
    sc.seed = 7;
    let out = dir.join("run");
    let mut said = Vec::new();
    let outcome = atitude_launch::run(&graph, &sc, &out, None, |l| said.push(l.to_string()))
        .expect("the run starts");
    match outcome {
        Outcome::Ok(_) => {}
        Outcome::Failed { message, .. } => panic!("{message}\n{said:?}"),
        _ => panic!("the run did not finish: {said:?}"),
    }
    // the same run in process, with the monitor's tally as an observer
    struct Tallied(atitude_example_monitor::Tally);
    impl atitude_sim::Observer for Tallied {
        fn on_step(&mut self, rec: &atitude_sim::StepRecord<'_>) {
            self.0.add(rec.estimate.angles_rad, 1.0);
        }
    }
    let (single, want) = {
        let mut c = atitude_sim::Components::new(&sc).expect("components");
        let t = atitude_sim::trajectory::Trajectory::new(Vec::new()).expect("header");
        let mut obs = (t, Tallied(Default::default()));
        atitude_sim::run(&mut c, sc.n_steps(), &mut obs);
        (obs.0.finish().expect("flush"), obs.1.0)
    };
    // the monitor read every estimate of the run (3001 steps), and counted
    // what the in-process tally counts (the first seconds are beyond 1°:
    // the initial errors are 3°)
    assert_eq!(want.estimates, 3001);
    assert!(want.beyond > 0 && want.beyond < 3001, "{want:?}");
    let log = std::fs::read_to_string(out.join("logs/monitor.log")).expect("the monitor's log");
    let summary = log
        .lines()
        .find(|l| l.contains("monitor summary"))
        .unwrap_or_else(|| panic!("no summary in: {log}"));
    assert!(
        summary.contains(&format!(
            "estimates={} beyond={} ",
            want.estimates, want.beyond
        )),
        "{summary} against {want:?}"
    );
    assert!(log.contains("finished"), "{log}");
    // the clock waited for it
    let plant = std::fs::read_to_string(out.join("logs/plant.log")).expect("plant log");
    assert!(plant.contains("all roles ready"), "{plant}");
    // and the loop computed what it computes without it
    let multi = std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv");
    assert!(multi == single, "the trajectory changed with the monitor");
    nothing_left(std::process::id(), &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A role of your own, declared in the scenario (`[roles.monitor]` with
/// `exec` and `reads`), holds the lockstep loop back as the recorder does:
/// it says how far it has read on `consumed`. Hung (SIGSTOP) at 100 s of a
/// 6000 s run, the loop waits for it instead of overrunning its queue, and
/// the run stops naming it and how far it had read. A loop that did not
/// wait would run on to the end.
#[test]
fn a_hung_monitor_holds_the_lockstep_loop_and_is_named() {
    let exe = root().join("target/release/atitude-monitor");
    assert!(exe.exists(), "build it: cargo build --release --workspace");
    let dir = scratch("graph-monitor-hung");
    let path = nominal_with(
        &dir,
        &format!(
            "[runtime]\ntimeout_s = 3.0\nrun_timeout_s = 60.0\n\n[roles.monitor]\nexec = {exe:?}\nreads = [\"estimate\"]\n\n[[faults]]\nkind = \"hang\"\nrole = \"monitor\"\nat_s = 100.0\n"
        ),
    );
    let sc = atitude_scenario::Scenario::load(&path).expect("a valid scenario");
    let graph = sc.graph().expect("the scenario's graph");
    assert_eq!(
        graph.sinks().map(|r| r.name).collect::<Vec<_>>(),
        ["monitor"]
    );
    let out = dir.join("run");
    let (code, stdout, stderr, pid) =
        common::run_args(&path, &out, &["--seed", "7", "--duration", "6000"]);
    assert_ne!(
        code,
        Some(0),
        "the run went on without the hung monitor: {stdout}"
    );
    // "... `monitor` ... had read to step R ...": the launcher's diagnosis,
    // or the plant's time-out if it struck first
    assert!(
        stderr.contains("`monitor`"),
        "the monitor is not named: {stderr}"
    );
    let read: u64 = stderr
        .split("had read to step ")
        .nth(1)
        .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("the monitor and its step are not named: {stderr}"));
    // the loop stopped within the lag of where the monitor stopped reading
    let ctl = sc.ctl_steps();
    let lag = sc.runtime.recorder_lag_periods * ctl;
    let contents = atitude_runtime::log::read(&out.join("flight.mcap")).expect("the log");
    let last_truth = contents
        .records
        .iter()
        .filter(|r| r.topic == TopicId::Truth)
        .map(|r| atitude_runtime::log::Record::header(r).step)
        .max()
        .expect("truth was logged");
    assert!(
        read >= 1000 && last_truth <= read + lag + ctl,
        "the monitor read to step {read}, the plant went on to step {last_truth} (lag {lag} steps)"
    );
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A role that opens a port its row does not name is refused at start-up,
/// naming the role and the topic: the example monitor (which reads the
/// estimate) declared in a scenario as reading the Sun sensor.
#[test]
fn a_role_that_opens_a_port_its_row_does_not_name_is_refused() {
    let exe = root().join("target/release/atitude-monitor");
    assert!(exe.exists(), "build it: cargo build --release --workspace");
    let dir = scratch("graph-monitor-port");
    let path = nominal_with(
        &dir,
        &format!("[roles.monitor]\nexec = {exe:?}\nreads = [\"sun\"]\n"),
    );
    let out = dir.join("run");
    let (code, stdout, stderr, pid) = common::run_args(&path, &out, &["--duration", "50"]);
    assert_ne!(code, Some(0), "{stdout}");
    assert!(
        stderr.contains("role `monitor` failed")
            && stderr.contains(
                "opens a port to read `atitude/estimate`, which its row of the graph does not name (it may read sun)"
            ),
        "{stderr}"
    );
    // found at start-up, not by the clock's wait for it
    assert!(!stderr.contains("did not come up within"), "{stderr}");
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `launch/nominal.toml` and `extra`, as `dir/scenario.toml`.
fn nominal_with(dir: &std::path::Path, extra: &str) -> std::path::PathBuf {
    std::fs::create_dir_all(dir).expect("scratch");
    let nominal = std::fs::read_to_string(root().join("launch/nominal.toml")).expect("nominal");
    let path = dir.join("scenario.toml");
    std::fs::write(&path, format!("{nominal}\n{extra}")).expect("scenario");
    path
}
