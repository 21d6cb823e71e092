//! `atitude run`: the multi-process loop. Starts every role of the graph
//! that runs on this host in a fresh iceoryx2 domain, supervises them,
//! stops them all on the first failure or on Ctrl-C, removes the domain's
//! shared memory, and writes the run folder (the recorder's log, each
//! process's log, the same summary and trajectory as `atitude sim`).

use std::fs;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use atitude_analysis::latency::LatencyReport;
use atitude_analysis::runlog;
use atitude_msgs::graph::{BRIDGE, Graph, Kind, Rate};
use atitude_runtime::domain::{self, Domain};
use atitude_runtime::log::{Compactor, Follower, LogContents, LogError, Record};
use atitude_scenario::{Clock, Scenario};
use atitude_sim::harness::Observer;
use atitude_sim::summary::Summary;

use crate::rundir::RunDir;
use crate::session::Session;
use crate::specs::{Moved, off_loop_cpus, packed, process_specs, roles_here};
use crate::supervisor::{self, Exit, Report};
use crate::watchdog::{Stride, watched};

/// How a run ended.
pub enum Outcome {
    /// Every process exited 0; the outputs are written.
    Ok(Box<Finished>),
    /// A role failed first.
    Failed { role: String, message: String },
    /// Ctrl-C or SIGTERM.
    Interrupted,
    /// The run deadline passed.
    TimedOut,
    /// This host of a multi-host run did its part; the log and the summary
    /// are on the plant's host.
    Served {
        host: String,
        processes: usize,
        wall_s: f64,
    },
}

/// What a run that went well made.
pub struct Finished {
    pub summary: Summary,
    pub latency: LatencyReport,
    /// With [`Options::report`]: the report's files, or why there is none.
    pub report: Option<Result<Vec<std::path::PathBuf>, String>>,
    /// Messages the recorder logged.
    pub logged: usize,
}

/// What to run and how.
pub struct Options<'a> {
    /// The loop's graph ([`atitude_msgs::LOOP`], or it with roles of your own).
    pub graph: &'a Graph,
    /// In a multi-host scenario, the host this is: only its roles and its
    /// bridge run here.
    pub host: Option<&'a str>,
    /// Show the progress bar.
    pub progress: bool,
    /// Serve the run live (Foxglove WebSocket) on this address: the graph
    /// runs with the viewer role ([`atitude_msgs::graph::VIEWER`]).
    pub live: Option<&'a str>,
    /// Make the run's report (`report.md` and its plots) too.
    pub report: bool,
    /// Let the launcher place a lockstep loop on one CPU of a small machine
    /// ([`crate::specs::packed`]); off for loops run side by side.
    pub pack: bool,
}

/// Run the loop of `sc` into `dir`; `say` receives one line per event.
pub fn run(
    graph: &Graph,
    sc: &Scenario,
    dir: &Path,
    host: Option<&str>,
    say: impl FnMut(&str),
) -> anyhow::Result<Outcome> {
    let opts = Options {
        graph,
        host,
        progress: true,
        live: None,
        report: false,
        pack: true,
    };
    run_observed(&opts, sc, dir, &mut (), say)
}

/// [`run`], with one more observer fed from the log (a campaign's
/// statistics).
pub fn run_observed(
    opts: &Options<'_>,
    sc: &Scenario,
    dir: &Path,
    extra: &mut dyn Observer,
    mut say_out: impl FnMut(&str),
) -> anyhow::Result<Outcome> {
    let with_viewer;
    let graph = match opts.live {
        Some(_) => {
            with_viewer = opts.graph.clone().with(atitude_msgs::graph::VIEWER);
            &with_viewer
        }
        None => opts.graph,
    };
    let rd = RunDir::new(dir);
    fs::create_dir_all(rd.logs()).with_context(|| format!("creating {}", rd.dir.display()))?;
    // an earlier run's log in the folder is not this run's: nobody reads it
    // before the recorder has made it anew
    for old in [rd.log(), rd.log().with_extension("mcap.compacting")] {
        let _ = fs::remove_file(old);
    }
    // every event line also goes to events.log, written as it happens
    let mut events_file = fs::File::create(rd.events())
        .with_context(|| format!("creating {}", rd.events().display()))?;
    let mut say = |line: &str| {
        use std::io::Write as _;
        let _ = writeln!(events_file, "{line}");
        say_out(line);
    };
    fs::write(rd.scenario(), sc.resolved_toml()?)
        .with_context(|| format!("writing {}", rd.scenario().display()))?;
    // a viewer's account is of this run only
    let _ = fs::remove_file(rd.viewer_stats());
    // before the run: a live view can use it at once
    let layout = atitude_analysis::layout::write(&rd.dir, graph)?;
    if let Some(addr) = opts.live {
        say(&format!(
            "live view: ws://{addr} (Foxglove: Open connection → Foxglove WebSocket; then Layouts → Import {})",
            layout.display()
        ));
    }
    for d in domain::clean_stale(false) {
        say(&format!(
            "removed stale iceoryx2 resources of an earlier run (domain {})",
            d.name()
        ));
    }
    let here = roles_here(graph, sc, opts.host)?;
    let names: Vec<&'static str> = here.iter().map(|r| r.name).collect();
    let primary = graph.clock().is_some_and(|c| names.contains(&c.name));
    // the loop's CPUs: the scenario's, or one of a small machine's
    let packed = packed(sc, &here, opts.pack && opts.host.is_none());
    if let Some(cpus) = packed.as_ref().and_then(|p| p.runtime.cpus.as_deref()) {
        say(&format!(
            "the loop's roles share CPU {}, the recorder and the launcher the others (lockstep on a machine with fewer CPUs than processes: runtime.cpus chooses otherwise)",
            atitude_runtime::sched::cpu_list(cpus)
        ));
    }
    let placed = packed.as_ref().unwrap_or(sc);
    // the launcher's own thread (its taps, its reaper threads) off the
    // loop's CPUs too, until the processes are gone
    let moved = off_loop_cpus(placed, &here).as_deref().and_then(Moved::to);
    let dom = Domain::unique();
    let specs = process_specs(graph, placed, &here, opts.host, &rd, &dom, opts.live)?;
    if let Some(h) = opts.host {
        let c = sc.crossing(graph, h);
        let list = |v: &[atitude_msgs::TopicId]| {
            v.iter().map(|t| t.short()).collect::<Vec<_>>().join(", ")
        };
        say(&format!(
            "host `{h}` runs {}; its bridge (Zenoh key `{}`) carries out: {}; in: {}",
            names.join(", "),
            sc.bridge_key(),
            list(&c.outbound),
            list(&c.inbound)
        ));
    }
    let t0 = Instant::now();
    let deadline = sc.runtime.run_timeout_s.map(Duration::from_secs_f64);
    let ended = AtomicBool::new(false);
    let (report, hung_notes, restarts, loop_at, read, followed) = std::thread::scope(|s| {
        // the log read, and compacted, as it grows (the host that runs the
        // recorder only), until every process has exited (or this thread
        // panics: the scope then still ends)
        let following = (primary && follow_live(sc, specs.len(), opts.pack))
            .then(|| s.spawn(|| follow(graph, sc, &rd, &ended)));
        let end_following = SetOnDrop(&ended);
        let mut session = Session::new(graph, sc, names, &dom, opts.progress, &mut say);
        let report = supervisor::run(&specs, deadline, Duration::from_secs(2), &mut session);
        drop(end_following);
        let followed = following.and_then(|f| f.join().ok());
        session.bar.finish();
        let restarts: Vec<_> = session
            .restarts
            .iter()
            .filter(|r| r.restarted())
            .map(|r| r.note())
            .collect();
        let loop_at = session.recorder_died.unwrap_or(session.loop_step);
        (
            report,
            std::mem::take(&mut session.hung_notes),
            restarts,
            loop_at,
            std::mem::take(&mut session.read),
            followed,
        )
    });
    // the summary and the report are not the loop's: back to every CPU
    drop(moved);
    let removed = dom.remove_all();
    tracing::debug!(removed, "domain resources removed");
    let report = report?;
    let wall = t0.elapsed().as_secs_f64();
    if opts.live.is_some()
        && let Some(line) = viewer_line(&rd)
    {
        say(&line);
    }
    // the recorder's log, read once: while it grew, or now
    let (mut log, compactor) = match followed {
        Some(Followed {
            contents: Ok(c),
            compactor,
        }) => (Some(Ok(c)), compactor),
        other => {
            // a compaction begun on a log that is not whole goes first
            drop(other);
            match primary {
                true => (Some(atitude_runtime::log::read(&rd.log())), None),
                false => (None, None),
            }
        }
    };
    // a log the recorder did not finish (it died, or the run was stopped):
    // repaired, and where it ends said
    let unfinished = log.take_if(|l| l.as_ref().is_ok_and(|c| c.tail.is_some()));
    let (log_end, logged_records) = match unfinished {
        Some(Ok(contents)) => repair(graph, sc, &rd, loop_at, contents, &mut say).unzip(),
        _ => (None, None),
    };
    // a run that went well has a finished log, compacted with the rest
    let ended_badly = report.interrupted || report.first_failure.is_some() || report.timed_out;
    if ended_badly && primary {
        let (outcome, role) = match &report.first_failure {
            _ if report.interrupted => ("interrupted", None),
            Some((role, _)) => ("failed", Some(role.as_str())),
            None => ("timed out", None),
        };
        // what the log holds, as after a run that went well, so that
        // `atitude report` works on the folder; then how the run ended (a
        // full disk may refuse either: the run's own error comes first)
        let repaired = log_end.as_ref().filter(|e| e.repaired.is_some());
        let logged = match repaired.zip(logged_records.as_ref()) {
            Some((end, records)) => match logged_outputs(sc, &rd, end, records) {
                Ok(()) => true,
                Err(e) => {
                    say(&format!(
                        "warning: no trajectory or summary of what was logged: {e:#}"
                    ));
                    false
                }
            },
            None => false,
        };
        if let Err(e) = write_ended_summary(&rd, outcome, role, log_end.as_ref(), logged) {
            say(&format!("warning: {e:#}"));
        }
    }
    if report.interrupted {
        return Ok(Outcome::Interrupted);
    }
    if let Some((role, e)) = &report.first_failure {
        return Ok(Outcome::Failed {
            role: role.clone(),
            message: failure(
                graph,
                &rd,
                &report,
                (role, e),
                &hung_notes,
                opts.host,
                Sinks {
                    read: &read,
                    lag: (sc.clock == Clock::Lockstep)
                        .then(|| sc.runtime.recorder_lag_periods * sc.ctl_steps()),
                },
            ),
        });
    }
    if report.timed_out {
        return Ok(Outcome::TimedOut);
    }
    if !primary {
        return Ok(Outcome::Served {
            host: opts.host.unwrap_or_default().to_string(),
            processes: specs.len(),
            wall_s: wall,
        });
    }
    let finished = outputs(
        graph,
        sc,
        &rd,
        &report,
        &restarts,
        extra,
        opts.report,
        (log, compactor),
        &mut say,
    )?;
    say(&format!(
        "{} processes, {} messages logged, {:.2} s wall ({:.0} simulated s per wall s)",
        specs.len(),
        finished.logged,
        wall,
        sc.duration_s / wall
    ));
    Ok(Outcome::Ok(Box::new(finished)))
}

/// Where the flight log of a run that did not end well stops, and where
/// the loop was (`summary.json` `flight_log`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct LogEnd {
    /// The newest step of the loop's clock the launcher saw (when the
    /// recorder ended, if it did), and its simulated time.
    pub loop_step: u64,
    pub loop_t_s: f64,
    /// The last step with a truth message in the log, and its time.
    pub logged_step: Option<u64>,
    pub logged_t_s: Option<f64>,
    /// Simulated time the log lacks: from the last logged truth to the
    /// loop's clock.
    pub lost_s: f64,
    /// Messages in the log.
    pub messages: usize,
    /// Why it stops, and where (the first byte of a damaged record, or
    /// the end of the file).
    pub why: String,
    pub at_byte: u64,
    pub whole_records: u64,
    /// The repaired file (summary, index, footer), and the cut original.
    pub repaired: Option<std::path::PathBuf>,
    pub cut: Option<std::path::PathBuf>,
}

/// A log the recorder did not finish (it lacks its footer): the cut file
/// moved to `flight.cut.mcap`, and `flight.mcap` written again from what it
/// holds with summary, index and footer (and the viewers' channels), as
/// `mcap recover` would. Says where the loop was and where the log ends;
/// the records it holds beside. None if the log is whole or absent.
fn repair(
    graph: &Graph,
    sc: &Scenario,
    rd: &RunDir,
    loop_step: u64,
    contents: LogContents,
    say: &mut dyn FnMut(&str),
) -> Option<(LogEnd, Vec<Record>)> {
    let tail = contents.tail.clone()?;
    let step_s = atitude_model::ns_to_s(sc.params().base_step_ns());
    let logged_step = atitude_runtime::log::messages::<atitude_msgs::Truth>(&contents.records)
        .map(|t| t.header.step)
        .max();
    let logged_t_s = logged_step.map(|k| k as f64 * step_s);
    let loop_step = loop_step.max(logged_step.unwrap_or(0));
    let loop_t_s = loop_step as f64 * step_s;
    let lost_s = loop_t_s - logged_t_s.unwrap_or(0.0);
    say(&format!(
        "flight log: not finished by the recorder: {tail}; it holds {} messages, the truth up to {}; the loop was at t = {loop_t_s:.1} s (step {loop_step}): {lost_s:.1} s of simulated time not logged",
        contents.records.len(),
        match (logged_t_s, logged_step) {
            (Some(t), Some(k)) => format!("t = {t:.1} s (step {k})"),
            _ => "no step".into(),
        },
    ));
    let mut end = LogEnd {
        loop_step,
        loop_t_s,
        logged_step,
        logged_t_s,
        lost_s,
        messages: contents.records.len(),
        why: tail.why.clone(),
        at_byte: tail.at_byte,
        whole_records: tail.whole_records,
        repaired: None,
        cut: None,
    };
    let (log, cut) = (rd.log(), rd.cut_log());
    match atitude_runtime::log::repair(&log, &cut, graph, sc.ctl_steps(), &contents) {
        Ok(()) => {
            say(&format!(
                "flight log repaired: {} (summary, index, footer; every whole record); the cut original: {}",
                log.display(),
                cut.display()
            ));
            end.repaired = Some(log);
            end.cut = Some(cut);
        }
        Err(e) => say(&format!(
            "warning: the log was not repaired: {}",
            atitude_runtime::exit::chain(&e)
        )),
    }
    Some((end, contents.records))
}

/// `trajectory.csv` and `summary.{txt,json}` of what a repaired log holds
/// (`records`, the steps up to the cut), as [`outputs`] writes them after
/// a run that went well.
fn logged_outputs(
    sc: &Scenario,
    rd: &RunDir,
    log_end: &LogEnd,
    records: &[Record],
) -> anyhow::Result<()> {
    // the run as far as the log goes: its last truth is its last step, and
    // the streams' last steps differ by what was in flight (lenient: such
    // steps are left out)
    let mut cut = sc.clone();
    cut.duration_s = log_end.logged_t_s.unwrap_or(0.0);
    runlog::outputs(&cut, Some(&rd.dir), |obs| {
        runlog::replay(records, cut.n_steps(), true, obs)?;
        Ok(())
    })?;
    Ok(())
}

/// `summary.json` of a run that did not end well: how it ended, and where
/// its flight log stops; beside the summary of what was logged, if
/// [`logged_outputs`] wrote one just now (`logged`).
fn write_ended_summary(
    rd: &RunDir,
    outcome: &str,
    role: Option<&str>,
    log_end: Option<&LogEnd>,
    logged: bool,
) -> anyhow::Result<()> {
    let path = rd.dir.join("summary.json");
    let mut v = logged
        .then(|| fs::read_to_string(&path).ok())
        .flatten()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .filter(serde_json::Value::is_object)
        .unwrap_or_else(|| serde_json::json!({}));
    v["outcome"] = outcome.into();
    v["failed_role"] = role.into();
    v["flight_log"] = serde_json::to_value(log_end)?;
    if logged && let Some(e) = log_end {
        use std::io::Write as _;
        let txt = rd.dir.join("summary.txt");
        let mut f = fs::OpenOptions::new()
            .append(true)
            .open(&txt)
            .with_context(|| format!("writing {}", txt.display()))?;
        writeln!(
            f,
            "the run {outcome}{}: this summary covers what its flight log holds, to t = {:.1} s; the loop was at t = {:.1} s",
            role.map(|r| format!(" (`{r}`)")).unwrap_or_default(),
            e.logged_t_s.unwrap_or(0.0),
            e.loop_t_s
        )
        .with_context(|| format!("writing {}", txt.display()))?;
    }
    fs::write(&path, serde_json::to_string_pretty(&v)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

/// What the live viewer said it did (its `viewer.json`), in one line.
fn viewer_line(rd: &RunDir) -> Option<String> {
    let text = fs::read_to_string(rd.viewer_stats()).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let sum = |key: &str| -> u64 {
        v["channels"]
            .as_array()
            .map(|cs| cs.iter().filter_map(|c| c[key].as_u64()).sum())
            .unwrap_or(0)
    };
    let lost: u64 = v["lost_before_the_viewer"]
        .as_object()
        .map(|m| m.values().filter_map(|x| x.as_u64()).sum())
        .unwrap_or(0);
    Some(format!(
        "live view: {} client(s), {} messages sent, {} held back over the rate limit, {lost} lost before the viewer read them ({})",
        v["clients_total"].as_u64().unwrap_or(0),
        sum("sent"),
        sum("over_rate"),
        rd.viewer_stats().display()
    ))
}

/// The summary, trajectory and latency of a finished run, from the
/// recorder's log, and with `make_report` its report; and the number of
/// messages logged. The log's compaction runs beside all of it, on the
/// other core.
fn outputs(
    graph: &Graph,
    sc: &Scenario,
    rd: &RunDir,
    report: &Report,
    restarts: &[runlog::Restart],
    extra: &mut dyn Observer,
    make_report: bool,
    (log, compactor): (Option<Result<LogContents, LogError>>, Option<Compacting>),
    say: &mut dyn FnMut(&str),
) -> anyhow::Result<Finished> {
    let realtime = sc.clock == Clock::Realtime;
    let t0 = Instant::now();
    // the log as the run read it (a repaired one is read again)
    let contents = match log {
        Some(l) => l?,
        None => atitude_runtime::log::read(&rd.log())?,
    };
    tracing::debug!(s = t0.elapsed().as_secs_f64(), "log read");
    if let Some(t) = &contents.tail {
        say(&format!("warning: {}: {t}", rd.log().display()));
    }
    let mut left_out = 0;
    let (compacted, done) = std::thread::scope(|s| {
        // the recorder's log compressed, with the derived channels for
        // viewers (the rest of it, if that began while the log grew)
        let compacting = s.spawn(|| {
            let t = Instant::now();
            let r = match compactor {
                Some(Ok(mut c)) => c
                    .append(&contents.records)
                    .and_then(|()| c.finish(&contents.recorded)),
                _ => atitude_runtime::log::compact(&rd.log(), graph, sc.ctl_steps(), &contents),
            };
            tracing::debug!(s = t.elapsed().as_secs_f64(), "log compacted");
            r
        });
        let done = (|| -> anyhow::Result<_> {
            let t = Instant::now();
            let summary = runlog::outputs(sc, Some(&rd.dir), |obs| {
                left_out = runlog::replay(
                    &contents.records,
                    sc.n_steps(),
                    realtime,
                    &mut runlog::Tee(obs, extra),
                )?;
                Ok(())
            })?;
            tracing::debug!(s = t.elapsed().as_secs_f64(), "summary and trajectory");
            let t = Instant::now();
            let latency = atitude_analysis::latency::of_run(sc, &contents.records);
            tracing::debug!(s = t.elapsed().as_secs_f64(), "latency");
            runlog::write_summary(&rd.dir, sc, &summary, Some(&latency), restarts)?;
            let t = Instant::now();
            let files = make_report.then(|| {
                atitude_analysis::report::report_with(&rd.dir, Some(&latency))
                    .map_err(|e| format!("{e:#}"))
            });
            tracing::debug!(s = t.elapsed().as_secs_f64(), "report");
            Ok((summary, latency, files))
        })();
        (compacting.join(), done)
    });
    let (summary, latency, report_files) = done?;
    match compacted {
        Ok(Ok(())) => {}
        // the recorder's log is whole and readable: only smaller and
        // without the viewers' channels is lost
        Ok(Err(e)) => say(&format!(
            "warning: the log was not compacted, it stays as the recorder wrote it: {}",
            atitude_runtime::exit::chain(&e)
        )),
        Err(_) => say("warning: compacting the log panicked; it stays as the recorder wrote it"),
    }
    if left_out > 0 {
        say(&format!(
            "{left_out} of {} steps lack a truth, gyro or estimate message in the log (a role was down): left out of the summary and trajectory",
            sc.n_steps() + 1
        ));
    }
    if !report.restarts.is_empty() {
        let list: Vec<String> = report
            .restarts
            .iter()
            .map(|(r, e)| format!("{r} ({e})"))
            .collect();
        say(&format!(
            "{} restart(s): {}",
            report.restarts.len(),
            list.join(", ")
        ));
    }
    Ok(Finished {
        summary,
        latency,
        report: report_files,
        logged: contents.records.len(),
    })
}

/// The recorder's log as [`follow`] read it while it grew: its contents
/// if it is whole, and its compaction so far.
struct Followed {
    contents: Result<LogContents, String>,
    compactor: Option<Compacting>,
}

/// A compaction begun while the log grew, or why it stopped.
type Compacting = Result<Compactor, atitude_runtime::log::WriteError>;

/// Whether to read and compact the log while the loop runs ([`follow`]):
/// when that takes no CPU from the loop. A realtime loop leaves the CPUs
/// idle between its ticks; a lockstep loop of `processes` spinning
/// processes keeps every core of a small machine busy, and there reading
/// beside it slows it more than it saves after it (docs/runtime.md §16):
/// only with a core to spare, and when this loop runs `alone` (not beside
/// others of a campaign).
fn follow_live(sc: &Scenario, processes: usize, alone: bool) -> bool {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    sc.clock == Clock::Realtime || (alone && cores > processes)
}

/// Sets its flag when dropped (the end of the run, for [`follow`]).
struct SetOnDrop<'a>(&'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

/// How often [`follow`] reads what the recorder has appended.
const FOLLOW_EVERY: Duration = Duration::from_millis(10);

/// Read the recorder's log while the loop runs, and compact it as it grows
/// ([`Compactor`]), until `ended` (every process has exited); then read
/// the rest. What follows the run then neither reads the log again nor
/// compacts all of it.
fn follow(graph: &Graph, sc: &Scenario, rd: &RunDir, ended: &AtomicBool) -> Followed {
    let mut f = Follower::new(&rd.log());
    let mut compactor: Option<Compacting> = None;
    loop {
        let end = ended.load(Ordering::Acquire);
        f.poll(end);
        if compactor.is_none() && !f.metadata().is_empty() {
            compactor = Some(Compactor::new(
                &rd.log(),
                graph,
                sc.ctl_steps(),
                f.metadata().clone(),
            ));
        }
        if let Some(Ok(c)) = &mut compactor
            && let Err(e) = c.append(f.records())
        {
            compactor = Some(Err(e));
        }
        if end {
            break;
        }
        std::thread::sleep(FOLLOW_EVERY);
    }
    Followed {
        contents: f.finish(),
        compactor,
    }
}

/// What to tell a user whose run failed: the role, how, its last error
/// line, why the launcher killed it, where the loop stalled, the logs.
fn failure(
    graph: &Graph,
    rd: &RunDir,
    report: &Report,
    (role, e): (&str, &Exit),
    hung_notes: &[(String, String)],
    host: Option<&str>,
    sinks: Sinks<'_>,
) -> String {
    let detail = last_error(&rd.process_log(role)).unwrap_or_default();
    let mut message = match host {
        // each host has a bridge: say whose
        Some(h) if role == BRIDGE.name => format!("role `{role}` of host `{h}` failed: {e}"),
        _ => format!("role `{role}` failed: {e}"),
    };
    if !detail.is_empty() {
        message += &format!("\n  {detail}");
    }
    if let Some((_, why)) = hung_notes.iter().rev().find(|(r, _)| r == role) {
        message += &format!("\n  {why}; the launcher killed it");
    }
    if let Some(stall) = stalled(graph, rd, &report.exits, role)
        .or_else(|| sink_stalled(graph, rd, &report.exits, role, &sinks))
    {
        message += &format!("\n  {stall}");
    }
    message += &format!("\n  process logs: {}", rd.logs().display());
    message
}

/// How far the roles that publish no stream had read ([`Session::read`]),
/// and the lag the lockstep clock allows them (`None` in realtime, where
/// nobody waits for them).
struct Sinks<'a> {
    read: &'a std::collections::BTreeMap<String, u64>,
    lag: Option<u64>,
}

/// Where the lockstep loop stalled when no stream lags (every stream stops
/// at the same step): at a role that publishes no stream, still running,
/// that had read less than the clock waits for.
fn sink_stalled(
    graph: &Graph,
    rd: &RunDir,
    exits: &[(String, Exit)],
    failed: &str,
    sinks: &Sinks<'_>,
) -> Option<String> {
    let lag = sinks.lag?;
    let contents = atitude_runtime::log::read(&rd.log()).ok()?;
    let truth = contents
        .records
        .iter()
        .filter(|r| r.topic == atitude_msgs::TopicId::Truth)
        .map(|r| Record::header(r).step)
        .max()?;
    graph.sinks().find_map(|s| {
        let alive = exits
            .iter()
            .any(|(r, e)| r == s.name && matches!(e, Exit::Stopped(_)));
        let read = sinks.read.get(s.name).copied();
        let behind = read.is_none_or(|r| r + lag < truth);
        (alive && s.name != failed && behind && truth >= lag).then(|| {
            let had = read.map_or("nothing".to_string(), |r| format!("to step {r}"));
            format!(
                "the loop stalled at `{}`: it was still running but had read {had} (its `{}`), and the lockstep loop waits for it at step {truth} (it had stopped answering)",
                s.name,
                atitude_msgs::TopicId::Consumed
            )
        })
    })
}

/// The last error line of a process log.
fn last_error(path: &Path) -> Option<String> {
    let text = fs::read_to_string(path).ok()?;
    text.lines()
        .rev()
        .find(|l| l.contains("error"))
        .map(|l| l.trim().to_string())
}

/// Where the loop stalled, from the recorder's log: the stream (a role's
/// output at every base step) whose last logged step is the earliest, the
/// most upstream one on a tie, if its publisher was still running when the
/// run was stopped and is not the role that failed. That publisher had
/// stopped answering.
fn stalled(graph: &Graph, rd: &RunDir, exits: &[(String, Exit)], failed: &str) -> Option<String> {
    // the log is the recorder's: when the recorder failed, where it stops
    // says where the recorder stopped, not where the loop did, unless it
    // only timed out waiting for a topic (then it had logged everything
    // until the loop stalled, and written it out once the loop went idle);
    // and a failed viewer stopped a loop that was running well
    let kind = graph.role(failed).map(|r| r.kind);
    let recorder_waited = kind == Some(Kind::Recorder)
        && last_error(&rd.process_log(failed)).is_some_and(|l| l.contains("no message on topic"));
    if matches!(kind, Some(Kind::Recorder | Kind::Viewer)) && !recorder_waited {
        return None;
    }
    let contents = atitude_runtime::log::read(&rd.log()).ok()?;
    // commands come once per control period: compare the streams only
    let streams: Vec<_> = watched(graph)
        .into_iter()
        .filter(|w| w.stride == Stride::Base && w.topic.spec().rate == Rate::Step)
        .collect();
    let mut last: Vec<Option<u64>> = vec![None; streams.len()];
    for r in &contents.records {
        if let Some(i) = streams.iter().position(|w| w.topic == r.topic) {
            let k = Record::header(r).step;
            last[i] = Some(last[i].map_or(k, |l: u64| l.max(k)));
        }
    }
    let (i, k) = last
        .iter()
        .enumerate()
        .filter_map(|(i, l)| l.map(|k| (i, k)))
        .min_by_key(|&(i, k)| (k, i))?;
    let (topic, role) = (streams[i].topic, streams[i].role);
    let alive = exits
        .iter()
        .any(|(r, e)| r == role && matches!(e, Exit::Stopped(_)));
    (alive && role != failed && last.iter().flatten().any(|&l| l > k)).then(|| {
        format!(
            "the loop stalled at `{role}`: it was still running but published nothing on `{topic}` after step {k} (it had stopped answering)"
        )
    })
}
