//! The trajectory file: one CSV row per base step, every float written in
//! Rust's shortest round-trip form, so that identical runs give identical
//! files and a file reproduces the run's numbers exactly.

use std::io::{self, Write};

use atitude_model::{DEG, DEG_PER_H, ns_to_s};

use crate::harness::{Observer, StepRecord};

/// Column names of the trajectory CSV (documented in `docs/summary.md`).
pub const COLUMNS: &[&str] = &[
    "t_s",
    "roll_deg",
    "pitch_deg",
    "yaw_deg",
    "roll_est_deg",
    "pitch_est_deg",
    "yaw_est_deg",
    "wx_bo_deg_s",
    "wy_bo_deg_s",
    "wz_bo_deg_s",
    "bx_deg_h",
    "by_deg_h",
    "bz_deg_h",
    "bx_est_deg_h",
    "by_est_deg_h",
    "bz_est_deg_h",
    "sqrtp_roll_deg",
    "sqrtp_pitch_deg",
    "sqrtp_yaw_deg",
    "sqrtp_bx_deg_h",
    "sqrtp_by_deg_h",
    "sqrtp_bz_deg_h",
    "ux_nm",
    "uy_nm",
    "uz_nm",
    "hx_nms",
    "hy_nms",
    "hz_nms",
    "q_bi_w",
    "q_bi_x",
    "q_bi_y",
    "q_bi_z",
    "wx_bi_rps",
    "wy_bi_rps",
    "wz_bi_rps",
    "nis",
    "n_obs",
];

/// Writes the trajectory; the first I/O error is kept and reported by
/// [`Trajectory::finish`] (the loop itself never fails on I/O).
pub struct Trajectory<W: Write> {
    out: W,
    err: Option<io::Error>,
    line: String,
}

impl<W: Write> Trajectory<W> {
    /// Start a trajectory, writing the header.
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{}", COLUMNS.join(","))?;
        Ok(Self {
            out,
            err: None,
            line: String::with_capacity(1024),
        })
    }

    /// Flush and return the writer, or the first error.
    pub fn finish(mut self) -> io::Result<W> {
        if let Some(e) = self.err.take() {
            return Err(e);
        }
        self.out.flush()?;
        Ok(self.out)
    }
}

impl<W: Write> Observer for Trajectory<W> {
    fn on_step(&mut self, rec: &StepRecord<'_>) {
        use std::fmt::Write as _;
        if self.err.is_some() {
            return;
        }
        let t = rec.truth;
        let e = rec.estimate;
        let l = &mut self.line;
        l.clear();
        let _ = write!(l, "{}", ns_to_s(t.t_ns));
        let mut put = |v: f64| {
            let _ = write!(l, ",{v}");
        };
        t.angles_bo_rad.iter().for_each(|a| put(a / DEG));
        e.angles_rad.iter().for_each(|a| put(a / DEG));
        t.omega_bo_b_rps.iter().for_each(|w| put(w / DEG));
        rec.gyro_truth
            .drift_b_rps
            .iter()
            .for_each(|b| put(b / DEG_PER_H));
        e.drift_b_rps.iter().for_each(|b| put(b / DEG_PER_H));
        (0..3).for_each(|i| put(e.p_row_major[i * 7].sqrt() / DEG));
        (3..6).for_each(|i| put(e.p_row_major[i * 7].sqrt() / DEG_PER_H));
        t.torque_applied_b_nm.iter().for_each(|&u| put(u));
        t.h_wheel_b_nms.iter().for_each(|&h| put(h));
        t.q_bi.iter().for_each(|&q| put(q));
        t.omega_bi_b_rps.iter().for_each(|&w| put(w));
        put(e.nis);
        let _ = write!(l, ",{}", e.n_obs);
        l.push('\n');
        if let Err(err) = self.out.write_all(l.as_bytes()) {
            self.err = Some(err);
        }
    }
}
