//! Acceptance tests T5–T8 of method.md §10.2 on the in-process loop.
//!
//! "p99.7" is the 99.7th percentile of |·| pooled over every 0.1 s truth
//! sample of the steady-state window (t ≥ 500 s unless the scenario says
//! otherwise) of all runs (method.md §10.3). Seeds are fixed, so every
//! figure is deterministic; the tolerances are those of method.md.

use std::path::Path;

use atitude_model::DEG;
use atitude_sim::harness::{Observer, StepRecord};
use atitude_sim::summary::Summary;
use atitude_sim::{Components, Scenario};
mod common;

use common::{pooled, root, scenario};

/// T6: regression thresholds at about 2× the reference simulation, baseline,
/// law C, ρ = 1, Δt = 1 s, pooled over seeds 101–110.
#[test]
fn t6_regression_baseline_law_c_ten_seeds() {
    let sc = scenario("launch/nominal.toml");
    let (s, each) = pooled(&sc, 101..=110);
    println!("{s}");
    let p = s.pointing_p997_deg;
    let r = s.rate_p997_deg_s;
    assert!(
        p[0] <= 0.05 && p[1] <= 0.05 && p[2] <= 0.08,
        "pointing p99.7 {p:?}"
    );
    assert!(
        r[0] <= 2.0e-3 && r[1] <= 2.0e-3 && r[2] <= 3.0e-3,
        "rate p99.7 {r:?}"
    );
    for (i, run) in each.iter().enumerate() {
        let t = run.settling_s.expect("settles");
        assert!(t <= 120.0, "seed {}: settling {t} s", 101 + i);
    }
    assert!(
        s.saturated_fraction <= 0.02,
        "saturated {}",
        s.saturated_fraction
    );
    assert!(
        s.max_wheel_momentum_nms <= 0.5 * 2.0,
        "max |h| {}",
        s.max_wheel_momentum_nms
    );
    let d = s.drift_error_rms_1000s_deg_h.expect("run reaches 1000 s");
    assert!(
        d.iter().all(|&x| x <= 0.15),
        "drift rms at 1000 s {d:?} deg/h"
    );
    // and the consistency figures of §9 (10 runs): NEES in the 95 % band
    assert!((4.05..=8.33).contains(&s.nees_mean), "NEES {}", s.nees_mean);
    for i in 0..3 {
        assert!(
            (0.55..=0.80).contains(&s.within_1sigma_fraction[i]),
            "±1σ {:?}",
            s.within_1sigma_fraction
        );
        assert!(
            s.within_3sigma_fraction[i] >= 0.99,
            "±3σ {:?}",
            s.within_3sigma_fraction
        );
    }
}

/// What method.md §9 says a scenario does against the requirements.
#[derive(Debug, Clone, Copy)]
enum Expect {
    /// T5 holds: pooled p99.7 within the limits, no run above 2× a limit.
    Pass,
    /// Fails the rate requirement on every axis; pointing passes.
    RateFailsAllAxes,
    /// Roll/pitch rate marginally above the limit (≤ 1.5×), yaw and pointing pass.
    MarginalRollPitchRate,
    /// Yaw rate fails (the transient when the Sun returns); pointing and
    /// roll/pitch rate pass.
    YawRateFails,
}

const EXPECTATIONS: &[(&str, Expect)] = &[
    ("launch/nominal.toml", Expect::Pass),
    ("launch/realtime.toml", Expect::Pass),
    ("launch/realtime-1khz.toml", Expect::Pass),
    ("launch/multihost/two-hosts.toml", Expect::Pass),
    ("launch/law-a.toml", Expect::RateFailsAllAxes),
    ("launch/law-b.toml", Expect::Pass),
    ("launch/law-c.toml", Expect::Pass),
    ("launch/law-c-averaging.toml", Expect::Pass),
    ("launch/robustness/inertia-0.75.toml", Expect::Pass),
    ("launch/robustness/inertia-1.25.toml", Expect::Pass),
    ("launch/robustness/disturbances-x10.toml", Expect::Pass),
    (
        "launch/robustness/degraded-sensors.toml",
        Expect::MarginalRollPitchRate,
    ),
    (
        "launch/robustness/degraded-sensors-dt5-averaging.toml",
        Expect::Pass,
    ),
    ("launch/robustness/drift-10deg-h.toml", Expect::Pass),
    ("launch/robustness/dt-2.toml", Expect::Pass),
    ("launch/robustness/dt-5.toml", Expect::Pass),
    ("launch/robustness/dt-10.toml", Expect::Pass),
    ("launch/robustness/eclipse.toml", Expect::Pass),
    (
        "launch/robustness/eclipse-acquisition.toml",
        Expect::YawRateFails,
    ),
    ("launch/robustness/horizon-bias.toml", Expect::Pass),
    (
        "launch/robustness/law-a-inertia-0.75.toml",
        Expect::RateFailsAllAxes,
    ),
    // method.md §9 calls this a marginal yaw-rate fail (5.4e-3 over 3 runs);
    // here it passes (see docs/validation.md for the figures).
    ("launch/robustness/law-b-inertia-0.75.toml", Expect::Pass),
];

/// Judged against method.md's limits themselves, not against the
/// scenario's `[summary]` (which a scenario could loosen).
fn check(name: &str, e: Expect, s: &Summary, each: &[Summary]) {
    let p = s.pointing_p997_deg;
    let r = s.rate_p997_deg_s;
    let lim_p = common::POINTING_LIMIT_DEG;
    let lim_r = common::RATE_LIMIT_DEG_S;
    let (pointing_ok, _) = common::within_limits(p, r);
    let ratio: [f64; 3] = std::array::from_fn(|i| r[i] / lim_r[i]);
    let msg =
        format!("{name}: pointing p99.7 {p:?} deg, rate p99.7 {r:?} deg/s (×limit {ratio:.2?})");
    match e {
        Expect::Pass => {
            common::assert_requirements(s);
            for (i, run) in each.iter().enumerate() {
                for a in 0..3 {
                    assert!(
                        run.pointing_p997_deg[a] <= 2.0 * lim_p[a],
                        "{msg}: run {i} pointing {:?}",
                        run.pointing_p997_deg
                    );
                    assert!(
                        run.rate_p997_deg_s[a] <= 2.0 * lim_r[a],
                        "{msg}: run {i} rate {:?}",
                        run.rate_p997_deg_s
                    );
                }
            }
        }
        Expect::RateFailsAllAxes => {
            assert!(pointing_ok.iter().all(|&b| b), "{msg}");
            assert!(ratio.iter().all(|&x| x > 1.0), "{msg}");
        }
        Expect::MarginalRollPitchRate => {
            assert!(pointing_ok.iter().all(|&b| b), "{msg}");
            assert!(
                (1.0..=1.5).contains(&ratio[0]) && (1.0..=1.5).contains(&ratio[1]),
                "{msg}"
            );
            assert!(ratio[2] <= 1.0, "{msg}");
        }
        Expect::YawRateFails => {
            assert!(pointing_ok.iter().all(|&b| b), "{msg}");
            assert!(
                ratio[0] <= 1.0 && ratio[1] <= 1.0 && ratio[2] > 1.0,
                "{msg}"
            );
        }
    }
}

fn toml_files(dir: &Path, out: &mut Vec<String>) {
    for e in std::fs::read_dir(dir).expect("launch/ readable") {
        let p = e.expect("dir entry").path();
        if p.is_dir() {
            toml_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(
                p.strip_prefix(root())
                    .expect("under root")
                    .to_string_lossy()
                    .into_owned(),
            );
        }
    }
}

/// T5 and T8: every shipped scenario meets the sourced requirements, pooled
/// over 20 seeds, except those method.md §9 reports as failing, which fail
/// the way §9 says.
#[test]
fn t5_t8_every_shipped_scenario_behaves_as_method_md_section_9_says() {
    let mut files = Vec::new();
    toml_files(&root().join("launch"), &mut files);
    files.sort();
    let mut table = String::new();
    for f in &files {
        if f.ends_with("/matrix.toml") {
            continue; // the robustness matrix (tests/campaign.rs), not a scenario
        }
        let sc = scenario(f);
        if sc.open_loop.is_some()
            || f.contains("/faults/")
            || sc.roles.values().any(|r| r.exec.is_some())
        {
            continue; // open-loop, fault and role-swap scenarios are tested elsewhere
        }
        let &(_, e) = EXPECTATIONS
            .iter()
            .find(|(n, _)| n == f)
            .unwrap_or_else(|| panic!("{f}: shipped scenario without an expectation in this test"));
        let (s, each) = pooled(&sc, 1..=20);
        table += &format!(
            "{f:<55} p99.7 angle {:.3}/{:.3}/{:.3} deg  rate {:.2e}/{:.2e}/{:.2e} deg/s  {:?}\n",
            s.pointing_p997_deg[0],
            s.pointing_p997_deg[1],
            s.pointing_p997_deg[2],
            s.rate_p997_deg_s[0],
            s.rate_p997_deg_s[1],
            s.rate_p997_deg_s[2],
            e
        );
        check(f, e, &s, &each);
    }
    println!("{table}");
}

/// Records the roll rate relative to O at the control instants.
struct RateAtControl(Vec<f64>);

impl Observer for RateAtControl {
    fn on_step(&mut self, rec: &StepRecord<'_>) {
        if rec.command.is_some() && rec.truth.t_ns >= 500_000_000_000 {
            self.0.push(rec.truth.omega_bo_b_rps[0]);
        }
    }
}

fn lag1_correlation(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let c0: f64 = v.iter().map(|x| (x - m) * (x - m)).sum();
    let c1: f64 = v.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum();
    c1 / c0
}

/// T7: law A rings (the rate flips sign from one control instant to the
/// next, pole at −1) and misses the rate requirement; law C does not ring.
#[test]
fn t7_law_a_rings_from_sample_to_sample() {
    let run = |rel: &str| {
        let sc: Scenario = scenario(rel);
        let mut c = Components::new(&sc).expect("components");
        let mut obs = RateAtControl(Vec::new());
        atitude_sim::run(&mut c, sc.n_steps(), &mut obs);
        obs.0
    };
    let a = run("launch/law-a.toml");
    let c = run("launch/law-c.toml");
    let ra = lag1_correlation(&a);
    let rc = lag1_correlation(&c);
    println!("lag-1 autocorrelation of the roll rate at control instants: A {ra:.2}, C {rc:.2}");
    assert!(ra < -0.5, "law A lag-1 correlation {ra}");
    assert!(rc > -0.2, "law C lag-1 correlation {rc}");
    let p997 = |v: &[f64]| {
        let mut x: Vec<f64> = v.iter().map(|r| r.abs() / DEG).collect();
        x.sort_by(f64::total_cmp);
        x[(0.997 * x.len() as f64).ceil() as usize - 1]
    };
    assert!(
        p997(&a) > 3e-3,
        "law A rate p99.7 at control instants {}",
        p997(&a)
    );
}

/// Open-loop mode: the plant follows the torque profile, zero-order hold,
/// and the wheel absorbs exactly what the body receives (u = −ḣ).
#[test]
fn open_loop_profile_drives_the_plant() {
    let mut sc = scenario("launch/open-loop.toml");
    sc.disturbance.gravity_gradient = false;
    sc.disturbance.scale = 0.0;
    let mut c = Components::new(&sc).expect("profile loads");
    struct Last(Vec<atitude_model::types::Truth>);
    impl Observer for Last {
        fn on_step(&mut self, rec: &StepRecord<'_>) {
            self.0.push(*rec.truth);
        }
    }
    let mut obs = Last(Vec::new());
    atitude_sim::run(&mut c, sc.n_steps(), &mut obs);
    let at = |t: f64| obs.0[(t * 10.0).round() as usize];
    // h_y = −∫u dt: 0 until 10 s, −1e-3·60 at 70 s, back to 0 at 130 s
    assert!(at(10.0).h_wheel_b_nms[1].abs() < 1e-15);
    assert!(
        (at(70.0).h_wheel_b_nms[1] + 0.06).abs() < 1e-12,
        "{:?}",
        at(70.0).h_wheel_b_nms
    );
    assert!(at(130.0).h_wheel_b_nms[1].abs() < 1e-12);
    // pitch rate relative to O after the first half of the doublet: u·t/I_yy
    let w = at(70.0).omega_bo_b_rps[1];
    let expect = 1e-3 * 60.0 / 30.0;
    assert!((w / expect - 1.0).abs() < 0.02, "ω_y {w} vs {expect}");
    // the torque the plant applied is the profile's, held
    assert_eq!(at(40.0).torque_applied_b_nm, [0.0, 0.001, 0.0]);
}
