//! pd-controller: the controller role played by a law a user could have
//! written, with no change to the rest of the loop: a PD on the estimate,
//!
//! τ_i = −J_i (k_p a_i + k_d ȧ_i),   k_p = ω_n², k_d = 2 ζ ω_n,
//!
//! with ȧ from the paper's kinematics (docs/conventions.md):
//! ȧx = ωx − w0·az, ȧy = ωy − w0, ȧz = ωz + w0·ax, where ω is the
//! estimator's calibrated body rate. Clamped to the wheels' torque limit.
//! The same law as `examples/python/pd_controller.py`.
//!
//! Selected by a scenario (`launch/rust-pd-controller.toml`):
//! `[roles.controller] exec = "../target/release/pd-controller"`. The
//! lockstep protocol (what to wait for, what to publish, how to end) is
//! `atitude_runtime::role::controller_role`; the law is all this file has
//! to say. It links the runtime and the messages, not the command.

use atitude_model::types::{Estimate, TorqueCmd};
use atitude_msgs::Role;
use atitude_runtime::role::{CommonArgs, RoleError, controller_role, main_with, setup};
use clap::Parser;

/// A PD controller for the atitude loop (the controller role). The
/// launcher passes --scenario and --domain; the gains come from the
/// scenario's `[roles.controller] args`.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Closed-loop natural frequency ω_n, rad/s.
    #[arg(long, default_value_t = 0.1)]
    bandwidth_rad_s: f64,
    /// Damping ratio ζ.
    #[arg(long, default_value_t = 0.9)]
    damping: f64,
}

/// The PD law: the torque (N m, in B) for one estimate, and which axes
/// were clamped.
struct Pd {
    inertia_kgm2: [f64; 3],
    w0_rps: f64,
    kp: f64,
    kd: f64,
    max_torque_nm: f64,
    ctl_steps: u64,
}

impl Pd {
    fn command(&self, e: &Estimate) -> Option<TorqueCmd> {
        if !e.k.is_multiple_of(self.ctl_steps) {
            return None;
        }
        let (a, w) = (e.angles_rad, e.rate_cal_b_rps);
        let da = [
            w[0] - self.w0_rps * a[2],
            w[1] - self.w0_rps,
            w[2] + self.w0_rps * a[0],
        ];
        let mut cmd = TorqueCmd {
            k: e.k,
            t_ns: e.t_ns,
            ..TorqueCmd::default()
        };
        for i in 0..3 {
            let tau = -self.inertia_kgm2[i] * (self.kp * a[i] + self.kd * da[i]);
            cmd.torque_unsat_b_nm[i] = tau;
            cmd.torque_b_nm[i] = tau.clamp(-self.max_torque_nm, self.max_torque_nm);
            if tau.abs() > self.max_torque_nm {
                cmd.saturated |= 1 << i;
            }
        }
        Some(cmd)
    }
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let me = Role::Controller.spec();
    main_with(me, || {
        if !(args.bandwidth_rad_s > 0.0 && args.damping > 0.0) {
            return Err(RoleError::Usage(
                "--bandwidth-rad-s and --damping must be positive".into(),
            ));
        }
        let ctx = setup(me, &args.common)?;
        let p = ctx.sc.params();
        let pd = Pd {
            inertia_kgm2: p.spacecraft.nominal_inertia_kgm2,
            w0_rps: p.orbit.w0_rps(),
            kp: args.bandwidth_rad_s * args.bandwidth_rad_s,
            kd: 2.0 * args.damping * args.bandwidth_rad_s,
            max_torque_nm: p.spacecraft.max_torque_nm,
            ctl_steps: ctx.sc.ctl_steps(),
        };
        controller_role(ctx, |e| pd.command(e))
    })
}
