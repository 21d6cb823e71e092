//! The live viewer (`atitude run --live [ADDR]`): the running loop served
//! over the Foxglove WebSocket protocol, with the `foxglove` crate's server.
//!
//! - The same channels as the flight log (`flight.mcap`): every stream of
//!   the loop on `/atitude/<topic>` (ROS 2 schema generated from its
//!   layout, CDR), and the derived `/atitude/tf`, `/atitude/figures`,
//!   `/atitude/latency` ([`atitude_runtime::derive`]), so the run folder's
//!   `foxglove-layout.json` works on the live view as on the file. The log
//!   time of a message is its simulated time.
//! - The `time` capability: the newest truth's simulated time goes to the
//!   clients as time messages (at most [`TIME_RATE_HZ`] a wall second, and
//!   at the last step), so a viewer's plots run on simulated time live as
//!   they do on the file.
//! - The user's address is a relay's ([`front`]) before the server: it
//!   takes clients that offer `foxglove.websocket.v1` only, refuses a wrong
//!   handshake with a text that says why, and answers a client's close
//!   frame, which the crate does not.
//! - It never holds the loop: it reads every topic sampled (iceoryx2
//!   overwrites its oldest samples if it falls behind, and it counts them),
//!   and hands messages to the server without waiting; the server queues
//!   at most [`BACKLOG`] messages per client and drops that client's oldest
//!   beyond them.
//! - At most `max_rate_hz` messages per second per channel go to the
//!   clients (a token bucket per channel, bursts of a second): a realtime
//!   loop paced up to 20× (200 messages per second per stream at the
//!   default) is shown whole, faster ones and lockstep are thinned; what is
//!   held back is counted.
//! - [`Report`]: per channel what came, what went out and what was held
//!   back over the rate; per client what it was sent. The `foxglove` crate
//!   drops for a client whose queue is full without telling (0.30.3,
//!   `ConnectedClient::log` ignores its `send_data_lossy` result), so what
//!   a client lost inside the server cannot be counted here.

use std::collections::{BTreeMap, BTreeSet};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

pub mod front;

use atitude_msgs::graph::{Graph, RoleSpec};
use atitude_msgs::{Header, Layout, TopicId, ros2};
use atitude_runtime::derive::{Derive, Derived, Out};
use atitude_runtime::log::channel_topic;
use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use serde::Serialize;

/// Where the live view listens unless told.
pub const DEFAULT_ADDR: &str = atitude_msgs::graph::VIEWER_ADDR;

/// Messages per second per channel at most, unless told.
pub const DEFAULT_MAX_RATE_HZ: f64 = 200.0;

/// Time messages (the loop's simulated time) per wall second at most.
pub const TIME_RATE_HZ: f64 = 50.0;

/// Messages the server queues per client before it drops that client's
/// oldest.
pub const BACKLOG: usize = 4096;

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error("`{addr}` is not an address to serve on (HOST:PORT, e.g. {DEFAULT_ADDR})")]
    Addr { addr: String },
    #[error("cannot serve the live view on {addr}")]
    Bind {
        addr: SocketAddr,
        #[source]
        source: foxglove::FoxgloveError,
    },
    #[error("cannot make the live view's channel `{topic}`")]
    Channel {
        topic: String,
        #[source]
        source: foxglove::FoxgloveError,
    },
    #[error("cannot serve the live view on {addr}")]
    Listen {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot start the live view's runtime")]
    Runtime(#[source] std::io::Error),
}

/// A token bucket: at most `rate` messages per second, in bursts of up to
/// a second's worth.
#[derive(Debug, Clone, Copy)]
struct Limit {
    rate: f64,
    tokens: f64,
    at: Option<Instant>,
}

impl Limit {
    fn new(rate: f64) -> Self {
        Self {
            rate,
            tokens: rate,
            at: None,
        }
    }

    /// Whether one more message may go at `now`.
    fn allow(&mut self, now: Instant) -> bool {
        if let Some(at) = self.at {
            let dt = now.saturating_duration_since(at).as_secs_f64();
            self.tokens = (self.tokens + dt * self.rate).min(self.rate.max(1.0));
        }
        self.at = Some(now);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// What one channel carried.
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct ChannelStats {
    pub topic: String,
    /// Messages the viewer had for it.
    pub offered: u64,
    /// Handed to the server for its subscribers.
    pub sent: u64,
    /// Held back over the rate limit.
    pub over_rate: u64,
}

/// What one client was sent.
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct ClientStats {
    /// The server's id of the connection.
    pub id: String,
    /// Channels it subscribed to.
    pub subscriptions: u64,
    /// Messages handed to the server for it (the server may still have
    /// dropped some if it read too slowly).
    pub sent: u64,
}

/// What the live view did, for the run's `viewer.json` and its log.
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct Report {
    /// The address it served on.
    pub addr: String,
    /// Connections, in all and at most at once.
    pub clients_total: u64,
    pub clients_max_at_once: u64,
    pub channels: Vec<ChannelStats>,
    pub clients: Vec<ClientStats>,
    /// Per topic: samples iceoryx2 overwrote before the viewer read them.
    pub lost_before_the_viewer: BTreeMap<String, u64>,
}

impl Report {
    /// Messages held back over the rate, and lost before the viewer.
    pub fn dropped(&self) -> (u64, u64) {
        (
            self.channels.iter().map(|c| c.over_rate).sum(),
            self.lost_before_the_viewer.values().sum(),
        )
    }
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (over, lost) = self.dropped();
        let sent: u64 = self.channels.iter().map(|c| c.sent).sum();
        writeln!(
            f,
            "live view on ws://{}: {} client(s) ({} at most at once), {sent} messages sent, {over} held back over the rate limit, {lost} lost before the viewer read them",
            self.addr, self.clients_total, self.clients_max_at_once
        )?;
        for c in &self.clients {
            writeln!(
                f,
                "  client {}: {} subscription(s), {} messages sent",
                c.id, c.subscriptions, c.sent
            )?;
        }
        Ok(())
    }
}

/// Who is subscribed to what, kept by the server's callbacks.
#[derive(Debug, Default)]
struct Clients {
    now: u64,
    total: u64,
    max_at_once: u64,
    /// By channel id: the clients subscribed to it.
    subscribed: BTreeMap<u64, BTreeSet<String>>,
    /// By client id.
    stats: BTreeMap<String, ClientStats>,
}

#[derive(Debug, Default)]
struct Listener(Mutex<Clients>);

impl Listener {
    fn lock(&self) -> MutexGuard<'_, Clients> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

fn client_id(c: &Client) -> String {
    // `ClientId(3)` → `3`
    let d = format!("{:?}", c.id());
    d.trim_start_matches("ClientId(")
        .trim_end_matches(')')
        .to_string()
}

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let id = client_id(&client);
        let mut c = self.lock();
        c.subscribed
            .entry(u64::from(channel.id()))
            .or_default()
            .insert(id.clone());
        let s = c.stats.entry(id.clone()).or_default();
        s.id = id;
        s.subscriptions += 1;
    }

    fn on_unsubscribe(&self, client: Client, channel: ChannelView) {
        let id = client_id(&client);
        if let Some(s) = self.lock().subscribed.get_mut(&u64::from(channel.id())) {
            s.remove(&id);
        }
    }

    fn on_client_connect(&self) {
        let mut c = self.lock();
        c.now += 1;
        c.total += 1;
        c.max_at_once = c.max_at_once.max(c.now);
    }

    fn on_client_disconnect(&self) {
        let mut c = self.lock();
        c.now = c.now.saturating_sub(1);
    }
}

/// One served channel.
struct Served {
    channel: Arc<RawChannel>,
    limit: Limit,
    stats: ChannelStats,
}

/// The running live view.
pub struct Live {
    /// The server's runtime: kept until the server has stopped.
    _runtime: tokio::runtime::Runtime,
    /// The channels' context: the server holds it weakly.
    _context: Arc<Context>,
    server: Option<foxglove::WebSocketServerHandle>,
    addr: SocketAddr,
    /// By [`TopicId`] index.
    loop_channels: Vec<Option<Served>>,
    /// By [`Derived`] index.
    derived: Vec<Served>,
    derive: Derive,
    listener: Arc<Listener>,
    /// How often the simulated time goes to the clients.
    time_limit: Limit,
    /// The step after the newest truth served.
    next_truth: u64,
    buf: Vec<u8>,
    out: Vec<Out>,
}

fn channel(
    ctx: &Arc<Context>,
    topic: &str,
    schema: ros2::Schema,
    rate: f64,
) -> Result<Served, ViewerError> {
    let channel = ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("cdr")
        .schema(Schema::new(
            schema.name,
            "ros2msg",
            schema.text.into_bytes(),
        ))
        .build_raw()
        .map_err(|source| ViewerError::Channel {
            topic: topic.to_string(),
            source,
        })?;
    Ok(Served {
        channel,
        limit: Limit::new(rate),
        stats: ChannelStats {
            topic: topic.to_string(),
            ..Default::default()
        },
    })
}

impl Live {
    /// Serve the streams `role` reads in a loop of `graph` (control period
    /// `period_steps` base steps) on `addr`, at most `max_rate_hz` messages
    /// per second per channel. The server runs on one worker thread of its
    /// own.
    pub fn start(
        addr: &str,
        graph: &Graph,
        role: &RoleSpec,
        period_steps: u64,
        max_rate_hz: f64,
        name: &str,
    ) -> Result<Self, ViewerError> {
        let sa: SocketAddr = addr.parse().map_err(|_| ViewerError::Addr {
            addr: addr.to_string(),
        })?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("live-view")
            .enable_all()
            .build()
            .map_err(ViewerError::Runtime)?;
        let ctx = Context::new();
        let mut loop_channels: Vec<Option<Served>> = TopicId::ALL.iter().map(|_| None).collect();
        for (t, _) in role.reads {
            loop_channels[*t as usize] = Some(channel(
                &ctx,
                &channel_topic(*t),
                ros2::schema(*t),
                max_rate_hz,
            )?);
        }
        let derived = Derived::ALL
            .iter()
            .map(|d| channel(&ctx, d.topic(), d.schema(graph), max_rate_hz))
            .collect::<Result<Vec<_>, _>>()?;
        let listener = Arc::new(Listener::default());
        // the user's address is the front door's ([`front`]); the server
        // listens on a loopback port of its own behind it
        let listen = |source| ViewerError::Listen { addr: sa, source };
        let front = std::net::TcpListener::bind(sa).map_err(listen)?;
        front.set_nonblocking(true).map_err(listen)?;
        let addr = front.local_addr().map_err(listen)?;
        let server = WebSocketServer::new()
            .name(name)
            .bind("127.0.0.1", 0)
            .context(&ctx)
            .listener(listener.clone())
            .message_backlog_size(BACKLOG)
            // the loop's simulated time, so that a viewer's plots run on it
            .capabilities([Capability::Time])
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|source| ViewerError::Bind { addr: sa, source })?;
        let behind = SocketAddr::from(([127, 0, 0, 1], server.port()));
        let front = {
            let _in = runtime.enter();
            tokio::net::TcpListener::from_std(front).map_err(listen)?
        };
        runtime.spawn(front::serve(front, behind));
        Ok(Self {
            _runtime: runtime,
            _context: ctx,
            server: Some(server),
            addr,
            loop_channels,
            derived,
            derive: Derive::new(graph, period_steps),
            listener,
            time_limit: Limit::new(TIME_RATE_HZ),
            next_truth: 0,
            buf: Vec::with_capacity(1024),
            out: Vec::new(),
        })
    }

    /// The address it serves on (the port the OS chose for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serve one message of the loop (`topic`, its raw bytes) and what is
    /// derived from it. Never waits.
    pub fn forward(&mut self, topic: TopicId, bytes: &[u8]) {
        let now = Instant::now();
        let Some(h) = Header::from_bytes(&bytes[..bytes.len().min(size_of::<Header>())]) else {
            return;
        };
        if topic == TopicId::Truth && h.step + 1 > self.next_truth {
            self.next_truth = h.step + 1;
            // the loop's clock: the newest truth's simulated time, at most
            // TIME_RATE_HZ times a (wall) second, and its last step
            let last = h.flags & atitude_msgs::FLAG_LAST != 0;
            if (self.time_limit.allow(now) || last)
                && let Some(s) = &self.server
            {
                s.broadcast_time(h.t_sim_ns);
            }
        }
        self.out.clear();
        self.derive.of(topic, bytes, &mut self.out);
        let listener = &self.listener;
        if let Some(s) = self.loop_channels[topic as usize].as_mut() {
            self.buf.clear();
            self.buf.extend_from_slice(&ros2::CDR_LE);
            self.buf.extend_from_slice(bytes);
            send(s, &self.buf, h.t_sim_ns, now, listener);
        }
        for (d, t_ns, data) in self.out.drain(..) {
            send(&mut self.derived[d as usize], &data, t_ns, now, listener);
        }
    }

    /// The step after the newest truth it has served (what it waits for).
    pub fn next_truth_step(&self) -> u64 {
        self.next_truth
    }

    /// What it has done so far.
    pub fn report(&self) -> Report {
        let c = self.listener.lock();
        Report {
            addr: self.addr.to_string(),
            clients_total: c.total,
            clients_max_at_once: c.max_at_once,
            channels: self
                .loop_channels
                .iter()
                .flatten()
                .chain(&self.derived)
                .map(|s| s.stats.clone())
                .collect(),
            clients: c.stats.values().cloned().collect(),
            lost_before_the_viewer: BTreeMap::new(),
        }
    }

    /// Stop serving (clients are disconnected) and say what it did.
    pub fn stop(mut self) -> Report {
        let mut out = Vec::new();
        self.derive.finish(&mut out);
        let now = Instant::now();
        for (d, t_ns, data) in out {
            send(
                &mut self.derived[d as usize],
                &data,
                t_ns,
                now,
                &self.listener,
            );
        }
        let report = self.report();
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
        report
    }
}

/// Hand one message to the server for the subscribers of `s`, unless the
/// channel is over its rate.
fn send(s: &mut Served, data: &[u8], t_ns: u64, now: Instant, listener: &Listener) {
    s.stats.offered += 1;
    if !s.channel.has_sinks() {
        return;
    }
    if !s.limit.allow(now) {
        s.stats.over_rate += 1;
        return;
    }
    s.channel.log_with_meta(
        data,
        PartialMetadata {
            log_time: Some(t_ns),
        },
    );
    s.stats.sent += 1;
    let mut c = listener.lock();
    let Clients {
        subscribed, stats, ..
    } = &mut *c;
    if let Some(ids) = subscribed.get(&u64::from(s.channel.id())) {
        for id in ids {
            if let Some(st) = stats.get_mut(id) {
                st.sent += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn the_rate_limit_lets_a_second_burst_through_then_the_rate() {
        let mut l = Limit::new(10.0);
        let t0 = Instant::now();
        let burst = (0..100).filter(|_| l.allow(t0)).count();
        assert_eq!(burst, 10);
        // one second later: ten more, not a hundred
        let t1 = t0 + Duration::from_secs(1);
        let next = (0..100).filter(|_| l.allow(t1)).count();
        assert_eq!(next, 10);
        // a steady 5 Hz stream under a 10 Hz limit goes through whole
        let mut l = Limit::new(10.0);
        let all = (0..50)
            .filter(|i| l.allow(t0 + Duration::from_millis(200 * i)))
            .count();
        assert_eq!(all, 50);
    }
}
