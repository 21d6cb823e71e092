//! The inbound side's dispatch: one local publisher per topic that comes
//! from another host, fed the raw bytes of each message as Zenoh delivered
//! them, with the header untouched (the original publisher's sequence and
//! publish time).

use atitude_msgs::graph::Visit;
use atitude_msgs::{FLAG_LAST, Message, TopicId};
use atitude_runtime::port::Output;
use atitude_runtime::role::Ipc;
use hdrhistogram::Histogram;

use crate::BridgeError;

/// One inbound topic: its local publisher.
pub trait Deliver {
    fn topic(&self) -> TopicId;
    /// Publish one message received from Zenoh; the receive time (ns) goes
    /// into the latency histogram.
    fn deliver(&mut self, bytes: &[u8], now_ns: u64) -> Result<(), BridgeError>;
    fn flush(&mut self) -> Result<(), BridgeError>;
    fn done(&self) -> bool;
    fn latency(&self) -> TopicLatency;
}

struct In<T: Message> {
    out: Output<Ipc, T>,
    last_seen: bool,
    received: u64,
    /// The next sequence number of the original publisher, and the
    /// messages that never came (a bridge or a publisher was down).
    next_seq: Option<u64>,
    lost: u64,
    hist: Histogram<u64>,
}

impl<T: Message> Deliver for In<T> {
    fn topic(&self) -> TopicId {
        T::TOPIC
    }

    fn deliver(&mut self, bytes: &[u8], now_ns: u64) -> Result<(), BridgeError> {
        let Some(m) = T::from_bytes(bytes) else {
            return Err(BridgeError::Size {
                topic: T::TOPIC,
                got: bytes.len(),
                layout: T::TYPE_NAME,
                want: T::size(),
            });
        };
        let h = m.header();
        let _ = self
            .hist
            .record(now_ns.saturating_sub(h.t_pub_mono_ns).max(1));
        if h.flags & FLAG_LAST != 0 {
            self.last_seen = true;
        }
        if let Some(exp) = self.next_seq
            && h.seq > exp
        {
            self.lost += h.seq - exp;
            tracing::warn!(
                topic = T::TOPIC.name(),
                step = h.step,
                lost = h.seq - exp,
                "messages that never crossed: a bridge or their publisher was down"
            );
        }
        self.next_seq = Some(h.seq + 1);
        self.received += 1;
        Ok(self.out.forward(m)?)
    }

    fn flush(&mut self) -> Result<(), BridgeError> {
        Ok(self.out.flush()?)
    }

    fn done(&self) -> bool {
        self.last_seen || !T::spec().ends()
    }

    fn latency(&self) -> TopicLatency {
        let h = &self.hist;
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
        TopicLatency {
            topic: T::TOPIC.name().to_string(),
            count: self.received,
            lost: self.lost,
            min_us: h.min() as f64 / 1e3,
            p50_us: us(0.5),
            p90_us: us(0.9),
            p99_us: us(0.99),
            p999_us: us(0.999),
            max_us: h.max() as f64 / 1e3,
        }
    }
}

/// Opens the inbound side of one topic: its local publisher.
pub struct OpenIn<'a>(pub &'a iceoryx2::prelude::Node<Ipc>, pub usize);

impl Visit for OpenIn<'_> {
    type Out = Result<Box<dyn Deliver>, BridgeError>;
    fn visit<T: Message>(self) -> Self::Out {
        Ok(Box::new(In::<T> {
            out: Output::<Ipc, T>::open(self.0, self.1)?,
            last_seen: false,
            received: 0,
            next_seq: None,
            lost: 0,
            hist: Histogram::new_with_bounds(1, 60_000_000_000, 3)?,
        }))
    }
}

/// Latency of one inbound topic across the bridge, µs: the local receive
/// time minus the remote publish time (CLOCK_MONOTONIC of both: meaningful
/// when the two hosts are one machine).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TopicLatency {
    pub topic: String,
    pub count: u64,
    /// Messages of the original publisher's sequence that never came.
    pub lost: u64,
    pub min_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct BridgeLatency {
    pub host: String,
    pub inbound: Vec<TopicLatency>,
}

pub fn print_latency(host: &str, l: &BridgeLatency) {
    if l.inbound.is_empty() {
        return;
    }
    let mut s = format!(
        "bridge `{host}`: latency across Zenoh, µs (receive here − publish there; one clock only if both hosts are one machine)\n  {:<20} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
        "topic", "count", "min", "p50", "p90", "p99", "max"
    );
    for t in &l.inbound {
        s += &format!(
            "  {:<20} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}{}\n",
            t.topic,
            t.count,
            t.min_us,
            t.p50_us,
            t.p90_us,
            t.p99_us,
            t.max_us,
            if t.lost > 0 {
                format!("   {} lost", t.lost)
            } else {
                String::new()
            }
        );
    }
    eprint!("{s}");
}

#[cfg(test)]
mod tests {
    use super::*;
    use atitude_runtime::domain::Domain;
    use atitude_runtime::port::{Check, Input};

    /// Gives every topic's message type a recognisable header and payload.
    struct Probe<'a>(&'a iceoryx2::prelude::Node<Ipc>);

    impl Visit for Probe<'_> {
        type Out = Result<(), String>;
        fn visit<T: Message>(self) -> Self::Out {
            let mut reader =
                Input::<Ipc, T>::open(self.0, 4, Check::Any).map_err(|e| e.to_string())?;
            let mut d = T::TOPIC
                .visit(OpenIn(self.0, 4))
                .map_err(|e| e.to_string())?;
            assert_eq!(d.topic(), T::TOPIC);
            let mut m = T::zeroed();
            *m.header_mut() = atitude_msgs::Header {
                seq: 41,
                step: 7,
                t_sim_ns: 700_000_000,
                t_pub_mono_ns: 1_000,
                t_origin_mono_ns: 500,
                flags: FLAG_LAST,
                _pad: 0,
            };
            // every byte after the header different from its neighbours
            // (a payload of zeros would not show a field lost or moved)
            let header = std::mem::size_of::<atitude_msgs::Header>();
            let mut bytes = m.as_bytes().to_vec();
            for (i, b) in bytes.iter_mut().enumerate().skip(header) {
                *b = (i * 37 + 11) as u8;
            }
            d.deliver(&bytes, 3_000).map_err(|e| e.to_string())?;
            d.flush().map_err(|e| e.to_string())?;
            reader.drain().map_err(|e| e.to_string())?;
            let got = reader.pop().ok_or("nothing published")?;
            // forwarded with the remote publisher's header, untouched, and
            // the payload byte for byte
            assert_eq!(got.header(), m.header(), "{}", T::TOPIC);
            assert!(
                got.as_bytes() == &bytes[..],
                "{}: payload changed",
                T::TOPIC
            );
            assert!(d.done() || !T::spec().ends());
            assert_eq!(d.latency().count, 1);
            // another size is another layout: refused, naming the topic
            let e = d.deliver(&m.as_bytes()[1..], 0).unwrap_err().to_string();
            assert!(
                e.contains(&format!("topic `{}`", T::TOPIC))
                    && e.contains(&format!("{} bytes came over Zenoh", T::size() - 1)),
                "{e}"
            );
            Ok(())
        }
    }

    /// Every topic's dispatch: bytes of its type in, the same message out
    /// on this host, with the other host's header; a wrong size refused.
    #[test]
    fn every_topic_is_delivered_with_its_header_untouched() {
        let dom = Domain::unique();
        let node = dom.node::<Ipc>("bridge-test").expect("node");
        for t in TopicId::ALL {
            t.visit(Probe(&node)).unwrap_or_else(|e| panic!("{t}: {e}"));
        }
        drop(node);
        dom.remove_all();
    }
}
