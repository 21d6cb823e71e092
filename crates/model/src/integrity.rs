//! Filter integrity monitoring: a windowed NIS test and a test of the
//! innovations' mean, and what the filter does when one trips
//! (docs/components/estimator.md, "Integrity monitor").
//!
//! A consistent filter's normalised innovations squared, summed over the
//! last `W` updates, follow χ²(D), D the sum of their degrees of freedom
//! (3 with horizon and Sun, 2 in eclipse). A model error the filter does not
//! know of (a gyro bias step, a sensor bias) makes the innovations too
//! large for their covariance, and the sum leaves its χ² bound. The test
//! trips when the sum exceeds the `1 − α` quantile of χ²(D) (Wilson–Hilferty,
//! relative error below 1e-3 at D ≥ 10).
//!
//! When it trips, the filter is told how wrong it is, from the same
//! window:
//! - per observed angle `i`, the mean excess `eᵢ² = mean(νᵢ² − Sᵢ)` over the
//!   window (`E[ν²] = S + e²` for an error `e` the filter does not carry)
//!   is added to `Pᵢᵢ`, so that its √P covers the error it has now;
//! - the variance of drift `i` gets `(eᵢ / T)²` added, T the window's
//!   length in seconds: the rate that would have built angle `i`'s error
//!   within the window (roll ← x, pitch ← y, yaw ← z), an upper bound on
//!   the unmodelled drift, since the error has grown for at least T.
//!
//! Beside it, over the same window, a test of the innovations' mean, per
//! observed angle: `|Σ νᵢ/√Sᵢ| / √n`, standard normal for a consistent
//! filter, against `Φ⁻¹(1 − α/6)` (two-sided, three angles). An error that
//! grows with one sign (the roll a gyro bias step builds) shows in the mean
//! long before it shows in the squares: the NIS test sums `(e + noise)²`,
//! this one `e + noise`.
//!
//! The angle's variance then gets the larger of `mean(νᵢ² − Sᵢ)` and
//! `mean(νᵢ)²` (the error's square, from its spread or from its mean).
//!
//! The window is then emptied: the next test comes `W` updates later.

use std::collections::VecDeque;

use nalgebra::{Matrix6, SMatrix, Vector3, Vector6};

use crate::kf::Update;

/// What the test saw when it tripped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alarm {
    /// Updates in the window, and their summed dof.
    pub updates: u32,
    pub dof: u32,
    /// Σ NIS over the window, and its bound.
    pub nis_sum: f64,
    pub bound: f64,
    /// The mean test per angle, `|Σ νᵢ/√Sᵢ| / √n` (0 if not observed), and
    /// its bound. One of the two tests exceeded its bound.
    pub mean_z: [f64; 3],
    pub mean_bound: f64,
    /// Window length, s.
    pub window_s: f64,
    /// Variance added to each angle, rad², and to each drift, (rad/s)².
    pub angle_var_added_rad2: [f64; 3],
    pub drift_var_added_rps2: [f64; 3],
}

/// One update in the window.
#[derive(Debug, Clone, Copy)]
struct Entry {
    t_ns: u64,
    nis: f64,
    dof: u32,
    /// νᵢ² − Sᵢ, νᵢ and νᵢ/√Sᵢ per observed axis, with whether it was
    /// observed.
    excess_rad2: [f64; 3],
    innovation_rad: [f64; 3],
    normalised: [f64; 3],
    observed: [bool; 3],
}

/// The windowed NIS and mean tests.
#[derive(Debug, Clone)]
pub struct NisWindow {
    len: usize,
    z: f64,
    /// The mean test's bound, `Φ⁻¹(1 − α/6)`.
    z_mean: f64,
    entries: VecDeque<Entry>,
}

/// The standard normal quantile `Φ⁻¹(1 − α)` for small α (Acklam's
/// rational approximation of the tail, relative error below 1.2e-9).
pub fn normal_upper_quantile(alpha: f64) -> f64 {
    let p = alpha.clamp(1e-300, 0.5);
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    if p < 0.02425 {
        let q = (-2.0 * p.ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else {
        // central region: Acklam's central form
        const A: [f64; 6] = [
            -3.969_683_028_665_376e1,
            2.209_460_984_245_205e2,
            -2.759_285_104_469_687e2,
            1.383_577_518_672_69e2,
            -3.066_479_806_614_716e1,
            2.506_628_277_459_239,
        ];
        const B: [f64; 5] = [
            -5.447_609_879_822_406e1,
            1.615_858_368_580_409e2,
            -1.556_989_798_598_866e2,
            6.680_131_188_771_972e1,
            -1.328_068_155_288_572e1,
        ];
        let q = 0.5 - p;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// The `1 − α` quantile of χ²(k) (Wilson–Hilferty), from `z = Φ⁻¹(1 − α)`.
pub fn chi2_upper(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3).max(0.0)
}

impl NisWindow {
    /// A test over `len` updates at false-alarm probability `alpha` per
    /// test; `len == 0` disables it.
    pub fn new(len: usize, alpha: f64) -> Self {
        Self {
            len,
            z: normal_upper_quantile(alpha),
            z_mean: normal_upper_quantile(alpha / 6.0),
            entries: VecDeque::with_capacity(len),
        }
    }

    /// Empty the window (the filter was corrected otherwise).
    pub fn clear(&mut self) {
        self.entries.clear();
    }

    /// Add the update at `t_ns` (its NIS, dof, innovations and their
    /// variances); returns an alarm when the window, full, exceeds its
    /// bound. The caller applies the alarm's inflation to the filter.
    pub fn push(
        &mut self,
        t_ns: u64,
        nis: f64,
        dof: u32,
        innovation_rad: [f64; 3],
        innovation_var_rad2: [f64; 3],
    ) -> Option<Alarm> {
        if self.len == 0 || dof == 0 || !nis.is_finite() {
            return None;
        }
        let observed: [bool; 3] = std::array::from_fn(|i| innovation_var_rad2[i] > 0.0);
        if self.entries.len() == self.len {
            self.entries.pop_front();
        }
        self.entries.push_back(Entry {
            t_ns,
            nis,
            dof,
            excess_rad2: std::array::from_fn(|i| {
                innovation_rad[i] * innovation_rad[i] - innovation_var_rad2[i]
            }),
            innovation_rad,
            normalised: std::array::from_fn(|i| {
                if observed[i] {
                    innovation_rad[i] / innovation_var_rad2[i].sqrt()
                } else {
                    0.0
                }
            }),
            observed,
        });
        if self.entries.len() < self.len {
            return None;
        }
        let nis_sum: f64 = self.entries.iter().map(|e| e.nis).sum();
        let dof: u32 = self.entries.iter().map(|e| e.dof).sum();
        let bound = chi2_upper(f64::from(dof), self.z);
        // per angle over its observed updates: (Σ ν/√S, Σ ν, Σ (ν² − S), n)
        let sums: [(f64, f64, f64, u32); 3] = std::array::from_fn(|i| {
            self.entries.iter().filter(|e| e.observed[i]).fold(
                (0.0, 0.0, 0.0, 0u32),
                |(z, m, x, k), e| {
                    (
                        z + e.normalised[i],
                        m + e.innovation_rad[i],
                        x + e.excess_rad2[i],
                        k + 1,
                    )
                },
            )
        });
        let mean_z: [f64; 3] = std::array::from_fn(|i| {
            let (z, _, _, k) = sums[i];
            if k == 0 {
                0.0
            } else {
                z.abs() / f64::from(k).sqrt()
            }
        });
        if nis_sum <= bound && mean_z.iter().all(|&z| z <= self.z_mean) {
            return None;
        }
        let first = self.entries.front().map_or(t_ns, |e| e.t_ns);
        // the window spans its updates' interval plus one update period
        let n = self.entries.len() as f64;
        let window_s = (t_ns - first) as f64 * 1e-9 * n / (n - 1.0).max(1.0);
        let angle_var_added_rad2: [f64; 3] = std::array::from_fn(|i| {
            let (_, m, x, k) = sums[i];
            if k == 0 {
                0.0
            } else {
                let k = f64::from(k);
                (x / k).max((m / k) * (m / k))
            }
        });
        // the drift of axis i builds the error of angle i (roll ← x,
        // pitch ← y, yaw ← z, to first order over a window much shorter
        // than the orbit)
        let drift_var_added_rps2: [f64; 3] = std::array::from_fn(|i| {
            if window_s > 0.0 {
                angle_var_added_rad2[i] / (window_s * window_s)
            } else {
                0.0
            }
        });
        self.entries.clear();
        Some(Alarm {
            updates: n as u32,
            dof,
            nis_sum,
            bound,
            mean_z,
            mean_bound: self.z_mean,
            window_s,
            angle_var_added_rad2,
            drift_var_added_rps2,
        })
    }
}

/// A drift step the step test found: on gyro `axis`, of `step_rps`, from
/// about `onset_ns` on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepAlarm {
    /// The candidate onset that explains the innovations best, ns.
    pub onset_ns: u64,
    /// Gyro axis (0 = x, 1 = y, 2 = z).
    pub axis: usize,
    /// The test statistic `d / √C` and its bound.
    pub z: f64,
    pub bound: f64,
    /// The step's estimate `b̂ = d / C`, rad/s, and its variance `1 / C`.
    pub step_rps: f64,
    pub step_var_rps2: f64,
    /// The filter's error per unit step now, after this update: `x̂` is off
    /// by `m b` if the step is `b` (angles rad, drifts rad/s per rad/s).
    pub error_per_step: Vector6<f64>,
    /// Whether the filter corrected its state by it (the estimator's
    /// choice: a step too large for a drift inflates the covariance
    /// instead).
    pub corrected: bool,
}

/// One candidate onset of the step test.
#[derive(Debug, Clone)]
struct Onset {
    t_ns: u64,
    /// The filter's prior error per unit step of each drift (columns).
    m: SMatrix<f64, 6, 3>,
    /// Per axis: `C = Σ gᵀ S⁻¹ g` and `d = Σ gᵀ S⁻¹ ν`, `g = H m`.
    c: [f64; 3],
    d: [f64; 3],
}

/// The generalised likelihood ratio test for a step of one gyro drift at
/// an unknown time (Willsky and Jones, 1976; docs/components/estimator.md,
/// "The step test"). A step `b` of drift `j` at `θ` makes the filter's
/// error `e = m b`, with `m` propagated and updated as the filter's own
/// error is (`m ← Φ6 m`, `m ← (I − K H) m`, from `m = e_{3+j}` at `θ`), and
/// the innovations' mean `H m b`. Over the updates since `θ`,
/// `d = Σ (Hm)ᵀ S⁻¹ ν` and `C = Σ (Hm)ᵀ S⁻¹ (Hm)` give the best estimate
/// `b̂ = d / C` and the statistic `z = d / √C`, standard normal without a
/// step. The test keeps a candidate onset every `spacing` updates for the
/// last `len` updates and trips when some `|z|` exceeds its bound.
#[derive(Debug, Clone)]
pub struct StepGlr {
    phi6: Matrix6<f64>,
    /// `Φ6ⁿ`, n = 0, 1, …, as needed.
    powers: Vec<Matrix6<f64>>,
    /// Base steps since the last update.
    steps: usize,
    spacing: u32,
    len: usize,
    z: f64,
    updates: u32,
    onsets: VecDeque<Onset>,
}

impl StepGlr {
    /// The test for the filter's base-step transition `phi6`, with a
    /// candidate onset every `spacing` updates over the last `len`
    /// updates, and the bound `z` on `|d| / √C`; `len == 0` disables it.
    pub fn new(phi6: Matrix6<f64>, spacing: u32, len: usize, z: f64) -> Self {
        Self {
            phi6,
            powers: vec![Matrix6::identity()],
            steps: 0,
            spacing: spacing.max(1),
            len,
            z,
            updates: 0,
            onsets: VecDeque::new(),
        }
    }

    /// The filter propagated one base step.
    pub fn propagate(&mut self) {
        self.steps += 1;
    }

    /// Start again: no candidate onsets (after an alarm, or when the
    /// filter starts again).
    pub fn clear(&mut self) {
        self.onsets.clear();
        self.steps = 0;
    }

    /// The filter's update `upd` at `t_ns` (its innovations, their
    /// variances, which say what was observed, its gain and `S⁻¹`); an alarm when some candidate's `|z|`
    /// exceeds the bound. `armed` false (the filter has not settled, or the
    /// angles are beyond the small-angle model) drops every candidate: the
    /// test assumes a consistent filter before the onset.
    pub fn update(&mut self, armed: bool, t_ns: u64, upd: &Update) -> Option<StepAlarm> {
        let observed: [bool; 3] = std::array::from_fn(|i| upd.innovation_var_rad2[i] > 0.0);
        let (gain, s_inv) = (&upd.gain, &upd.s_inv);
        if self.len == 0 {
            return None;
        }
        // every update counts, armed or not, so that the onsets keep their
        // schedule
        self.updates = self.updates.wrapping_add(1);
        if !armed {
            self.clear();
            return None;
        }
        while self.powers.len() <= self.steps {
            let next = self.phi6 * self.powers[self.powers.len() - 1];
            self.powers.push(next);
        }
        let phi_n = self.powers[self.steps];
        self.steps = 0;
        let w = s_inv * Vector3::from(upd.innovation_rad);
        let mut best: Option<(f64, usize, usize)> = None;
        for (n, o) in self.onsets.iter_mut().enumerate() {
            o.m = phi_n * o.m;
            let mut g = o.m.fixed_rows::<3>(0).into_owned();
            for i in 0..3 {
                if !observed[i] {
                    g.row_mut(i).fill(0.0);
                }
            }
            let sg = s_inv * g;
            for j in 0..3 {
                let gj = g.column(j);
                o.c[j] += gj.dot(&sg.column(j));
                o.d[j] += gj.dot(&w);
                if o.c[j] > 0.0 {
                    let z = o.d[j] / o.c[j].sqrt();
                    if best.is_none_or(|(b, _, _)| z.abs() > b) {
                        best = Some((z.abs(), n, j));
                    }
                }
            }
            o.m -= gain * g;
        }
        if let Some((z, n, j)) = best
            && z > self.z
        {
            let o = &self.onsets[n];
            let alarm = StepAlarm {
                onset_ns: o.t_ns,
                axis: j,
                z: o.d[j] / o.c[j].sqrt(),
                bound: self.z,
                step_rps: o.d[j] / o.c[j],
                step_var_rps2: 1.0 / o.c[j],
                error_per_step: o.m.column(j).into_owned(),
                corrected: false,
            };
            self.clear();
            return Some(alarm);
        }
        if self.updates.is_multiple_of(self.spacing) {
            if self.onsets.len() * self.spacing as usize >= self.len {
                self.onsets.pop_front();
            }
            let mut m = SMatrix::<f64, 6, 3>::zeros();
            m.fixed_rows_mut::<3>(3).fill_with_identity();
            self.onsets.push_back(Onset {
                t_ns,
                m,
                c: [0.0; 3],
                d: [0.0; 3],
            });
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_against_tables() {
        // Φ⁻¹(1 − α): 1.959964 (0.025), 3.090232 (1e-3), 4.753424 (1e-6),
        // 5.997807 (1e-9)
        for (a, z) in [
            (0.025, 1.959_964),
            (1e-3, 3.090_232),
            (1e-6, 4.753_424),
            (1e-9, 5.997_807),
        ] {
            assert!((normal_upper_quantile(a) - z).abs() < 1e-5, "{a}");
        }
        // χ²₀.₉₉₉(90) = 137.208, χ²₀.₉₉₉(60) = 99.607 (tables)
        let z = normal_upper_quantile(1e-3);
        assert!((chi2_upper(90.0, z) / 137.208 - 1.0).abs() < 1e-3);
        assert!((chi2_upper(60.0, z) / 99.607 - 1.0).abs() < 1e-3);
    }

    /// Innovations of the right size but one sign (an error growing the
    /// filter does not know of) trip the mean test, not the NIS test; the
    /// same sizes with alternating signs trip neither.
    #[test]
    fn trips_on_innovations_of_one_sign() {
        let s = 1e-6;
        let mut w = NisWindow::new(60, 1e-9);
        for k in 0..300u64 {
            let nu = if k.is_multiple_of(2) { 1e-3 } else { -1e-3 };
            assert_eq!(w.push(k * 1_000_000_000, 3.0, 3, [nu; 3], [s; 3]), None);
        }
        let mut w = NisWindow::new(60, 1e-9);
        let mut alarm = None;
        for k in 0..60u64 {
            alarm = w.push(k * 1_000_000_000, 3.0, 3, [1e-3; 3], [s; 3]);
        }
        let a = alarm.expect("tripped at the 60th update");
        assert!(a.nis_sum <= a.bound, "{a:?}");
        // |Σ ν/√S| / √n = 60 / √60, above Φ⁻¹(1 − 1e-9/6) ≈ 6.28
        assert!((a.mean_z[0] - 60f64.sqrt()).abs() < 1e-9, "{a:?}");
        let want = normal_upper_quantile(1e-9 / 6.0);
        assert!((6.27..6.29).contains(&want), "{want}");
        assert_eq!(a.mean_bound, want);
        // the error's square from its mean: (1 mrad)²
        assert!((a.angle_var_added_rad2[0] - 1e-6).abs() < 1e-15, "{a:?}");
    }

    /// An update without observations (dof 0) or with a NIS that is not
    /// finite is not a test: it leaves the window as it was, and an axis
    /// that was not observed (innovation variance 0) takes no part. The
    /// alarm of a window of too-large innovations on roll alone comes at
    /// the same update, with the same figures, whatever is pushed between.
    #[test]
    fn updates_without_observations_are_not_tests() {
        let s = 1e-6;
        let run = |noise: bool| {
            let mut w = NisWindow::new(30, 1e-9);
            for k in 0..200u64 {
                if noise {
                    assert_eq!(w.push(k, 0.0, 0, [0.0; 3], [0.0; 3]), None);
                    assert_eq!(w.push(k, f64::NAN, 1, [0.0; 3], [s, 0.0, 0.0]), None);
                }
                let nu = if k < 100 { 1e-3 } else { 3e-3 };
                let nu = if k.is_multiple_of(2) { nu } else { -nu };
                if let Some(a) = w.push(
                    k * 1_000_000_000,
                    nu * nu / s,
                    1,
                    [nu, 0.0, 0.0],
                    [s, 0.0, 0.0],
                ) {
                    return (k, a);
                }
            }
            panic!("no alarm (noise {noise})");
        };
        let (k, a) = run(false);
        assert_eq!(run(true), (k, a));
        assert!(k < 130, "tripped at {k}");
        assert_eq!(a.dof, 30);
        // pitch and yaw were never observed: nothing is added to them
        assert!(a.angle_var_added_rad2[0] > 0.0, "{a:?}");
        assert_eq!(a.angle_var_added_rad2[1..], [0.0, 0.0], "{a:?}");
    }

    /// Consistent innovations (NIS at its mean) never trip; a window of
    /// innovations three times too large does, and says how much.
    #[test]
    fn trips_on_too_large_innovations_only() {
        let mut w = NisWindow::new(30, 1e-9);
        let s = 1e-6; // S = (1 mrad)²
        // signs alternate: the mean test stays quiet, this is the NIS test's
        let sign = |k: u64| if k.is_multiple_of(2) { 1.0 } else { -1.0 };
        for k in 0..100u64 {
            let nu = 1e-3 * sign(k); // ν²/S = 1 per axis
            assert_eq!(w.push(k * 1_000_000_000, 3.0, 3, [nu; 3], [s; 3]), None);
        }
        let mut alarm = None;
        for k in 100..200u64 {
            let nu = 3e-3 * sign(k); // ν²/S = 9 per axis
            if let Some(a) = w.push(k * 1_000_000_000, 27.0, 3, [nu; 3], [s; 3]) {
                alarm = Some((k, a));
                break;
            }
        }
        let (k, a) = alarm.expect("tripped");
        // the window holds 30 updates: 30 × 3 ≤ bound until enough are large
        assert!(k < 130, "tripped at {k}");
        assert_eq!(a.dof, 90);
        assert!(a.nis_sum > a.bound);
        // e² = ν² − S, on a mix of old and new updates
        assert!(a.angle_var_added_rad2[0] > 0.0 && a.angle_var_added_rad2[0] <= 8e-6 + 1e-18);
        assert!((a.window_s - 30.0).abs() < 1e-9, "{}", a.window_s);
        for i in 0..3 {
            assert!((a.drift_var_added_rps2[i] - a.angle_var_added_rad2[i] / 900.0).abs() < 1e-18);
        }
    }
}
