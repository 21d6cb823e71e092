//! atitude-controller: the kinematic control law (A, B or C). Reads every
//! estimate; at control instants publishes the body torque command. In an
//! open-loop scenario it plays the scenario's torque profile instead, one
//! command per base step.

use atitude_model::types::TorqueCmd;
use atitude_msgs::Role;
use atitude_runtime::role::{self, RoleError};
use atitude_sim::harness::{Actuation, Components};

fn main() -> std::process::ExitCode {
    role::main(Role::Controller.spec(), |ctx| {
        let mut act = Components::new(&ctx.sc)
            .map_err(|e| RoleError::Setup {
                role: Role::Controller.name(),
                what: "loading the torque profile".into(),
                source: Some(Box::new(e)),
            })?
            .actuation;
        role::controller_role(ctx, |e| match &mut act {
            Actuation::Controller(c) => c.on_estimate(e),
            Actuation::Profile(p) => Some(TorqueCmd {
                k: e.k,
                t_ns: e.t_ns,
                torque_b_nm: p.at(atitude_model::ns_to_s(e.t_ns)),
                ..TorqueCmd::default()
            }),
        })
    })
}
