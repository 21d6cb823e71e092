//! The values the components exchange. The message crate mirrors them as
//! fixed-layout `#[repr(C)]` payloads; conversion is a lossless copy.

/// Truth state at one base step, published by the plant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Base step index.
    pub k: u64,
    /// Simulated time, ns.
    pub t_ns: u64,
    /// Attitude, Hamilton, scalar first, `v_B = R(q_bi) v_I`.
    pub q_bi: [f64; 4],
    /// Body rate relative to I, in B, rad/s.
    pub omega_bi_b_rps: [f64; 3],
    /// Body rate relative to O, in B, rad/s.
    pub omega_bo_b_rps: [f64; 3],
    /// Small angles of B relative to O (roll, pitch, yaw), rad.
    pub angles_bo_rad: [f64; 3],
    /// Wheel (absolute axial) momenta, in B, N m s.
    pub h_wheel_b_nms: [f64; 3],
    /// Unit vector to the Sun, in B.
    pub sun_b: [f64; 3],
    /// The spacecraft is in the Earth's shadow (only when eclipses are modelled).
    pub in_eclipse: bool,
    /// Environmental + gravity-gradient torque at this instant, in B, N m.
    pub torque_dist_b_nm: [f64; 3],
    /// Control torque on the body over the step that ended here, after the
    /// actuator limits, in B, N m.
    pub torque_applied_b_nm: [f64; 3],
}

/// One gyro sample (what flight software sees).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GyroSample {
    pub k: u64,
    pub t_ns: u64,
    /// Measured rate `w̄ = ω + b + n`, in B, rad/s.
    pub rate_b_rps: [f64; 3],
}

/// The gyro's true drift at a sample (truth, for the recorder only).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GyroTruth {
    pub k: u64,
    pub t_ns: u64,
    /// True drift `b`, in B, rad/s.
    pub drift_b_rps: [f64; 3],
}

/// Horizon sensor sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HorizonSample {
    pub k: u64,
    pub t_ns: u64,
    /// Measured roll, rad.
    pub roll_rad: f64,
    /// Measured pitch, rad.
    pub pitch_rad: f64,
    pub valid: bool,
}

/// Sun sensor sample, reduced to yaw (paper mode).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SunSample {
    pub k: u64,
    pub t_ns: u64,
    /// Yaw observation, rad.
    pub yaw_rad: f64,
    /// Measured Sun unit vector, in B (informative).
    pub sun_b: [f64; 3],
    /// False in eclipse.
    pub valid: bool,
}

/// Command status bits (defined with the messages: they cross processes).
pub use atitude_msgs::bits::command_status as cmd_status;
/// Estimator status bits (defined with the messages: they cross processes).
pub use atitude_msgs::bits::estimate_status as status;

/// Estimator output at one base step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub k: u64,
    pub t_ns: u64,
    /// Estimated small angles (roll, pitch, yaw), rad.
    pub angles_rad: [f64; 3],
    /// Estimated gyro drifts, in B, rad/s.
    pub drift_b_rps: [f64; 3],
    /// Covariance of `[angles, drifts]`, row-major 6×6 (rad, rad/s).
    pub p_row_major: [f64; 36],
    /// Calibrated rate `ω̃ = w̄ − b̂` at this step, in B, rad/s.
    pub rate_cal_b_rps: [f64; 3],
    /// Innovation of the observations used at this step (0 where unused), rad.
    pub innovation_rad: [f64; 3],
    /// Normalised innovation squared of this step's update (0 without one).
    pub nis: f64,
    /// Number of scalar observations used at this step.
    pub n_obs: u32,
    /// [`status`] bits.
    pub status: u32,
}

/// Torque command, published by the controller at control instants.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TorqueCmd {
    pub k: u64,
    pub t_ns: u64,
    /// Commanded body torque (u = −ḣ), in B, N m.
    pub torque_b_nm: [f64; 3],
    /// The law's unsaturated torque, in B, N m.
    pub torque_unsat_b_nm: [f64; 3],
    /// Bit i set: axis i clamped to the torque limit.
    pub saturated: u32,
    /// [`cmd_status`] bits.
    pub status: u32,
}

impl Default for Estimate {
    fn default() -> Self {
        Self {
            k: 0,
            t_ns: 0,
            angles_rad: [0.0; 3],
            drift_b_rps: [0.0; 3],
            p_row_major: [0.0; 36],
            rate_cal_b_rps: [0.0; 3],
            innovation_rad: [0.0; 3],
            nis: 0.0,
            n_obs: 0,
            status: 0,
        }
    }
}
