//! The topic table: each topic's name, payload type and queue settings.
//! A payload type belongs to exactly one topic ([`Message::TOPIC`]), so a
//! wrong name/type pair does not compile; iceoryx2's type check (type name,
//! size, alignment) is the runtime backstop.

use core::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;

use crate::{
    Command, Estimate, Gyro, GyroTruth, Header, Horizon, Layout, Progress, Ready, Sun, Truth,
};

/// Queue settings of a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// Service name (the run's domain keeps runs apart).
    pub name: &'static str,
    /// Publishers the service admits (restart and tool headroom included).
    pub max_publishers: usize,
    /// Subscribers the service admits (consumers + recorder + tools).
    pub max_subscribers: usize,
    /// Samples a late subscriber receives on connection.
    pub history: usize,
    /// Queue depth in control periods: in lockstep a producer runs at most
    /// this many control periods ahead of the slowest subscriber (the
    /// recorder is held within two periods by the plant), so the queue never
    /// overflows. Fixed-size topics use [`Topic::fixed_depth`].
    pub depth_periods: usize,
    /// Queue depth independent of the control period (0 = use `depth_periods`).
    pub fixed_depth: usize,
}

impl Topic {
    const fn stream(name: &'static str, max_subscribers: usize) -> Self {
        Self {
            name,
            max_publishers: 2,
            max_subscribers,
            history: 0,
            depth_periods: 3,
            fixed_depth: 0,
        }
    }

    const fn signal(name: &'static str, depth: usize, history: usize) -> Self {
        Self {
            name,
            max_publishers: 12,
            max_subscribers: 12,
            history,
            depth_periods: 0,
            fixed_depth: depth,
        }
    }

    /// Subscriber queue depth for a control period of `ctl_steps` base steps.
    pub fn depth(&self, ctl_steps: usize) -> usize {
        if self.fixed_depth > 0 {
            self.fixed_depth
        } else {
            self.depth_periods * ctl_steps.max(1) + 4
        }
    }

    /// `max_notifiers` of the paired event service (publishers, plus the
    /// launcher's and a spare).
    pub fn event_max_notifiers(&self) -> usize {
        self.max_publishers.max(4) + 2
    }

    /// `max_listeners` of the paired event service.
    pub fn event_max_listeners(&self) -> usize {
        self.max_subscribers + 2
    }

    /// Name of the event service paired with this topic.
    pub fn event_name(&self) -> String {
        format!("{}.ev", self.name)
    }
}

/// Truth, plant → sensors, recorder.
pub const TRUTH: Topic = Topic::stream("atitude/truth", 8);
/// Gyro, gyro → estimator, recorder.
pub const GYRO: Topic = Topic::stream("atitude/gyro", 6);
/// True gyro drift, gyro → recorder.
pub const GYRO_TRUTH: Topic = Topic::stream("atitude/gyro_truth", 4);
/// Horizon sensor, horizon → estimator, recorder.
pub const HORIZON: Topic = Topic::stream("atitude/horizon", 6);
/// Sun sensor, sun → estimator, recorder.
pub const SUN: Topic = Topic::stream("atitude/sun", 6);
/// Estimate, estimator → controller, recorder.
pub const ESTIMATE: Topic = Topic::stream("atitude/estimate", 6);
/// Torque command, controller → plant, recorder.
pub const COMMAND: Topic = Topic::stream("atitude/command", 6);
/// Ready announcements, every component → plant and launcher.
pub const READY: Topic = Topic::signal("atitude/ready", 16, 16);
/// Recorder progress, recorder → plant.
pub const PROGRESS: Topic = Topic::signal("atitude/progress", 4, 1);

/// Every topic.
pub const TOPICS: [Topic; 9] = [
    TRUTH, GYRO, GYRO_TRUTH, HORIZON, SUN, ESTIMATE, COMMAND, READY, PROGRESS,
];

/// A payload bound to its topic.
pub trait Message:
    Layout + Copy + Debug + ZeroCopySend + bincode::Encode + bincode::Decode<()> + 'static
{
    /// The one topic this type travels on.
    const TOPIC: Topic;
    /// The header.
    fn header(&self) -> &Header;
    /// The header, mutably.
    fn header_mut(&mut self) -> &mut Header;
    /// Every field zero (the payload of an empty step marker).
    fn zeroed() -> Self;
}

macro_rules! bind {
    ($($t:ty => $topic:ident),* $(,)?) => {$(
        impl Message for $t {
            const TOPIC: Topic = $topic;
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
            fn zeroed() -> Self {
                <$t>::zeroed()
            }
        }
    )*};
}

bind! {
    Truth => TRUTH,
    Gyro => GYRO,
    GyroTruth => GYRO_TRUTH,
    Horizon => HORIZON,
    Sun => SUN,
    Estimate => ESTIMATE,
    Command => COMMAND,
    Ready => READY,
    Progress => PROGRESS,
}
