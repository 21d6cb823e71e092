//! Truth dynamics: rigid body with three reaction wheels on the body axes,
//! gravity gradient, environmental torques, circular orbit, Sun and eclipse.
//!
//! State: `q_bi` (no small-angle approximation), `ω_BI_B`, wheel momenta `h`
//! (absolute axial momenta). Dynamics (method.md §6):
//! `I ω̇ = N_e + u − ω × (I ω + h)`, `ḣ = −u`, `q̇_bi = −½ (0, ω) ⊗ q_bi`,
//! integrated by RK4 at the base step (optionally sub-stepped), the
//! quaternion renormalised after each step.

use nalgebra::{Matrix3, Vector3};
use rand_distr::{Distribution, Uniform};

use crate::params::{Params, R_EARTH_M};
use crate::rng::Stream;
use crate::rot::{self, Quat};
use crate::types::Truth;
use crate::{DEG, ns_to_s};

/// Why an applied command differs from the commanded one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Limits {
    /// Bit i: axis i clamped to the torque limit.
    pub torque_clamped: u32,
    /// Bit i: axis i zeroed because its wheel is at the momentum limit.
    pub momentum_limited: u32,
    /// Bit i: axis i zeroed because the command was not a finite number.
    pub not_finite: u32,
}

/// Everything the plant integrates with, resolved from the scenario, and its
/// state at the current step: what a plant written elsewhere (in C,
/// `atitude_plant_params` of crates/ffi) needs to do the same IEEE
/// operations as [`PlantModel::step`] and [`PlantModel::truth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSettings {
    /// Orbit rate w0, rad/s.
    pub w0_rps: f64,
    /// The base step, ns.
    pub step_ns: u64,
    /// RK4 sub-steps per base step.
    pub substeps: u32,
    /// Gravity gradient modelled.
    pub gravity_gradient: bool,
    /// `3 w0²`, rad²/s².
    pub gg_gain_rps2: f64,
    /// True inertia, row by row, kg m².
    pub inertia_kgm2: [[f64; 3]; 3],
    /// Its inverse, row by row, 1/(kg m²).
    pub inertia_inv_per_kgm2: [[f64; 3]; 3],
    /// Constant environmental torque, in B, N m.
    pub dist_const_b_nm: [f64; 3],
    /// Amplitude of the orbit-periodic environmental torque, N m.
    pub dist_amp_nm: f64,
    /// Torque limit per wheel, N m.
    pub max_torque_nm: f64,
    /// Momentum limit per wheel, N m s.
    pub max_momentum_nms: f64,
    /// Unit vector to the Sun, in I.
    pub sun_i: [f64; 3],
    /// Eclipses modelled.
    pub eclipse: bool,
    /// `R_earth / r`: the sine of the shadow cone's half-angle.
    pub shadow_sin: f64,
    /// Attitude at the current step.
    pub q_bi: Quat,
    /// Body rate relative to I at the current step, in B, rad/s.
    pub omega_bi_b_rps: [f64; 3],
    /// Wheel momenta at the current step, in B, N m s.
    pub h_wheel_b_nms: [f64; 3],
}

/// The truth plant.
#[derive(Debug, Clone)]
pub struct PlantModel {
    w0: f64,
    inertia: Matrix3<f64>,
    inertia_inv: Matrix3<f64>,
    step_ns: u64,
    substeps: u32,
    gg: bool,
    /// `3 w0²`, the gravity-gradient gain, rad²/s².
    gg_gain: f64,
    dist_const: Vector3<f64>,
    dist_amp: f64,
    tau_max: f64,
    h_max: f64,
    sun_i: Vector3<f64>,
    eclipse: bool,
    shadow_sin: f64,
    k: u64,
    /// `(sin, cos)` of `w0·t_k`, carried from step to step.
    sc_now: (f64, f64),
    q_bi: Quat,
    omega: Vector3<f64>,
    h: Vector3<f64>,
    applied: Vector3<f64>,
}

#[derive(Clone, Copy)]
struct State {
    q: Quat,
    w: Vector3<f64>,
    h: Vector3<f64>,
}

impl PlantModel {
    /// A plant at step 0. Initial attitude and rates are drawn from `rng`
    /// unless fixed in `p.initial`.
    pub fn new(p: &Params, rng: &mut Stream) -> Self {
        let w0 = p.orbit.w0_rps();
        let inertia =
            Matrix3::from_fn(|r, c| p.spacecraft.inertia_kgm2[r][c]) * p.spacecraft.inertia_scale;
        let a_max = p.initial.angle_max_deg * DEG;
        let r_max = p.initial.rate_max_deg_s * DEG;
        let mut draw = |m: f64| -> [f64; 3] {
            if m == 0.0 {
                return [0.0; 3];
            }
            let u = Uniform::new_inclusive(-m, m).expect("finite, validated bound");
            [u.sample(rng), u.sample(rng), u.sample(rng)]
        };
        let angles = draw(a_max);
        let rates = draw(r_max);
        let angles = p
            .initial
            .angles_deg
            .map(|a| a.map(|x| x * DEG))
            .unwrap_or(angles);
        let rates = p
            .initial
            .rates_deg_s
            .map(|a| a.map(|x| x * DEG))
            .unwrap_or(rates);
        let phi = p.sun.sun_phase_deg * DEG;
        let r = p.orbit.radius_m();
        let mut plant = Self {
            w0,
            inertia,
            inertia_inv: inertia.try_inverse().expect("validated positive definite"),
            step_ns: p.base_step_ns(),
            substeps: p.plant.substeps,
            gg: p.disturbance.gravity_gradient,
            gg_gain: 3.0 * w0 * w0,
            dist_const: Vector3::from(p.disturbance.constant_nm) * p.disturbance.scale,
            dist_amp: p.disturbance.amplitude_nm * p.disturbance.scale,
            tau_max: p.spacecraft.max_torque_nm,
            h_max: p.spacecraft.max_momentum_nms,
            sun_i: Vector3::new(phi.sin(), 0.0, phi.cos()),
            eclipse: p.sun.eclipse,
            shadow_sin: R_EARTH_M / r,
            k: 0,
            sc_now: (0.0, 1.0),
            q_bi: [1.0, 0.0, 0.0, 0.0],
            omega: Vector3::zeros(),
            h: Vector3::from(p.initial.wheel_momentum_nms),
            applied: Vector3::zeros(),
        };
        plant.set_orbit_relative(&angles, &rates);
        plant
    }

    /// Set the attitude from small angles of B relative to O (as a rotation
    /// vector: `R_BO = exp(−[a×])`) and the rate relative to O, at the current time.
    pub fn set_orbit_relative(&mut self, angles_rad: &[f64; 3], omega_bo_b_rps: &[f64; 3]) {
        let a = Vector3::from(*angles_rad);
        let r_bo = rot::rotvec_to_dcm(&(-a));
        let t = ns_to_s(self.t_ns());
        let r_bi = r_bo * rot::r_io(self.w0 * t).transpose();
        self.q_bi = rot::dcm_to_quat(&r_bi);
        self.omega = Vector3::from(*omega_bo_b_rps) + r_bo * Vector3::new(0.0, self.w0, 0.0);
    }

    /// Set the inertial state directly (validation runs).
    pub fn set_inertial(&mut self, q_bi: Quat, omega_bi_b_rps: [f64; 3], h_wheel_b_nms: [f64; 3]) {
        self.q_bi = rot::quat_normalize(&q_bi);
        self.omega = Vector3::from(omega_bi_b_rps);
        self.h = Vector3::from(h_wheel_b_nms);
    }

    /// What the plant integrates with, and its state now.
    pub fn settings(&self) -> PlantSettings {
        let rows = |m: &Matrix3<f64>| std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]));
        PlantSettings {
            w0_rps: self.w0,
            step_ns: self.step_ns,
            substeps: self.substeps,
            gravity_gradient: self.gg,
            gg_gain_rps2: self.gg_gain,
            inertia_kgm2: rows(&self.inertia),
            inertia_inv_per_kgm2: rows(&self.inertia_inv),
            dist_const_b_nm: self.dist_const.into(),
            dist_amp_nm: self.dist_amp,
            max_torque_nm: self.tau_max,
            max_momentum_nms: self.h_max,
            sun_i: self.sun_i.into(),
            eclipse: self.eclipse,
            shadow_sin: self.shadow_sin,
            q_bi: self.q_bi,
            omega_bi_b_rps: self.omega.into(),
            h_wheel_b_nms: self.h.into(),
        }
    }

    /// Orbit rate, rad/s.
    pub fn w0_rps(&self) -> f64 {
        self.w0
    }

    /// Base step index.
    pub fn k(&self) -> u64 {
        self.k
    }

    /// Simulated time, ns.
    pub fn t_ns(&self) -> u64 {
        self.k * self.step_ns
    }

    /// True inertia, kg m².
    pub fn inertia(&self) -> &Matrix3<f64> {
        &self.inertia
    }

    /// Environmental torque (without gravity gradient) in B at time `t_s`,
    /// given `(sin, cos)` of `w0·t`.
    #[inline]
    fn env_torque(&self, s: f64, c: f64) -> Vector3<f64> {
        let a = self.dist_amp;
        self.dist_const + Vector3::new(a * s, a * 2.0 * s * c, a * c)
    }

    /// The radial (zenith) unit vector in B for `(sin, cos)` of `w0·t`:
    /// `R_BI·(sin, 0, cos)`.
    #[inline]
    fn zenith_b(q: &Quat, s: f64, c: f64) -> Vector3<f64> {
        let [w, x, y, z] = *q;
        let col0 = Vector3::new(
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + w * z),
            2.0 * (x * z - w * y),
        );
        let col2 = Vector3::new(
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            1.0 - 2.0 * (x * x + y * y),
        );
        col0 * s + col2 * c
    }

    /// `M v` written out, in nalgebra's order of summation (so the same
    /// bits as `Matrix3 * Vector3`), without its generic loop.
    #[inline(always)]
    fn mv(m: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(
            m[(0, 0)] * v.x + m[(0, 1)] * v.y + m[(0, 2)] * v.z,
            m[(1, 0)] * v.x + m[(1, 1)] * v.y + m[(1, 2)] * v.z,
            m[(2, 0)] * v.x + m[(2, 1)] * v.y + m[(2, 2)] * v.z,
        )
    }

    #[inline(always)]
    fn deriv(&self, st: &State, u: &Vector3<f64>, env: &Vector3<f64>, sc: (f64, f64)) -> State {
        let mut torque = env + u;
        if self.gg {
            let n = Self::zenith_b(&st.q, sc.0, sc.1);
            torque += self.gg_gain * n.cross(&Self::mv(&self.inertia, &n));
        }
        let hb = Self::mv(&self.inertia, &st.w) + st.h;
        let wdot = Self::mv(&self.inertia_inv, &(torque - st.w.cross(&hb)));
        // q̇ = −½ (0, ω) ⊗ q, the product written without its zero terms
        let (w, q) = (&st.w, &st.q);
        State {
            q: [
                -0.5 * (-(w.x * q[1]) - w.y * q[2] - w.z * q[3]),
                -0.5 * (w.x * q[0] + w.y * q[3] - w.z * q[2]),
                -0.5 * (-(w.x * q[3]) + w.y * q[0] + w.z * q[1]),
                -0.5 * (w.x * q[2] - w.y * q[1] + w.z * q[0]),
            ],
            w: wdot,
            h: -u,
        }
    }

    #[inline]
    fn axpy(st: &State, d: &State, a: f64) -> State {
        State {
            q: [
                st.q[0] + a * d.q[0],
                st.q[1] + a * d.q[1],
                st.q[2] + a * d.q[2],
                st.q[3] + a * d.q[3],
            ],
            w: st.w + d.w * a,
            h: st.h + d.h * a,
        }
    }

    /// Apply the actuator limits to a commanded body torque: clamp to
    /// ±τ_max; zero an axis whose wheel is at ±h_max when the command would
    /// increase |h| (u = −ḣ); zero a non-finite command.
    pub fn limit(&self, cmd_b_nm: &[f64; 3]) -> ([f64; 3], Limits) {
        let mut out = [0.0; 3];
        let mut lim = Limits::default();
        for i in 0..3 {
            let u = cmd_b_nm[i];
            if !u.is_finite() {
                lim.not_finite |= 1 << i;
                continue;
            }
            let mut v = u.clamp(-self.tau_max, self.tau_max);
            if v != u {
                lim.torque_clamped |= 1 << i;
            }
            if self.h[i].abs() >= self.h_max && self.h[i] * v < 0.0 {
                v = 0.0;
                lim.momentum_limited |= 1 << i;
            }
            out[i] = v;
        }
        (out, lim)
    }

    /// Advance one base step from `t_k` to `t_{k+1}` holding the body torque
    /// `cmd_b_nm` (after [`PlantModel::limit`]).
    pub fn step(&mut self, cmd_b_nm: &[f64; 3]) -> Limits {
        let (u, lim) = self.limit(cmd_b_nm);
        let u = Vector3::from(u);
        let n = self.substeps as u64;
        let t0_ns = self.t_ns();
        let sub_ns = self.step_ns / n;
        let h = ns_to_s(sub_ns);
        let mut st = State {
            q: self.q_bi,
            w: self.omega,
            h: self.h,
        };
        let mut sc0 = self.sc_now;
        for j in 0..n {
            let tb = ns_to_s(t0_ns + (j + 1) * sub_ns);
            let sc1 = (self.w0 * tb).sin_cos();
            // the mid-step angle bisects the two ends (exact to round-off for
            // steps below half an orbit), which saves a sin_cos per step
            let (ms, mc) = (sc0.0 + sc1.0, sc0.1 + sc1.1);
            let inv = 1.0 / (ms * ms + mc * mc).sqrt();
            let scm = (ms * inv, mc * inv);
            let e0 = self.env_torque(sc0.0, sc0.1);
            let em = self.env_torque(scm.0, scm.1);
            let e1 = self.env_torque(sc1.0, sc1.1);
            let k1 = self.deriv(&st, &u, &e0, sc0);
            let k2 = self.deriv(&Self::axpy(&st, &k1, 0.5 * h), &u, &em, scm);
            let k3 = self.deriv(&Self::axpy(&st, &k2, 0.5 * h), &u, &em, scm);
            let k4 = self.deriv(&Self::axpy(&st, &k3, h), &u, &e1, sc1);
            let h6 = h / 6.0;
            for i in 0..4 {
                st.q[i] += h6 * (k1.q[i] + 2.0 * k2.q[i] + 2.0 * k3.q[i] + k4.q[i]);
            }
            st.w += (k1.w + 2.0 * k2.w + 2.0 * k3.w + k4.w) * h6;
            st.h -= u * h;
            st.q = rot::quat_normalize(&st.q);
            sc0 = sc1;
        }
        self.sc_now = sc0;
        self.q_bi = st.q;
        self.omega = st.w;
        self.h = st.h;
        self.applied = u;
        self.k += 1;
        lim
    }

    /// The truth sample at the current step.
    pub fn truth(&self) -> Truth {
        let (s, c) = self.sc_now;
        // R_BI by columns; R_BO = R_BI·R_IO with R_IO = [[c, 0, s], [0, 1, 0],
        // [−s, 0, c]], so R_BO's third column is the zenith in B
        let r_bi = rot::quat_to_dcm(&self.q_bi);
        let (b0, b1, b2) = (
            r_bi.column(0).into_owned(),
            r_bi.column(1).into_owned(),
            r_bi.column(2).into_owned(),
        );
        let o0 = b0 * c - b2 * s;
        let zen_b = b0 * s + b2 * c;
        let mut dist = self.env_torque(s, c);
        if self.gg {
            dist += self.gg_gain * zen_b.cross(&(self.inertia * zen_b));
        }
        let omega_bo = self.omega - b1 * self.w0;
        let sun_b = b0 * self.sun_i.x + b2 * self.sun_i.z;
        let zen_i = Vector3::new(s, 0.0, c);
        let cos_sun = zen_i.dot(&self.sun_i);
        let in_eclipse =
            self.eclipse && cos_sun < 0.0 && (1.0 - cos_sun * cos_sun).sqrt() < self.shadow_sin;
        // the antisymmetric part of R_BO (rot::small_angles)
        let angles_bo_rad = [
            0.5 * (zen_b.y - b1.z),
            0.5 * (o0.z - zen_b.x),
            0.5 * (b1.x - o0.y),
        ];
        Truth {
            k: self.k,
            t_ns: self.t_ns(),
            q_bi: self.q_bi,
            omega_bi_b_rps: self.omega.into(),
            omega_bo_b_rps: omega_bo.into(),
            angles_bo_rad,
            h_wheel_b_nms: self.h.into(),
            sun_b: sun_b.into(),
            in_eclipse,
            torque_dist_b_nm: dist.into(),
            torque_applied_b_nm: self.applied.into(),
        }
    }

    /// Total angular momentum in I, N m s: `R_IB (I ω + h)`.
    pub fn momentum_i_nms(&self) -> Vector3<f64> {
        let r_bi = rot::quat_to_dcm(&self.q_bi);
        r_bi.transpose() * (self.inertia * self.omega + self.h)
    }

    /// `½ ωᵀ I ω`, J: the energy integral of the torque-free gyrostat with
    /// constant wheel momenta (d/dt = ωᵀ(−ω × H) = 0).
    pub fn rotational_energy_j(&self) -> f64 {
        0.5 * self.omega.dot(&(self.inertia * self.omega))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    fn torque_free() -> Params {
        let mut p = Params::default();
        p.disturbance.gravity_gradient = false;
        p.disturbance.scale = 0.0;
        p
    }

    /// The settings a plant written elsewhere integrates with are this
    /// plant's, and its state is the state now.
    #[test]
    fn settings_are_the_plants_numbers_and_its_state_now() {
        let mut p = Params::default();
        p.sun.eclipse = true;
        p.plant.substeps = 3;
        let mut plant = PlantModel::new(&p, &mut stream(5, "plant"));
        plant.step(&[1e-4, -2e-4, 3e-4]);
        let s = plant.settings();
        let t = plant.truth();
        assert_eq!(s.step_ns, p.base_step_ns());
        assert_eq!(s.substeps, 3);
        assert!(s.gravity_gradient && s.eclipse);
        assert_eq!(s.w0_rps, p.orbit.w0_rps());
        assert_eq!(s.gg_gain_rps2, 3.0 * s.w0_rps * s.w0_rps);
        assert_eq!(s.max_torque_nm, p.spacecraft.max_torque_nm);
        assert_eq!(s.max_momentum_nms, p.spacecraft.max_momentum_nms);
        assert_eq!(s.shadow_sin, R_EARTH_M / p.orbit.radius_m());
        assert_eq!(
            s.dist_amp_nm,
            p.disturbance.amplitude_nm * p.disturbance.scale
        );
        for i in 0..3 {
            assert_eq!(
                s.dist_const_b_nm[i],
                p.disturbance.constant_nm[i] * p.disturbance.scale
            );
            for j in 0..3 {
                assert_eq!(s.inertia_kgm2[i][j], plant.inertia()[(i, j)]);
                // the inverse, row by row: I⁻¹ I = 1
                let one: f64 = (0..3)
                    .map(|k| s.inertia_inv_per_kgm2[i][k] * s.inertia_kgm2[k][j])
                    .sum();
                assert!((one - f64::from(u8::from(i == j))).abs() < 1e-12, "{one}");
            }
        }
        let phi = p.sun.sun_phase_deg * DEG;
        assert_eq!(s.sun_i, [phi.sin(), 0.0, phi.cos()]);
        assert_eq!(s.q_bi, t.q_bi);
        assert_eq!(s.omega_bi_b_rps, t.omega_bi_b_rps);
        assert_eq!(s.h_wheel_b_nms, t.h_wheel_b_nms);
        assert!(s.h_wheel_b_nms.iter().any(|h| *h != 0.0));
    }

    #[test]
    fn torque_free_gyrostat_conserves_momentum_and_energy_over_one_orbit() {
        let p = torque_free();
        let mut plant = PlantModel::new(&p, &mut stream(1, "plant"));
        // a tumbling body with spinning wheels, far from small angles
        plant.set_inertial(
            [0.8, 0.2, -0.5, 0.26],
            [0.02, -0.05, 0.03],
            [0.3, -0.2, 0.5],
        );
        let h0 = plant.momentum_i_nms();
        let e0 = plant.rotational_energy_j();
        let steps = (6180.0 * p.plant.rate_hz) as usize;
        for _ in 0..steps {
            plant.step(&[0.0; 3]);
        }
        let dh = (plant.momentum_i_nms() - h0).norm() / h0.norm();
        let de = (plant.rotational_energy_j() - e0).abs() / e0;
        assert!(dh < 1e-10, "momentum drift {dh:e}");
        assert!(de < 1e-10, "energy drift {de:e}");
    }

    #[test]
    fn open_loop_small_angle_rates_follow_kinematics() {
        // T2: with no torque, ȧ from the truth matches eqs. (1)–(3),
        // ȧx = ωx − w0·az, ȧy = ωy − w0, ȧz = ωz + w0·ax, each axis to a
        // share of that axis's own model rate (the neglected terms are
        // products of two small angles, or of an angle and a rate relative
        // to O). The rates relative to O are kept small beside the w0·a
        // couplings, so a model without a coupling, or with its sign
        // flipped, is off by more than the bound.
        let mut p = torque_free();
        p.initial.angles_deg = Some([2.0, -3.0, 2.5]);
        p.initial.rates_deg_s = Some([0.001, -0.002, 0.0015]);
        let mut plant = PlantModel::new(&p, &mut stream(1, "plant"));
        let w0 = plant.w0_rps();
        let dt = 0.1;
        let mut worst = [0.0f64; 3];
        for _ in 0..50 {
            let t0 = plant.truth();
            plant.step(&[0.0; 3]);
            let t1 = plant.truth();
            plant.step(&[0.0; 3]);
            let t2 = plant.truth();
            let a = t1.angles_bo_rad;
            let w = t1.omega_bi_b_rps;
            let model = [w[0] - w0 * a[2], w[1] - w0, w[2] + w0 * a[0]];
            for i in 0..3 {
                let adot = (t2.angles_bo_rad[i] - t0.angles_bo_rad[i]) / (2.0 * dt);
                let rel = (adot - model[i]).abs() / model[i].abs();
                worst[i] = worst[i].max(rel);
                assert!(
                    rel < 0.1,
                    "axis {i}: ȧ {adot:e} vs the model's {:e} ({:.1} % off)",
                    model[i],
                    100.0 * rel
                );
            }
            // the couplings are a large share of roll and yaw: without one
            // the model would be off by more than the bound
            assert!((w0 * a[2]).abs() > 0.2 * model[0].abs());
            assert!((w0 * a[0]).abs() > 0.2 * model[2].abs());
        }
        println!("T2: worst relative error per axis {worst:?}");
    }

    #[test]
    fn inertially_fixed_body_pitches_at_minus_w0_and_exchanges_roll_and_yaw() {
        let p = torque_free();
        let mut plant = PlantModel::new(&p, &mut stream(1, "plant"));
        let w0 = plant.w0_rps();
        plant.set_inertial([1.0, 0.0, 0.0, 0.0], [0.0; 3], [0.0; 3]);
        // pitch: ȧy = −w0
        for _ in 0..100 {
            plant.step(&[0.0; 3]);
        }
        let t = plant.truth();
        // R_BO = Ry(w0 t): ay = −sin(w0 t) exactly, ≈ −w0 t
        assert!((t.angles_bo_rad[1] + (w0 * 10.0).sin()).abs() < 1e-14);
        // roll–yaw exchange at rate w0 (gyrocompassing): a body rolled by r
        // that spins at w0 about its own pitch axis but is otherwise inertially
        // fixed sees, relative to O, ax = r cos(w0 t), az = r sin(w0 t)
        // (ȧx = −w0 az, ȧz = w0 ax). After a quarter orbit roll has become yaw.
        // Principal axes, so that a spin about y stays about y.
        let mut p = p;
        p.spacecraft.inertia_kgm2 = [[40.0, 0.0, 0.0], [0.0, 30.0, 0.0], [0.0, 0.0, 35.0]];
        let mut plant = PlantModel::new(&p, &mut stream(1, "plant"));
        let r = 1.0 * DEG;
        plant.set_orbit_relative(&[r, 0.0, 0.0], &[0.0; 3]);
        let t = plant.truth();
        plant.set_inertial(t.q_bi, [0.0, w0, 0.0], [0.0; 3]);
        let quarter = (std::f64::consts::FRAC_PI_2 / w0 * 10.0).round() as usize;
        for _ in 0..quarter {
            plant.step(&[0.0; 3]);
        }
        let a = plant.truth().angles_bo_rad;
        assert!((a[2] - r).abs() < 0.01 * r, "yaw {} vs {r}", a[2]);
        assert!(a[0].abs() < 0.01 * r, "roll {}", a[0]);
        assert!(a[1].abs() < 0.01 * r, "pitch {}", a[1]);
    }

    #[test]
    fn truth_by_columns_equals_the_full_rotation_products() {
        let mut p = Params::default();
        p.sun.sun_phase_deg = 37.0;
        let mut plant = PlantModel::new(&p, &mut stream(3, "plant"));
        plant.set_inertial([0.8, 0.2, -0.5, 0.26], [0.02, -0.05, 0.03], [0.0; 3]);
        for _ in 0..1234 {
            plant.step(&[1e-3, -2e-3, 5e-4]);
        }
        let t = plant.truth();
        let w0t = plant.w0_rps() * ns_to_s(plant.t_ns());
        let r_bi = rot::quat_to_dcm(&plant.q_bi);
        let r_bo = r_bi * rot::r_io(w0t);
        let want = rot::small_angles(&r_bo);
        let omega_bo = plant.omega - r_bo * Vector3::new(0.0, plant.w0, 0.0);
        let sun_b = r_bi * plant.sun_i;
        for i in 0..3 {
            assert!((t.angles_bo_rad[i] - want[i]).abs() < 1e-15, "angle {i}");
            assert!(
                (t.omega_bo_b_rps[i] - omega_bo[i]).abs() < 1e-18,
                "rate {i}"
            );
            assert!((t.sun_b[i] - sun_b[i]).abs() < 1e-15, "sun {i}");
        }
    }

    #[test]
    fn limits_clamp_torque_and_protect_saturated_wheels() {
        let mut p = Params::default();
        p.initial.wheel_momentum_nms = [2.0, -2.0, 0.0];
        let plant = PlantModel::new(&p, &mut stream(1, "plant"));
        let (u, lim) = plant.limit(&[-0.01, -0.01, 0.2]);
        // wheel 0 at +h_max: u < 0 would raise h (ḣ = −u > 0) → zeroed
        assert_eq!(u[0], 0.0);
        // wheel 1 at −h_max: u < 0 lowers |h| → allowed
        assert_eq!(u[1], -0.01);
        assert_eq!(u[2], 0.05);
        assert_eq!(lim.momentum_limited, 1);
        assert_eq!(lim.torque_clamped, 4);
        let (u, lim) = plant.limit(&[f64::NAN, 0.0, f64::INFINITY]);
        assert_eq!(u, [0.0; 3]);
        assert_eq!(lim.not_finite, 5);
    }

    #[test]
    fn eclipse_fraction_matches_cylindrical_shadow() {
        let mut p = torque_free();
        p.sun.eclipse = true;
        let mut plant = PlantModel::new(&p, &mut stream(1, "plant"));
        let n = 61_800;
        let mut dark = 0;
        for _ in 0..n {
            if plant.truth().in_eclipse {
                dark += 1;
            }
            plant.step(&[0.0; 3]);
        }
        let frac = dark as f64 / n as f64;
        // 900 km, β = 0: 2·asin(R_E/r)/2π ≈ 0.340
        assert!((frac - 0.340).abs() < 0.005, "eclipse fraction {frac}");
    }
}
