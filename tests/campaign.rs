//! Monte Carlo campaigns (method.md §10.2 T4 and T5) on the in-process loop.
//!
//! Each campaign draws its runs' initial attitude and rates, truth gyro
//! drift (from the filter's own prior N(0, σ_b0²)) and every noise stream
//! from the run's seed (method.md §8). "p99.7" is pooled over every 0.1 s
//! truth sample of the steady-state window of all runs (method.md §10.3).

use atitude_sim::campaign::{InProcess, campaign};
mod common;

use common::scenario;

/// T4 and T5 on the baseline, 20 runs: the run-averaged NEES lies in the
/// χ²(120)/20 band [4.58, 7.61] at ≥ 90 % of window epochs and its mean is
/// within 10 % of 6; ±1σ in [0.55, 0.80], ±3σ ≥ 0.99; rms(e)/mean(√P) in
/// [0.8, 1.25]; pooled p99.7 within the §8 limits, no run above 2×.
#[test]
fn t4_t5_baseline_twenty_runs() {
    let sc = scenario("launch/nominal.toml");
    let c = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
    println!("{c}");
    assert_eq!(c.runs_failed, 0);
    let t4 = c.consistency.as_ref().expect("T4 figures");
    assert!(t4.nees_in_band_fraction >= 0.90, "{t4:?}");
    assert!((t4.nees_mean - 6.0).abs() <= 0.6, "{t4:?}");
    assert!(t4.fig4_ok && t4.ratio_ok, "{t4:?}");
    let t5 = c.requirements.as_ref().expect("T5 figures");
    assert!(t5.pooled_ok && t5.worst_run_ok, "{t5:?}");
}

/// A filter that believes its gyro ten times better than it is (Q × 0.01)
/// is overconfident, and the same statistics flag it. Over one orbit
/// (window 500–6180 s), where the covariance has reached the level that Q
/// sets; in the 1500 s baseline window √P is still set by P₀ and the
/// measurements, and Q × 0.01 moves the NEES by about 5 % only (see
/// docs/campaigns.md).
#[test]
fn t4_detects_a_mistuned_filter() {
    let mut sc = scenario("launch/nominal.toml");
    sc.duration_s = 6180.0;
    let good = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
    sc.estimator.q_scale = 0.01;
    let bad = campaign(&sc, 20, 2, &InProcess, &|_, _| {});
    println!("tuned:\n{good}\nQ × 0.01:\n{bad}");
    let (g, b) = (
        good.consistency.as_ref().expect("T4 figures"),
        bad.consistency.as_ref().expect("T4 figures"),
    );
    // the tuned filter: NEES mean within 10 % of 6
    assert!(g.nees_mean_ok, "{g:?}");
    // the mistuned one: NEES mean above the whole 95 % band, in the band at
    // fewer than half the epochs, and the campaign is called inconsistent
    assert!(b.nees_mean > b.nees_band[1], "{b:?}");
    assert!(b.nees_in_band_fraction < 0.5, "{b:?}");
    assert!(!b.consistent, "{b:?}");
}

/// With 200 runs the band is narrow ([5.53, 6.49]) and the figures settle:
/// the baseline filter is consistent on every T4 criterion.
#[test]
fn t4_baseline_two_hundred_runs() {
    let sc = scenario("launch/nominal.toml");
    let c = campaign(&sc, 200, 2, &InProcess, &|_, _| {});
    let t4 = c.consistency.as_ref().expect("T4 figures");
    println!("{c}");
    assert!(t4.consistent, "{t4:?}");
    for (i, r) in t4.rms_over_sigma.iter().enumerate() {
        assert!((0.8..=1.25).contains(r), "state {i}: rms(e)/rms(√P) {r}");
    }
}

/// The figures do not depend on the number of jobs.
#[test]
fn campaign_is_the_same_for_any_number_of_jobs() {
    let mut sc = scenario("launch/nominal.toml");
    sc.duration_s = 600.0;
    let a = campaign(&sc, 4, 1, &InProcess, &|_, _| {});
    let b = campaign(&sc, 4, 3, &InProcess, &|_, _| {});
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
}
