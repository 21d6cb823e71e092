//! atitude-horizon: the horizon sensor: roll and pitch of B relative to O, white noise and optional bias, at its own rate (empty step markers in between).

use atitude::app::{CommonArgs, Ctx, Fail, main_with};
use clap::Parser;

/// The horizon sensor. Runs in lockstep or realtime (the scenario's clock) in the domain given by --domain or
/// $ATITUDE_DOMAIN.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    main_with("horizon", || {
        run(atitude::app::setup("horizon", &args.common)?)
    })
}

fn run(ctx: Ctx) -> Result<(), Fail> {
    let mut sensor = atitude_sim::harness::horizon(&ctx.sc.params(), ctx.sc.seed);
    atitude::app::sensor_role(ctx, |t| sensor.sample(t))
}
