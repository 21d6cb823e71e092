//! The launcher's hang watchdog for realtime runs: a role whose output topic
//! stops while its input goes on has stopped answering, and the launcher
//! kills it (so that `on_failure = "restart"` starts it again, or the run
//! stops naming it). Every role publishes on every base step (empty step
//! markers included), so silence on a topic means its publisher is stuck.
//!
//! This is the pure core: the launcher feeds it the last step it saw on
//! each topic and asks it who is hung. In lockstep a stuck role stops the
//! whole loop, which the roles' own timeouts report; the watchdog is not
//! used there.

use std::time::{Duration, Instant};

use atitude_msgs::TopicId;
use atitude_msgs::graph::{Graph, Kind, Rate};

/// A watched topic: its publisher, and the topics it answers (none for the
/// clock, which runs on its own).
#[derive(Debug, Clone)]
pub struct Watched {
    pub topic: TopicId,
    pub role: &'static str,
    pub inputs: Vec<TopicId>,
    /// Base steps between two of its messages: its inputs must have gone
    /// this far past its last one before its silence counts.
    pub stride: Stride,
}

/// The step spacing of a watched topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stride {
    /// A message every base step.
    Base,
    /// A message every control period (commands).
    Control,
    /// Not in base steps (the recorder's progress): judged on time alone.
    Untimed,
}

/// The watched topics of `graph`, in topic order (the loop's order,
/// upstream first): every role's output, with the inputs that drive it
/// that are themselves a role's output. The recorder's output is its
/// progress, the step of the slowest stream it logs, so it answers all the
/// streams it reads.
pub fn watched(graph: &Graph) -> Vec<Watched> {
    TopicId::ALL
        .iter()
        .filter_map(|&t| {
            let role = graph.owner(t)?;
            let inputs = if role.kind == Kind::Clock {
                Vec::new()
            } else {
                role.drives()
                    .filter(|i| graph.owner(*i).is_some())
                    .collect()
            };
            let stride = match t.spec().rate {
                Rate::Step => Stride::Base,
                Rate::Control => Stride::Control,
                Rate::Signal => Stride::Untimed,
            };
            Some(Watched {
                topic: t,
                role: role.name,
                inputs,
                stride,
            })
        })
        .collect()
}

/// What the watchdog knows of one watched topic.
#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    /// Last step seen, and when it advanced.
    last: Option<(u64, Instant)>,
    /// The last-of-run message came: no longer watched.
    ended: bool,
    /// The publisher's last step when all its inputs had gone past its next
    /// one, and since when: it owes a message from then on.
    due: Option<(u64, Instant)>,
    /// Extra time the publisher is allowed (a delay fault, a slower cadence).
    allowance: Duration,
    /// Reported as hung and not started again since.
    reported: bool,
    /// Started again at (CLOCK_MONOTONIC, ns): messages of the dead process
    /// published before that, still in the launcher's queue, do not count.
    restarted_ns: u64,
    /// Started again at (the launcher's clock), and not heard from since.
    joining: Option<Instant>,
}

/// A restarted process has this many times `after` to publish its first
/// message (it starts, opens its services and joins the running loop
/// first; about 15 ms, docs/reliability.md). No more than one: the readers
/// of its topic have waited since its predecessor's last message, and time
/// out `timeout_s` = 2 × `after` after it, so a new process that hangs at
/// once must be named, killed and started again within the other `after`
/// (with 4, the controller's time-out struck first: issue 33).
pub const JOIN_AFTERS: u32 = 1;

/// Per-topic last steps, who owes a message since when, and who has been
/// reported.
#[derive(Debug)]
pub struct Watchdog {
    after: Duration,
    ctl_steps: u64,
    table: Vec<Watched>,
    slots: Vec<Slot>,
}

impl Watchdog {
    /// A role is hung when it has owed a message for longer than `after`:
    /// every input it answers went past its next step (`ctl_steps`: base
    /// steps per control period; any new input, for the recorder's
    /// progress) that long ago, is still going, and it published nothing
    /// since.
    pub fn new(graph: &Graph, after: Duration, ctl_steps: u64) -> Self {
        let table = watched(graph);
        Self {
            after,
            ctl_steps,
            slots: vec![Slot::default(); table.len()],
            table,
        }
    }

    /// The watched topics.
    pub fn table(&self) -> &[Watched] {
        &self.table
    }

    fn index(&self, topic: TopicId) -> Option<usize> {
        self.table.iter().position(|w| w.topic == topic)
    }

    /// Allow the publisher of `topic` `extra` more, on top of what it has
    /// (its messages are delayed on purpose, or come at a slower cadence).
    pub fn allow(&mut self, topic: TopicId, extra: Duration) {
        if let Some(i) = self.index(topic) {
            self.slots[i].allowance += extra;
        }
    }

    /// What the publisher of `topic` is allowed on top of `after`.
    pub fn allowance(&self, topic: TopicId) -> Duration {
        self.index(topic)
            .map_or(Duration::ZERO, |i| self.slots[i].allowance)
    }

    /// The newest step seen on `topic` at `now`, published at `t_pub_ns`
    /// (CLOCK_MONOTONIC; `ended`: its last-of-run message was among them).
    pub fn saw(&mut self, topic: TopicId, step: u64, ended: bool, t_pub_ns: u64, now: Instant) {
        let Some(i) = self.index(topic) else {
            return;
        };
        let s = &mut self.slots[i];
        if t_pub_ns < s.restarted_ns {
            return;
        }
        if s.last.is_none_or(|(k, _)| step > k) {
            s.last = Some((step, now));
        }
        s.ended |= ended;
    }

    /// `role` was started again at `t_mono_ns` (CLOCK_MONOTONIC), `now` on
    /// the launcher's clock: it is judged again from its first new message,
    /// and must send that within [`JOIN_AFTERS`] × `after` while its inputs
    /// go on (a process that hangs before its first message is found too).
    /// Its old messages, including those still queued, no longer count as
    /// its topic going on for the roles downstream.
    pub fn restarted(&mut self, role: &str, t_mono_ns: u64, now: Instant) {
        for (i, w) in self.table.iter().enumerate() {
            if w.role == role {
                let s = &mut self.slots[i];
                s.reported = false;
                s.due = None;
                s.last = None;
                s.restarted_ns = t_mono_ns;
                s.joining = Some(now);
            }
        }
    }

    /// The first role, among the `running` ones, that is hung at `now`, with
    /// what shows it; each is reported once until it is started again. Call
    /// it on every poll: it keeps track of who owes a message since when.
    pub fn hung(
        &mut self,
        now: Instant,
        running: &dyn Fn(&str) -> bool,
    ) -> Option<(&'static str, String)> {
        let lasts: Vec<_> = self.slots.iter().map(|s| s.last).collect();
        let restarted: Vec<_> = self.slots.iter().map(|s| s.restarted_ns).collect();
        let table = &self.table;
        let slots = &mut self.slots;
        let (after, ctl_steps) = (self.after, self.ctl_steps);
        let input = |t: TopicId| {
            table
                .iter()
                .position(|w| w.topic == t)
                .and_then(|j| lasts[j])
        };
        for (i, w) in table.iter().enumerate() {
            let s = slots[i];
            // started again, silent since, while its inputs go on: it has
            // JOIN_AFTERS × `after` to send its first message
            if let Some(t0) = s
                .joining
                .filter(|_| s.last.is_none() && !s.reported && !s.ended && running(w.role))
            {
                let going = w.inputs.iter().all(|t| {
                    input(*t).is_some_and(|(_, atin)| now.saturating_duration_since(atin) <= after)
                });
                let waited = now.saturating_duration_since(t0);
                if going && waited > after * JOIN_AFTERS + s.allowance {
                    slots[i].reported = true;
                    let ahead: Vec<String> = w
                        .inputs
                        .iter()
                        .filter_map(|t| {
                            input(*t).map(|(kin, _)| format!("`{t}` went on to step {kin}"))
                        })
                        .collect();
                    return Some((
                        w.role,
                        format!(
                            "`{}` stopped answering: started again {:.1} s ago, it has published nothing on `{}`{}",
                            w.role,
                            waited.as_secs_f64(),
                            w.topic,
                            if ahead.is_empty() {
                                String::new()
                            } else {
                                format!(", while {}", ahead.join(", "))
                            }
                        ),
                    ));
                }
            }
            // not started yet (start-up has its own timeout), ended, down
            let Some((k, at)) = s
                .last
                .filter(|_| !s.reported && !s.ended && running(w.role))
            else {
                slots[i].due = None;
                continue;
            };
            // an input whose publisher is down, or started again and not
            // back yet: the role cannot be judged now, but what it owed
            // before stands (a role hung before its upstream died is named
            // as soon as the upstream is back, not `after` later)
            let paused = w.inputs.iter().any(|t| {
                table.iter().position(|x| x.topic == *t).is_some_and(|j| {
                    !running(table[j].role) || (lasts[j].is_none() && restarted[j] > 0)
                })
            });
            if paused {
                continue;
            }
            // its next message: every input must have gone past it, and
            // still be going, for the role to owe it; a role that waits for
            // a silent input is not the one that is stuck
            let next = match w.stride {
                Stride::Base => Some(k + 1),
                Stride::Control => Some(k + ctl_steps),
                Stride::Untimed => None,
            };
            let owed = w.inputs.iter().all(|t| {
                input(*t).is_some_and(|(kin, atin)| {
                    next.map_or(atin > at, |n| kin >= n)
                        && now.saturating_duration_since(atin) <= after
                })
            });
            if !owed {
                slots[i].due = None;
                continue;
            }
            let since = match s.due {
                Some((dk, since)) if dk == k => since,
                _ => {
                    // owed from now (the plant, which answers no one, from
                    // its last message)
                    let since = if w.inputs.is_empty() { at } else { now };
                    slots[i].due = Some((k, since));
                    since
                }
            };
            if now.saturating_duration_since(since) <= after + s.allowance {
                continue;
            }
            slots[i].reported = true;
            let silent = now.saturating_duration_since(at).as_secs_f64();
            let mut why = match w.stride {
                Stride::Untimed => format!(
                    "`{}` stopped answering: its progress on `{}` stayed at {k} for {silent:.1} s",
                    w.role, w.topic
                ),
                _ => format!(
                    "`{}` stopped answering: nothing on `{}` after step {k} for {silent:.1} s",
                    w.role, w.topic
                ),
            };
            let ahead: Vec<String> = w
                .inputs
                .iter()
                .filter_map(|t| input(*t).map(|(kin, _)| format!("`{t}` went on to step {kin}")))
                .collect();
            if !ahead.is_empty() {
                why += &format!(", while {}", ahead.join(", "));
            }
            return Some((w.role, why));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use atitude_msgs::{LOOP, TopicId as T};

    fn all(r: &str) -> bool {
        LOOP.role(r).is_some()
    }
    const MS: Duration = Duration::from_millis(1);

    /// The publish time of step k, ns (10 ms a step).
    fn ns(k: u64) -> u64 {
        k * 10_000_000
    }

    /// A loop at 10 ms a base step, control every 10 steps, polled every
    /// `poll` steps; `quiet(topic, k)` says a topic publishes nothing at
    /// step k. Returns the reports as (step, role).
    struct Sim {
        w: Watchdog,
        t0: Instant,
        poll: u64,
        reports: Vec<(u64, &'static str, String)>,
        /// A role that is down (dead, waiting for its restart) over steps.
        down: Option<(&'static str, std::ops::Range<u64>)>,
    }

    impl Sim {
        fn new(after_ms: u64, poll: u64) -> Self {
            Self {
                w: Watchdog::new(&LOOP, Duration::from_millis(after_ms), 10),
                t0: Instant::now(),
                poll,
                reports: Vec::new(),
                down: None,
            }
        }

        fn run(&mut self, ks: std::ops::Range<u64>, quiet: impl Fn(T, u64) -> bool) {
            for k in ks {
                let now = self.t0 + 10 * k as u32 * MS;
                for x in watched(&LOOP) {
                    let on_its_step = x.topic != T::Command || k % 10 == 0;
                    if on_its_step && !quiet(x.topic, k) {
                        self.w.saw(x.topic, k, false, ns(k), now);
                    }
                }
                if k % self.poll == 0 {
                    let down = self.down.clone();
                    let running = |r: &str| {
                        all(r)
                            && !down
                                .as_ref()
                                .is_some_and(|(d, ks)| *d == r && ks.contains(&k))
                    };
                    while let Some((role, why)) = self.w.hung(now, &running) {
                        self.reports.push((k, role, why));
                    }
                }
            }
        }
    }

    /// The gyro is stuck from step 41; the estimator, the controller and
    /// the recorder's progress wait for it, as they do in the loop.
    fn gyro_stuck(t: T, k: u64, from: u64, to: u64) -> bool {
        let waits = [T::Gyro, T::Estimate, T::Command, T::Progress];
        waits.contains(&t) && (from..to).contains(&k)
    }

    #[test]
    fn only_the_stuck_role_is_named_and_not_its_waiting_peers_when_it_comes_back() {
        let mut sim = Sim::new(500, 5);
        sim.run(0..120, |t, k| gyro_stuck(t, k, 41, 1000));
        let found: Vec<_> = sim.reports.iter().map(|r| (r.0, r.1)).collect();
        // owed from the first poll after step 41 (45), reported 500 ms later
        assert_eq!(found, [(100, "gyro")], "{:?}", sim.reports);
        let why = &sim.reports[0].2;
        assert!(
            why.contains("nothing on `atitude/gyro` after step 40 for 0.6 s")
                && why.contains("`atitude/truth` went on to step 100"),
            "{why}"
        );
        // killed and started again at step 120: it comes back at step 130,
        // the estimator, the controller (at its next control instant, 140)
        // and the recorder 1–3 polls later; nobody else is named, whenever
        // the polls fall
        let late =
            |t: T, k: u64| gyro_stuck(t, k, 41, 130) || (t != T::Gyro && gyro_stuck(t, k, 41, 145));
        for poll in [1, 3, 5, 7] {
            let mut s = Sim::new(500, poll);
            s.run(0..120, late);
            s.w.restarted("gyro", ns(120), s.t0 + 1200 * MS);
            s.reports.clear();
            s.run(120..400, late);
            assert!(s.reports.is_empty(), "poll {poll}: {:?}", s.reports);
        }
        // messages of the dead process still queued after its restart do not
        // count, and the new one is judged only from its first message: back
        // 0.4 s after the restart, within `after`, it is not named
        let mut s = Sim::new(500, 5);
        s.run(0..120, |t, k| gyro_stuck(t, k, 41, 1000));
        s.w.restarted("gyro", ns(120), s.t0 + 1200 * MS);
        s.w.saw(T::Gyro, 41, false, ns(41), s.t0 + 1200 * MS);
        s.reports.clear();
        s.run(120..400, |t, k| gyro_stuck(t, k, 41, 160));
        assert!(s.reports.is_empty(), "{:?}", s.reports);
        // the restarted gyro stuck again: named again
        sim.w.restarted("gyro", ns(120), sim.t0 + 1200 * MS);
        sim.run(120..400, |t, k| {
            gyro_stuck(t, k, 41, 1000) && !(130..200).contains(&k)
        });
        assert_eq!(
            sim.reports.iter().map(|r| r.1).collect::<Vec<_>>(),
            ["gyro", "gyro"]
        );
    }

    /// The soak of issue 22: the controller hangs, then the estimator is
    /// killed and started again. The hung controller is named when the
    /// estimator is back, as soon as it would have been without the kill,
    /// not a whole `after` later (which, at pace 50, was past the run's
    /// end); and a healthy controller is not named after such a restart.
    #[test]
    fn a_hang_is_not_forgotten_when_an_upstream_role_restarts() {
        let estimator_killed = |t: T, k: u64| t == T::Estimate && (60..80).contains(&k);
        let without = {
            let mut sim = Sim::new(500, 5);
            sim.run(0..300, |t, k| t == T::Command && k > 40);
            sim.reports[0].0
        };
        let mut sim = Sim::new(500, 5);
        sim.down = Some(("estimator", 60..75));
        sim.run(0..75, |t, k| {
            (t == T::Command && k > 40) || estimator_killed(t, k)
        });
        sim.w.restarted("estimator", ns(75), sim.t0 + 750 * MS);
        sim.run(75..300, |t, k| {
            (t == T::Command && k > 40) || estimator_killed(t, k)
        });
        let found: Vec<_> = sim.reports.iter().map(|r| (r.0, r.1)).collect();
        assert_eq!(
            found,
            [(without.max(80), "controller")],
            "{:?}",
            sim.reports
        );
        // healthy: the same restart names nobody
        let mut sim = Sim::new(500, 5);
        sim.down = Some(("estimator", 60..75));
        sim.run(0..75, |t, k| {
            estimator_killed(t, k) || (t == T::Command && (60..80).contains(&k))
        });
        sim.w.restarted("estimator", ns(75), sim.t0 + 750 * MS);
        sim.run(75..400, |t, k| {
            estimator_killed(t, k) || (t == T::Command && (60..80).contains(&k))
        });
        assert!(sim.reports.is_empty(), "{:?}", sim.reports);
    }

    /// A role started again that hangs before its first message is named
    /// JOIN_AFTERS × `after` after its restart, and nobody downstream is.
    #[test]
    fn a_restarted_role_that_never_publishes_is_named() {
        let mut sim = Sim::new(500, 5);
        sim.run(0..120, |t, k| gyro_stuck(t, k, 41, 1000));
        assert_eq!(sim.reports.len(), 1, "{:?}", sim.reports);
        sim.w.restarted("gyro", ns(120), sim.t0 + 1200 * MS);
        sim.reports.clear();
        sim.run(120..500, |t, k| gyro_stuck(t, k, 41, 1000));
        let found: Vec<_> = sim.reports.iter().map(|r| (r.0, r.1)).collect();
        // 500 ms after step 120, at the next poll: before the readers'
        // time-out, 2 × `after` after the gyro's last message
        assert_eq!(found, [(175, "gyro")], "{:?}", sim.reports);
        assert!(
            sim.reports[0].2.contains("started again 0.6 s ago, it has published nothing on `atitude/gyro`, while `atitude/truth` went on to step 175"),
            "{}",
            sim.reports[0].2
        );
    }

    #[test]
    fn a_controller_is_owed_a_command_only_from_its_next_control_instant() {
        // polled every step, `after` shorter than the control period
        // (100 ms): a healthy controller is never named
        let mut sim = Sim::new(30, 1);
        sim.run(0..300, |_, _| false);
        assert!(sim.reports.is_empty(), "{:?}", sim.reports);
        // one that stops after step 100 is, 30 ms after its estimate
        // reached 110
        let mut sim = Sim::new(30, 1);
        sim.run(0..300, |t, k| t == T::Command && k > 100);
        assert_eq!(sim.reports[0].0, 114, "{:?}", sim.reports);
        assert_eq!(sim.reports[0].1, "controller");
        assert!(
            sim.reports[0]
                .2
                .contains("`atitude/estimate` went on to step 114")
        );
    }

    #[test]
    fn a_silent_plant_is_named_alone() {
        let mut sim = Sim::new(500, 5);
        sim.run(0..200, |t, k| k > 20 && t != T::Horizon);
        let found: Vec<_> = sim.reports.iter().map(|r| (r.0, r.1)).collect();
        // its last message at step 20 (200 ms), named at the first poll
        // after 700 ms; the horizon answers no one after it stopped
        assert_eq!(found, [(75, "plant")], "{:?}", sim.reports);
        assert!(
            sim.reports[0]
                .2
                .contains("nothing on `atitude/truth` after step 20")
        );
    }

    #[test]
    fn the_end_of_the_run_a_stopped_role_and_an_allowed_delay_are_not_hangs() {
        // everything ends at step 100 with the last-of-run flags
        let mut sim = Sim::new(500, 5);
        sim.run(0..101, |_, _| false);
        let end = sim.t0 + 1000 * MS;
        for x in watched(&LOOP) {
            sim.w
                .saw(x.topic, 100, x.topic != T::Progress, ns(100), end);
        }
        for ms in (1000..10_000).step_by(50) {
            assert_eq!(sim.w.hung(sim.t0 + Duration::from_millis(ms), &all), None);
        }
        // a role that is not running (down, or on another host) is not judged
        let mut sim = Sim::new(500, 5);
        sim.run(0..50, |t, k| gyro_stuck(t, k, 41, 1000));
        for ms in (500..3000).step_by(50) {
            let now = sim.t0 + Duration::from_millis(ms);
            for t in [T::Truth, T::Horizon, T::Sun] {
                sim.w.saw(t, ms / 10, false, ns(ms / 10), now);
            }
            assert_eq!(sim.w.hung(now, &|r| r != "gyro"), None);
        }
        // running again: owed from then
        let mut named = None;
        for ms in (3000..4000).step_by(50) {
            let now = sim.t0 + Duration::from_millis(ms);
            for t in [T::Truth, T::Horizon, T::Sun] {
                sim.w.saw(t, ms / 10, false, ns(ms / 10), now);
            }
            if let Some((role, _)) = sim.w.hung(now, &all) {
                named.get_or_insert((ms, role));
            }
        }
        assert_eq!(named, Some((3550, "gyro")));
        // a delay fault on the Sun topic allows it 2 s more
        let mut sim = Sim::new(500, 5);
        sim.w.allow(T::Sun, 2000 * MS);
        sim.run(0..400, |t, k| t == T::Sun && (50..300).contains(&k));
        assert!(sim.reports.is_empty(), "{:?}", sim.reports);
        sim.run(400..700, |t, k| t == T::Sun && k >= 400);
        assert_eq!(
            sim.reports.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>(),
            [(655, "sun")]
        );
    }

    #[test]
    fn a_stuck_recorder_is_named_by_its_progress() {
        let mut sim = Sim::new(500, 5);
        sim.run(0..200, |t, k| t == T::Progress && k > 60);
        assert_eq!(sim.reports.len(), 1, "{:?}", sim.reports);
        assert_eq!(sim.reports[0].1, "recorder");
        assert!(
            sim.reports[0]
                .2
                .contains("its progress on `atitude/progress` stayed at 60"),
            "{}",
            sim.reports[0].2
        );
    }
}
