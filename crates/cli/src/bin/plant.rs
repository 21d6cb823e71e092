//! atitude-plant: the truth dynamics. Owns simulated time: publishes the
//! truth of step k, and at control instants waits for the command of step k
//! (and for the recorder to be within its lag) before integrating to k+1.

use std::collections::BTreeSet;

use atitude::app::{CommonArgs, Ctx, Fail, main_with, ready_role};
use atitude_msgs::{Command, FLAG_EMPTY, FLAG_LAST, Progress, Ready, Truth};
use atitude_runtime::convert::{Wire, header};
use atitude_runtime::cycle::{Flow, RunError, cycle};
use atitude_runtime::monotonic_ns;
use atitude_runtime::port::Check;
use atitude_sim::scenario::ROLES;
use clap::Parser;

/// The truth plant: rigid body, reaction wheels, gravity gradient,
/// disturbances, orbit, Sun. Runs in lockstep with the other roles of the
/// scenario, in the domain given by --domain or $ATITUDE_DOMAIN.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    main_with("plant", || run(atitude::app::setup("plant", &args.common)?))
}

fn run(ctx: Ctx) -> Result<(), Fail> {
    let p = ctx.sc.params();
    let mut plant = atitude_sim::harness::plant(&p, ctx.sc.seed);
    let mut truth_out = ctx.output::<Truth>()?;
    let mut cmd_in = ctx.sparse::<Command>()?;
    let mut progress_in = ctx.input::<Progress>(Check::Any)?;
    let mut ready_in = ctx.input::<Ready>(Check::Any)?;
    let (l_cmd, l_prog, l_ready) = (
        ctx.listener::<Command>()?,
        ctx.listener::<Progress>()?,
        ctx.listener::<Ready>()?,
    );

    // barrier: every other role has its ports
    let expected: BTreeSet<&str> = ROLES.iter().copied().filter(|r| *r != "plant").collect();
    let mut seen = BTreeSet::new();
    cycle(&ctx.startup, &[&l_ready], || {
        let n = ready_in.drain().map_err(|e| ctx.port(e))?;
        while let Some(r) = ready_in.pop() {
            seen.insert(ready_role(&r));
        }
        if expected.iter().all(|r| seen.contains(*r)) {
            return Ok(Flow::Done);
        }
        Ok(Flow::Wait {
            topic: "atitude/ready",
            step: 0,
            progressed: n > 0,
        })
    })
    .map_err(|e| match e {
        RunError::Timeout { .. } => {
            let missing: Vec<&str> = expected
                .iter()
                .copied()
                .filter(|r| !seen.contains(*r))
                .collect();
            Fail::Other(format!(
                "plant: roles {} did not come up within {} s",
                missing.join(", "),
                ctx.sc.runtime.startup_timeout_s
            ))
        }
        e => Fail::Run(e),
    })?;
    tracing::info!("all roles ready, starting at step 0");
    let t0 = std::time::Instant::now();

    let n = ctx.n_steps;
    let ctl = ctx.ctl_steps as u64;
    let lag = ctx.sc.runtime.recorder_lag_periods * ctl;
    let mut held = [0.0; 3];
    let mut published = false;
    let mut have_cmd = false;
    let mut recorded: Option<u64> = None;
    cycle(&ctx.cfg, &[&l_cmd, &l_prog], || {
        let mut progressed = false;
        progressed |= cmd_in.drain().map_err(|e| ctx.port(e))? > 0;
        progress_in.drain().map_err(|e| ctx.port(e))?;
        while let Some(pr) = progress_in.pop() {
            recorded = Some(pr.header.step);
        }
        loop {
            let k = plant.k();
            if !published {
                let t = plant.truth();
                let flags = if k == n { FLAG_LAST } else { 0 };
                truth_out
                    .publish(t.to_msg(header(k, t.t_ns, monotonic_ns(), flags)))
                    .map_err(|e| ctx.port(e))?;
                published = true;
                progressed = true;
                if k == n {
                    truth_out.flush().map_err(|e| ctx.port(e))?;
                    return Ok(Flow::Done);
                }
            }
            if k.is_multiple_of(ctl) {
                if !have_cmd {
                    match cmd_in.front() {
                        Some(c) if c.header.step == k => {
                            if c.header.flags & FLAG_EMPTY == 0 {
                                held = c.torque_b_nm;
                            }
                            cmd_in.pop();
                            have_cmd = true;
                        }
                        Some(c) => {
                            return Err(RunError::Component {
                                role: "plant".into(),
                                reason: format!(
                                    "topic `atitude/command`: expected the command of step {k}, got step {}",
                                    c.header.step
                                ),
                            });
                        }
                        None => {
                            truth_out.flush().map_err(|e| ctx.port(e))?;
                            return Ok(Flow::Wait {
                                topic: "atitude/command",
                                step: k,
                                progressed,
                            });
                        }
                    }
                }
                if k >= lag && recorded.is_none_or(|r| r < k - lag) {
                    truth_out.flush().map_err(|e| ctx.port(e))?;
                    return Ok(Flow::Wait {
                        topic: "atitude/progress",
                        step: k - lag,
                        progressed,
                    });
                }
            }
            plant.step(&held);
            published = false;
            have_cmd = false;
        }
    })?;
    let wall = t0.elapsed().as_secs_f64();
    tracing::info!(
        steps = n + 1,
        wall_s = wall,
        sim_s_per_wall_s = atitude_model::ns_to_s(plant.t_ns()) / wall,
        "loop finished"
    );
    Ok(())
}
