//! atitude-viewer: the live viewer role (`atitude run --live [ADDR]`).
//! Reads every stream of the loop, sampled (it holds nobody), and serves it
//! with the derived channels over the Foxglove WebSocket protocol until the
//! run ends; then writes what it sent and dropped (`--stats`).

use std::path::PathBuf;
use std::time::Duration;

use atitude_msgs::graph::{LOOP, VIEWER, Visit};
use atitude_msgs::{Message, TopicId};
use atitude_runtime::cycle::{CycleCfg, Flow, RunError, cycle};
use atitude_runtime::port::Input;
use atitude_runtime::role::{self, CommonArgs, Ctx, Ipc, RoleError};
use atitude_viewer::{DEFAULT_ADDR, DEFAULT_MAX_RATE_HZ, Live};
use clap::Parser;
use iceoryx2::port::listener::Listener;

/// The live viewer: serves the running loop (every stream, the attitude
/// frames, the paper's figures, the latency) over the Foxglove WebSocket
/// protocol. Open Foxglove, "Open connection", Foxglove WebSocket, this
/// address; then import the run folder's foxglove-layout.json.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Address to serve on (HOST:PORT; port 0: any free port).
    #[arg(long, default_value = DEFAULT_ADDR)]
    addr: String,
    /// At most this many messages per second per channel go to clients.
    #[arg(long, default_value_t = DEFAULT_MAX_RATE_HZ)]
    max_rate_hz: f64,
    /// Write what was sent and dropped here (JSON) at the end.
    #[arg(long)]
    stats: Option<PathBuf>,
}

/// One served topic: its input, drained into the live view.
trait Stream {
    fn topic(&self) -> TopicId;
    /// Serve what has arrived; how many.
    fn take(&mut self, ctx: &Ctx, live: &mut Live) -> Result<usize, RunError>;
    fn last_seen(&self) -> bool;
    fn lost(&self) -> u64;
}

impl<T: Message> Stream for Input<Ipc, T> {
    fn topic(&self) -> TopicId {
        T::TOPIC
    }
    fn take(&mut self, ctx: &Ctx, live: &mut Live) -> Result<usize, RunError> {
        let n = self.drain().map_err(|e| ctx.port(e))?;
        while let Some(m) = self.pop() {
            live.forward(T::TOPIC, m.as_bytes());
        }
        Ok(n)
    }
    fn last_seen(&self) -> bool {
        Input::last_seen(self)
    }
    fn lost(&self) -> u64 {
        Input::lost(self)
    }
}

/// Opens the input of one topic, with its listener.
struct Open<'a>(&'a Ctx);

impl Visit for Open<'_> {
    type Out = Result<(Box<dyn Stream>, Listener<Ipc>), RunError>;
    fn visit<T: Message>(self) -> Self::Out {
        // behind, it loses the oldest samples: counted, not an error
        let mut input = self.0.reader::<T>()?;
        input.tolerate_gaps();
        Ok((Box::new(input), self.0.listener::<T>()?))
    }
}

fn run(ctx: &Ctx, a: &Args) -> Result<(), RoleError> {
    let mut live = Live::start(
        &a.addr,
        &LOOP,
        &VIEWER,
        ctx.sc.ctl_steps(),
        a.max_rate_hz,
        &format!("atitude {}", ctx.sc.name),
    )
    .map_err(|e| RoleError::Setup {
        role: VIEWER.name,
        what: "cannot start the live view".into(),
        source: Some(Box::new(e)),
    })?;
    tracing::info!(addr = %live.addr(), "serving the live view (Foxglove WebSocket)");
    let (mut streams, listeners): (Vec<_>, Vec<_>) = VIEWER
        .reads
        .iter()
        .map(|(t, _)| t.visit(Open(ctx)))
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .unzip();
    let lr: Vec<&Listener<Ipc>> = listeners.iter().collect();
    fn take(
        ctx: &Ctx,
        streams: &mut [Box<dyn Stream>],
        live: &mut Live,
    ) -> Result<usize, RunError> {
        let mut n = 0;
        for s in streams.iter_mut() {
            n += s.take(ctx, live)?;
        }
        Ok(n)
    }
    ctx.announce_until(TopicId::Truth, &lr, || {
        Ok(take(ctx, &mut streams, &mut live)? > 0)
    })?;
    // off the loop's path: it wakes on a tick, never on the loop's events
    let cfg = CycleCfg {
        tick: Some(Duration::from_millis(10)),
        ..ctx.cfg.clone()
    };
    let none: [&Listener<Ipc>; 0] = [];
    cycle(&cfg, &none, || {
        let n = take(ctx, &mut streams, &mut live)?;
        if streams.iter().all(|s| s.last_seen()) {
            return Ok(Flow::Done);
        }
        Ok(Flow::Wait {
            topic: TopicId::Truth,
            step: live.next_truth_step(),
            progressed: n > 0,
        })
    })?;
    let mut report = live.stop();
    for s in &streams {
        report
            .lost_before_the_viewer
            .insert(s.topic().short().to_string(), s.lost());
    }
    let (over, lost) = report.dropped();
    tracing::info!(
        clients = report.clients_total,
        over_rate = over,
        lost,
        "live view summary"
    );
    print!("{report}");
    if let Some(path) = &a.stats {
        let text = serde_json::to_string_pretty(&report).unwrap_or_default();
        std::fs::write(path, text + "\n").map_err(|e| RoleError::Setup {
            role: VIEWER.name,
            what: format!("cannot write {}", path.display()),
            source: Some(Box::new(e)),
        })?;
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    role::main_with(&VIEWER, || {
        let ctx = role::setup(&VIEWER, &args.common)?;
        run(&ctx, &args)
    })
}
