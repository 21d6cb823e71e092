//! Closed-form discrete matrices of the small-angle kinematics (method.md §4).
//!
//! With `x = w0·dt`, `c = cos x`, `s = sin x`:
//! - `Φ(dt) = exp(F1·dt)`, a rotation about y;
//! - `Γ(dt) = ∫₀^dt Φ(σ) dσ` (rate held over the step);
//! - `Λ(dt) = ∫₀^dt Φ(σ)(dt − σ) dσ` (rate ramping up under constant torque);
//! - `Φ6`, the 6-state transition, and the exact process-noise `Qd`.
//!
//! `1 − cos x` is computed as `2 sin²(x/2)` and `x − sin x` from its series for
//! small `x`, so the matrices stay exact to round-off down to `w0 → 0`.

use nalgebra::{Matrix3, Matrix6};

/// `sin(y)/y`, exact at 0.
#[inline]
fn sinc(y: f64) -> f64 {
    if y == 0.0 { 1.0 } else { y.sin() / y }
}

/// `(1 − cos x)/x²`, computed as `½·sinc²(x/2)`.
#[inline]
pub fn one_minus_cos_over_x2(x: f64) -> f64 {
    let s = sinc(0.5 * x);
    0.5 * s * s
}

/// `(x − sin x)/x³`, from its series when `|x| < 0.1`.
#[inline]
pub fn x_minus_sin_over_x3(x: f64) -> f64 {
    if x.abs() < 0.1 {
        let x2 = x * x;
        // 1/3! − x²/5! + x⁴/7! − x⁶/9! + x⁸/11!
        1.0 / 6.0
            + x2 * (-1.0 / 120.0
                + x2 * (1.0 / 5040.0 + x2 * (-1.0 / 362_880.0 + x2 / 39_916_800.0)))
    } else {
        (x - x.sin()) / (x * x * x)
    }
}

/// The discrete matrices for one step `dt` at orbit rate `w0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discrete {
    /// Step, s.
    pub dt_s: f64,
    /// Orbit rate, rad/s.
    pub w0_rps: f64,
    /// `Φ(dt)`.
    pub phi: Matrix3<f64>,
    /// `Γ(dt)`.
    pub gamma: Matrix3<f64>,
    /// `Λ(dt)`.
    pub lambda: Matrix3<f64>,
}

impl Discrete {
    /// Build `Φ`, `Γ`, `Λ` for step `dt_s` at orbit rate `w0_rps`.
    pub fn new(w0_rps: f64, dt_s: f64) -> Self {
        let x = w0_rps * dt_s;
        let (s, c) = x.sin_cos();
        // s/w0 = dt·sinc(x); (1−c)/w0 = dt·x·(1−c)/x²
        let s_w = dt_s * sinc(x);
        let omc = one_minus_cos_over_x2(x);
        let omc_w = dt_s * x * omc;
        let omc_w2 = dt_s * dt_s * omc;
        let xms_w2 = dt_s * dt_s * x * x_minus_sin_over_x3(x);
        let phi = Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c);
        let gamma = Matrix3::new(s_w, 0.0, -omc_w, 0.0, dt_s, 0.0, omc_w, 0.0, s_w);
        let lambda = Matrix3::new(
            omc_w2,
            0.0,
            -xms_w2,
            0.0,
            0.5 * dt_s * dt_s,
            0.0,
            xms_w2,
            0.0,
            omc_w2,
        );
        Self {
            dt_s,
            w0_rps,
            phi,
            gamma,
            lambda,
        }
    }

    /// `Γ⁻¹` in closed form (the xz block `[[p,−q],[q,p]]` inverts to
    /// `[[p,q],[−q,p]]/(p²+q²)`).
    pub fn gamma_inv(&self) -> Matrix3<f64> {
        block_inverse(&self.gamma)
    }

    /// `Λ⁻¹` in closed form.
    pub fn lambda_inv(&self) -> Matrix3<f64> {
        block_inverse(&self.lambda)
    }

    /// The 6-state transition `Φ6 = [[Φ, −Γ], [0, I₃]]`.
    pub fn phi6(&self) -> Matrix6<f64> {
        let mut m = Matrix6::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.phi);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-self.gamma));
        m
    }

    /// Exact `Qd = ∫₀^dt Φ6(σ) Q Φ6(σ)ᵀ dσ` for `Q = diag(σv²·I₃, σu²·I₃)`,
    /// with `sigma_v` the gyro white-noise density (rad/√s) and `sigma_u`
    /// the drift random-walk density (rad/s^1.5).
    pub fn qd(&self, sigma_v: f64, sigma_u: f64) -> Matrix6<f64> {
        let dt = self.dt_s;
        let x = self.w0_rps * dt;
        let v2 = sigma_v * sigma_v;
        let u2 = sigma_u * sigma_u;
        // 2(x − sin x)/w0³ = 2·dt³·(x − sin x)/x³
        let m_xz = 2.0 * dt * dt * dt * x_minus_sin_over_x3(x);
        let m_y = dt * dt * dt / 3.0;
        let mut q = Matrix6::zeros();
        q[(0, 0)] = v2 * dt + u2 * m_xz;
        q[(1, 1)] = v2 * dt + u2 * m_y;
        q[(2, 2)] = v2 * dt + u2 * m_xz;
        for i in 0..3 {
            for j in 0..3 {
                q[(i, 3 + j)] = -u2 * self.lambda[(i, j)];
                q[(3 + j, i)] = -u2 * self.lambda[(i, j)];
            }
            q[(3 + i, 3 + i)] = u2 * dt;
        }
        q
    }
}

/// Inverse of a matrix of the form `[[p,0,−q],[0,d,0],[q,0,p]]`.
fn block_inverse(m: &Matrix3<f64>) -> Matrix3<f64> {
    let p = m[(0, 0)];
    let q = m[(2, 0)];
    let n = p * p + q * q;
    Matrix3::new(
        p / n,
        0.0,
        q / n,
        0.0,
        1.0 / m[(1, 1)],
        0.0,
        -q / n,
        0.0,
        p / n,
    )
}

#[cfg(test)]
mod tests {
    //! T1 of method.md §10.2: closed forms against a series matrix exponential,
    //! quadrature and Van Loan's method.
    use super::*;
    use nalgebra::DMatrix;

    const W0: f64 = 1.0168e-3;
    const SV: f64 = 1e-6;
    const SU: f64 = 1e-9;
    const DTS: [f64; 4] = [0.1, 1.0, 10.0, 100.0];

    /// Matrix exponential by scaling and squaring of a 30-term Taylor series.
    fn expm(a: &DMatrix<f64>) -> DMatrix<f64> {
        let norm = a.abs().max();
        let mut sq = 0;
        let mut scale = 1.0;
        while norm * scale > 0.05 {
            scale *= 0.5;
            sq += 1;
        }
        let b = a * scale;
        let n = a.nrows();
        let mut term = DMatrix::identity(n, n);
        let mut sum = DMatrix::identity(n, n);
        for k in 1..30 {
            term = &term * &b / k as f64;
            sum += &term;
        }
        for _ in 0..sq {
            sum = &sum * &sum;
        }
        sum
    }

    fn f1() -> DMatrix<f64> {
        DMatrix::from_row_slice(3, 3, &[0.0, 0.0, -W0, 0.0, 0.0, 0.0, W0, 0.0, 0.0])
    }

    fn f6() -> DMatrix<f64> {
        let mut f = DMatrix::zeros(6, 6);
        f.view_mut((0, 0), (3, 3)).copy_from(&f1());
        for i in 0..3 {
            f[(i, 3 + i)] = -1.0;
        }
        f
    }

    /// Composite Simpson quadrature of a matrix function on [0, dt].
    fn simpson(dt: f64, n: usize, f: impl Fn(f64) -> DMatrix<f64>) -> DMatrix<f64> {
        let h = dt / n as f64;
        let mut acc = f(0.0) + f(dt);
        for i in 1..n {
            let w = if i % 2 == 1 { 4.0 } else { 2.0 };
            acc += f(i as f64 * h) * w;
        }
        acc * (h / 3.0)
    }

    fn rel_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
        (a - b).abs().max() / b.abs().max()
    }

    fn dm3(m: &Matrix3<f64>) -> DMatrix<f64> {
        DMatrix::from_iterator(3, 3, m.iter().copied())
    }

    fn dm6(m: &Matrix6<f64>) -> DMatrix<f64> {
        DMatrix::from_iterator(6, 6, m.iter().copied())
    }

    #[test]
    fn phi_is_a_rotation_and_matches_expm() {
        for dt in DTS {
            let d = Discrete::new(W0, dt);
            assert!(
                (d.phi.transpose() * d.phi - Matrix3::identity())
                    .abs()
                    .max()
                    < 1e-15
            );
            assert!((d.phi.determinant() - 1.0).abs() < 1e-15);
            let e = expm(&(f1() * dt));
            assert!(rel_err(&dm3(&d.phi), &e) < 1e-12, "dt {dt}");
            let e6 = expm(&(f6() * dt));
            assert!(rel_err(&dm6(&d.phi6()), &e6) < 1e-9, "Φ6 dt {dt}");
        }
    }

    #[test]
    fn gamma_and_lambda_match_quadrature() {
        for dt in DTS {
            let d = Discrete::new(W0, dt);
            let g = simpson(dt, 2000, |s| expm(&(f1() * s)));
            let l = simpson(dt, 2000, |s| expm(&(f1() * s)) * (dt - s));
            assert!(rel_err(&dm3(&d.gamma), &g) < 1e-9, "Γ dt {dt}");
            // Λ's off-diagonal is O(w0·dt³); compare element-wise relative to Λ's scale.
            assert!(rel_err(&dm3(&d.lambda), &l) < 1e-9, "Λ dt {dt}");
            // and the off-diagonal on its own scale
            let off = (d.lambda[(2, 0)] - l[(2, 0)]).abs() / l[(2, 0)].abs();
            assert!(off < 1e-7, "Λ31 dt {dt}: {off}");
        }
    }

    #[test]
    fn qd_matches_van_loan_and_is_psd() {
        for dt in DTS {
            let d = Discrete::new(W0, dt);
            let qd = d.qd(SV, SU);
            assert!((qd - qd.transpose()).abs().max() == 0.0);
            let eig = qd.symmetric_eigenvalues();
            let big = eig.max();
            assert!(eig.iter().all(|&e| e >= -1e-12 * big), "dt {dt}: {eig}");
            // Van Loan: expm([[−F, Q],[0, Fᵀ]]·dt) = [[·, Φ⁻¹Qd],[0, Φᵀ]]
            let f = f6();
            let mut q = DMatrix::zeros(6, 6);
            for i in 0..3 {
                q[(i, i)] = SV * SV;
                q[(3 + i, 3 + i)] = SU * SU;
            }
            let mut m = DMatrix::zeros(12, 12);
            m.view_mut((0, 0), (6, 6)).copy_from(&(-&f));
            m.view_mut((0, 6), (6, 6)).copy_from(&q);
            m.view_mut((6, 6), (6, 6)).copy_from(&f.transpose());
            let e = expm(&(m * dt));
            let phi = e.view((6, 6), (6, 6)).transpose();
            let vl = &phi * e.view((0, 6), (6, 6));
            let mine = dm6(&qd);
            for i in 0..6 {
                for j in 0..6 {
                    let scale = (vl[(i, i)] * vl[(j, j)]).sqrt();
                    let err = (mine[(i, j)] - vl[(i, j)]).abs() / scale;
                    assert!(err < 1e-8, "dt {dt} Qd[{i}][{j}] rel {err}");
                }
            }
        }
    }

    #[test]
    fn qd_reduces_to_farrenkopf_as_w0_goes_to_zero() {
        let dt = 1.0;
        let d = Discrete::new(0.0, dt);
        let q = d.qd(SV, SU);
        let q11 = SV * SV * dt + SU * SU * dt.powi(3) / 3.0;
        for i in 0..3 {
            assert!((q[(i, i)] - q11).abs() <= 1e-15 * q11);
            assert!((q[(i, 3 + i)] + SU * SU * dt * dt / 2.0).abs() <= 1e-30);
            assert!((q[(3 + i, 3 + i)] - SU * SU * dt).abs() <= 1e-33);
        }
        // and continuously: a tiny w0 is within round-off of the limit
        let e = Discrete::new(1e-12, dt).qd(SV, SU);
        assert!((e - q).abs().max() <= 1e-27);
    }

    #[test]
    fn closed_form_inverses_are_exact() {
        for dt in DTS {
            let d = Discrete::new(W0, dt);
            let gi = d.gamma * d.gamma_inv();
            let li = d.lambda * d.lambda_inv();
            assert!((gi - Matrix3::identity()).abs().max() < 1e-12, "Γ dt {dt}");
            assert!((li - Matrix3::identity()).abs().max() < 1e-12, "Λ dt {dt}");
        }
    }

    #[test]
    fn example_values_of_appendix_a() {
        let q = Discrete::new(W0, 0.1).qd(SV, SU);
        assert!((q[(0, 0)] - 1.000e-13).abs() < 1e-16);
        assert!((q[(0, 3)] + 5.000e-21).abs() < 1e-23);
        assert!((q[(3, 3)] - 1.000e-19).abs() < 1e-22);
    }
}
