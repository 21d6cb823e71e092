//! atitude-controller: the kinematic control law (A, B or C). Reads every
//! estimate; at control instants publishes the body torque command. In an
//! open-loop scenario it plays the scenario's torque profile instead, one
//! command per base step.

use atitude::app::{CommonArgs, Ctx, Fail, controller_role, main_with};
use atitude_model::types::TorqueCmd;
use atitude_sim::harness::{Actuation, Components};
use clap::Parser;

/// The controller: reaction-wheel torques from the small-angle kinematics
/// and the estimate, never the dynamics. Runs in lockstep or realtime (the scenario's clock) in the domain
/// given by --domain or $ATITUDE_DOMAIN.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    main_with("controller", || {
        run(atitude::app::setup("controller", &args.common)?)
    })
}

fn run(ctx: Ctx) -> Result<(), Fail> {
    let mut act = Components::new(&ctx.sc)
        .map_err(|e| Fail::Config(e.to_string()))?
        .actuation;
    controller_role(ctx, |e| match &mut act {
        Actuation::Controller(c) => c.on_estimate(e),
        Actuation::Profile(p) => Some(TorqueCmd {
            k: e.k,
            t_ns: e.t_ns,
            torque_b_nm: p.at(atitude_model::ns_to_s(e.t_ns)),
            ..TorqueCmd::default()
        }),
    })
}
