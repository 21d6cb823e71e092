//! The recorder role: one stream per topic it reads in the loop's graph,
//! every message written to the run's flight log (`crate::log`, MCAP) in
//! arrival order, a chunk finished at least every second of simulated time,
//! so that a crash of any process (the recorder included) leaves a log
//! readable up to its last chunk. It publishes its progress, so the clock
//! never runs more than a few control periods ahead of what is written.

use std::path::Path;
use std::time::{Duration, Instant};

use atitude_msgs::graph::{LOOP, Rate, Visit};
use atitude_msgs::{FLAG_FLUSHED, Message, Progress, TopicId};

use super::rejoin::IDLE_FLUSH;
use iceoryx2::port::listener::Listener;

use super::{Ctx, Ipc, RoleError};
use crate::convert::header;
use crate::cycle::{CycleCfg, Flow, RunError, cycle};
use crate::log::{FlightWriter, WriteError};
use crate::port::Input;

/// One logged topic: its input, drained into the log.
trait Stream {
    fn topic(&self) -> TopicId;
    /// Drain what has arrived into `log`; how many.
    fn take(&mut self, ctx: &Ctx, log: &mut FlightWriter) -> Result<usize, RunError>;
    fn received(&self) -> u64;
    fn last_seen(&self) -> bool;
    fn lost(&self) -> u64;
}

impl<T: Message> Stream for Input<Ipc, T> {
    fn topic(&self) -> TopicId {
        T::TOPIC
    }
    fn take(&mut self, ctx: &Ctx, log: &mut FlightWriter) -> Result<usize, RunError> {
        let n = self.drain().map_err(|e| ctx.port(e))?;
        while let Some(m) = self.pop() {
            log.append(&m).map_err(|e| io_err(ctx, e))?;
        }
        Ok(n)
    }
    fn received(&self) -> u64 {
        Input::received(self)
    }
    fn last_seen(&self) -> bool {
        Input::last_seen(self)
    }
    fn lost(&self) -> u64 {
        Input::lost(self)
    }
}

fn io_err(ctx: &Ctx, e: WriteError) -> RunError {
    ctx.fail(crate::exit::chain(&e))
}

/// Opens the input of one topic, with its listener.
struct Open<'a>(&'a Ctx);

impl Visit for Open<'_> {
    type Out = Result<(Box<dyn Stream>, Listener<Ipc>), RunError>;
    fn visit<T: Message>(self) -> Self::Out {
        Ok((Box::new(self.0.reader::<T>()?), self.0.listener::<T>()?))
    }
}

/// What one batch found.
struct Status {
    arrived: usize,
    /// The stream (one message per base step) with the fewest messages, and
    /// how many it has: every stream is logged up to step `count − 1`.
    slowest: (TopicId, u64),
    done: bool,
}

/// What is on disk: every stream up to step `count − 1` (the slowest
/// stream's count at the last commit).
struct OnDisk {
    count: u64,
    /// Steps of a control period: the log is handed to the OS at least
    /// whenever the slowest stream passes a control instant, where the
    /// lockstep plant waits for it.
    ctl: u64,
}

fn batch(
    ctx: &Ctx,
    streams: &mut [Box<dyn Stream>],
    log: &mut FlightWriter,
    disk: &mut OnDisk,
) -> Result<Status, RunError> {
    let mut n = 0;
    for s in streams.iter_mut() {
        n += s.take(ctx, log)?;
    }
    let slowest = streams
        .iter()
        .filter(|s| s.topic().spec().rate == Rate::Step)
        .map(|s| (s.topic(), s.received()))
        .min_by_key(|c| c.1)
        .unwrap_or((TopicId::Truth, 0));
    if n > 0 {
        let count = slowest.1;
        // a control instant passed: steps 0 … count − 1 hold more of them
        // than what is on disk
        let instants = |c: u64| c.div_ceil(disk.ctl.max(1));
        let instant = instants(count) > instants(disk.count);
        let committed = if instant {
            log.write_out().map(|()| true)
        } else {
            log.batch_done()
        };
        if committed.map_err(|e| io_err(ctx, e))? {
            disk.count = count;
        }
    }
    Ok(Status {
        arrived: n,
        slowest,
        done: streams.iter().all(|s| s.last_seen()),
    })
}

/// Run the recorder into the log at `path`.
pub fn run(ctx: &Ctx, path: &Path) -> Result<(), RoleError> {
    let mode = crate::log::Mode::Live;
    let mut log = FlightWriter::create(path, &LOOP, ctx.sc.ctl_steps(), metadata(ctx), mode)
        .map_err(|e| RoleError::Setup {
            role: ctx.role.name,
            what: format!("cannot create the log {}", path.display()),
            source: Some(Box::new(e)),
        })?;
    let (mut streams, listeners): (Vec<_>, Vec<_>) = LOOP
        .logged()
        .into_iter()
        .map(|t| t.visit(Open(ctx)))
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .unzip();
    let mut progress = ctx.output::<Progress>()?;
    let lr: Vec<&Listener<Ipc>> = listeners.iter().collect();
    let mut disk = OnDisk {
        count: 0,
        ctl: ctx.sc.ctl_steps(),
    };
    ctx.announce_until(TopicId::Truth, &lr, || {
        Ok(batch(ctx, &mut streams, &mut log, &mut disk)?.arrived > 0)
    })?;
    let mut reported = 0u64;
    // in realtime the recorder is off the hot path: it drains on a tick
    // instead of waking on every message, and hands what it drained to the
    // OS (at ×50, 5 ms is 0.25 s of simulated time that a crash can lose);
    // never more often than the plant ticks (at 100 Hz, pace 1: once per
    // tick, not twice). In lockstep it also wakes on a tick, to see that
    // the loop has gone idle
    let (cfg, wake) = if ctx.realtime() {
        let tick = Duration::from_nanos(ctx.sc.tick_period_ns());
        let cfg = CycleCfg {
            tick: Some(crate::log::COMMIT_EVERY_WALL.max(tick)),
            ..ctx.cfg.clone()
        };
        (cfg, Vec::new())
    } else {
        let cfg = CycleCfg {
            tick: Some(IDLE_FLUSH),
            ..ctx.cfg.clone()
        };
        (cfg, lr.clone())
    };
    let mut idle = Idle::new(!ctx.realtime());
    cycle(&cfg, &wake, || {
        // the clock is read only where the idle flush is on (lockstep)
        let started = if idle.on { crate::monotonic_ns() } else { 0 };
        let s = batch(ctx, &mut streams, &mut log, &mut disk)?;
        if s.done {
            return Ok(Flow::Done);
        }
        let (topic, count) = s.slowest;
        let flushed = idle.after_batch(s.arrived > 0, started, &mut log);
        let flushed = flushed.map_err(|e| io_err(ctx, e))?;
        if flushed.is_some() {
            disk.count = count;
        }
        // the progress is what is on disk: the lockstep plant runs at most
        // its lag ahead of what a crash leaves in the file
        let on_disk = disk.count;
        if on_disk > reported || flushed.is_some() {
            reported = reported.max(on_disk);
            let mut pmsg = Progress::zeroed();
            pmsg.header = match flushed {
                Some(drained_at) => header(on_disk.max(1) - 1, 0, drained_at, FLAG_FLUSHED),
                None => header(on_disk - 1, 0, 0, 0),
            };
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
    let records = log.records();
    let mut counts = std::collections::BTreeMap::new();
    for s in &streams {
        counts.insert(s.topic().short().to_string(), s.received().to_string());
        counts.insert(format!("{}.lost", s.topic().short()), s.lost().to_string());
    }
    log.add_metadata(crate::log::RECORDED, counts)
        .map_err(|e| io_err(ctx, e))?;
    log.finish().map_err(|e| io_err(ctx, e))?;
    let lost: u64 = streams.iter().map(|s| s.lost()).sum();
    if lost > 0 {
        tracing::warn!(lost, "messages overwritten before the recorder read them");
    }
    tracing::info!(records, lost, path = %path.display(), "log complete");
    Ok(())
}

/// When the lockstep loop goes idle (a role is dead, and the launcher
/// restarts it), the recorder writes its log out and says so: every
/// [`IDLE_FLUSH`] without a message, a `progress` with `FLAG_FLUSHED` and
/// the time of the empty batch, before which everything published was
/// received and is now on disk ([`super::rejoin`]).
struct Idle {
    on: bool,
    /// When a message last came, and when the last flushed progress went.
    last_message: Instant,
    last_said: Option<Instant>,
    /// Messages appended since the log was last written out.
    unwritten: bool,
}

impl Idle {
    fn new(on: bool) -> Self {
        Self {
            on,
            last_message: Instant::now(),
            last_said: None,
            // what the start-up batches appended
            unwritten: true,
        }
    }

    /// After a batch that began at `started` (CLOCK_MONOTONIC): the time to
    /// put in a flushed progress, if one is due.
    fn after_batch(
        &mut self,
        arrived: bool,
        started: u64,
        log: &mut FlightWriter,
    ) -> Result<Option<u64>, WriteError> {
        if !self.on {
            return Ok(None);
        }
        let now = Instant::now();
        if arrived {
            self.last_message = now;
            self.unwritten = true;
            return Ok(None);
        }
        if now.duration_since(self.last_message) < IDLE_FLUSH
            || self
                .last_said
                .is_some_and(|t| now.duration_since(t) < IDLE_FLUSH)
        {
            return Ok(None);
        }
        if self.unwritten {
            log.write_out()?;
            self.unwritten = false;
        }
        self.last_said = Some(now);
        Ok(Some(started))
    }
}

/// The flight log's metadata: what ran, and with what.
fn metadata(ctx: &Ctx) -> std::collections::BTreeMap<String, String> {
    let sc = &ctx.sc;
    [
        ("name", sc.name.clone()),
        ("scenario", sc.resolved_toml().unwrap_or_default()),
        ("seed", sc.seed.to_string()),
        ("duration_s", sc.duration_s.to_string()),
        ("clock", format!("{:?}", sc.clock).to_lowercase()),
        ("atitude_version", env!("CARGO_PKG_VERSION").to_string()),
        ("iceoryx2_version", crate::ICEORYX2_VERSION.to_string()),
        (
            "layout_fingerprint",
            format!("{:016x}", atitude_msgs::layout_fingerprint()),
        ),
        ("roles", LOOP.names().join(",")),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}
