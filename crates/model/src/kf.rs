//! The 6-state kinematic Kalman filter of the paper (eqs. 5–16, method.md §7).
//!
//! State `x = [ax, ay, az, bx, by, bz]` (rad, rad/s). Propagation with the
//! gyro rate held over the step, `x⁻ = Φ6 x + [Γ; 0](w̄ − D)`,
//! `P⁻ = Φ6 P Φ6ᵀ + Qd`; update with `H = [I₃ 0]` on whichever of roll,
//! pitch, yaw are observed, in Joseph form.

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};

use crate::discrete::Discrete;

/// Result of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Update {
    /// Innovation `y − H x⁻` per axis (0 where not observed), rad.
    pub innovation_rad: [f64; 3],
    /// Innovation variance `(H P⁻ Hᵀ + R)_ii` per axis (0 where not observed), rad².
    pub innovation_var_rad2: [f64; 3],
    /// Normalised innovation squared `νᵀ S⁻¹ ν`.
    pub nis: f64,
    /// Number of scalar observations used.
    pub n_obs: u32,
    /// The gain `K` (6×3, zero columns for angles not observed) and `S⁻¹`
    /// of this update (`S` has 1 on the diagonal of an angle not observed),
    /// for the integrity monitor's step test.
    pub gain: SMatrix<f64, 6, 3>,
    pub s_inv: Matrix3<f64>,
}

/// The filter.
#[derive(Debug, Clone)]
pub struct Kf {
    pub x: Vector6<f64>,
    pub p: Matrix6<f64>,
    phi: Matrix3<f64>,
    gamma: Matrix3<f64>,
    qd: Matrix6<f64>,
    d: Vector3<f64>,
    r_diag: [f64; 3],
}

impl Kf {
    /// A filter propagating at step `dt_s`, with gyro noise densities
    /// `sigma_v` (rad/√s), `sigma_u` (rad/s^1.5), scaled by `q_scale`, and
    /// observation variances `r_diag` (rad²).
    pub fn new(
        w0_rps: f64,
        dt_s: f64,
        sigma_v: f64,
        sigma_u: f64,
        q_scale: f64,
        r_diag: [f64; 3],
    ) -> Self {
        let d = Discrete::new(w0_rps, dt_s);
        Self {
            x: Vector6::zeros(),
            p: Matrix6::identity(),
            phi: d.phi,
            gamma: d.gamma,
            qd: d.qd(sigma_v, sigma_u) * q_scale,
            d: Vector3::new(0.0, w0_rps, 0.0),
            r_diag,
        }
    }

    /// Initialise angles, drifts and covariance.
    pub fn init(&mut self, angles_rad: [f64; 3], drift_rps: [f64; 3], p0_diag: [f64; 6]) {
        self.x = Vector6::new(
            angles_rad[0],
            angles_rad[1],
            angles_rad[2],
            drift_rps[0],
            drift_rps[1],
            drift_rps[2],
        );
        self.p = Matrix6::from_diagonal(&Vector6::from(p0_diag));
    }

    /// Propagate one step with the gyro rate `w_bar` held over it.
    pub fn propagate(&mut self, w_bar_rps: &Vector3<f64>) {
        let a = self.x.fixed_rows::<3>(0).into_owned();
        let b = self.x.fixed_rows::<3>(3).into_owned();
        let a1 = self.phi * a + self.gamma * (w_bar_rps - b - self.d);
        self.x.fixed_rows_mut::<3>(0).copy_from(&a1);
        // P⁻ = Φ6 P Φ6ᵀ + Qd, with Φ6 = [[Φ, −Γ], [0, I]], by blocks:
        // T1 = Φ P11 − Γ P21, T2 = Φ P12 − Γ P22, P11' = T1 Φᵀ − T2 Γᵀ,
        // P12' = T2, P22' = P22. Φ and Γ have the sparse form
        // [[p, 0, −q], [0, d, 0], [q, 0, p]], which the products exploit.
        let p = &mut self.p;
        let blk = |r: usize, c: usize, p: &Matrix6<f64>| -> [[f64; 3]; 3] {
            std::array::from_fn(|i| std::array::from_fn(|j| p[(r + i, c + j)]))
        };
        let p11 = blk(0, 0, p);
        let p12 = blk(0, 3, p);
        let p21 = blk(3, 0, p);
        let p22 = blk(3, 3, p);
        let (fp, fq, fd) = (self.phi[(0, 0)], self.phi[(2, 0)], self.phi[(1, 1)]);
        let (gp, gq, gd) = (self.gamma[(0, 0)], self.gamma[(2, 0)], self.gamma[(1, 1)]);
        // M X − N Y for M, N of the sparse form
        let left = |x: &[[f64; 3]; 3], y: &[[f64; 3]; 3]| -> [[f64; 3]; 3] {
            std::array::from_fn(|i| {
                std::array::from_fn(|j| match i {
                    0 => fp * x[0][j] - fq * x[2][j] - (gp * y[0][j] - gq * y[2][j]),
                    1 => fd * x[1][j] - gd * y[1][j],
                    _ => fq * x[0][j] + fp * x[2][j] - (gq * y[0][j] + gp * y[2][j]),
                })
            })
        };
        let t1 = left(&p11, &p21);
        let t2 = left(&p12, &p22);
        // X Mᵀ − Y Nᵀ
        let n11: [[f64; 3]; 3] = std::array::from_fn(|i| {
            let (x, y) = (&t1[i], &t2[i]);
            [
                fp * x[0] - fq * x[2] - (gp * y[0] - gq * y[2]),
                fd * x[1] - gd * y[1],
                fq * x[0] + fp * x[2] - (gq * y[0] + gp * y[2]),
            ]
        });
        for i in 0..3 {
            for j in 0..3 {
                let v = 0.5 * (n11[i][j] + n11[j][i]);
                p[(i, j)] = v;
                p[(i, 3 + j)] = t2[i][j];
                p[(3 + j, i)] = t2[i][j];
            }
        }
        self.p += self.qd;
    }

    /// ν²/S of a scalar observation `y_rad` of angle `i` (χ²₁ for a
    /// consistent filter).
    pub fn innovation_test(&self, i: usize, y_rad: f64) -> f64 {
        let nu = y_rad - self.x[i];
        nu * nu / (self.p[(i, i)] + self.r_diag[i])
    }

    /// Inflate the variance of angle `i` so that observation `y_rad` lies
    /// inside one sigma of the prediction (re-acquisition after the gate
    /// has rejected an axis for too long).
    pub fn inflate(&mut self, i: usize, y_rad: f64) {
        let nu = y_rad - self.x[i];
        self.p[(i, i)] += nu * nu;
    }

    /// Add `angles_rad2` to the angles' variances and `drifts_rps2` to the
    /// drifts' (the integrity monitor's answer to an alarm).
    pub fn inflate_by(&mut self, angles_rad2: [f64; 3], drifts_rps2: [f64; 3]) {
        for i in 0..3 {
            self.p[(i, i)] += angles_rad2[i];
            self.p[(3 + i, 3 + i)] += drifts_rps2[i];
        }
    }

    /// Update with the observed components of `y` (roll, pitch, yaw, rad),
    /// Joseph form `P⁺ = (I − KH) P⁻ (I − KH)ᵀ + K R Kᵀ`.
    pub fn update(&mut self, y_rad: [f64; 3], observed: [bool; 3]) -> Update {
        let mut out = Update::default();
        // H has a zero row for an unobserved axis, so that axis decouples:
        // its S row is R's (set to 1), its innovation 0, its gain column 0.
        let mut h = nalgebra::Matrix3x6::<f64>::zeros();
        let mut r = Matrix3::<f64>::identity();
        let mut nu = Vector3::zeros();
        for i in 0..3 {
            if observed[i] {
                h[(i, i)] = 1.0;
                r[(i, i)] = self.r_diag[i];
                nu[i] = y_rad[i] - self.x[i];
                out.n_obs += 1;
            }
        }
        if out.n_obs == 0 {
            return out;
        }
        let pht = self.p * h.transpose();
        let s = h * pht + r;
        let Some(s_inv) = s.try_inverse() else {
            return Update::default();
        };
        let k = pht * s_inv;
        self.x += k * nu;
        let ikh = Matrix6::identity() - k * h;
        let p = ikh * self.p * ikh.transpose() + k * r * k.transpose();
        self.p = (p + p.transpose()) * 0.5;
        out.nis = (nu.transpose() * s_inv * nu)[0];
        out.gain = k;
        out.s_inv = s_inv;
        for i in 0..3 {
            if observed[i] {
                out.innovation_rad[i] = nu[i];
                out.innovation_var_rad2[i] = s[(i, i)];
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A filter whose Φ and Γ couple roll and yaw strongly (w0·dt = 0.3),
    /// so that a wrong sign or term in any block shows, with a full
    /// covariance (every block populated, symmetric positive definite).
    fn filter() -> (Kf, Discrete) {
        let (w0, dt) = (0.03, 10.0);
        let mut kf = Kf::new(w0, dt, 3e-6, 4e-9, 2.0, [1e-6, 2e-6, 3e-6]);
        kf.x = Vector6::new(0.01, -0.02, 0.015, 1e-5, -2e-5, 3e-5);
        let a = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 1e-4 - 5e-4);
        kf.p = a * a.transpose() + Matrix6::from_diagonal(&Vector6::from([1e-6; 6]));
        (kf, Discrete::new(w0, dt))
    }

    fn close(a: &Matrix6<f64>, b: &Matrix6<f64>, what: &str) {
        let scale = b.amax();
        for i in 0..6 {
            for j in 0..6 {
                assert!(
                    (a[(i, j)] - b[(i, j)]).abs() <= 1e-12 * scale,
                    "{what} ({i}, {j}): {} vs {}",
                    a[(i, j)],
                    b[(i, j)]
                );
            }
        }
    }

    /// The module's propagation, `x⁻ = Φ6 x + [Γ; 0](w̄ − D)` and
    /// `P⁻ = Φ6 P Φ6ᵀ + Qd`, against the dense products of method.md §7
    /// (the filter computes them by sparse blocks).
    #[test]
    fn propagation_equals_the_dense_products() {
        let (mut kf, d) = filter();
        let w_bar = Vector3::new(2e-4, -1.1e-3, 3e-4);
        let (x0, p0) = (kf.x, kf.p);
        kf.propagate(&w_bar);
        let phi6 = d.phi6();
        let mut g = nalgebra::SMatrix::<f64, 6, 3>::zeros();
        g.fixed_view_mut::<3, 3>(0, 0).copy_from(&d.gamma);
        let w0 = Vector3::new(0.0, 0.03, 0.0);
        let x = phi6 * x0 + g * (w_bar - w0);
        for i in 0..6 {
            assert!(
                (kf.x[i] - x[i]).abs() <= 1e-15,
                "x[{i}]: {} vs {}",
                kf.x[i],
                x[i]
            );
        }
        let p = phi6 * p0 * phi6.transpose() + d.qd(3e-6, 4e-9) * 2.0;
        close(&kf.p, &p, "P⁻");
    }

    /// The gate's statistic ν²/(P_ii + R_i), the re-acquisition inflation
    /// (P_ii += ν², so that ν²/P_ii ≤ 1 after) and the integrity alarm's
    /// inflation (the given variances on the six diagonals, nothing else),
    /// each against its formula.
    #[test]
    fn the_gate_statistic_and_the_inflations_follow_their_formulas() {
        let (mut kf, _) = filter();
        let y = 0.031;
        let (x1, p11, r1) = (kf.x[1], kf.p[(1, 1)], 2e-6);
        let nu = y - x1;
        assert_eq!(kf.innovation_test(1, y), nu * nu / (p11 + r1));
        assert!(kf.innovation_test(1, y) > 1.0, "a gated observation");
        let before = kf.p;
        kf.inflate(1, y);
        assert_eq!(kf.p[(1, 1)], p11 + nu * nu);
        assert!(nu * nu / kf.p[(1, 1)] <= 1.0);
        let mut p = before;
        p[(1, 1)] = kf.p[(1, 1)];
        assert_eq!(kf.p, p, "inflate changes P_11 only");
        let (a, d) = ([1e-6, 2e-6, 3e-6], [4e-12, 5e-12, 6e-12]);
        kf.inflate_by(a, d);
        for i in 0..3 {
            p[(i, i)] += a[i];
            p[(3 + i, 3 + i)] += d[i];
        }
        assert_eq!(kf.p, p, "inflate_by adds to the six diagonals only");
    }

    /// The batch Joseph update equals the observations processed one at a
    /// time (the paper's sequential processing; R is diagonal), for every
    /// set of observed axes: state, covariance, NIS (the sum of the
    /// sequential ν²/S) and the reported innovations.
    #[test]
    fn the_batch_update_equals_sequential_scalar_updates() {
        let y = [0.0112, -0.0185, 0.0161];
        let r = [1e-6, 2e-6, 3e-6];
        for mask in 1..8u32 {
            let observed: [bool; 3] = std::array::from_fn(|i| mask & (1 << i) != 0);
            let (mut kf, _) = filter();
            let (mut x, mut p) = (kf.x, kf.p);
            let prior = (kf.x, kf.p);
            let up = kf.update(y, observed);
            let mut nis = 0.0;
            for i in (0..3).filter(|&i| observed[i]) {
                let s = p[(i, i)] + r[i];
                let nu = y[i] - x[i];
                let k: Vector6<f64> = p.column(i) / s;
                x += k * nu;
                p -= k * k.transpose() * s;
                nis += nu * nu / s;
            }
            for i in 0..6 {
                assert!((kf.x[i] - x[i]).abs() <= 1e-14, "{observed:?} x[{i}]");
            }
            close(&kf.p, &p, &format!("{observed:?} P⁺"));
            assert!(
                (up.nis - nis).abs() <= 1e-9 * nis,
                "{observed:?}: NIS {} vs {nis}",
                up.nis
            );
            assert_eq!(up.n_obs, mask.count_ones(), "{observed:?}");
            for i in 0..3 {
                let (nu, s) = if observed[i] {
                    (y[i] - prior.0[i], prior.1[(i, i)] + r[i])
                } else {
                    (0.0, 0.0)
                };
                assert!(
                    (up.innovation_rad[i] - nu).abs() <= 1e-15,
                    "{observed:?} ν[{i}]"
                );
                assert!(
                    (up.innovation_var_rad2[i] - s).abs() <= 1e-15,
                    "{observed:?} S[{i}]"
                );
            }
        }
        // nothing observed: nothing changes
        let (mut kf, _) = filter();
        let before = (kf.x, kf.p);
        assert_eq!(kf.update(y, [false; 3]), Update::default());
        assert_eq!((kf.x, kf.p), before);
    }
}
