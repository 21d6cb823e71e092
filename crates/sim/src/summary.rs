//! Summary statistics of a run (or of several pooled runs).
//!
//! Definitions (stated once, used by `atitude sim`, `atitude run` and the tests):
//! - steady-state window: truth samples with `t ≥ summary.steady_state_start_s`
//!   (and `≤ steady_state_end_s` if set);
//! - pointing: |small angle of B relative to O| per axis; rate: |ω_BO_B| per
//!   axis (rate relative to the orbit frame);
//! - p99.7: nearest-rank 99.7th percentile of the pooled window samples
//!   ("3σ" of method.md §10.3), at the 10 Hz truth rate;
//! - settling: the earliest time after which every |angle| stays below the
//!   threshold for the rest of the run (worst run when pooled);
//! - saturated fraction: control instants in the window with any axis clamped;
//! - ±1σ/±3σ: window epochs (10 Hz) with |â − a| ≤ k·√P_ii;
//! - NEES: `x̃ᵀ P⁻¹ x̃` over the 6 states at window epochs with an update;
//! - NIS: mean of the update's NIS over the same epochs, with its mean dof.

use atitude_model::types::{cmd_status, status};
use atitude_model::{DEG, DEG_PER_H, NS_PER_S};
use serde::{Deserialize, Serialize};

use crate::harness::{Observer, StepRecord};
use atitude_scenario::SummaryCfg;

/// Accumulates the statistics of one or more runs.
#[derive(Debug, Clone)]
pub struct Accumulator {
    pub(crate) cfg: SummaryCfg,
    pub(crate) start_ns: u64,
    pub(crate) end_ns: u64,
    /// Window samples of |angle| (rad) and |rate relative to O| (rad/s);
    /// converted to degrees only for the figures, off the per-step path.
    pub(crate) angle_rad: [Vec<f64>; 3],
    pub(crate) rate_rps: [Vec<f64>; 3],
    /// Σ (â − a)², rad².
    pub(crate) est_err_sq_rad2: [f64; 3],
    pub(crate) within1: [u64; 3],
    pub(crate) within3: [u64; 3],
    pub(crate) n_est: u64,
    pub(crate) nees_sum: f64,
    pub(crate) nees_n: u64,
    pub(crate) nis_sum: f64,
    pub(crate) nis_dof: u64,
    pub(crate) ctl_n: u64,
    pub(crate) sat_n: u64,
    pub(crate) max_h: f64,
    pub(crate) rejected: [u64; 3],
    pub(crate) safe_cmds: u64,
    pub(crate) integrity_alarms: u64,
    pub(crate) first_alarm_s: Option<f64>,
    pub(crate) runs: u64,
    /// Per run: time of the last sample outside the settling threshold.
    pub(crate) unsettled_s: Vec<Option<f64>>,
    pub(crate) step_s: f64,
    pub(crate) last_t_s: f64,
    /// End-of-run figures of the runs merged so far (worst per component).
    pub(crate) drift_err_end: [f64; 3],
    pub(crate) sqrt_p_end: [f64; 6],
    pub(crate) last: Option<([f64; 3], [f64; 3], [f64; 6])>,
    pub(crate) drift_err_1000: Vec<[f64; 3]>,
}

/// `xᵀ P⁻¹ x` for a symmetric positive-definite 6×6 `P` (row-major), by an
/// in-place Cholesky factorisation; `None` if `P` is not positive definite.
pub(crate) fn quad_form_inv(p: &[f64; 36], x: &[f64; 6]) -> Option<f64> {
    let mut l = [0.0f64; 36];
    for i in 0..6 {
        for j in 0..=i {
            let mut s = p[i * 6 + j];
            for k in 0..j {
                s -= l[i * 6 + k] * l[j * 6 + k];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                l[i * 6 + i] = s.sqrt();
            } else {
                l[i * 6 + j] = s / l[j * 6 + j];
            }
        }
    }
    // forward substitution: L y = x, then xᵀP⁻¹x = |y|²
    let mut y = [0.0f64; 6];
    let mut q = 0.0;
    for i in 0..6 {
        let mut s = x[i];
        for k in 0..i {
            s -= l[i * 6 + k] * y[k];
        }
        y[i] = s / l[i * 6 + i];
        q += y[i] * y[i];
    }
    Some(q)
}

fn nearest_rank(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let idx = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    *v.select_nth_unstable_by(idx, f64::total_cmp).1
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

impl Accumulator {
    /// A new accumulator for one run.
    pub fn new(cfg: &SummaryCfg, expected_samples: usize) -> Self {
        let v = || Vec::with_capacity(expected_samples);
        Self {
            cfg: cfg.clone(),
            start_ns: atitude_model::s_to_ns(cfg.steady_state_start_s),
            end_ns: cfg
                .steady_state_end_s
                .map_or(u64::MAX, atitude_model::s_to_ns),
            angle_rad: [v(), v(), v()],
            rate_rps: [v(), v(), v()],
            est_err_sq_rad2: [0.0; 3],
            within1: [0; 3],
            within3: [0; 3],
            n_est: 0,
            nees_sum: 0.0,
            nees_n: 0,
            nis_sum: 0.0,
            nis_dof: 0,
            ctl_n: 0,
            sat_n: 0,
            max_h: 0.0,
            rejected: [0; 3],
            safe_cmds: 0,
            integrity_alarms: 0,
            first_alarm_s: None,
            runs: 1,
            unsettled_s: vec![None],
            step_s: 0.0,
            last_t_s: 0.0,
            drift_err_end: [0.0; 3],
            sqrt_p_end: [0.0; 6],
            last: None,
            drift_err_1000: Vec::new(),
        }
    }

    /// The end-of-run figures from the last step seen.
    pub(crate) fn end_figures(&self) -> ([f64; 3], [f64; 6]) {
        match self.last {
            None => (self.drift_err_end, self.sqrt_p_end),
            Some((est, truth, var)) => (
                std::array::from_fn(|i| ((est[i] - truth[i]) / DEG_PER_H).abs()),
                std::array::from_fn(|i| var[i].sqrt() / if i < 3 { DEG } else { DEG_PER_H }),
            ),
        }
    }

    /// Pool another run into this one.
    pub fn merge(&mut self, o: &Accumulator) {
        let (d, p) = self.end_figures();
        self.drift_err_end = d;
        self.sqrt_p_end = p;
        self.last = None;
        let (od, op) = o.end_figures();
        for i in 0..3 {
            self.angle_rad[i].extend_from_slice(&o.angle_rad[i]);
            self.rate_rps[i].extend_from_slice(&o.rate_rps[i]);
            self.est_err_sq_rad2[i] += o.est_err_sq_rad2[i];
            self.within1[i] += o.within1[i];
            self.within3[i] += o.within3[i];
        }
        self.n_est += o.n_est;
        self.nees_sum += o.nees_sum;
        self.nees_n += o.nees_n;
        self.nis_sum += o.nis_sum;
        self.nis_dof += o.nis_dof;
        self.ctl_n += o.ctl_n;
        self.sat_n += o.sat_n;
        self.max_h = self.max_h.max(o.max_h);
        for i in 0..3 {
            self.rejected[i] += o.rejected[i];
        }
        self.safe_cmds += o.safe_cmds;
        self.integrity_alarms += o.integrity_alarms;
        self.first_alarm_s = crate::pool::earliest(self.first_alarm_s, o.first_alarm_s);
        self.runs += o.runs;
        self.unsettled_s.extend_from_slice(&o.unsettled_s);
        self.drift_err_1000.extend_from_slice(&o.drift_err_1000);
        self.last_t_s = self.last_t_s.max(o.last_t_s);
        // end-of-run figures: keep the worst (largest) per component
        for i in 0..3 {
            self.drift_err_end[i] = self.drift_err_end[i].max(od[i]);
        }
        for i in 0..6 {
            self.sqrt_p_end[i] = self.sqrt_p_end[i].max(op[i]);
        }
    }

    /// The settling time (the worst run's when pooled), or `None` if a run
    /// never settled.
    pub fn settling(&self) -> Option<f64> {
        self.unsettled_s
            .iter()
            .map(|u| match u {
                None => Some(0.0),
                Some(t) if *t + self.step_s <= self.last_t_s => Some(t + self.step_s),
                Some(_) => None,
            })
            .try_fold(0.0f64, |acc, s| s.map(|s| acc.max(s)))
    }

    /// Compute the summary. (Reorders the stored samples, which changes
    /// nothing for later calls.)
    pub fn summary(&mut self) -> Summary {
        let (drift_err_end, sqrt_p_end) = self.end_figures();
        let mut pointing_p997 = [0.0; 3];
        let mut rate_p997 = [0.0; 3];
        let mut pointing_rms = [0.0; 3];
        let mut rate_rms = [0.0; 3];
        let mut pointing_max = [0.0; 3];
        let mut rate_max = [0.0; 3];
        // a percentile or maximum of |x|/DEG is that of |x|, divided by DEG
        for i in 0..3 {
            let a = &mut self.angle_rad[i];
            pointing_rms[i] = rms(a) / DEG;
            pointing_max[i] = a.iter().copied().fold(0.0, f64::max) / DEG;
            pointing_p997[i] = nearest_rank(a, 0.997) / DEG;
            let r = &mut self.rate_rps[i];
            rate_rms[i] = rms(r) / DEG;
            rate_max[i] = r.iter().copied().fold(0.0, f64::max) / DEG;
            rate_p997[i] = nearest_rank(r, 0.997) / DEG;
        }
        let n_est = self.n_est.max(1) as f64;
        let pointing_ok: [bool; 3] =
            std::array::from_fn(|i| pointing_p997[i] <= self.cfg.pointing_limit_deg[i]);
        let rate_ok: [bool; 3] =
            std::array::from_fn(|i| rate_p997[i] <= self.cfg.rate_limit_deg_s[i]);
        let samples = self.angle_rad[0].len() as u64;
        let all_ok = pointing_ok.iter().chain(&rate_ok).all(|&b| b);
        let settling_s = self.settling();
        let drift_1000 = if self.drift_err_1000.is_empty() {
            None
        } else {
            let n = self.drift_err_1000.len() as f64;
            Some(std::array::from_fn(|i| {
                (self.drift_err_1000.iter().map(|d| d[i] * d[i]).sum::<f64>() / n).sqrt()
            }))
        };
        Summary {
            runs: self.runs,
            steady_state_start_s: self.cfg.steady_state_start_s,
            steady_state_end_s: self.cfg.steady_state_end_s,
            steady_state_samples: samples,
            pointing_limit_deg: self.cfg.pointing_limit_deg,
            rate_limit_deg_s: self.cfg.rate_limit_deg_s,
            pointing_rms_deg: pointing_rms,
            pointing_p997_deg: pointing_p997,
            pointing_max_deg: pointing_max,
            rate_rms_deg_s: rate_rms,
            rate_p997_deg_s: rate_p997,
            rate_max_deg_s: rate_max,
            pointing_ok,
            rate_ok,
            // (with no sample every p99.7 is NaN and `all_ok` false, so
            // `samples >= 0` here would change nothing: an equivalent mutant)
            requirements_met: samples > 0 && all_ok,
            requirements: Verdict::of(samples > 0, all_ok),
            settling_threshold_deg: self.cfg.settling_threshold_deg,
            settling_s,
            saturated_fraction: fraction(self.sat_n, self.ctl_n),
            max_wheel_momentum_nms: self.max_h,
            inputs_rejected: self.rejected,
            safe_mode_commands: self.safe_cmds,
            integrity_alarms: self.integrity_alarms,
            first_integrity_alarm_s: self.first_alarm_s,
            estimation_error_rms_deg: std::array::from_fn(|i| {
                (self.est_err_sq_rad2[i] / n_est).sqrt() / DEG
            }),
            within_1sigma_fraction: std::array::from_fn(|i| self.within1[i] as f64 / n_est),
            within_3sigma_fraction: std::array::from_fn(|i| self.within3[i] as f64 / n_est),
            sqrt_p_angles_deg: [sqrt_p_end[0], sqrt_p_end[1], sqrt_p_end[2]],
            sqrt_p_drifts_deg_h: [sqrt_p_end[3], sqrt_p_end[4], sqrt_p_end[5]],
            drift_error_end_deg_h: drift_err_end,
            drift_error_rms_1000s_deg_h: drift_1000,
            nees_mean: if self.nees_n == 0 {
                f64::NAN
            } else {
                self.nees_sum / self.nees_n as f64
            },
            nees_epochs: self.nees_n,
            nis_mean: if self.nees_n == 0 {
                f64::NAN
            } else {
                self.nis_sum / self.nees_n as f64
            },
            nis_mean_dof: if self.nees_n == 0 {
                f64::NAN
            } else {
                self.nis_dof as f64 / self.nees_n as f64
            },
        }
    }
}

impl Observer for Accumulator {
    fn on_step(&mut self, rec: &StepRecord<'_>) {
        let t = rec.truth;
        let t_s = atitude_model::ns_to_s(t.t_ns);
        // the base step, from the first sample after t = 0 (`>=` would set 0
        // at t = 0 and then the same at the next sample: equivalent)
        if self.step_s == 0.0 && t.t_ns > 0 {
            self.step_s = t_s;
        }
        self.last_t_s = t_s;
        let thr = self.cfg.settling_threshold_deg * DEG;
        if t.angles_bo_rad.iter().any(|a| a.abs() >= thr) {
            *self.unsettled_s.last_mut().expect("one run") = Some(t_s);
        }
        // over the whole run, not only the window: what the estimator refused
        // and the commands the controller gave in safe mode
        for (i, bit) in [
            status::GYRO_REJECTED,
            status::HORIZON_REJECTED,
            status::SUN_REJECTED,
        ]
        .into_iter()
        .enumerate()
        {
            if rec.estimate.status & bit != 0 {
                self.rejected[i] += 1;
            }
        }
        if rec
            .command
            .is_some_and(|c| c.status & cmd_status::SAFE != 0)
        {
            self.safe_cmds += 1;
        }
        if rec.estimate.status & status::INTEGRITY_ALARM != 0 {
            self.integrity_alarms += 1;
            self.first_alarm_s.get_or_insert(t_s);
        }
        for h in t.h_wheel_b_nms {
            self.max_h = self.max_h.max(h.abs());
        }
        let e = rec.estimate;
        let b_true = rec.gyro_truth.drift_b_rps;
        if t.t_ns == 1000 * NS_PER_S {
            self.drift_err_1000.push(std::array::from_fn(|i| {
                (e.drift_b_rps[i] - b_true[i]) / DEG_PER_H
            }));
        }
        self.last = Some((
            e.drift_b_rps,
            b_true,
            std::array::from_fn(|i| e.p_row_major[i * 7]),
        ));
        if t.t_ns < self.start_ns || t.t_ns > self.end_ns {
            return;
        }
        for i in 0..3 {
            self.angle_rad[i].push(t.angles_bo_rad[i].abs());
            self.rate_rps[i].push(t.omega_bo_b_rps[i].abs());
            let err = e.angles_rad[i] - t.angles_bo_rad[i];
            let (e2, var) = (err * err, e.p_row_major[i * 7]);
            self.est_err_sq_rad2[i] += e2;
            if e2 <= var {
                self.within1[i] += 1;
            }
            if e2 <= 9.0 * var {
                self.within3[i] += 1;
            }
        }
        self.n_est += 1;
        if let Some(c) = rec.command {
            self.ctl_n += 1;
            if c.saturated != 0 {
                self.sat_n += 1;
            }
        }
        if e.n_obs > 0 {
            let x = [
                e.angles_rad[0] - t.angles_bo_rad[0],
                e.angles_rad[1] - t.angles_bo_rad[1],
                e.angles_rad[2] - t.angles_bo_rad[2],
                e.drift_b_rps[0] - b_true[0],
                e.drift_b_rps[1] - b_true[1],
                e.drift_b_rps[2] - b_true[2],
            ];
            if let Some(nees) = quad_form_inv(&e.p_row_major, &x) {
                self.nees_sum += nees;
                self.nees_n += 1;
                self.nis_sum += e.nis;
                self.nis_dof += e.n_obs as u64;
            }
        }
    }
}

/// The summary of a run, with stable field names (documented in
/// `docs/summary.md`). Arrays are (roll, pitch, yaw) or (x, y, z).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub runs: u64,
    pub steady_state_start_s: f64,
    pub steady_state_end_s: Option<f64>,
    pub steady_state_samples: u64,
    pub pointing_limit_deg: [f64; 3],
    pub rate_limit_deg_s: [f64; 3],
    pub pointing_rms_deg: [f64; 3],
    pub pointing_p997_deg: [f64; 3],
    pub pointing_max_deg: [f64; 3],
    pub rate_rms_deg_s: [f64; 3],
    pub rate_p997_deg_s: [f64; 3],
    pub rate_max_deg_s: [f64; 3],
    pub pointing_ok: [bool; 3],
    pub rate_ok: [bool; 3],
    pub requirements_met: bool,
    /// The verdict in words: met, not met, or not judged (no sample in the
    /// steady-state window: the run is shorter than it).
    #[serde(default)]
    pub requirements: Verdict,
    pub settling_threshold_deg: f64,
    pub settling_s: Option<f64>,
    pub saturated_fraction: f64,
    pub max_wheel_momentum_nms: f64,
    /// Steps at which the estimator rejected its (gyro, horizon, Sun) input:
    /// not finite, out of range or outside the NIS gate; whole run.
    #[serde(default)]
    pub inputs_rejected: [u64; 3],
    /// Commands in safe mode (zero torque: the estimate was not usable),
    /// whole run.
    #[serde(default)]
    pub safe_mode_commands: u64,
    /// Times the estimator's integrity monitor tripped (its windowed NIS or mean
    /// test), whole run; 0 on a nominal run.
    #[serde(default)]
    pub integrity_alarms: u64,
    /// When it first tripped, s (the earliest over pooled runs).
    #[serde(default)]
    pub first_integrity_alarm_s: Option<f64>,
    pub estimation_error_rms_deg: [f64; 3],
    pub within_1sigma_fraction: [f64; 3],
    pub within_3sigma_fraction: [f64; 3],
    pub sqrt_p_angles_deg: [f64; 3],
    pub sqrt_p_drifts_deg_h: [f64; 3],
    pub drift_error_end_deg_h: [f64; 3],
    pub drift_error_rms_1000s_deg_h: Option<[f64; 3]>,
    pub nees_mean: f64,
    pub nees_epochs: u64,
    pub nis_mean: f64,
    pub nis_mean_dof: f64,
}

/// The verdict on the requirements of a summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Verdict {
    #[serde(rename = "met")]
    Met,
    #[serde(rename = "not met")]
    NotMet,
    /// No sample in the steady-state window: nothing to judge.
    #[default]
    #[serde(rename = "not judged (no sample in the window)")]
    NotJudged,
}

impl Verdict {
    /// `judged`: there is a sample in the window; `all_ok`: every axis is
    /// within its limits.
    pub fn of(judged: bool, all_ok: bool) -> Self {
        match (judged, all_ok) {
            (false, _) => Verdict::NotJudged,
            (true, true) => Verdict::Met,
            (true, false) => Verdict::NotMet,
        }
    }
}

/// `n / d`, 0 when `d` is 0.
pub(crate) fn fraction(n: u64, d: u64) -> f64 {
    if d == 0 { 0.0 } else { n as f64 / d as f64 }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Verdict::Met => "MET",
            Verdict::NotMet => "NOT MET",
            Verdict::NotJudged => "not judged (no sample in the window)",
        })
    }
}

fn row3(label: &str, v: [f64; 3], fmt: impl Fn(f64) -> String) -> String {
    format!(
        "  {label:<26}{:>12}{:>12}{:>12}",
        fmt(v[0]),
        fmt(v[1]),
        fmt(v[2])
    )
}

fn verdict(ok: [bool; 3]) -> &'static str {
    if ok.iter().all(|&b| b) {
        "pass"
    } else {
        "FAIL"
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let e = |x: f64| format!("{x:.3e}");
        let d = |x: f64| format!("{x:.4}");
        let pc = |x: f64| format!("{:.1} %", 100.0 * x);
        // the window's figures mean nothing without a sample in it
        let win = self.steady_state_samples > 0;
        fn gated<'a>(win: bool, f: &'a dyn Fn(f64) -> String) -> impl Fn(f64) -> String + 'a {
            move |x| if win { f(x) } else { "—".into() }
        }
        let end = self
            .steady_state_end_s
            .map_or("end".to_string(), |e| format!("{e} s"));
        writeln!(
            f,
            "steady state {} s to {end}: {} truth samples{}",
            self.steady_state_start_s,
            self.steady_state_samples,
            if self.runs > 1 {
                format!(", pooled over {} runs", self.runs)
            } else {
                String::new()
            }
        )?;
        if self.steady_state_samples == 0 {
            writeln!(
                f,
                "  no truth sample in the steady-state window: the run is shorter than summary.steady_state_start_s"
            )?;
        }
        writeln!(f, "  {:<26}{:>12}{:>12}{:>12}", "", "roll", "pitch", "yaw")?;
        writeln!(
            f,
            "{}",
            row3("|angle| rms [deg]", self.pointing_rms_deg, gated(win, &d))
        )?;
        writeln!(
            f,
            "{}   limit {} deg: {}",
            row3(
                "|angle| p99.7 [deg]",
                self.pointing_p997_deg,
                gated(win, &d)
            ),
            self.pointing_limit_deg[0],
            if win {
                verdict(self.pointing_ok)
            } else {
                "not judged"
            }
        )?;
        writeln!(
            f,
            "{}",
            row3("|angle| max [deg]", self.pointing_max_deg, gated(win, &d))
        )?;
        writeln!(
            f,
            "{}",
            row3("|rate| rms [deg/s]", self.rate_rms_deg_s, gated(win, &e))
        )?;
        writeln!(
            f,
            "{}   limit {:.0e}/{:.0e}/{:.0e} deg/s: {}",
            row3("|rate| p99.7 [deg/s]", self.rate_p997_deg_s, gated(win, &e)),
            self.rate_limit_deg_s[0],
            self.rate_limit_deg_s[1],
            self.rate_limit_deg_s[2],
            if win {
                verdict(self.rate_ok)
            } else {
                "not judged"
            }
        )?;
        writeln!(
            f,
            "{}",
            row3("|rate| max [deg/s]", self.rate_max_deg_s, gated(win, &e))
        )?;
        writeln!(
            f,
            "{}",
            row3(
                "estimation error rms [deg]",
                self.estimation_error_rms_deg,
                gated(win, &d)
            )
        )?;
        writeln!(
            f,
            "{}   ideal 68.3 %",
            row3("within ±1σ", self.within_1sigma_fraction, gated(win, &pc))
        )?;
        writeln!(
            f,
            "{}   ideal 99.7 %",
            row3("within ±3σ", self.within_3sigma_fraction, gated(win, &pc))
        )?;
        writeln!(
            f,
            "{}",
            row3(
                "√P angles at end [deg]",
                self.sqrt_p_angles_deg,
                |x| format!("{x:.5}")
            )
        )?;
        writeln!(
            f,
            "{}",
            row3("√P drifts at end [deg/h]", self.sqrt_p_drifts_deg_h, d)
        )?;
        writeln!(
            f,
            "{}",
            row3("|drift error| end [deg/h]", self.drift_error_end_deg_h, d)
        )?;
        if let Some(v) = self.drift_error_rms_1000s_deg_h {
            writeln!(f, "{}", row3("drift error @1000 s [deg/h]", v, d))?;
        }
        match self.settling_s {
            Some(s) => writeln!(
                f,
                "  settling (all |angle| < {} deg): {s:.1} s",
                self.settling_threshold_deg
            )?,
            None => writeln!(
                f,
                "  settling (all |angle| < {} deg): not settled",
                self.settling_threshold_deg
            )?,
        }
        writeln!(
            f,
            "  torque-saturated control steps: {:.2} %",
            100.0 * self.saturated_fraction
        )?;
        writeln!(
            f,
            "  max |wheel momentum|: {:.4} N m s",
            self.max_wheel_momentum_nms
        )?;
        if self.inputs_rejected.iter().any(|&n| n > 0) || self.safe_mode_commands > 0 {
            writeln!(
                f,
                "  inputs rejected (gyro/horizon/Sun steps): {}/{}/{}; safe-mode commands: {}",
                self.inputs_rejected[0],
                self.inputs_rejected[1],
                self.inputs_rejected[2],
                self.safe_mode_commands
            )?;
        }
        if self.integrity_alarms > 0 {
            writeln!(
                f,
                "  integrity monitor: {} alarm(s), the first at {} s (a drift step corrected, or the covariance inflated: the estimator's log says which)",
                self.integrity_alarms,
                self.first_integrity_alarm_s
                    .map_or("-".into(), |t| format!("{t:.1}"))
            )?;
        }
        writeln!(
            f,
            "  NEES mean {:.2} (ideal 6) over {} update epochs; NIS mean {:.2} ({:.1} dof)",
            self.nees_mean, self.nees_epochs, self.nis_mean, self.nis_mean_dof
        )?;
        write!(
            f,
            "  requirements (3σ pointing and rate, method.md §8): {}",
            self.requirements
        )
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn a_run_shorter_than_the_window_shows_no_figures_and_no_verdict() {
        let text = Accumulator::new(&SummaryCfg::default(), 0)
            .summary()
            .to_string();
        assert!(text.contains("0 truth samples"), "{text}");
        assert!(
            !text.contains("-0.0000") && !text.contains("pass"),
            "{text}"
        );
        assert_eq!(text.matches("not judged").count(), 3, "{text}");
        assert!(
            text.ends_with(
                "requirements (3σ pointing and rate, method.md §8): not judged (no sample in the window)"
            ),
            "{text}"
        );
        let rms = text
            .lines()
            .find(|l| l.contains("|angle| rms"))
            .expect("rms row");
        assert_eq!(rms.matches('—').count(), 3, "{rms}");
        let s = Accumulator::new(&SummaryCfg::default(), 0).summary();
        assert_eq!(s.requirements, Verdict::NotJudged);
        assert!(!s.requirements_met);
        let json = serde_json::to_value(&s).expect("json");
        assert_eq!(json["requirements"], "not judged (no sample in the window)");
    }

    /// The nearest-rank p99.7 on series with a known answer: the
    /// ⌈0.997·n⌉-th smallest, whatever the order.
    #[test]
    fn the_p997_is_the_nearest_rank() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        assert_eq!(nearest_rank(&mut v, 0.997), 997.0);
        let mut v: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(nearest_rank(&mut v, 0.997), 10.0);
        // n = 334: ⌈332.998⌉ = 333
        let mut v: Vec<f64> = (0..334).map(|i| f64::from((i * 7919) % 334)).collect();
        assert_eq!(nearest_rank(&mut v, 0.997), 332.0);
        // n = 200: ⌈199.4⌉ = 200, where rounding would give the 199th
        let mut v: Vec<f64> = (1..=200).map(f64::from).collect();
        assert_eq!(nearest_rank(&mut v, 0.997), 200.0);
        let mut v = vec![5.0];
        assert_eq!(nearest_rank(&mut v, 0.997), 5.0);
        assert!(nearest_rank(&mut [], 0.997).is_nan());
        // the median of 1..=5
        let mut v = vec![3.0, 1.0, 5.0, 2.0, 4.0];
        assert_eq!(nearest_rank(&mut v, 0.5), 3.0);
    }

    use atitude_model::types::{Estimate, GyroSample, GyroTruth, TorqueCmd, Truth};

    /// One step of a synthetic run: the truth, the true drift, the
    /// estimate and the command (control instants only).
    pub(crate) type Step = (Truth, GyroTruth, Estimate, Option<TorqueCmd>);

    /// A synthetic run of 1200 s at 10 Hz whose every value the summary
    /// reads varies from step to step (a deterministic hash of the step and
    /// `seed`): angles that settle after about 200 s, rates, wheel momenta,
    /// estimation errors, covariances (one not positive definite at an
    /// update), updates with their NIS every 10 steps, rejected inputs,
    /// two integrity alarms, commands every 10 steps (some saturated, the
    /// first ones in safe mode).
    pub(crate) fn synthetic(seed: u64) -> Vec<Step> {
        let u = |k: u64, j: u64| {
            let mut h = (k ^ (seed << 32)).wrapping_mul(0x9e37_79b9_7f4a_7c15)
                ^ j.wrapping_mul(0xd1b5_4a32_d192_ed03);
            h ^= h >> 29;
            h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
            h ^= h >> 32;
            (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        (0..=12_000u64)
            .map(|k| {
                let t_ns = k * 100_000_000;
                let settle = if k < 2000 + 10 * seed { 1.0 } else { 0.04 };
                let truth = Truth {
                    k,
                    t_ns,
                    angles_bo_rad: std::array::from_fn(|i| {
                        settle * [0.9, 1.6, 0.4][i] * u(k, i as u64) * DEG
                    }),
                    omega_bo_b_rps: std::array::from_fn(|i| {
                        [1e-3, 2e-3, 4e-3][i] * u(k, 3 + i as u64) * DEG
                    }),
                    h_wheel_b_nms: std::array::from_fn(|i| 0.4 * u(k, 6 + i as u64)),
                    ..Truth::default()
                };
                let gt = GyroTruth {
                    k,
                    t_ns,
                    drift_b_rps: std::array::from_fn(|i| u(k, 9 + i as u64) * DEG_PER_H),
                };
                let mut p = [0.0; 36];
                for i in 0..6 {
                    let sigma = if i < 3 { 0.01 * DEG } else { 0.2 * DEG_PER_H };
                    p[i * 7] = (sigma * (1.2 + 0.5 * u(k, 12 + i as u64))).powi(2);
                }
                // a correlation of 0.3 between roll and the x drift
                p[3] = 0.3 * (p[0] * p[21]).sqrt();
                p[18] = p[3];
                let update = k % 10 == 0;
                if k == 6000 {
                    p[14] = -p[14];
                }
                let mut st = status::INITIALISED;
                for (n, bit) in [
                    (97, status::GYRO_REJECTED),
                    (89, status::HORIZON_REJECTED),
                    (83, status::SUN_REJECTED),
                ] {
                    if k % n == 1 {
                        st |= bit;
                    }
                }
                // two alarms in the first run, three in the second
                if k == 5000 + seed || k == 9000 || (seed == 2 && k == 11_000) {
                    st |= status::INTEGRITY_ALARM;
                }
                let e = Estimate {
                    k,
                    t_ns,
                    // now and then an error beyond 3σ
                    angles_rad: std::array::from_fn(|i| {
                        let big = if k % 37 == 0 { 8.0 } else { 1.0 };
                        truth.angles_bo_rad[i] + big * 0.015 * DEG * u(k, 18 + i as u64)
                    }),
                    drift_b_rps: std::array::from_fn(|i| {
                        gt.drift_b_rps[i] + 0.3 * DEG_PER_H * u(k, 21 + i as u64)
                    }),
                    p_row_major: p,
                    n_obs: if update { 2 + (k / 10 % 2) as u32 } else { 0 },
                    nis: if update { 2.5 + 2.0 * u(k, 24) } else { 0.0 },
                    status: st,
                    ..Estimate::default()
                };
                let c = (k % 10 == 0).then(|| TorqueCmd {
                    k,
                    t_ns,
                    saturated: if k % 70 == 0 { 0b010 } else { 0 },
                    status: if k < 50 { cmd_status::SAFE } else { 0 },
                    ..TorqueCmd::default()
                });
                (truth, gt, e, c)
            })
            .collect()
    }

    pub(crate) fn accumulate(cfg: &SummaryCfg, run: &[Step]) -> Accumulator {
        let mut acc = Accumulator::new(cfg, run.len());
        let g = GyroSample::default();
        for (truth, gt, e, c) in run {
            acc.on_step(&StepRecord {
                truth,
                gyro: &g,
                gyro_truth: gt,
                horizon: None,
                sun: None,
                estimate: e,
                command: c.as_ref(),
            });
        }
        acc
    }

    /// The summary of `runs` pooled, computed straight from the definitions
    /// of the module's header, with sorting for the percentile and
    /// nalgebra's inverse for the NEES: the reference the accumulator is
    /// checked against.
    fn reference(cfg: &SummaryCfg, runs: &[Vec<Step>]) -> Summary {
        let (start, end) = (
            cfg.steady_state_start_s,
            cfg.steady_state_end_s.unwrap_or(f64::INFINITY),
        );
        let all = || runs.iter().flatten();
        let window = || {
            all().filter(|s| {
                let t = atitude_model::ns_to_s(s.0.t_ns);
                t >= start && t <= end
            })
        };
        let n = window().count();
        let p997 = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[(0.997 * v.len() as f64).ceil() as usize - 1]
        };
        let stat = |f: &dyn Fn(&Step) -> f64| {
            let v: Vec<f64> = window().map(|s| f(s).abs() / DEG).collect();
            let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
            let max = v.iter().copied().fold(0.0, f64::max);
            (rms, p997(v), max)
        };
        let mut sm = Summary {
            runs: runs.len() as u64,
            steady_state_start_s: start,
            steady_state_end_s: cfg.steady_state_end_s,
            steady_state_samples: n as u64,
            pointing_limit_deg: cfg.pointing_limit_deg,
            rate_limit_deg_s: cfg.rate_limit_deg_s,
            pointing_rms_deg: [0.0; 3],
            pointing_p997_deg: [0.0; 3],
            pointing_max_deg: [0.0; 3],
            rate_rms_deg_s: [0.0; 3],
            rate_p997_deg_s: [0.0; 3],
            rate_max_deg_s: [0.0; 3],
            pointing_ok: [false; 3],
            rate_ok: [false; 3],
            requirements_met: false,
            requirements: Verdict::NotJudged,
            settling_threshold_deg: cfg.settling_threshold_deg,
            settling_s: None,
            saturated_fraction: 0.0,
            max_wheel_momentum_nms: 0.0,
            inputs_rejected: [0; 3],
            safe_mode_commands: 0,
            integrity_alarms: 0,
            first_integrity_alarm_s: None,
            estimation_error_rms_deg: [0.0; 3],
            within_1sigma_fraction: [0.0; 3],
            within_3sigma_fraction: [0.0; 3],
            sqrt_p_angles_deg: [0.0; 3],
            sqrt_p_drifts_deg_h: [0.0; 3],
            drift_error_end_deg_h: [0.0; 3],
            drift_error_rms_1000s_deg_h: None,
            nees_mean: 0.0,
            nees_epochs: 0,
            nis_mean: 0.0,
            nis_mean_dof: 0.0,
        };
        for i in 0..3 {
            (
                sm.pointing_rms_deg[i],
                sm.pointing_p997_deg[i],
                sm.pointing_max_deg[i],
            ) = stat(&|s: &Step| s.0.angles_bo_rad[i]);
            (
                sm.rate_rms_deg_s[i],
                sm.rate_p997_deg_s[i],
                sm.rate_max_deg_s[i],
            ) = stat(&|s: &Step| s.0.omega_bo_b_rps[i]);
            sm.pointing_ok[i] = sm.pointing_p997_deg[i] <= cfg.pointing_limit_deg[i];
            sm.rate_ok[i] = sm.rate_p997_deg_s[i] <= cfg.rate_limit_deg_s[i];
            let err2 = |s: &Step| (s.2.angles_rad[i] - s.0.angles_bo_rad[i]).powi(2);
            sm.estimation_error_rms_deg[i] =
                (window().map(err2).sum::<f64>() / n as f64).sqrt() / DEG;
            let within = |k2: f64| {
                window()
                    .filter(|s| err2(s) <= k2 * s.2.p_row_major[i * 7])
                    .count() as f64
                    / n as f64
            };
            sm.within_1sigma_fraction[i] = within(1.0);
            sm.within_3sigma_fraction[i] = within(9.0);
        }
        let ok = sm.pointing_ok.iter().chain(&sm.rate_ok).all(|b| *b);
        sm.requirements_met = n > 0 && ok;
        sm.requirements = match (n > 0, ok) {
            (false, _) => Verdict::NotJudged,
            (true, true) => Verdict::Met,
            (true, false) => Verdict::NotMet,
        };
        // settling: the worst run's step after its last sample at or above
        // the threshold
        let thr = cfg.settling_threshold_deg * DEG;
        sm.settling_s = runs
            .iter()
            .map(|r| {
                r.iter()
                    .rposition(|s| s.0.angles_bo_rad.iter().any(|a| a.abs() >= thr))
                    .map_or(0.0, |j| atitude_model::ns_to_s(r[j + 1].0.t_ns))
            })
            .reduce(f64::max);
        let ctl: Vec<&TorqueCmd> = window().filter_map(|s| s.3.as_ref()).collect();
        sm.saturated_fraction =
            ctl.iter().filter(|c| c.saturated != 0).count() as f64 / ctl.len() as f64;
        sm.max_wheel_momentum_nms = all()
            .flat_map(|s| s.0.h_wheel_b_nms)
            .map(f64::abs)
            .fold(0.0, f64::max);
        for (i, bit) in [
            status::GYRO_REJECTED,
            status::HORIZON_REJECTED,
            status::SUN_REJECTED,
        ]
        .into_iter()
        .enumerate()
        {
            sm.inputs_rejected[i] = all().filter(|s| s.2.status & bit != 0).count() as u64;
        }
        sm.safe_mode_commands = all()
            .filter(|s| s.3.is_some_and(|c| c.status & cmd_status::SAFE != 0))
            .count() as u64;
        let alarms: Vec<f64> = all()
            .filter(|s| s.2.status & status::INTEGRITY_ALARM != 0)
            .map(|s| atitude_model::ns_to_s(s.0.t_ns))
            .collect();
        sm.integrity_alarms = alarms.len() as u64;
        sm.first_integrity_alarm_s = alarms.iter().copied().reduce(f64::min);
        // the end of each run: the worst per component
        for r in runs {
            let last = r.last().expect("a step");
            for i in 0..3 {
                let d = ((last.2.drift_b_rps[i] - last.1.drift_b_rps[i]) / DEG_PER_H).abs();
                sm.drift_error_end_deg_h[i] = sm.drift_error_end_deg_h[i].max(d);
                let a = last.2.p_row_major[i * 7].sqrt() / DEG;
                sm.sqrt_p_angles_deg[i] = sm.sqrt_p_angles_deg[i].max(a);
                let b = last.2.p_row_major[(3 + i) * 7].sqrt() / DEG_PER_H;
                sm.sqrt_p_drifts_deg_h[i] = sm.sqrt_p_drifts_deg_h[i].max(b);
            }
        }
        let at_1000: Vec<&Step> = all().filter(|s| s.0.t_ns == 1000 * NS_PER_S).collect();
        sm.drift_error_rms_1000s_deg_h = (!at_1000.is_empty()).then(|| {
            std::array::from_fn(|i| {
                (at_1000
                    .iter()
                    .map(|s| ((s.2.drift_b_rps[i] - s.1.drift_b_rps[i]) / DEG_PER_H).powi(2))
                    .sum::<f64>()
                    / at_1000.len() as f64)
                    .sqrt()
            })
        });
        let (mut nees, mut nis, mut dof, mut epochs) = (0.0, 0.0, 0u64, 0u64);
        for s in window().filter(|s| s.2.n_obs > 0) {
            let p = nalgebra::Matrix6::from_row_slice(&s.2.p_row_major);
            if p.cholesky().is_none() {
                continue;
            }
            let x = nalgebra::Vector6::from_fn(|i, _| {
                if i < 3 {
                    s.2.angles_rad[i] - s.0.angles_bo_rad[i]
                } else {
                    s.2.drift_b_rps[i - 3] - s.1.drift_b_rps[i - 3]
                }
            });
            nees += (x.transpose() * p.try_inverse().expect("SPD") * x)[0];
            nis += s.2.nis;
            dof += u64::from(s.2.n_obs);
            epochs += 1;
        }
        sm.nees_epochs = epochs;
        sm.nees_mean = nees / epochs as f64;
        sm.nis_mean = nis / epochs as f64;
        sm.nis_mean_dof = dof as f64 / epochs as f64;
        sm
    }

    /// Every figure `a` and `b` give agrees to 1e-9 relative (the NEES is
    /// summed by another factorisation), every count and flag exactly.
    pub(crate) fn agree(a: &Summary, b: &Summary) {
        let ja = serde_json::to_value(a).expect("json");
        let jb = serde_json::to_value(b).expect("json");
        fn walk(path: &str, x: &serde_json::Value, y: &serde_json::Value) {
            use serde_json::Value;
            match (x, y) {
                (Value::Number(p), Value::Number(q)) => {
                    let (p, q) = (p.as_f64().expect("f64"), q.as_f64().expect("f64"));
                    assert!(
                        (p - q).abs() <= 1e-9 * p.abs().max(q.abs()),
                        "{path}: {p} vs {q}"
                    );
                }
                (Value::Array(p), Value::Array(q)) => {
                    assert_eq!(p.len(), q.len(), "{path}");
                    for (i, (p, q)) in p.iter().zip(q).enumerate() {
                        walk(&format!("{path}[{i}]"), p, q);
                    }
                }
                (Value::Object(p), Value::Object(q)) => {
                    assert_eq!(p.len(), q.len(), "{path}");
                    for (k, v) in p {
                        walk(&format!("{path}.{k}"), v, &q[k]);
                    }
                }
                (p, q) => assert_eq!(p, q, "{path}"),
            }
        }
        walk("summary", &ja, &jb);
    }

    /// Every figure of the summary of a run, and of two runs pooled
    /// (`merge`), against the same figures computed straight from their
    /// definitions. The window is 500 s to 1100 s of 1200 s; the limits
    /// pass roll and the rates and fail pitch and yaw's pointing, so both
    /// verdicts of each axis are exercised.
    #[test]
    fn every_figure_of_a_run_and_of_a_pool_is_its_definition() {
        let cfg = SummaryCfg {
            steady_state_start_s: 500.0,
            steady_state_end_s: Some(1100.0),
            pointing_limit_deg: [0.05, 0.05, 0.01],
            rate_limit_deg_s: [3e-3, 3e-3, 5e-3],
            settling_threshold_deg: 0.1,
        };
        let (a, b) = (synthetic(1), synthetic(2));
        let one = accumulate(&cfg, &a).summary();
        let want = reference(&cfg, std::slice::from_ref(&a));
        agree(&one, &want);
        // the synthetic run exercises what it should
        assert_eq!(one.pointing_ok, [true, false, false], "{one:?}");
        assert_eq!(one.rate_ok, [true; 3], "{one:?}");
        assert_eq!(one.requirements, Verdict::NotMet);
        assert_eq!(one.nees_epochs, 600, "one update in 10 steps, 1 refused");
        assert!(one.settling_s.is_some_and(|t| t > 200.0), "{one:?}");
        assert!(one.inputs_rejected.iter().all(|n| *n > 100), "{one:?}");
        assert_eq!(one.integrity_alarms, 2);
        assert!(one.saturated_fraction > 0.1 && one.safe_mode_commands == 5);
        let mut pool = accumulate(&cfg, &a);
        pool.merge(&accumulate(&cfg, &b));
        let pooled = pool.summary();
        agree(&pooled, &reference(&cfg, &[a.clone(), b]));
        assert_eq!(pooled.runs, 2);
        assert_eq!(pooled.integrity_alarms, 5);
        assert!(
            one.within_3sigma_fraction.iter().all(|f| *f < 0.99),
            "{one:?}"
        );
        // and without an end to the window, judged to the end of the run
        let open = SummaryCfg {
            steady_state_end_s: None,
            pointing_limit_deg: [1.0; 3],
            ..cfg
        };
        let s = accumulate(&open, &a).summary();
        agree(&s, &reference(&open, std::slice::from_ref(&a)));
        assert_eq!(s.requirements, Verdict::Met);
        assert!(s.requirements_met);
        let text = s.to_string();
        assert_eq!(text.matches(": pass").count(), 2, "{text}");
        assert!(!text.contains("FAIL"), "{text}");
        assert!(one.to_string().contains("FAIL"), "{one}");
    }

    /// A synthetic run of 10 Hz truth samples whose |angles| are `angle_deg(t)`.
    fn feed(acc: &mut Accumulator, steps: u64, angle_deg: impl Fn(f64) -> [f64; 3]) {
        for k in 0..=steps {
            let t_ns = k * 100_000_000;
            let t = atitude_model::ns_to_s(t_ns);
            let truth = Truth {
                k,
                t_ns,
                angles_bo_rad: angle_deg(t).map(|a| a * DEG),
                ..Truth::default()
            };
            let (g, gt) = (GyroSample::default(), GyroTruth::default());
            let e = Estimate {
                k,
                t_ns,
                angles_rad: truth.angles_bo_rad,
                ..Estimate::default()
            };
            acc.on_step(&StepRecord {
                truth: &truth,
                gyro: &g,
                gyro_truth: &gt,
                horizon: None,
                sun: None,
                estimate: &e,
                command: None,
            });
        }
    }

    /// Settling: the first time after which every |angle| stays below the
    /// threshold (0.1°) to the end: the step after the last one at or above
    /// it; never, if the run ends above it; the worst run of a pool.
    #[test]
    fn settling_is_the_step_after_the_last_one_above_the_threshold() {
        let cfg = SummaryCfg {
            steady_state_start_s: 0.0,
            ..SummaryCfg::default()
        };
        // 1° decaying to 0.1° at 23.0259 s (1 · e^(−t/10)); the sample at
        // 23.0 s is the last at or above it
        let decay = |t: f64| [(-t / 10.0f64).exp(), 0.0, 0.0];
        let mut a = Accumulator::new(&cfg, 0);
        feed(&mut a, 1000, decay);
        let s = a.clone().summary().settling_s.expect("settles");
        assert!((s - 23.1).abs() < 1e-9, "{s}");
        // yaw back above the threshold at 50 s for one sample: 50.1 s
        let mut b = Accumulator::new(&cfg, 0);
        feed(&mut b, 1000, |t| {
            let mut a = decay(t);
            a[2] = if (t - 50.0).abs() < 1e-9 { -0.1 } else { 0.0 };
            a
        });
        let s = b.clone().summary().settling_s.expect("settles");
        assert!((s - 50.1).abs() < 1e-9, "{s}");
        // pooled: the worst run
        let mut pool = a.clone();
        pool.merge(&b);
        assert!((pool.summary().settling_s.expect("settles") - 50.1).abs() < 1e-9);
        // never below it: not settled
        let mut c = Accumulator::new(&cfg, 0);
        feed(&mut c, 1000, |_| [0.0, 0.2, 0.0]);
        assert_eq!(c.summary().settling_s, None);
        // below it from the start: 0
        let mut d = Accumulator::new(&cfg, 0);
        feed(&mut d, 100, |_| [0.0, 0.05, 0.0]);
        assert_eq!(d.summary().settling_s, Some(0.0));
    }
}
