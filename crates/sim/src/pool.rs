//! The pooled statistics of many runs in bounded memory, mergeable in any
//! order and split with the same result bit for bit.
//!
//! One run's [`Accumulator`] keeps its steady-state samples, for exact
//! percentiles. A campaign cannot: 10⁴ one-orbit runs would hold 27 GB.
//! [`Pool`] keeps, whatever the number of runs:
//! - the p99.7 of |angle| and |rate| per axis in a [`Sketch`] (an HDR
//!   histogram with 3 significant digits);
//! - the sums behind the rms, NEES and NIS means in [`ExactSum`]s, so that
//!   the merge order does not change a bit;
//! - counts, maxima, and the worst end-of-run figures.

use atitude_model::DEG;
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::exact::ExactSum;
use crate::summary::{Accumulator, Summary, Verdict, fraction};
use atitude_scenario::SummaryCfg;

/// What one unit of a [`Sketch`] is worth, in rad or rad/s.
pub const SKETCH_UNIT: f64 = 1e-15;

/// The sketch's bound on a percentile: the reported value `r` and the exact
/// nearest-rank value `x` of the same samples satisfy
/// `x ≤ r < x·(1 + SKETCH_RELATIVE_ERROR) + SKETCH_UNIT` (in rad or rad/s).
/// A 3-significant-digit HDR histogram has buckets 2⁻¹⁰ wide relative to
/// their value, and reports a bucket's highest value.
pub const SKETCH_RELATIVE_ERROR: f64 = 1.0 / 1024.0;

/// A mergeable percentile sketch of non-negative values (rad or rad/s).
#[derive(Debug, Clone)]
pub struct Sketch(Histogram<u64>);

impl Default for Sketch {
    fn default() -> Self {
        Self(Histogram::new(3).expect("3 significant digits is a valid histogram"))
    }
}

impl Sketch {
    /// The largest value the histogram takes; larger ones are clamped.
    const MAX_UNITS: u64 = (i64::MAX / 2) as u64;

    pub fn record(&mut self, x: f64) {
        let u = (x.abs() / SKETCH_UNIT).ceil();
        let u = if u >= Self::MAX_UNITS as f64 {
            Self::MAX_UNITS
        } else {
            u as u64
        };
        // cannot fail: auto-resizing, and u is within its range
        let _ = self.0.record(u);
    }

    pub fn merge(&mut self, o: &Sketch) {
        // cannot fail: both auto-resize, with the same precision
        let _ = self.0.add(&o.0);
    }

    pub fn count(&self) -> u64 {
        self.0.len()
    }

    /// Nearest-rank quantile (as the one-run summary's), within
    /// [`SKETCH_RELATIVE_ERROR`]; NaN when empty.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.0.is_empty() {
            return f64::NAN;
        }
        self.0.value_at_quantile(q) as f64 * SKETCH_UNIT
    }

    /// The recorded buckets: (highest value of the bucket, count).
    pub fn buckets(&self) -> Vec<(f64, u64)> {
        self.0
            .iter_recorded()
            .map(|v| {
                (
                    v.value_iterated_to() as f64 * SKETCH_UNIT,
                    v.count_at_value(),
                )
            })
            .collect()
    }
}

impl Serialize for Sketch {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let b: Vec<(u64, u64)> = self
            .0
            .iter_recorded()
            .map(|v| (v.value_iterated_to(), v.count_at_value()))
            .collect();
        b.serialize(s)
    }
}

impl<'de> Deserialize<'de> for Sketch {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let b = Vec::<(u64, u64)>::deserialize(d)?;
        let mut h = Sketch::default();
        for (v, n) in b {
            h.0.record_n(v.min(Self::MAX_UNITS), n)
                .map_err(|e| serde::de::Error::custom(format!("sketch bucket {v}: {e:?}")))?;
        }
        Ok(h)
    }
}

/// `max` that does not depend on the order of its arguments (±0, NaN).
pub(crate) fn max_f64(a: f64, b: f64) -> f64 {
    if b.total_cmp(&a).is_gt() { b } else { a }
}

pub(crate) fn min_f64(a: f64, b: f64) -> f64 {
    if b.total_cmp(&a).is_lt() { b } else { a }
}

/// The earlier of two optional times, order-free.
pub(crate) fn earliest(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(min_f64(a, b)),
        (a, b) => a.or(b),
    }
}

/// The pooled figures of a set of runs (see the module's text).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Pool {
    runs: u64,
    /// Window samples per axis (the same for the three axes).
    samples: u64,
    angle: [Sketch; 3],
    rate: [Sketch; 3],
    angle_sq_rad2: [ExactSum; 3],
    rate_sq_rps2: [ExactSum; 3],
    angle_max_rad: [f64; 3],
    rate_max_rps: [f64; 3],
    est_err_sq_rad2: [ExactSum; 3],
    within1: [u64; 3],
    within3: [u64; 3],
    n_est: u64,
    nees_sum: ExactSum,
    nees_n: u64,
    nis_sum: ExactSum,
    nis_dof: u64,
    ctl_n: u64,
    sat_n: u64,
    max_h: f64,
    rejected: [u64; 3],
    safe_cmds: u64,
    integrity_alarms: u64,
    first_alarm_s: Option<f64>,
    /// Worst settling time of the settled runs, and how many never settled.
    settled_max_s: f64,
    unsettled_runs: u64,
    drift_err_end: [f64; 3],
    sqrt_p_end: [f64; 6],
    drift_1000_sq: [ExactSum; 3],
    drift_1000_n: u64,
}

impl Pool {
    /// Pool one run. Call before `acc.summary()`, which reorders its
    /// samples: the sums of squares are taken in sample order, as the
    /// run's own rms is.
    pub fn add_run(&mut self, acc: &Accumulator, settling_s: Option<f64>) {
        self.runs += 1;
        self.samples += acc.angle_rad[0].len() as u64;
        for i in 0..3 {
            let a = &acc.angle_rad[i];
            let r = &acc.rate_rps[i];
            self.angle_sq_rad2[i].add(a.iter().map(|x| x * x).sum());
            self.rate_sq_rps2[i].add(r.iter().map(|x| x * x).sum());
            for &x in a {
                self.angle[i].record(x);
                self.angle_max_rad[i] = max_f64(self.angle_max_rad[i], x);
            }
            for &x in r {
                self.rate[i].record(x);
                self.rate_max_rps[i] = max_f64(self.rate_max_rps[i], x);
            }
            self.est_err_sq_rad2[i].add(acc.est_err_sq_rad2[i]);
            self.within1[i] += acc.within1[i];
            self.within3[i] += acc.within3[i];
            self.rejected[i] += acc.rejected[i];
        }
        self.n_est += acc.n_est;
        self.nees_sum.add(acc.nees_sum);
        self.nees_n += acc.nees_n;
        self.nis_sum.add(acc.nis_sum);
        self.nis_dof += acc.nis_dof;
        self.ctl_n += acc.ctl_n;
        self.sat_n += acc.sat_n;
        self.max_h = max_f64(self.max_h, acc.max_h);
        self.safe_cmds += acc.safe_cmds;
        self.integrity_alarms += acc.integrity_alarms;
        self.first_alarm_s = earliest(self.first_alarm_s, acc.first_alarm_s);
        match settling_s {
            Some(s) => self.settled_max_s = max_f64(self.settled_max_s, s),
            None => self.unsettled_runs += 1,
        }
        let (d, p) = acc.end_figures();
        for i in 0..3 {
            self.drift_err_end[i] = max_f64(self.drift_err_end[i], d[i]);
        }
        for i in 0..6 {
            self.sqrt_p_end[i] = max_f64(self.sqrt_p_end[i], p[i]);
        }
        for d in &acc.drift_err_1000 {
            for i in 0..3 {
                self.drift_1000_sq[i].add(d[i] * d[i]);
            }
            self.drift_1000_n += 1;
        }
    }

    /// Pool the runs of `o` too.
    pub fn merge(&mut self, o: &Pool) {
        self.runs += o.runs;
        self.samples += o.samples;
        for i in 0..3 {
            self.angle[i].merge(&o.angle[i]);
            self.rate[i].merge(&o.rate[i]);
            self.angle_sq_rad2[i].merge(&o.angle_sq_rad2[i]);
            self.rate_sq_rps2[i].merge(&o.rate_sq_rps2[i]);
            self.angle_max_rad[i] = max_f64(self.angle_max_rad[i], o.angle_max_rad[i]);
            self.rate_max_rps[i] = max_f64(self.rate_max_rps[i], o.rate_max_rps[i]);
            self.est_err_sq_rad2[i].merge(&o.est_err_sq_rad2[i]);
            self.within1[i] += o.within1[i];
            self.within3[i] += o.within3[i];
            self.rejected[i] += o.rejected[i];
            self.drift_err_end[i] = max_f64(self.drift_err_end[i], o.drift_err_end[i]);
            self.drift_1000_sq[i].merge(&o.drift_1000_sq[i]);
        }
        for i in 0..6 {
            self.sqrt_p_end[i] = max_f64(self.sqrt_p_end[i], o.sqrt_p_end[i]);
        }
        self.n_est += o.n_est;
        self.nees_sum.merge(&o.nees_sum);
        self.nees_n += o.nees_n;
        self.nis_sum.merge(&o.nis_sum);
        self.nis_dof += o.nis_dof;
        self.ctl_n += o.ctl_n;
        self.sat_n += o.sat_n;
        self.max_h = max_f64(self.max_h, o.max_h);
        self.safe_cmds += o.safe_cmds;
        self.integrity_alarms += o.integrity_alarms;
        self.first_alarm_s = earliest(self.first_alarm_s, o.first_alarm_s);
        self.settled_max_s = max_f64(self.settled_max_s, o.settled_max_s);
        self.unsettled_runs += o.unsettled_runs;
        self.drift_1000_n += o.drift_1000_n;
    }

    pub fn runs(&self) -> u64 {
        self.runs
    }

    /// The per-axis sketches of |angle| and |rate| (rad, rad/s).
    pub fn sketches(&self) -> (&[Sketch; 3], &[Sketch; 3]) {
        (&self.angle, &self.rate)
    }

    /// The pooled summary (the one-run definitions of `summary.rs`, with the
    /// percentiles from the sketches).
    pub fn summary(&self, cfg: &SummaryCfg) -> Summary {
        let n = self.samples.max(1) as f64;
        let per_axis = |f: &dyn Fn(usize) -> f64| -> [f64; 3] { std::array::from_fn(f) };
        let pointing_p997 = per_axis(&|i| self.angle[i].quantile(0.997) / DEG);
        let rate_p997 = per_axis(&|i| self.rate[i].quantile(0.997) / DEG);
        let pointing_ok: [bool; 3] =
            std::array::from_fn(|i| pointing_p997[i] <= cfg.pointing_limit_deg[i]);
        let rate_ok: [bool; 3] = std::array::from_fn(|i| rate_p997[i] <= cfg.rate_limit_deg_s[i]);
        let judged = self.samples > 0;
        let all_ok = pointing_ok.iter().chain(&rate_ok).all(|&b| b);
        let n_est = self.n_est.max(1) as f64;
        let mean = |s: &ExactSum, k: u64| {
            if k == 0 {
                f64::NAN
            } else {
                s.value() / k as f64
            }
        };
        Summary {
            runs: self.runs,
            steady_state_start_s: cfg.steady_state_start_s,
            steady_state_end_s: cfg.steady_state_end_s,
            steady_state_samples: self.samples,
            pointing_limit_deg: cfg.pointing_limit_deg,
            rate_limit_deg_s: cfg.rate_limit_deg_s,
            pointing_rms_deg: per_axis(&|i| (self.angle_sq_rad2[i].value() / n).sqrt() / DEG),
            pointing_p997_deg: pointing_p997,
            pointing_max_deg: per_axis(&|i| self.angle_max_rad[i] / DEG),
            rate_rms_deg_s: per_axis(&|i| (self.rate_sq_rps2[i].value() / n).sqrt() / DEG),
            rate_p997_deg_s: rate_p997,
            rate_max_deg_s: per_axis(&|i| self.rate_max_rps[i] / DEG),
            pointing_ok,
            rate_ok,
            requirements_met: judged && all_ok,
            requirements: Verdict::of(judged, all_ok),
            settling_threshold_deg: cfg.settling_threshold_deg,
            settling_s: (self.unsettled_runs == 0 && self.runs > 0).then_some(self.settled_max_s),
            saturated_fraction: fraction(self.sat_n, self.ctl_n),
            max_wheel_momentum_nms: self.max_h,
            inputs_rejected: self.rejected,
            safe_mode_commands: self.safe_cmds,
            integrity_alarms: self.integrity_alarms,
            first_integrity_alarm_s: self.first_alarm_s,
            estimation_error_rms_deg: per_axis(&|i| {
                (self.est_err_sq_rad2[i].value() / n_est).sqrt() / DEG
            }),
            within_1sigma_fraction: per_axis(&|i| self.within1[i] as f64 / n_est),
            within_3sigma_fraction: per_axis(&|i| self.within3[i] as f64 / n_est),
            sqrt_p_angles_deg: [self.sqrt_p_end[0], self.sqrt_p_end[1], self.sqrt_p_end[2]],
            sqrt_p_drifts_deg_h: [self.sqrt_p_end[3], self.sqrt_p_end[4], self.sqrt_p_end[5]],
            drift_error_end_deg_h: self.drift_err_end,
            drift_error_rms_1000s_deg_h: (self.drift_1000_n > 0).then(|| {
                per_axis(&|i| (self.drift_1000_sq[i].value() / self.drift_1000_n as f64).sqrt())
            }),
            nees_mean: mean(&self.nees_sum, self.nees_n),
            nees_epochs: self.nees_n,
            nis_mean: mean(&self.nis_sum, self.nees_n),
            nis_mean_dof: if self.nees_n == 0 {
                f64::NAN
            } else {
                self.nis_dof as f64 / self.nees_n as f64
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sketch's nearest-rank quantile against the exact one, on
    /// log-uniform values over six decades: within the stated bound.
    #[test]
    fn sketch_quantiles_within_the_stated_error() {
        let mut seed = 3u64;
        let mut xs: Vec<f64> = (0..100_000)
            .map(|_| {
                seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                let u = (seed >> 11) as f64 / (1u64 << 53) as f64;
                1e-9 * 10f64.powf(6.0 * u)
            })
            .collect();
        let mut s = Sketch::default();
        xs.iter().for_each(|&x| s.record(x));
        xs.sort_by(f64::total_cmp);
        for q in [0.5, 0.9, 0.997, 1.0] {
            let exact = xs[((q * xs.len() as f64).ceil() as usize).clamp(1, xs.len()) - 1];
            let r = s.quantile(q);
            assert!(
                r >= exact && r < exact * (1.0 + SKETCH_RELATIVE_ERROR) + SKETCH_UNIT,
                "q {q}: sketch {r}, exact {exact}"
            );
        }
    }

    /// A sketch survives serialisation and merges to the same quantiles.
    #[test]
    fn sketch_round_trip_and_merge() {
        let (mut a, mut b, mut all) = (Sketch::default(), Sketch::default(), Sketch::default());
        for k in 1..5000u64 {
            let x = k as f64 * 1.7e-7;
            if k % 3 == 0 { &mut a } else { &mut b }.record(x);
            all.record(x);
        }
        let j = serde_json::to_string(&a).unwrap();
        let mut a2: Sketch = serde_json::from_str(&j).unwrap();
        a2.merge(&b);
        assert_eq!(a2.count(), all.count());
        assert_eq!(a2.buckets(), all.buckets());
        assert_eq!(a2.quantile(0.997).to_bits(), all.quantile(0.997).to_bits());
        // the buckets: every value counted once, each bucket's value its
        // highest, within the bound of the values in it
        assert_eq!(all.count(), 4999);
        let b = all.buckets();
        assert_eq!(b.iter().map(|(_, n)| n).sum::<u64>(), 4999);
        let (lo, hi) = (1.7e-7, 4999.0 * 1.7e-7);
        assert!(b[0].0 >= lo && b[0].0 < lo * (1.0 + SKETCH_RELATIVE_ERROR) + SKETCH_UNIT);
        let top = b.last().expect("a bucket").0;
        assert!(top >= hi && top < hi * (1.0 + SKETCH_RELATIVE_ERROR) + SKETCH_UNIT);
    }

    /// The stated bound is the histogram's, not a looser one: over many
    /// quantiles of log-uniform values the largest relative error seen is
    /// within it and more than a quarter of it.
    #[test]
    fn the_sketch_error_bound_is_tight() {
        let mut s = Sketch::default();
        let xs: Vec<f64> = (0..20_000).map(|k| 1e-6 * 1.0001f64.powi(k)).collect();
        xs.iter().for_each(|&x| s.record(x));
        let worst = (1..1000)
            .map(|j| {
                let q = j as f64 / 1000.0;
                let exact = xs[((q * xs.len() as f64).ceil() as usize) - 1];
                s.quantile(q) / exact - 1.0
            })
            .fold(0.0, f64::max);
        assert!(
            worst <= SKETCH_RELATIVE_ERROR && worst > SKETCH_RELATIVE_ERROR / 4.0,
            "worst relative error {worst}, bound {SKETCH_RELATIVE_ERROR}"
        );
    }

    #[test]
    fn max_min_and_earliest_do_not_depend_on_the_order() {
        for (a, b) in [(1.0, 2.0), (2.0, 1.0), (-0.0, 0.0), (0.0, -0.0)] {
            assert_eq!(max_f64(a, b).to_bits(), max_f64(b, a).to_bits());
            assert_eq!(min_f64(a, b).to_bits(), min_f64(b, a).to_bits());
        }
        assert_eq!(max_f64(1.0, 2.0), 2.0);
        assert_eq!(min_f64(1.0, 2.0), 1.0);
        assert_eq!(max_f64(-3.0, -4.0), -3.0);
        assert_eq!(min_f64(-3.0, -4.0), -4.0);
        assert_eq!(earliest(Some(3.0), Some(1.5)), Some(1.5));
        assert_eq!(earliest(None, Some(2.5)), Some(2.5));
        assert_eq!(earliest(Some(4.5), None), Some(4.5));
        assert_eq!(earliest(None, None), None);
    }

    /// Two runs, each added to a pool of its own and the pools merged, give
    /// the summary of the two runs' accumulators merged (the exact pooled
    /// summary): every figure the same (1e-9 relative), but the p99.7s,
    /// which are the sketch's, within its bound of the exact ones.
    #[test]
    fn a_pool_gives_the_exact_pooled_summary_with_the_sketchs_percentiles() {
        use crate::summary::tests::{accumulate, agree, synthetic};
        let cfg = SummaryCfg {
            steady_state_start_s: 500.0,
            steady_state_end_s: Some(1100.0),
            pointing_limit_deg: [0.05, 0.05, 0.01],
            ..SummaryCfg::default()
        };
        let (a, b) = (
            accumulate(&cfg, &synthetic(1)),
            accumulate(&cfg, &synthetic(2)),
        );
        let mut exact = a.clone();
        exact.merge(&b);
        let want = exact.summary();
        let (mut pa, mut pb) = (Pool::default(), Pool::default());
        pa.add_run(&a, a.settling());
        pb.add_run(&b, b.settling());
        pa.merge(&pb);
        assert_eq!(pa.runs(), 2);
        let mut got = pa.summary(&cfg);
        let within =
            |r: f64, x: f64| r >= x && r < x * (1.0 + SKETCH_RELATIVE_ERROR) + SKETCH_UNIT / DEG;
        for i in 0..3 {
            assert!(
                within(got.pointing_p997_deg[i], want.pointing_p997_deg[i]),
                "pointing p99.7 {i}: {} vs {}",
                got.pointing_p997_deg[i],
                want.pointing_p997_deg[i]
            );
            assert!(
                within(got.rate_p997_deg_s[i], want.rate_p997_deg_s[i]),
                "rate p99.7 {i}: {} vs {}",
                got.rate_p997_deg_s[i],
                want.rate_p997_deg_s[i]
            );
        }
        got.pointing_p997_deg = want.pointing_p997_deg;
        got.rate_p997_deg_s = want.rate_p997_deg_s;
        agree(&got, &want);
        // a run that never settled: the pool is not settled either, and
        // counts it (as a shard's pool.json says)
        let mut never = Pool::default();
        never.add_run(&a, None);
        let mut twice = never.clone();
        never.merge(&pb);
        assert_eq!(never.summary(&cfg).settling_s, None);
        twice.merge(&never);
        let json = serde_json::to_value(&twice).expect("json");
        assert_eq!(json["unsettled_runs"], 2, "{}", json["unsettled_runs"]);
    }

    /// A pool of no run judges nothing and reports no settling time and
    /// no drift error at 1000 s.
    #[test]
    fn an_empty_pool_judges_nothing() {
        let s = Pool::default().summary(&SummaryCfg::default());
        assert_eq!(s.requirements, Verdict::NotJudged);
        assert!(!s.requirements_met);
        assert_eq!(s.settling_s, None);
        assert_eq!(s.drift_error_rms_1000s_deg_h, None);
        assert_eq!(s.steady_state_samples, 0);
    }
}
