//! Recovery in realtime: killed roles restarted by the launcher rejoin the
//! running loop; a delayed topic shows in the latency report and changes
//! nothing in lockstep. The realtime runs take the machine's two cores, so
//! the tests of this file run one at a time. Figures: docs/reliability.md.

mod common;

use std::path::Path;

use atitude_model::types::Truth;
use common::{json, nothing_left, run_ok, scratch};

fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// `atitude export` of a run folder's log, into `export/`.
fn export(run: &Path) {
    let x = common::output(
        common::atitude().arg("export").arg(run.join("flight.mcap")),
        "atitude export",
    );
    assert!(x.status.success(), "{}", String::from_utf8_lossy(&x.stderr));
}

/// Column `name` of an exported CSV, by step.
fn column(csv: &Path, name: &str) -> Vec<(u64, f64)> {
    let text = std::fs::read_to_string(csv).expect("csv");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    let step = head.iter().position(|c| *c == "header_step").expect("step");
    let col = head.iter().position(|c| *c == name).expect("column");
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[step].parse().expect("step"),
                f[col].parse().expect("number"),
            )
        })
        .collect()
}

/// Every restartable role is SIGKILLed in turn during a realtime run with
/// `on_failure = "restart"`: each is started again and rejoins without the
/// others restarting, the run ends normally and meets the requirements over
/// its steady state (after the last restart), the restarted gyro's drift
/// walk is the seed's at every step (it advanced over what it missed), and
/// nothing is left behind.
#[test]
fn killed_roles_are_restarted_and_rejoin_the_realtime_loop() {
    let _one = serial();
    let dir = scratch("restart");
    let out = dir.join("run");
    let sc = common::root().join("launch/faults/restart-roles.toml");
    let (_text, pid) = run_ok(&sc, &out);
    let events = std::fs::read_to_string(out.join("events.log")).expect("events.log");
    for role in ["gyro", "horizon", "estimator", "sun", "controller"] {
        assert!(
            events.contains(&format!("restarting `{role}` (restart 1 of 3")),
            "{role} not restarted:\n{events}"
        );
        // the role's log holds both lives; the plant's only one
        let log = std::fs::read_to_string(out.join(format!("logs/{role}.log"))).expect("log");
        assert_eq!(log.matches("INFO started").count(), 2, "{role}:\n{log}");
    }
    for role in ["plant", "recorder"] {
        let log = std::fs::read_to_string(out.join(format!("logs/{role}.log"))).expect("log");
        assert_eq!(log.matches("INFO started").count(), 1, "{role}");
    }
    // the estimator saw the gyro start again, the plant the controller
    let est = std::fs::read_to_string(out.join("logs/estimator.log")).expect("log");
    assert!(est.contains("publisher restarted") && est.contains("atitude/gyro"));
    let plant = std::fs::read_to_string(out.join("logs/plant.log")).expect("log");
    assert!(plant.contains("publisher restarted") && plant.contains("atitude/command"));
    // the steps without a message of every role in the log: a restart costs
    // a few wall milliseconds, more on a busy machine, but less than the
    // readers' time-out (runtime.timeout_s = 10 s of wall time, 250 s
    // simulated at pace 25, 2500 steps), or the run would have stopped: at
    // most the five restarts' worth, and fewer than the steps
    let bound = 5 * 2500;
    let left_out: u64 = events
        .lines()
        .find_map(|l| {
            l.split(" of 7001 steps lack")
                .next()
                .filter(|_| l.contains("steps lack"))
        })
        .map_or(0, |n| n.trim().parse().expect("count"));
    assert!(left_out <= bound.min(7000), "{left_out} steps incomplete");
    let s = json(&out.join("summary.json"));
    common::assert_requirements_realtime(&s, &out.join("logs/estimator.log"));
    for i in 0..3 {
        let w3 = s["within_3sigma_fraction"][i].as_f64().expect("fraction");
        assert!(w3 >= 0.99, "axis {i}: ±3σ {w3}");
    }
    // the restarted gyro's true drift equals the seed's drift walk, bit for
    // bit, before and after its restart at 150 s
    export(&out);
    let logged = column(&out.join("export/gyro_truth.csv"), "drift_b_rps_1");
    let scen = atitude_sim::Scenario::load(&sc).expect("scenario");
    let p = scen.params();
    let mut gyro = atitude_sim::harness::gyro(&p, scen.seed);
    let step = p.base_step_ns();
    let mut compared = (0, 0);
    let mut k = 0;
    for (kl, b) in logged {
        let mut drift = f64::NAN;
        while k <= kl {
            drift = gyro
                .sample(&Truth {
                    k,
                    t_ns: k * step,
                    ..Truth::default()
                })
                .1
                .drift_b_rps[1];
            k += 1;
        }
        assert_eq!(
            b.to_bits(),
            drift.to_bits(),
            "step {kl}: drift {b:e} vs {drift:e}"
        );
        if kl < 1500 {
            compared.0 += 1;
        } else {
            compared.1 += 1;
        }
    }
    // every step before the kill at 150 s (1500 of them), and the steps
    // after it but those of the gyro's one gap (below the readers' time-out,
    // 2500 steps, as above)
    assert!(
        compared.0 >= 1500 && compared.1 + 2500 >= 5501,
        "{compared:?}"
    );
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A controller that takes 0.4 s of wall time to come up (a slow-booting
/// flight computer: a wrapper script) is killed and restarted in a realtime
/// run ×25: while no command comes for more than a control period and one
/// base step, the plant's command watchdog applies zero torque, says so when it starts and
/// ends, and the commands of the restarted controller take over again.
#[test]
fn the_plant_watchdog_zeroes_the_torque_while_no_command_comes() {
    let _one = serial();
    let dir = scratch("watchdog");
    let exe = Path::new(env!("CARGO_BIN_EXE_atitude"))
        .parent()
        .expect("bin dir")
        .join("atitude-controller");
    let wrapper = dir.join("slow-controller");
    std::fs::write(
        &wrapper,
        format!("#!/bin/sh\nsleep 0.4\nexec {} \"$@\"\n", exe.display()),
    )
    .expect("wrapper");
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    let sc = dir.join("watchdog.toml");
    std::fs::write(
        &sc,
        format!(
            "name = \"watchdog\"\nseed = 101\nduration_s = 300.0\nclock = \"realtime\"\n[runtime]\npace = 25.0\n[summary]\nsteady_state_start_s = 250.0\n[roles.controller]\nexec = \"{}\"\non_failure = \"restart\"\n[[faults]]\nkind = \"kill\"\nrole = \"controller\"\nat_s = 150.0\n",
            wrapper.display()
        ),
    )
    .expect("scenario");
    let out = dir.join("run");
    let (_, pid) = run_ok(&sc, &out);
    let plant = std::fs::read_to_string(out.join("logs/plant.log")).expect("log");
    let fields_of = |needle: &str, field: &str| -> Vec<u64> {
        let v: Vec<u64> = plant
            .lines()
            .filter(|l| l.contains(needle))
            .map(|line| {
                line.split(&format!(" {field}="))
                    .nth(1)
                    .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
                    .and_then(|n| n.parse().ok())
                    .unwrap_or_else(|| panic!("no {field} in: {line}"))
            })
            .collect();
        assert!(!v.is_empty(), "no `{needle}` in the plant log:\n{plant}");
        v
    };
    // the episode of the kill is the longest: on a busy machine a command
    // more than a base step late starts a short one of its own
    let starts = fields_of("command watchdog: no command", "step");
    let lasts = fields_of("command watchdog: no command", "last_command_step");
    let ends = fields_of("command watchdog: commands again", "step");
    let i = (0..starts.len().min(ends.len()))
        .max_by_key(|&i| ends[i].saturating_sub(starts[i]))
        .expect("an episode");
    let (from, last, to) = (starts[i], lasts[i], ends[i]);
    // the last command the plant held came before the kill at 150 s (the
    // fault strikes at t ≥ 150 s of the loop's clock); the watchdog started
    // at the first step more than a control period and one base step (11
    // steps) after it, and ended when a command came again, after the
    // restarted controller's 0.4 s of start-up
    export(&out);
    let cmds = column(&out.join("export/command.csv"), "header_step");
    assert!(cmds.iter().any(|(k, _)| *k == last), "no command at {last}");
    assert!(last <= 1500, "last command before the kill: step {last}");
    assert_eq!(from, last + 12, "watchdog from step {from}");
    assert!(to > from, "watchdog until step {to}");
    // no command came from the last one to the watchdog's start; the first
    // that came after it is the restarted controller's, of a step after
    // the watchdog started and before the tick that took it (in realtime
    // the command of step k is taken at the first tick after it arrives:
    // k + 1, or later on a busy machine)
    let next = cmds
        .iter()
        .map(|(k, _)| *k)
        .filter(|k| *k > last)
        .min()
        .expect("the restarted controller's commands");
    assert!(
        next > from && next < to,
        "the first command after step {last} is of step {next}: the watchdog held from {from} to {to}"
    );
    // the torque the plant applied over the watchdog's span was zero
    for axis in 0..3 {
        let u = column(
            &out.join("export/truth.csv"),
            &format!("torque_applied_b_nm_{axis}"),
        );
        // the truth of step k carries the torque applied over [k−1, k]
        let zero = u.iter().filter(|(k, _)| (from + 1..=to).contains(k));
        assert!(zero.clone().count() as u64 == to - from, "axis {axis}");
        for (k, v) in zero {
            assert_eq!(*v, 0.0, "axis {axis} step {k}");
        }
        assert!(
            u.iter().any(|(k, v)| *k > to + 10 && *v != 0.0),
            "axis {axis}: no torque after"
        );
    }
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Commands delayed by 5 ms of wall time (0.2 s simulated) for 150 s of a
/// realtime run ×40: each of the 150 commands of the window is published
/// at least 5 ms after its estimate, and the latency report counts each as
/// a controller deadline miss (its period is 2.5 ms); the loop meets its
/// requirements through it.
#[test]
fn a_delayed_topic_shows_in_the_latency_report() {
    let _one = serial();
    let dir = scratch("delay-rt");
    let out = dir.join("run");
    let sc = common::root().join("launch/faults/delay-command.toml");
    let (_text, pid) = run_ok(&sc, &out);
    let s = json(&out.join("summary.json"));
    common::assert_requirements_realtime(&s, &out.join("logs/estimator.log"));
    // the fault itself, from the log: every command of 300 s ≤ t < 450 s
    // (steps 3000..4500, one per second) published ≥ 5 ms after its estimate
    export(&out);
    let est: std::collections::HashMap<u64, f64> =
        column(&out.join("export/estimate.csv"), "header_t_pub_mono_ns")
            .into_iter()
            .collect();
    let cmd = column(&out.join("export/command.csv"), "header_t_pub_mono_ns");
    let delayed: Vec<u64> = cmd
        .iter()
        .filter(|(k, t)| est.get(k).is_some_and(|e| t - e >= 5e6))
        .map(|(k, _)| *k)
        .collect();
    let window: Vec<u64> = (3000..4500).step_by(10).collect();
    assert!(
        window.iter().all(|k| delayed.contains(k)),
        "commands of the window not delayed: {:?}",
        window
            .iter()
            .filter(|k| !delayed.contains(k))
            .collect::<Vec<_>>()
    );
    // the controller's row: those 150, and any that a busy machine adds,
    // up to every output it judged
    let misses = s["latency"]["deadline_misses"]
        .as_array()
        .expect("deadline misses");
    let ctl = misses
        .iter()
        .find(|m| m["component"] == atitude_msgs::Role::Controller.name())
        .expect("the controller's row");
    let n = ctl["misses"].as_u64().expect("misses");
    let of = ctl["of"].as_u64().expect("of");
    assert!((150..=of).contains(&n), "controller misses {n}: {ctl}");
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same kind of fault in lockstep only slows the run: a gyro delayed
/// 2 ms per message for 10 s leaves the trajectory that of `atitude sim`,
/// byte for byte, and the truth → gyro hop shows the delay.
#[test]
fn a_delayed_topic_changes_nothing_in_lockstep() {
    let _one = serial();
    let dir = scratch("delay-ls");
    let sc = dir.join("delay-gyro.toml");
    std::fs::write(
        &sc,
        "name = \"delay-gyro\"\nseed = 7\nduration_s = 200.0\n[[faults]]\nkind = \"delay\"\ntopic = \"gyro\"\ndelay_ms = 2.0\nstart_s = 100.0\nend_s = 110.0\n",
    )
    .expect("scenario");
    let mut pid = 0;
    for cmd in ["run", "sim"] {
        let (o, p) = common::on_scenario(cmd, &sc, &dir.join(cmd));
        assert!(
            o.status.success(),
            "{cmd}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        if cmd == "run" {
            pid = p;
        }
    }
    let a = std::fs::read(dir.join("run/trajectory.csv")).expect("run");
    let b = std::fs::read(dir.join("sim/trajectory.csv")).expect("sim");
    assert!(
        a == b,
        "the delayed lockstep run differs from the in-process one"
    );
    let s = json(&dir.join("run/summary.json"));
    let hop = s["latency"]["hops"]
        .as_array()
        .expect("hops")
        .iter()
        .find(|h| h["name"] == "truth → gyro")
        .cloned()
        .expect("hop");
    let max = hop["max_us"].as_f64().expect("max");
    assert!(max >= 2_000.0, "truth → gyro max {max} µs");
    nothing_left(pid, &dir.join("run"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A role that hangs (SIGSTOP: alive, silent) in lockstep: the roles that
/// wait for it time out after `runtime.timeout_s`, the run stops with a
/// failure, and the launcher names the hung role from the recorder's log
/// (the topic that stopped first); the hung process is stopped too and
/// nothing is left behind.
#[test]
fn a_hung_role_is_named_when_the_loop_stalls() {
    let _one = serial();
    let dir = scratch("hang");
    let sc = common::root().join("launch/faults/hang-gyro.toml");
    let out = dir.join("run");
    let (o, pid) = common::on_scenario("run", &sc, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    let code = o.status.code().expect("an exit code");
    assert!(
        (3..=9).contains(&code),
        "exit {code}: {err}\n{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(
        err.contains("the loop stalled at `gyro`") && err.contains("`atitude/gyro`"),
        "{err}"
    );
    let events = std::fs::read_to_string(out.join("events.log")).expect("events.log");
    assert!(
        events.contains("injected fault: SIGSTOP to `gyro`"),
        "{events}"
    );
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// In realtime a hung role stops no one, so the launcher's watchdog finds
/// it: the gyro, SIGSTOPped at 100 s, is named within timeout_s / 2 (1 s
/// wall) with the topic it went silent on and the input that went on, is
/// killed and (with `on_failure = "restart"`) started again; it publishes
/// to the end of the run, and nobody else is blamed. Without a restart
/// policy the run stops with the gyro's exit code and the same reason.
/// Issue 22's soak, its second finding: the Sun hung at 60 s (the
/// recorder's log then waits for it and lags the loop) and the gyro killed
/// at 69 s. The kill strikes at 69 s of the loop's clock, while the log is
/// still at the Sun's last step, and the gyro is restarted; the Sun is
/// found hung and restarted too; the run ends normally.
#[test]
fn a_kill_strikes_on_the_loops_clock_while_the_log_lags() {
    let _one = serial();
    let dir = scratch("kill-lag");
    let sc = common::root().join("launch/faults/kill-while-sensor-hung.toml");
    let out = dir.join("run");
    let (_, pid) = run_ok(&sc, &out);
    let events = std::fs::read_to_string(out.join("events.log")).expect("events.log");
    let kill = events
        .lines()
        .find(|l| l.starts_with("injected fault: SIGKILL to `gyro`"))
        .unwrap_or_else(|| panic!("no kill: {events}"));
    let loop_s: f64 = kill
        .split("loop at t = ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|x| x.parse().ok())
        .expect("the loop's time");
    let logged_s: f64 = kill
        .split("logged up to t = ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|x| x.parse().ok())
        .expect("the log's time");
    // the loop's clock, not the log's: the log is held at the Sun's hang
    // (60 s), and the kill came at 69 s or after on the loop's clock, but
    // before the run's end (120 s), while restarts were still given
    assert!((69.0..120.0).contains(&loop_s), "{kill}");
    assert!(logged_s < 69.0, "{kill}");
    assert!(
        events.contains("restarting `gyro` (restart 1 of"),
        "{events}"
    );
    assert!(
        events.contains("restarting `sun` (restart 1 of"),
        "{events}"
    );
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 22's soak: the controller hung at 121 s, then its input, the
/// estimator, killed at 149 s and restarted. The hang is found after the
/// estimator is back and the controller is restarted too, long before the
/// run's end (300 s); the controller commands again up to the end.
#[test]
fn a_hang_is_found_while_another_role_restarts() {
    let _one = serial();
    let dir = scratch("hang-restart");
    let sc = common::root().join("launch/faults/hang-during-restart.toml");
    let out = dir.join("run");
    let (_, pid) = run_ok(&sc, &out);
    let events = std::fs::read_to_string(out.join("events.log")).expect("events.log");
    assert!(
        events.contains("restarting `estimator` (restart 1 of"),
        "{events}"
    );
    let found: Vec<&str> = events
        .lines()
        .filter(|l| l.contains("stopped answering"))
        .collect();
    assert_eq!(found.len(), 1, "{events}");
    let named: u64 = found[0]
        .strip_prefix("`controller` stopped answering: nothing on `atitude/command` after step ")
        .and_then(|r| r.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("the controller is not the one named: {events}"));
    // the estimator's step when the controller was named: the loop went on
    let at: u64 = found[0]
        .split("went on to step ")
        .nth(1)
        .and_then(|r| r.split(':').next())
        .and_then(|x| x.parse().ok())
        .expect("the estimator's step");
    assert!(named < at && at < 3000, "{}", found[0]);
    // the step named is the hung controller's last command in the log, and
    // none came after it until the controller was named and restarted
    export(&out);
    let cmd = column(&out.join("export/command.csv"), "header_step");
    assert!(
        cmd.iter().any(|(k, _)| *k == named),
        "step {named} has no command in the log"
    );
    assert!(
        !cmd.iter().any(|(k, _)| (named + 1..=at).contains(k)),
        "a command between step {named} and {at}, while the controller was hung"
    );
    // the hang struck at 121 s of the loop's clock or after: its last
    // command is at most the loop's step then
    let stop = events
        .lines()
        .find(|l| l.starts_with("injected fault: SIGSTOP to `controller`"))
        .unwrap_or_else(|| panic!("no hang: {events}"));
    let stop_s: f64 = stop
        .split("loop at t = ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("the loop's time: {stop}"));
    assert!(stop_s >= 121.0, "{stop}");
    assert!(named as f64 <= stop_s * 10.0 + 1e-9, "{stop}\n{}", found[0]);
    // when the estimator's restart came first (on a machine that keeps the
    // pace: the kill is 28 s simulated, 0.56 s of wall time, after the
    // hang, inside the watchdog's 1 s), the watchdog kept the controller's
    // debt through it and named it past the estimator's return (step 1490)
    let restart_at = events.find("restarting `estimator`").expect("restart");
    let named_at = events.find("stopped answering").expect("named");
    if restart_at < named_at {
        assert!(at > 1490, "named at step {at}: {}", found[0]);
    }
    assert!(
        events.contains("restarting `controller` (restart 1 of"),
        "{events}"
    );
    let last = cmd.iter().map(|(k, _)| *k).max().expect("commands");
    assert_eq!(last, 3000, "the restarted controller did not reach the end");
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 33: the estimator killed at 68 s and its new process hung at once
/// (`launch/faults/kill-and-hang-at-once.toml`, realtime ×50,
/// `timeout_s = 2`). The hang waits for the restart, then strikes the new
/// process before its first estimate. The watchdog names it ("started
/// again … it has published nothing"), kills it and starts it again, and
/// the controller, which waits for the estimates with a 2 s time-out, never
/// times out: the run ends with exit code 0 and the estimates reach the
/// last step. The order is asserted, not the times.
#[test]
fn a_new_process_hung_at_once_is_restarted_before_its_readers_time_out() {
    let _one = serial();
    let dir = scratch("kill-and-hang");
    let sc = common::root().join("launch/faults/kill-and-hang-at-once.toml");
    let out = dir.join("run");
    let (_, pid) = run_ok(&sc, &out);
    let events = std::fs::read_to_string(out.join("events.log")).expect("events.log");
    let at = |needle: &str| {
        events
            .lines()
            .position(|l| l.contains(needle))
            .unwrap_or_else(|| panic!("no `{needle}` in events.log:\n{events}"))
    };
    let restart1 = at("restarting `estimator` (restart 1 of");
    let hang = at("injected fault: SIGSTOP to `estimator`");
    let named = at("`estimator` stopped answering: started again");
    let restart2 = at("restarting `estimator` (restart 2 of");
    assert!(
        restart1 < hang && hang < named && named < restart2,
        "{events}"
    );
    assert!(!events.contains("controller: exit code"), "{events}");
    export(&out);
    let est = column(&out.join("export/estimate.csv"), "header_step");
    let last = est.iter().map(|(k, _)| *k).max().expect("estimates");
    assert_eq!(last, 2000, "the estimates did not reach the end");
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_hung_role_in_realtime_is_found_killed_and_restarted() {
    let _one = serial();
    let dir = scratch("hang-rt");
    let sc = common::root().join("launch/faults/hang-gyro-realtime.toml");
    let out = dir.join("restart");
    let (_, pid) = run_ok(&sc, &out);
    let events = std::fs::read_to_string(out.join("events.log")).expect("events.log");
    let found = events
        .lines()
        .filter(|l| l.contains("stopped answering"))
        .collect::<Vec<_>>();
    assert_eq!(found.len(), 1, "{events}");
    assert!(
        found[0].starts_with("`gyro` stopped answering: nothing on `atitude/gyro` after step")
            && found[0].contains("while `atitude/truth` went on")
            && found[0].ends_with("killing it"),
        "{events}"
    );
    // named after at least timeout_s / 2 = 1 s of silence (the watchdog
    // waits that long), while the loop went on past the gyro's last step
    let silent_s: f64 = found[0]
        .split(" for ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|x| x.parse().ok())
        .expect("the silence in s");
    assert!(silent_s >= 1.0, "{silent_s} s: {}", found[0]);
    let step_after = |key: &str| -> u64 {
        found[0]
            .split(key)
            .nth(1)
            .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
            .and_then(|x| x.parse().ok())
            .unwrap_or_else(|| panic!("no `{key}` in {}", found[0]))
    };
    assert!(
        step_after(" went on to step ") > step_after(" after step "),
        "{}",
        found[0]
    );
    assert!(
        events.contains("restarting `gyro` (restart 1 of"),
        "{events}"
    );
    // the restarted gyro publishes again up to the last step (3000)
    export(&out);
    let gyro = column(&out.join("export/gyro.csv"), "header_step");
    let last = gyro.iter().map(|(k, _)| *k).max().expect("gyro messages");
    assert_eq!(last, 3000, "the restarted gyro did not reach the end");
    nothing_left(pid, &out);

    // the same without a restart policy: the run stops, naming the gyro
    let text = std::fs::read_to_string(&sc)
        .expect("scenario")
        .replace("on_failure = \"restart\"", "on_failure = \"stop\"");
    let sc2 = dir.join("no-restart.toml");
    std::fs::write(&sc2, text).expect("scenario written");
    let out2 = dir.join("stop");
    let (o, pid2) = common::on_scenario("run", &sc2, &out2);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(i32::from(atitude_msgs::Role::Gyro.spec().exit_code)),
        "{err}"
    );
    assert!(
        err.contains("role `gyro` failed: killed by signal 9")
            && err.contains("`gyro` stopped answering: nothing on `atitude/gyro`")
            && err.contains("the launcher killed it"),
        "{err}"
    );
    nothing_left(pid2, &out2);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The lockstep roles that may restart: all but the recorder.
const LOCKSTEP_RESTARTABLE: [&str; 6] =
    ["plant", "gyro", "horizon", "sun", "estimator", "controller"];

/// `atitude sim SCENARIO`'s trajectory.csv.
fn sim_trajectory(sc: &Path, out: &Path) -> Vec<u8> {
    let (o, _) = common::on_scenario("sim", sc, out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv")
}

/// The restarts of a run's summary.json: role and recovery time, s.
fn recoveries(run: &Path) -> Vec<(String, f64)> {
    let v = json(&run.join("summary.json"));
    v["restarts"]
        .as_array()
        .expect("restarts")
        .iter()
        .map(|r| {
            (
                r["role"].as_str().expect("role").to_string(),
                r["recovery_s"]
                    .as_f64()
                    .expect("a recovery time in lockstep"),
            )
        })
        .collect()
}

/// Issue 22's acceptance, for each role but the recorder: a SIGKILL at
/// 300 s of a 1000 s lockstep run with `on_failure = "restart"` ends
/// normally, its trajectory.csv byte-identical to `atitude sim` of the same
/// scenario; the new process rebuilt its state from the log (it says from
/// which step it publishes again, after what the dead one published), and
/// the summary gives the recovery time. Nothing is left behind.
#[test]
fn a_role_killed_in_lockstep_is_rebuilt_from_the_log_bit_for_bit() {
    let _one = serial();
    let dir = scratch("rejoin");
    let template = common::root().join("launch/faults/rejoin-gyro.toml");
    let text = std::fs::read_to_string(&template).expect("scenario");
    let want = sim_trajectory(&template, &dir.join("sim"));
    for role in LOCKSTEP_RESTARTABLE {
        let sc = dir.join(format!("{role}.toml"));
        std::fs::write(
            &sc,
            text.replace("[roles.gyro]", &format!("[roles.{role}]"))
                .replace("role = \"gyro\"", &format!("role = \"{role}\"")),
        )
        .expect("write");
        let out = dir.join(role);
        let (_, pid) = run_ok(&sc, &out);
        let events = std::fs::read_to_string(out.join("events.log")).expect("events.log");
        assert!(
            events.contains(&format!("SIGKILL to `{role}` at t ≥ 300 s"))
                && events.contains(&format!("restarting `{role}` (restart 1 of 3"))
                && events.contains(&format!("`{role}` rejoined")),
            "{role}:\n{events}"
        );
        let log = std::fs::read_to_string(out.join(format!("logs/{role}.log"))).expect("log");
        assert_eq!(log.matches("INFO started").count(), 2, "{role}:\n{log}");
        // it took over at the dead process's last outputs (its last 10
        // messages, sent again: a control period of a stream, ten of the
        // controller's commands), which came after the kill's 300 s (step
        // 3000) was logged
        let from: u64 = log
            .split("the first output sent is for step ")
            .nth(1)
            .and_then(|t| t.split_whitespace().next())
            .and_then(|k| k.parse().ok())
            .unwrap_or_else(|| panic!("{role}: no rejoin line:\n{log}"));
        assert!((2900..10_000).contains(&from), "{role}: from step {from}");
        let got = std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv");
        assert!(
            got == want,
            "{role}: trajectory.csv differs from atitude sim"
        );
        let r = recoveries(&out);
        assert_eq!(r.len(), 1, "{role}: {r:?}");
        assert_eq!(r[0].0, role);
        assert!(r[0].1 > 0.0, "{role}: {r:?}");
        nothing_left(pid, &out);
    }
}

/// Six kills in one lockstep run (launch/faults/rejoin-every-role.toml),
/// each role once, the plant first: the run ends byte-identical to
/// `atitude sim`, with six recovery times; then `max_restarts` holds in
/// lockstep as in realtime: a gyro killed twice with one restart allowed
/// stops the run with its exit code.
#[test]
fn every_role_killed_in_one_lockstep_run_and_max_restarts_holds() {
    let _one = serial();
    let dir = scratch("rejoin-all");
    let sc = common::root().join("launch/faults/rejoin-every-role.toml");
    let want = sim_trajectory(&sc, &dir.join("sim"));
    let out = dir.join("run");
    let (_, pid) = run_ok(&sc, &out);
    let got = std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv");
    assert!(got == want, "trajectory.csv differs from atitude sim");
    let roles: Vec<String> = recoveries(&out).into_iter().map(|r| r.0).collect();
    assert_eq!(roles, LOCKSTEP_RESTARTABLE, "restarts in order");
    nothing_left(pid, &out);

    let twice = dir.join("twice.toml");
    std::fs::write(
        &twice,
        "name = \"gyro-twice\"\nseed = 101\nduration_s = 1000.0\n[roles.gyro]\non_failure = \"restart\"\nmax_restarts = 1\n\
         [[faults]]\nkind = \"kill\"\nrole = \"gyro\"\nat_s = 200.0\n[[faults]]\nkind = \"kill\"\nrole = \"gyro\"\nat_s = 400.0\n",
    )
    .expect("write");
    let out = dir.join("twice");
    let (o, pid) = common::on_scenario("run", &twice, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(5), "{err}");
    assert!(
        err.contains("role `gyro` failed: killed by signal 9"),
        "{err}"
    );
    let events = std::fs::read_to_string(out.join("events.log")).expect("events.log");
    assert_eq!(events.matches("restarting `gyro`").count(), 1, "{events}");
    nothing_left(pid, &out);
}

/// A kill late in a long lockstep run (6000 s of 7000 s): the new process
/// reads 6000 s of log and replays it, and the run still ends bit for bit
/// as `atitude sim`. How long that takes is the bench's
/// (`cargo bench --workspace --bench rejoin`; issue 22 asks ≤ 5 s).
#[test]
fn a_role_killed_late_in_a_long_lockstep_run_is_rebuilt_bit_for_bit() {
    let _one = serial();
    let dir = scratch("rejoin-late");
    let sc = dir.join("late.toml");
    std::fs::write(
        &sc,
        "name = \"late\"\nseed = 101\nduration_s = 7000.0\n[roles.estimator]\non_failure = \"restart\"\n\
         [[faults]]\nkind = \"kill\"\nrole = \"estimator\"\nat_s = 6000.0\n",
    )
    .expect("write");
    let want = sim_trajectory(&sc, &dir.join("sim"));
    let out = dir.join("run");
    let (_, pid) = run_ok(&sc, &out);
    let got = std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv");
    assert!(got == want, "trajectory.csv differs from atitude sim");
    let r = recoveries(&out);
    assert_eq!(r.len(), 1, "{r:?}");
    assert!(r[0].1 > 0.0, "{r:?}");
    nothing_left(pid, &out);
}

/// Issue 33: a fault inside the steady-state window, and the loop comes
/// back within its requirements. The controller is hung (SIGSTOP) at 550 s
/// of an 800 s realtime run ×50, found by the watchdog, killed and
/// restarted. Meanwhile the plant applies zero torque (its command
/// watchdog), so the body keeps the rate it had. The restarted controller
/// starts mid-run, which engages the bounded correction: its commands carry
/// RECOVERY from its first one on, it turns the body back at no more than
/// half the rate limit, and it ends before the run does (the filter was
/// not reset, so its √P is already below the correction's bound; the error
/// left by the outage is what closes, at most at v, then with τ = 20 s).
/// The requirements hold over 500–800 s, the outage included (the rate is
/// not judged if the machine was too busy to keep the loop's pace, which
/// the estimator's log says).
#[test]
fn a_controller_hung_in_the_window_comes_back_within_the_requirements() {
    let _one = serial();
    let dir = scratch("recovery-window");
    let sc = dir.join("hang-in-window.toml");
    std::fs::write(
        &sc,
        "name = \"hang-in-window\"\nseed = 1001\nduration_s = 800.0\nclock = \"realtime\"\n\
         [runtime]\npace = 50.0\ntimeout_s = 2.0\n[summary]\nsteady_state_start_s = 500.0\n\
         [roles.controller]\non_failure = \"restart\"\n\
         [[faults]]\nkind = \"hang\"\nrole = \"controller\"\nat_s = 550.0\n",
    )
    .expect("scenario");
    let out = dir.join("run");
    let (_text, pid) = run_ok(&sc, &out);
    let s = json(&out.join("summary.json"));
    common::assert_requirements_realtime(&s, &out.join("logs/estimator.log"));
    export(&out);
    let status = column(&out.join("export/command.csv"), "status");
    const RECOVERY: u32 = atitude_model::types::cmd_status::RECOVERY;
    let flagged: Vec<u64> = status
        .iter()
        .filter(|(_, v)| (*v as u32) & RECOVERY != 0)
        .map(|(k, _)| *k)
        .collect();
    let (first, last) = (
        *flagged.first().expect("commands with RECOVERY"),
        *flagged.last().expect("commands with RECOVERY"),
    );
    // the hang struck at 550 s (step 5500): every command before it is the
    // nominal law's; the restarted controller's first, after the gap the
    // hang left in the commands (one every 10 steps otherwise), is flagged
    assert!(first > 5500, "RECOVERY from step {first}");
    let steps: Vec<u64> = status.iter().map(|(k, _)| *k).collect();
    let resumed = steps
        .windows(2)
        .find(|w| w[0] >= 5490 && w[1] > w[0] + 10)
        .map(|w| w[1])
        .expect("a gap in the commands: the hang");
    assert_eq!(first, resumed, "the restarted controller's first command");
    // and the correction is over before the run ends
    let end = status.last().expect("commands").0;
    assert!(
        last < end,
        "still recovering at the end (step {last} of {end})"
    );
    println!(
        "RECOVERY on steps {first}–{last} ({} commands), run to {end}",
        flagged.len()
    );
    nothing_left(pid, &out);
    let _ = std::fs::remove_dir_all(&dir);
}
