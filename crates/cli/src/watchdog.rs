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

/// A watched topic: its publisher, and the topics it answers (none for the
/// plant, which runs on the clock).
#[derive(Debug, Clone, Copy)]
pub struct Watched {
    pub topic: &'static str,
    pub role: &'static str,
    pub inputs: &'static [&'static str],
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

const STREAMS: [&str; 6] = [
    "atitude/truth",
    "atitude/gyro",
    "atitude/horizon",
    "atitude/sun",
    "atitude/estimate",
    "atitude/command",
];

/// The loop's watched topics: every role's output and the inputs it
/// answers. The recorder's output is its progress, which is the step of the
/// slowest topic it logs, so it answers all of them.
pub const WATCHED: [Watched; 7] = [
    Watched {
        topic: "atitude/truth",
        role: "plant",
        inputs: &[],
        stride: Stride::Base,
    },
    Watched {
        topic: "atitude/gyro",
        role: "gyro",
        inputs: &["atitude/truth"],
        stride: Stride::Base,
    },
    Watched {
        topic: "atitude/horizon",
        role: "horizon",
        inputs: &["atitude/truth"],
        stride: Stride::Base,
    },
    Watched {
        topic: "atitude/sun",
        role: "sun",
        inputs: &["atitude/truth"],
        stride: Stride::Base,
    },
    Watched {
        topic: "atitude/estimate",
        role: "estimator",
        inputs: &["atitude/gyro", "atitude/horizon", "atitude/sun"],
        stride: Stride::Base,
    },
    Watched {
        topic: "atitude/command",
        role: "controller",
        inputs: &["atitude/estimate"],
        stride: Stride::Control,
    },
    Watched {
        topic: "atitude/progress",
        role: "recorder",
        inputs: &STREAMS,
        stride: Stride::Untimed,
    },
];

#[derive(Debug, Clone, Copy, Default)]
struct Seen {
    /// Last step seen, and when it advanced.
    last: Option<(u64, Instant)>,
    /// The last-of-run message came: no longer watched.
    ended: bool,
}

/// Per-topic last steps and who has been reported.
#[derive(Debug)]
pub struct Watchdog {
    after: Duration,
    ctl_steps: u64,
    seen: [Seen; WATCHED.len()],
    /// Reported as hung and not started again since.
    reported: [bool; WATCHED.len()],
    /// Started again at: not judged until `after` has passed since.
    restarted_at: [Option<Instant>; WATCHED.len()],
}

impl Watchdog {
    /// A role is hung when its output has not advanced for `after` while
    /// every input it answers went on past its next step (`ctl_steps`: base
    /// steps per control period) and is still going within the last `after`.
    pub fn new(after: Duration, ctl_steps: u64) -> Self {
        Self {
            after,
            ctl_steps,
            seen: [Seen::default(); WATCHED.len()],
            reported: [false; WATCHED.len()],
            restarted_at: [None; WATCHED.len()],
        }
    }

    fn index(topic: &str) -> Option<usize> {
        WATCHED.iter().position(|w| w.topic == topic)
    }

    /// The newest step seen on `topic` at `now` (`ended`: its last-of-run
    /// message was among them).
    pub fn saw(&mut self, topic: &str, step: u64, ended: bool, now: Instant) {
        let Some(i) = Self::index(topic) else {
            return;
        };
        let s = &mut self.seen[i];
        if s.last.is_none_or(|(k, _)| step > k) {
            s.last = Some((step, now));
        }
        s.ended |= ended;
    }

    /// `role` was started again at `now`: its silence counts from then (its
    /// topic does not count as having gone on for the roles downstream).
    pub fn restarted(&mut self, role: &str, now: Instant) {
        for (i, w) in WATCHED.iter().enumerate() {
            if w.role == role {
                self.reported[i] = false;
                self.restarted_at[i] = Some(now);
            }
        }
    }

    /// The first role, among `watch`ed ones, that is hung at `now`, with
    /// what shows it; each is reported once until it is started again.
    pub fn hung(&mut self, now: Instant, watch: &[&str]) -> Option<(&'static str, String)> {
        for (i, w) in WATCHED.iter().enumerate() {
            let s = self.seen[i];
            if self.reported[i] || s.ended || !watch.contains(&w.role) {
                continue;
            }
            // not started yet: start-up has its own timeout
            let Some((k, at)) = s.last else { continue };
            let at = self.restarted_at[i].map_or(at, |r| r.max(at));
            let silent = now.saturating_duration_since(at);
            if silent <= self.after {
                continue;
            }
            // every input went on after its last output, and still goes: a
            // role waiting for a silent input is not the one that is stuck
            let next = match w.stride {
                Stride::Base => k + 1,
                Stride::Control => k + self.ctl_steps,
                Stride::Untimed => 0,
            };
            let mut ahead = Vec::new();
            for input in w.inputs {
                match Self::index(input).and_then(|j| self.seen[j].last) {
                    Some((kin, atin))
                        if kin >= next
                            && atin > at
                            && now.saturating_duration_since(atin) <= self.after =>
                    {
                        ahead.push(format!("`{input}` went on to step {kin}"));
                    }
                    _ => break,
                }
            }
            if ahead.len() < w.inputs.len() {
                continue;
            }
            self.reported[i] = true;
            let mut why = format!(
                "`{}` stopped answering: nothing on `{}` after step {k} for {:.1} s{}",
                w.role,
                w.topic,
                silent.as_secs_f64(),
                if self.restarted_at[i].is_some_and(|r| r >= s.last.map_or(r, |l| l.1)) {
                    " since it was started again"
                } else {
                    ""
                }
            );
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

    const ALL: [&str; 7] = atitude_sim::scenario::ROLES;

    /// Feed every topic step k at t0 + k·10 ms, except `stuck` after `at`.
    fn run(w: &mut Watchdog, t0: Instant, steps: u64, stuck: Option<(&str, u64)>) {
        for k in 0..steps {
            let now = t0 + Duration::from_millis(10 * k);
            for x in WATCHED {
                if stuck.is_some_and(|(t, at)| t == x.topic && k > at) {
                    continue;
                }
                w.saw(x.topic, k, false, now);
            }
        }
    }

    #[test]
    fn a_silent_role_whose_input_goes_on_is_hung_once_until_restarted() {
        let t0 = Instant::now();
        let mut w = Watchdog::new(Duration::from_millis(500), 10);
        run(&mut w, t0, 100, Some(("atitude/gyro", 40)));
        // 590 ms after step 40: the gyro, and only it (the estimator's
        // input is the gyro, which stopped)
        let now = t0 + Duration::from_millis(990);
        let (role, why) = w.hung(now, &ALL).expect("the gyro is hung");
        assert_eq!(role, "gyro");
        assert!(
            why.contains("after step 40") && why.contains("`atitude/truth` went on to step 99"),
            "{why}"
        );
        assert_eq!(w.hung(now, &ALL), None, "reported once");
        // started again at 990 ms, and still silent while the rest goes on:
        // hung again once `after` has passed since the restart, not before
        w.restarted("gyro", now);
        let feed = |w: &mut Watchdog, ks: std::ops::RangeInclusive<u64>| {
            for k in ks {
                for x in WATCHED.iter().filter(|x| x.topic != "atitude/gyro") {
                    w.saw(x.topic, k, false, t0 + Duration::from_millis(10 * k));
                }
            }
        };
        feed(&mut w, 100..=145);
        assert_eq!(w.hung(t0 + Duration::from_millis(1450), &ALL), None);
        feed(&mut w, 146..=160);
        assert_eq!(
            w.hung(t0 + Duration::from_millis(1600), &ALL).map(|h| h.0),
            Some("gyro")
        );
    }

    #[test]
    fn nobody_is_hung_while_everything_goes_on_or_after_the_end() {
        let t0 = Instant::now();
        let mut w = Watchdog::new(Duration::from_millis(500), 10);
        run(&mut w, t0, 100, None);
        assert_eq!(w.hung(t0 + Duration::from_millis(1000), &ALL), None);
        // the whole loop stops (the end of the run): the plant is silent
        // with no input; it is hung unless its last message came
        for x in WATCHED {
            w.saw(
                x.topic,
                100,
                x.topic == "atitude/truth",
                t0 + Duration::from_secs(1),
            );
        }
        assert_eq!(w.hung(t0 + Duration::from_secs(5), &ALL), None);
        // a silent role that is not watched here (another host's) is not judged
        let mut w = Watchdog::new(Duration::from_millis(500), 10);
        run(&mut w, t0, 100, Some(("atitude/sun", 10)));
        assert_eq!(
            w.hung(t0 + Duration::from_millis(990), &["gyro", "plant"]),
            None
        );
        assert_eq!(
            w.hung(t0 + Duration::from_millis(990), &ALL).map(|h| h.0),
            Some("sun")
        );
    }

    #[test]
    fn a_controller_waiting_for_its_next_control_instant_is_not_hung() {
        let t0 = Instant::now();
        let mut w = Watchdog::new(Duration::from_millis(500), 10);
        // commands at 0, 10, …, 100; everything else to step 103, then the
        // estimate stops (its gyro hung): the controller, whose next command
        // is at 110, is waiting, not stuck
        for k in 0..=103 {
            let now = t0 + Duration::from_millis(10 * k);
            for x in WATCHED {
                if x.topic != "atitude/command" || k % 10 == 0 {
                    w.saw(x.topic, k, false, now);
                }
            }
        }
        for k in 104..=200 {
            let now = t0 + Duration::from_millis(10 * k);
            for t in ["atitude/truth", "atitude/horizon", "atitude/sun"] {
                w.saw(t, k, false, now);
            }
        }
        let hung: Vec<_> = std::iter::from_fn(|| w.hung(t0 + Duration::from_millis(2000), &ALL))
            .map(|h| h.0)
            .collect();
        assert_eq!(hung, ["gyro"]);
        // the estimate going on past 110 without a command: hung
        let mut w2 = Watchdog::new(Duration::from_millis(500), 10);
        for k in 0..=200 {
            let now = t0 + Duration::from_millis(10 * k);
            for x in WATCHED {
                if x.topic != "atitude/command" || (k % 10 == 0 && k <= 100) {
                    w2.saw(x.topic, k, false, now);
                }
            }
        }
        let (role, why) = w2
            .hung(t0 + Duration::from_millis(2000), &ALL)
            .expect("the controller is hung");
        assert_eq!(role, "controller");
        assert!(
            why.contains("`atitude/estimate` went on to step 200"),
            "{why}"
        );
    }

    #[test]
    fn a_silent_plant_is_hung_on_its_own() {
        let t0 = Instant::now();
        let mut w = Watchdog::new(Duration::from_millis(500), 10);
        run(&mut w, t0, 50, Some(("atitude/truth", 20)));
        let (role, why) = w
            .hung(t0 + Duration::from_millis(800), &ALL)
            .expect("the plant is hung");
        assert_eq!(role, "plant");
        assert!(
            why.contains("nothing on `atitude/truth` after step 20"),
            "{why}"
        );
    }
}
