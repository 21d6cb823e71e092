//! The statistics settings (`[summary]`): the steady-state window and the
//! requirement limits the summary judges a run against.

use atitude_model::params::ParamError;
use serde::{Deserialize, Serialize};

use crate::bad;

/// Statistics settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SummaryCfg {
    /// Start of the steady-state window, s.
    pub steady_state_start_s: f64,
    /// End of the steady-state window, s (`None` = end of run).
    pub steady_state_end_s: Option<f64>,
    /// Pointing requirement per axis (3σ), deg.
    pub pointing_limit_deg: [f64; 3],
    /// Residual-rate requirement per axis (3σ), deg/s.
    pub rate_limit_deg_s: [f64; 3],
    /// Settling threshold on every |angle|, deg.
    pub settling_threshold_deg: f64,
}

impl Default for SummaryCfg {
    fn default() -> Self {
        Self {
            steady_state_start_s: 500.0,
            steady_state_end_s: None,
            pointing_limit_deg: [1.0; 3],
            rate_limit_deg_s: [3.0e-3, 3.0e-3, 5.0e-3],
            settling_threshold_deg: 0.1,
        }
    }
}

impl SummaryCfg {
    pub(crate) fn validate(&self) -> Result<(), ParamError> {
        if !(self.steady_state_start_s.is_finite() && self.steady_state_start_s >= 0.0) {
            return Err(bad(
                "summary.steady_state_start_s",
                format!("{}", self.steady_state_start_s),
                "must be >= 0 s",
            ));
        }
        Ok(())
    }
}
