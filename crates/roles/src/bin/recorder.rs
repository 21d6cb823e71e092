//! atitude-recorder: writes every message of every topic it reads in the
//! loop's graph to the run log, in arrival order, flushed after every
//! batch, so that a crash of any process (the recorder included) leaves a
//! log readable up to its last complete record. Publishes its progress so
//! the plant never runs more than a few control periods ahead of it.

use std::path::PathBuf;

use atitude_msgs::Role;
use atitude_runtime::role::{self, CommonArgs};
use clap::Parser;

/// The recorder: logs every topic of the loop (bincode 2, framed, CRC per
/// record). Read the log with `atitude export LOG`.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Log file to write.
    #[arg(long, default_value = "record.log")]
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
