//! Parameters of every component, with the defaults of method.md §8 (the
//! ~1990 INPE remote-sensing satellite baseline).
//!
//! Each struct deserialises from a scenario table; unknown keys are rejected.
//! Names carry their unit. Validation (ranges, finiteness) is in
//! [`Params::validate`], which names the offending key.

use serde::{Deserialize, Serialize};

/// Earth's gravitational parameter, m³/s².
pub const MU_EARTH_M3_S2: f64 = 3.986_004_418e14;
/// Earth's equatorial radius, m.
pub const R_EARTH_M: f64 = 6_378_137.0;

/// Circular orbit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Orbit {
    /// Altitude above the equatorial radius, km (900 km → w0 = 1.0168e-3 rad/s).
    pub altitude_km: f64,
}

impl Default for Orbit {
    fn default() -> Self {
        Self { altitude_km: 900.0 }
    }
}

impl Orbit {
    /// Orbit radius, m.
    pub fn radius_m(&self) -> f64 {
        R_EARTH_M + self.altitude_km * 1e3
    }
    /// Orbit rate `w0`, rad/s.
    pub fn w0_rps(&self) -> f64 {
        (MU_EARTH_M3_S2 / self.radius_m().powi(3)).sqrt()
    }
}

/// Rigid body and wheels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Spacecraft {
    /// True inertia (body axes, row-major), kg m².
    pub inertia_kgm2: [[f64; 3]; 3],
    /// Scale factor on the true inertia (robustness cases ×0.75, ×1.25).
    pub inertia_scale: f64,
    /// Principal inertia the controller assumes (K = I_nom⁻¹), kg m².
    pub nominal_inertia_kgm2: [f64; 3],
    /// Wheel torque limit per axis, N m.
    pub max_torque_nm: f64,
    /// Wheel momentum limit per axis, N m s.
    pub max_momentum_nms: f64,
}

impl Default for Spacecraft {
    fn default() -> Self {
        Self {
            inertia_kgm2: [[40.0, 0.5, -0.3], [0.5, 30.0, 0.2], [-0.3, 0.2, 35.0]],
            inertia_scale: 1.0,
            nominal_inertia_kgm2: [40.0, 30.0, 35.0],
            max_torque_nm: 0.05,
            max_momentum_nms: 2.0,
        }
    }
}

/// Environmental torques in body axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Disturbance {
    /// Gravity-gradient torque from the true inertia.
    pub gravity_gradient: bool,
    /// Constant part, N m.
    pub constant_nm: [f64; 3],
    /// Amplitude of the orbit-periodic part, N m: roll `A sin(w0 t)`,
    /// pitch `A sin(2 w0 t)`, yaw `A cos(w0 t)`.
    pub amplitude_nm: f64,
    /// Scale on the environmental torques (not on gravity gradient); stress case ×10.
    pub scale: f64,
}

impl Default for Disturbance {
    fn default() -> Self {
        Self {
            gravity_gradient: true,
            constant_nm: [2e-6, -1e-6, 1.5e-6],
            amplitude_nm: 1e-5,
            scale: 1.0,
        }
    }
}

/// Initial conditions after Earth acquisition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    /// Angles drawn U(−x, x) per axis, deg.
    pub angle_max_deg: f64,
    /// Rates relative to O drawn U(−x, x) per axis, deg/s.
    pub rate_max_deg_s: f64,
    /// Fixed initial angles (roll, pitch, yaw), deg; overrides the draw.
    pub angles_deg: Option<[f64; 3]>,
    /// Fixed initial rates relative to O in B, deg/s; overrides the draw.
    pub rates_deg_s: Option<[f64; 3]>,
    /// Initial wheel momenta, N m s.
    pub wheel_momentum_nms: [f64; 3],
}

impl Default for Initial {
    fn default() -> Self {
        Self {
            angle_max_deg: 3.0,
            rate_max_deg_s: 0.03,
            angles_deg: None,
            rates_deg_s: None,
            wheel_momentum_nms: [0.0; 3],
        }
    }
}

/// Plant integration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Plant {
    /// Base rate of the loop (truth samples), Hz.
    pub rate_hz: f64,
    /// RK4 sub-steps per base step.
    pub substeps: u32,
}

impl Default for Plant {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            substeps: 1,
        }
    }
}

/// Three-axis gyro block on the principal axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gyro {
    /// Angle random walk σv, rad/√s.
    pub arw_rad_sqrt_s: f64,
    /// Drift random walk σu, rad/s^1.5.
    pub drift_rw_rad_s15: f64,
    /// Initial drift drawn N(0, σ²) per axis, deg/h.
    pub initial_drift_sigma_deg_h: f64,
    /// Fixed initial drift, deg/h; overrides the draw.
    pub initial_drift_deg_h: Option<[f64; 3]>,
}

impl Default for Gyro {
    fn default() -> Self {
        Self {
            arw_rad_sqrt_s: 1e-6,
            drift_rw_rad_s15: 1e-9,
            initial_drift_sigma_deg_h: 1.0,
            initial_drift_deg_h: None,
        }
    }
}

/// Horizon sensor: roll and pitch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Horizon {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// White noise 1σ, deg.
    pub noise_deg: f64,
    /// Constant bias on (roll, pitch), deg.
    pub bias_deg: [f64; 2],
}

impl Default for Horizon {
    fn default() -> Self {
        Self {
            rate_hz: 1.0,
            noise_deg: 0.1,
            bias_deg: [0.0, 0.0],
        }
    }
}

/// Sun sensor, reduced to a yaw observation (paper mode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sun {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// White noise 1σ on yaw, deg.
    pub noise_deg: f64,
    /// Model the Earth's shadow (cylindrical); no yaw in eclipse.
    pub eclipse: bool,
    /// Sun direction in I: `(sin φ, 0, cos φ)`, deg. At 0 the Sun is at zenith
    /// at t = 0 and the eclipse is centred at half an orbit.
    pub sun_phase_deg: f64,
}

impl Default for Sun {
    fn default() -> Self {
        Self {
            rate_hz: 1.0,
            noise_deg: 0.2,
            eclipse: false,
            sun_phase_deg: 0.0,
        }
    }
}

/// The 6-state kinematic Kalman filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Estimator {
    /// Prior 1σ of the angles, deg.
    pub angle_sigma0_deg: f64,
    /// Prior 1σ of the drifts, deg/h; `None` = the gyro's initial drift σ.
    pub drift_sigma0_deg_h: Option<f64>,
    /// ARW the filter assumes, rad/√s; `None` = the gyro's.
    pub arw_rad_sqrt_s: Option<f64>,
    /// Drift random walk the filter assumes, rad/s^1.5; `None` = the gyro's.
    pub drift_rw_rad_s15: Option<f64>,
    /// Horizon noise the filter assumes, deg; `None` = the sensor's.
    pub horizon_noise_deg: Option<f64>,
    /// Sun-yaw noise the filter assumes, deg; `None` = the sensor's.
    pub sun_noise_deg: Option<f64>,
    /// Scale on the process noise Q (a deliberately mistuned filter uses 0.01).
    pub q_scale: f64,
    /// Propagate with the mean of two consecutive gyro samples (method.md §5.7).
    pub trapezoidal: bool,
    /// Reject an observation whose normalised innovation squared ν²/S
    /// exceeds this (χ²₁; 16 = 4σ, false alarm 6e-5); 0 disables the gate.
    pub nis_gate: f64,
    /// An input with no usable observation for this long is reported stale, s.
    pub stale_after_s: f64,
    /// Updates in the integrity monitor's window (the sum of their NIS
    /// against its χ² bound, and their innovations' mean); 0 disables the
    /// monitor.
    pub integrity_window: u32,
    /// False-alarm probability of one window test of the integrity monitor.
    pub integrity_alpha: f64,
    /// The step test (a GLR for a step of one gyro drift): candidate onsets
    /// over the last this many updates; 0 disables it.
    pub integrity_step_window: u32,
    /// A candidate onset every this many updates.
    pub integrity_step_spacing: u32,
    /// Its bound on `|d| / √C` (standard normal without a step).
    pub integrity_step_z: f64,
    /// The largest step it corrects the state by, deg/h; a larger one (a
    /// failed gyro rather than a drift) inflates the covariance instead.
    pub integrity_step_max_deg_h: f64,
}

impl Default for Estimator {
    fn default() -> Self {
        Self {
            angle_sigma0_deg: 3.0,
            drift_sigma0_deg_h: None,
            arw_rad_sqrt_s: None,
            drift_rw_rad_s15: None,
            horizon_noise_deg: None,
            sun_noise_deg: None,
            q_scale: 1.0,
            trapezoidal: false,
            nis_gate: 16.0,
            stale_after_s: 3.0,
            integrity_window: 60,
            integrity_alpha: 1e-9,
            integrity_step_window: 150,
            integrity_step_spacing: 5,
            integrity_step_z: 5.5,
            integrity_step_max_deg_h: 30.0,
        }
    }
}

/// Which control law (method.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Law {
    /// Exact-ramp one-step deadbeat, eq. (31*): marginal, poles {0, −1}.
    A,
    /// Rate-step deadbeat, eq. (31b*): half of A's gain, |λ| = 0.707.
    B,
    /// Regularised least squares, eq. (32*): poles {0, (4ρ−1)/(4ρ+1)}.
    C,
}

/// The kinematic controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Controller {
    /// Control law.
    pub law: Law,
    /// Control period Δt, s (a multiple of the base step).
    pub period_s: f64,
    /// Law C: ρ = σZ²/(σω²·Δt²).
    pub rho: f64,
    /// Law C: σω, the rate error tolerated at t_{k+1}, deg/s.
    pub rate_sigma_deg_s: f64,
    /// Law C: 1σ torque prior P_u, N m; `None` = no prior (P_u⁻¹ = 0).
    pub torque_prior_sigma_nm: Option<f64>,
    /// Law A only: gain factor g (method.md §5.4, "A × g").
    pub gain_scale: f64,
    /// Use the mean gyro rate over the last interval (method.md §5.7).
    pub gyro_averaging: bool,
    /// Desired attitude Z_ref (roll, pitch, yaw), deg.
    pub attitude_ref_deg: [f64; 3],
    /// The bounded correction after an estimate jump
    /// (docs/components/controller.md): on (default) or off.
    pub recovery: bool,
    /// Its rate bound, per axis (roll, pitch, yaw), deg/s: the fastest it
    /// moves the attitude back to `Z_ref`.
    pub recovery_rate_deg_s: [f64; 3],
    /// Its time constant τ, s: it moves each angle at `(Z_ref − Ẑ)/τ`, at
    /// most at its rate bound.
    pub recovery_time_s: f64,
    /// It ends when each angle's √P is at most this, deg (roll, pitch, yaw),
    /// and each angle is within one control period of its rate bound of
    /// `Z_ref`.
    pub recovery_sigma_deg: [f64; 3],
    /// It hands over to the nominal law when an angle is farther than this
    /// from `Z_ref`, deg: an attitude to acquire, not a jump to smooth.
    pub recovery_max_deg: f64,
}

impl Default for Controller {
    fn default() -> Self {
        Self {
            law: Law::C,
            period_s: 1.0,
            rho: 1.0,
            rate_sigma_deg_s: 0.01,
            torque_prior_sigma_nm: None,
            gain_scale: 1.0,
            gyro_averaging: false,
            attitude_ref_deg: [0.0; 3],
            recovery: true,
            recovery_rate_deg_s: [1.5e-3, 1.5e-3, 2.5e-3],
            recovery_time_s: 20.0,
            recovery_sigma_deg: [0.010, 0.010, 0.020],
            recovery_max_deg: 0.5,
        }
    }
}

/// Every component's parameters.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    pub orbit: Orbit,
    pub spacecraft: Spacecraft,
    pub disturbance: Disturbance,
    pub initial: Initial,
    pub plant: Plant,
    pub gyro: Gyro,
    pub horizon: Horizon,
    pub sun: Sun,
    pub estimator: Estimator,
    pub controller: Controller,
    /// Injected faults (`[[faults]]`).
    pub faults: Vec<crate::faults::Fault>,
}

/// A parameter outside its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value}: {reason}")]
pub struct ParamError {
    /// Dotted key, e.g. `controller.period_s`.
    pub key: String,
    /// The value as written.
    pub value: String,
    /// What is wrong with it.
    pub reason: String,
}

fn check(key: &str, v: f64, ok: bool, reason: &str) -> Result<(), ParamError> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(ParamError {
            key: key.into(),
            value: format!("{v}"),
            reason: if v.is_finite() {
                reason.into()
            } else {
                "must be a finite number".into()
            },
        })
    }
}

impl Params {
    /// Base step of the loop, ns.
    pub fn base_step_ns(&self) -> u64 {
        crate::Nanos::period_of_hz(self.plant.rate_hz).get()
    }

    /// Check every value; the error names the key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let p = self;
        check(
            "orbit.altitude_km",
            p.orbit.altitude_km,
            (150.0..=100_000.0).contains(&p.orbit.altitude_km),
            "must be between 150 and 100000 km",
        )?;
        for (i, row) in p.spacecraft.inertia_kgm2.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                check(&format!("spacecraft.inertia_kgm2[{i}][{j}]"), v, true, "")?;
            }
        }
        check(
            "spacecraft.inertia_scale",
            p.spacecraft.inertia_scale,
            p.spacecraft.inertia_scale > 0.0,
            "must be > 0",
        )?;
        for (i, &v) in p.spacecraft.nominal_inertia_kgm2.iter().enumerate() {
            check(
                &format!("spacecraft.nominal_inertia_kgm2[{i}]"),
                v,
                v > 0.0,
                "must be > 0 kg m²",
            )?;
        }
        check(
            "spacecraft.max_torque_nm",
            p.spacecraft.max_torque_nm,
            p.spacecraft.max_torque_nm > 0.0,
            "must be > 0 N m",
        )?;
        check(
            "spacecraft.max_momentum_nms",
            p.spacecraft.max_momentum_nms,
            p.spacecraft.max_momentum_nms > 0.0,
            "must be > 0 N m s",
        )?;
        let i = nalgebra::Matrix3::from_fn(|r, c| p.spacecraft.inertia_kgm2[r][c]);
        if (i - i.transpose()).abs().max() > 1e-9 * i.abs().max()
            || i.symmetric_eigenvalues().min() <= 0.0
        {
            return Err(ParamError {
                key: "spacecraft.inertia_kgm2".into(),
                value: format!("{:?}", p.spacecraft.inertia_kgm2),
                reason: "must be symmetric positive definite".into(),
            });
        }
        for (k, &v) in p.disturbance.constant_nm.iter().enumerate() {
            check(
                &format!("disturbance.constant_nm[{k}]"),
                v,
                v.abs() < 1.0,
                "must be below 1 N m",
            )?;
        }
        check(
            "disturbance.amplitude_nm",
            p.disturbance.amplitude_nm,
            p.disturbance.amplitude_nm.abs() < 1.0,
            "must be below 1 N m",
        )?;
        check(
            "disturbance.scale",
            p.disturbance.scale,
            p.disturbance.scale >= 0.0,
            "must be >= 0",
        )?;
        check(
            "initial.angle_max_deg",
            p.initial.angle_max_deg,
            (0.0..=30.0).contains(&p.initial.angle_max_deg),
            "must be between 0 and 30 deg (small angles)",
        )?;
        check(
            "initial.rate_max_deg_s",
            p.initial.rate_max_deg_s,
            (0.0..=5.0).contains(&p.initial.rate_max_deg_s),
            "must be between 0 and 5 deg/s",
        )?;
        for (k, &v) in p.initial.angles_deg.iter().flatten().enumerate() {
            check(
                &format!("initial.angles_deg[{k}]"),
                v,
                v.abs() <= 30.0,
                "must be within ±30 deg",
            )?;
        }
        for (k, &v) in p.initial.rates_deg_s.iter().flatten().enumerate() {
            check(
                &format!("initial.rates_deg_s[{k}]"),
                v,
                v.abs() <= 5.0,
                "must be within ±5 deg/s",
            )?;
        }
        check(
            "plant.rate_hz",
            p.plant.rate_hz,
            (1.0..=1000.0).contains(&p.plant.rate_hz),
            "must be between 1 and 1000 Hz",
        )?;
        if 1e9 % p.plant.rate_hz != 0.0 {
            return Err(ParamError {
                key: "plant.rate_hz".into(),
                value: format!("{}", p.plant.rate_hz),
                reason: "must divide one second into whole nanoseconds".into(),
            });
        }
        check(
            "plant.substeps",
            p.plant.substeps as f64,
            (1..=100).contains(&p.plant.substeps),
            "must be between 1 and 100",
        )?;
        check(
            "gyro.arw_rad_sqrt_s",
            p.gyro.arw_rad_sqrt_s,
            p.gyro.arw_rad_sqrt_s >= 0.0,
            "must be >= 0",
        )?;
        check(
            "gyro.drift_rw_rad_s15",
            p.gyro.drift_rw_rad_s15,
            p.gyro.drift_rw_rad_s15 >= 0.0,
            "must be >= 0",
        )?;
        check(
            "gyro.initial_drift_sigma_deg_h",
            p.gyro.initial_drift_sigma_deg_h,
            p.gyro.initial_drift_sigma_deg_h >= 0.0,
            "must be >= 0",
        )?;
        let step = self.base_step_ns();
        let multiple = |key: &str, hz: f64| -> Result<(), ParamError> {
            check(
                key,
                hz,
                hz > 0.0 && hz <= p.plant.rate_hz,
                "must be > 0 and at most plant.rate_hz",
            )?;
            let period = crate::Nanos::period_of_hz(hz).get();
            if !period.is_multiple_of(step) {
                return Err(ParamError {
                    key: key.into(),
                    value: format!("{hz}"),
                    reason: "its period must be a whole number of base steps".into(),
                });
            }
            Ok(())
        };
        multiple("horizon.rate_hz", p.horizon.rate_hz)?;
        multiple("sun.rate_hz", p.sun.rate_hz)?;
        check(
            "controller.period_s",
            p.controller.period_s,
            (0.001..=100.0).contains(&p.controller.period_s),
            "must be between 0.001 and 100 s",
        )?;
        let period = crate::s_to_ns(p.controller.period_s);
        if !period.is_multiple_of(step) {
            return Err(ParamError {
                key: "controller.period_s".into(),
                value: format!("{}", p.controller.period_s),
                reason: "must be a whole number of base steps (1/plant.rate_hz)".into(),
            });
        }
        if !step.is_multiple_of(p.plant.substeps as u64) {
            return Err(ParamError {
                key: "plant.substeps".into(),
                value: format!("{}", p.plant.substeps),
                reason: "must divide the base step into whole nanoseconds".into(),
            });
        }
        check(
            "horizon.noise_deg",
            p.horizon.noise_deg,
            p.horizon.noise_deg >= 0.0,
            "must be >= 0",
        )?;
        check(
            "sun.noise_deg",
            p.sun.noise_deg,
            p.sun.noise_deg >= 0.0,
            "must be >= 0",
        )?;
        check(
            "estimator.angle_sigma0_deg",
            p.estimator.angle_sigma0_deg,
            p.estimator.angle_sigma0_deg > 0.0,
            "must be > 0",
        )?;
        check(
            "estimator.nis_gate",
            p.estimator.nis_gate,
            p.estimator.nis_gate >= 0.0,
            "must be ≥ 0 (0 disables the gate)",
        )?;
        check(
            "estimator.stale_after_s",
            p.estimator.stale_after_s,
            p.estimator.stale_after_s > 0.0,
            "must be > 0 s",
        )?;
        check(
            "estimator.integrity_alpha",
            p.estimator.integrity_alpha,
            p.estimator.integrity_alpha > 0.0 && p.estimator.integrity_alpha < 0.5,
            "must be in (0, 0.5)",
        )?;
        check(
            "estimator.integrity_window",
            f64::from(p.estimator.integrity_window),
            p.estimator.integrity_window != 1 && p.estimator.integrity_window <= 100_000,
            "must be 0 (off) or 2 to 100000 updates",
        )?;
        check(
            "estimator.integrity_step_window",
            f64::from(p.estimator.integrity_step_window),
            p.estimator.integrity_step_window <= 10_000,
            "must be 0 (off) to 10000 updates",
        )?;
        check(
            "estimator.integrity_step_spacing",
            f64::from(p.estimator.integrity_step_spacing),
            (1..=1000).contains(&p.estimator.integrity_step_spacing),
            "must be 1 to 1000 updates",
        )?;
        check(
            "estimator.integrity_step_max_deg_h",
            p.estimator.integrity_step_max_deg_h,
            p.estimator.integrity_step_max_deg_h > 0.0,
            "must be > 0",
        )?;
        check(
            "estimator.integrity_step_z",
            p.estimator.integrity_step_z,
            p.estimator.integrity_step_z > 0.0,
            "must be > 0",
        )?;
        for (i, f) in p.faults.iter().enumerate() {
            f.validate(i)?;
        }
        check(
            "estimator.q_scale",
            p.estimator.q_scale,
            p.estimator.q_scale > 0.0,
            "must be > 0",
        )?;
        if let Some(v) = p.estimator.horizon_noise_deg {
            check("estimator.horizon_noise_deg", v, v > 0.0, "must be > 0")?;
        } else {
            check(
                "horizon.noise_deg",
                p.horizon.noise_deg,
                p.horizon.noise_deg > 0.0,
                "must be > 0 unless estimator.horizon_noise_deg is set",
            )?;
        }
        if let Some(v) = p.estimator.sun_noise_deg {
            check("estimator.sun_noise_deg", v, v > 0.0, "must be > 0")?;
        } else {
            check(
                "sun.noise_deg",
                p.sun.noise_deg,
                p.sun.noise_deg > 0.0,
                "must be > 0 unless estimator.sun_noise_deg is set",
            )?;
        }
        check(
            "controller.period_s",
            p.controller.period_s,
            (0.001..=100.0).contains(&p.controller.period_s),
            "must be between 0.001 and 100 s",
        )?;
        check(
            "controller.rho",
            p.controller.rho,
            p.controller.rho > 0.0,
            "must be > 0",
        )?;
        check(
            "controller.rate_sigma_deg_s",
            p.controller.rate_sigma_deg_s,
            p.controller.rate_sigma_deg_s > 0.0,
            "must be > 0",
        )?;
        check(
            "controller.gain_scale",
            p.controller.gain_scale,
            p.controller.gain_scale > 0.0,
            "must be > 0",
        )?;
        if let Some(v) = p.controller.torque_prior_sigma_nm {
            check(
                "controller.torque_prior_sigma_nm",
                v,
                v > 0.0,
                "must be > 0",
            )?;
        }
        for (i, v) in p.controller.recovery_rate_deg_s.into_iter().enumerate() {
            check(
                &format!("controller.recovery_rate_deg_s[{i}]"),
                v,
                v > 0.0 && v <= 1.0,
                "must be > 0 and at most 1 deg/s",
            )?;
        }
        for (i, v) in p.controller.recovery_sigma_deg.into_iter().enumerate() {
            check(
                &format!("controller.recovery_sigma_deg[{i}]"),
                v,
                v > 0.0,
                "must be > 0",
            )?;
        }
        check(
            "controller.recovery_max_deg",
            p.controller.recovery_max_deg,
            p.controller.recovery_max_deg > 0.0,
            "must be > 0",
        )?;
        check(
            "controller.recovery_time_s",
            p.controller.recovery_time_s,
            p.controller.recovery_time_s >= p.controller.period_s,
            "must be at least controller.period_s",
        )?;
        Ok(())
    }
}
