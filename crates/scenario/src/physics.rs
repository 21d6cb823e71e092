//! The physics sections of a scenario: what the loop computes, the same in
//! one process and in seven. The values are checked by the model's own
//! rules (`atitude_model::params`).

use std::path::PathBuf;

use atitude_model::params::{ParamError, Params};
use serde::{Deserialize, Serialize};

use crate::{Scenario, bad};

/// Open-loop mode: a torque profile replaces the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpenLoop {
    /// CSV `t_s,ux_Nm,uy_Nm,uz_Nm` (body torque, zero-order hold), relative
    /// to the scenario file.
    pub torque_profile: PathBuf,
}

impl Scenario {
    /// The model parameters.
    pub fn params(&self) -> Params {
        Params {
            orbit: self.orbit.clone(),
            spacecraft: self.spacecraft.clone(),
            disturbance: self.disturbance.clone(),
            initial: self.initial.clone(),
            plant: self.plant.clone(),
            gyro: self.gyro.clone(),
            horizon: self.horizon.clone(),
            sun: self.sun.clone(),
            estimator: self.estimator.clone(),
            controller: self.controller.clone(),
            faults: self.faults.clone(),
        }
    }

    /// Number of base steps in the run.
    pub fn n_steps(&self) -> u64 {
        (self.duration_s * self.plant.rate_hz).round() as u64
    }

    /// Base steps per control period (1 in open loop: the profile is
    /// sampled at every step).
    pub fn ctl_steps(&self) -> u64 {
        if self.open_loop.is_some() {
            1
        } else {
            (atitude_model::s_to_ns(self.controller.period_s) / self.params().base_step_ns()).max(1)
        }
    }

    /// The duration and every model parameter, sensor faults included.
    pub(crate) fn validate_physics(&self) -> Result<(), ParamError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 1e7) {
            return Err(bad(
                "duration_s",
                format!("{}", self.duration_s),
                "must be between 0 and 1e7 s",
            ));
        }
        self.params().validate()
    }
}
