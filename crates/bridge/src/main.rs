//! atitude-bridge: carries the topics that cross between this host and the
//! others, between this host's iceoryx2 domain and Zenoh, both ways, with
//! the same fixed-layout payloads (raw bytes of the `#[repr(C)]` message).
//!
//! - outbound (this thread): a subscriber per topic published here and read
//!   elsewhere; every message goes out as one Zenoh put on
//!   `<key>/t/<topic>`, reliable and blocking when congested (lockstep
//!   loses nothing, and nothing is reordered);
//! - inbound (a thread of its own, with its own node): one Zenoh subscriber
//!   on `<key>/**`; every message is published here with its header
//!   untouched (the original sequence and publish time), then the readers
//!   are woken;
//! - hosts: each bridge holds a Zenoh liveliness token
//!   `<key>/host/<name>/<layout fingerprint>`. A peer whose layouts differ is
//!   refused; a peer whose token goes away before it said it was done is
//!   gone, and the bridge fails naming it, so the launcher stops the run;
//! - the end: once every stream topic it carries (both ways) has passed its
//!   last-of-run message, a bridge puts `<key>/done/<name>` and waits for
//!   the other hosts' `done`, so no host closes while its data is in flight.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use atitude_bridge::deliver::{BridgeLatency, Deliver, OpenIn, print_latency};
use atitude_bridge::peers::{Peers, Route};
use atitude_bridge::{BridgeError, zerr};
use atitude_msgs::graph::{BRIDGE, LOOP, Rate, Visit};
use atitude_msgs::{FLAG_LAST, Message, TopicId};
use atitude_runtime::cycle::{CycleCfg, Flow, RunError, cycle};
use atitude_runtime::domain::Domain;
use atitude_runtime::monotonic_ns;
use atitude_runtime::port::{Check, Input};
use atitude_runtime::role::{self, CommonArgs, Ctx, Ipc, RoleError};
use clap::Parser;
use iceoryx2::port::listener::Listener;
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

/// The Zenoh bridge of one host of a multi-host scenario (`[hosts.<name>]`,
/// docs/multihost.md). `atitude run --host NAME` starts it; by hand:
/// `atitude-bridge --scenario S --domain D --host NAME`.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The host this bridge serves (a key of the scenario's [hosts]).
    #[arg(long)]
    host: String,
    /// Write the latency of every inbound topic (receive − publish time,
    /// meaningful when both hosts share one clock) here as JSON at the end.
    #[arg(long)]
    stats: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    // Zenoh's own log is kept to warnings
    atitude_runtime::init_tracing_with(BRIDGE.name, "warn,atitude=info,atitude_bridge=info");
    role::main_with(&BRIDGE, || {
        let ctx = role::setup(&BRIDGE, &args.common)?;
        run(ctx, &args.host, args.stats.as_deref()).map_err(|e| match e {
            BridgeError::Role(r) => r,
            e => RoleError::Failed {
                role: BRIDGE.name,
                source: Box::new(e),
            },
        })
    })
}

/// How long a peer whose Zenoh token went away has to deliver its `done`
/// (or, with `bridge.on_failure = "restart"`, to come back: at least
/// `runtime.timeout_s`).
const GONE_GRACE: Duration = Duration::from_secs(1);

/// The Zenoh configuration of `host`: peer mode, its endpoints, no
/// multicast scouting unless the scenario asks for it.
fn zenoh_config(ctx: &Ctx, host: &atitude_scenario::Host) -> Result<zenoh::Config, BridgeError> {
    let mut c = zenoh::Config::default();
    let list = |v: &[String]| {
        let quoted: Vec<String> = v.iter().map(|e| format!("\"{e}\"")).collect();
        format!("[{}]", quoted.join(","))
    };
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v)
            .map_err(zerr(format!("config `{k}` = {v}")))
    };
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "listen/endpoints", &list(&host.listen))?;
    set(&mut c, "connect/endpoints", &list(&host.connect))?;
    let mc = if ctx.sc.bridge.multicast_scouting {
        "true"
    } else {
        "false"
    };
    set(&mut c, "scouting/multicast/enabled", mc)?;
    // keep retrying a peer that is not up yet, for as long as roles wait
    set(&mut c, "connect/timeout_ms", "-1")?;
    set(&mut c, "connect/exit_on_failure", "false")?;
    set(&mut c, "listen/exit_on_failure", "true")?;
    Ok(c)
}

fn run(ctx: Ctx, host: &str, stats: Option<&std::path::Path>) -> Result<(), BridgeError> {
    let sc = &ctx.sc;
    let Some(h) = sc.hosts.get(host) else {
        let known: Vec<&str> = sc.hosts.keys().map(String::as_str).collect();
        // a bad argument: exit 2, as before anything started
        return Err(RoleError::Usage(format!(
            "--host {host}: the scenario has no [hosts.{host}] (hosts: {})",
            if known.is_empty() {
                "none: it runs on one host".to_string()
            } else {
                known.join(", ")
            }
        ))
        .into());
    };
    let crossing = sc.crossing(&LOOP, host);
    let key = sc.bridge_key();
    let peers: BTreeSet<String> = sc.hosts.keys().filter(|n| *n != host).cloned().collect();
    tracing::info!(
        host,
        key,
        out = ?crossing.outbound,
        r#in = ?crossing.inbound,
        "bridge starting"
    );
    let session = zenoh::open(zenoh_config(&ctx, h)?)
        .wait()
        .map_err(zerr("opening the session"))?;
    let fingerprint = format!("{:016x}", atitude_msgs::layout_fingerprint());
    let token = session
        .liveliness()
        .declare_token(
            Peers::new(
                host,
                &key,
                &fingerprint,
                &session.zid().to_string(),
                BTreeSet::new(),
            )
            .token_key(),
        )
        .wait()
        .map_err(zerr("declaring the liveliness token"))?;

    // both sides' ports exist before anything crosses: the outbound
    // subscribers before the inbound side can let the other hosts'
    // announcements reach the plant (which then starts: stream topics keep
    // no history), and the inbound publishers and Zenoh subscriber before
    // anything leaves this host (so no answer comes back to nobody)
    let mut outs: Vec<Box<dyn Outbound>> = Vec::new();
    let mut listeners: Vec<Listener<Ipc>> = Vec::new();
    for t in &crossing.outbound {
        let (o, l) = t.visit(OpenOut {
            ctx: &ctx,
            session: &session,
            key: &key,
        })?;
        outs.push(o);
        listeners.push(l);
    }
    let outbound_done = Arc::new(AtomicBool::new(false));
    let failed = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), ()>>();
    let inbound = {
        let session = session.clone();
        let domain = ctx.domain.clone();
        let sc = ctx.sc.clone();
        let key = key.clone();
        let host = host.to_string();
        let topics = crossing.inbound.clone();
        let outbound_done = outbound_done.clone();
        let failed = failed.clone();
        let ctl = ctx.queue;
        let fingerprint = fingerprint.clone();
        std::thread::Builder::new()
            .name("inbound".into())
            .spawn(move || {
                let r = Inbound::new(
                    &session,
                    &domain,
                    &sc,
                    &key,
                    &host,
                    &topics,
                    peers,
                    ctl,
                    fingerprint,
                )
                .and_then(|mut ib| {
                    let _ = ready_tx.send(Ok(()));
                    ib.run(&outbound_done, &failed).map(|()| ib.latency())
                });
                if r.is_err() {
                    failed.store(true, Ordering::SeqCst);
                    let _ = ready_tx.send(Err(()));
                }
                r
            })
            .map_err(|_| BridgeError::Thread("the inbound thread could not start"))?
    };
    if !matches!(ready_rx.recv(), Ok(Ok(()))) {
        // its error is the one to report
        return match inbound.join() {
            Ok(Err(e)) => Err(e),
            _ => Err(BridgeError::Thread(
                "the inbound thread ended before it was ready",
            )),
        };
    }

    let lrefs: Vec<&Listener<Ipc>> = listeners.iter().collect();
    let mut started = false;
    // the bridge gives up no sooner than a role would (the start-up timeout
    // plus the loop's, over the whole run: the roles' own timeouts are the
    // sharper check); it looks at the inbound side on a short tick
    let mut cfg = CycleCfg {
        tick: Some(Duration::from_millis(50)),
        ..ctx.startup.clone()
    };
    cfg.timeout = ctx.startup.timeout + ctx.cfg.timeout;
    let res = cycle(&cfg, &lrefs, || {
        if failed.load(Ordering::SeqCst) {
            return Ok(Flow::Done);
        }
        let mut n = 0;
        for o in outs.iter_mut() {
            n += o.pump()?;
        }
        started |= n > 0;
        if outs.iter().all(|o| o.done()) && (started || outs.is_empty()) {
            return Ok(Flow::Done);
        }
        let (waiting, step) = outs
            .iter()
            .find(|o| !o.done())
            .or(outs.first())
            .map_or((TopicId::Ready, 0), |o| (o.topic(), o.next_step()));
        Ok(Flow::Wait {
            topic: waiting,
            step,
            progressed: n > 0,
        })
    });
    outbound_done.store(true, Ordering::SeqCst);
    if let Err(e) = res {
        failed.store(true, Ordering::SeqCst);
        let _ = inbound.join();
        return Err(e.into());
    }
    let sent: Vec<String> = outs
        .iter()
        .map(|o| format!("{} {}", o.topic().short(), o.count()))
        .collect();
    tracing::info!(sent = sent.join(", "), "outbound side finished");
    drop(outs);
    let latency = match inbound.join() {
        Ok(Ok(l)) => l,
        Ok(Err(e)) => return Err(e),
        Err(_) => return Err(BridgeError::Thread("the inbound thread panicked")),
    };
    print_latency(host, &latency);
    if let Some(p) = stats {
        let json = serde_json::to_string_pretty(&latency).unwrap_or_default();
        std::fs::write(p, json + "\n").map_err(|source| BridgeError::Stats {
            path: p.to_owned(),
            source,
        })?;
    }
    drop(token);
    let _ = session.close().wait();
    Ok(())
}

/// One outbound topic: a local subscriber and its Zenoh publisher.
trait Outbound {
    fn topic(&self) -> TopicId;
    /// Forward everything that has arrived; how many.
    fn pump(&mut self) -> Result<usize, RunError>;
    /// The last-of-run message has gone out (never, for announcements).
    fn done(&self) -> bool;
    fn count(&self) -> u64;
    /// The step of the next message it expects (for a timeout's message).
    fn next_step(&self) -> u64;
}

struct Out<T: Message> {
    input: Input<Ipc, T>,
    zpub: zenoh::pubsub::Publisher<'static>,
    last_sent: bool,
    sent: u64,
    /// Base steps between two messages of the topic (the control period's
    /// for commands, else 1).
    stride: u64,
    next_step: u64,
}

impl<T: Message> Outbound for Out<T> {
    fn topic(&self) -> TopicId {
        T::TOPIC
    }

    fn pump(&mut self) -> Result<usize, RunError> {
        let n = self
            .input
            .drain()
            .map_err(|e| RunError::port(BRIDGE.name, e))?;
        while let Some(m) = self.input.pop() {
            self.zpub
                .put(m.as_bytes())
                .wait()
                .map_err(|e| RunError::Component {
                    role: BRIDGE.name.into(),
                    reason: format!("zenoh: put on `{}`: {e}", self.zpub.key_expr()),
                })?;
            self.sent += 1;
            self.next_step = m.header().step + self.stride;
            if m.header().flags & FLAG_LAST != 0 {
                self.last_sent = true;
            }
        }
        Ok(n)
    }

    fn done(&self) -> bool {
        self.last_sent || !T::spec().ends()
    }

    fn count(&self) -> u64 {
        self.sent
    }

    fn next_step(&self) -> u64 {
        self.next_step
    }
}

/// Opens the outbound side of one topic: a local subscriber and its Zenoh
/// publisher on `<key>/t/<topic>`.
struct OpenOut<'a> {
    ctx: &'a Ctx,
    session: &'a zenoh::Session,
    key: &'a str,
}

impl Visit for OpenOut<'_> {
    type Out = Result<(Box<dyn Outbound>, Listener<Ipc>), BridgeError>;
    fn visit<T: Message>(self) -> Self::Out {
        let input = self.ctx.input::<T>(Check::Any)?;
        let listener = self.ctx.listener::<T>()?;
        let zkey = format!("{}/t/{}", self.key, T::TOPIC.short());
        let zpub = self
            .session
            .declare_publisher(zkey.clone())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(zerr(format!("declaring the publisher of `{zkey}`")))?;
        Ok((
            Box::new(Out::<T> {
                input,
                zpub,
                last_sent: false,
                sent: 0,
                stride: if T::spec().rate == Rate::Control {
                    self.ctx.sc.ctl_steps()
                } else {
                    1
                },
                next_step: 0,
            }),
            listener,
        ))
    }
}

/// The inbound side: Zenoh → this host's domain, and the watch over the
/// other hosts.
struct Inbound {
    _node: iceoryx2::prelude::Node<Ipc>,
    host: String,
    key: String,
    delivers: BTreeMap<String, Box<dyn Deliver>>,
    data: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    alive: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    session: zenoh::Session,
    /// The other hosts: joined, done, gone.
    peers: Peers,
    timeout: Duration,
    startup_timeout: Duration,
    gone_grace: Duration,
}

impl Inbound {
    #[allow(clippy::too_many_arguments)]
    fn new(
        session: &zenoh::Session,
        domain: &Domain,
        sc: &atitude_scenario::Scenario,
        key: &str,
        host: &str,
        topics: &[TopicId],
        peers: BTreeSet<String>,
        ctl: usize,
        fingerprint: String,
    ) -> Result<Self, BridgeError> {
        let node = domain.node::<Ipc>("bridge-in")?;
        let mut delivers = BTreeMap::new();
        for t in topics {
            delivers.insert(t.short().to_string(), t.visit(OpenIn(&node, ctl))?);
        }
        let data = session
            .declare_subscriber(format!("{key}/**"))
            // not this bridge's own puts
            .allowed_origin(zenoh::sample::Locality::Remote)
            .with(zenoh::handlers::FifoChannel::new(4096))
            .wait()
            .map_err(zerr(format!("declaring the subscriber of `{key}/**`")))?;
        let alive = session
            .liveliness()
            .declare_subscriber(format!("{key}/host/**"))
            .history(true)
            .with(zenoh::handlers::FifoChannel::new(64))
            .wait()
            .map_err(zerr("declaring the liveliness subscriber"))?;
        Ok(Self {
            _node: node,
            host: host.to_string(),
            key: key.to_string(),
            delivers,
            data,
            alive,
            session: session.clone(),
            peers: Peers::new(host, key, &fingerprint, &session.zid().to_string(), peers),
            timeout: Duration::from_secs_f64(sc.runtime.timeout_s),
            startup_timeout: Duration::from_secs_f64(sc.runtime.startup_timeout_s),
            // a peer's bridge that may be restarted has as long as a role
            // has to answer
            gone_grace: if sc.bridge.on_failure == atitude_scenario::OnFailure::Restart {
                GONE_GRACE.max(Duration::from_secs_f64(sc.runtime.timeout_s))
            } else {
                GONE_GRACE
            },
        })
    }

    /// Peers coming and going.
    fn watch(&mut self) -> Result<(), BridgeError> {
        while let Ok(Some(s)) = self.alive.try_recv() {
            self.peers.token(
                s.key_expr().as_str(),
                s.kind() == SampleKind::Put,
                Instant::now(),
            )?;
        }
        Ok(())
    }

    /// Deliver a batch of samples (topics and `done` markers), then wake
    /// the readers once. Returns whether any topic message was among them.
    fn take(&mut self, batch: Vec<zenoh::sample::Sample>) -> Result<bool, BridgeError> {
        let now = monotonic_ns();
        let mut data = false;
        for s in batch {
            match self.peers.route(s.key_expr().as_str()) {
                // topics other hosts carry for a third host are not ours
                Route::Topic(t) => {
                    if let Some(d) = self.delivers.get_mut(t) {
                        d.deliver(&s.payload().to_bytes(), now)?;
                        data = true;
                    }
                }
                Route::Done(h) => self.peers.done(h),
                Route::Other => {}
            }
        }
        for d in self.delivers.values_mut() {
            d.flush()?;
        }
        Ok(data)
    }

    /// Everything queued now.
    fn queued(&self, limit: usize) -> Vec<zenoh::sample::Sample> {
        let mut batch = Vec::new();
        while batch.len() < limit
            && let Ok(Some(s)) = self.data.try_recv()
        {
            batch.push(s);
        }
        batch
    }

    fn run(&mut self, outbound_done: &AtomicBool, stop: &AtomicBool) -> Result<(), BridgeError> {
        let t0 = Instant::now();
        let mut last_data = Instant::now();
        let mut any = false;
        let mut said_done = false;
        loop {
            if stop.load(Ordering::SeqCst) {
                return Err(BridgeError::Thread("stopped: the outbound side failed"));
            }
            if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
                return Err(RunError::Terminated {
                    role: BRIDGE.name.into(),
                }
                .into());
            }
            self.watch()?;
            if let Some(g) = self.peers.gone(Instant::now(), self.gone_grace) {
                return Err(BridgeError::Peers(format!(
                    "host `{g}` is gone: its bridge's Zenoh session closed before the run ended, and it did not come back within {:.1} s (its launcher stopped, it crashed, or the network between the hosts failed)",
                    self.gone_grace.as_secs_f64()
                )));
            }
            let mine_done = self.delivers.values().all(|d| d.done());
            if mine_done && outbound_done.load(Ordering::SeqCst) && !said_done {
                self.session
                    .put(format!("{}/done/{}", self.key, self.host), "done")
                    .congestion_control(CongestionControl::Block)
                    .express(true)
                    .wait()
                    .map_err(zerr("put done"))?;
                said_done = true;
            }
            if said_done && self.peers.all_done() {
                return Ok(());
            }
            let waited = last_data.elapsed();
            let limit = if any {
                self.timeout
            } else {
                self.startup_timeout + self.timeout
            };
            if waited >= limit {
                let missing = self.peers.missing();
                return Err(BridgeError::Peers(if !missing.is_empty() {
                    format!(
                        "host(s) {} never joined within {:.1} s: is `atitude run --host …` running there, and can the bridges reach each other (hosts.*.listen / connect)?",
                        missing.join(", "),
                        t0.elapsed().as_secs_f64()
                    )
                } else {
                    let waiting: Vec<&str> = self
                        .delivers
                        .values()
                        .filter(|d| !d.done())
                        .map(|d| d.topic().name())
                        .collect();
                    format!(
                        "nothing came over Zenoh for {:.1} s (waiting for {}; the other host may be stalled)",
                        waited.as_secs_f64(),
                        if waiting.is_empty() {
                            "the other hosts to finish".to_string()
                        } else {
                            waiting.join(", ")
                        }
                    )
                }));
            }
            let first = match self
                .data
                .recv_timeout(Duration::from_millis(50))
                .map_err(zerr("receive"))?
            {
                Some(s) => s,
                None => continue,
            };
            // take what has queued up, then wake the readers once
            let mut batch = vec![first];
            batch.extend(self.queued(255));
            let done_before = self.peers.done_count();
            if self.take(batch)? {
                any = true;
                last_data = Instant::now();
            } else if self.peers.done_count() > done_before {
                last_data = Instant::now();
            }
        }
    }

    fn latency(&self) -> BridgeLatency {
        BridgeLatency {
            host: self.host.clone(),
            inbound: self
                .delivers
                .values()
                .filter(|d| d.topic().spec().ends())
                .map(|d| d.latency())
                .collect(),
        }
    }
}
