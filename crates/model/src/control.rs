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
    /// `F1` of eq. (5): `Ż = ω − D + F1 Z`.
    f1: Matrix3<f64>,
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
            f1,
            m_att,
            gain,
        }
    }

    /// Unsaturated body torque, N m, for the estimated angles `z_hat` (rad)
    /// and the calibrated rate `omega_cal` (rad/s).
    pub fn torque(&self, z_hat: &Vector3<f64>, omega_cal: &Vector3<f64>) -> Vector3<f64> {
        self.torque_to(&self.z_ref, &self.omega_ref, z_hat, omega_cal)
    }

    /// The law with another target: `z_next` (rad) for the angles at the
    /// next control instant and `omega_next` (rad/s) for the rate (A and B
    /// use only `z_next`). [`Self::torque`] is this with `Z_ref` and
    /// `ω_ref = D − F1 Z_ref`.
    pub fn torque_to(
        &self,
        z_next: &Vector3<f64>,
        omega_next: &Vector3<f64>,
        z_hat: &Vector3<f64>,
        omega_cal: &Vector3<f64>,
    ) -> Vector3<f64> {
        let z_free = self.disc.phi * z_hat + self.disc.gamma * (omega_cal - self.d);
        let e_att = z_next - z_free;
        match self.law {
            Law::A | Law::B => self.m_att * e_att,
            Law::C => {
                let e_rate = omega_next - omega_cal;
                let y = Vector6::new(
                    e_att[0], e_att[1], e_att[2], e_rate[0], e_rate[1], e_rate[2],
                );
                self.gain * y
            }
        }
    }

    /// The reference attitude `Z_ref`, rad.
    pub fn z_ref(&self) -> &Vector3<f64> {
        &self.z_ref
    }

    /// The body rate, in B, rad/s, that holds the angles at `z` (rad)
    /// while they change at `z_dot` (rad/s): `D − F1 z + ż`, from the
    /// kinematics `Ż = ω − D + F1 Z` (method.md eqs. 5–7).
    pub fn rate_for(&self, z: &Vector3<f64>, z_dot: &Vector3<f64>) -> Vector3<f64> {
        self.d - self.f1 * z + z_dot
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

/// What the controller has seen of the estimate stream, to find a jump.
#[derive(Debug, Clone, Copy, Default)]
struct Seen {
    /// Step of the last estimate.
    k: Option<u64>,
    /// Its status bits.
    status: u32,
    /// Some estimate was initialised.
    initialised: bool,
}

impl Seen {
    /// Why the estimate `est` may have jumped from the last one, if it may:
    /// what never happens in a nominal run.
    fn jump(&mut self, est: &Estimate) -> Option<&'static str> {
        let st = est.status;
        let why = if st & status::INTEGRITY_ALARM != 0 {
            Some("integrity alarm")
        } else if st & status::GYRO_MISSING != 0 {
            Some("gyro samples missed")
        } else if st & status::INITIALISED != 0
            && self.status & status::INITIALISED == 0
            && self.initialised
        {
            Some("filter started again")
        } else if st & status::REACQUIRED != 0 {
            Some("a sensor back after an outage")
        } else if st & status::HORIZON_USED != 0 && self.status & status::HORIZON_STALE != 0 {
            Some("horizon used again after it went stale")
        } else {
            match self.k {
                Some(k0) if est.k > k0 + 1 => Some("estimates missed"),
                None if est.k > 0 => Some("controller started mid-run"),
                _ => None,
            }
        };
        self.k = Some(est.k);
        self.status = st;
        self.initialised |= st & status::INITIALISED != 0;
        why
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
    /// The bounded correction: on, its rate bound (rad/s), its time
    /// constant (s), the √P below which it may end (rad), whether it is
    /// engaged, and the stream seen.
    recovery_on: bool,
    recovery_rate_rps: Vector3<f64>,
    recovery_time_s: f64,
    recovery_sigma_rad: Vector3<f64>,
    recovery_max_rad: f64,
    recovering: bool,
    seen: Seen,
    /// Why the last correction began, and how many began.
    last_jump: Option<(u64, &'static str)>,
    jumps: u32,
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
            recovery_on: p.controller.recovery,
            recovery_rate_rps: Vector3::from(p.controller.recovery_rate_deg_s) * DEG,
            recovery_time_s: p.controller.recovery_time_s,
            recovery_sigma_rad: Vector3::from(p.controller.recovery_sigma_deg) * DEG,
            recovery_max_rad: p.controller.recovery_max_deg * DEG,
            recovering: false,
            seen: Seen::default(),
            last_jump: None,
            jumps: 0,
        }
    }

    /// Whether the bounded correction is engaged.
    pub fn recovering(&self) -> bool {
        self.recovering
    }

    /// The corrections begun so far, and the step and cause of the last.
    pub fn jumps(&self) -> (u32, Option<(u64, &'static str)>) {
        (self.jumps, self.last_jump)
    }

    /// The torque of the bounded correction at a control instant, or `None`
    /// in the nominal loop (the law then steers to `Z_ref`, as it always
    /// has: the nominal run does not change by a bit). Engaged, the law
    /// steers to `Z_next = Ẑ + ż Δt` at the rate `D − F1 Z_next + ż`, with
    /// `żᵢ = clamp((Z_refᵢ − Ẑᵢ)/τ, ±vᵢ)`: the attitude moves to `Z_ref` at
    /// most at `v`, and a jump `δ` of the estimate moves the body at most at
    /// `min(δ/τ, v)`. While an angle is farther than `recovery_max_deg` from
    /// `Z_ref`, the nominal law acts instead. It ends when every angle's √P is back below its bound
    /// and every angle is within one control period of `v` of `Z_ref`, so
    /// that the law's own correction of what is left is no faster than `v`.
    fn bounded(&mut self, est: &Estimate, omega: &Vector3<f64>) -> Option<Vector3<f64>> {
        if !self.recovering {
            return None;
        }
        let z_hat = Vector3::from(est.angles_rad);
        let dt = ns_to_s(self.period_ns());
        let to_go = self.law.z_ref() - z_hat;
        // an error the estimate is sure of (3√P below it), not a young
        // filter's guess: one restarted from its prior is off by more than
        // 0.5° for its first seconds
        if (0..3).any(|i| {
            to_go[i].abs() > self.recovery_max_rad
                && 3.0 * est.p_row_major[i * 7].sqrt() < to_go[i].abs()
        }) {
            // not a transient to smooth but an attitude to acquire (or a
            // loop that does not converge): the nominal law takes it, since
            // pointing comes first; the correction resumes inside the bound
            return None;
        }
        let settled = (0..3).all(|i| {
            est.p_row_major[i * 7].sqrt() <= self.recovery_sigma_rad[i]
                && to_go[i].abs() <= self.recovery_rate_rps[i] * dt
        });
        if settled && self.last_jump.is_none_or(|(k, _)| k != est.k) {
            self.recovering = false;
            return None;
        }
        let z_dot = Vector3::from_fn(|i, _| {
            let v = self.recovery_rate_rps[i];
            (to_go[i] / self.recovery_time_s).clamp(-v, v)
        });
        let z_next = z_hat + z_dot * dt;
        let rate = self.law.rate_for(&z_next, &z_dot);
        Some(self.law.torque_to(&z_next, &rate, &z_hat, omega))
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
        if let Some(why) = self.seen.jump(est)
            && self.recovery_on
        {
            self.recovering = true;
            self.last_jump = Some((est.k, why));
            self.jumps += 1;
        }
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
        let (unsat, recovering) = if ready {
            match self.bounded(est, &omega) {
                Some(u) => (u, true),
                None => (
                    self.law.torque(&Vector3::from(est.angles_rad), &omega),
                    false,
                ),
            }
        } else {
            (Vector3::zeros(), false)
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
            status: if !ready {
                crate::types::cmd_status::SAFE
            } else if recovering {
                crate::types::cmd_status::RECOVERY
            } else {
                0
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

    /// Each cause of a jump is named, the statuses of a nominal run name
    /// none, and a filter's first initialisation is not a restart.
    #[test]
    fn a_jump_is_named_by_its_cause_and_a_nominal_stream_has_none() {
        let est = |k: u64, st: u32| Estimate {
            k,
            status: st,
            ..Estimate::default()
        };
        let used = status::INITIALISED | status::HORIZON_USED;
        // nominal: not initialised, then initialised, every step, with the
        // horizon used and a sensor rejected now and then
        let mut seen = Seen::default();
        for (k, st) in [
            (0, 0),
            (1, status::INITIALISED),
            (2, used),
            (3, used | status::SUN_REJECTED),
            (4, used),
        ] {
            assert_eq!(seen.jump(&est(k, st)), None, "step {k}, status {st:#x}");
        }
        for (st, want) in [
            (used | status::INTEGRITY_ALARM, "integrity alarm"),
            (used | status::GYRO_MISSING, "gyro samples missed"),
            (used | status::REACQUIRED, "a sensor back after an outage"),
        ] {
            let mut s = seen;
            assert_eq!(s.jump(&est(5, st)), Some(want), "status {st:#x}");
            assert_eq!(s.jump(&est(6, used)), None, "after {want}");
        }
        // the horizon used again after it went stale, and not before
        let mut s = seen;
        assert_eq!(
            s.jump(&est(5, status::INITIALISED | status::HORIZON_STALE)),
            None
        );
        assert_eq!(
            s.jump(&est(6, used)),
            Some("horizon used again after it went stale")
        );
        // started again: initialised, not (twice), initialised
        let mut s = seen;
        assert_eq!(s.jump(&est(5, 0)), None);
        assert_eq!(s.jump(&est(6, 0)), None);
        assert_eq!(
            s.jump(&est(7, status::INITIALISED)),
            Some("filter started again")
        );
        // stale and still not used: no jump yet
        let mut s = seen;
        let stale = status::INITIALISED | status::HORIZON_STALE;
        assert_eq!(s.jump(&est(5, stale)), None);
        assert_eq!(s.jump(&est(6, stale)), None);
        assert_eq!(s.jump(&est(7, status::HORIZON_STALE)), None);
        // steps missed, and a controller that starts mid-run
        let mut s = seen;
        assert_eq!(s.jump(&est(7, used)), Some("estimates missed"));
        let mut s = Seen::default();
        assert_eq!(s.jump(&est(40, used)), Some("controller started mid-run"));
    }

    /// Commands at control instants only (Δt = 2 s over a 0.1 s base step:
    /// every 20th estimate); with gyro averaging the rate is the mean of the
    /// period's samples plus the ramp of the held torque, `K u (Δt − δt)/2`
    /// (method.md §5.7); saturated axes are clamped and flagged by their
    /// bit; a non-finite or uninitialised estimate gives zero torque in
    /// safe mode.
    #[test]
    fn commands_come_at_control_instants_with_the_averaged_rate_clamped_and_flagged() {
        let mut p = Params::default();
        p.controller.period_s = 2.0;
        p.controller.gyro_averaging = true;
        // the nominal law throughout (the steps missed below would engage
        // the bounded correction)
        p.controller.recovery = false;
        let base_ns = p.base_step_ns();
        assert_eq!(base_ns, 100_000_000, "the test's base step");
        let mut c = ControllerModel::new(&p);
        let law = c.law().clone();
        let z = Vector3::new(1e-3, -2e-3, 5e-4);
        let est = |k: u64, w: Vector3<f64>| Estimate {
            k,
            t_ns: k * base_ns,
            angles_rad: z.into(),
            rate_cal_b_rps: w.into(),
            status: status::INITIALISED,
            ..Estimate::default()
        };
        let rate = |k: u64| law.d + Vector3::new(1e-5, -2e-5, 3e-5) * (k % 7) as f64;
        let mut last_u = Vector3::zeros();
        let mut commands = 0;
        for k in 0..=60u64 {
            let cmd = c.on_estimate(&est(k, rate(k)));
            assert_eq!(cmd.is_some(), k % 20 == 0, "step {k}");
            let Some(cmd) = cmd else { continue };
            commands += 1;
            let omega = if k == 0 {
                rate(0)
            } else {
                let mean = (k - 19..=k).map(rate).sum::<Vector3<f64>>() / 20.0;
                mean + c.k_nom() * last_u * (0.5 * (2.0 - 0.1))
            };
            let want = law.torque(&z, &omega);
            for i in 0..3 {
                assert!(
                    (cmd.torque_unsat_b_nm[i] - want[i]).abs() <= 1e-12 * want[i].abs(),
                    "step {k} axis {i}: {} vs {}",
                    cmd.torque_unsat_b_nm[i],
                    want[i]
                );
            }
            assert_eq!(cmd.status, 0);
            last_u = Vector3::from(cmd.torque_b_nm);
        }
        assert_eq!(commands, 4);
        // one sample since the last instant (the period's others lost, in
        // realtime): the rate is that sample, with no ramp added
        let k = 80;
        let cmd = c.on_estimate(&est(k, rate(k))).expect("an instant");
        assert_ne!(last_u, Vector3::zeros());
        assert_eq!(
            Vector3::from(cmd.torque_unsat_b_nm),
            law.torque(&z, &rate(k))
        );
        // without averaging, the rate of the instant itself
        p.controller.gyro_averaging = false;
        let mut c = ControllerModel::new(&p);
        for k in 0..=20u64 {
            if let Some(cmd) = c.on_estimate(&est(k, rate(k))) {
                let want = law.torque(&z, &rate(k));
                assert_eq!(Vector3::from(cmd.torque_unsat_b_nm), want, "step {k}");
            }
        }
        p.controller.gyro_averaging = true;
        // saturation: roll far off, the other axes at rest
        let tau = p.spacecraft.max_torque_nm;
        let mut c = ControllerModel::new(&p);
        let mut e = est(0, law.d);
        e.angles_rad = [0.3, 0.0, 0.0];
        let cmd = c.on_estimate(&e).expect("an instant");
        assert!(cmd.torque_unsat_b_nm[0].abs() > tau, "{cmd:?}");
        assert_eq!(cmd.torque_b_nm[0], tau * cmd.torque_unsat_b_nm[0].signum());
        assert_eq!(cmd.saturated, 0b001, "{cmd:?}");
        let mut e = est(20, law.d);
        e.angles_rad = [0.0, 0.0, -0.3];
        let cmd = c.on_estimate(&e).expect("an instant");
        assert_eq!(cmd.saturated, 0b100, "{cmd:?}");
        // safe mode
        for (what, angles, st) in [
            ("NaN", [0.0, f64::NAN, 0.0], status::INITIALISED),
            ("uninitialised", [1e-3, 0.0, 0.0], 0),
        ] {
            let mut c = ControllerModel::new(&p);
            let mut e = est(0, law.d);
            e.angles_rad = angles;
            e.status = st;
            let cmd = c.on_estimate(&e).expect("an instant");
            assert_eq!(cmd.torque_b_nm, [0.0; 3], "{what}");
            assert_eq!(cmd.status, crate::types::cmd_status::SAFE, "{what}");
            assert_eq!(cmd.saturated, 0, "{what}");
        }
    }

    /// The bounded correction at Δt = 2 s, engaged: it steers to `Z_next =
    /// Ẑ + ż Δt` at the rate `D − F1 Z_next + ż` with `ż = clamp((Z_ref −
    /// Ẑ)/τ, ±v)`; it gives way to the nominal law for an error beyond
    /// `recovery_max_deg` that the estimate is sure of (3√P below it), and
    /// not for one it is not; it ends when every √P is back within its bound
    /// and every angle is within v Δt of Z_ref, and not before.
    #[test]
    fn the_bounded_correction_steers_at_a_bounded_rate_and_ends_when_settled() {
        let mut p = Params::default();
        p.controller.period_s = 2.0;
        let mut c = ControllerModel::new(&p);
        let law = c.law().clone();
        let (v, tau_s, dt) = (
            Vector3::from(p.controller.recovery_rate_deg_s) * DEG,
            p.controller.recovery_time_s,
            2.0,
        );
        // the angles' variances differ from axis to axis (pitch's is `var`,
        // roll's and yaw's below it), and the drifts' are far larger
        let est = |z: Vector3<f64>, var: f64| {
            let mut e = Estimate {
                angles_rad: z.into(),
                rate_cal_b_rps: law.d.into(),
                status: status::INITIALISED,
                ..Estimate::default()
            };
            for (i, scale) in [0.5, 1.0, 0.25, 1e6, 1e6, 1e6].iter().enumerate() {
                e.p_row_major[i * 7] = var * scale;
            }
            e
        };
        let omega = law.d + Vector3::new(1e-6, 0.0, -1e-6);
        let sure = (0.001 * DEG).powi(2);
        // a small error, one axis beyond v τ (clamped) and one inside
        let z_hat = Vector3::new(0.1, -0.01, 0.0) * DEG;
        c.recovering = true;
        let u = c.bounded(&est(z_hat, sure), &omega).expect("engaged");
        let z_dot = Vector3::from_fn(|i, _| ((-z_hat[i]) / tau_s).clamp(-v[i], v[i]));
        assert_eq!(z_dot[0], -v[0], "roll is clamped");
        assert!(z_dot[1].abs() < v[1], "pitch is not");
        let z_next = z_hat + z_dot * dt;
        let want = law.torque_to(&z_next, &law.rate_for(&z_next, &z_dot), &z_hat, &omega);
        assert!((u - want).amax() <= 1e-12 * want.amax(), "{u} vs {want}");
        assert!(c.recovering());
        // beyond recovery_max_deg (0.5°): the nominal law if the estimate is
        // sure of it, the correction if it is not
        let far = Vector3::new(0.0, 0.8, 0.0) * DEG;
        assert!(c.bounded(&est(far, sure), &omega).is_none());
        assert!(c.recovering(), "the correction resumes inside the bound");
        let unsure = (0.3 * DEG).powi(2);
        assert!(c.bounded(&est(far, unsure), &omega).is_some());
        // the bounds themselves: exactly recovery_max_deg away is not beyond
        // it, and an error exactly 3√P is not one the estimate is sure of
        let max = p.controller.recovery_max_deg * DEG;
        let at_max = Vector3::new(0.0, -max, 0.0);
        assert!(c.bounded(&est(at_max, sure), &omega).is_some());
        let sigma = 0.2 * DEG;
        let three = Vector3::new(0.0, -(3.0 * sigma), 0.0);
        assert!(3.0 * sigma > max);
        assert!(c.bounded(&est(three, sigma * sigma), &omega).is_some());
        // settled: √P within its bound and the angles within v Δt
        let near = v * (0.9 * dt);
        let settled_var = (0.5 * p.controller.recovery_sigma_deg[0] * DEG).powi(2);
        assert!(
            c.bounded(&est(near, unsure), &omega).is_some(),
            "√P too large"
        );
        let mut yaw_unsure = est(near, settled_var);
        yaw_unsure.p_row_major[14] = unsure;
        assert!(
            c.bounded(&yaw_unsure, &omega).is_some(),
            "yaw's √P too large"
        );
        assert!(
            c.bounded(&est(v * (1.1 * dt), settled_var), &omega)
                .is_some(),
            "still more than v Δt to go"
        );
        assert!(c.recovering());
        assert!(c.bounded(&est(near, settled_var), &omega).is_none());
        assert!(!c.recovering(), "ended");
        assert!(c.bounded(&est(z_hat, sure), &omega).is_none(), "off");
        // each event begins a correction, and is counted
        let mut c = ControllerModel::new(&p);
        for k in [0, 20, 40] {
            let mut e = est(z_hat, sure);
            e.k = k;
            e.t_ns = k * p.base_step_ns();
            e.status |= if k == 0 { 0 } else { status::INTEGRITY_ALARM };
            c.on_estimate(&e);
        }
        assert_eq!(c.jumps().0, 2, "{:?}", c.jumps());
    }

    /// An estimate for the kinematic runs below: the angles, the rate, the
    /// angles' variance and the status bits at step `k` (one per second).
    fn estimate(k: u64, z: Vector3<f64>, w: Vector3<f64>, var_rad2: f64, st: u32) -> Estimate {
        let mut p = [0.0; 36];
        for i in 0..6 {
            p[i * 7] = var_rad2;
        }
        Estimate {
            k,
            t_ns: k * 1_000_000_000,
            angles_rad: z.into(),
            rate_cal_b_rps: w.into(),
            p_row_major: p,
            status: st,
            ..Estimate::default()
        }
    }

    /// The kinematic loop of method.md eqs. (5)–(7), perfect rate knowledge:
    /// the body starts `delta` (rad) off Z_ref, the estimate says it is at
    /// Z_ref (the filter does not know) until step 100, where it learns the
    /// truth at once, with an integrity alarm and √P from 0.05° back to
    /// 0.005° over 30 s. Returns the largest |Ż| per axis (rad/s) from step
    /// 100 on, the angles at the end, whether the correction was still
    /// engaged at the end and the steps that carried RECOVERY.
    fn jump_run(recovery: bool, delta: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, bool, u32) {
        let mut p = Params::default();
        p.controller.recovery = recovery;
        let mut c = ControllerModel::new(&p);
        let law = c.law().clone();
        let (phi, gamma, lambda, dt) =
            (law.disc.phi, law.disc.gamma, law.disc.lambda, law.disc.dt_s);
        let k_nom = *c.k_nom();
        let (mut z, mut w) = (delta, law.d);
        let mut fastest = Vector3::zeros();
        let mut flagged = 0;
        for k in 0..800u64 {
            let (seen, var, st) = if k < 100 {
                (z - delta, (0.005 * DEG).powi(2), status::INITIALISED)
            } else {
                let s = (0.05 - 0.045 * ((k - 100) as f64 / 30.0).min(1.0)) * DEG;
                let alarm = if k == 100 { status::INTEGRITY_ALARM } else { 0 };
                (z, s * s, status::INITIALISED | alarm)
            };
            let cmd = c
                .on_estimate(&estimate(k, seen, w, var, st))
                .expect("every step is a control instant");
            if cmd.status & crate::types::cmd_status::RECOVERY != 0 {
                flagged += 1;
            }
            let u = Vector3::from(cmd.torque_b_nm);
            let z1 = phi * z + gamma * (w - law.d) + lambda * k_nom * u;
            w += k_nom * u * dt;
            if k >= 100 {
                fastest = fastest.zip_map(&((z1 - z) / dt), |a: f64, b: f64| a.max(b.abs()));
            }
            z = z1;
        }
        (fastest, z, c.recovering(), flagged)
    }

    /// Issue 33, point 1: the estimate jumps by 0.13° on roll (the bias
    /// step's correction) and 0.05° on yaw. With the bounded correction the
    /// body never turns faster than its rate bound v (+10 % for the law's
    /// transient as ż starts and stops), and is back at Z_ref within
    /// 0.002° by the end, the correction over; without it, the nominal law
    /// turns the jump into a rate of about δ/Δt, more than 10 v on roll.
    #[test]
    fn an_estimate_jump_turns_the_body_no_faster_than_the_bound() {
        let delta = Vector3::new(0.13, -0.02, 0.05) * DEG;
        let v = Vector3::from(Params::default().controller.recovery_rate_deg_s) * DEG;
        let (fast, end, engaged, flagged) = jump_run(true, delta);
        let (fast0, _, _, flagged0) = jump_run(false, delta);
        let deg =
            |x: Vector3<f64>| format!("{:.2e}/{:.2e}/{:.2e}", x[0] / DEG, x[1] / DEG, x[2] / DEG);
        println!(
            "largest |Ż| {} deg/s (v {}), {flagged} steps with RECOVERY, end {} deg; without: {} deg/s",
            deg(fast),
            deg(v),
            deg(end),
            deg(fast0)
        );
        for i in 0..3 {
            assert!(
                fast[i] <= 1.1 * v[i],
                "axis {i}: {} deg/s against v {} deg/s",
                fast[i] / DEG,
                v[i] / DEG
            );
            assert!(
                end[i].abs() <= 0.002 * DEG,
                "axis {i}: {} deg at the end",
                end[i] / DEG
            );
        }
        assert!(!engaged, "still engaged at the end");
        // the roll error closes at v, then with τ: about 127 s (controller.md)
        assert!(
            (100..=250).contains(&flagged),
            "{flagged} steps with RECOVERY"
        );
        assert!(
            fast0[0] >= 10.0 * v[0],
            "without it: {} deg/s",
            fast0[0] / DEG
        );
        assert_eq!(flagged0, 0);
    }

    /// Without an event, the controller's command is the law's, bit for
    /// bit, and carries no RECOVERY: an eclipse exit (SUN_STALE, then
    /// SUN_USED) is not an event. Each event, fed alone into that stream,
    /// engages the correction at the next control instant.
    #[test]
    fn only_an_event_engages_the_correction_and_each_does() {
        let law = ControllerModel::new(&Params::default()).law().clone();
        let z = |k: u64| {
            Vector3::new(
                1e-4 * (k as f64 * 0.7).sin(),
                -2e-4,
                3e-4 * (k as f64 * 0.3).cos(),
            )
        };
        let w = |k: u64| law.d + Vector3::new(1e-6 * (k as f64).cos(), 0.0, -1e-6);
        let stream = |k: u64| {
            let eclipse = (40..60).contains(&k);
            let st = status::INITIALISED
                | status::HORIZON_USED
                | if eclipse {
                    status::SUN_STALE
                } else {
                    status::SUN_USED
                };
            estimate(k, z(k), w(k), 1e-10, st)
        };
        let mut c = ControllerModel::new(&Params::default());
        for k in 0..100 {
            let cmd = c.on_estimate(&stream(k)).expect("control instant");
            assert_eq!(cmd.status, 0, "step {k}");
            let want = law.torque(&z(k), &w(k)).map(|u| u.clamp(-0.05, 0.05));
            assert_eq!(Vector3::from(cmd.torque_b_nm), want, "step {k}");
        }
        type Change = fn(&mut Estimate);
        let events: [(&str, u64, Change); 6] = [
            ("integrity alarm", 50, |e| {
                e.status |= status::INTEGRITY_ALARM
            }),
            ("gyro missed", 50, |e| e.status |= status::GYRO_MISSING),
            ("sensor back", 50, |e| e.status |= status::REACQUIRED),
            ("filter started again", 50, |e| {
                e.status &= !status::INITIALISED
            }),
            ("estimates missed", 50, |e| e.k += 1),
            ("horizon stale", 50, |e| e.status |= status::HORIZON_STALE),
        ];
        for (what, at, change) in events {
            let mut c = ControllerModel::new(&Params::default());
            let mut engaged = None;
            let mut skip = 0;
            for k in 0..100 {
                let mut e = stream(k + skip);
                if k == at {
                    change(&mut e);
                    skip = e.k - k;
                }
                let cmd = c.on_estimate(&e).expect("control instant");
                if cmd.status & crate::types::cmd_status::RECOVERY != 0 {
                    engaged.get_or_insert(k);
                }
            }
            let want = if what == "filter started again" || what == "horizon stale" {
                at + 1
            } else {
                at
            };
            assert_eq!(engaged, Some(want), "{what}: {:?}", c.jumps());
        }
        // a controller that starts mid-run
        let mut c = ControllerModel::new(&Params::default());
        let cmd = c.on_estimate(&stream(30)).expect("control instant");
        assert_ne!(cmd.status & crate::types::cmd_status::RECOVERY, 0);
        assert_eq!(c.jumps().1, Some((30, "controller started mid-run")));
    }
}
