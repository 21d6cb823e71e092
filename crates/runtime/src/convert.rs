//! Model values ↔ messages. Every conversion is a plain copy of `f64`s, so
//! a value that crosses a process boundary arrives bit for bit.

use atitude_model::types as m;
use atitude_msgs as w;
use atitude_msgs::Header;

/// A model value with a message form.
pub trait Wire: Sized {
    type Msg: atitude_msgs::Message;
    /// The message, with the given header.
    fn to_msg(&self, header: Header) -> Self::Msg;
    /// The model value back (step and time from the header).
    fn from_msg(msg: &Self::Msg) -> Self;
}

fn b(x: bool) -> u32 {
    x as u32
}

impl Wire for m::Truth {
    type Msg = w::Truth;
    fn to_msg(&self, header: Header) -> w::Truth {
        w::Truth {
            header,
            q_bi: self.q_bi,
            omega_bi_b_rps: self.omega_bi_b_rps,
            omega_bo_b_rps: self.omega_bo_b_rps,
            angles_bo_rad: self.angles_bo_rad,
            h_wheel_b_nms: self.h_wheel_b_nms,
            sun_b: self.sun_b,
            torque_dist_b_nm: self.torque_dist_b_nm,
            torque_applied_b_nm: self.torque_applied_b_nm,
            tick_mono_ns: 0,
            cmd_step: u64::MAX,
            cmd_recv_mono_ns: 0,
            cmd_origin_mono_ns: 0,
            in_eclipse: b(self.in_eclipse),
            _pad: 0,
        }
    }
    fn from_msg(x: &w::Truth) -> Self {
        m::Truth {
            k: x.header.step,
            t_ns: x.header.t_sim_ns,
            q_bi: x.q_bi,
            omega_bi_b_rps: x.omega_bi_b_rps,
            omega_bo_b_rps: x.omega_bo_b_rps,
            angles_bo_rad: x.angles_bo_rad,
            h_wheel_b_nms: x.h_wheel_b_nms,
            sun_b: x.sun_b,
            in_eclipse: x.in_eclipse != 0,
            torque_dist_b_nm: x.torque_dist_b_nm,
            torque_applied_b_nm: x.torque_applied_b_nm,
        }
    }
}

impl Wire for m::GyroSample {
    type Msg = w::Gyro;
    fn to_msg(&self, header: Header) -> w::Gyro {
        w::Gyro {
            header,
            rate_b_rps: self.rate_b_rps,
        }
    }
    fn from_msg(x: &w::Gyro) -> Self {
        m::GyroSample {
            k: x.header.step,
            t_ns: x.header.t_sim_ns,
            rate_b_rps: x.rate_b_rps,
        }
    }
}

impl Wire for m::GyroTruth {
    type Msg = w::GyroTruth;
    fn to_msg(&self, header: Header) -> w::GyroTruth {
        w::GyroTruth {
            header,
            drift_b_rps: self.drift_b_rps,
        }
    }
    fn from_msg(x: &w::GyroTruth) -> Self {
        m::GyroTruth {
            k: x.header.step,
            t_ns: x.header.t_sim_ns,
            drift_b_rps: x.drift_b_rps,
        }
    }
}

impl Wire for m::HorizonSample {
    type Msg = w::Horizon;
    fn to_msg(&self, header: Header) -> w::Horizon {
        w::Horizon {
            header,
            roll_rad: self.roll_rad,
            pitch_rad: self.pitch_rad,
            valid: b(self.valid),
            _pad: 0,
        }
    }
    fn from_msg(x: &w::Horizon) -> Self {
        m::HorizonSample {
            k: x.header.step,
            t_ns: x.header.t_sim_ns,
            roll_rad: x.roll_rad,
            pitch_rad: x.pitch_rad,
            valid: x.valid != 0,
        }
    }
}

impl Wire for m::SunSample {
    type Msg = w::Sun;
    fn to_msg(&self, header: Header) -> w::Sun {
        w::Sun {
            header,
            yaw_rad: self.yaw_rad,
            sun_b: self.sun_b,
            valid: b(self.valid),
            _pad: 0,
        }
    }
    fn from_msg(x: &w::Sun) -> Self {
        m::SunSample {
            k: x.header.step,
            t_ns: x.header.t_sim_ns,
            yaw_rad: x.yaw_rad,
            sun_b: x.sun_b,
            valid: x.valid != 0,
        }
    }
}

impl Wire for m::Estimate {
    type Msg = w::Estimate;
    fn to_msg(&self, header: Header) -> w::Estimate {
        w::Estimate {
            header,
            angles_rad: self.angles_rad,
            drift_b_rps: self.drift_b_rps,
            p_row_major: self.p_row_major,
            rate_cal_b_rps: self.rate_cal_b_rps,
            innovation_rad: self.innovation_rad,
            nis: self.nis,
            n_obs: self.n_obs,
            status: self.status,
        }
    }
    fn from_msg(x: &w::Estimate) -> Self {
        m::Estimate {
            k: x.header.step,
            t_ns: x.header.t_sim_ns,
            angles_rad: x.angles_rad,
            drift_b_rps: x.drift_b_rps,
            p_row_major: x.p_row_major,
            rate_cal_b_rps: x.rate_cal_b_rps,
            innovation_rad: x.innovation_rad,
            nis: x.nis,
            n_obs: x.n_obs,
            status: x.status,
        }
    }
}

impl Wire for m::TorqueCmd {
    type Msg = w::Command;
    fn to_msg(&self, header: Header) -> w::Command {
        w::Command {
            header,
            torque_b_nm: self.torque_b_nm,
            torque_unsat_b_nm: self.torque_unsat_b_nm,
            saturated: self.saturated,
            status: self.status,
        }
    }
    fn from_msg(x: &w::Command) -> Self {
        m::TorqueCmd {
            k: x.header.step,
            t_ns: x.header.t_sim_ns,
            torque_b_nm: x.torque_b_nm,
            torque_unsat_b_nm: x.torque_unsat_b_nm,
            saturated: x.saturated,
            status: x.status,
        }
    }
}

/// A header for step `k` at `t_ns`, continuing the chain that started at
/// `origin_mono_ns`.
pub fn header(k: u64, t_ns: u64, origin_mono_ns: u64, flags: u32) -> Header {
    Header {
        step: k,
        t_sim_ns: t_ns,
        t_origin_mono_ns: origin_mono_ns,
        flags,
        ..Header::default()
    }
}

/// A role name as the NUL-padded field of `ready` and `consumed` (cut at
/// 16 bytes).
pub fn role_field(name: &str) -> [u8; 16] {
    let mut f = [0u8; 16];
    for (i, b) in name.bytes().take(f.len()).enumerate() {
        f[i] = b;
    }
    f
}
