//! Typed ports bound to the topic table. An [`Output`] stamps the header
//! (sequence, publish time) and notifies its event once per batch; an
//! [`Input`] queues what arrives and checks the sequence and the step order.

use std::collections::VecDeque;

use atitude_msgs::graph::{Rate, service};
use atitude_msgs::{FLAG_EMPTY, FLAG_LAST, Message, TopicId, TopicSpec};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::messaging_pattern::MessagingPattern;
use iceoryx2::service::service_name::ServiceNameError;

use atitude_model::faults::TopicDelay;

use crate::monotonic_ns;

/// The cause of a failed iceoryx2 operation, kept for the error chain.
pub type Cause = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A port operation that failed, naming the topic.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    #[error("topic `{topic}`: cannot open the {what}")]
    Open {
        topic: TopicId,
        what: &'static str,
        #[source]
        source: Cause,
    },
    #[error("topic `{topic}`: cannot create the {what}")]
    Create {
        topic: TopicId,
        what: &'static str,
        #[source]
        source: Cause,
    },
    #[error("topic `{topic}`: {what} failed at step {step}")]
    Send {
        topic: TopicId,
        what: &'static str,
        step: u64,
        #[source]
        source: Cause,
    },
    #[error(
        "topic `{topic}`: layout version mismatch: this component is built for `{expected}` ({expected_size} bytes), the running loop carries `{found}` ({found_size} bytes); rebuild it against the same atitude-msgs (docs/icd.md)"
    )]
    Version {
        topic: TopicId,
        expected: &'static str,
        expected_size: usize,
        found: String,
        found_size: usize,
    },
    #[error("topic `{topic}`: receive failed")]
    Receive {
        topic: TopicId,
        #[source]
        source: Cause,
    },
    #[error(
        "topic `{topic}`: message out of order: expected step {expected}, got step {got} (seq {seq})"
    )]
    Order {
        topic: TopicId,
        expected: u64,
        got: u64,
        seq: u64,
    },
    #[error("topic `{topic}`: {}", gap_text(*expected, *got))]
    Gap {
        topic: TopicId,
        expected: u64,
        got: u64,
    },
}

fn gap_text(expected: u64, got: u64) -> String {
    if got > expected {
        format!(
            "sequence gap: expected seq {expected}, got {got} ({} message(s) lost)",
            got - expected
        )
    } else {
        format!(
            "sequence went back: expected seq {expected}, got {got} (its publisher started again)"
        )
    }
}

/// The service name of `name`.
fn service_name(topic: TopicId, name: &str) -> Result<ServiceName, PortError> {
    name.try_into()
        .map_err(|e: ServiceNameError| PortError::Open {
            topic,
            what: "service name",
            source: Box::new(e),
        })
}

fn service<S: Service, T: Message>(
    node: &Node<S>,
    ctl_steps: usize,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>, PortError> {
    let t = T::spec();
    let name = service_name(t.id, t.name)?;
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .max_publishers(t.max_publishers)
        .max_subscribers(t.max_subscribers)
        .history_size(t.history)
        .subscriber_max_buffer_size(t.queue_depth(ctl_steps))
        .subscriber_max_borrowed_samples(service::SUBSCRIBER_MAX_BORROWED_SAMPLES)
        .enable_safe_overflow(service::SAFE_OVERFLOW)
        .max_nodes(service::MAX_NODES)
        .open_or_create()
        .map_err(|e| match e {
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleTypes,
            ) => match found_type(node, &name) {
                Some((found, size)) => PortError::Version {
                    topic: t.id,
                    expected: T::TYPE_NAME,
                    expected_size: T::size(),
                    found,
                    found_size: size,
                },
                None => PortError::Open {
                    topic: t.id,
                    what: "service",
                    source: Box::new(e),
                },
            },
            e => PortError::Open {
                topic: t.id,
                what: "service",
                source: Box::new(e),
            },
        })
}

/// The payload type name and size of the running publish-subscribe
/// service `name`, if there is one.
fn found_type<S: Service>(node: &Node<S>, name: &ServiceName) -> Option<(String, usize)> {
    let d = S::details(name, node.config(), MessagingPattern::PublishSubscribe).ok()??;
    let p = &d
        .static_details
        .publish_subscribe()
        .message_type_details()
        .payload;
    Some((p.type_name().to_string(), p.size()))
}

fn event<S: Service, T: Message>(
    node: &Node<S>,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, PortError> {
    let t = T::spec();
    let name = service_name(t.id, &t.event_name())?;
    node.service_builder(&name)
        .event()
        .max_notifiers(t.event_max_notifiers())
        .max_listeners(t.event_max_listeners())
        .max_nodes(service::MAX_NODES)
        .open_or_create()
        .map_err(|e| PortError::Open {
            topic: t.id,
            what: "event service",
            source: Box::new(e),
        })
}

/// A typed output.
pub struct Output<S: Service, T: Message> {
    publisher: Publisher<S, T, ()>,
    notifier: Notifier<S>,
    seq: u64,
    dirty: bool,
    /// Injected delays (a fault scenario), and the messages they hold back
    /// with the monotonic time each is due.
    delays: Vec<TopicDelay>,
    pending: VecDeque<(u64, T)>,
    /// A process that rejoins a lockstep run: the steps up to this one were
    /// published by the process it replaces, and are not sent again.
    resumed_through: Option<u64>,
}

impl<S: Service, T: Message> Output<S, T> {
    /// Open the topic of `T` and create a publisher and its notifier.
    pub fn open(node: &Node<S>, ctl_steps: usize) -> Result<Self, PortError> {
        let topic = T::TOPIC;
        let svc = service::<S, T>(node, ctl_steps)?;
        let publisher = svc
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| PortError::Create {
                topic,
                what: "publisher",
                source: Box::new(e),
            })?;
        let notifier = event::<S, T>(node)?
            .notifier_builder()
            .create()
            .map_err(|e| PortError::Create {
                topic,
                what: "notifier",
                source: Box::new(e),
            })?;
        Ok(Self {
            publisher,
            notifier,
            seq: 0,
            dirty: false,
            delays: Vec::new(),
            pending: VecDeque::new(),
            resumed_through: None,
        })
    }

    /// Take over from a process that published up to step `through` with
    /// sequence numbers up to `next_seq − 1` (a role restarted in lockstep,
    /// rebuilding its state from the log): the messages it publishes for
    /// steps up to `through` are dropped, the next one is sent with
    /// `next_seq`, so that its readers see one unbroken stream.
    pub fn resume(&mut self, next_seq: u64, through: Option<u64>) {
        self.seq = next_seq;
        self.resumed_through = through;
    }

    /// Hold back the messages whose simulated time falls in a delay's
    /// window by that delay of wall time (fault injection). Order is kept:
    /// a message is never sent before one published earlier.
    pub fn set_delays(&mut self, delays: Vec<TopicDelay>) {
        self.delays = delays;
    }

    /// Messages held back by a delay, not yet sent.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Publish `msg` (now, or when its injected delay has passed: see
    /// [`Output::flush`]), stamping `seq` and the publish time; the caller
    /// has set `step`, `t_sim_ns`, `t_origin_mono_ns` and the flags.
    pub fn publish(&mut self, msg: T) -> Result<(), PortError> {
        if self.resumed_through.is_some_and(|s| msg.header().step <= s) {
            return Ok(());
        }
        if self.delays.is_empty() {
            return self.send(msg);
        }
        let t = msg.header().t_sim_ns;
        let delay = self
            .delays
            .iter()
            .filter(|d| (d.start_ns..d.end_ns).contains(&t))
            .map(|d| d.delay_ns)
            .max()
            .unwrap_or(0);
        if delay == 0 && self.pending.is_empty() {
            return self.send(msg);
        }
        let due = (monotonic_ns() + delay).max(self.pending.back().map_or(0, |p| p.0));
        self.pending.push_back((due, msg));
        Ok(())
    }

    fn send(&mut self, mut msg: T) -> Result<(), PortError> {
        let h = msg.header_mut();
        h.seq = self.seq;
        h.t_pub_mono_ns = monotonic_ns();
        self.put(msg)
    }

    /// Publish a message that another host's publisher stamped, header
    /// untouched (its sequence, its publish time): the bridge's inbound
    /// side, so that readers check the original publisher's sequence and
    /// the latency of a hop includes the way across. [`Output::flush`]
    /// wakes the readers.
    pub fn forward(&mut self, msg: T) -> Result<(), PortError> {
        self.put(msg)
    }

    fn put(&mut self, msg: T) -> Result<(), PortError> {
        let step = msg.header().step;
        let err = |what, source: Cause| PortError::Send {
            topic: T::TOPIC,
            what,
            step,
            source,
        };
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err("loan", Box::new(e)))?;
        sample
            .write_payload(msg)
            .send()
            .map_err(|e| err("send", Box::new(e)))?;
        self.seq += 1;
        self.dirty = true;
        Ok(())
    }

    /// Send the held-back messages that are due (all of them, waiting as
    /// long as needed, once the last message of the run is among them),
    /// then wake the subscribers if anything was sent since the last call.
    pub fn flush(&mut self) -> Result<(), PortError> {
        let last_held = self
            .pending
            .back()
            .is_some_and(|(_, m)| m.header().flags & FLAG_LAST != 0);
        while let Some(&(due, _)) = self.pending.front() {
            if monotonic_ns() < due {
                if !last_held {
                    break;
                }
                crate::sleep_until(due);
                continue;
            }
            let (_, msg) = self.pending.pop_front().expect("front checked");
            self.send(msg)?;
        }
        if self.dirty {
            self.notifier.notify().map_err(|e| PortError::Send {
                topic: T::TOPIC,
                what: "notify",
                step: self.seq,
                source: Box::new(e),
            })?;
            self.dirty = false;
        }
        Ok(())
    }

    /// Messages published so far.
    pub fn count(&self) -> u64 {
        self.seq
    }
}

/// What an input checks on every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// One publisher, one message per base step: sequence and step order.
    Stream,
    /// One publisher, not every step: sequence only.
    Sparse,
    /// Several publishers (announcements): nothing.
    Any,
}

impl Check {
    /// The check a topic's rate calls for: a stream (one message per base
    /// step, in order), sparse (control instants) or none (signals).
    pub fn of(t: &TopicSpec) -> Self {
        match t.rate {
            Rate::Step => Check::Stream,
            Rate::Control => Check::Sparse,
            Rate::Signal => Check::Any,
        }
    }
}

/// A typed input with its queue.
pub struct Input<S: Service, T: Message> {
    subscriber: Subscriber<S, T, ()>,
    queue: VecDeque<T>,
    next_seq: Option<u64>,
    next_step: Option<u64>,
    check: Check,
    tolerate_gaps: bool,
    lost: u64,
    restarts: u64,
    last_seen: bool,
    received: u64,
    /// The step of the newest message taken.
    last_step: Option<u64>,
    /// Messages dropped because they had come already (see [`Input::drain`]).
    duplicates: u64,
}

impl<S: Service, T: Message> Input<S, T> {
    /// Open the topic of `T` and subscribe, checking messages as `check` says.
    pub fn open(node: &Node<S>, ctl_steps: usize, check: Check) -> Result<Self, PortError> {
        let t = T::spec();
        let svc = service::<S, T>(node, ctl_steps)?;
        let subscriber = svc
            .subscriber_builder()
            .buffer_size(t.queue_depth(ctl_steps))
            .create()
            .map_err(|e| PortError::Create {
                topic: t.id,
                what: "subscriber",
                source: Box::new(e),
            })?;
        Ok(Self {
            subscriber,
            queue: VecDeque::new(),
            next_seq: None,
            next_step: None,
            check,
            tolerate_gaps: false,
            lost: 0,
            restarts: 0,
            last_seen: false,
            received: 0,
            last_step: None,
            duplicates: 0,
        })
    }

    /// Queue messages read back from the run's log, checked as if they had
    /// arrived (a role restarted in lockstep rebuilds its state from them).
    /// A live message the log already held (published while this process
    /// was starting) is then dropped as a duplicate, so that the stream
    /// goes on unbroken.
    pub fn preload(&mut self, msgs: impl IntoIterator<Item = T>) -> Result<usize, PortError> {
        let mut n = 0;
        for m in msgs {
            self.accept(m)?;
            n += 1;
        }
        Ok(n)
    }

    /// A listener on this topic's event, for the cycle's wait.
    pub fn listener(node: &Node<S>) -> Result<Listener<S>, PortError> {
        event::<S, T>(node)?
            .listener_builder()
            .create()
            .map_err(|e| PortError::Create {
                topic: T::TOPIC,
                what: "listener",
                source: Box::new(e),
            })
    }

    /// Move everything that has arrived into the queue, checking the
    /// sequence (no gap) and, for streams, the step order. Returns how many
    /// messages arrived.
    ///
    /// In lockstep a message whose sequence number and step are both not
    /// past what was taken already has come before, and is dropped: a
    /// role restarted in lockstep sends its last messages again (its
    /// readers may have lost those of the dead process that they had not
    /// read yet when its resources were removed), and its readers take
    /// only those they lack ([`Output::resume`]).
    pub fn drain(&mut self) -> Result<usize, PortError> {
        let topic = T::TOPIC;
        let mut n = 0;
        loop {
            let s = self.subscriber.receive().map_err(|e| PortError::Receive {
                topic,
                source: Box::new(e),
            })?;
            let Some(s) = s else { break };
            let msg: T = *s.payload();
            drop(s);
            let h = *msg.header();
            if !self.tolerate_gaps
                && self.check != Check::Any
                && self.next_seq.is_some_and(|exp| h.seq < exp)
                && self.last_step.is_some_and(|last| h.step <= last)
            {
                self.note_duplicate(&h);
                continue;
            }
            self.accept(msg)?;
            n += 1;
        }
        Ok(n)
    }

    /// Check one message and queue it.
    fn accept(&mut self, msg: T) -> Result<(), PortError> {
        let topic = T::TOPIC;
        let h = *msg.header();
        if let Some(exp) = self.next_seq
            && self.check != Check::Any
            && self.tolerate_gaps
            && h.seq > exp
        {
            self.lost += h.seq - exp;
        } else if let Some(exp) = self.next_seq
            && self.check != Check::Any
            && self.tolerate_gaps
            && h.seq < exp
            && self.next_step.is_none_or(|s| h.step >= s)
        {
            // a publisher that starts counting again at a later step: a
            // restarted component rejoining the loop (realtime)
            self.restarts += 1;
            tracing::warn!(
                topic = topic.name(),
                seq = h.seq,
                step = h.step,
                "publisher restarted: sequence starts again"
            );
        } else if let Some(exp) = self.next_seq
            && self.check != Check::Any
            && h.seq != exp
        {
            return Err(PortError::Gap {
                topic,
                expected: exp,
                got: h.seq,
            });
        }
        if self.check == Check::Stream {
            if let Some(exp) = self.next_step
                && h.step != exp
                && !(self.tolerate_gaps && h.step > exp)
            {
                return Err(PortError::Order {
                    topic,
                    expected: exp,
                    got: h.step,
                    seq: h.seq,
                });
            }
            self.next_step = Some(h.step + 1);
        }
        self.next_seq = Some(h.seq + 1);
        self.last_step = Some(h.step);
        if h.flags & FLAG_LAST != 0 {
            self.last_seen = true;
        }
        self.queue.push_back(msg);
        self.received += 1;
        Ok(())
    }

    /// The oldest queued message.
    pub fn front(&self) -> Option<&T> {
        self.queue.front()
    }

    /// Take the oldest queued message.
    pub fn pop(&mut self) -> Option<T> {
        self.queue.pop_front()
    }

    /// Take the oldest message if it is for `step`; `Some(None)` for an
    /// empty step marker.
    pub fn take_step(&mut self, step: u64) -> Option<Option<T>> {
        match self.queue.front() {
            Some(m) if m.header().step == step => {
                let m = self.queue.pop_front()?;
                Some(if m.header().flags & FLAG_EMPTY != 0 {
                    None
                } else {
                    Some(m)
                })
            }
            _ => None,
        }
    }

    /// The step the next message must carry (streams).
    pub fn next_step(&self) -> u64 {
        self.queue
            .front()
            .map_or(self.next_step.unwrap_or(0), |m| m.header().step)
    }

    /// A message with the last-of-run flag has arrived.
    pub fn last_seen(&self) -> bool {
        self.last_seen
    }

    /// Messages received so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Count sequence gaps (messages overwritten in a full queue, which only
    /// a slow consumer in realtime can see, or lost while their publisher
    /// was down) instead of failing on them, and accept a publisher that
    /// starts its sequence again at a later step (a restarted component).
    pub fn tolerate_gaps(&mut self) {
        self.tolerate_gaps = true;
    }

    /// Messages lost to gaps so far (with [`Input::tolerate_gaps`]).
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Times the publisher started over (with [`Input::tolerate_gaps`]).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// Messages dropped because they had come already (a role restarted
    /// in lockstep sending its last messages again).
    pub fn duplicates(&self) -> u64 {
        self.duplicates
    }

    /// Count a message dropped because it had come already; say so on the
    /// first one.
    fn note_duplicate(&mut self, h: &atitude_msgs::Header) {
        if self.duplicates == 0 {
            tracing::info!(
                topic = T::TOPIC.name(),
                seq = h.seq,
                step = h.step,
                "messages sent again by a restarted publisher: those already taken are dropped"
            );
        }
        self.duplicates += 1;
    }

    /// Messages queued, not yet taken.
    pub fn queued(&self) -> usize {
        self.queue.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::Domain;
    use atitude_msgs::{Estimate, Header, Layout};

    /// An estimate as an older build would have had it: the same topic, a
    /// shorter layout and an older version in the type name.
    #[derive(Debug, Clone, Copy, ZeroCopySend, bincode::Encode, bincode::Decode)]
    #[repr(C)]
    #[type_name("atitude::Estimate.v0")]
    struct EstimateV0 {
        header: Header,
        angles_rad: [f64; 3],
    }

    // SAFETY: #[repr(C)], a header and plain f64s.
    unsafe impl Layout for EstimateV0 {
        const TYPE_NAME: &'static str = "atitude::Estimate.v0";
        fn fields() -> Vec<atitude_msgs::Field> {
            Vec::new()
        }
    }

    impl Message for EstimateV0 {
        const TOPIC: TopicId = TopicId::Estimate;
        fn header(&self) -> &Header {
            &self.header
        }
        fn header_mut(&mut self) -> &mut Header {
            &mut self.header
        }
        fn zeroed() -> Self {
            Self {
                header: Header::default(),
                angles_rad: [0.0; 3],
            }
        }
    }

    /// A component built against another layout version is refused when it
    /// opens the topic, with the topic, the expected and the found version.
    #[test]
    fn another_layout_version_is_refused_naming_both() {
        let dom = Domain::unique();
        let node = dom.node::<ipc::Service>("estimator").expect("node");
        let current = Output::<ipc::Service, Estimate>::open(&node, 10).expect("current layout");
        let old = node_err(Input::<ipc::Service, EstimateV0>::open(
            &node,
            10,
            Check::Stream,
        ));
        let msg = old.to_string();
        assert!(matches!(old, PortError::Version { .. }), "{msg}");
        assert!(
            msg.contains("`atitude/estimate`")
                && msg.contains("`atitude::Estimate.v0` (72 bytes)")
                && msg.contains("`atitude::Estimate.v1` (448 bytes)"),
            "{msg}"
        );
        drop(current);
        drop(node);
        dom.remove_all();
    }

    fn node_err<T>(r: Result<T, PortError>) -> PortError {
        match r {
            Ok(_) => panic!("the old layout was accepted"),
            Err(e) => e,
        }
    }
}
