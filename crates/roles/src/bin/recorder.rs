//! atitude-recorder: writes every message of every topic it reads in the
//! loop's graph to the run's flight log (MCAP), in arrival order, a chunk
//! at least every second of simulated time, so that a crash of any process
//! (the recorder included) leaves a log readable up to its last chunk.
//! Publishes its progress so the plant never runs more than a few control
//! periods ahead of it.

use std::path::PathBuf;

use atitude_msgs::Role;
use atitude_runtime::role::{self, CommonArgs};
use clap::Parser;

/// The recorder: logs every topic of the loop to an MCAP flight log (ROS 2
/// CDR messages, uncompressed chunks, one at least every simulated second;
/// `atitude run` compresses it when the run is over) that Foxglove opens as
/// it is. Read it with `atitude export LOG`.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Flight log to write.
    #[arg(long, default_value = "flight.mcap")]
    log: PathBuf,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let me = Role::Recorder.spec();
    role::main_with(me, || {
        let ctx = role::setup(me, &args.common)?;
        role::record::run(&ctx, &args.log)
    })
}
