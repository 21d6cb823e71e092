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

/// A node `me` with a publisher (and notifier) on `bench/{out}` and a
/// subscriber (and listener) on `bench/{input}`.
fn end(domain: &Domain, me: &str, out: &str, input: &str) -> Result<End, String> {
    let node = domain.node::<ipc::Service>(me).map_err(|e| e.to_string())?;
    let e = |x: &dyn std::fmt::Debug| format!("{x:?}");
    let svc = |name: &str| -> Result<_, String> {
        let n: ServiceName = format!("bench/{name}")
            .as_str()
            .try_into()
            .map_err(|x| e(&x))?;
        node.service_builder(&n)
            .publish_subscribe::<Ping>()
            .subscriber_max_buffer_size(4)
            .open_or_create()
            .map_err(|x| e(&x))
    };
    let ev = |name: &str| -> Result<_, String> {
        let n: ServiceName = format!("bench/{name}.ev")
            .as_str()
            .try_into()
            .map_err(|x| e(&x))?;
        node.service_builder(&n)
            .event()
            .open_or_create()
            .map_err(|x| e(&x))
    };
    Ok(End {
        publisher: svc(out)?.publisher_builder().create().map_err(|x| e(&x))?,
        subscriber: svc(input)?
            .subscriber_builder()
            .create()
            .map_err(|x| e(&x))?,
        notifier: ev(out)?.notifier_builder().create().map_err(|x| e(&x))?,
        listener: ev(input)?.listener_builder().create().map_err(|x| e(&x))?,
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
    let end = end(domain, "pong", "pong", "ping")?;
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
            end: end(domain, "ping", "ping", "pong")?,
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

/// A ring of `n` processes, member i forwarding `bench/ring{i-1}` to
/// `bench/ring{i}` with blocking WaitSet wake-ups: the raw cost of a chain of
/// `n` hops, for comparison with the loop's end-to-end latency.
pub struct RingMember {
    end: End,
}

impl RingMember {
    /// Member `i` of a ring of `n`.
    pub fn new(domain: &Domain, i: usize, n: usize) -> Result<Self, String> {
        let prev = (i + n - 1) % n;
        Ok(Self {
            end: end(
                domain,
                &format!("ring{i}"),
                &format!("ring{i}"),
                &format!("ring{prev}"),
            )?,
        })
    }

    fn send(&self, p: Ping) -> Result<(), String> {
        self.end
            .publisher
            .send_copy(p)
            .map_err(|e| format!("{e:?}"))?;
        self.end.notifier.notify().map_err(|e| format!("{e:?}"))?;
        Ok(())
    }

    /// Block (WaitSet) for the next message, at most `timeout`.
    fn recv(&self, ws: &WaitSet<ipc::Service>, timeout: Duration) -> Result<Option<Ping>, String> {
        let until = Instant::now() + timeout;
        loop {
            if let Some(s) = self
                .end
                .subscriber
                .receive()
                .map_err(|e| format!("{e:?}"))?
            {
                return Ok(Some(*s.payload()));
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            if let WaitSetRunResult::TerminationRequest = ws
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, left)
                .map_err(|e| format!("{e:?}"))?
            {
                return Ok(None);
            }
            let _ = self.end.listener.try_wait(|_| {});
        }
    }

    /// A forwarding member: pass messages on until one with `seq == u64::MAX − 1`
    /// (the end marker) went through, or nothing arrives for 10 s.
    pub fn forward(&self) -> Result<(), String> {
        let ws = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| format!("{e:?}"))?;
        let _g = ws
            .attach_notification(&self.end.listener)
            .map_err(|e| format!("{e:?}"))?;
        while let Some(p) = self.recv(&ws, Duration::from_secs(10))? {
            self.send(p)?;
            if p.seq == u64::MAX - 1 {
                break;
            }
        }
        Ok(())
    }

    /// The driving member (0): once the ring is closed (a warm-up message
    /// came back), send one message every `period` on CLOCK_MONOTONIC and
    /// time its way round, `n` times. Returns the latencies, ns.
    /// Each send is waited for as the plant waits for its tick
    /// ([`crate::wait_until`], spinning the last `spin`).
    pub fn drive(&self, n: usize, period: Duration, spin: Duration) -> Result<Vec<u64>, String> {
        let ws = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| format!("{e:?}"))?;
        let _g = ws
            .attach_notification(&self.end.listener)
            .map_err(|e| format!("{e:?}"))?;
        let t0 = Instant::now();
        loop {
            self.send(Ping {
                seq: u64::MAX - 2,
                body: [0; 31],
            })?;
            if self.recv(&ws, Duration::from_millis(200))?.is_some() {
                break;
            }
            if t0.elapsed() > Duration::from_secs(20) {
                return Err("the ring did not close".into());
            }
        }
        // drain stragglers of the warm-up
        while self.recv(&ws, Duration::from_millis(20))?.is_some() {}
        let p = period.as_nanos() as u64;
        let start = crate::monotonic_ns() + p;
        let mut lat = Vec::with_capacity(n);
        for i in 0..n {
            crate::wait_until(start + i as u64 * p, spin.as_nanos() as u64);
            let sent = crate::monotonic_ns();
            self.send(Ping {
                seq: i as u64,
                body: [0; 31],
            })?;
            match self.recv(&ws, Duration::from_secs(2))? {
                Some(_) => lat.push(crate::monotonic_ns() - sent),
                None => return Err(format!("message {i} did not come round")),
            }
        }
        self.send(Ping {
            seq: u64::MAX - 1,
            body: [0; 31],
        })?;
        Ok(lat)
    }
}

/// Wake-ups of a plain CLOCK_MONOTONIC absolute sleep at `period`, `n`
/// times, doing nothing.
pub struct TimerRun {
    /// |actual − nominal period| per tick, ns (`n` samples).
    pub jitter_ns: Vec<u64>,
    /// Ticks more than one period behind the schedule s0 + k·P, s0 being the
    /// earliest schedule consistent with all the ticks, and the stalls they
    /// form: the plant's deadline-miss rule applied to a timer that does no
    /// work.
    pub late: crate::Lateness,
    /// Ticks checked for `late` (`n` + 1).
    pub ticks: usize,
}

/// Run the raw timer (see [`TimerRun`]), waiting as the plant waits
/// ([`crate::wait_until`], spinning the last `spin`).
pub fn timer_jitter(period: Duration, n: usize, spin: Duration) -> TimerRun {
    let p = period.as_nanos() as u64;
    let start = crate::monotonic_ns() + p;
    let mut wake = Vec::with_capacity(n + 1);
    for i in 0..=n {
        crate::wait_until(start + i as u64 * p, spin.as_nanos() as u64);
        wake.push(crate::monotonic_ns());
    }
    let jitter_ns = wake
        .windows(2)
        .map(|w| (w[1] as i64 - w[0] as i64 - p as i64).unsigned_abs())
        .collect();
    let late = crate::late_ticks(wake.iter().enumerate().map(|(k, &t)| (k as u64, t)), p);
    TimerRun {
        jitter_ns,
        late,
        ticks: wake.len(),
    }
}
