//! `atitude replay LOG --role ROLE [--with EXE]`: feed one role the inputs
//! recorded in a run's log, in order and in lockstep, played by the shipped
//! program or by another one, and compare what it publishes with what the
//! run recorded ([`atitude_analysis::diff`]).
//!
//! Any role whose outputs the log holds can be replayed: the loop's graph
//! says what it reads and publishes. The replay plays every other role: it
//! publishes the role's logged inputs one control period at a time, and
//! waits until the role has answered that period before it sends the next,
//! as the plant does. The signals it reads are made up: it announces itself
//! as every role the clock waits for, and reports the recorder's progress
//! at the last step, so nothing holds the role back.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use atitude_analysis::diff::{ReplayReport, compare};
use atitude_msgs::graph::{Feed, Graph, RoleSpec, Visit};
use atitude_msgs::{Message, Progress, Ready, TopicId};
use atitude_runtime::convert::header;
use atitude_runtime::cycle::{CycleCfg, Flow, RunError, cycle};
use atitude_runtime::domain::{DOMAIN_ENV, Domain};
use atitude_runtime::log::Record;
use atitude_runtime::port::{Check, Input, Output};
use atitude_runtime::role::{Ipc, queue_steps, ready_msg, ready_role};
use atitude_scenario::Scenario;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;

/// The roles of `graph` a replay can compare: those that publish a topic
/// the log holds.
pub fn replayable(graph: &Graph) -> Vec<&RoleSpec> {
    let logged = graph.logged();
    graph
        .roles()
        .iter()
        .filter(|r| r.publishes.iter().any(|t| logged.contains(t)))
        .collect()
}

/// Publishes one recorded topic, a step range at a time.
trait Feeder {
    /// Publish every message with a step below `end`.
    fn feed_until(&mut self, end: u64) -> anyhow::Result<()>;
    fn flush(&mut self) -> anyhow::Result<()>;
}

struct Recorded<T: Message> {
    out: Output<Ipc, T>,
    msgs: Vec<T>,
    next: usize,
}

impl<T: Message> Feeder for Recorded<T> {
    fn feed_until(&mut self, end: u64) -> anyhow::Result<()> {
        while let Some(m) = self.msgs.get(self.next) {
            if m.header().step >= end {
                break;
            }
            self.out.publish(*m)?;
            self.next += 1;
        }
        Ok(())
    }
    fn flush(&mut self) -> anyhow::Result<()> {
        Ok(self.out.flush()?)
    }
}

/// Opens the feeder of one logged topic, with its recorded messages.
struct OpenFeed<'a> {
    node: &'a Node<Ipc>,
    q: usize,
    records: &'a [Record],
}

impl Visit for OpenFeed<'_> {
    type Out = anyhow::Result<Box<dyn Feeder>>;
    fn visit<T: Message>(self) -> Self::Out {
        let mut msgs: Vec<T> = atitude_runtime::log::messages(self.records).collect();
        msgs.sort_by_key(|m| m.header().step);
        Ok(Box::new(Recorded {
            out: Output::<Ipc, T>::open(self.node, self.q)?,
            msgs,
            next: 0,
        }))
    }
}

/// The replayed role's published messages of one output topic, by step.
trait Collector {
    fn topic(&self) -> TopicId;
    fn drain(&mut self) -> anyhow::Result<usize>;
    fn got(&self) -> &BTreeMap<u64, Record>;
}

struct Collect<T: Message> {
    input: Input<Ipc, T>,
    got: BTreeMap<u64, Record>,
}

impl<T: Message> Collector for Collect<T> {
    fn topic(&self) -> TopicId {
        T::TOPIC
    }
    fn drain(&mut self) -> anyhow::Result<usize> {
        let n = self.input.drain()?;
        while let Some(m) = self.input.pop() {
            self.got.insert(m.header().step, Record::of(&m));
        }
        Ok(n)
    }
    fn got(&self) -> &BTreeMap<u64, Record> {
        &self.got
    }
}

/// Opens the collector of one output topic, with its listener.
struct OpenCollect<'a>(&'a Node<Ipc>, usize);

impl Visit for OpenCollect<'_> {
    type Out = anyhow::Result<(Box<dyn Collector>, Listener<Ipc>)>;
    fn visit<T: Message>(self) -> Self::Out {
        let input = Input::<Ipc, T>::open(self.0, self.1, Check::of(T::spec()))?;
        let listener = Input::<Ipc, T>::listener(self.0)?;
        Ok((
            Box::new(Collect {
                input,
                got: BTreeMap::new(),
            }),
            listener,
        ))
    }
}

/// The signals the role reads, made up.
struct Signals {
    /// Announcements as each of these roles (the clock waits for them).
    ready: Option<(Output<Ipc, Ready>, Vec<&'static str>)>,
    /// The recorder's progress at the last step.
    progress: Option<(Output<Ipc, Progress>, u64)>,
}

impl Signals {
    fn send(&mut self) -> anyhow::Result<()> {
        if let Some((out, roles)) = &mut self.ready {
            for r in roles.iter() {
                out.publish(ready_msg(r))?;
            }
            out.flush()?;
        }
        if let Some((out, last)) = &mut self.progress {
            let mut m = Progress::zeroed();
            m.header = header(*last, 0, 0, 0);
            out.publish(m)?;
            out.flush()?;
        }
        Ok(())
    }
}

/// Kills the replayed program if the replay stops early.
struct Guard {
    child: Option<Child>,
    exe: PathBuf,
    log: PathBuf,
}

impl Guard {
    /// An error if the program has exited, with the end of its log.
    fn alive(&mut self) -> anyhow::Result<()> {
        if let Some(c) = &mut self.child
            && let Some(status) = c.try_wait()?
        {
            let text = std::fs::read_to_string(&self.log).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(3).collect();
            bail!(
                "{} exited ({status}) during the replay: {}",
                self.exe.display(),
                tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
            );
        }
        Ok(())
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = &mut self.child {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Replay `role` of `graph` from the run whose recorder log is `log`,
/// played by `with` (else the shipped `atitude-<role>`) with `args` before
/// its `--scenario` and `--domain`.
pub fn replay(
    graph: &Graph,
    log: &Path,
    role: &str,
    with: Option<&Path>,
    args: &[String],
) -> anyhow::Result<ReplayReport> {
    let spec = graph
        .role(role)
        .filter(|r| replayable(graph).contains(r))
        .with_context(|| format!("role `{role}` cannot be replayed"))?;
    let dir = log.parent().unwrap_or(Path::new("."));
    let sc_path = dir.join("scenario.toml");
    let sc = Scenario::load(&sc_path).map_err(|e| {
        anyhow::anyhow!("{e}\n  replay needs the run folder's scenario.toml next to the log")
    })?;
    let records = atitude_runtime::log::read(log)?.records;
    let exe = match with {
        Some(w) => w.to_owned(),
        None => crate::specs::shipped(role)?,
    };
    let logged = graph.logged();
    let outputs: Vec<TopicId> = spec
        .publishes
        .iter()
        .copied()
        .filter(|t| logged.contains(t))
        .collect();
    let want: Vec<Vec<&Record>> = outputs
        .iter()
        .map(|t| {
            let mut v: Vec<&Record> = records.iter().filter(|r| r.topic == *t).collect();
            v.sort_by_key(|r| r.header().step);
            v
        })
        .collect();
    if want.iter().all(Vec::is_empty) {
        bail!("the log has no message of `{role}` to compare with");
    }
    let t0 = Instant::now();
    let dom = Domain::unique();
    let result = drive(
        graph, spec, &sc, &sc_path, &exe, args, &records, &outputs, &want, &dom,
    );
    dom.remove_all();
    let got = result?;
    let outputs: Vec<_> = outputs
        .iter()
        .zip(&want)
        .zip(&got)
        .map(|((t, w), g)| compare(*t, w, g))
        .collect();
    Ok(ReplayReport {
        role: role.to_string(),
        executable: exe.display().to_string(),
        steps: sc.n_steps() + 1,
        identical: outputs.iter().all(|o| o.identical),
        outputs,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// Start the role in `dom`, feed it, and collect what it publishes on each
/// of `outputs`.
#[allow(clippy::too_many_arguments)]
fn drive(
    graph: &Graph,
    spec: &RoleSpec,
    sc: &Scenario,
    sc_path: &Path,
    exe: &Path,
    args: &[String],
    records: &[Record],
    outputs: &[TopicId],
    want: &[Vec<&Record>],
    dom: &Domain,
) -> anyhow::Result<Vec<BTreeMap<u64, Record>>> {
    let node = dom.node::<Ipc>("replay")?;
    let q = queue_steps(sc);
    let mut feeds = Vec::new();
    let mut signals = Signals {
        ready: None,
        progress: None,
    };
    for (t, _) in spec.reads {
        match graph.feed(*t) {
            Some(Feed::Log) => feeds.push(t.visit(OpenFeed {
                node: &node,
                q,
                records,
            })?),
            Some(Feed::Announce) => {
                let others = graph
                    .awaited()
                    .filter(|r| r.name != spec.name)
                    .map(|r| r.name)
                    .collect();
                signals.ready = Some((Output::open(&node, 1)?, others));
            }
            Some(Feed::Progress) => {
                signals.progress = Some((Output::open(&node, 1)?, sc.n_steps()));
            }
            Some(Feed::Nothing) => {}
            None => bail!(
                "role `{}` reads `{t}`, which a replay cannot feed",
                spec.name
            ),
        }
    }
    let (mut outs, listeners): (Vec<_>, Vec<_>) = outputs
        .iter()
        .map(|t| t.visit(OpenCollect(&node, q)))
        .collect::<anyhow::Result<Vec<_>>>()?
        .into_iter()
        .unzip();
    let mut ready_in = Input::<Ipc, Ready>::open(&node, 1, Check::Any)?;
    let ready_l = Input::<Ipc, Ready>::listener(&node)?;
    let log_path = std::env::temp_dir().join(format!("{}-{}.log", dom.name(), spec.name));
    let log = std::fs::File::create(&log_path)
        .with_context(|| format!("creating {}", log_path.display()))?;
    let child = Command::new(exe)
        .args(args)
        .arg("--scenario")
        .arg(sc_path)
        .arg("--domain")
        .arg(dom.name())
        .env(DOMAIN_ENV, dom.name())
        .env(atitude_runtime::role::ROLE_ENV, spec.name)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .with_context(|| format!("starting {}", exe.display()))?;
    let mut guard = Guard {
        child: Some(child),
        exe: exe.to_owned(),
        log: log_path.clone(),
    };
    // the role's ports exist once it announces itself, or, for one that
    // does not (the clock), once its first output comes
    let announces = spec.announces();
    let cfg = |timeout_s: f64, tick_ms: u64| CycleCfg {
        role: "replay".into(),
        timeout: Duration::from_secs_f64(timeout_s),
        spin: Duration::ZERO,
        tick: Some(Duration::from_millis(tick_ms)),
    };
    let outs_l: Vec<&Listener<Ipc>> = listeners.iter().collect();
    let wake: Vec<&Listener<Ipc>> = std::iter::once(&ready_l)
        .chain(outs_l.iter().copied())
        .collect();
    let err = |e: anyhow::Error| RunError::Component {
        role: "replay".into(),
        reason: format!("{e:#}"),
    };
    cycle(&cfg(sc.runtime.startup_timeout_s, 20), &wake, || {
        guard.alive().map_err(err)?;
        signals.send().map_err(err)?;
        ready_in.drain().map_err(|e| RunError::port("replay", e))?;
        while let Some(r) = ready_in.pop() {
            if announces && ready_role(&r) == spec.name {
                return Ok(Flow::Done);
            }
        }
        if !announces {
            for o in outs.iter_mut() {
                if o.drain().map_err(err)? > 0 {
                    return Ok(Flow::Done);
                }
            }
        }
        Ok(Flow::Wait {
            topic: if announces { Ready::TOPIC } else { outputs[0] },
            step: 0,
            progressed: false,
        })
    })
    .map_err(|e| anyhow::anyhow!("{} did not come up as `{}`: {e}", exe.display(), spec.name))?;
    // one control period at a time, waiting for the answers
    let n_steps = sc.n_steps();
    let ctl = sc.ctl_steps();
    let mut end = 0u64;
    while end <= n_steps {
        end = (end + ctl).min(n_steps + 1);
        for f in feeds.iter_mut() {
            f.feed_until(end)?;
        }
        for f in feeds.iter_mut() {
            f.flush()?;
        }
        signals.send()?;
        let expect: Vec<usize> = want
            .iter()
            .map(|w| w.iter().filter(|m| m.header().step < end).count())
            .collect();
        cycle(&cfg(sc.runtime.timeout_s, 50), &outs_l, || {
            guard.alive().map_err(err)?;
            let mut progressed = false;
            for o in outs.iter_mut() {
                progressed |= o.drain().map_err(err)? > 0;
            }
            match outs.iter().zip(&expect).find(|(o, e)| o.got().len() < **e) {
                None => Ok(Flow::Done),
                Some((o, _)) => Ok(Flow::Wait {
                    topic: o.topic(),
                    step: end - 1,
                    progressed,
                }),
            }
        })
        .map_err(|e| anyhow::anyhow!("{} after step {} was fed: {e}", exe.display(), end - 1))?;
    }
    // the role exits 0 after its last message
    if let Some(mut c) = guard.child.take() {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(s) = c.try_wait()? {
                if !s.success() {
                    tracing::warn!("{} exited with {s} after the last step", exe.display());
                }
                break;
            }
            if Instant::now() > deadline {
                let _ = c.kill();
                let _ = c.wait();
                bail!("{} did not exit after the last step", exe.display());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    let _ = std::fs::remove_file(&log_path);
    Ok(outs.iter().map(|o| o.got().clone()).collect())
}
