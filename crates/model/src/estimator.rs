//! The estimator component: the Kalman filter with its timing. At each base
//! step `k` it propagates from `t_{k−1}` with the previous gyro sample, then
//! updates with the observations valid at `t_k`, then reports the estimate
//! and the calibrated rate `ω̃_k = w̄_k − b̂_k`. The first horizon sample
//! initialises the angles (yaw from the Sun sensor if valid, else 0), with
//! `b̂₀ = 0` and `P₀ = diag(σ_a0²·I₃, σ_b0²·I₃)`.

use nalgebra::Vector3;

use crate::integrity::{Alarm, NisWindow, StepAlarm, StepGlr};
use crate::kf::Kf;
use crate::params::Params;
use crate::types::{Estimate, GyroSample, HorizonSample, SunSample, status};
use crate::{DEG, DEG_PER_H, ns_to_s};

/// Inputs the estimator refused, by cause.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rejections {
    /// Gyro samples non-finite or above [`MAX_RATE_RPS`].
    pub gyro_invalid: u64,
    /// Horizon samples non-finite or above [`MAX_ANGLE_RAD`].
    pub horizon_invalid: u64,
    /// Sun samples likewise.
    pub sun_invalid: u64,
    /// Horizon angles outside the NIS gate.
    pub horizon_gated: u64,
    /// Sun yaw observations outside the NIS gate.
    pub sun_gated: u64,
    /// Times an angle was re-acquired: after [`REACQUIRE_AFTER`] gated
    /// observations in a row its variance is inflated to take the
    /// measurement again (otherwise a filter that has drifted off would
    /// reject every measurement from then on).
    pub reacquired: u64,
    /// Base steps without a gyro sample, coasted over (realtime gaps).
    pub gyro_missing_steps: u64,
    /// Gaps too long to coast over, after which the filter started again.
    pub restarted: u64,
    /// Times the integrity monitor tripped (and the covariance was inflated).
    pub integrity_alarms: u64,
}

impl Rejections {
    pub fn total(&self) -> u64 {
        self.gyro_invalid
            + self.horizon_invalid
            + self.sun_invalid
            + self.horizon_gated
            + self.sun_gated
    }
}

/// Gated observations in a row after which an angle is re-acquired.
pub const REACQUIRE_AFTER: u32 = 5;

/// The longest gap in the gyro samples the filter coasts over, base steps;
/// after a longer one it starts again from the next horizon sample.
pub const MAX_COAST_STEPS: u64 = 3000;

/// A gyro rate above this (rad/s) is not a measurement.
pub const MAX_RATE_RPS: f64 = 1.0;
/// A small-angle observation above this (rad) is not one.
pub const MAX_ANGLE_RAD: f64 = std::f64::consts::FRAC_PI_2;

/// The step test runs only while every angle's √P is at most this (rad):
/// on a filter that has settled from its prior (0.05°; the filter is at
/// 0.015° 100 s after it starts). During the first seconds its innovations
/// are not those of the converged filter the test's null assumes.
pub const STEP_TEST_SIGMA_RAD: f64 = 0.05 * DEG;
/// … and every estimated angle is at most this (rad): beyond it the
/// small-angle kinematics are off by more than the horizon's noise over a
/// window (0.5°).
pub const STEP_TEST_ANGLE_RAD: f64 = 0.5 * DEG;

/// What tripped the integrity monitor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IntegrityAlarm {
    /// The windowed NIS or mean test: the covariance was inflated.
    Window(Alarm),
    /// The step test: the state was corrected by the step it found.
    Step(StepAlarm),
}

/// The estimator.
#[derive(Debug, Clone)]
pub struct EstimatorModel {
    kf: Kf,
    p0_diag: [f64; 6],
    initialised: bool,
    trapezoidal: bool,
    last_gyro: Option<[f64; 3]>,
    /// Step of the last gyro sample.
    last_k: Option<u64>,
    nis_gate: f64,
    stale_after_ns: u64,
    last_horizon_ns: u64,
    last_sun_ns: u64,
    /// When the horizon and the Sun sensor last sent anything (valid or
    /// not), and whether they came back after a silence longer than
    /// `stale_after_ns` and have not been used since.
    heard_ns: [Option<u64>; 2],
    back: [bool; 2],
    gated_in_row: [u32; 3],
    integrity: NisWindow,
    step_test: StepGlr,
    /// The largest drift step the step test corrects the state by, rad/s.
    step_max_rps: f64,
    /// The integrity monitor's last alarm, and the step it came at.
    pub last_alarm: Option<(u64, IntegrityAlarm)>,
    /// What was refused so far.
    pub rejected: Rejections,
}

/// The filter's numbers as the scenario resolves them (the estimator's own
/// keys, else the sensors' true values), in SI units: what a filter in
/// another language reads (`atitude-ffi`) to run the same filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    /// Orbit rate w0, rad/s.
    pub w0_rps: f64,
    /// Propagation step δt (the base step), s.
    pub dt_s: f64,
    /// Gyro white-noise density σv, rad/√s.
    pub arw_rad_sqrt_s: f64,
    /// Drift random-walk density σu, rad/s^1.5.
    pub drift_rw_rad_s15: f64,
    /// Scale of the process noise Qd.
    pub q_scale: f64,
    /// Observation variances: roll, pitch (horizon), yaw (Sun), rad².
    pub r_rad2: [f64; 3],
    /// Initial covariance diagonal: angles rad², drifts (rad/s)².
    pub p0_diag: [f64; 6],
}

impl FilterSettings {
    pub fn of(p: &Params) -> Self {
        let e = &p.estimator;
        let sh = e.horizon_noise_deg.unwrap_or(p.horizon.noise_deg) * DEG;
        let ss = e.sun_noise_deg.unwrap_or(p.sun.noise_deg) * DEG;
        let sa = e.angle_sigma0_deg * DEG;
        let sb = e
            .drift_sigma0_deg_h
            .unwrap_or(p.gyro.initial_drift_sigma_deg_h)
            * DEG_PER_H;
        Self {
            w0_rps: p.orbit.w0_rps(),
            dt_s: ns_to_s(p.base_step_ns()),
            arw_rad_sqrt_s: e.arw_rad_sqrt_s.unwrap_or(p.gyro.arw_rad_sqrt_s),
            drift_rw_rad_s15: e.drift_rw_rad_s15.unwrap_or(p.gyro.drift_rw_rad_s15),
            q_scale: e.q_scale,
            r_rad2: [sh * sh, sh * sh, ss * ss],
            p0_diag: [sa * sa, sa * sa, sa * sa, sb * sb, sb * sb, sb * sb],
        }
    }
}

impl EstimatorModel {
    pub fn new(p: &Params) -> Self {
        let e = &p.estimator;
        let f = FilterSettings::of(p);
        let dt = f.dt_s;
        Self {
            kf: Kf::new(
                f.w0_rps,
                dt,
                f.arw_rad_sqrt_s,
                f.drift_rw_rad_s15,
                f.q_scale,
                f.r_rad2,
            ),
            p0_diag: f.p0_diag,
            initialised: false,
            trapezoidal: e.trapezoidal,
            last_gyro: None,
            last_k: None,
            nis_gate: e.nis_gate,
            stale_after_ns: crate::s_to_ns(e.stale_after_s),
            last_horizon_ns: 0,
            last_sun_ns: 0,
            heard_ns: [None; 2],
            back: [false; 2],
            gated_in_row: [0; 3],
            integrity: NisWindow::new(e.integrity_window as usize, e.integrity_alpha),
            step_test: StepGlr::new(
                crate::discrete::Discrete::new(p.orbit.w0_rps(), dt).phi6(),
                e.integrity_step_spacing,
                e.integrity_step_window as usize,
                e.integrity_step_z,
            ),
            step_max_rps: e.integrity_step_max_deg_h * DEG_PER_H,
            last_alarm: None,
            rejected: Rejections::default(),
        }
    }

    /// The filter (read-only).
    pub fn kf(&self) -> &Kf {
        &self.kf
    }

    /// One base step: `gyro` is the sample at `t_k`; `horizon`/`sun` are the
    /// observations taken at `t_k`, if any.
    pub fn step(
        &mut self,
        gyro: &GyroSample,
        horizon: Option<&HorizonSample>,
        sun: Option<&SunSample>,
    ) -> Estimate {
        let mut st = 0;
        // a gyro sample that is not a measurement: keep the last good one
        let gyro_ok = gyro
            .rate_b_rps
            .iter()
            .all(|w| w.is_finite() && w.abs() <= MAX_RATE_RPS);
        let rate = if gyro_ok {
            gyro.rate_b_rps
        } else {
            self.rejected.gyro_invalid += 1;
            st |= status::GYRO_REJECTED;
            self.last_gyro.unwrap_or([0.0; 3])
        };
        // base steps whose gyro sample never came (realtime, the gyro was
        // down): coast on the last good rate, or start again after too long
        let missed = match self.last_k {
            Some(k0) if gyro.k > k0 => gyro.k - k0 - 1,
            _ => 0,
        };
        self.last_k = Some(gyro.k);
        if missed > MAX_COAST_STEPS && self.initialised {
            self.initialised = false;
            self.rejected.restarted += 1;
        }
        if let (true, Some(prev)) = (self.initialised, self.last_gyro) {
            if missed > 0 {
                st |= status::GYRO_MISSING;
                self.rejected.gyro_missing_steps += missed;
                for _ in 0..missed {
                    self.kf.propagate(&Vector3::from(prev));
                    self.step_test.propagate();
                }
            }
            let mut w = Vector3::from(prev);
            if self.trapezoidal {
                w = (w + Vector3::from(rate)) * 0.5;
            }
            self.kf.propagate(&w);
            self.step_test.propagate();
        }
        for (i, heard) in [horizon.is_some(), sun.is_some()].into_iter().enumerate() {
            if heard {
                if let Some(t0) = self.heard_ns[i] {
                    self.back[i] |= gyro.t_ns.saturating_sub(t0) > self.stale_after_ns;
                }
                self.heard_ns[i] = Some(gyro.t_ns);
            }
        }
        let angle_ok = |a: f64| a.is_finite() && a.abs() <= MAX_ANGLE_RAD;
        let mut h = horizon.filter(|h| h.valid);
        if h.is_some_and(|h| !(angle_ok(h.roll_rad) && angle_ok(h.pitch_rad))) {
            self.rejected.horizon_invalid += 1;
            st |= status::HORIZON_REJECTED;
            h = None;
        }
        let mut s = sun.filter(|s| s.valid);
        if s.is_some_and(|s| !angle_ok(s.yaw_rad)) {
            self.rejected.sun_invalid += 1;
            st |= status::SUN_REJECTED;
            s = None;
        }
        let mut upd = crate::kf::Update::default();
        if !self.initialised {
            if let Some(h) = h {
                let yaw = s.map_or(0.0, |s| s.yaw_rad);
                self.kf
                    .init([h.roll_rad, h.pitch_rad, yaw], [0.0; 3], self.p0_diag);
                self.initialised = true;
                self.step_test.clear();
                self.back = [false; 2];
                self.last_horizon_ns = gyro.t_ns;
                self.last_sun_ns = gyro.t_ns;
                st |= status::HORIZON_USED;
                if s.is_some() {
                    st |= status::SUN_USED;
                }
            }
        } else if h.is_some() || s.is_some() {
            let y = [
                h.map_or(0.0, |h| h.roll_rad),
                h.map_or(0.0, |h| h.pitch_rad),
                s.map_or(0.0, |s| s.yaw_rad),
            ];
            let mut use_ = [h.is_some(), h.is_some(), s.is_some()];
            // outlier gate, per observed angle, on ν²/S (χ²₁)
            if self.nis_gate > 0.0 {
                for i in 0..3 {
                    if !use_[i] {
                        continue;
                    }
                    if self.kf.innovation_test(i, y[i]) <= self.nis_gate {
                        self.gated_in_row[i] = 0;
                    } else if self.gated_in_row[i] + 1 >= REACQUIRE_AFTER {
                        self.kf.inflate(i, y[i]);
                        self.gated_in_row[i] = 0;
                        self.rejected.reacquired += 1;
                    } else {
                        self.gated_in_row[i] += 1;
                        use_[i] = false;
                        if i < 2 {
                            self.rejected.horizon_gated += 1;
                            st |= status::HORIZON_REJECTED;
                        } else {
                            self.rejected.sun_gated += 1;
                            st |= status::SUN_REJECTED;
                        }
                    }
                }
            }
            upd = self.kf.update(y, use_);
            // the step test runs on a settled filter, at small angles
            let armed = (0..3).all(|i| {
                self.kf.p[(i, i)] <= STEP_TEST_SIGMA_RAD * STEP_TEST_SIGMA_RAD
                    && self.kf.x[i].abs() <= STEP_TEST_ANGLE_RAD
            });
            let step = self.step_test.update(armed, gyro.t_ns, &upd);
            if let Some(mut a) = step {
                let m = a.error_per_step;
                a.corrected = a.step_rps.abs() <= self.step_max_rps;
                if a.corrected {
                    // the step's effect on the state, and the uncertainty
                    // of its estimate (docs/components/estimator.md)
                    self.kf.x += m * a.step_rps;
                    self.kf.p += m * m.transpose() * a.step_var_rps2;
                } else {
                    // too large for a drift step (a failed gyro, not a
                    // drift): not a correction to trust, but an error the
                    // filter must allow for
                    let e = m * a.step_rps;
                    let mut drift = [0.0; 3];
                    drift[a.axis] = a.step_rps * a.step_rps;
                    self.kf
                        .inflate_by([e[0] * e[0], e[1] * e[1], e[2] * e[2]], drift);
                }
                self.integrity.clear();
                self.rejected.integrity_alarms += 1;
                self.last_alarm = Some((gyro.k, IntegrityAlarm::Step(a)));
                st |= status::INTEGRITY_ALARM;
            } else if let Some(a) = self.integrity.push(
                gyro.t_ns,
                upd.nis,
                upd.n_obs,
                upd.innovation_rad,
                upd.innovation_var_rad2,
            ) {
                self.kf
                    .inflate_by(a.angle_var_added_rad2, a.drift_var_added_rps2);
                self.rejected.integrity_alarms += 1;
                self.last_alarm = Some((gyro.k, IntegrityAlarm::Window(a)));
                self.step_test.clear();
                st |= status::INTEGRITY_ALARM;
            }
            if use_[0] || use_[1] {
                st |= status::HORIZON_USED;
                self.last_horizon_ns = gyro.t_ns;
            }
            if use_[2] {
                st |= status::SUN_USED;
                self.last_sun_ns = gyro.t_ns;
            }
            for (i, used) in [use_[0] || use_[1], use_[2]].into_iter().enumerate() {
                if used && std::mem::take(&mut self.back[i]) {
                    st |= status::REACQUIRED;
                }
            }
        }
        if self.initialised {
            if gyro.t_ns.saturating_sub(self.last_horizon_ns) > self.stale_after_ns {
                st |= status::HORIZON_STALE;
            }
            if gyro.t_ns.saturating_sub(self.last_sun_ns) > self.stale_after_ns {
                st |= status::SUN_STALE;
            }
        }
        self.last_gyro = Some(rate);
        if self.initialised {
            st |= status::INITIALISED;
        }
        let x = &self.kf.x;
        let mut p = [0.0; 36];
        for r in 0..6 {
            for c in 0..6 {
                p[r * 6 + c] = self.kf.p[(r, c)];
            }
        }
        let drift = [x[3], x[4], x[5]];
        Estimate {
            k: gyro.k,
            t_ns: gyro.t_ns,
            angles_rad: [x[0], x[1], x[2]],
            drift_b_rps: drift,
            p_row_major: p,
            rate_cal_b_rps: [rate[0] - drift[0], rate[1] - drift[1], rate[2] - drift[2]],
            innovation_rad: upd.innovation_rad,
            nis: upd.nis,
            n_obs: upd.n_obs,
            status: st,
        }
    }
}

#[cfg(test)]
mod tests {
    //! T3 of method.md §10.2: √P after the update, baseline, against §7.
    use super::*;
    use crate::rng::stream;
    use crate::sensors::{GyroModel, HorizonModel, SunModel};
    use crate::types::Truth;

    const TABLE: [(f64, [f64; 6]); 4] = [
        (100.0, [0.01468, 0.01467, 0.02370, 0.781, 0.780, 0.928]),
        (500.0, [0.00896, 0.00890, 0.01740, 0.115, 0.111, 0.216]),
        (1000.0, [0.00651, 0.00635, 0.01220, 0.0458, 0.0402, 0.0761]),
        (6000.0, [0.00351, 0.00349, 0.00466, 0.0137, 0.0095, 0.0112]),
    ];

    #[test]
    fn covariance_matches_the_deterministic_table_within_one_percent() {
        // the covariance alone: the data here (an inertially fixed truth
        // that the filter's kinematics do not expect) would trip the
        // data-dependent outlier gate and the integrity monitor, which T3
        // is not about
        let mut p = Params::default();
        p.estimator.nis_gate = 0.0;
        p.estimator.integrity_window = 0;
        p.estimator.integrity_step_window = 0;
        let mut est = EstimatorModel::new(&p);
        let mut gyro = GyroModel::new(&p, stream(1, "gyro"));
        let mut hor = HorizonModel::new(&p, stream(1, "horizon"));
        let mut sun = SunModel::new(&p, stream(1, "sun"));
        let step = p.base_step_ns();
        let mut next = 0;
        for k in 0..=60_000u64 {
            let truth = Truth {
                k,
                t_ns: k * step,
                ..Truth::default()
            };
            let (g, _) = gyro.sample(&truth);
            let h = hor.sample(&truth);
            let s = sun.sample(&truth);
            let e = est.step(&g, h.as_ref(), s.as_ref());
            if next < TABLE.len() && truth.t_ns == (TABLE[next].0 as u64) * 1_000_000_000 {
                let want = TABLE[next].1;
                for i in 0..6 {
                    let sd = e.p_row_major[i * 7].sqrt() / if i < 3 { DEG } else { DEG_PER_H };
                    let rel = (sd / want[i] - 1.0).abs();
                    assert!(
                        rel < 0.01,
                        "t {} state {i}: √P {sd} vs {} ({:.2} %)",
                        TABLE[next].0,
                        want[i],
                        rel * 100.0
                    );
                }
                next += 1;
            }
        }
        assert_eq!(next, TABLE.len());
    }

    #[test]
    fn a_gap_in_the_gyro_samples_is_coasted_over_on_the_last_rate() {
        let p = Params::default();
        let step = p.base_step_ns();
        let h = HorizonSample {
            valid: true,
            ..Default::default()
        };
        let g = |k: u64| GyroSample {
            k,
            t_ns: k * step,
            rate_b_rps: [1e-4, -1e-3, 2e-4],
        };
        // the same rates with and without the samples of steps 3..=9
        let (mut a, mut b) = (EstimatorModel::new(&p), EstimatorModel::new(&p));
        for k in 0..=10 {
            let ea = a.step(&g(k), (k == 0).then_some(&h), None);
            if !(3..=9).contains(&k) {
                let eb = b.step(&g(k), (k == 0).then_some(&h), None);
                assert_eq!(eb.status & status::GYRO_MISSING != 0, k == 10, "step {k}");
                if k == 10 {
                    assert_eq!(ea.angles_rad, eb.angles_rad);
                    assert_eq!(ea.p_row_major, eb.p_row_major);
                }
            }
        }
        assert_eq!(b.rejected.gyro_missing_steps, 7);
        assert_eq!(a.rejected.gyro_missing_steps, 0);
        // a gap longer than MAX_COAST_STEPS: start again from the horizon
        let e = b.step(&g(20 + MAX_COAST_STEPS), None, None);
        assert_eq!(e.status & status::INITIALISED, 0);
        assert_eq!(b.rejected.restarted, 1);
        let e = b.step(&g(21 + MAX_COAST_STEPS), Some(&h), None);
        assert_ne!(e.status & status::INITIALISED, 0);
    }

    #[test]
    fn unobserved_yaw_is_left_alone_and_nis_counts_two_dof() {
        let p = Params::default();
        let mut est = EstimatorModel::new(&p);
        let g = GyroSample::default();
        let h = HorizonSample {
            valid: true,
            ..Default::default()
        };
        let s = SunSample {
            valid: false,
            ..Default::default()
        };
        est.step(&g, Some(&h), Some(&s));
        let e = est.step(&g, Some(&h), Some(&s));
        assert_eq!(e.n_obs, 2);
        assert_eq!(e.innovation_rad[2], 0.0);
        assert_eq!(e.status & status::SUN_USED, 0);
    }

    /// REACQUIRED comes with the first observation used after its sensor
    /// sent nothing for longer than `stale_after_s` (3 s), once: not after
    /// a silence of 2 s, and not after invalid samples (an eclipse), which
    /// are messages.
    #[test]
    fn reacquired_marks_a_sensor_back_after_silence_not_an_eclipse() {
        let p = Params::default();
        let step = p.base_step_ns(); // 0.1 s
        let g = |k: u64| GyroSample {
            k,
            t_ns: k * step,
            rate_b_rps: [0.0, p.orbit.w0_rps(), 0.0],
        };
        let h = HorizonSample {
            valid: true,
            ..Default::default()
        };
        let sun = |valid: bool| SunSample {
            valid,
            ..Default::default()
        };
        // the Sun every second; silent over 20–60 (4 s) and 80–100 (2 s),
        // invalid over 120–180 (6 s); REACQUIRED at 60 only
        let mut est = EstimatorModel::new(&p);
        let mut marked = Vec::new();
        for k in 0..200u64 {
            let second = k.is_multiple_of(10);
            let silent = (21..60).contains(&k) || (81..100).contains(&k);
            let s = sun(!(120..=180).contains(&k));
            let e = est.step(
                &g(k),
                second.then_some(&h),
                (second && !silent).then_some(&s),
            );
            if e.status & status::REACQUIRED != 0 {
                marked.push(k);
            }
        }
        assert_eq!(marked, vec![60]);
        // the horizon likewise, with the Sun there
        let mut est = EstimatorModel::new(&p);
        let s = sun(true);
        let marked: Vec<u64> = (0..100u64)
            .filter(|&k| {
                let second = k.is_multiple_of(10);
                let h_here = second && !(11..50).contains(&k);
                let e = est.step(&g(k), h_here.then_some(&h), second.then_some(&s));
                e.status & status::REACQUIRED != 0
            })
            .collect();
        assert_eq!(marked, vec![50]);
    }

    /// The step test's signature is the filter's own error: without noise,
    /// a 5 °/h step of the x drift from the candidate onset at 600 s gives
    /// innovations that are exactly `H m b`, so that candidate's estimate
    /// is `b` to rounding, it is the best of all, and the test trips when
    /// `b √C` passes its bound (5.5), 80–100 s after the step (the bound of
    /// docs/components/estimator.md). The correction then leaves the filter
    /// at the truth: angles within 1e-9 rad, the x drift at `b`.
    #[test]
    fn the_step_test_finds_a_noise_free_step_exactly() {
        let p = Params::default();
        let step = p.base_step_ns();
        let b = 5.0 * DEG_PER_H;
        let mut est = EstimatorModel::new(&p);
        let h = HorizonSample {
            valid: true,
            ..Default::default()
        };
        let s = SunSample {
            valid: true,
            ..Default::default()
        };
        let mut found = None;
        for k in 0..10_000u64 {
            // the sample of step k drives the propagation from k to k + 1
            let drift = if k >= 6000 { b } else { 0.0 };
            let g = GyroSample {
                k,
                t_ns: k * step,
                rate_b_rps: [drift, p.orbit.w0_rps(), 0.0],
            };
            let second = k.is_multiple_of(10);
            let e = est.step(&g, second.then_some(&h), second.then_some(&s));
            if e.status & status::INTEGRITY_ALARM != 0 {
                found = Some((k, est.last_alarm, e));
                break;
            }
        }
        let (k, alarm, e) = found.expect("an alarm");
        let Some((_, IntegrityAlarm::Step(a))) = alarm else {
            panic!("not the step test: {alarm:?}");
        };
        println!("{a:?} at step {k}");
        assert_eq!(a.onset_ns, 600_000_000_000);
        assert_eq!(a.axis, 0);
        assert!(
            (a.step_rps / b - 1.0).abs() < 1e-6,
            "{} deg/h",
            a.step_rps / DEG_PER_H
        );
        assert!(
            (8_00..=1_000).contains(&(k - 6000)),
            "after {} s",
            (k - 6000) / 10
        );
        assert!(a.z > a.bound && a.bound == 5.5);
        for i in 0..3 {
            assert!(
                e.angles_rad[i].abs() < 1e-9,
                "angle {i}: {}",
                e.angles_rad[i]
            );
        }
        assert!((e.drift_b_rps[0] / b - 1.0).abs() < 1e-6);
    }
}
