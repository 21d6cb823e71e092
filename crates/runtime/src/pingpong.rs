//! A raw iceoryx2 ping-pong between two processes, for benchmarks: the
//! physical cost of one hop on this machine with the same wait primitive the
//! loop uses (WaitSet on an event listener), without any of the loop's logic.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use crate::domain::Domain;

/// The payload: a sequence number and a 248-byte body (a Truth-sized message).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("atitude::bench::Ping.v1")]
pub struct Ping {
    pub seq: u64,
    pub body: [u64; 31],
}

struct End {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, Ping, ()>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, Ping, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    _node: Node<ipc::Service>,
}

fn end(domain: &Domain, me: &str, other: &str) -> Result<End, String> {
    let node = domain.node::<ipc::Service>(me).map_err(|e| e.to_string())?;
    let e = |x: &dyn std::fmt::Debug| format!("{x:?}");
    let svc = |name: &str| -> Result<_, String> {
        let n: ServiceName = name.try_into().map_err(|x| e(&x))?;
        node.service_builder(&n)
            .publish_subscribe::<Ping>()
            .subscriber_max_buffer_size(4)
            .open_or_create()
            .map_err(|x| e(&x))
    };
    let ev = |name: &str| -> Result<_, String> {
        let n: ServiceName = format!("{name}.ev")
            .as_str()
            .try_into()
            .map_err(|x| e(&x))?;
        node.service_builder(&n)
            .event()
            .open_or_create()
            .map_err(|x| e(&x))
    };
    let out_name = format!("bench/{me}");
    let in_name = format!("bench/{other}");
    Ok(End {
        publisher: svc(&out_name)?
            .publisher_builder()
            .create()
            .map_err(|x| e(&x))?,
        subscriber: svc(&in_name)?
            .subscriber_builder()
            .create()
            .map_err(|x| e(&x))?,
        notifier: ev(&out_name)?
            .notifier_builder()
            .create()
            .map_err(|x| e(&x))?,
        listener: ev(&in_name)?
            .listener_builder()
            .create()
            .map_err(|x| e(&x))?,
        _node: node,
    })
}

/// Wait for the next ping: poll for `spin` first, then block on a WaitSet.
fn recv(end: &End, ws: &WaitSet<ipc::Service>, spin: Duration) -> Result<Option<Ping>, String> {
    let until = Instant::now() + spin;
    loop {
        if let Some(s) = end.subscriber.receive().map_err(|e| format!("{e:?}"))? {
            let _ = end.listener.try_wait(|_| {});
            return Ok(Some(*s.payload()));
        }
        if Instant::now() < until {
            std::thread::yield_now();
            continue;
        }
        match ws
            .wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                Duration::from_secs(10),
            )
            .map_err(|e| format!("{e:?}"))?
        {
            WaitSetRunResult::TerminationRequest => return Ok(None),
            _ => {
                let _ = end.listener.try_wait(|_| {});
            }
        }
    }
}

/// The answering side: announces itself with a hello, then echoes `n`
/// pings. Start it after [`Pinger::new`].
pub fn pong(domain: &Domain, n: usize, spin: Duration) -> Result<(), String> {
    let end = end(domain, "pong", "ping")?;
    let ws = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| format!("{e:?}"))?;
    let _g = ws
        .attach_notification(&end.listener)
        .map_err(|e| format!("{e:?}"))?;
    end.publisher
        .send_copy(Ping {
            seq: u64::MAX,
            body: [0; 31],
        })
        .map_err(|e| format!("{e:?}"))?;
    end.notifier.notify().map_err(|e| format!("{e:?}"))?;
    for _ in 0..n {
        let Some(p) = recv(&end, &ws, spin)? else {
            return Ok(());
        };
        end.publisher.send_copy(p).map_err(|e| format!("{e:?}"))?;
        end.notifier.notify().map_err(|e| format!("{e:?}"))?;
    }
    Ok(())
}

/// The measuring side. Create it first, then start [`pong`] in another
/// process, then [`Pinger::run`].
pub struct Pinger {
    end: End,
}

impl Pinger {
    /// Create the measuring side's ports.
    pub fn new(domain: &Domain) -> Result<Self, String> {
        Ok(Self {
            end: end(domain, "ping", "pong")?,
        })
    }

    /// Wait for the pong side's hello, then time `n` round trips after
    /// `warmup`; returns the round-trip times, ns.
    pub fn run(&self, n: usize, warmup: usize, spin: Duration) -> Result<Vec<u64>, String> {
        let end = &self.end;
        let ws = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| format!("{e:?}"))?;
        let _g = ws
            .attach_notification(&end.listener)
            .map_err(|e| format!("{e:?}"))?;
        match recv(end, &ws, Duration::ZERO)? {
            Some(p) if p.seq == u64::MAX => {}
            other => return Err(format!("expected the pong side's hello, got {other:?}")),
        }
        let mut rtt = Vec::with_capacity(n);
        for i in 0..(n + warmup) {
            let t = Instant::now();
            end.publisher
                .send_copy(Ping {
                    seq: i as u64,
                    body: [0; 31],
                })
                .map_err(|e| format!("{e:?}"))?;
            end.notifier.notify().map_err(|e| format!("{e:?}"))?;
            if recv(end, &ws, spin)?.is_none() {
                break;
            }
            if i >= warmup {
                rtt.push(t.elapsed().as_nanos() as u64);
            }
        }
        Ok(rtt)
    }
}
