//! Latency and jitter of a run, read off the message headers in the
//! recorder's log (nothing is measured on the loop's hot path: every process
//! only stamps CLOCK_MONOTONIC into the headers it publishes).
//!
//! - hop A→B: publish time of B's message of step k − publish time of A's
//!   message of step k (transport + B's processing); command→plant: the
//!   plant's receive time of a command − its publish time;
//! - end to end: the plant's receive time of a command − the publish time of
//!   the truth sample that started its chain (`t_origin_mono_ns`); in
//!   realtime also until the plant applies it (its next tick);
//! - plant period jitter (realtime): |tick_k − tick_{k−1} − nominal period|;
//! - deadline misses (realtime): an output published more than one base
//!   period (wall) after its chain's origin; plant ticks more than one period
//!   behind the schedule; consecutive misses are counted once more as one
//!   stall.
//!
//! Statistics are HDR histograms (3 significant digits), in µs.

use std::collections::HashMap;

use atitude_msgs::graph::{Graph, Kind, LOOP, Rate};
use atitude_msgs::{Command, FLAG_EMPTY, Message, TopicId, Truth};
use atitude_runtime::log::Record;
use atitude_scenario::{Clock, Scenario};
use hdrhistogram::Histogram;
use serde::Serialize;

/// Percentiles of one quantity, µs.
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    pub name: String,
    pub count: u64,
    pub min_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// Deadline misses of one component.
#[derive(Debug, Clone, Serialize)]
pub struct Misses {
    pub component: String,
    pub misses: u64,
    pub of: u64,
    /// Runs of misses, one output (tick, for the plant) after the other
    /// among those in the log: one 10 ms stall of a 1 kHz loop is 10
    /// misses and 1 stall.
    pub stalls: u64,
    /// Plant only: the most any tick was behind schedule, µs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worst_behind_us: Option<f64>,
}

/// Everything `atitude latency` reports.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyReport {
    pub clock: String,
    /// Wall-clock base period, µs (realtime), or 0 (lockstep).
    pub base_period_us: f64,
    /// `runtime.realtime_priority` of the run: the roles ran at
    /// `SCHED_FIFO`, the plant at this priority; `None` = default policy.
    pub realtime_priority: Option<i32>,
    pub hops: Vec<Stats>,
    pub end_to_end: Vec<Stats>,
    pub jitter: Vec<Stats>,
    pub deadline_misses: Vec<Misses>,
    /// Raw samples per hop and end-to-end chain, µs (for plots; not serialised).
    #[serde(skip)]
    pub samples: Vec<(String, Vec<f64>)>,
}

struct Acc {
    name: String,
    h: Histogram<u64>,
    raw: Vec<f64>,
}

impl Acc {
    fn new(name: &str) -> Self {
        Self {
            name: name.to_string(),
            h: Histogram::new(3).expect("3 significant digits is valid"),
            raw: Vec::new(),
        }
    }
    fn add(&mut self, later: u64, earlier: u64) {
        if later >= earlier && earlier > 0 {
            let d = later - earlier;
            let _ = self.h.record(d.max(1));
            self.raw.push(d as f64 / 1e3);
        }
    }
    fn stats(&self) -> Stats {
        let q = |p: f64| self.h.value_at_quantile(p) as f64 / 1e3;
        Stats {
            name: self.name.clone(),
            count: self.h.len(),
            min_us: if self.h.is_empty() {
                0.0
            } else {
                self.h.min() as f64 / 1e3
            },
            p50_us: q(0.5),
            p90_us: q(0.9),
            p99_us: q(0.99),
            p999_us: q(0.999),
            max_us: self.h.max() as f64 / 1e3,
        }
    }
}

/// The latency report of a run's records, for its scenario.
pub fn of_run(sc: &Scenario, records: &[Record]) -> LatencyReport {
    let realtime = sc.clock == Clock::Realtime;
    let period = if realtime {
        (sc.params().base_step_ns() as f64 / sc.runtime.pace).round() as u64
    } else {
        0
    };
    LatencyReport {
        realtime_priority: LOOP.clock().and_then(|c| sc.role_priority(c)),
        ..analyse(&LOOP, records, realtime, period)
    }
}

/// The hops of `graph` ([`Graph::hops`]).
fn hops(graph: &Graph) -> Vec<(TopicId, &'static str, TopicId)> {
    graph.hops()
}

/// Compute the report from a log of `graph`'s loop. `base_period_wall_ns`
/// is the realtime tick period (0 in lockstep).
pub fn analyse(
    graph: &Graph,
    records: &[Record],
    realtime: bool,
    base_period_wall_ns: u64,
) -> LatencyReport {
    // publish times by (topic, step)
    let mut truth: HashMap<u64, Truth> = HashMap::new();
    let mut pubs: HashMap<(TopicId, u64), (u64, u64)> = HashMap::new(); // (t_pub, t_origin)
    for r in records {
        let h = r.header();
        if let Some(t) = r.get::<Truth>() {
            truth.insert(h.step, t);
        } else if h.flags & FLAG_EMPTY == 0 || r.topic.spec().rate == Rate::Step {
            pubs.insert((r.topic, h.step), (h.t_pub_mono_ns, h.t_origin_mono_ns));
        }
    }
    let mut steps: Vec<u64> = truth.keys().copied().collect();
    steps.sort_unstable();
    // the hops between stream topics, then those of the control instants
    let all = hops(graph);
    let (stream_hops, control_hops): (Vec<_>, Vec<_>) = all
        .iter()
        .partition(|(_, _, o)| o.spec().rate == Rate::Step);
    let name = |(i, role, _): &(TopicId, &str, TopicId)| format!("{} → {role}", i.short());
    let mut hops: Vec<Acc> = stream_hops.iter().map(|h| Acc::new(&name(h))).collect();
    let mut ctl_hops: Vec<Acc> = control_hops.iter().map(|h| Acc::new(&name(h))).collect();
    let cmd = Command::TOPIC;
    let clock = graph.clock().map_or("clock", |c| c.name);
    let mut cmd_plant = Acc::new(&format!("{} → {clock}", cmd.short()));
    let mut e2e = Acc::new(&format!("truth → command received by the {clock}"));
    let mut e2e_applied = Acc::new(&format!("truth → command applied by the {clock}"));
    let mut jitter = Acc::new(&format!("{clock} tick period |actual − nominal|"));
    // (component, its output, misses, of, stalls, whether its previous output missed)
    let mut miss: Vec<(&str, TopicId, u64, u64, u64, bool)> = graph
        .roles()
        .iter()
        .filter(|r| r.kind == Kind::Loop)
        .filter_map(|r| r.output().map(|o| (r.name, o, 0, 0, 0, false)))
        .collect();
    let period = base_period_wall_ns;
    let (plant_late, plant_ticks) = if realtime {
        let ticks = steps.iter().map(|k| (*k, truth[k].tick_mono_ns));
        (
            atitude_runtime::late_ticks(ticks, period),
            steps.len() as u64,
        )
    } else {
        (atitude_runtime::Lateness::default(), 0)
    };
    let mut seen_cmd = None;
    let mut prev_tick = None;
    let published = |t: TopicId, k: u64| -> Option<(u64, u64)> {
        if t == Truth::TOPIC {
            truth.get(&k).map(|m| (m.header.t_pub_mono_ns, 0))
        } else {
            pubs.get(&(t, k)).copied()
        }
    };
    for &k in &steps {
        let t = truth[&k];
        for (acc, (i, _, o)) in hops
            .iter_mut()
            .zip(&stream_hops)
            .chain(ctl_hops.iter_mut().zip(&control_hops))
        {
            if let (Some((fa, _)), Some((fb, _))) = (published(*i, k), published(*o, k)) {
                acc.add(fb, fa);
            }
        }
        if t.cmd_step != atitude_msgs::bits::NO_COMMAND && seen_cmd != Some(t.cmd_step) {
            seen_cmd = Some(t.cmd_step);
            if let Some((pc, _)) = pubs.get(&(cmd, t.cmd_step)) {
                cmd_plant.add(t.cmd_recv_mono_ns, *pc);
                e2e.add(t.cmd_recv_mono_ns, t.cmd_origin_mono_ns);
                if realtime {
                    // truth k carries the command applied over [k−1, k): taken at
                    // tick k−1, or just after it if it arrived between that
                    // tick's wake-up and the take (the chain ran while the
                    // plant published)
                    if let Some(prev) = truth.get(&(k - 1)) {
                        e2e_applied.add(
                            prev.tick_mono_ns.max(t.cmd_recv_mono_ns),
                            t.cmd_origin_mono_ns,
                        );
                    }
                }
            }
        }
        if realtime {
            if let Some(p) = prev_tick {
                let d = t.tick_mono_ns as i128 - p as i128 - period as i128;
                let _ = jitter.h.record(d.unsigned_abs() as u64);
                jitter.raw.push(d as f64 / 1e3);
            }
            prev_tick = Some(t.tick_mono_ns);
            for (_, out, m, of, stalls, prev_missed) in miss.iter_mut() {
                if let Some((tpub, origin)) = pubs.get(&(*out, k)).copied() {
                    *of += 1;
                    let missed = tpub > origin + period;
                    if missed {
                        *m += 1;
                        *stalls += u64::from(!*prev_missed);
                    }
                    *prev_missed = missed;
                }
            }
        }
    }
    let mut all_hops: Vec<&Acc> = hops.iter().chain(&ctl_hops).collect();
    all_hops.push(&cmd_plant);
    let mut samples: Vec<(String, Vec<f64>)> = all_hops
        .iter()
        .map(|a| (a.name.clone(), a.raw.clone()))
        .collect();
    samples.push((e2e.name.clone(), e2e.raw.clone()));
    let mut deadline_misses = Vec::new();
    let mut end_to_end = vec![e2e.stats()];
    let mut jit = Vec::new();
    if realtime {
        end_to_end.push(e2e_applied.stats());
        samples.push((e2e_applied.name.clone(), e2e_applied.raw.clone()));
        jit.push(jitter.stats());
        deadline_misses.push(Misses {
            component: format!("{clock} (ticks > 1 period behind schedule)"),
            misses: plant_late.late,
            of: plant_ticks,
            stalls: plant_late.stalls,
            worst_behind_us: Some(plant_late.worst_behind_ns as f64 / 1e3),
        });
        for (c, _, m, of, stalls, _) in miss {
            deadline_misses.push(Misses {
                component: c.to_string(),
                misses: m,
                of,
                stalls,
                worst_behind_us: None,
            });
        }
    }
    LatencyReport {
        clock: if realtime {
            "realtime".into()
        } else {
            "lockstep".into()
        },
        base_period_us: period as f64 / 1e3,
        realtime_priority: None,
        hops: all_hops.iter().map(|a| a.stats()).collect(),
        end_to_end,
        jitter: jit,
        deadline_misses,
        samples,
    }
}

impl std::fmt::Display for LatencyReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let head = |f: &mut std::fmt::Formatter<'_>, title: &str| {
            writeln!(
                f,
                "  {title:<44}{:>8}{:>10}{:>10}{:>10}{:>10}{:>10}{:>10}",
                "count", "min", "p50", "p90", "p99", "p99.9", "max"
            )
        };
        let row = |f: &mut std::fmt::Formatter<'_>, s: &Stats| {
            writeln!(
                f,
                "  {:<44}{:>8}{:>10.1}{:>10.1}{:>10.1}{:>10.1}{:>10.1}{:>10.1}",
                s.name, s.count, s.min_us, s.p50_us, s.p90_us, s.p99_us, s.p999_us, s.max_us
            )
        };
        if self.clock == "realtime" {
            let sched = match self.realtime_priority {
                Some(p) => format!(", SCHED_FIFO (plant at priority {p})"),
                None => String::new(),
            };
            writeln!(
                f,
                "latency and jitter [µs], realtime, base period {:.1} µs (wall){sched}",
                self.base_period_us
            )?;
        } else {
            writeln!(
                f,
                "latency [µs], lockstep (hops include waiting for the slowest input)"
            )?;
        }
        head(f, "hop")?;
        for s in &self.hops {
            row(f, s)?;
        }
        head(f, "end to end")?;
        for s in &self.end_to_end {
            row(f, s)?;
        }
        if !self.jitter.is_empty() {
            head(f, "period jitter")?;
            for s in &self.jitter {
                row(f, s)?;
            }
        }
        if !self.deadline_misses.is_empty() {
            writeln!(
                f,
                "  {:<44}{:>8}{:>10}{:>10}{:>16}",
                "deadline misses", "missed", "of", "stalls", "worst behind"
            )?;
            for m in &self.deadline_misses {
                let worst = m
                    .worst_behind_us
                    .map_or(String::new(), |w| format!("{:.1} µs", w));
                let line = format!(
                    "  {:<44}{:>8}{:>10}{:>10}{:>16}",
                    m.component, m.misses, m.of, m.stalls, worst
                );
                writeln!(f, "{}", line.trim_end())?;
            }
        }
        Ok(())
    }
}
