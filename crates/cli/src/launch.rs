//! `atitude run`: the multi-process loop. Starts every role of the scenario
//! in a fresh iceoryx2 domain, supervises them, stops them all on the first
//! failure or on Ctrl-C, removes the domain's shared memory, and writes the
//! run folder (the recorder's log, each process's log, the same summary and
//! trajectory as `atitude sim`).

use std::fs;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use atitude_runtime::domain::{self, DOMAIN_ENV, Domain};
use atitude_runtime::supervisor::{self, Event, Exit, Poll, Spec};
use atitude_sim::Scenario;
use atitude_sim::harness::Observer;
use atitude_sim::scenario::{OnFailure, ROLES};
use atitude_sim::summary::Summary;

use crate::latency::LatencyReport;

/// Exit code when role `i` of [`ROLES`] failed: 3 + i; 10 when the bridge
/// of a multi-host run failed.
pub fn role_exit_code(role: &str) -> u8 {
    match ROLES.iter().position(|r| *r == role) {
        Some(i) => 3 + i as u8,
        None if role == "bridge" => 10,
        None => 1,
    }
}

/// How a run ended.
pub enum Outcome {
    /// Every process exited 0; the outputs are written.
    Ok(Box<(Summary, LatencyReport)>),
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

/// The folder of a run and its files.
pub struct RunDir {
    pub dir: PathBuf,
}

impl RunDir {
    pub fn log(&self) -> PathBuf {
        self.dir.join("record.log")
    }
    pub fn scenario(&self) -> PathBuf {
        self.dir.join("scenario.toml")
    }
    pub fn process_log(&self, role: &str) -> PathBuf {
        self.dir.join("logs").join(format!("{role}.log"))
    }
    /// Every line the launcher said during the run (exits, restarts,
    /// injected faults, cleanups), as it said them.
    pub fn events(&self) -> PathBuf {
        self.dir.join("events.log")
    }
}

/// The scenario as the processes will read it: overrides applied, every
/// path absolute.
pub fn resolved(sc: &Scenario) -> anyhow::Result<String> {
    let mut sc = sc.clone();
    if let Some(ol) = &mut sc.open_loop {
        ol.torque_profile = absolute(&sc.base_dir, &ol.torque_profile);
    }
    for role in sc.roles.values_mut() {
        if let Some(exe) = &role.exec
            && exe.components().count() > 1
        {
            role.exec = Some(absolute(&sc.base_dir, exe));
        }
    }
    toml::to_string(&sc).context("serialising the resolved scenario")
}

fn absolute(base: &Path, p: &Path) -> PathBuf {
    let joined = if p.is_absolute() {
        p.to_owned()
    } else {
        base.join(p)
    };
    joined.canonicalize().unwrap_or(joined)
}

/// The executable that plays `role`: the scenario's, else `atitude-<role>`
/// next to this program.
fn executable(sc: &Scenario, role: &str) -> anyhow::Result<PathBuf> {
    if let Some(exe) = sc.roles.get(role).and_then(|r| r.exec.clone()) {
        return Ok(if exe.components().count() > 1 {
            absolute(&sc.base_dir, &exe)
        } else {
            exe
        });
    }
    let me = std::env::current_exe().context("locating the atitude executable")?;
    let dir = me.parent().context("atitude has no parent directory")?;
    // `cargo test` puts the test binary in deps/; the programs are one up
    let candidates = [
        dir.join(format!("atitude-{role}")),
        dir.join("..").join(format!("atitude-{role}")),
    ];
    candidates
        .iter()
        .find(|p| p.exists())
        .cloned()
        .with_context(|| {
            format!(
                "role `{role}`: {} not found (build with `cargo build --release`)",
                candidates[0].display()
            )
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

/// Run the loop of `sc` into `dir`; `say` receives one line per event.
/// In a multi-host scenario `host` names the host this is: only its roles
/// and its bridge run here.
pub fn run(
    sc: &Scenario,
    dir: &Path,
    host: Option<&str>,
    say: impl FnMut(&str),
) -> anyhow::Result<Outcome> {
    run_observed(sc, dir, host, true, &mut (), say)
}

/// The roles `host` runs (every role on one host), or why `host` is wrong.
pub fn roles_here(sc: &Scenario, host: Option<&str>) -> Result<Vec<&'static str>, String> {
    let names = || sc.hosts.keys().cloned().collect::<Vec<_>>().join(", ");
    match host {
        None if sc.hosts.is_empty() => Ok(ROLES.to_vec()),
        None => Err(format!(
            "the scenario spans hosts ({}): on each machine run `atitude run SCENARIO --host NAME` (docs/multihost.md)",
            names()
        )),
        Some(h) if sc.hosts.is_empty() => Err(format!(
            "--host {h}: the scenario has no [hosts] section, it runs on one host"
        )),
        Some(h) if !sc.hosts.contains_key(h) => Err(format!(
            "--host {h}: the scenario has no [hosts.{h}] (hosts: {})",
            names()
        )),
        Some(h) => Ok(ROLES
            .iter()
            .copied()
            .filter(|r| sc.host_of(r) == Some(h))
            .collect()),
    }
}

/// `runtime.cpus` ([`check_cpus`]), then `runtime.realtime_priority`:
/// whether this process may give the roles of this host their `SCHED_FIFO`
/// priorities, tried on a scratch thread, so
/// that a refusal is one message before anything starts rather than one per
/// role. Every role checks again when it applies its own.
pub fn check_scheduling(sc: &Scenario, here: &[&str]) -> Result<(), String> {
    if runs_loop_roles(here) {
        check_cpus(sc)?;
    }
    let Some(top) = here.iter().filter_map(|r| sc.role_priority(r)).max() else {
        return Ok(());
    };
    let tried =
        std::thread::spawn(move || atitude_runtime::sched::fifo(top).map_err(|e| e.to_string()))
            .join()
            .map_err(|_| "runtime.realtime_priority: the probe thread panicked".to_string())?;
    tried.map_err(|e| {
        format!(
            "runtime.realtime_priority = {}: {e}; without the key the loop runs at the default policy",
            sc.runtime.realtime_priority.unwrap_or(top)
        )
    })
}

/// The CPUs of `role` under `runtime.cpus`: the loop's roles and the
/// bridge (across hosts it carries the loop's messages) on the CPUs named;
/// the recorder on `off_loop`, the launcher's other CPUs.
pub fn role_cpus(sc: &Scenario, role: &str, off_loop: Option<&[usize]>) -> Option<Vec<usize>> {
    match role {
        "recorder" => off_loop.map(<[usize]>::to_vec),
        _ => sc.runtime.cpus.clone(),
    }
}

/// Whether `here` (the roles of this host) holds one of the loop's roles,
/// the ones `runtime.cpus` pins.
fn runs_loop_roles(here: &[&str]) -> bool {
    here.iter().any(|r| *r != "recorder")
}

/// Under `runtime.cpus`: the CPUs the launcher may use that the loop's
/// roles do not, where the launcher and the recorder go, so that nothing
/// but the loop competes for the loop's CPUs. `None` without the key, on a
/// host without loop roles, or when there are no others.
pub fn off_loop_cpus(sc: &Scenario, here: &[&str]) -> Option<Vec<usize>> {
    let loop_cpus = sc.runtime.cpus.as_ref().filter(|_| runs_loop_roles(here))?;
    let others: Vec<usize> = atitude_runtime::sched::allowed_cpus()
        .ok()?
        .into_iter()
        .filter(|c| !loop_cpus.contains(c))
        .collect();
    (!others.is_empty()).then_some(others)
}

/// The calling thread moved to other CPUs for as long as this lives, then
/// back.
struct Moved(Vec<usize>);

impl Moved {
    fn to(cpus: &[usize]) -> Option<Self> {
        use atitude_runtime::sched::{allowed_cpus, pin_this_thread};
        let before = allowed_cpus().ok()?;
        pin_this_thread(cpus).ok()?;
        Some(Self(before))
    }
}

impl Drop for Moved {
    fn drop(&mut self) {
        let _ = atitude_runtime::sched::pin_this_thread(&self.0);
    }
}

/// `runtime.cpus`: whether a process here may run on every CPU named,
/// tried on a scratch thread (the kernel keeps only the CPUs that exist
/// and the cgroup allows, so the probe compares what it got), so that a
/// wrong number is one message before anything starts. The launcher's own
/// CPUs do not limit the roles' (`taskset -c 1 atitude run` with
/// `cpus = [0]` is fine).
pub fn check_cpus(sc: &Scenario) -> Result<(), String> {
    use atitude_runtime::sched::{CpuSet, allowed_cpus, cpu_list, set_affinity_raw};
    let Some(want) = sc.runtime.cpus.clone() else {
        return Ok(());
    };
    let Some(set) = CpuSet::of(&want) else {
        return Err(format!(
            "runtime.cpus = {want:?}: CPU numbers must be below {} here",
            atitude_runtime::sched::MAX_CPUS
        ));
    };
    let got = std::thread::spawn(move || {
        set_affinity_raw(&set)?;
        allowed_cpus()
    })
    .join()
    .map_err(|_| "runtime.cpus: the probe thread panicked".to_string())?;
    let missing: Vec<usize> = match &got {
        Ok(got) => want.iter().copied().filter(|c| !got.contains(c)).collect(),
        Err(_) => want.clone(),
    };
    if missing.is_empty() {
        return Ok(());
    }
    let here = std::fs::read_to_string("/sys/devices/system/cpu/online")
        .map(|s| format!("; the machine's online CPUs are {}", s.trim()))
        .unwrap_or_default();
    Err(format!(
        "runtime.cpus = {want:?}: CPU {} cannot run a process here{here}{}",
        cpu_list(&missing),
        got.err().map(|e| format!(" ({e})")).unwrap_or_default()
    ))
}

/// [`run`], with or without the progress bar, and with one more observer
/// fed from the log (a campaign's statistics).
pub fn run_observed(
    sc: &Scenario,
    dir: &Path,
    host: Option<&str>,
    progress: bool,
    extra: &mut dyn Observer,
    mut say_out: impl FnMut(&str),
) -> anyhow::Result<Outcome> {
    let rd = RunDir {
        dir: dir.to_owned(),
    };
    fs::create_dir_all(rd.dir.join("logs"))
        .with_context(|| format!("creating {}", rd.dir.display()))?;
    // every event line also goes to events.log, written as it happens
    let mut events_file = fs::File::create(rd.events())
        .with_context(|| format!("creating {}", rd.events().display()))?;
    let mut say = |line: &str| {
        use std::io::Write as _;
        let _ = writeln!(events_file, "{line}");
        say_out(line);
    };
    fs::write(rd.scenario(), resolved(sc)?)
        .with_context(|| format!("writing {}", rd.scenario().display()))?;
    for d in domain::clean_stale(false) {
        say(&format!(
            "removed stale iceoryx2 resources of an earlier run (domain {})",
            d.name()
        ));
    }
    let here = roles_here(sc, host).map_err(|e| anyhow::anyhow!(e))?;
    let primary = here.contains(&"plant");
    let off_loop = off_loop_cpus(sc, &here);
    // the launcher's own thread (its taps, its reaper threads) off the
    // loop's CPUs too, until the processes are gone
    let moved = off_loop.as_deref().and_then(Moved::to);
    let dom = Domain::unique();
    let scenario_arg = rd.scenario().to_string_lossy().into_owned();
    let mut specs = Vec::new();
    for role in here.iter().copied() {
        let exe = executable(sc, role)?;
        let mut args: Vec<String> = sc
            .roles
            .get(role)
            .map(|r| r.args.clone())
            .unwrap_or_default();
        args.extend([
            "--scenario".into(),
            scenario_arg.clone(),
            "--domain".into(),
            dom.name().into(),
        ]);
        if role == "recorder" {
            args.extend(["--log".into(), rd.log().to_string_lossy().into_owned()]);
        }
        let max_restarts = sc
            .roles
            .get(role)
            .filter(|r| r.on_failure == OnFailure::Restart)
            .map_or(0, |r| r.max_restarts);
        specs.push(Spec {
            role: role.to_string(),
            exe,
            args,
            env: vec![(DOMAIN_ENV.into(), dom.name().into())],
            log: rd.process_log(role),
            max_restarts,
            fifo_priority: sc.role_priority(role),
            cpus: role_cpus(sc, role, off_loop.as_deref()),
        });
    }
    if let Some(h) = host {
        let c = sc.crossing(h);
        let list = |v: &[&str]| {
            v.iter()
                .map(|t| crate::app::short_topic(t))
                .collect::<Vec<_>>()
                .join(", ")
        };
        say(&format!(
            "host `{h}` runs {}; its bridge (Zenoh key `{}`) carries out: {}; in: {}",
            here.join(", "),
            sc.bridge_key(),
            list(&c.outbound),
            list(&c.inbound)
        ));
        specs.push(Spec {
            role: "bridge".into(),
            exe: executable(sc, "bridge")?,
            args: vec![
                "--scenario".into(),
                scenario_arg.clone(),
                "--domain".into(),
                dom.name().into(),
                "--host".into(),
                h.into(),
                "--stats".into(),
                rd.dir
                    .join("logs")
                    .join("bridge-latency.json")
                    .to_string_lossy()
                    .into_owned(),
            ],
            env: vec![(DOMAIN_ENV.into(), dom.name().into())],
            log: rd.process_log("bridge"),
            max_restarts: 0,
            fifo_priority: None,
            cpus: role_cpus(sc, "bridge", off_loop.as_deref()),
        });
    }
    // install the signal handler before anything starts
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    // follow the recorder's progress for the progress bar
    let node = dom.node::<iceoryx2::prelude::ipc::Service>("launcher").ok();
    let mut progress_in = node.as_ref().and_then(|n| {
        atitude_runtime::port::Input::<_, atitude_msgs::Progress>::open(
            n,
            1,
            atitude_runtime::port::Check::Any,
        )
        .ok()
    });
    // realtime: the hang watchdog's view of every stream (nobody waits for
    // anyone there, so a stuck role would otherwise go unnoticed)
    let realtime = sc.clock == atitude_sim::scenario::Clock::Realtime;
    let mut taps: Vec<Box<dyn Tap>> = match (&node, realtime) {
        (Some(n), true) => streams_tapped(n, crate::app::queue_steps(sc)),
        (None, true) => {
            say(
                "warning: the launcher has no iceoryx2 node: no progress bar and no hang watchdog in this run",
            );
            Vec::new()
        }
        _ => Vec::new(),
    };
    let hang_after =
        Duration::from_secs_f64(sc.runtime.timeout_s / 2.0).max(Duration::from_millis(500));
    let (wd, delays) = watchdog_for(sc, hang_after);
    let watchdog = std::cell::RefCell::new(wd);
    // after the first last-of-run message, every role has this long to exit
    // (the delay faults' delays on top); the recorder, which may still be
    // writing and syncing a long log, a minute more
    let exit_within =
        Duration::from_secs_f64(sc.runtime.timeout_s).max(Duration::from_secs(5)) + delays;
    let mut run_ended: Option<Instant> = None;
    let hung_notes = std::cell::RefCell::new(Vec::<(String, String)>::new());
    let bar = crate::progress::Bar::new(sc.n_steps(), sc.duration_s);
    if !progress || !primary {
        bar.hide();
    }
    let t0 = Instant::now();
    let deadline = sc.runtime.run_timeout_s.map(Duration::from_secs_f64);
    // injected kills and hangs: role, time, SIGSTOP rather than SIGKILL
    let mut kills: Vec<(String, f64, bool)> = sc
        .faults
        .iter()
        .filter_map(|f| match f {
            atitude_model::faults::Fault::Kill { role, at_s } => Some((role.clone(), *at_s, false)),
            atitude_model::faults::Fault::Hang { role, at_s } => Some((role.clone(), *at_s, true)),
            _ => None,
        })
        .filter(|(role, _, _)| here.contains(&role.as_str()))
        .collect();
    let mut logged_step = 0u64;
    let mut polls = 0u64;
    let step_s = atitude_model::ns_to_s(sc.params().base_step_ns());
    let events = std::cell::RefCell::new(&mut say);
    let report = supervisor::run(
        &specs,
        deadline,
        Duration::from_secs(2),
        |running| {
            if let Some(p) = progress_in.as_mut() {
                let _ = p.drain();
                let mut last = None;
                while let Some(m) = p.pop() {
                    last = Some(m.header.step);
                }
                if let Some(k) = last {
                    bar.set(k);
                    logged_step = k;
                    if realtime {
                        watchdog.borrow_mut().saw(
                            "atitude/progress",
                            k,
                            false,
                            atitude_runtime::monotonic_ns(),
                            Instant::now(),
                        );
                    }
                }
            }
            if realtime {
                let now = Instant::now();
                let mut w = watchdog.borrow_mut();
                for t in taps.iter_mut() {
                    if let Some((k, ended, t_pub)) = t.newest() {
                        w.saw(t.topic(), k, ended, t_pub, now);
                        if ended {
                            run_ended.get_or_insert(now);
                        }
                    }
                }
                let late = |role: &str| {
                    run_ended.is_some_and(|at| {
                        let extra = if role == "recorder" {
                            Duration::from_secs(60)
                        } else {
                            Duration::ZERO
                        };
                        now.saturating_duration_since(at) > exit_within + extra
                    })
                };
                // a role still running after the end, or one that has stopped
                // answering: say why and kill it
                let stuck = run_ended
                    .and_then(|at| {
                        let role = here.iter().find(|r| running(r) && late(r))?;
                        Some((
                            role.to_string(),
                            format!(
                                "`{role}` did not exit {:.1} s after the run's last step",
                                now.saturating_duration_since(at).as_secs_f64()
                            ),
                        ))
                    })
                    .or_else(|| {
                        w.hung(now, &|r| here.contains(&r) && running(r))
                            .map(|(role, why)| (role.to_string(), why))
                    });
                if let Some((role, why)) = stuck {
                    (events.borrow_mut())(&format!("{why}: killing it"));
                    hung_notes.borrow_mut().push((role.clone(), why));
                    return Poll::Unresponsive(role);
                }
            }
            if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
                return Poll::Interrupt;
            }
            // iceoryx2's dead-node detection, about once a second: a process
            // that died leaves its node behind; remove it, say whose it was
            polls += 1;
            if polls.is_multiple_of(20) {
                report_dead_nodes(&dom, &mut **events.borrow_mut());
            }
            // injected kills and hangs whose time the recorder has logged
            if let Some(i) = kills
                .iter()
                .position(|(_, at, _)| logged_step as f64 * step_s >= *at)
            {
                let (role, at, hang) = kills.remove(i);
                let sig = if hang { "SIGSTOP" } else { "SIGKILL" };
                (events.borrow_mut())(&format!("injected fault: {sig} to `{role}` at t ≥ {at} s"));
                return if hang {
                    Poll::Hang(role)
                } else {
                    Poll::Kill(role)
                };
            }
            Poll::Continue
        },
        |ev| match ev {
            Event::Exited { role, exit } if !exit.ok() => {
                let mut say = events.borrow_mut();
                say(&format!("{role}: {exit}"));
                // its node is dead now: detect it and free its port slots
                // before anything starts again
                report_dead_nodes(&dom, &mut **say);
            }
            Event::Exited { .. } => {}
            Event::Restarted { role, pid, n, max } => {
                watchdog
                    .borrow_mut()
                    .restarted(role, atitude_runtime::monotonic_ns());
                hung_notes.borrow_mut().retain(|(r, _)| r != role);
                (events.borrow_mut())(&format!(
                    "restarting `{role}` (restart {n} of {max}, pid {pid}): it rejoins the running loop"
                ));
            }
        },
    );
    bar.finish();
    drop(taps);
    drop(progress_in);
    drop(node);
    // the summary and the report are not the loop's: back to every CPU
    drop(moved);
    let removed = dom.remove_all();
    tracing::debug!(removed, "domain resources removed");
    let report = report?;
    let wall = t0.elapsed().as_secs_f64();
    if report.interrupted {
        return Ok(Outcome::Interrupted);
    }
    if let Some((role, e)) = &report.first_failure {
        let detail = last_error(&rd.process_log(role)).unwrap_or_default();
        let mut message = format!("role `{role}` failed: {e}");
        if !detail.is_empty() {
            message += &format!("\n  {detail}");
        }
        if let Some((_, why)) = hung_notes.borrow().iter().rev().find(|(r, _)| r == role) {
            message += &format!("\n  {why}; the launcher killed it");
        }
        if let Some(stall) = stalled(&rd, &report.exits, role) {
            message += &format!("\n  {stall}");
        }
        message += &format!("\n  process logs: {}", rd.dir.join("logs").display());
        return Ok(Outcome::Failed {
            role: role.clone(),
            message,
        });
    }
    if report.timed_out {
        return Ok(Outcome::TimedOut);
    }
    if !primary {
        return Ok(Outcome::Served {
            host: host.unwrap_or_default().to_string(),
            processes: specs.len(),
            wall_s: wall,
        });
    }
    let contents = atitude_runtime::log::read(&rd.log())?;
    if let Some((at, why)) = &contents.tail {
        say(&format!(
            "warning: {}: {why} at byte {at}",
            rd.log().display()
        ));
    }
    let mut left_out = 0;
    let summary = crate::runlog::outputs(sc, Some(&rd.dir), |obs| {
        left_out = crate::runlog::replay(
            &contents.records,
            sc.n_steps(),
            realtime,
            &mut crate::runlog::Tee(obs, extra),
        )?;
        Ok(())
    })?;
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
    let latency = latency_of(sc, &contents.records);
    crate::runlog::write_summary(&rd.dir, sc, &summary, Some(&latency))?;
    say(&format!(
        "{} processes, {} messages logged, {:.2} s wall ({:.0} simulated s per wall s)",
        specs.len(),
        contents.records.len(),
        wall,
        sc.duration_s / wall
    ));
    Ok(Outcome::Ok(Box::new((summary, latency))))
}

/// The hang watchdog of a realtime run, with its allowances: a delay
/// fault's delay on its topic, one wall-clock tick for the plant (it owes
/// its next tick from its last), one control period for the controller (it
/// answers only the estimates of its control instants, which a gap in the
/// estimates may skip), and `after` again for the recorder (a batch of a
/// lagging recorder may take that long). Also the sum of the delays (for
/// the end of the run).
fn watchdog_for(sc: &Scenario, after: Duration) -> (crate::watchdog::Watchdog, Duration) {
    let mut wd = crate::watchdog::Watchdog::new(after, sc.ctl_steps());
    let mut all = Duration::ZERO;
    for w in crate::watchdog::WATCHED {
        let delays =
            atitude_model::faults::topic_delays(&sc.faults, crate::app::short_topic(w.topic));
        if let Some(d) = delays.iter().map(|d| d.delay_ns).max() {
            wd.allow(w.topic, Duration::from_nanos(d));
            all += Duration::from_nanos(d);
        }
    }
    let tick = Duration::from_nanos(sc.params().base_step_ns()).div_f64(sc.runtime.pace);
    wd.allow(atitude_msgs::topics::TRUTH.name, tick);
    wd.allow(
        atitude_msgs::topics::COMMAND.name,
        tick * sc.ctl_steps() as u32,
    );
    wd.allow(atitude_msgs::topics::PROGRESS.name, after);
    (wd, all)
}

/// A launcher's subscriber on one stream, for the hang watchdog.
trait Tap {
    fn topic(&self) -> &'static str;
    /// The newest step that arrived since the last call, whether the
    /// last-of-run message was among them, and when the newest was
    /// published (CLOCK_MONOTONIC, ns).
    fn newest(&mut self) -> Option<(u64, bool, u64)>;
}

impl<T: atitude_msgs::Message> Tap
    for atitude_runtime::port::Input<iceoryx2::prelude::ipc::Service, T>
{
    fn topic(&self) -> &'static str {
        T::TOPIC.name
    }

    fn newest(&mut self) -> Option<(u64, bool, u64)> {
        self.drain().ok()?;
        let mut out = None;
        while let Some(m) = self.pop() {
            let h = m.header();
            let ended = out.is_some_and(|(_, e, _)| e) || h.flags & atitude_msgs::FLAG_LAST != 0;
            out = Some((h.step, ended, h.t_pub_mono_ns));
        }
        out
    }
}

/// Subscribers on the loop's streams (those that cannot be opened are left
/// out: the watchdog then does not judge their publishers).
fn streams_tapped(
    node: &iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
    ctl: usize,
) -> Vec<Box<dyn Tap>> {
    use atitude_msgs::{Command, Estimate, Gyro, Horizon, Sun, Truth};
    use atitude_runtime::port::{Check, Input};
    fn tap<T: atitude_msgs::Message>(
        node: &iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
        ctl: usize,
    ) -> Option<Box<dyn Tap>> {
        match Input::<_, T>::open(node, ctl, Check::Any) {
            Ok(i) => Some(Box::new(i)),
            Err(e) => {
                tracing::warn!(topic = T::TOPIC.name, "hang watchdog: not watching: {e}");
                None
            }
        }
    }
    [
        tap::<Truth>(node, ctl),
        tap::<Gyro>(node, ctl),
        tap::<Horizon>(node, ctl),
        tap::<Sun>(node, ctl),
        tap::<Estimate>(node, ctl),
        tap::<Command>(node, ctl),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// Where the loop stalled, from the recorder's log: the topic whose last
/// logged step is the earliest (the most upstream one on a tie), if its
/// publisher was still running when the run was stopped and is not the role
/// that failed. That publisher had stopped answering.
fn stalled(rd: &RunDir, exits: &[(String, Exit)], failed: &str) -> Option<String> {
    let contents = atitude_runtime::log::read(&rd.log()).ok()?;
    let mut last: [Option<u64>; 6] = [None; 6];
    for r in &contents.records {
        let i = match r {
            atitude_runtime::log::Record::Truth(_) => 0,
            atitude_runtime::log::Record::Gyro(_) => 1,
            atitude_runtime::log::Record::Horizon(_) => 2,
            atitude_runtime::log::Record::Sun(_) => 3,
            atitude_runtime::log::Record::Estimate(_) => 4,
            atitude_runtime::log::Record::Command(_) => 5,
            atitude_runtime::log::Record::GyroTruth(_) => continue,
        };
        let k = r.header().step;
        last[i] = Some(last[i].map_or(k, |l: u64| l.max(k)));
    }
    // commands come once per control period: compare the streams only
    let (i, k) = (0..5)
        .filter_map(|i| last[i].map(|k| (i, k)))
        .min_by_key(|&(i, k)| (k, i))?;
    // the watchdog's table lists the streams in the loop's order, with
    // their publishers
    let crate::watchdog::Watched { topic, role, .. } = crate::watchdog::WATCHED[i];
    let alive = exits
        .iter()
        .any(|(r, e)| r == role && matches!(e, Exit::Stopped(_)));
    (alive && role != failed && last.iter().take(5).flatten().any(|&l| l > k)).then(|| {
        format!(
            "the loop stalled at `{role}`: it was still running but published nothing on `{topic}` after step {k} (it had stopped answering)"
        )
    })
}

/// iceoryx2's dead-node detection over the run's domain: remove the nodes
/// of processes that are gone, one line each.
fn report_dead_nodes(dom: &Domain, say: &mut dyn FnMut(&str)) {
    for d in dom.remove_dead_nodes::<iceoryx2::prelude::ipc::Service>() {
        if d.name.is_empty() {
            // a node whose details cannot be read (its process was still
            // creating or tearing it down): nothing to name; the next look,
            // or the run's end, takes what is left
            tracing::debug!(
                removed = d.removed,
                "iceoryx2: a dead node without readable details"
            );
            continue;
        }
        say(&format!(
            "iceoryx2: node `{}` of dead process {} {}",
            d.name,
            d.pid,
            if d.removed {
                "detected; its stale resources were removed"
            } else {
                "detected; its resources could not be removed yet"
            }
        ));
    }
}

/// The latency report of a run's records.
pub fn latency_of(sc: &Scenario, records: &[atitude_runtime::log::Record]) -> LatencyReport {
    let realtime = sc.clock == atitude_sim::scenario::Clock::Realtime;
    let period = if realtime {
        (sc.params().base_step_ns() as f64 / sc.runtime.pace).round() as u64
    } else {
        0
    };
    crate::latency::LatencyReport {
        realtime_priority: sc.role_priority("plant"),
        ..crate::latency::analyse(records, realtime, period)
    }
}

/// A failed role's exit as a string, for tests.
pub fn describe(e: &Exit) -> String {
    e.to_string()
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::time::Duration;

    /// The allowances of a run: a delay fault names its topic by its short
    /// name; the plant gets one wall tick, the controller one control
    /// period (plus its delay), the recorder `after` again.
    #[test]
    fn the_watchdog_allows_the_delays_a_wall_tick_and_a_control_period() {
        let sc = atitude_sim::scenario::Scenario::parse(
            "clock = \"realtime\"\n[plant]\nrate_hz = 10\n[runtime]\npace = 0.5\n\
             [[faults]]\nkind = \"delay\"\ntopic = \"command\"\ndelay_ms = 1500\nstart_s = 100\nend_s = 200\n\
             [[faults]]\nkind = \"delay\"\ntopic = \"sun\"\ndelay_ms = 250\nstart_s = 100\nend_s = 200\n",
            Path::new("t.toml"),
        )
        .expect("scenario");
        let after = Duration::from_secs(5);
        let (wd, delays) = super::watchdog_for(&sc, after);
        let ms = |t: &str| wd.allowance(t).as_millis();
        // 10 Hz at pace 0.5: a tick is 200 ms of wall time; control every 1 s
        // simulated = 10 ticks = 2 s of wall time
        assert_eq!(ms("atitude/truth"), 200);
        assert_eq!(ms("atitude/command"), 1500 + 2000);
        assert_eq!(ms("atitude/sun"), 250);
        assert_eq!(ms("atitude/gyro"), 0);
        assert_eq!(ms("atitude/progress"), 5000);
        assert_eq!(delays.as_millis(), 1750);
    }
}
