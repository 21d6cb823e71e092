//! Open-loop torque profiles: CSV `t_s,ux_Nm,uy_Nm,uz_Nm`, body torque,
//! zero-order hold, replacing the controller.

use std::path::{Path, PathBuf};

/// A torque profile.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueProfile {
    t_s: Vec<f64>,
    u_b_nm: Vec<[f64; 3]>,
}

/// Why a profile could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    #[error("cannot read torque profile {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {reason}")]
    Bad {
        path: PathBuf,
        line: usize,
        reason: String,
    },
}

impl TorqueProfile {
    /// Read a profile file.
    pub fn load(path: &Path) -> Result<Self, ProfileError> {
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parse profile text. A first line that does not start with a number is
    /// a header. Times must increase.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ProfileError> {
        let bad = |line: usize, reason: String| ProfileError::Bad {
            path: path.to_owned(),
            line,
            reason,
        };
        let mut t_s = Vec::new();
        let mut u_b_nm = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let l = line.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            let cols: Vec<&str> = l.split(',').map(str::trim).collect();
            if t_s.is_empty() && cols[0].parse::<f64>().is_err() {
                continue; // header
            }
            if cols.len() != 4 {
                return Err(bad(
                    i + 1,
                    format!(
                        "expected 4 columns t_s,ux_Nm,uy_Nm,uz_Nm, found {}",
                        cols.len()
                    ),
                ));
            }
            let mut v = [0.0; 4];
            for (j, c) in cols.iter().enumerate() {
                v[j] = c
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        bad(
                            i + 1,
                            format!("column {}: `{c}` is not a finite number", j + 1),
                        )
                    })?;
            }
            if let Some(&last) = t_s.last().filter(|&&last| v[0] <= last) {
                return Err(bad(
                    i + 1,
                    format!("time {} s does not increase (previous {last} s)", v[0]),
                ));
            }
            t_s.push(v[0]);
            u_b_nm.push([v[1], v[2], v[3]]);
        }
        if t_s.is_empty() {
            return Err(bad(0, "no samples".into()));
        }
        Ok(Self { t_s, u_b_nm })
    }

    /// The held torque at `t_s` (zero before the first sample).
    pub fn at(&self, t_s: f64) -> [f64; 3] {
        let n = self.t_s.partition_point(|&t| t <= t_s);
        if n == 0 { [0.0; 3] } else { self.u_b_nm[n - 1] }
    }
}
