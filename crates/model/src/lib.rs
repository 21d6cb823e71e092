//! Pure algorithms of the Ferraresi & Orlando attitude loop.
//!
//! Nothing in this crate touches IPC, files, clocks or a global RNG: every
//! function takes its inputs (time as integer nanoseconds included) and
//! returns its outputs. The in-process harness (`atitude-sim`) and the
//! multi-process runtime drive the very same structs, which is what makes a
//! lockstep multi-process run bit-identical to the in-process one.
//!
//! Conventions (see `docs/conventions.md`):
//! - frame I is inertial, O the orbit frame (x along velocity, y along the
//!   orbit normal, z to zenith) rotating at `+w0` about its own `+y`, B the body;
//! - `a = [roll, pitch, yaw]` are the small angles of B relative to O, in rad;
//! - `q_bi` is the Hamilton unit quaternion, scalar first, with `v_B = R(q_bi) v_I`;
//! - SI units unless a name says otherwise (`_deg`, `_deg_h`, ...).

pub mod control;
pub mod discrete;
pub mod estimator;
pub mod faults;
pub mod integrity;
pub mod kf;
pub mod params;
pub mod plant;
pub mod rng;
pub mod rot;
pub mod schedule;
pub mod sensors;
pub mod time;
pub mod types;

pub use time::{Nanos, ns_to_s, s_to_ns};

/// Degrees to radians.
pub const DEG: f64 = std::f64::consts::PI / 180.0;
/// One degree per hour in rad/s.
pub const DEG_PER_H: f64 = DEG / 3600.0;
/// Nanoseconds per second.
pub const NS_PER_S: u64 = Nanos::PER_S;
