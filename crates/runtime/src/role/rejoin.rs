//! Rejoining a lockstep run: a role the launcher restarted after its
//! process died rebuilds its state from the run's flight log, then goes on
//! where the dead process stopped, so that the run ends exactly as if
//! nothing had happened (docs/runtime.md §12.1).
//!
//! Every role is deterministic given its inputs and its seed, and the
//! recorder logs every input. The restarted process:
//!
//! 1. creates all its ports, as at start-up (from then on every message
//!    published on its inputs reaches it);
//! 2. waits for the recorder to say that the log on disk holds everything
//!    published since (a `progress` message with `FLAG_FLUSHED` whose
//!    `t_origin_mono_ns` is later than step 1; the recorder writes its log
//!    out whenever the loop has been idle for [`IDLE_FLUSH`], which a dead
//!    role makes it);
//! 3. reads the log, queues each input's messages from step 0 in its input
//!    ([`Input::preload`]), and tells each output what the dead process
//!    had published ([`Output::resume`]);
//! 4. runs its ordinary loop: the replayed inputs take it, through the same
//!    code and the same noise draws, to the state the dead process had; the
//!    outputs of those steps are dropped but for the last control period's,
//!    which are sent again (a reader may have lost the dead process's
//!    unread messages with its resources; it drops those it has), the
//!    sequence numbers go on from the dead process's, and live inputs the
//!    log already held are dropped. Its readers see one unbroken stream.
//!
//! The launcher asks for this with [`REJOIN_ENV`] (the log's path) when it
//! restarts a role of a lockstep run; without it a role starts from step 0.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use atitude_msgs::{FLAG_FLUSHED, Message, Progress};

use super::{Ctx, Ipc};
use crate::cycle::{CycleCfg, Flow, RunError, cycle};
use crate::log::{self, Record};
use crate::monotonic_ns;
use crate::port::{Check, Input, Output};

/// Environment variable in which the launcher gives a role it restarts in
/// a lockstep run the path of the run's flight log.
pub const REJOIN_ENV: &str = "ATITUDE_REJOIN";

/// The recorder writes its log out once the loop has been idle this long
/// (lockstep), and then says so on `progress` every such interval.
pub const IDLE_FLUSH: Duration = Duration::from_millis(5);

/// The run so far, read back from the log by a restarted role.
pub struct Replay {
    records: Vec<Record>,
    /// Messages of each output sent again: as many as a reader may have
    /// had unread (one control period of a stream, docs/runtime.md §8).
    resend: usize,
    /// Wall time spent waiting for the recorder, then reading the log.
    pub waited: Duration,
    pub read: Duration,
}

impl Replay {
    /// Queue the logged messages of `inp`'s topic in it, from step 0.
    pub fn feed<T: Message>(&self, ctx: &Ctx, inp: &mut Input<Ipc, T>) -> Result<usize, RunError> {
        inp.preload(log::messages::<T>(&self.records))
            .map_err(|e| ctx.port(e))
    }

    /// Continue `out` after what the dead process published on it, sending
    /// its last `resend` messages again (the same sequence numbers and
    /// data, the timing stamps aside: the replay computes them anew): a reader may have lost
    /// those it had not read when the dead process's resources were
    /// removed, and it drops those it has ([`Input::drain`]). Returns the
    /// step of the last message not sent again.
    pub fn resume<T: Message>(&self, out: &mut Output<Ipc, T>) -> Option<u64> {
        let through = self
            .records
            .iter()
            .rev()
            .filter(|r| r.topic == T::TOPIC)
            .nth(self.resend)
            .map(Record::header);
        out.resume(through.map_or(0, |h| h.seq + 1), through.map(|h| h.step));
        through.map(|h| h.step)
    }

    /// Records read from the log.
    pub fn records(&self) -> usize {
        self.records.len()
    }
}

impl Ctx {
    /// In a role restarted in a lockstep run ([`REJOIN_ENV`] set), after all
    /// its ports exist: wait until the recorder has written out everything
    /// published so far, and read the log. `None` in a role started with
    /// the run, or in realtime, where a restarted role joins the running
    /// loop at its current step instead.
    pub fn rejoin(&self) -> Result<Option<Replay>, RunError> {
        let Some(path) = std::env::var_os(REJOIN_ENV).map(PathBuf::from) else {
            return Ok(None);
        };
        if self.realtime() {
            return Ok(None);
        }
        let ports_from = monotonic_ns();
        let t0 = Instant::now();
        let mut progress = self.input::<Progress>(Check::Any)?;
        let l = self.listener::<Progress>()?;
        let cfg = CycleCfg {
            tick: Some(IDLE_FLUSH),
            spin: Duration::ZERO,
            ..self.cfg.clone()
        };
        cycle(&cfg, &[&l], || {
            progress.drain().map_err(|e| self.port(e))?;
            let mut flushed = false;
            while let Some(p) = progress.pop() {
                let h = p.header;
                flushed |= h.flags & FLAG_FLUSHED != 0 && h.t_origin_mono_ns >= ports_from;
            }
            Ok(if flushed {
                Flow::Done
            } else {
                Flow::Wait {
                    topic: Progress::TOPIC,
                    step: 0,
                    progressed: false,
                }
            })
        })?;
        let waited = t0.elapsed();
        let t1 = Instant::now();
        let contents = log::read(&path).map_err(|e| {
            self.fail(format!(
                "cannot rebuild its state: {}",
                crate::exit::chain(&e)
            ))
        })?;
        let replay = Replay {
            records: contents.records,
            resend: self.queue,
            waited,
            read: t1.elapsed(),
        };
        tracing::info!(
            log = %path.display(),
            records = replay.records(),
            waited_ms = replay.waited.as_secs_f64() * 1e3,
            read_ms = replay.read.as_secs_f64() * 1e3,
            "rejoining the run: replaying the log"
        );
        Ok(Some(replay))
    }
}

/// What a restarted role says before it replays: where its first output
/// goes (its last [`Replay::resume`] messages again, then new ones).
pub fn resuming(replay: &Replay, resumed: Option<u64>) {
    tracing::info!(
        through_step = resumed,
        "replaying {} logged messages; the first output sent is for step {}",
        replay.records(),
        resumed.map_or(0, |s| s + 1)
    );
}
