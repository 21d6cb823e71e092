//! The trajectory file: one CSV row per base step, every float written in
//! its shortest round-trip form (by `zmij`, several times faster than
//! `core::fmt`), so that identical runs give identical files and a file
//! reproduces the run's numbers exactly.

use std::io::{self, Write};

use atitude_model::{DEG, DEG_PER_H, Nanos};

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
    num: zmij::Buffer,
}

impl<W: Write> Trajectory<W> {
    /// Start a trajectory, writing the header.
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{}", COLUMNS.join(","))?;
        Ok(Self {
            out,
            err: None,
            line: String::with_capacity(1024),
            num: zmij::Buffer::new(),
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
        let num = &mut self.num;
        l.clear();
        // exact: the integer nanoseconds, not a binary fraction of them
        let _ = write!(l, "{}", Nanos(t.t_ns));
        let mut put = |v: f64| {
            l.push(',');
            l.push_str(num.format(v));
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

#[cfg(test)]
mod tests {
    use super::*;
    use atitude_model::types::{Estimate, GyroSample, GyroTruth, Truth};

    #[test]
    fn every_number_reads_back_to_the_same_bits() {
        let odd = [0.1, 1e-17, -3.5e-300, 123.0, -0.0, 6180.0, f64::MAX, 5e-324];
        let truth = Truth {
            t_ns: 6_180_100_000_000,
            q_bi: [odd[0], odd[1], odd[2], odd[3]],
            omega_bi_b_rps: [odd[4], odd[5], odd[6]],
            torque_applied_b_nm: [odd[7], f64::NAN, f64::INFINITY],
            ..Truth::default()
        };
        let est = Estimate {
            nis: f64::NEG_INFINITY,
            n_obs: 3,
            ..Estimate::default()
        };
        let mut tj = Trajectory::new(Vec::new()).expect("header");
        tj.on_step(&StepRecord {
            truth: &truth,
            gyro: &GyroSample::default(),
            gyro_truth: &GyroTruth::default(),
            horizon: None,
            sun: None,
            estimate: &est,
            command: None,
        });
        let text = String::from_utf8(tj.finish().expect("in memory")).expect("utf-8");
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(COLUMNS.join(",").as_str()));
        let row: Vec<&str> = lines.next().expect("one row").split(',').collect();
        assert_eq!(row.len(), COLUMNS.len());
        let col = |name: &str| {
            let i = COLUMNS.iter().position(|c| *c == name).expect("column");
            row[i].parse::<f64>().expect("a number")
        };
        assert_eq!(col("t_s"), 6180.1);
        // the time as its nanoseconds say it, no binary-fraction digits
        assert_eq!(row[0], "6180.1");
        let q = ["q_bi_w", "q_bi_x", "q_bi_y", "q_bi_z"].map(col);
        let w = ["wx_bi_rps", "wy_bi_rps", "wz_bi_rps"].map(col);
        let u = ["ux_nm", "uy_nm", "uz_nm"].map(col);
        for (got, want) in q.iter().chain(&w).zip(&odd) {
            assert_eq!(got.to_bits(), want.to_bits(), "{want:e}");
        }
        assert_eq!(u[0].to_bits(), odd[7].to_bits());
        assert!(u[1].is_nan());
        assert_eq!(u[2], f64::INFINITY);
        assert_eq!(col("nis"), f64::NEG_INFINITY);
        assert_eq!(row[COLUMNS.len() - 1], "3");
    }
}
