//! Control laws A, B and C of method.md §5 and the controller component.
//!
//! The laws use only the kinematics: the free prediction
//! `Z_free = Φ Ẑ_k + Γ (ω̃_k − D)` and the sensitivities `∂Z_{k+1}/∂u = Λ K`
//! and `∂ω_{k+1}/∂u = K Δt`, with `K = I_nom⁻¹`. Never the dynamics.
//! - A, eq. (31*): `u = K⁻¹ Λ⁻¹ (Z_ref − Z_free)`, scaled by `gain_scale`;
//! - B, eq. (31b*): `u = K⁻¹ (Δt Γ)⁻¹ (Z_ref − Z_free)`;
//! - C, eq. (32*): `u = (Sᵀ W S + P_u⁻¹)⁻¹ Sᵀ W y`, `S = [Λ K; K Δt]`,
//!   `y = [Z_ref − Z_free; ω_ref − ω̃]`, `W = diag(I/σZ², I/σω²)`,
//!   `σZ² = ρ σω² Δt²`, `ω_ref = D − F1 Z_ref`.

use nalgebra::{Matrix3, Matrix3x6, Matrix6, SMatrix, Vector3, Vector6};

use crate::discrete::Discrete;
use crate::params::{Law, Params};
use crate::schedule::Instants;
use crate::types::{Estimate, TorqueCmd, status};
use crate::{DEG, ns_to_s};

/// A control law as a linear map of the estimate.
#[derive(Debug, Clone)]
pub struct ControlLaw {
    law: Law,
    disc: Discrete,
    d: Vector3<f64>,
    z_ref: Vector3<f64>,
    omega_ref: Vector3<f64>,
    /// A and B: `u = m_att (Z_ref − Z_free)`.
    m_att: Matrix3<f64>,
    /// C: `u = gain y`.
    gain: Matrix3x6<f64>,
}

impl ControlLaw {
    /// The law for `p.controller` with the nominal inertia `p.spacecraft.nominal_inertia_kgm2`.
    pub fn new(p: &Params) -> Self {
        let c = &p.controller;
        let w0 = p.orbit.w0_rps();
        let dt = c.period_s;
        let disc = Discrete::new(w0, dt);
        let i_nom = Matrix3::from_diagonal(&Vector3::from(p.spacecraft.nominal_inertia_kgm2));
        let k = i_nom.try_inverse().expect("validated positive inertia");
        let d = Vector3::new(0.0, w0, 0.0);
        let z_ref = Vector3::from(c.attitude_ref_deg) * DEG;
        let f1 = Matrix3::new(0.0, 0.0, -w0, 0.0, 0.0, 0.0, w0, 0.0, 0.0);
        let omega_ref = d - f1 * z_ref;
        let m_att = match c.law {
            Law::A => i_nom * disc.lambda_inv() * c.gain_scale,
            Law::B => i_nom * disc.gamma_inv() / dt,
            Law::C => Matrix3::zeros(),
        };
        let gain = if c.law == Law::C {
            let sw = c.rate_sigma_deg_s * DEG;
            let sz2 = c.rho * sw * sw * dt * dt;
            let mut s = SMatrix::<f64, 6, 3>::zeros();
            s.fixed_view_mut::<3, 3>(0, 0).copy_from(&(disc.lambda * k));
            s.fixed_view_mut::<3, 3>(3, 0).copy_from(&(k * dt));
            let w = Matrix6::from_diagonal(&Vector6::new(
                1.0 / sz2,
                1.0 / sz2,
                1.0 / sz2,
                1.0 / (sw * sw),
                1.0 / (sw * sw),
                1.0 / (sw * sw),
            ));
            let mut info = s.transpose() * w * s;
            if let Some(su) = c.torque_prior_sigma_nm {
                info += Matrix3::identity() / (su * su);
            }
            info.try_inverse().expect("S has full column rank") * s.transpose() * w
        } else {
            Matrix3x6::zeros()
        };
        Self {
            law: c.law,
            disc,
            d,
            z_ref,
            omega_ref,
            m_att,
            gain,
        }
    }

    /// Unsaturated body torque, N m, for the estimated angles `z_hat` (rad)
    /// and the calibrated rate `omega_cal` (rad/s).
    pub fn torque(&self, z_hat: &Vector3<f64>, omega_cal: &Vector3<f64>) -> Vector3<f64> {
        let z_free = self.disc.phi * z_hat + self.disc.gamma * (omega_cal - self.d);
        let e_att = self.z_ref - z_free;
        match self.law {
            Law::A | Law::B => self.m_att * e_att,
            Law::C => {
                let e_rate = self.omega_ref - omega_cal;
                let y = Vector6::new(
                    e_att[0], e_att[1], e_att[2], e_rate[0], e_rate[1], e_rate[2],
                );
                self.gain * y
            }
        }
    }

    /// The closed-loop transition of the kinematic model for a true control
    /// effectiveness `(1 + eps)·K`, on the state `[Z, ω − D]` with perfect
    /// knowledge (T7): `Z⁺ = Φ Z + Γ (ω − D) + Λ K_t u`, `ω⁺ = ω + K_t Δt u`.
    pub fn closed_loop(&self, k_nom: &Matrix3<f64>, eps: f64) -> Matrix6<f64> {
        // u = Lz Z + Lr (ω − D), by linearity about Z_ref = 0 (affine part is 0 there)
        let mut l = Matrix3x6::zeros();
        for j in 0..3 {
            let mut e = Vector3::zeros();
            e[j] = 1.0;
            let uz = self.torque(&e, &self.d) - self.torque(&Vector3::zeros(), &self.d);
            let ur = self.torque(&Vector3::zeros(), &(self.d + e))
                - self.torque(&Vector3::zeros(), &self.d);
            l.fixed_view_mut::<3, 1>(0, j).copy_from(&uz);
            l.fixed_view_mut::<3, 1>(0, 3 + j).copy_from(&ur);
        }
        let kt = k_nom * (1.0 + eps);
        let mut a = Matrix6::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.disc.phi);
        a.fixed_view_mut::<3, 3>(0, 3).copy_from(&self.disc.gamma);
        a.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&Matrix3::identity());
        let mut b = SMatrix::<f64, 6, 3>::zeros();
        b.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(self.disc.lambda * kt));
        b.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(kt * self.disc.dt_s));
        a + b * l
    }
}

/// The controller component: runs the law at its control instants, holds
/// nothing else. Commands zero torque until the estimate is initialised.
#[derive(Debug, Clone)]
pub struct ControllerModel {
    law: ControlLaw,
    instants: Instants,
    base_dt_s: f64,
    tau_max: f64,
    k_nom: Matrix3<f64>,
    averaging: bool,
    acc: Vector3<f64>,
    n_acc: u32,
    last_u: Vector3<f64>,
}

impl ControllerModel {
    pub fn new(p: &Params) -> Self {
        let i_nom = Matrix3::from_diagonal(&Vector3::from(p.spacecraft.nominal_inertia_kgm2));
        Self {
            law: ControlLaw::new(p),
            instants: Instants::new(crate::s_to_ns(p.controller.period_s)),
            base_dt_s: ns_to_s(p.base_step_ns()),
            tau_max: p.spacecraft.max_torque_nm,
            k_nom: i_nom.try_inverse().expect("validated positive inertia"),
            averaging: p.controller.gyro_averaging,
            acc: Vector3::zeros(),
            n_acc: 0,
            last_u: Vector3::zeros(),
        }
    }

    /// The law.
    pub fn law(&self) -> &ControlLaw {
        &self.law
    }

    /// `K = I_nom⁻¹`.
    pub fn k_nom(&self) -> &Matrix3<f64> {
        &self.k_nom
    }

    /// Control period, ns.
    pub fn period_ns(&self) -> u64 {
        self.instants.period_ns()
    }

    /// Whether `t_ns` is a control instant.
    pub fn is_control_instant(&mut self, t_ns: u64) -> bool {
        self.instants.is_instant(t_ns)
    }

    /// Feed every estimate; returns the command at control instants.
    pub fn on_estimate(&mut self, est: &Estimate) -> Option<TorqueCmd> {
        let rate = Vector3::from(est.rate_cal_b_rps);
        self.acc += rate;
        self.n_acc += 1;
        if !self.is_control_instant(est.t_ns) {
            return None;
        }
        let omega = if self.averaging && self.n_acc > 1 {
            // mean over the samples after the last control instant up to this
            // one, plus the ramp the held torque produced since that mean (§5.7)
            let dt = ns_to_s(self.period_ns());
            self.acc / self.n_acc as f64 + self.k_nom * self.last_u * (0.5 * (dt - self.base_dt_s))
        } else {
            rate
        };
        self.acc = Vector3::zeros();
        self.n_acc = 0;
        // safe mode: zero torque unless the estimate is usable
        let usable =
            est.angles_rad.iter().all(|x| x.is_finite()) && omega.iter().all(|x| x.is_finite());
        let ready = est.status & status::INITIALISED != 0 && usable;
        let unsat = if ready {
            self.law.torque(&Vector3::from(est.angles_rad), &omega)
        } else {
            Vector3::zeros()
        };
        let mut u = [0.0; 3];
        let mut sat = 0;
        for i in 0..3 {
            let v = unsat[i];
            u[i] = if v.is_finite() {
                v.clamp(-self.tau_max, self.tau_max)
            } else {
                0.0
            };
            if u[i] != v {
                sat |= 1 << i;
            }
        }
        self.last_u = Vector3::from(u);
        Some(TorqueCmd {
            k: est.k,
            t_ns: est.t_ns,
            torque_b_nm: u,
            torque_unsat_b_nm: unsat.into(),
            saturated: sat,
            status: if ready {
                0
            } else {
                crate::types::cmd_status::SAFE
            },
        })
    }
}

#[cfg(test)]
mod tests {
    //! T7 of method.md §10.2: closed-loop eigenvalues of the kinematic model.
    use super::*;

    fn spectral_radius(a: &Matrix6<f64>) -> f64 {
        a.complex_eigenvalues()
            .iter()
            .map(|c| c.norm())
            .fold(0.0, f64::max)
    }

    fn law(l: Law, rho: f64) -> ControllerModel {
        let mut p = Params::default();
        p.controller.law = l;
        p.controller.rho = rho;
        ControllerModel::new(&p)
    }

    #[test]
    fn law_c_is_robust_to_thirty_percent_effectiveness_error() {
        let c = law(Law::C, 1.0);
        let nominal = spectral_radius(&c.law().closed_loop(c.k_nom(), 0.0));
        // poles {0, (4ρ−1)/(4ρ+1)} = {0, 0.6} per axis
        assert!((nominal - 0.6).abs() < 1e-3, "nominal |λ| {nominal}");
        for eps in [-0.3, -0.15, 0.15, 0.3] {
            let r = spectral_radius(&c.law().closed_loop(c.k_nom(), eps));
            assert!(r <= 0.645 + 1e-3, "eps {eps}: |λ| {r}");
        }
    }

    /// The law is affine in the estimate: about a non-zero attitude
    /// reference its closed loop is the same linear map as about zero (the
    /// linearisation subtracts the affine part, which is 0 only at
    /// Z_ref = 0). And law C's poles do not depend on the control period:
    /// {0, 0.6} at Δt = 2 s as at 1 s.
    #[test]
    fn the_closed_loop_is_the_same_about_any_reference_and_period() {
        for l in [Law::A, Law::B, Law::C] {
            let mut p = Params::default();
            p.controller.law = l;
            let zero = ControllerModel::new(&p);
            p.controller.attitude_ref_deg = [5.0, -3.0, 2.0];
            let off = ControllerModel::new(&p);
            let a = zero.law().closed_loop(zero.k_nom(), 0.1);
            let b = off.law().closed_loop(off.k_nom(), 0.1);
            assert!((a - b).amax() <= 1e-9 * a.amax(), "{l:?}: {a} vs {b}");
        }
        let mut p = Params::default();
        p.controller.law = Law::C;
        p.controller.rho = 1.0;
        p.controller.period_s = 2.0;
        let c = ControllerModel::new(&p);
        let r = spectral_radius(&c.law().closed_loop(c.k_nom(), 0.0));
        assert!((r - 0.6).abs() < 1e-3, "Δt = 2 s: |λ| {r}");
    }

    #[test]
    fn law_b_has_modulus_0707() {
        let c = law(Law::B, 1.0);
        let r = spectral_radius(&c.law().closed_loop(c.k_nom(), 0.0));
        assert!((r - 0.5f64.sqrt()).abs() < 1e-3, "|λ| {r}");
        for eps in [-0.3, 0.3] {
            assert!(spectral_radius(&c.law().closed_loop(c.k_nom(), eps)) <= 0.9);
        }
    }

    #[test]
    fn law_a_is_marginal_and_unstable_for_a_lighter_body() {
        let c = law(Law::A, 1.0);
        let r = spectral_radius(&c.law().closed_loop(c.k_nom(), 0.0));
        assert!((r - 1.0).abs() < 1e-3, "|λ| {r}");
        // +30 % effectiveness (true inertia below nominal): |λ| = 2.05
        let r = spectral_radius(&c.law().closed_loop(c.k_nom(), 0.3));
        assert!((r - 2.05).abs() < 0.02, "|λ| {r}");
    }

    #[test]
    fn law_c_reduces_to_the_per_axis_formula() {
        let c = law(Law::C, 1.0);
        let (th, r) = (0.01, 1e-4);
        let d = Vector3::new(0.0, Params::default().orbit.w0_rps(), 0.0);
        let u = c.law().torque(
            &Vector3::new(0.0, th, 0.0),
            &(d + Vector3::new(0.0, r, 0.0)),
        );
        let rho = 1.0;
        let expect = -30.0 * (th + (1.0 + 2.0 * rho) * r) / (0.5 + 2.0 * rho);
        assert!(
            (u[1] - expect).abs() < 1e-9 * expect.abs(),
            "{} vs {expect}",
            u[1]
        );
    }
}
