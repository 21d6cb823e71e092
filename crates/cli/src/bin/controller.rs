//! atitude-controller: the kinematic control law (A, B or C). Reads every
//! estimate; at control instants publishes the body torque command. In an
//! open-loop scenario it plays the scenario's torque profile instead, one
//! command per base step.

use atitude::app::{CommonArgs, Ctx, Fail, empty_flags, main_with};
use atitude_model::types::{Estimate as EstimateV, TorqueCmd};
use atitude_msgs::{Command, Estimate, FLAG_LAST};
use atitude_runtime::convert::{Wire, header};
use atitude_runtime::cycle::{Flow, cycle};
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
    let mut est_in = ctx.stream::<Estimate>()?;
    let mut out = ctx.output::<Command>()?;
    let l = ctx.listener::<Estimate>()?;
    ctx.announce_until("atitude/estimate", &[&l], || {
        Ok(est_in.drain().map_err(|e| ctx.port(e))? > 0)
    })?;
    cycle(&ctx.cfg, &[&l], || {
        let mut progressed = est_in.drain().map_err(|e| ctx.port(e))? > 0;
        while let Some(m) = est_in.pop() {
            let h = m.header;
            let last = h.flags & FLAG_LAST != 0;
            let e = EstimateV::from_msg(&m);
            let cmd = match &mut act {
                Actuation::Controller(c) => c.on_estimate(&e),
                Actuation::Profile(p) => Some(TorqueCmd {
                    k: e.k,
                    t_ns: e.t_ns,
                    torque_b_nm: p.at(atitude_model::ns_to_s(e.t_ns)),
                    ..TorqueCmd::default()
                }),
            };
            match cmd {
                Some(c) => out
                    .publish(c.to_msg(header(
                        h.step,
                        h.t_sim_ns,
                        h.t_origin_mono_ns,
                        h.flags & FLAG_LAST,
                    )))
                    .map_err(|e| ctx.port(e))?,
                None if last => {
                    let mut c = Command::zeroed();
                    c.header = header(h.step, h.t_sim_ns, h.t_origin_mono_ns, empty_flags(true));
                    out.publish(c).map_err(|e| ctx.port(e))?;
                }
                None => {}
            }
            progressed = true;
            if last {
                out.flush().map_err(|e| ctx.port(e))?;
                return Ok(Flow::Done);
            }
        }
        out.flush().map_err(|e| ctx.port(e))?;
        Ok(Flow::Wait {
            topic: "atitude/estimate",
            step: est_in.next_step(),
            progressed,
        })
    })?;
    Ok(())
}
