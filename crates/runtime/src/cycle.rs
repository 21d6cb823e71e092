//! The component loop, written once for every role:
//!
//! 1. `poll`: the role drains its inputs, steps as far as its inputs allow,
//!    publishes, flushes its notifications, and says what it waits for;
//! 2. optionally spin for a short while, polling again (`spin`), so that a
//!    hop that arrives quickly costs a memory read instead of a wake-up;
//! 3. block on a WaitSet over its input events (and an optional tick),
//!    consume the events, and poll again.
//!
//! A role that makes no progress within `timeout` fails with an error naming
//! the role, the topic and the step it waited for; SIGINT/SIGTERM end the
//! loop with [`RunError::Terminated`]. Nothing here reads a clock except for
//! the timeout and the spin budget.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use atitude_msgs::TopicId;

use crate::port::{Cause, PortError};

/// Loop settings of one role.
#[derive(Debug, Clone)]
pub struct CycleCfg {
    /// Role name, for messages.
    pub role: String,
    /// Fail after this long without progress.
    pub timeout: Duration,
    /// After progress, keep polling this long before blocking (0 = never spin).
    pub spin: Duration,
    /// Also wake up periodically (e.g. to re-announce readiness).
    pub tick: Option<Duration>,
}

/// What `poll` reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Waiting for `topic` at `step`; `progressed` if this poll consumed or
    /// produced anything.
    Wait {
        topic: TopicId,
        step: u64,
        progressed: bool,
    },
    /// The role has finished.
    Done,
}

/// Why a role's loop ended early.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(
        "{role}: no message on topic `{topic}` for step {step} within {waited_s:.1} s (is its publisher alive?)"
    )]
    Timeout {
        role: String,
        topic: TopicId,
        step: u64,
        waited_s: f64,
    },
    #[error("{role}: stopped by a termination request (SIGINT/SIGTERM)")]
    Terminated { role: String },
    #[error("{role}: {source}")]
    Port {
        role: String,
        #[source]
        source: PortError,
    },
    #[error("{role}: waiting failed: {what}")]
    Wait {
        role: String,
        what: &'static str,
        #[source]
        source: Cause,
    },
    #[error("{role}: {reason}")]
    Component { role: String, reason: String },
}

impl RunError {
    /// Wrap a port error with the role's name.
    pub fn port(role: &str, source: PortError) -> Self {
        RunError::Port {
            role: role.to_string(),
            source,
        }
    }
}

/// What a loop did, logged when it ends (`loop ended wakes=… polls=…
/// cpu_s=…`, which the benches read): the times it blocked on its WaitSet
/// (each a wake-up by an event, its tick or the time-out), and its polls,
/// spinning or not; and the process's CPU time so far.
#[derive(Debug, Clone, Copy, Default)]
struct Counts {
    wakes: u64,
    polls: u64,
}

/// The CPU time this process has used so far (user and system), s.
fn cpu_s() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return f64::NAN;
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    s(u.ru_utime) + s(u.ru_stime)
}

/// Run `poll` until it reports [`Flow::Done`], waiting on `listeners`.
pub fn cycle<S: Service>(
    cfg: &CycleCfg,
    listeners: &[&Listener<S>],
    mut poll: impl FnMut() -> Result<Flow, RunError>,
) -> Result<(), RunError>
where
    Listener<S>: SynchronousMultiplexing,
{
    let werr = |what: &'static str, source: Cause| RunError::Wait {
        role: cfg.role.clone(),
        what,
        source,
    };
    let ws = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<S>()
        .map_err(|e| werr("creating the WaitSet", Box::new(e)))?;
    let mut guards = Vec::with_capacity(listeners.len());
    for l in listeners {
        guards.push(
            ws.attach_notification(*l)
                .map_err(|e| werr("attaching a listener", Box::new(e)))?,
        );
    }
    let _tick = match cfg.tick {
        Some(t) => Some(
            ws.attach_interval(t)
                .map_err(|e| werr("attaching the tick", Box::new(e)))?,
        ),
        None => None,
    };
    let mut last_progress = Instant::now();
    // how often the loop blocked and was woken, and polled
    let mut counts = Counts::default();
    let done = |c: &Counts| {
        tracing::info!(
            wakes = c.wakes,
            polls = c.polls,
            cpu_s = cpu_s(),
            "loop ended"
        );
        Ok(())
    };
    loop {
        counts.polls += 1;
        let (topic, step) = match poll()? {
            Flow::Done => return done(&counts),
            Flow::Wait {
                topic,
                step,
                progressed,
            } => {
                if progressed {
                    last_progress = Instant::now();
                    if !cfg.spin.is_zero()
                        && spin(cfg.spin, &mut poll, &mut last_progress, &mut counts)?
                    {
                        return done(&counts);
                    }
                }
                (topic, step)
            }
        };
        let waited = last_progress.elapsed();
        if waited >= cfg.timeout {
            return Err(RunError::Timeout {
                role: cfg.role.clone(),
                topic,
                step,
                waited_s: waited.as_secs_f64(),
            });
        }
        let remaining = cfg.timeout - waited;
        counts.wakes += 1;
        match ws.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, remaining) {
            Ok(WaitSetRunResult::TerminationRequest) => {
                return Err(RunError::Terminated {
                    role: cfg.role.clone(),
                });
            }
            Ok(_) => {}
            Err(e) => return Err(werr("the WaitSet", Box::new(e))),
        }
        for l in listeners {
            l.try_wait(|_| {})
                .map_err(|e| werr("taking the events", Box::new(e)))?;
        }
    }
}

/// Poll in a loop for up to `budget`, yielding the CPU between polls so
/// that on a machine with fewer cores than processes the one with work runs.
/// Returns true when the role finished.
fn spin(
    budget: Duration,
    poll: &mut impl FnMut() -> Result<Flow, RunError>,
    last_progress: &mut Instant,
    counts: &mut Counts,
) -> Result<bool, RunError> {
    let mut until = Instant::now() + budget;
    loop {
        std::thread::yield_now();
        counts.polls += 1;
        match poll()? {
            Flow::Done => return Ok(true),
            Flow::Wait {
                progressed: true, ..
            } => {
                *last_progress = Instant::now();
                until = *last_progress + budget;
            }
            Flow::Wait { .. } => {
                if Instant::now() >= until {
                    return Ok(false);
                }
            }
        }
    }
}
