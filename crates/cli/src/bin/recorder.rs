//! atitude-recorder: writes every message of every topic to the run log,
//! in arrival order, flushed after every batch, so that a crash of any
//! process (the recorder included) leaves a log readable up to its last
//! complete record. Publishes its progress so the plant never runs more
//! than a few control periods ahead of it.

use std::path::{Path, PathBuf};

use atitude::app::{CommonArgs, Ctx, Fail, Ipc, main_with};
use atitude_msgs::{Command, Estimate, Gyro, GyroTruth, Horizon, Message, Progress, Sun, Truth};
use atitude_runtime::convert::header;
use atitude_runtime::cycle::{Flow, RunError, cycle};
use atitude_runtime::log::{LogWriter, Record};
use atitude_runtime::port::Input;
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
    main_with("recorder", || {
        run(atitude::app::setup("recorder", &args.common)?, &args.log)
    })
}

/// Drain one input into the log; returns how many arrived.
fn take<T: Message>(
    ctx: &Ctx,
    input: &mut Input<Ipc, T>,
    log: &mut LogWriter,
    wrap: fn(T) -> Record,
) -> Result<usize, RunError> {
    let n = input.drain().map_err(|e| ctx.port(e))?;
    while let Some(m) = input.pop() {
        log.append(&wrap(m)).map_err(|e| io_err(log, e))?;
    }
    Ok(n)
}

fn io_err(log: &LogWriter, e: std::io::Error) -> RunError {
    RunError::Component {
        role: "recorder".into(),
        reason: format!("writing {}: {e}", log.path().display()),
    }
}

/// The recorder's inputs.
struct Streams {
    truth: Input<Ipc, Truth>,
    gyro: Input<Ipc, Gyro>,
    gyro_truth: Input<Ipc, GyroTruth>,
    horizon: Input<Ipc, Horizon>,
    sun: Input<Ipc, Sun>,
    estimate: Input<Ipc, Estimate>,
    command: Input<Ipc, Command>,
}

/// What one batch found.
struct Status {
    arrived: usize,
    /// The stream with the fewest messages, and how many it has: every
    /// stream is logged up to step `count − 1`.
    slowest: (&'static str, u64),
    done: bool,
}

impl Streams {
    fn batch(&mut self, ctx: &Ctx, log: &mut LogWriter) -> Result<Status, RunError> {
        let mut n = take(ctx, &mut self.truth, log, Record::Truth)?;
        n += take(ctx, &mut self.gyro, log, Record::Gyro)?;
        n += take(ctx, &mut self.gyro_truth, log, Record::GyroTruth)?;
        n += take(ctx, &mut self.horizon, log, Record::Horizon)?;
        n += take(ctx, &mut self.sun, log, Record::Sun)?;
        n += take(ctx, &mut self.estimate, log, Record::Estimate)?;
        n += take(ctx, &mut self.command, log, Record::Command)?;
        if n > 0 {
            log.flush().map_err(|e| io_err(log, e))?;
        }
        let counts = [
            ("atitude/truth", self.truth.received()),
            ("atitude/gyro", self.gyro.received()),
            ("atitude/gyro_truth", self.gyro_truth.received()),
            ("atitude/horizon", self.horizon.received()),
            ("atitude/sun", self.sun.received()),
            ("atitude/estimate", self.estimate.received()),
        ];
        let slowest = counts.into_iter().min_by_key(|c| c.1).expect("six streams");
        let done = self.truth.last_seen()
            && self.gyro.last_seen()
            && self.gyro_truth.last_seen()
            && self.horizon.last_seen()
            && self.sun.last_seen()
            && self.estimate.last_seen()
            && self.command.last_seen();
        Ok(Status {
            arrived: n,
            slowest,
            done,
        })
    }
}

fn run(ctx: Ctx, path: &Path) -> Result<(), Fail> {
    let mut log = LogWriter::create(path)
        .map_err(|e| Fail::Other(format!("cannot create log {}: {e}", path.display())))?;
    let mut st = Streams {
        truth: ctx.stream()?,
        gyro: ctx.stream()?,
        gyro_truth: ctx.stream()?,
        horizon: ctx.stream()?,
        sun: ctx.stream()?,
        estimate: ctx.stream()?,
        command: ctx.sparse()?,
    };
    if ctx.sc.clock == atitude_sim::scenario::Clock::Realtime {
        // nobody waits for the recorder in realtime: count what it missed
        st.truth.tolerate_gaps();
        st.gyro.tolerate_gaps();
        st.gyro_truth.tolerate_gaps();
        st.horizon.tolerate_gaps();
        st.sun.tolerate_gaps();
        st.estimate.tolerate_gaps();
        st.command.tolerate_gaps();
    }
    let mut progress = ctx.output::<Progress>()?;
    let ls = [
        ctx.listener::<Truth>()?,
        ctx.listener::<Gyro>()?,
        ctx.listener::<GyroTruth>()?,
        ctx.listener::<Horizon>()?,
        ctx.listener::<Sun>()?,
        ctx.listener::<Estimate>()?,
        ctx.listener::<Command>()?,
    ];
    let lr: Vec<_> = ls.iter().collect();
    ctx.announce_until("atitude/truth", &lr, || {
        Ok(st.batch(&ctx, &mut log)?.arrived > 0)
    })?;
    let mut reported = 0u64;
    // in realtime the recorder is off the hot path: it drains on a 10 ms
    // tick instead of waking on every message
    let realtime = ctx.sc.clock == atitude_sim::scenario::Clock::Realtime;
    let cfg = if realtime {
        atitude_runtime::CycleCfg {
            tick: Some(std::time::Duration::from_millis(10)),
            ..ctx.cfg.clone()
        }
    } else {
        ctx.cfg.clone()
    };
    let wake: Vec<_> = if realtime { Vec::new() } else { lr.clone() };
    cycle(&cfg, &wake, || {
        let s = st.batch(&ctx, &mut log)?;
        if s.done {
            return Ok(Flow::Done);
        }
        let (topic, count) = s.slowest;
        if count > reported {
            reported = count;
            let mut pmsg = Progress::zeroed();
            pmsg.header = header(count - 1, 0, 0, 0);
            pmsg.records = log.records();
            progress.publish(pmsg).map_err(|e| ctx.port(e))?;
            progress.flush().map_err(|e| ctx.port(e))?;
        }
        Ok(Flow::Wait {
            topic,
            step: count,
            progressed: s.arrived > 0,
        })
    })?;
    log.sync().map_err(|e| Fail::Run(io_err(&log, e)))?;
    let lost = st.truth.lost()
        + st.gyro.lost()
        + st.gyro_truth.lost()
        + st.horizon.lost()
        + st.sun.lost()
        + st.estimate.lost()
        + st.command.lost();
    if lost > 0 {
        tracing::warn!(lost, "messages overwritten before the recorder read them");
    }
    tracing::info!(records = log.records(), lost, path = %path.display(), "log complete");
    Ok(())
}
