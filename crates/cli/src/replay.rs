//! `atitude replay LOG --role ROLE [--with EXE]`: feed the recorded inputs
//! of one role, in order and in lockstep, to the shipped implementation or
//! to another program, and compare what it publishes with what the run
//! recorded: field by field, bit for bit, except the per-publisher
//! sequence number and the CLOCK_MONOTONIC stamps.
//!
//! The replay plays every other role: it publishes the role's input topics
//! from the log, one control period at a time, and waits until the role
//! has answered that period before it sends the next, as the plant does.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use atitude_msgs::layout::Kind;
use atitude_msgs::{Layout, Message, Ready};
use atitude_runtime::domain::{DOMAIN_ENV, Domain};
use atitude_runtime::log::Record;
use atitude_runtime::port::{Check, Input, Output};
use atitude_sim::Scenario;
use iceoryx2::port::listener::Listener;
use serde::Serialize;

use crate::app::{Ipc, ready_role};

/// Roles that can be replayed, with their inputs and output.
pub const ROLES: [(&str, &str, &str); 2] = [
    ("estimator", "gyro, horizon, sun", "estimate"),
    ("controller", "estimate", "command"),
];

/// One field that differs between the recorded and the replayed outputs.
#[derive(Debug, Clone, Serialize)]
pub struct FieldDiff {
    pub field: String,
    /// Messages in which this field differs.
    pub messages: u64,
    pub first_step: u64,
    /// Largest |recorded − replayed| (floating-point fields; integer
    /// fields give the difference as a number too).
    pub max_abs_diff: f64,
    pub max_at_step: u64,
}

/// The outcome of a replay.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    pub role: String,
    pub executable: String,
    pub output_topic: String,
    pub steps: u64,
    pub recorded: u64,
    pub replayed: u64,
    /// Outputs recorded at a step where the replayed program published
    /// nothing, and the other way round.
    pub missing: u64,
    pub extra: u64,
    pub differing_messages: u64,
    pub fields: Vec<FieldDiff>,
    pub identical: bool,
    pub wall_s: f64,
}

impl std::fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "replayed {} steps of `{}` into {}: {} `{}` messages recorded, {} published ({:.2} s)",
            self.steps,
            self.role,
            self.executable,
            self.recorded,
            self.output_topic,
            self.replayed,
            self.wall_s
        )?;
        if self.identical {
            return writeln!(
                f,
                "identical: every message bit for bit (all fields but header.seq and the monotonic timestamps)"
            );
        }
        writeln!(
            f,
            "DIFFERENT: {} of {} messages differ; {} missing, {} extra",
            self.differing_messages, self.recorded, self.missing, self.extra
        )?;
        writeln!(
            f,
            "  {:<28}{:>10}{:>12}{:>16}{:>12}",
            "field", "messages", "first step", "max |Δ|", "at step"
        )?;
        for d in &self.fields {
            writeln!(
                f,
                "  {:<28}{:>10}{:>12}{:>16.6e}{:>12}",
                d.field, d.messages, d.first_step, d.max_abs_diff, d.max_at_step
            )?;
        }
        Ok(())
    }
}

/// Header fields a replay cannot reproduce: they belong to the publisher
/// instance and the wall clock.
const NOT_COMPARED: [&str; 3] = [
    "header.seq",
    "header.t_pub_mono_ns",
    "header.t_origin_mono_ns",
];

/// Compares messages of one type field by field.
struct Diff<T: Layout> {
    fields: BTreeMap<&'static str, FieldDiff>,
    differing: u64,
    _t: std::marker::PhantomData<T>,
}

impl<T: Layout> Diff<T> {
    fn new() -> Self {
        Self {
            fields: BTreeMap::new(),
            differing: 0,
            _t: std::marker::PhantomData,
        }
    }

    fn compare(&mut self, step: u64, a: &T, b: &T) {
        let (ab, bb) = (a.as_bytes(), b.as_bytes());
        let mut any = false;
        for f in T::fields() {
            if NOT_COMPARED.contains(&f.name) {
                continue;
            }
            let range = f.offset..f.offset + f.size();
            if ab[range.clone()] == bb[range] {
                continue;
            }
            any = true;
            let mut d = 0.0f64;
            for i in 0..f.count {
                let off = f.offset + i * f.kind.size();
                let delta = match f.kind {
                    Kind::F64 => (f.kind.read_f64(ab, off) - f.kind.read_f64(bb, off)).abs(),
                    _ => f.kind.read_u64(ab, off).abs_diff(f.kind.read_u64(bb, off)) as f64,
                };
                // NaN against a number counts as infinitely different
                d = d.max(if delta.is_nan() { f64::INFINITY } else { delta });
            }
            let e = self.fields.entry(f.name).or_insert(FieldDiff {
                field: f.name.to_string(),
                messages: 0,
                first_step: step,
                max_abs_diff: 0.0,
                max_at_step: step,
            });
            e.messages += 1;
            if d > e.max_abs_diff {
                e.max_abs_diff = d;
                e.max_at_step = step;
            }
        }
        if any {
            self.differing += 1;
        }
    }
}

/// Publishes one recorded topic, a step range at a time.
struct Feed<T: Message> {
    out: Output<Ipc, T>,
    msgs: Vec<T>,
    next: usize,
}

trait Feeder {
    /// Publish every message with a step below `end`.
    fn feed_until(&mut self, end: u64) -> anyhow::Result<()>;
    fn flush(&mut self) -> anyhow::Result<()>;
}

impl<T: Message> Feeder for Feed<T> {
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

/// The recorded messages of one topic, in step order.
macro_rules! pick {
    ($records:expr, $variant:ident) => {
        recorded(&$records, |r| match r {
            Record::$variant(m) => Some(m),
            _ => None,
        })
    };
}

fn recorded<T: Message>(records: &[Record], pick: impl Fn(&Record) -> Option<&T>) -> Vec<T> {
    let mut v: Vec<T> = records.iter().filter_map(|r| pick(r).copied()).collect();
    v.sort_by_key(|m| m.header().step);
    v
}

fn feed<T: Message>(
    node: &iceoryx2::node::Node<Ipc>,
    q: usize,
    msgs: Vec<T>,
) -> anyhow::Result<Box<dyn Feeder>> {
    Ok(Box::new(Feed {
        out: Output::<Ipc, T>::open(node, q)?,
        msgs,
        next: 0,
    }))
}

/// Kills the replayed program if the replay stops early.
struct Guard(Option<Child>);

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The program that plays `role`: `with`, else `atitude-<role>` next to this one.
fn executable(role: &str, with: Option<&Path>) -> anyhow::Result<PathBuf> {
    if let Some(w) = with {
        return Ok(w.to_owned());
    }
    let me = std::env::current_exe().context("locating the atitude executable")?;
    let dir = me.parent().context("atitude has no parent directory")?;
    [
        dir.join(format!("atitude-{role}")),
        dir.join("..").join(format!("atitude-{role}")),
    ]
    .into_iter()
    .find(|p| p.exists())
    .with_context(|| format!("atitude-{role} not found next to {}", me.display()))
}

/// Replay `role` from the run whose recorder log is `log`.
pub fn replay(
    log: &Path,
    role: &str,
    with: Option<&Path>,
    args: &[String],
) -> anyhow::Result<ReplayReport> {
    let dir = log.parent().unwrap_or(Path::new("."));
    let sc_path = dir.join("scenario.toml");
    let sc = Scenario::load(&sc_path).map_err(|e| {
        anyhow::anyhow!("{e}\n  replay needs the run folder's scenario.toml next to the log")
    })?;
    let contents = atitude_runtime::log::read(log)?;
    let records = contents.records;
    let exe = executable(role, with)?;
    match role {
        "estimator" => {
            let gyro = pick!(records, Gyro);
            let horizon = pick!(records, Horizon);
            let sun = pick!(records, Sun);
            let want = pick!(records, Estimate);
            run(
                &sc,
                &sc_path,
                role,
                &exe,
                args,
                want,
                Check::Stream,
                |node, q| {
                    Ok(vec![
                        feed(node, q, gyro)?,
                        feed(node, q, horizon)?,
                        feed(node, q, sun)?,
                    ])
                },
            )
        }
        "controller" => {
            let est = pick!(records, Estimate);
            let want = pick!(records, Command);
            run(
                &sc,
                &sc_path,
                role,
                &exe,
                args,
                want,
                Check::Sparse,
                |node, q| Ok(vec![feed(node, q, est)?]),
            )
        }
        other => bail!(
            "role `{other}` cannot be replayed: use one of {}",
            ROLES.map(|r| r.0).join(", ")
        ),
    }
}

fn run<O: Message>(
    sc: &Scenario,
    sc_path: &Path,
    role: &str,
    exe: &Path,
    args: &[String],
    want: Vec<O>,
    check: Check,
    feeders: impl FnOnce(&iceoryx2::node::Node<Ipc>, usize) -> anyhow::Result<Vec<Box<dyn Feeder>>>,
) -> anyhow::Result<ReplayReport> {
    let n_steps = sc.n_steps();
    if want.is_empty() {
        bail!("the log has no `{}` message to compare with", O::TOPIC.name);
    }
    let t0 = Instant::now();
    let dom = Domain::unique();
    let result = (|| {
        let node = dom.node::<Ipc>("replay")?;
        let q = crate::app::queue_steps(sc);
        let mut feeds = feeders(&node, q)?;
        let mut out_in = Input::<Ipc, O>::open(&node, q, check)?;
        let out_l: Listener<Ipc> = Input::<Ipc, O>::listener(&node)?;
        let mut ready = Input::<Ipc, Ready>::open(&node, 1, Check::Any)?;
        let ready_l: Listener<Ipc> = Input::<Ipc, Ready>::listener(&node)?;
        let log_path = std::env::temp_dir().join(format!("{}-{role}.log", dom.name()));
        let log = std::fs::File::create(&log_path)
            .with_context(|| format!("creating {}", log_path.display()))?;
        let child = Command::new(exe)
            .args(args)
            .arg("--scenario")
            .arg(sc_path)
            .arg("--domain")
            .arg(dom.name())
            .env(DOMAIN_ENV, dom.name())
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        let mut guard = Guard(Some(child));
        let dead = |g: &mut Guard| -> anyhow::Result<()> {
            if let Some(c) = &mut g.0
                && let Some(status) = c.try_wait()?
            {
                let text = std::fs::read_to_string(&log_path).unwrap_or_default();
                let tail: Vec<&str> = text.lines().rev().take(3).collect();
                bail!(
                    "{} exited ({status}) during the replay: {}",
                    exe.display(),
                    tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
                );
            }
            Ok(())
        };
        // the role announces itself once its ports exist
        let deadline = Instant::now() + Duration::from_secs_f64(sc.runtime.startup_timeout_s);
        'ready: loop {
            ready.drain()?;
            while let Some(r) = ready.pop() {
                if ready_role(&r) == role {
                    break 'ready;
                }
            }
            dead(&mut guard)?;
            if Instant::now() > deadline {
                bail!(
                    "{} did not announce itself as `{role}` within {} s",
                    exe.display(),
                    sc.runtime.startup_timeout_s
                );
            }
            ready_l.timed_wait(|_| {}, Duration::from_millis(20))?;
        }
        // one control period at a time, waiting for the answers
        let ctl = sc.ctl_steps();
        let mut got: BTreeMap<u64, O> = BTreeMap::new();
        let mut end = 0u64;
        let timeout = Duration::from_secs_f64(sc.runtime.timeout_s);
        while end <= n_steps {
            end = (end + ctl).min(n_steps + 1);
            for f in feeds.iter_mut() {
                f.feed_until(end)?;
            }
            for f in feeds.iter_mut() {
                f.flush()?;
            }
            let expect = want.iter().filter(|m| m.header().step < end).count();
            let mut last_progress = Instant::now();
            loop {
                if out_in.drain()? > 0 {
                    last_progress = Instant::now();
                }
                while let Some(m) = out_in.pop() {
                    got.insert(m.header().step, m);
                }
                if got.len() >= expect {
                    break;
                }
                dead(&mut guard)?;
                if last_progress.elapsed() > timeout {
                    bail!(
                        "{} published nothing on `{}` for {} s after step {} was fed",
                        exe.display(),
                        O::TOPIC.name,
                        sc.runtime.timeout_s,
                        end - 1
                    );
                }
                out_l.timed_wait(|_| {}, Duration::from_millis(50))?;
            }
        }
        // the role exits 0 after its last message
        if let Some(mut c) = guard.0.take() {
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
        Ok(compare(role, exe, n_steps, &want, &got))
    })();
    dom.remove_all();
    let mut r = result?;
    r.wall_s = t0.elapsed().as_secs_f64();
    Ok(r)
}

fn compare<O: Message>(
    role: &str,
    exe: &Path,
    n_steps: u64,
    want: &[O],
    got: &BTreeMap<u64, O>,
) -> ReplayReport {
    let mut diff = Diff::<O>::new();
    let mut missing = 0;
    for w in want {
        let k = w.header().step;
        match got.get(&k) {
            Some(g) => diff.compare(k, w, g),
            None => missing += 1,
        }
    }
    let steps_wanted: std::collections::BTreeSet<u64> =
        want.iter().map(|m| m.header().step).collect();
    let extra = got.keys().filter(|k| !steps_wanted.contains(k)).count() as u64;
    let fields: Vec<FieldDiff> = diff.fields.into_values().collect();
    ReplayReport {
        role: role.to_string(),
        executable: exe.display().to_string(),
        output_topic: O::TOPIC.name.to_string(),
        steps: n_steps + 1,
        recorded: want.len() as u64,
        replayed: got.len() as u64,
        missing,
        extra,
        differing_messages: diff.differing,
        identical: fields.is_empty() && missing == 0 && extra == 0,
        fields,
        wall_s: 0.0,
    }
}
