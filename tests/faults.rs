//! Faults and bad input on the in-process loop (the same model code runs
//! in the processes): each shipped scenario of launch/faults/, and random
//! input to the validators. Figures: docs/reliability.md.

mod common;

use atitude_model::estimator::IntegrityAlarm;
use atitude_model::types::{Estimate, status};
use atitude_model::{DEG, DEG_PER_H};
use atitude_sim::harness::{Observer, StepRecord};
use atitude_sim::{Accumulator, Components, Scenario, Summary};
use common::scenario;
use rand::{RngExt, SeedableRng};

/// What the tests look at, per 0.1 s step.
#[derive(Default)]
struct Trace {
    t_s: Vec<f64>,
    err_deg: Vec<[f64; 3]>,
    sigma_deg: Vec<[f64; 3]>,
    drift_err_deg_h: Vec<[f64; 3]>,
    status: Vec<u32>,
    finite: bool,
    safe_cmds: u64,
}

impl Observer for Trace {
    fn on_step(&mut self, r: &StepRecord<'_>) {
        let e: &Estimate = r.estimate;
        let t = r.truth;
        if self.t_s.is_empty() {
            self.finite = true;
        }
        self.t_s.push(atitude_model::ns_to_s(t.t_ns));
        self.err_deg.push(std::array::from_fn(|i| {
            (e.angles_rad[i] - t.angles_bo_rad[i]) / DEG
        }));
        self.sigma_deg
            .push(std::array::from_fn(|i| e.p_row_major[i * 7].sqrt() / DEG));
        self.drift_err_deg_h.push(std::array::from_fn(|i| {
            (e.drift_b_rps[i] - r.gyro_truth.drift_b_rps[i]) / DEG_PER_H
        }));
        self.status.push(e.status);
        self.finite &= e
            .angles_rad
            .iter()
            .chain(&e.p_row_major)
            .all(|x| x.is_finite());
        if let Some(c) = r.command {
            self.finite &= c.torque_b_nm.iter().all(|x| x.is_finite());
            if c.status != 0 {
                self.safe_cmds += 1;
            }
        }
    }
}

impl Trace {
    fn at(&self, t_s: f64) -> usize {
        self.t_s
            .iter()
            .position(|&t| t >= t_s - 1e-9)
            .expect("time in run")
    }
}

fn run(sc: &Scenario) -> (Trace, Summary, atitude_model::estimator::Rejections) {
    let (tr, s, rej, _) = run_with_alarm(sc);
    (tr, s, rej)
}

/// [`run`], with the integrity monitor's last alarm.
fn run_with_alarm(
    sc: &Scenario,
) -> (
    Trace,
    Summary,
    atitude_model::estimator::Rejections,
    Option<(u64, IntegrityAlarm)>,
) {
    let mut c = Components::new(sc).expect("components");
    let mut obs = (
        Accumulator::new(&sc.summary, sc.n_steps() as usize + 1),
        Trace::default(),
    );
    atitude_sim::run(&mut c, sc.n_steps(), &mut obs);
    (
        obs.1,
        obs.0.summary(),
        c.estimator.rejected,
        c.estimator.last_alarm,
    )
}

fn window(tr: &Trace, from_s: f64, to_s: f64) -> std::ops::Range<usize> {
    tr.at(from_s)..tr.at(to_s)
}

/// The summary of the same run over another steady-state window.
fn summary_from(sc: &Scenario, start_s: f64) -> Summary {
    let mut sc = sc.clone();
    sc.summary.steady_state_start_s = start_s;
    run(&sc).1
}

/// Sun sensor dropped 600–900 s: yaw runs on the gyro (SUN_STALE from 3 s
/// into the gap until the Sun returns), its √P grows by more than 1.4× and
/// the yaw error stays inside 3√P; 100 s after the Sun returns yaw √P is
/// back within 30 % of its value before the gap; the requirements hold over
/// 500–1500 s, gap included.
#[test]
fn sun_dropout_yaw_runs_on_the_gyro_and_reconverges() {
    let sc = scenario("launch/faults/sun-dropout.toml");
    let (tr, s, _) = run(&sc);
    let before = tr.sigma_deg[tr.at(599.0)][2];
    let end_gap = tr.sigma_deg[tr.at(899.9)][2];
    let after = tr.sigma_deg[tr.at(1000.0)][2];
    println!(
        "yaw √P: {before:.4} before, {end_gap:.4} at the end of the gap, {after:.4} 100 s after"
    );
    assert!(end_gap > 1.4 * before, "yaw √P {before} → {end_gap}");
    for i in window(&tr, 600.0, 900.0) {
        assert!(
            tr.err_deg[i][2].abs() <= 3.0 * tr.sigma_deg[i][2],
            "t {}: yaw error outside 3√P",
            tr.t_s[i]
        );
    }
    for i in window(&tr, 604.0, 900.0) {
        assert!(
            tr.status[i] & status::SUN_STALE != 0,
            "t {}: not stale",
            tr.t_s[i]
        );
    }
    assert!(tr.status[tr.at(901.0)] & status::SUN_STALE == 0);
    assert!(
        after <= 1.3 * before,
        "yaw √P {after} 100 s after the gap vs {before}"
    );
    common::assert_requirements(&s);
}

/// Horizon dropped 600–720 s: roll and pitch run on the gyro
/// (HORIZON_STALE), their √P grows, their errors stay inside 3√P, and the
/// requirements hold.
#[test]
fn horizon_dropout_roll_pitch_run_on_the_gyro() {
    let sc = scenario("launch/faults/horizon-dropout.toml");
    let (tr, s, _) = run(&sc);
    let (b, e) = (tr.sigma_deg[tr.at(599.0)], tr.sigma_deg[tr.at(719.9)]);
    println!(
        "roll/pitch √P {:.4}/{:.4} → {:.4}/{:.4}",
        b[0], b[1], e[0], e[1]
    );
    assert!(e[0] > 1.2 * b[0] && e[1] > 1.2 * b[1]);
    for i in window(&tr, 600.0, 720.0) {
        for a in 0..2 {
            assert!(tr.err_deg[i][a].abs() <= 3.0 * tr.sigma_deg[i][a]);
        }
    }
    assert!(tr.status[tr.at(700.0)] & status::HORIZON_STALE != 0);
    assert!(tr.status[tr.at(730.0)] & status::HORIZON_STALE == 0);
    common::assert_requirements(&s);
}

/// 5° spikes on roll and pitch every 10 s for 300 s (30 samples): the NIS
/// gate rejects all 60 angles, none is taken, the estimation error stays
/// below 0.05°, and the requirements hold.
#[test]
fn horizon_outliers_are_gated() {
    let sc = scenario("launch/faults/horizon-outliers.toml");
    let (tr, s, rej) = run(&sc);
    println!("{rej:?}");
    assert_eq!(rej.horizon_gated, 60);
    assert_eq!(rej.reacquired, 0);
    assert_eq!(
        s.inputs_rejected,
        [0, 30, 0],
        "30 horizon samples, both angles gated"
    );
    for i in window(&tr, 600.0, 900.0) {
        assert!(tr.err_deg[i][0].abs() < 0.05 && tr.err_deg[i][1].abs() < 0.05);
    }
    common::assert_requirements(&s);
}

/// One NaN in each of gyro, horizon and Sun: each rejected and counted
/// (status bit at that step), everything downstream stays finite, and the
/// requirements hold.
#[test]
fn nan_in_a_message_is_rejected_and_counted() {
    let sc = scenario("launch/faults/nan-injection.toml");
    let (tr, s, rej) = run(&sc);
    assert_eq!(
        (rej.gyro_invalid, rej.horizon_invalid, rej.sun_invalid),
        (1, 1, 1),
        "{rej:?}"
    );
    assert!(tr.status[tr.at(700.0)] & status::GYRO_REJECTED != 0);
    assert!(tr.status[tr.at(800.0)] & status::HORIZON_REJECTED != 0);
    assert!(tr.status[tr.at(900.0)] & status::SUN_REJECTED != 0);
    assert!(tr.finite);
    assert_eq!(tr.safe_cmds, 0);
    assert_eq!(s.inputs_rejected, [1, 1, 1], "the summary counts them too");
    assert_eq!(s.safe_mode_commands, 0);
    common::assert_requirements(&s);
}

/// Issues 22 (point 4) and 33 (points 1 and 2): a 5 °/h bias step on the
/// x gyro at 600 s. The integrity monitor's step test (a GLR for a step of
/// one drift, docs/components/estimator.md) finds it and corrects the
/// state by the step it estimates; the controller's bounded correction
/// (docs/components/controller.md) keeps the body's rate within the limit
/// while the attitude comes back. So: the alarm within DETECT_WITHIN_S of
/// the step, x drift error at most 0.3 °/h by 1200 s, the roll error inside
/// ±3√P at 99 % of the steps from the alarm to the end, and the
/// requirements (pointing and rate, 3σ) met over the steady-state window
/// (500–1500 s, the step included). The detection bound: even the test
/// that knows the onset and the axis has its expected statistic `b √C`
/// at 4.8 (no false alarm in 1.2 million tests) only 80 s after the step;
/// this one, over 30 candidate onsets and 3 axes, needs 5.5, which `b √C`
/// reaches at 90 s (issue 33's 77 s is below both: docs/reliability.md).
/// Without the monitor (the negative control), the filter stays
/// overconfident: the drift error is still above 1.5 °/h at 1500 s and the
/// roll error outside ±3√P most of the time. Without the bounded correction
/// the rate requirement fails.
#[test]
fn gyro_bias_step_is_detected_and_the_drift_relearnt() {
    // measured: 90 s (93 s with the NIS and mean tests alone, 146 s with
    // the NIS test alone); the expected time is 90 s (above)
    const DETECT_WITHIN_S: f64 = 100.0;
    let sc = scenario("launch/faults/gyro-bias-step.toml");
    let (tr, s, rej, rej_alarm) = run_with_alarm(&sc);
    let first = tr
        .status
        .iter()
        .position(|st| st & status::INTEGRITY_ALARM != 0)
        .expect("the integrity monitor tripped");
    let t_alarm = tr.t_s[first];
    let inside = |from: usize, tr: &Trace| {
        let n = tr.t_s.len() - from;
        (from..tr.t_s.len())
            .filter(|&i| tr.err_deg[i][0].abs() <= 3.0 * tr.sigma_deg[i][0])
            .count() as f64
            / n as f64
    };
    let e1200 = tr.drift_err_deg_h[tr.at(1200.0)][0].abs();
    let frac = inside(first, &tr);
    println!(
        "alarm at {t_alarm} s ({:.0} s after the step), {} alarms; x drift error at 1200 s {e1200:.3} deg/h; roll inside ±3√P {:.2} % from the alarm; pointing p99.7 {:?}",
        t_alarm - 600.0,
        rej.integrity_alarms,
        100.0 * frac,
        s.pointing_p997_deg
    );
    assert!(t_alarm > 600.0, "an alarm before the step, at {t_alarm} s");
    assert!(
        t_alarm - 600.0 <= DETECT_WITHIN_S,
        "found {} s after the step",
        t_alarm - 600.0
    );
    assert!(e1200 <= 0.3, "x drift error at 1200 s: {e1200} deg/h");
    assert!(
        frac >= 0.99,
        "roll inside ±3√P at {frac} of the steps after the alarm"
    );
    assert_eq!(s.integrity_alarms, rej.integrity_alarms);
    assert_eq!(s.first_integrity_alarm_s, Some(t_alarm));
    // pointing and rate within the requirements over 500–1500 s
    common::assert_requirements(&s);
    // the step test found it, and said what it found: x, about +5 °/h
    let Some((_, IntegrityAlarm::Step(a))) = rej_alarm else {
        panic!("not the step test: {rej_alarm:?}");
    };
    let b_deg_h = a.step_rps / atitude_model::DEG_PER_H;
    let sd = a.step_var_rps2.sqrt() / atitude_model::DEG_PER_H;
    println!("step test: {b_deg_h:.2} ± {sd:.2} deg/h on axis {}", a.axis);
    assert_eq!(a.axis, 0);
    assert!((b_deg_h - 5.0).abs() <= 3.0 * sd, "{b_deg_h} ± {sd} deg/h");

    // without the bounded correction the roll rate is not within its limit
    let mut raw = sc.clone();
    raw.controller.recovery = false;
    let (_, s1, _) = run(&raw);
    println!(
        "bounded correction off: rate p99.7 {:?} deg/s",
        s1.rate_p997_deg_s
    );
    let (_, rate_ok) = common::within_limits(s1.pointing_p997_deg, s1.rate_p997_deg_s);
    assert!(!rate_ok[0], "{:?}", s1.rate_p997_deg_s);

    // the negative control: the same run with the monitor off
    let mut off = sc.clone();
    off.estimator.integrity_window = 0;
    off.estimator.integrity_step_window = 0;
    let (tr0, s0, _) = run(&off);
    let e1500 = tr0.drift_err_deg_h[tr0.at(1500.0)][0].abs();
    let frac0 = inside(first, &tr0);
    println!(
        "monitor off: x drift error at 1500 s {e1500:.3} deg/h; roll inside ±3√P {:.2} %",
        100.0 * frac0
    );
    assert_eq!(s0.integrity_alarms, 0);
    assert!(e1500 > 1.5 && frac0 < 0.5, "{e1500} {frac0}");
}

/// The y gyro frozen 600–660 s: the pitch estimate drifts off. The step
/// test sees a "drift step" of some −180 °/h, too large for a drift
/// (`estimator.integrity_step_max_deg_h`, 30), so it does not correct the
/// state by it but inflates the covariance, and the horizon pulls the pitch
/// estimate back. Without the step test, the gate rejects the horizon and
/// after 5 rejections in a row the filter re-acquires it instead of locking
/// out (as it did before re-acquisition: a permanent 0.9° pitch error).
/// Either way, 100 s after the gyro recovers the pitch error is below 0.05°
/// and the requirements hold from then on.
#[test]
fn gyro_freeze_is_survived_by_reacquisition() {
    let sc = scenario("launch/faults/gyro-freeze.toml");
    let mut no_step_test = sc.clone();
    no_step_test.estimator.integrity_step_window = 0;
    let (_, _, rej) = run(&no_step_test);
    println!("without the step test: {rej:?}");
    assert!(rej.reacquired >= 1, "{rej:?}");
    for sc in [no_step_test, sc] {
        gyro_freeze_is_survived(&sc);
    }
}

fn gyro_freeze_is_survived(sc: &Scenario) {
    let (tr, _, rej, alarm) = run_with_alarm(sc);
    println!("{rej:?} {alarm:?}");
    if sc.estimator.integrity_step_window > 0 {
        let Some((_, IntegrityAlarm::Step(a))) = alarm else {
            panic!("not the step test: {alarm:?}");
        };
        assert_eq!(a.axis, 1);
        assert!(!a.corrected && a.step_rps.abs() > 30.0 * DEG_PER_H, "{a:?}");
    }
    for i in window(&tr, 760.0, 1500.0) {
        assert!(
            tr.err_deg[i][1].abs() < 0.05,
            "t {}: pitch error {}",
            tr.t_s[i],
            tr.err_deg[i][1]
        );
    }
    let after = summary_from(sc, 760.0);
    common::assert_requirements(&after);
}

/// Random bytes as gyro, horizon and Sun messages into the estimator:
/// 20 000 steps, no panic; every sample that is not a finite, in-range
/// measurement is rejected with its cause counted, and the estimate stays
/// finite.
#[test]
fn random_messages_are_rejected_with_a_reason() {
    use atitude_model::types::{GyroSample, HorizonSample, SunSample};
    let sc = scenario("launch/nominal.toml");
    let mut est = atitude_model::estimator::EstimatorModel::new(&sc.params());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut f = || {
        // any bit pattern: NaN, infinities, huge and tiny values, and some normal ones
        if rng.random_bool(0.5) {
            f64::from_bits(rng.random())
        } else {
            rng.random_range(-0.01..0.01)
        }
    };
    let n = 20_000u64;
    let (mut bad, mut bad_h, mut bad_s) = (0u64, 0u64, 0u64);
    for k in 0..n {
        let t_ns = k * 100_000_000;
        let g = GyroSample {
            k,
            t_ns,
            rate_b_rps: [f(), f(), f()],
        };
        let h = HorizonSample {
            k,
            t_ns,
            roll_rad: f(),
            pitch_rad: f(),
            valid: true,
        };
        let s = SunSample {
            k,
            t_ns,
            yaw_rad: f(),
            sun_b: [0.0; 3],
            valid: true,
        };
        // what the estimator accepts: a finite rate within ±1 rad/s, finite
        // angles within ±π/2
        let ok = |x: f64, lim: f64| x.is_finite() && x.abs() <= lim;
        let right = std::f64::consts::FRAC_PI_2;
        bad += !g.rate_b_rps.iter().all(|&x| ok(x, 1.0)) as u64;
        bad_h += !(ok(h.roll_rad, right) && ok(h.pitch_rad, right)) as u64;
        bad_s += !ok(s.yaw_rad, right) as u64;
        let e = est.step(&g, Some(&h), Some(&s));
        assert!(
            e.angles_rad
                .iter()
                .chain(&e.p_row_major)
                .all(|x| x.is_finite()),
            "step {k}"
        );
    }
    let r = est.rejected;
    println!("{n} random steps: {r:?}");
    assert_eq!(r.gyro_invalid, bad);
    assert_eq!(r.horizon_invalid, bad_h);
    assert_eq!(r.sun_invalid, bad_s);
    assert!(bad > 1000 && bad_h > 1000 && bad_s > 1000, "{r:?}");
}

/// Random scenario files: the nominal file with bytes flipped, lines cut
/// and keys or values replaced, 5000 cases. The parser never panics; every
/// refusal names the file; a parse error its line; a value error its key,
/// and its line when the key is written in the file.
#[test]
fn random_scenario_files_are_refused_with_a_reason() {
    let base = std::fs::read_to_string(common::root().join("launch/faults/sun-dropout.toml"))
        .expect("file");
    let lines: Vec<&str> = base.lines().collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let junk = [
        "-1",
        "nan",
        "\"x\"",
        "1e400",
        "[1, 2]",
        "{ a = 1 }",
        "true",
        "0",
        "=",
        "[[faults]]",
        "kind = \"boom\"",
    ];
    let (mut ok, mut refused) = (0, 0);
    let path = std::path::Path::new("fuzz.toml");
    for _ in 0..5000 {
        let mut text: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        for _ in 0..rng.random_range(1..4) {
            let i = rng.random_range(0..text.len());
            match rng.random_range(0..4) {
                0 => {
                    text.remove(i);
                    if text.is_empty() {
                        text.push(String::new());
                    }
                }
                1 => {
                    if let Some((k, _)) = text[i].clone().split_once('=') {
                        text[i] = format!("{k}= {}", junk[rng.random_range(0..junk.len())]);
                    }
                }
                2 => text.insert(i, junk[rng.random_range(0..junk.len())].to_string()),
                _ => {
                    let mut b = text[i].clone().into_bytes();
                    if !b.is_empty() {
                        let j = rng.random_range(0..b.len());
                        b[j] = rng.random_range(0x20..0x7f);
                    }
                    text[i] = String::from_utf8_lossy(&b).into_owned();
                }
            }
        }
        let text = text.join("\n");
        match Scenario::parse(&text, path) {
            Ok(_) => ok += 1,
            Err(e) => {
                refused += 1;
                let m = e.to_string();
                assert!(m.starts_with("fuzz.toml"), "{m}");
                match &e {
                    atitude_scenario::ScenarioError::Parse { message, .. } => {
                        assert!(message.contains("line "), "no line in: {m}\n{text}");
                    }
                    atitude_scenario::ScenarioError::Value { line, source, .. } => {
                        assert!(
                            !source.key.is_empty() && m.contains(&source.key),
                            "no key in: {m}"
                        );
                        // the key's leaf, without an index: `faults[0].at_s` → `at_s`
                        let leaf = source.key.rsplit('.').next().unwrap_or("");
                        let leaf = leaf.split('[').next().unwrap_or(leaf);
                        let written = text.lines().any(|l| {
                            l.trim_start()
                                .strip_prefix(leaf)
                                .is_some_and(|r| r.trim_start().starts_with('='))
                        });
                        if written && !source.key.contains('[') {
                            assert!(
                                *line > 0 && m.starts_with(&format!("fuzz.toml:{line}: ")),
                                "no line in: {m}\n{text}"
                            );
                        }
                    }
                    other => panic!("{other}"),
                }
            }
        }
    }
    println!("5000 mutated scenario files: {ok} accepted, {refused} refused with a message");
    assert!(refused > 1000);
}

/// SIGKILL of each role in turn (a `kill` fault at t ≥ 300 s of a 6000 s
/// lockstep run, sent by the launcher): the run stops with the role's exit
/// code (its row of the loop's graph) and an error naming it, never hangs, the recorder's
/// log stays readable up to its last complete record (`atitude export`
/// succeeds, also when the recorder itself was killed), and no process or
/// iceoryx2 file is left.
#[test]
fn sigkill_of_each_role_stops_the_run_cleanly() {
    let dir = std::env::temp_dir().join(format!("atitude-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    for spec in atitude_msgs::LOOP.roles() {
        let role = spec.name;
        let sc = dir.join(format!("kill-{role}.toml"));
        std::fs::write(
            &sc,
            format!("name = \"kill-{role}\"\nseed = 101\nduration_s = 6000.0\n[[faults]]\nkind = \"kill\"\nrole = \"{role}\"\nat_s = 300.0\n"),
        )
        .expect("scenario");
        let out = dir.join(role);
        let child = common::spawn_run(&sc, &out);
        let pid = child.id();
        let o = common::wait_or_kill(child, std::time::Duration::from_secs(180), role);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(i32::from(spec.exit_code)),
            "{role}: {err}"
        );
        assert!(
            err.contains(&format!("role `{role}` failed")),
            "{role}: {err}"
        );
        let x = common::output(
            common::atitude().arg("export").arg(out.join("flight.mcap")),
            "atitude export",
        );
        assert!(
            x.status.success(),
            "{role}: export: {}",
            String::from_utf8_lossy(&x.stderr)
        );
        // readable up to its last record: the kill came once the recorder
        // had logged 300 s, so the truth of steps 0..=3000 at least (a
        // header line and a row per step) is there, whoever was killed
        let rows = std::fs::read_to_string(out.join("export").join("truth.csv"))
            .expect("truth.csv")
            .lines()
            .count();
        assert!(
            (3002..=60_002).contains(&rows),
            "{role}: {rows} lines of truth.csv: {}",
            String::from_utf8_lossy(&x.stdout)
        );
        assert!(
            common::leftovers(pid).is_empty(),
            "{role}: {:?}",
            common::leftovers(pid)
        );
        let procs = common::processes_mentioning(&out.to_string_lossy());
        assert!(procs.is_empty(), "{role}: processes left: {procs:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The faults act inside the sensor models, so a fault scenario over shared
/// memory gives the in-process trajectory byte for byte; the estimator
/// process logs each rejected input with its topic, step and reason.
#[test]
fn faults_act_the_same_over_shared_memory() {
    let dir = std::env::temp_dir().join(format!("atitude-faultmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let sc = common::root().join("launch/faults/nan-injection.toml");
    for cmd in ["run", "sim"] {
        let out = dir.join(cmd);
        let (o, pid) = common::atitude_cmd(&[
            cmd,
            sc.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ]);
        assert!(
            o.status.success(),
            "{cmd}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        common::nothing_left(pid, &out);
    }
    let a = std::fs::read(dir.join("run/trajectory.csv")).expect("run trajectory");
    let b = std::fs::read(dir.join("sim/trajectory.csv")).expect("sim trajectory");
    assert!(a == b, "multi-process and in-process fault runs differ");
    let log = std::fs::read_to_string(dir.join("run/logs/estimator.log")).expect("log");
    for (topic, step) in [
        ("atitude/gyro", 7000),
        ("atitude/horizon", 8000),
        ("atitude/sun", 9000),
    ] {
        assert!(
            log.lines().any(|l| l.contains("input rejected")
                && l.contains(&format!("topic=\"{topic}\""))
                && l.contains(&format!("step={step}"))),
            "{topic} step {step} not logged:\n{log}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
