//! The loop's graph, declared once: every topic with its message type, rate
//! and queue settings, and every role with the topics it reads and
//! publishes, whether it may be restarted, its exit code and its realtime
//! priority. The launcher's process specs, the hang watchdog and the stall
//! finder, the topics that cross between hosts, the recorder's streams,
//! export, replay, the latency hops, the bridge's dispatch, `docs/icd.md`
//! and the Python mirror are all derived from these two tables; none of them
//! restates them.
//!
//! A topic is bound to its payload type here and nowhere else
//! ([`Message::TOPIC`]), so a wrong name/type pair does not compile; the one
//! place that goes from a topic to its type is [`TopicId::visit`].

use std::borrow::Cow;

use crate::Message;
use crate::{
    Command, Consumed, Estimate, Gyro, GyroTruth, Header, Horizon, Progress, Ready, Sun, Truth,
};

/// The first part of every topic's service name (`atitude/truth`), and of
/// the Zenoh keys of a run that spans hosts.
pub const NAMESPACE: &str = "atitude";

/// Settings every topic's publish-subscribe service shares (with its own
/// in [`TopicSpec`]); `atitude_runtime::port`, the Python mirror and the C
/// header all read them from here.
pub mod service {
    /// Samples a subscriber may hold at once.
    pub const SUBSCRIBER_MAX_BORROWED_SAMPLES: usize = 2;
    /// A full subscriber queue drops its oldest sample rather than block
    /// the publisher.
    pub const SAFE_OVERFLOW: bool = true;
    /// Nodes that may open a service (and its event service): the roles,
    /// restarts, the launcher and tools.
    pub const MAX_NODES: usize = 32;
}

/// How often a topic carries a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rate {
    /// One message per base step k, in order (a sensor slower than the base
    /// step sends empty step markers in between).
    Step,
    /// One message per control instant (k a multiple of the control period
    /// C), and one at the last step; in open loop every base step.
    Control,
    /// Not tied to steps: start-up announcements, the recorder's progress.
    Signal,
}

/// Queue depth of a topic's subscribers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Depth {
    /// `n` queue units plus 4 samples; a queue unit is the base steps of a
    /// control period in lockstep (no producer runs further ahead than
    /// that), at least a quarter of a wall second of messages in realtime.
    Periods(usize),
    /// A fixed number of samples.
    Fixed(usize),
}

/// One topic: its service name and settings. The payload type is the one
/// bound to [`TopicSpec::id`] ([`TopicId::visit`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSpec {
    pub id: TopicId,
    /// iceoryx2 service name (the run's domain keeps runs apart).
    pub name: &'static str,
    /// What it carries.
    pub doc: &'static str,
    pub rate: Rate,
    /// Publishers the service admits (restarts and tools included).
    pub max_publishers: usize,
    /// Subscribers the service admits (readers, recorder, tools).
    pub max_subscribers: usize,
    /// Samples a late subscriber receives when it connects.
    pub history: usize,
    pub depth: Depth,
}

impl TopicSpec {
    /// The name without the `atitude/` prefix (`truth`), as scenario files,
    /// CSV exports and Zenoh keys spell it.
    pub fn short(&self) -> &'static str {
        self.name
            .strip_prefix(NAMESPACE)
            .and_then(|n| n.strip_prefix('/'))
            .unwrap_or(self.name)
    }

    /// Subscriber queue depth for `q` base steps per queue unit.
    pub fn queue_depth(&self, q: usize) -> usize {
        match self.depth {
            Depth::Periods(n) => n * q.max(1) + 4,
            Depth::Fixed(n) => n,
        }
    }

    /// The depth as the mirrors' two columns: `(depth_periods,
    /// fixed_depth)`, one of them 0.
    pub fn depth_columns(&self) -> (usize, usize) {
        match self.depth {
            Depth::Periods(n) => (n, 0),
            Depth::Fixed(n) => (0, n),
        }
    }

    /// Name of the event service paired with this topic.
    pub fn event_name(&self) -> String {
        format!("{}.ev", self.name)
    }

    /// `max_notifiers` of the paired event service (publishers, the
    /// launcher's and a spare).
    pub fn event_max_notifiers(&self) -> usize {
        self.max_publishers.max(4) + 2
    }

    /// `max_listeners` of the paired event service.
    pub fn event_max_listeners(&self) -> usize {
        self.max_subscribers + 2
    }

    /// Whether the last message of a run on this topic carries
    /// [`crate::FLAG_LAST`] (every topic but the signals).
    pub fn ends(&self) -> bool {
        self.rate != Rate::Signal
    }
}

/// Code that is generic over a message type, run for the type of one topic
/// by [`TopicId::visit`].
pub trait Visit {
    type Out;
    fn visit<T: Message>(self) -> Self::Out;
}

macro_rules! topics {
    ($(
        $(#[doc = $doc:expr])*
        $id:ident => $ty:ty { $($field:ident : $value:expr),* $(,)? }
    )*) => {
        /// A topic of the loop.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum TopicId {
            $( $(#[doc = $doc])* $id, )*
        }

        /// Every topic, in [`TopicId`] order.
        pub const TOPICS: &[TopicSpec] = &[
            $( TopicSpec { id: TopicId::$id, doc: concat!($($doc),*), $($field: $value),* }, )*
        ];

        impl TopicId {
            /// Every topic, in table order.
            pub const ALL: &'static [TopicId] = &[$(TopicId::$id),*];

            /// Run `v` for this topic's message type: the one topic → type
            /// dispatch of the code base.
            pub fn visit<V: Visit>(self, v: V) -> V::Out {
                match self {
                    $( TopicId::$id => v.visit::<$ty>(), )*
                }
            }
        }

        $(
            impl Message for $ty {
                const TOPIC: TopicId = TopicId::$id;
                fn header(&self) -> &Header {
                    &self.header
                }
                fn header_mut(&mut self) -> &mut Header {
                    &mut self.header
                }
                fn zeroed() -> Self {
                    <$ty>::zeroed()
                }
            }
        )*
    };
}

topics! {
    /// Truth state from the plant, every base step.
    Truth => Truth {
        name: "atitude/truth", rate: Rate::Step, max_publishers: 2, max_subscribers: 8,
        history: 0, depth: Depth::Periods(3),
    }
    /// Gyro measurement, every base step.
    Gyro => Gyro {
        name: "atitude/gyro", rate: Rate::Step, max_publishers: 2, max_subscribers: 6,
        history: 0, depth: Depth::Periods(3),
    }
    /// The gyro's true drift (truth, for the recorder only).
    GyroTruth => GyroTruth {
        name: "atitude/gyro_truth", rate: Rate::Step, max_publishers: 2, max_subscribers: 4,
        history: 0, depth: Depth::Periods(3),
    }
    /// Horizon sensor roll and pitch, every base step (empty markers between samples).
    Horizon => Horizon {
        name: "atitude/horizon", rate: Rate::Step, max_publishers: 2, max_subscribers: 6,
        history: 0, depth: Depth::Periods(3),
    }
    /// Sun sensor yaw, every base step (empty markers between samples).
    Sun => Sun {
        name: "atitude/sun", rate: Rate::Step, max_publishers: 2, max_subscribers: 6,
        history: 0, depth: Depth::Periods(3),
    }
    /// The filter's estimate, every base step.
    Estimate => Estimate {
        name: "atitude/estimate", rate: Rate::Step, max_publishers: 2, max_subscribers: 6,
        history: 0, depth: Depth::Periods(3),
    }
    /// Body torque command, at control instants.
    Command => Command {
        name: "atitude/command", rate: Rate::Control, max_publishers: 2, max_subscribers: 6,
        history: 0, depth: Depth::Periods(3),
    }
    /// A role announces that its ports exist (start-up only).
    Ready => Ready {
        name: "atitude/ready", rate: Rate::Signal, max_publishers: 12, max_subscribers: 12,
        history: 16, depth: Depth::Fixed(16),
    }
    /// The recorder's progress: every stream is logged up to this step.
    Progress => Progress {
        name: "atitude/progress", rate: Rate::Signal, max_publishers: 12, max_subscribers: 12,
        history: 1, depth: Depth::Fixed(4),
    }
    /// How far a role that publishes no stream has read (the lockstep clock waits for it).
    Consumed => Consumed {
        name: "atitude/consumed", rate: Rate::Signal, max_publishers: 12, max_subscribers: 4,
        history: 0, depth: Depth::Periods(3),
    }
}

impl TopicId {
    /// This topic's row of [`TOPICS`].
    pub fn spec(self) -> &'static TopicSpec {
        &TOPICS[self as usize]
    }

    /// The service name (`atitude/truth`).
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// The short name (`truth`).
    pub fn short(self) -> &'static str {
        self.spec().short()
    }

    /// The topic of service name `name` (`atitude/gyro`) or short name (`gyro`).
    pub fn from_name(name: &str) -> Option<Self> {
        TOPICS
            .iter()
            .find(|t| t.name == name || t.short() == name)
            .map(|t| t.id)
    }

    /// The versioned iceoryx2 type name of this topic's payload.
    pub fn type_name(self) -> &'static str {
        struct V;
        impl Visit for V {
            type Out = &'static str;
            fn visit<T: Message>(self) -> &'static str {
                T::TYPE_NAME
            }
        }
        self.visit(V)
    }

    /// Size of this topic's payload in bytes.
    pub fn size(self) -> usize {
        struct V;
        impl Visit for V {
            type Out = usize;
            fn visit<T: Message>(self) -> usize {
                T::size()
            }
        }
        self.visit(V)
    }
}

impl std::fmt::Display for TopicId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How a role uses one of its inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Use {
    /// The role steps when it has this input's message of the step: it
    /// drives the role (and its silence stalls it).
    Drives,
    /// Read as it comes (start-up announcements, flow control): it does not
    /// decide when the role steps.
    Sampled,
}

/// What part a role plays in the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Owns simulated time and the truth: runs on the clock (or, in
    /// lockstep, steps when its inputs allow); waits at start-up for every
    /// role that announces itself.
    Clock,
    /// Writes the run's log: every topic it reads is logged; runs on the
    /// plant's host, off the loop's CPUs.
    Recorder,
    /// Answers its inputs (a sensor, the estimator, the controller).
    Loop,
    /// A host's Zenoh bridge (not a role of the graph: one per host of a
    /// multi-host run).
    Bridge,
    /// Shows the loop to people while it runs ([`VIEWER`]): reads what comes
    /// without driving anything or being waited for but at start-up; runs
    /// off the loop's CPUs, like the recorder.
    Viewer,
}

/// One role of the loop: one process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RoleSpec {
    /// Role name: the `atitude-<name>` executable, `[roles.<name>]`, logs.
    pub name: &'static str,
    /// What it does.
    pub doc: &'static str,
    pub kind: Kind,
    /// The topics it reads, and how.
    pub reads: &'static [(TopicId, Use)],
    /// The topics it publishes; the first is its output, the one its
    /// answers are judged on.
    pub publishes: &'static [TopicId],
    /// It may be started again when it fails (`on_failure = "restart"`).
    pub restartable: bool,
    /// Exit code of `atitude run` when this role fails.
    pub exit_code: u8,
    /// Under `runtime.realtime_priority = P` it runs at `SCHED_FIFO`
    /// P − this (downstream above upstream, the clock above all); `None`:
    /// the default policy.
    pub priority_below: Option<i32>,
}

impl RoleSpec {
    /// The topic its answers are judged on (its first publication), if any.
    pub fn output(&self) -> Option<TopicId> {
        self.publishes.first().copied()
    }

    /// The inputs that drive it.
    pub fn drives(&self) -> impl Iterator<Item = TopicId> + '_ {
        self.reads
            .iter()
            .filter(|(_, u)| *u == Use::Drives)
            .map(|(t, _)| *t)
    }

    /// It reads `topic`.
    pub fn reads_topic(&self, topic: TopicId) -> bool {
        self.reads.iter().any(|(t, _)| *t == topic)
    }

    /// It publishes `topic`.
    pub fn publishes_topic(&self, topic: TopicId) -> bool {
        self.publishes.contains(&topic)
    }

    /// It announces itself at start-up (the clock waits for it).
    pub fn announces(&self) -> bool {
        self.publishes_topic(TopicId::Ready)
    }
}

macro_rules! roles {
    ($( $(#[doc = $doc:expr])* $id:ident { $($field:ident : $value:expr),* $(,)? } )*) => {
        /// A role of the shipped loop, in start order.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum Role {
            $( $(#[doc = $doc])* $id, )*
        }

        /// The shipped loop's roles, in [`Role`] order (the start order).
        pub const ROLES: &[RoleSpec] = &[
            $( RoleSpec { doc: concat!($($doc),*), $($field: $value),* }, )*
        ];

        impl Role {
            /// Every role, in start order.
            pub const ALL: &'static [Role] = &[$(Role::$id),*];
        }
    };
}

use TopicId as T;
use Use::{Drives, Sampled};

roles! {
    /// Logs every message of every stream; holds the plant within
    /// `runtime.recorder_lag_periods` of what it has written.
    Recorder {
        name: "recorder", kind: Kind::Recorder,
        reads: &[(T::Truth, Drives), (T::Gyro, Drives), (T::GyroTruth, Drives), (T::Horizon, Drives),
                 (T::Sun, Drives), (T::Estimate, Drives), (T::Command, Drives)],
        publishes: &[T::Progress, T::Ready],
        restartable: false, exit_code: 3, priority_below: None,
    }
    /// The truth dynamics: rigid body, reaction wheels, gravity gradient,
    /// disturbances, orbit, Sun; owns simulated time.
    Plant {
        name: "plant", kind: Kind::Clock,
        reads: &[(T::Command, Drives), (T::Progress, Sampled), (T::Ready, Sampled), (T::Consumed, Sampled)],
        publishes: &[T::Truth],
        restartable: false, exit_code: 4, priority_below: Some(0),
    }
    /// The gyro block: the measured rate w̄ = ω + b + n and, for the recorder
    /// only, the true drift b (a random walk).
    Gyro {
        name: "gyro", kind: Kind::Loop,
        reads: &[(T::Truth, Drives)],
        publishes: &[T::Gyro, T::GyroTruth, T::Ready],
        restartable: true, exit_code: 5, priority_below: Some(3),
    }
    /// The horizon sensor: roll and pitch of B relative to O, white noise
    /// and optional bias, at its own rate.
    Horizon {
        name: "horizon", kind: Kind::Loop,
        reads: &[(T::Truth, Drives)],
        publishes: &[T::Horizon, T::Ready],
        restartable: true, exit_code: 6, priority_below: Some(3),
    }
    /// The Sun sensor reduced to a yaw observation, invalid in eclipse, at
    /// its own rate.
    Sun {
        name: "sun", kind: Kind::Loop,
        reads: &[(T::Truth, Drives)],
        publishes: &[T::Sun, T::Ready],
        restartable: true, exit_code: 7, priority_below: Some(3),
    }
    /// The 6-state kinematic Kalman filter: propagates on the gyro, updates
    /// on horizon and Sun observations, estimates the gyro drifts.
    Estimator {
        name: "estimator", kind: Kind::Loop,
        reads: &[(T::Gyro, Drives), (T::Horizon, Drives), (T::Sun, Drives)],
        publishes: &[T::Estimate, T::Ready],
        restartable: true, exit_code: 8, priority_below: Some(2),
    }
    /// The kinematic control law (A, B or C): reaction-wheel torques from
    /// the estimate, never the dynamics; or, in open loop, the torque profile.
    Controller {
        name: "controller", kind: Kind::Loop,
        reads: &[(T::Estimate, Drives)],
        publishes: &[T::Command, T::Ready],
        restartable: true, exit_code: 9, priority_below: Some(1),
    }
}

/// The Zenoh bridge of a host of a multi-host run: supervised like a role,
/// not part of the graph (it carries the topics that cross between hosts).
pub const BRIDGE: RoleSpec = RoleSpec {
    name: "bridge",
    doc: "Carries the topics that cross between hosts over Zenoh.",
    kind: Kind::Bridge,
    reads: &[],
    publishes: &[],
    restartable: false,
    exit_code: 10,
    priority_below: None,
};

/// Where the live viewer serves unless told (`atitude run --live [ADDR]`).
pub const VIEWER_ADDR: &str = "127.0.0.1:8765";

/// The live viewer (`atitude run --live`): serves every stream of the loop
/// and the derived channels over the Foxglove WebSocket protocol. Not a
/// role of [`LOOP`]: the launcher runs `LOOP.with(VIEWER)` when asked.
/// Every read is sampled: it drives nothing, nobody waits for it after
/// start-up, and when it falls behind iceoryx2 overwrites its oldest
/// samples (it counts them) instead of holding a publisher.
pub const VIEWER: RoleSpec = RoleSpec {
    name: "viewer",
    doc: "Serves the running loop to Foxglove (WebSocket protocol): every stream, the attitude frames, the paper's figures, the latency.",
    kind: Kind::Viewer,
    reads: &[
        (T::Truth, Sampled),
        (T::Gyro, Sampled),
        (T::GyroTruth, Sampled),
        (T::Horizon, Sampled),
        (T::Sun, Sampled),
        (T::Estimate, Sampled),
        (T::Command, Sampled),
    ],
    publishes: &[T::Ready],
    restartable: true,
    exit_code: 12,
    priority_below: None,
};

impl Role {
    /// This role's row of [`ROLES`].
    pub fn spec(self) -> &'static RoleSpec {
        &ROLES[self as usize]
    }

    /// The role name (`gyro`).
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// The shipped role named `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        ROLES
            .iter()
            .position(|r| r.name == name)
            .map(|i| Self::ALL[i])
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A loop's graph: its roles (the shipped ones, [`LOOP`], or those plus
/// roles of your own, [`Graph::with`]) over the topic table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Graph {
    roles: Cow<'static, [RoleSpec]>,
}

/// The shipped loop.
pub const LOOP: Graph = Graph {
    roles: Cow::Borrowed(ROLES),
};

impl Graph {
    /// This graph with one more role (appended: it starts last).
    pub fn with(mut self, role: RoleSpec) -> Self {
        self.roles.to_mut().push(role);
        self
    }

    /// Every role, in start order.
    pub fn roles(&self) -> &[RoleSpec] {
        &self.roles
    }

    /// The role named `name`.
    pub fn role(&self, name: &str) -> Option<&RoleSpec> {
        self.roles.iter().find(|r| r.name == name)
    }

    /// The role names, in start order.
    pub fn names(&self) -> Vec<&'static str> {
        self.roles.iter().map(|r| r.name).collect()
    }

    /// The roles that may be restarted.
    pub fn restartable(&self) -> impl Iterator<Item = &RoleSpec> {
        self.roles.iter().filter(|r| r.restartable)
    }

    /// The roles that publish `topic`.
    pub fn publishers(&self, topic: TopicId) -> impl Iterator<Item = &RoleSpec> {
        self.roles.iter().filter(move |r| r.publishes_topic(topic))
    }

    /// The roles that read `topic`.
    pub fn readers(&self, topic: TopicId) -> impl Iterator<Item = &RoleSpec> {
        self.roles.iter().filter(move |r| r.reads_topic(topic))
    }

    /// The role whose output is `topic` (its first publication).
    pub fn owner(&self, topic: TopicId) -> Option<&RoleSpec> {
        self.roles.iter().find(|r| r.output() == Some(topic))
    }

    /// The role that owns time.
    pub fn clock(&self) -> Option<&RoleSpec> {
        self.roles.iter().find(|r| r.kind == Kind::Clock)
    }

    /// The role that writes the log.
    pub fn recorder(&self) -> Option<&RoleSpec> {
        self.roles.iter().find(|r| r.kind == Kind::Recorder)
    }

    /// The topics the recorder logs (what it reads), in topic order.
    pub fn logged(&self) -> Vec<TopicId> {
        TopicId::ALL
            .iter()
            .copied()
            .filter(|t| self.recorder().is_some_and(|r| r.reads_topic(*t)))
            .collect()
    }

    /// The roles that publish no stream but say how far they have read
    /// (`consumed`): the lockstep clock holds back for each of them, as for
    /// the recorder.
    pub fn sinks(&self) -> impl Iterator<Item = &RoleSpec> {
        self.roles
            .iter()
            .filter(|r| r.kind == Kind::Loop && r.publishes_topic(TopicId::Consumed))
    }

    /// The roles the clock waits for at start-up (those that announce).
    pub fn awaited(&self) -> impl Iterator<Item = &RoleSpec> {
        self.roles.iter().filter(|r| r.announces())
    }

    /// The hops of the graph: every role that answers its inputs (a `Loop`
    /// role), from each input that drives it to its output, in role order:
    /// (input, role, output).
    pub fn hops(&self) -> Vec<(TopicId, &'static str, TopicId)> {
        self.roles
            .iter()
            .filter(|r| r.kind == Kind::Loop)
            .filter_map(|r| r.output().map(|o| (r, o)))
            // a role whose only publication is its announcement answers nothing
            .filter(|(_, o)| o.spec().rate != Rate::Signal)
            .flat_map(|(r, o)| r.drives().map(move |i| (i, r.name, o)))
            .collect()
    }

    /// What is wrong with this graph, if anything: names and exit codes
    /// unique; exactly one clock and one recorder; every topic that is read
    /// has a publisher; every stream one publisher, and that publisher's
    /// output, if any role's.
    pub fn check(&self) -> Result<(), String> {
        for (i, r) in self.roles.iter().enumerate() {
            if let Some(o) = self.roles[..i].iter().find(|o| o.name == r.name) {
                return Err(format!("role `{}` is declared twice", o.name));
            }
            if let Some(o) = self.roles[..i].iter().find(|o| o.exit_code == r.exit_code) {
                return Err(format!(
                    "roles `{}` and `{}` share exit code {}",
                    o.name, r.name, r.exit_code
                ));
            }
            if r.exit_code == BRIDGE.exit_code || r.exit_code < 3 {
                return Err(format!(
                    "role `{}`: exit code {} is taken (0-2, and {} for the bridge)",
                    r.name, r.exit_code, BRIDGE.exit_code
                ));
            }
            // a role that answers its inputs with no stream of its own
            // would not hold the lockstep clock back: it would be overrun
            let stream = |t: TopicId| t.spec().rate != Rate::Signal;
            if r.kind == Kind::Loop
                && r.drives().any(stream)
                && !r.publishes.iter().copied().any(stream)
                && !r.publishes_topic(TopicId::Consumed)
            {
                return Err(format!(
                    "role `{}` publishes no stream: it must publish `{}`, or the lockstep loop runs ahead of it and overwrites what it has not read",
                    r.name,
                    TopicId::Consumed
                ));
            }
            // (nobody may say `consumed`: a graph without sinks)
            for (t, _) in r.reads.iter().filter(|(t, _)| *t != TopicId::Consumed) {
                if self.publishers(*t).next().is_none() {
                    return Err(format!(
                        "role `{}` reads `{t}`, which nobody publishes",
                        r.name
                    ));
                }
            }
        }
        for kind in [Kind::Clock, Kind::Recorder] {
            let n = self.roles.iter().filter(|r| r.kind == kind).count();
            if n != 1 {
                return Err(format!("the graph has {n} roles of kind {kind:?}, not one"));
            }
        }
        for t in TOPICS.iter().filter(|t| t.rate != Rate::Signal) {
            let n = self.publishers(t.id).count();
            if n > 1 {
                return Err(format!("`{}` has {n} publishers", t.name));
            }
        }
        Ok(())
    }
}

/// What the replay of a role feeds it on a topic it reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feed {
    /// The recorded messages, in step order.
    Log,
    /// An announcement as each role that announces itself.
    Announce,
    /// The recorder's progress at the last step: nothing holds the role back.
    Progress,
    /// Nothing: a replay runs no role that publishes no stream, so nobody
    /// holds the role back.
    Nothing,
}

impl Graph {
    /// How the replay of a role feeds it `topic`: logged topics from the log,
    /// the signals made up (no role's state depends on their contents).
    pub fn feed(&self, topic: TopicId) -> Option<Feed> {
        if self.logged().contains(&topic) {
            return Some(Feed::Log);
        }
        match topic {
            TopicId::Ready => Some(Feed::Announce),
            TopicId::Progress => Some(Feed::Progress),
            TopicId::Consumed => Some(Feed::Nothing),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tables_are_in_enum_order_and_the_graph_is_sound() {
        for (i, t) in TOPICS.iter().enumerate() {
            assert_eq!(t.id as usize, i, "{}", t.name);
            assert_eq!(TopicId::from_name(t.short()), Some(t.id));
        }
        for (i, r) in Role::ALL.iter().enumerate() {
            assert_eq!(*r as usize, i);
            assert_eq!(format!("{r:?}").to_lowercase(), r.name());
            assert_eq!(Role::from_name(r.name()), Some(*r));
        }
        LOOP.check().expect("the shipped graph is sound");
        assert_eq!(LOOP.clock().map(|r| r.name), Some(Role::Plant.name()));
        assert_eq!(LOOP.recorder().map(|r| r.name), Some(Role::Recorder.name()));
        // every stream has exactly one publisher, and the recorder logs it
        for t in TOPICS.iter().filter(|t| t.rate != Rate::Signal) {
            assert_eq!(LOOP.publishers(t.id).count(), 1, "{}", t.name);
            assert!(LOOP.logged().contains(&t.id), "{}", t.name);
        }
        // every role but the clock announces itself
        let awaited: Vec<_> = LOOP.awaited().map(|r| r.name).collect();
        let others: Vec<_> = ROLES
            .iter()
            .filter(|r| r.kind != Kind::Clock)
            .map(|r| r.name)
            .collect();
        assert_eq!(awaited, others);
    }

    #[test]
    fn a_bad_graph_is_named() {
        let twice = LOOP.clone().with(*Role::Gyro.spec());
        assert_eq!(twice.check().unwrap_err(), "role `gyro` is declared twice");
        let orphan = LOOP.clone().with(RoleSpec {
            name: "monitor",
            doc: "",
            kind: Kind::Loop,
            reads: &[],
            publishes: &[TopicId::Estimate],
            restartable: true,
            exit_code: 11,
            priority_below: None,
        });
        assert_eq!(
            orphan.check().unwrap_err(),
            "`atitude/estimate` has 2 publishers"
        );
        let code = LOOP.clone().with(RoleSpec {
            exit_code: 10,
            name: "monitor",
            publishes: &[TopicId::Consumed],
            ..*Role::Gyro.spec()
        });
        assert!(code.check().unwrap_err().contains("exit code 10 is taken"));
        // a role that reads the loop and publishes no stream must say how
        // far it has read, or lockstep overruns it
        let sink = RoleSpec {
            exit_code: 11,
            name: "monitor",
            publishes: &[TopicId::Ready],
            ..*Role::Gyro.spec()
        };
        let silent = LOOP.clone().with(sink);
        assert!(
            silent.check().unwrap_err().starts_with(
                "role `monitor` publishes no stream: it must publish `atitude/consumed`"
            ),
            "{:?}",
            silent.check()
        );
        let said = LOOP.clone().with(RoleSpec {
            publishes: &[TopicId::Consumed, TopicId::Ready],
            ..sink
        });
        said.check().expect("a sink that says how far it has read");
        assert_eq!(
            said.sinks().map(|r| r.name).collect::<Vec<_>>(),
            ["monitor"]
        );
        assert_eq!(LOOP.sinks().count(), 0);
    }
}
