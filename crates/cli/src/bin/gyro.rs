//! atitude-gyro: the three-axis gyro block. For every truth sample publishes
//! the measured rate (topic `gyro`) and the true drift (topic `gyro_truth`,
//! for the recorder).

use atitude::app::{CommonArgs, Ctx, Fail, main_with};
use atitude_model::types::Truth as TruthV;
use atitude_msgs::{FLAG_LAST, Gyro, GyroTruth, Truth};
use atitude_runtime::convert::{Wire, header};
use atitude_runtime::cycle::{Flow, cycle};
use clap::Parser;

/// The gyro block: w̄ = ω + b + n, drift random walk. Runs in lockstep or realtime in the
/// domain given by --domain or $ATITUDE_DOMAIN.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    main_with("gyro", || run(atitude::app::setup("gyro", &args.common)?))
}

fn run(ctx: Ctx) -> Result<(), Fail> {
    let p = ctx.sc.params();
    let mut gyro = atitude_sim::harness::gyro(&p, ctx.sc.seed);
    let mut truth_in = ctx.stream::<Truth>()?;
    let mut out = ctx.output::<Gyro>()?;
    let mut out_truth = ctx.output::<GyroTruth>()?;
    let l = ctx.listener::<Truth>()?;
    ctx.announce_until("atitude/truth", &[&l], || {
        Ok(truth_in.drain().map_err(|e| ctx.port(e))? > 0)
    })?;
    // steps not seen (a restart, or realtime losses): the model advances
    // over them on placeholders, so its noise and drift walk stay the seed's
    let mut next = 0u64;
    cycle(&ctx.cfg, &[&l], || {
        let mut progressed = truth_in.drain().map_err(|e| ctx.port(e))? > 0;
        while let Some(m) = truth_in.pop() {
            let h = m.header;
            for j in atitude::app::missed_steps(&mut next, h.step, ctx.n_steps) {
                gyro.sample(&ctx.placeholder_truth(j));
            }
            let (g, gt) = gyro.sample(&TruthV::from_msg(&m));
            let hdr = header(h.step, h.t_sim_ns, h.t_origin_mono_ns, h.flags & FLAG_LAST);
            out.publish(g.to_msg(hdr)).map_err(|e| ctx.port(e))?;
            out_truth.publish(gt.to_msg(hdr)).map_err(|e| ctx.port(e))?;
            progressed = true;
            if h.flags & FLAG_LAST != 0 {
                out.flush().map_err(|e| ctx.port(e))?;
                out_truth.flush().map_err(|e| ctx.port(e))?;
                return Ok(Flow::Done);
            }
        }
        out.flush().map_err(|e| ctx.port(e))?;
        out_truth.flush().map_err(|e| ctx.port(e))?;
        Ok(Flow::Wait {
            topic: "atitude/truth",
            step: truth_in.next_step(),
            progressed,
        })
    })?;
    Ok(())
}
