//! The channels derived from the loop's messages for viewers, made as the
//! messages come (by the launcher's compaction of the flight log, and by
//! the live viewer): the attitude as `tf2_msgs/msg/TFMessage` (orbit →
//! body, orbit → body_estimated), the paper's figures in degrees, and the
//! latency of every hop of the graph per control period. Pure: messages in,
//! CDR messages out ([`atitude_msgs::ros2`] encodes them).

use std::collections::HashMap;

use atitude_msgs as w;
use atitude_msgs::graph::{Graph, Rate};
use atitude_msgs::{FLAG_EMPTY, Header, Layout, TopicId, ros2};

/// The derived channel of the attitude frames.
pub const TF_TOPIC: &str = "/atitude/tf";
/// The derived channel of the paper's figures, in degrees.
pub const FIGURES_TOPIC: &str = "/atitude/figures";
/// The derived channel of the latency of every hop.
pub const LATENCY_TOPIC: &str = "/atitude/latency";

/// A derived channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Derived {
    /// [`TF_TOPIC`].
    Tf,
    /// [`FIGURES_TOPIC`].
    Figures,
    /// [`LATENCY_TOPIC`].
    Latency,
}

impl Derived {
    /// Every derived channel.
    pub const ALL: [Derived; 3] = [Derived::Tf, Derived::Figures, Derived::Latency];

    /// Its channel's topic.
    pub fn topic(self) -> &'static str {
        match self {
            Derived::Tf => TF_TOPIC,
            Derived::Figures => FIGURES_TOPIC,
            Derived::Latency => LATENCY_TOPIC,
        }
    }

    /// Its schema, for a loop of `graph` (the latency has a field per hop).
    pub fn schema(self, graph: &Graph) -> ros2::Schema {
        match self {
            Derived::Tf => ros2::tf_schema(),
            Derived::Figures => ros2::figures_schema(),
            Derived::Latency => {
                let hops: Vec<String> = graph
                    .hops()
                    .iter()
                    .map(|(i, role, _)| ros2::hop_name(*i, role))
                    .collect();
                ros2::latency_schema(&hops)
            }
        }
    }
}

/// One derived message: its channel, log time (simulated, ns) and CDR data.
pub type Out = (Derived, u64, Vec<u8>);

/// The quaternion (scalar first) of the rotation by the vector `a`: the
/// attitude of a body at small angles `a` relative to the orbit frame
/// (`R_BO = exp(−[a×])`, so the body's pose in the orbit frame is `exp([a×])`).
fn pose_quaternion(a: [f64; 3]) -> [f64; 4] {
    let th = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let k = if th < 1e-12 {
        0.5
    } else {
        (th / 2.0).sin() / th
    };
    [(th / 2.0).cos(), k * a[0], k * a[1], k * a[2]]
}

/// Steps of history the derived channels keep for late partners.
const KEEP_STEPS: u64 = 4096;

/// One step's truth and estimate, as far as they have come.
#[derive(Debug, Clone, Copy, Default)]
struct Pair {
    /// Angles and body rate relative to I.
    truth: Option<([f64; 3], [f64; 3])>,
    /// Angles and their √P.
    estimate: Option<([f64; 3], [f64; 3])>,
}

/// One control period's latency: (max, sum, count) of each hop, µs, and
/// the largest end to end (NaN: none yet).
type Period = (Vec<(f64, f64, u64)>, f64);

/// The derived channels, made from the loop's messages as they come (in
/// arrival order: a step's output may come before its input, so each
/// derived value is made when the later of its two ends comes).
pub struct Derive {
    /// (input, output) of every hop of the graph.
    hops: Vec<(TopicId, TopicId)>,
    /// Base steps per control period: the latency channel's period.
    period: u64,
    /// Periods before this one have gone out: late values are dropped.
    flushed: u64,
    /// Publish times of recent messages of hop ends, by (topic, step).
    published: HashMap<(TopicId, u64), u64>,
    /// Per period: (max, sum, count) of each hop's latency, µs, and the
    /// end to end (truth → command received by the clock) in it.
    periods: std::collections::BTreeMap<u64, Period>,
    pairs: HashMap<u64, Pair>,
    newest: u64,
    /// The base step, ns (learnt from the messages).
    step_ns: u64,
}

impl Derive {
    /// The derivation for a loop of `graph` whose control period is
    /// `period` base steps (the latency channel's period).
    pub fn new(graph: &Graph, period: u64) -> Self {
        Self {
            hops: graph.hops().into_iter().map(|(i, _, o)| (i, o)).collect(),
            period: period.max(1),
            flushed: 0,
            published: HashMap::new(),
            periods: std::collections::BTreeMap::new(),
            pairs: HashMap::new(),
            newest: 0,
            step_ns: 0,
        }
    }

    /// The derived messages of one message of the loop (of `topic`, its
    /// raw bytes), appended to `out`.
    pub fn of(&mut self, topic: TopicId, bytes: &[u8], out: &mut Vec<Out>) {
        let Some(h) = Header::from_bytes(&bytes[..bytes.len().min(core::mem::size_of::<Header>())])
        else {
            return;
        };
        let empty = h.flags & FLAG_EMPTY != 0;
        if self.step_ns == 0 && h.step > 0 {
            self.step_ns = h.t_sim_ns / h.step;
        }
        // the attitude, true and estimated, and the error between them
        let pair = if let Some(t) = w::Truth::from_bytes(bytes).filter(|_| topic == TopicId::Truth)
        {
            // the clock's receipt of a new command: the end to end
            if t.cmd_step != atitude_msgs::bits::NO_COMMAND
                && t.cmd_recv_mono_ns >= t.cmd_origin_mono_ns
                && t.cmd_origin_mono_ns > 0
            {
                let e2e = (t.cmd_recv_mono_ns - t.cmd_origin_mono_ns) as f64 / 1e3;
                if let Some(p) = self.period_of(h.step) {
                    p.1 = if p.1.is_nan() { e2e } else { p.1.max(e2e) };
                }
            }
            let p = self.pairs.entry(h.step).or_default();
            p.truth = Some((t.angles_bo_rad, t.omega_bi_b_rps));
            Some(*p)
        } else if let Some(e) =
            w::Estimate::from_bytes(bytes).filter(|_| topic == TopicId::Estimate)
        {
            let sigma = std::array::from_fn(|i| e.p_row_major[7 * i].max(0.0).sqrt());
            let p = self.pairs.entry(h.step).or_default();
            p.estimate = Some((e.angles_rad, sigma));
            Some(*p)
        } else {
            None
        };
        if let Some(Pair {
            truth: Some((truth, rate)),
            estimate: Some((est, sigma)),
        }) = pair
        {
            self.pairs.remove(&h.step);
            out.push((
                Derived::Tf,
                h.t_sim_ns,
                ros2::tf(
                    h.t_sim_ns,
                    &[
                        (ros2::ORBIT_FRAME, ros2::BODY_FRAME, pose_quaternion(truth)),
                        (
                            ros2::ORBIT_FRAME,
                            ros2::BODY_ESTIMATED_FRAME,
                            pose_quaternion(est),
                        ),
                    ],
                ),
            ));
            out.push((
                Derived::Figures,
                h.t_sim_ns,
                ros2::figures(
                    h.step,
                    atitude_model::ns_to_s(h.t_sim_ns),
                    truth,
                    rate,
                    est,
                    sigma,
                ),
            ));
        }
        // hops: made when the later of the two ends has come
        if !empty || topic.spec().rate == Rate::Step {
            let mine = h.t_pub_mono_ns;
            let mut made = Vec::new();
            for (j, (i, o)) in self.hops.iter().enumerate() {
                let other = if *o == topic {
                    self.published.get(&(*i, h.step)).map(|t_in| (*t_in, mine))
                } else if *i == topic {
                    self.published
                        .get(&(*o, h.step))
                        .map(|t_out| (mine, *t_out))
                } else {
                    None
                };
                if let Some((t_in, t_out)) = other
                    && t_out >= t_in
                {
                    made.push((j, (t_out - t_in) as f64 / 1e3));
                }
            }
            if self.hops.iter().any(|(i, o)| *i == topic || *o == topic) {
                self.published.insert((topic, h.step), mine);
            }
            if !made.is_empty()
                && let Some(p) = self.period_of(h.step)
            {
                for (j, us) in made {
                    let (max, sum, count) = &mut p.0[j];
                    *max = if max.is_nan() { us } else { max.max(us) };
                    *sum += us;
                    *count += 1;
                }
            }
        }
        if h.step > self.newest {
            self.newest = h.step;
            // a period two periods back is complete: its latency goes out
            let done = (h.step / self.period).saturating_sub(2);
            self.flush_periods(Some(done), out);
            if h.step.is_multiple_of(KEEP_STEPS) {
                let old = h.step.saturating_sub(KEEP_STEPS);
                self.published.retain(|(_, k), _| *k >= old);
                self.pairs.retain(|k, _| *k >= old);
            }
        }
    }

    /// The latency sums of the period of step `k`, unless it has gone out.
    fn period_of(&mut self, k: u64) -> Option<&mut Period> {
        let p = k / self.period;
        let n = self.hops.len();
        (p >= self.flushed).then(|| {
            self.periods
                .entry(p)
                .or_insert_with(|| (vec![(f64::NAN, 0.0, 0); n], f64::NAN))
        })
    }

    /// The latency of the periods before `until` (all, with `None`).
    fn flush_periods(&mut self, until: Option<u64>, out: &mut Vec<Out>) {
        while let Some((&p, _)) = self.periods.first_key_value() {
            if until.is_some_and(|u| p >= u) {
                break;
            }
            let (hops, e2e) = self.periods.remove(&p).expect("first key");
            self.flushed = p + 1;
            let step = p * self.period;
            let max: Vec<f64> = hops.iter().map(|h| h.0).collect();
            let mean: Vec<f64> = hops
                .iter()
                .map(|h| if h.2 > 0 { h.1 / h.2 as f64 } else { f64::NAN })
                .collect();
            // the period's log time: its first step's simulated time
            let t_ns = self.newest_t_ns(step);
            out.push((
                Derived::Latency,
                t_ns,
                ros2::latency(step, atitude_model::ns_to_s(t_ns), &max, &mean, e2e),
            ));
        }
    }

    /// At the end of the run: the latency of the periods not yet out.
    pub fn finish(&mut self, out: &mut Vec<Out>) {
        self.flush_periods(None, out);
    }

    /// The simulated time of step `k`, from the base step the log has seen.
    fn newest_t_ns(&self, k: u64) -> u64 {
        k.saturating_mul(self.step_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pose_quaternion_turns_the_orbit_frame_into_the_body() {
        let q = pose_quaternion([0.0, 0.0, 0.0]);
        assert_eq!(q, [1.0, 0.0, 0.0, 0.0]);
        let a = [0.01, -0.02, 0.03];
        let q = pose_quaternion(a);
        let n: f64 = q.iter().map(|x| x * x).sum();
        assert!((n - 1.0).abs() < 1e-15);
        // vector part ≈ a/2 for small angles
        for i in 0..3 {
            assert!((q[i + 1] - a[i] / 2.0).abs() < 1e-6);
        }
    }
}
