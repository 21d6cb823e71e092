//! What the launcher watches while the loop runs, polled by the supervisor
//! every 50 ms: the recorder's progress (the progress bar, the injected
//! faults' times), the hang watchdog over the graph's streams (realtime),
//! roles still running after the run's end, iceoryx2's dead nodes, and
//! Ctrl-C. Every line it says goes to the console and to `events.log`.

use std::time::{Duration, Instant};

use atitude_model::faults::{Fault, topic_delays};
use atitude_msgs::graph::{BRIDGE, Graph, Kind, Rate, Visit};
use atitude_msgs::{Consumed, FLAG_FLUSHED, FLAG_LAST, Message, Progress, TopicId};
use atitude_runtime::domain::Domain;
use atitude_runtime::port::{Check, Input};
use atitude_runtime::role::Ipc;
use atitude_scenario::{Clock, Scenario};
use iceoryx2::node::Node;

use crate::progress::Bar;
use crate::supervisor::{Event, Poll, Watch};
use crate::watchdog::{Stride, Watchdog};

/// A launcher's subscriber on one stream, for the hang watchdog.
trait Tap {
    fn topic(&self) -> TopicId;
    /// The newest step that arrived since the last call, whether the
    /// last-of-run message was among them, and when the newest was
    /// published (CLOCK_MONOTONIC, ns).
    fn newest(&mut self) -> Option<(u64, bool, u64)>;
}

impl<T: Message> Tap for Input<Ipc, T> {
    fn topic(&self) -> TopicId {
        T::TOPIC
    }

    fn newest(&mut self) -> Option<(u64, bool, u64)> {
        self.drain().ok()?;
        let mut out = None;
        while let Some(m) = self.pop() {
            let h = m.header();
            let ended = out.is_some_and(|(_, e, _)| e) || h.flags & FLAG_LAST != 0;
            out = Some((h.step, ended, h.t_pub_mono_ns));
        }
        out
    }
}

/// Opens a tap on one topic.
struct OpenTap<'a>(&'a Node<Ipc>, usize);

impl Visit for OpenTap<'_> {
    type Out = Option<Box<dyn Tap>>;
    fn visit<T: Message>(self) -> Self::Out {
        match Input::<Ipc, T>::open(self.0, self.1, Check::Any) {
            Ok(i) => Some(Box::new(i)),
            Err(e) => {
                tracing::warn!(topic = T::TOPIC.name(), "hang watchdog: not watching: {e}");
                None
            }
        }
    }
}

/// An injected kill or hang, not yet sent.
struct Injection {
    role: String,
    at_s: f64,
    hang: bool,
}

/// The hang watchdog of a realtime run, with its allowances: a delay
/// fault's delay on its topic, one wall-clock tick for the clock (it owes
/// its next tick from its last), one control period for a role whose
/// output comes at control instants (it answers only the inputs of its
/// control instants, which a gap may skip), and `after` again for the
/// recorder (a batch of a lagging recorder may take that long). Also the
/// sum of the delays (for the end of the run).
pub fn watchdog_for(graph: &Graph, sc: &Scenario, after: Duration) -> (Watchdog, Duration) {
    let mut wd = Watchdog::new(graph, after, sc.ctl_steps());
    let mut all = Duration::ZERO;
    let tick = Duration::from_nanos(sc.params().base_step_ns()).div_f64(sc.runtime.pace);
    let table = wd.table().to_vec();
    for w in table {
        if let Some(d) = topic_delays(&sc.faults, w.topic.short())
            .iter()
            .map(|d| d.delay_ns)
            .max()
        {
            wd.allow(w.topic, Duration::from_nanos(d));
            all += Duration::from_nanos(d);
        }
        let kind = graph.role(w.role).map(|r| r.kind);
        if kind == Some(Kind::Clock) {
            wd.allow(w.topic, tick);
        }
        if w.stride == Stride::Control {
            wd.allow(w.topic, tick * sc.ctl_steps() as u32);
        }
        if kind == Some(Kind::Recorder) {
            wd.allow(w.topic, after);
        }
    }
    (wd, all)
}

/// A role that died, while the launcher restarts it.
#[derive(Debug, Clone)]
pub struct Recovery {
    pub role: String,
    pub ended: String,
    died: Instant,
    died_mono_ns: u64,
    pub logged_step: u64,
    /// Lockstep: where the loop stalled without the role (the recorder's
    /// first flushed progress after the death: the loop had been idle for
    /// a while), once known. It has recovered once the log goes past it.
    lockstep: bool,
    stalled_at: Option<u64>,
    restarted: bool,
    pub took: Option<Duration>,
}

impl Recovery {
    /// The launcher started it again.
    pub fn restarted(&self) -> bool {
        self.restarted
    }

    /// As the summary reports it.
    pub fn note(&self) -> atitude_analysis::runlog::Restart {
        atitude_analysis::runlog::Restart {
            role: self.role.clone(),
            ended: self.ended.clone(),
            logged_step: self.logged_step,
            recovery_s: self.took.map(|d| d.as_secs_f64()),
        }
    }
}

/// The watcher of one run on this host.
pub struct Session<'s> {
    say: &'s mut dyn FnMut(&str),
    here: Vec<&'static str>,
    /// The recorder's name: it may still be writing and syncing a long log
    /// after the run's end.
    recorder: Option<&'static str>,
    dom: Domain,
    realtime: bool,
    progress_in: Option<Input<Ipc, Progress>>,
    /// Lockstep: how far each role that publishes no stream has read.
    consumed_in: Option<Input<Ipc, Consumed>>,
    /// The last step each role that publishes no stream said it had read
    /// (lockstep), for naming one that stalled the loop.
    pub read: std::collections::BTreeMap<String, u64>,
    taps: Vec<Box<dyn Tap>>,
    watchdog: Watchdog,
    /// After the first last-of-run message, every role has this long to
    /// exit (the delay faults' delays on top); the recorder a minute more.
    exit_within: Duration,
    run_ended: Option<Instant>,
    /// Why the launcher killed a role (it stopped answering), by role.
    pub hung_notes: Vec<(String, String)>,
    pub bar: Bar,
    injections: Vec<Injection>,
    /// Roles killed by an injected fault and not started again yet.
    killed: Vec<String>,
    logged_step: u64,
    /// The newest step of the loop's clock seen on its stream.
    pub loop_step: u64,
    /// Where the loop's clock was when the recorder first ended other than
    /// well (killed, failed, or stopped with the run).
    pub recorder_died: Option<u64>,
    step_s: f64,
    polls: u64,
    /// The roles that died, in order, and their recovery.
    pub restarts: Vec<Recovery>,
    /// The recorder has said it logged something: the loop has begun.
    progressed: bool,
    // the launcher's node last: its ports are dropped before it
    _node: Option<Node<Ipc>>,
}

impl<'s> Session<'s> {
    /// Watch the run of `sc` in `dom`, whose roles on this host are `here`.
    pub fn new(
        graph: &Graph,
        sc: &Scenario,
        here: Vec<&'static str>,
        dom: &Domain,
        show_progress: bool,
        say: &'s mut dyn FnMut(&str),
    ) -> Self {
        // install the signal handler before anything starts
        let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
        // follow the recorder's progress for the progress bar
        let node = dom.node::<Ipc>("launcher").ok();
        let progress_in = node
            .as_ref()
            .and_then(|n| Input::<Ipc, Progress>::open(n, 1, Check::Any).ok());
        let realtime = sc.clock == Clock::Realtime;
        let consumed_in = match (&node, graph.sinks().next()) {
            (Some(n), Some(_)) if !realtime => {
                Input::<Ipc, Consumed>::open(n, atitude_runtime::role::queue_steps(sc), Check::Any)
                    .ok()
            }
            _ => None,
        };
        let after =
            Duration::from_secs_f64(sc.runtime.timeout_s / 2.0).max(Duration::from_millis(500));
        let (watchdog, delays) = watchdog_for(graph, sc, after);
        // realtime: the hang watchdog's view of every stream (nobody waits
        // for anyone there, so a stuck role would otherwise go unnoticed)
        let taps: Vec<Box<dyn Tap>> = match (&node, realtime) {
            (Some(n), true) => {
                let q = atitude_runtime::role::queue_steps(sc);
                watchdog
                    .table()
                    .iter()
                    .filter(|w| w.topic.spec().rate != Rate::Signal)
                    .filter_map(|w| w.topic.visit(OpenTap(n, q)))
                    .collect()
            }
            // lockstep: only where the loop's clock is, for what a dead
            // recorder's log missed
            (Some(n), false) => TopicId::Truth
                .visit(OpenTap(n, atitude_runtime::role::queue_steps(sc)))
                .into_iter()
                .collect(),
            (None, true) => {
                say(
                    "warning: the launcher has no iceoryx2 node: no progress bar and no hang watchdog in this run",
                );
                Vec::new()
            }
            _ => Vec::new(),
        };
        let bar = Bar::new(sc.n_steps(), sc.duration_s);
        let primary = graph.clock().is_some_and(|c| here.contains(&c.name));
        if !show_progress || !primary {
            bar.hide();
        }
        let injections = sc
            .faults
            .iter()
            .filter_map(|f| match f {
                Fault::Kill { role, at_s } => Some((role, *at_s, false)),
                Fault::Hang { role, at_s } => Some((role, *at_s, true)),
                _ => None,
            })
            // `bridge`: the bridge of the plant's host
            .filter(|(role, _, _)| {
                here.contains(&role.as_str()) || (primary && role.as_str() == BRIDGE.name)
            })
            .map(|(role, at_s, hang)| Injection {
                role: role.clone(),
                at_s,
                hang,
            })
            .collect();
        Self {
            say,
            here,
            recorder: graph.recorder().map(|r| r.name),
            dom: dom.clone(),
            realtime,
            progress_in,
            consumed_in,
            read: std::collections::BTreeMap::new(),
            taps,
            watchdog,
            exit_within: Duration::from_secs_f64(sc.runtime.timeout_s).max(Duration::from_secs(5))
                + delays,
            run_ended: None,
            hung_notes: Vec::new(),
            bar,
            injections,
            killed: Vec::new(),
            logged_step: 0,
            loop_step: 0,
            recorder_died: None,
            step_s: atitude_model::ns_to_s(sc.params().base_step_ns()),
            polls: 0,
            restarts: Vec::new(),
            progressed: false,
            _node: node,
        }
    }

    /// Say one line (the console and `events.log`).
    pub fn say(&mut self, line: &str) {
        (self.say)(line);
    }

    /// The recorder's progress: the bar, the watchdog, the faults' clock.
    fn follow_progress(&mut self) {
        if let Some(c) = self.consumed_in.as_mut() {
            let _ = c.drain();
            while let Some(m) = c.pop() {
                let role = atitude_runtime::role::role_text(&m.role);
                self.read.insert(role, m.header.step);
            }
        }
        let Some(p) = self.progress_in.as_mut() else {
            return;
        };
        let _ = p.drain();
        let mut last = None;
        let mut rejoined = Vec::new();
        while let Some(m) = p.pop() {
            let k = m.header.step;
            last = Some(k);
            self.progressed = true;
            for r in self
                .restarts
                .iter_mut()
                .filter(|r| r.lockstep && r.took.is_none())
            {
                match r.stalled_at {
                    None if m.header.flags & FLAG_FLUSHED != 0
                        && m.header.t_origin_mono_ns >= r.died_mono_ns =>
                    {
                        r.stalled_at = Some(k);
                    }
                    Some(at) if r.restarted && k > at => {
                        let took = r.died.elapsed();
                        r.took = Some(took);
                        rejoined.push(format!(
                            "`{}` rejoined: its state rebuilt from the log, the loop went past step {at}, where it had stalled, {:.3} s after its death",
                            r.role,
                            took.as_secs_f64()
                        ));
                    }
                    _ => {}
                }
            }
        }
        for line in rejoined {
            self.say(&line);
        }
        if let Some(k) = last {
            self.bar.set(k);
            self.logged_step = k;
            if self.realtime {
                self.watchdog.saw(
                    Progress::TOPIC,
                    k,
                    false,
                    atitude_runtime::monotonic_ns(),
                    Instant::now(),
                );
            }
        }
    }

    /// What arrived on the taps: the loop's clock, and in realtime the
    /// watchdog's view of every stream.
    fn drain_taps(&mut self, now: Instant) {
        for t in self.taps.iter_mut() {
            if let Some((k, ended, t_pub)) = t.newest() {
                if t.topic() == TopicId::Truth {
                    self.loop_step = self.loop_step.max(k);
                }
                if self.realtime {
                    self.watchdog.saw(t.topic(), k, ended, t_pub, now);
                }
                if ended {
                    self.run_ended.get_or_insert(now);
                }
            }
        }
    }

    /// A role still running after the end of the run, or one that has
    /// stopped answering (realtime), with why.
    fn stuck(&mut self, running: &dyn Fn(&str) -> bool) -> Option<(String, String)> {
        let now = Instant::now();
        self.drain_taps(now);
        let late = |role: &str| {
            self.run_ended.is_some_and(|at| {
                let extra = if Some(role) == self.recorder {
                    Duration::from_secs(60)
                } else {
                    Duration::ZERO
                };
                now.saturating_duration_since(at) > self.exit_within + extra
            })
        };
        let after_end = self.run_ended.and_then(|at| {
            let role = self.here.iter().find(|r| running(r) && late(r))?;
            Some((
                role.to_string(),
                format!(
                    "`{role}` did not exit {:.1} s after the run's last step",
                    now.saturating_duration_since(at).as_secs_f64()
                ),
            ))
        });
        let here = &self.here;
        after_end.or_else(|| {
            self.watchdog
                .hung(now, &|r| here.contains(&r) && running(r))
                .map(|(role, why)| (role.to_string(), why))
        })
    }

    /// An injected kill or hang whose time has come: in lockstep, once the
    /// recorder has logged it; in realtime, once the loop's clock has
    /// reached it. (The recorder's log lags the loop in realtime while a
    /// stream it waits for is silent, a hung sensor's, and a fault timed
    /// by it struck late, at the run's end, when a killed role is no
    /// longer restarted: the soak of issue 22.)
    fn injection(&mut self) -> Option<Poll> {
        let now_step = if self.realtime {
            self.loop_step.max(self.logged_step)
        } else {
            self.logged_step
        };
        // a hang of a role the launcher has just killed is for its next
        // process: it waits for the restart (`kill` and `hang` at the same
        // time mean "its new process hangs at once")
        let killed = &self.killed;
        let i = self.injections.iter().position(|f| {
            now_step as f64 * self.step_s >= f.at_s && !(f.hang && killed.contains(&f.role))
        })?;
        let f = self.injections.remove(i);
        let sig = if f.hang { "SIGSTOP" } else { "SIGKILL" };
        let logged_s = self.logged_step as f64 * self.step_s;
        let when = if self.realtime {
            format!(
                "loop at t = {:.1} s, logged up to t = {logged_s:.1} s",
                now_step as f64 * self.step_s
            )
        } else {
            format!("logged up to t = {logged_s:.1} s")
        };
        self.say(&format!(
            "injected fault: {sig} to `{}` at t ≥ {} s ({when})",
            f.role, f.at_s
        ));
        Some(if f.hang {
            Poll::Hang(f.role)
        } else {
            self.killed.push(f.role.clone());
            Poll::Kill(f.role)
        })
    }

    /// iceoryx2's dead-node detection over the run's domain: remove the
    /// nodes of processes that are gone, one line each.
    fn report_dead_nodes(&mut self) {
        for d in self.dom.remove_dead_nodes::<Ipc>() {
            if d.name.is_empty() {
                // a node whose details cannot be read (its process was still
                // creating or tearing it down): nothing to name; the next
                // look, or the run's end, takes what is left
                tracing::debug!(
                    removed = d.removed,
                    "iceoryx2: a dead node without readable details"
                );
                continue;
            }
            self.say(&format!(
                "iceoryx2: node `{}` of dead process {} {}",
                d.name,
                d.pid,
                if d.removed {
                    "detected; its stale resources were removed"
                } else {
                    "detected; its resources could not be removed yet"
                }
            ));
        }
    }
}

impl Watch for Session<'_> {
    /// Often while a kill or hang is pending: in lockstep the loop runs
    /// thousands of simulated seconds per wall second, and a fault at
    /// `at_s` must strike near `at_s` (1 ms ≈ 4 simulated s of the nominal
    /// loop), not 50 ms later.
    fn poll_every(&self) -> Duration {
        let recovering = self
            .restarts
            .iter()
            .any(|r| r.restarted && r.lockstep && r.took.is_none());
        if self.injections.is_empty() && !recovering {
            crate::supervisor::POLL_EVERY
        } else {
            Duration::from_millis(1)
        }
    }
    fn loop_started(&self) -> bool {
        self.progressed
    }
    fn poll(&mut self, running: &dyn Fn(&str) -> bool) -> Poll {
        self.follow_progress();
        if !self.realtime {
            self.drain_taps(Instant::now());
        }
        if self.realtime
            && let Some((role, why)) = self.stuck(running)
        {
            self.say(&format!("{why}: killing it"));
            self.hung_notes.push((role.clone(), why));
            return Poll::Unresponsive(role);
        }
        if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
            return Poll::Interrupt;
        }
        // iceoryx2's dead-node detection, about once a second: a process
        // that died leaves its node behind; remove it, say whose it was
        self.polls += 1;
        if self.polls.is_multiple_of(20) {
            self.report_dead_nodes();
        }
        self.injection().unwrap_or(Poll::Continue)
    }

    fn event(&mut self, ev: Event<'_>) {
        match ev {
            Event::Exited { role, exit } if !exit.ok() => {
                self.say(&format!("{role}: {exit}"));
                let (died, died_mono_ns) = (Instant::now(), atitude_runtime::monotonic_ns());
                self.follow_progress();
                if Some(role) == self.recorder && self.recorder_died.is_none() {
                    self.drain_taps(died);
                    self.recorder_died = Some(self.loop_step);
                }
                self.restarts.push(Recovery {
                    role: role.to_string(),
                    ended: exit.to_string(),
                    died,
                    died_mono_ns,
                    logged_step: self.logged_step,
                    lockstep: !self.realtime,
                    stalled_at: None,
                    restarted: false,
                    took: None,
                });
                // its node is dead now: detect it and free its port slots
                // before anything starts again
                self.report_dead_nodes();
            }
            Event::Exited { .. } => {}
            Event::Restarted { role, pid, n, max } => {
                self.killed.retain(|r| r != role);
                if let Some(r) = self.restarts.iter_mut().rev().find(|r| r.role == role) {
                    r.restarted = true;
                }
                self.watchdog.restarted(
                    role,
                    atitude_runtime::monotonic_ns(),
                    std::time::Instant::now(),
                );
                self.hung_notes.retain(|(r, _)| r != role);
                self.say(&format!(
                    "restarting `{role}` (restart {n} of {max}, pid {pid}): it rejoins the running loop"
                ));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::time::Duration;

    use atitude_msgs::{LOOP, TopicId as T};

    /// The allowances of a run: a delay fault names its topic by its short
    /// name; the plant gets one wall tick, the controller one control
    /// period (plus its delay), the recorder `after` again.
    #[test]
    fn the_watchdog_allows_the_delays_a_wall_tick_and_a_control_period() {
        let sc = atitude_scenario::Scenario::parse(
            "clock = \"realtime\"\n[plant]\nrate_hz = 10\n[runtime]\npace = 0.5\n\
             [[faults]]\nkind = \"delay\"\ntopic = \"command\"\ndelay_ms = 1500\nstart_s = 100\nend_s = 200\n\
             [[faults]]\nkind = \"delay\"\ntopic = \"sun\"\ndelay_ms = 250\nstart_s = 100\nend_s = 200\n",
            Path::new("t.toml"),
        )
        .expect("scenario");
        let after = Duration::from_secs(5);
        let (wd, delays) = super::watchdog_for(&LOOP, &sc, after);
        let ms = |t: T| wd.allowance(t).as_millis();
        // 10 Hz at pace 0.5: a tick is 200 ms of wall time; control every 1 s
        // simulated = 10 ticks = 2 s of wall time
        assert_eq!(ms(T::Truth), 200);
        assert_eq!(ms(T::Command), 1500 + 2000);
        assert_eq!(ms(T::Sun), 250);
        assert_eq!(ms(T::Gyro), 0);
        assert_eq!(ms(T::Progress), 5000);
        assert_eq!(delays.as_millis(), 1750);
    }
}
