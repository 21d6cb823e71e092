//! A raw iceoryx2 ping-pong between two processes, for benchmarks: the
//! physical cost of one hop on this machine with the same wait primitive the
//! loop uses (WaitSet on an event listener), without any of the loop's logic.
//! [`Member`] builds raw forwarding graphs of several processes: a ring, or
//! the loop's own fan-out and join.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use crate::domain::{Domain, DomainError};
use crate::port::Cause;

/// Why a baseline could not run.
#[derive(Debug, thiserror::Error)]
pub enum PingError {
    #[error("iceoryx2: {what}")]
    Ipc {
        what: &'static str,
        #[source]
        source: Cause,
    },
    #[error(transparent)]
    Domain(#[from] DomainError),
    #[error("{0}")]
    Protocol(String),
}

/// Wrap an iceoryx2 error with what failed.
fn ipc<E: std::error::Error + Send + Sync + 'static>(
    what: &'static str,
) -> impl FnOnce(E) -> PingError {
    move |e| PingError::Ipc {
        what,
        source: Box::new(e),
    }
}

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

type Input = (
    iceoryx2::port::subscriber::Subscriber<ipc::Service, Ping, ()>,
    iceoryx2::port::listener::Listener<ipc::Service>,
);

type Output = (
    iceoryx2::port::publisher::Publisher<ipc::Service, Ping, ()>,
    iceoryx2::port::notifier::Notifier<ipc::Service>,
);

/// `node`'s publisher and notifier on `bench/{out}`, and a subscriber and
/// listener on each `bench/{input}` (the services opened or created).
fn ports(
    node: &Node<ipc::Service>,
    out: &str,
    inputs: &[String],
) -> Result<(Output, Vec<Input>), PingError> {
    let name = |t: &str| -> Result<ServiceName, PingError> {
        format!("bench/{t}")
            .as_str()
            .try_into()
            .map_err(ipc("service name"))
    };
    let svc = |t: &str| -> Result<_, PingError> {
        node.service_builder(&name(t)?)
            .publish_subscribe::<Ping>()
            .subscriber_max_buffer_size(4)
            .open_or_create()
            .map_err(ipc("opening a service"))
    };
    let ev = |t: &str| -> Result<_, PingError> {
        node.service_builder(&name(&format!("{t}.ev"))?)
            .event()
            .open_or_create()
            .map_err(ipc("opening an event service"))
    };
    let mut ins = Vec::with_capacity(inputs.len());
    for t in inputs {
        ins.push((
            svc(t)?
                .subscriber_builder()
                .create()
                .map_err(ipc("a subscriber"))?,
            ev(t)?
                .listener_builder()
                .create()
                .map_err(ipc("a listener"))?,
        ));
    }
    let output = (
        svc(out)?
            .publisher_builder()
            .create()
            .map_err(ipc("a publisher"))?,
        ev(out)?
            .notifier_builder()
            .create()
            .map_err(ipc("a notifier"))?,
    );
    Ok((output, ins))
}

/// A node `me` with a publisher (and notifier) on `bench/{out}` and a
/// subscriber (and listener) on `bench/{input}`.
fn end(domain: &Domain, me: &str, out: &str, input: &str) -> Result<End, PingError> {
    let node = domain.node::<ipc::Service>(me)?;
    let ((publisher, notifier), mut ins) = ports(&node, out, &[input.to_string()])?;
    let (subscriber, listener) = ins
        .pop()
        .ok_or_else(|| PingError::Protocol("no input port".into()))?;
    Ok(End {
        publisher,
        subscriber,
        notifier,
        listener,
        _node: node,
    })
}

/// Wait for the next ping: poll for `spin` first, then block on a WaitSet.
fn recv(end: &End, ws: &WaitSet<ipc::Service>, spin: Duration) -> Result<Option<Ping>, PingError> {
    let until = Instant::now() + spin;
    loop {
        if let Some(s) = end.subscriber.receive().map_err(ipc("receive"))? {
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
            .map_err(ipc("wait"))?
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
pub fn pong(domain: &Domain, n: usize, spin: Duration) -> Result<(), PingError> {
    let end = end(domain, "pong", "pong", "ping")?;
    let ws = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(ipc("WaitSet"))?;
    let _g = ws
        .attach_notification(&end.listener)
        .map_err(ipc("attach"))?;
    end.publisher
        .send_copy(Ping {
            seq: u64::MAX,
            body: [0; 31],
        })
        .map_err(ipc("send"))?;
    end.notifier.notify().map_err(ipc("notify"))?;
    for _ in 0..n {
        let Some(p) = recv(&end, &ws, spin)? else {
            return Ok(());
        };
        end.publisher.send_copy(p).map_err(ipc("send"))?;
        end.notifier.notify().map_err(ipc("notify"))?;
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
    pub fn new(domain: &Domain) -> Result<Self, PingError> {
        Ok(Self {
            end: end(domain, "ping", "ping", "pong")?,
        })
    }

    /// Wait for the pong side's hello, then time `n` round trips after
    /// `warmup`; returns the round-trip times, ns.
    pub fn run(&self, n: usize, warmup: usize, spin: Duration) -> Result<Vec<u64>, PingError> {
        let end = &self.end;
        let ws = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(ipc("WaitSet"))?;
        let _g = ws
            .attach_notification(&end.listener)
            .map_err(ipc("attach"))?;
        match recv(end, &ws, Duration::ZERO)? {
            Some(p) if p.seq == u64::MAX => {}
            other => {
                return Err(PingError::Protocol(format!(
                    "expected the pong side's hello, got {other:?}"
                )));
            }
        }
        let mut rtt = Vec::with_capacity(n);
        for i in 0..(n + warmup) {
            let t = Instant::now();
            end.publisher
                .send_copy(Ping {
                    seq: i as u64,
                    body: [0; 31],
                })
                .map_err(ipc("send"))?;
            end.notifier.notify().map_err(ipc("notify"))?;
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

/// The shape of a raw forwarding graph ([`Member`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// A ring of `n` processes, member i forwarding member i − 1's message:
    /// `n` hops one after the other.
    Ring(usize),
    /// The loop's own shape: the driver (as the plant) publishes to three
    /// members (as the sensors); a fourth (as the estimator) forwards once it
    /// has the message from all three; a fifth (as the controller) passes it
    /// back to the driver. Eight hops, four of them on the way round, as in
    /// the loop's hop table.
    Loop,
}

impl Shape {
    /// The number of processes, the driver included.
    pub fn members(self) -> usize {
        match self {
            Shape::Ring(n) => n,
            Shape::Loop => 6,
        }
    }

    /// Publish-subscribe hops in the graph.
    pub fn hops(self) -> usize {
        match self {
            Shape::Ring(n) => n,
            Shape::Loop => 8,
        }
    }

    /// Member `i`'s name, output topic and input topics.
    fn wiring(self, i: usize) -> (String, String, Vec<String>) {
        match self {
            Shape::Ring(n) => (
                format!("ring{i}"),
                format!("ring{i}"),
                vec![format!("ring{}", (i + n - 1) % n)],
            ),
            Shape::Loop => {
                // the driver, three sensors, the join, the answer (named
                // after what they stand for, not after the loop's topics)
                let (me, input): (String, Vec<String>) = match i {
                    0 => ("driver".into(), vec!["answer".into()]),
                    1..=3 => (format!("sensor{i}"), vec!["driver".into()]),
                    4 => (
                        "join".into(),
                        (1..=3).map(|k| format!("sensor{k}")).collect(),
                    ),
                    _ => ("answer".into(), vec!["join".into()]),
                };
                let input = input.into_iter().map(|t| format!("graph-{t}")).collect();
                (format!("graph-{me}"), format!("graph-{me}"), input)
            }
        }
    }
}

/// The join of the inputs' queues, as the estimator joins its sensors by
/// step: once every queue has a message, drop those older than the newest
/// front (their partners were lost, or never sent); when all fronts then
/// have the same sequence number, take them and return one.
fn join(pending: &mut [VecDeque<Ping>]) -> Option<Ping> {
    loop {
        let newest = pending
            .iter()
            .map(|q| q.front().map(|p| p.seq))
            .collect::<Option<Vec<_>>>()?
            .into_iter()
            .max()?;
        let mut all = true;
        for q in pending.iter_mut() {
            if q.front().is_some_and(|p| p.seq < newest) {
                q.pop_front();
                all = false;
            }
        }
        if all {
            return pending.iter_mut().filter_map(|q| q.pop_front()).last();
        }
    }
}

fn ping(seq: u64) -> Ping {
    Ping { seq, body: [0; 31] }
}

/// One process of a raw forwarding graph of [`Shape`]: it blocks on a WaitSet
/// for its inputs and, once it has a message from every input, publishes one
/// (256 bytes, through iceoryx2 publish-subscribe plus an event, as the loop's
/// roles do). Member 0 drives it ([`Member::drive`]); the others
/// [`Member::forward`]. The raw cost of the loop's transport on this machine,
/// without any of the loop's logic.
pub struct Member {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, Ping, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    inputs: Vec<Input>,
    /// The driver's next sequence number: warm-ups and measured messages
    /// alike, increasing, so that a straggler is always older than what
    /// follows it (and a join drops it).
    next_seq: std::cell::Cell<u64>,
    _node: Node<ipc::Service>,
}

/// The end marker's sequence number, above every other.
const END: u64 = u64::MAX - 1;

impl Member {
    /// Member `i` of a graph of `shape` (0 is the driver).
    pub fn new(domain: &Domain, shape: Shape, i: usize) -> Result<Self, PingError> {
        let (me, out, inputs) = shape.wiring(i);
        let node = domain.node::<ipc::Service>(&me)?;
        let ((publisher, notifier), inputs) = ports(&node, &out, &inputs)?;
        Ok(Self {
            publisher,
            notifier,
            inputs,
            next_seq: std::cell::Cell::new(0),
            _node: node,
        })
    }

    fn send(&self, p: Ping) -> Result<(), PingError> {
        self.publisher.send_copy(p).map_err(ipc("send"))?;
        self.notifier.notify().map_err(ipc("notify"))?;
        Ok(())
    }

    /// A WaitSet attached to every input's listener, for `body`.
    fn with_waitset<R>(
        &self,
        body: impl FnOnce(&WaitSet<ipc::Service>) -> Result<R, PingError>,
    ) -> Result<R, PingError> {
        let ws = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(ipc("WaitSet"))?;
        let mut guards = Vec::with_capacity(self.inputs.len());
        for (_, l) in &self.inputs {
            guards.push(ws.attach_notification(l).map_err(ipc("attach"))?);
        }
        body(&ws)
    }

    /// Block (WaitSet) until every input has a message of the same sequence
    /// number ([`join`]), at most `timeout`.
    fn recv(
        &self,
        pending: &mut [VecDeque<Ping>],
        ws: &WaitSet<ipc::Service>,
        timeout: Duration,
    ) -> Result<Option<Ping>, PingError> {
        let until = Instant::now() + timeout;
        loop {
            for ((sub, _), q) in self.inputs.iter().zip(pending.iter_mut()) {
                while let Some(s) = sub.receive().map_err(ipc("receive"))? {
                    q.push_back(*s.payload());
                }
            }
            if let Some(p) = join(pending) {
                return Ok(Some(p));
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            if let WaitSetRunResult::TerminationRequest = ws
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, left)
                .map_err(ipc("wait"))?
            {
                return Ok(None);
            }
            for (_, l) in &self.inputs {
                let _ = l.try_wait(|_| {});
            }
        }
    }

    /// A forwarding member: pass messages on until one with `seq == u64::MAX − 1`
    /// (the end marker) went through. 10 s in which no message completes a
    /// join ([`join`]) is an error: the driver is gone, or an input is.
    pub fn forward(&self) -> Result<(), PingError> {
        let mut pending = vec![VecDeque::new(); self.inputs.len()];
        self.with_waitset(|ws| {
            loop {
                let Some(p) = self.recv(&mut pending, ws, Duration::from_secs(10))? else {
                    return Err(PingError::Protocol(
                        "no message completed a join for 10 s (is the driver or an input gone?)"
                            .into(),
                    ));
                };
                self.send(p)?;
                if p.seq == END {
                    return Ok(());
                }
            }
        })
    }

    /// The driver: send the next sequence number and wait, at most `timeout`,
    /// for it to come round; whatever else comes back (a straggler of an
    /// earlier message) is dropped. `Ok(false)` if it did not come round.
    fn round_trip(
        &self,
        pending: &mut [VecDeque<Ping>],
        ws: &WaitSet<ipc::Service>,
        timeout: Duration,
    ) -> Result<bool, PingError> {
        let seq = self.next_seq.get();
        self.next_seq.set(seq + 1);
        self.send(ping(seq))?;
        let until = Instant::now() + timeout;
        loop {
            let left = until.saturating_duration_since(Instant::now());
            match self.recv(pending, ws, left)? {
                Some(p) if p.seq == seq => return Ok(true),
                // a straggler: each one is used up, so this ends
                Some(_) => {}
                None => return Ok(false),
            }
        }
    }

    /// The driver: send a warm-up message every 200 ms until one comes back
    /// within its 200 ms (every member is up and connected), at most
    /// `within`. A warm-up that takes longer counts as a straggler.
    pub fn close(&self, within: Duration) -> Result<(), PingError> {
        let mut pending = vec![VecDeque::new(); self.inputs.len()];
        self.with_waitset(|ws| {
            let t0 = Instant::now();
            loop {
                let wait = Duration::from_millis(200).min(within.saturating_sub(t0.elapsed()));
                if self.round_trip(&mut pending, ws, wait)? {
                    return Ok(());
                }
                if t0.elapsed() >= within {
                    return Err(PingError::Protocol(format!(
                        "the graph did not close within {within:?}"
                    )));
                }
            }
        })
    }

    /// The driver: once the graph is closed ([`Member::close`], 20 s at
    /// most), send one message every `period` on CLOCK_MONOTONIC and time
    /// its way round, `n` times; then send the end marker. Returns the
    /// latencies, ns. Each send is waited for as the plant waits for its
    /// tick ([`crate::wait_until`], spinning the last `spin`).
    pub fn drive(&self, n: usize, period: Duration, spin: Duration) -> Result<Vec<u64>, PingError> {
        self.close(Duration::from_secs(20))?;
        let mut pending = vec![VecDeque::new(); self.inputs.len()];
        self.with_waitset(|ws| {
            let p = period.as_nanos() as u64;
            let start = crate::monotonic_ns() + p;
            let mut lat = Vec::with_capacity(n);
            for i in 0..n {
                crate::wait_until(start + i as u64 * p, spin.as_nanos() as u64);
                let sent = crate::monotonic_ns();
                if !self.round_trip(&mut pending, ws, Duration::from_secs(2))? {
                    return Err(PingError::Protocol(format!(
                        "message {i} did not come round within 2 s"
                    )));
                }
                lat.push(crate::monotonic_ns() - sent);
            }
            self.send(ping(END))?;
            Ok(lat)
        })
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Member `i` of `shape` forwarding in a thread, once its ports are up.
    fn member(
        domain: &Domain,
        shape: Shape,
        i: usize,
    ) -> std::thread::JoinHandle<Result<(), PingError>> {
        let (up_tx, up) = std::sync::mpsc::channel();
        let d = domain.clone();
        // iceoryx2's ipc ports stay in the thread that made them
        let h = std::thread::spawn(move || {
            let m = Member::new(&d, shape, i)?;
            up_tx
                .send(())
                .map_err(|e| PingError::Protocol(e.to_string()))?;
            m.forward()
        });
        up.recv_timeout(Duration::from_secs(10))
            .expect("member ports up");
        h
    }

    /// Members 1.. of `shape` but `skip` ([`member`]).
    fn members(
        domain: &Domain,
        shape: Shape,
        skip: Option<usize>,
    ) -> Vec<std::thread::JoinHandle<Result<(), PingError>>> {
        (1..shape.members())
            .filter(|&i| Some(i) != skip)
            .map(|i| member(domain, shape, i))
            .collect()
    }

    #[test]
    fn the_loop_shaped_graph_has_the_loops_eight_hops_and_carries_every_message_round() {
        assert_eq!((Shape::Loop.members(), Shape::Loop.hops()), (6, 8));
        assert_eq!((Shape::Ring(4).members(), Shape::Ring(4).hops()), (4, 4));
        let domain = Domain::unique();
        let driver = Member::new(&domain, Shape::Loop, 0).expect("driver");
        let kids = members(&domain, Shape::Loop, None);
        let lat = driver
            .drive(50, Duration::from_millis(1), Duration::ZERO)
            .expect("drive");
        // drive checks that each message came round, by sequence number
        assert_eq!(lat.len(), 50);
        for k in kids {
            k.join().expect("member thread").expect("member");
        }
        drop(driver);
        domain.remove_all();
    }

    fn q(seqs: &[u64]) -> VecDeque<Ping> {
        seqs.iter().map(|&s| ping(s)).collect()
    }

    #[test]
    fn a_join_takes_matching_messages_and_drops_those_whose_partners_never_came() {
        // nothing until every input has something
        assert!(join(&mut [q(&[3]), q(&[3]), q(&[])]).is_none());
        // 3 reached two inputs and 4 one only (the third was not up yet): dropped
        // once 5 is everywhere; 6 waits
        let mut p = [q(&[3, 4, 5, 6]), q(&[3, 5]), q(&[5, 6])];
        assert_eq!(join(&mut p).map(|m| m.seq), Some(5));
        assert_eq!(p.iter().map(VecDeque::len).collect::<Vec<_>>(), [1, 0, 1]);
        assert!(join(&mut p).is_none());
        // and the front that was not dropped stays for its partner
        assert_eq!(p[0].front().map(|m| m.seq), Some(6));
    }

    #[test]
    fn the_join_waits_for_all_three_sensors() {
        let domain = Domain::unique();
        let driver = Member::new(&domain, Shape::Loop, 0).expect("driver");
        // sensor 2 is missing: the estimator never has all three inputs
        let kids = members(&domain, Shape::Loop, Some(2));
        let e = driver
            .close(Duration::from_millis(600))
            .expect_err("nothing may come round without sensor 2");
        assert!(e.to_string().contains("did not close"), "{e}");
        // once sensor 2 is up the graph closes (the warm-ups the other two
        // sensors forwarded alone are older than the next one: the join
        // drops them) and carries messages round
        let s = member(&domain, Shape::Loop, 2);
        let lat = driver
            .drive(10, Duration::from_millis(1), Duration::ZERO)
            .expect("drive with all three sensors");
        assert_eq!(lat.len(), 10);
        s.join().expect("sensor thread").expect("sensor");
        for k in kids {
            k.join().expect("member thread").expect("member");
        }
        drop(driver);
        domain.remove_all();
    }
}

/// What one message costs in one process, without any wait, ns each (the
/// means over the calls): a publish (loan, write, send), a receive of it
/// (and the release of the sample), a notify, and a listener's `try_wait`
/// that takes that one event.
#[derive(Debug, Clone, Copy)]
pub struct LocalCosts {
    pub publish_ns: f64,
    pub receive_ns: f64,
    pub notify_ns: f64,
    pub take_event_ns: f64,
}

/// [`LocalCosts`] over `n` messages and `n` events.
pub fn local_costs(domain: &Domain, n: usize) -> Result<LocalCosts, PingError> {
    let node = domain.node::<ipc::Service>("local")?;
    let ((publisher, notifier), mut ins) = ports(&node, "local", &["local".to_string()])?;
    let (subscriber, listener) = ins
        .pop()
        .ok_or_else(|| PingError::Protocol("no input port".into()))?;
    let mut body = [0u64; 31];
    let (mut publish, mut receive) = (Duration::ZERO, Duration::ZERO);
    for seq in 0..n as u64 {
        body[0] = seq;
        let t0 = Instant::now();
        publisher
            .loan_uninit()
            .map_err(ipc("loan"))?
            .write_payload(Ping { seq, body })
            .send()
            .map_err(ipc("send"))?;
        let t1 = Instant::now();
        let got = subscriber.receive().map_err(ipc("receive"))?;
        let seen = got.as_ref().map(|s| s.payload().seq);
        drop(got);
        let t2 = Instant::now();
        if seen != Some(seq) {
            return Err(PingError::Protocol(format!(
                "sent {seq}, received {seen:?}"
            )));
        }
        publish += t1 - t0;
        receive += t2 - t1;
    }
    let (mut notify, mut take) = (Duration::ZERO, Duration::ZERO);
    for _ in 0..n {
        let t0 = Instant::now();
        notifier.notify().map_err(ipc("notify"))?;
        let t1 = Instant::now();
        listener.try_wait(|_| {}).map_err(ipc("try_wait"))?;
        take += t1.elapsed();
        notify += t1 - t0;
    }
    let per = |d: Duration| d.as_nanos() as f64 / n.max(1) as f64;
    Ok(LocalCosts {
        publish_ns: per(publish),
        receive_ns: per(receive),
        notify_ns: per(notify),
        take_event_ns: per(take),
    })
}
