//! Starting, watching and stopping the processes of a run.
//!
//! Each child's stdout and stderr go to its log file. A thread per child
//! waits for its exit and reports it. A child that fails and may be
//! restarted ([`Spec::max_restarts`]) is started again, its log appended
//! to, as long as the run is not ending (no child has finished yet);
//! otherwise the supervisor acts on the first failure (or a Ctrl-C /
//! SIGTERM of its own): SIGTERM to every child still running, then SIGKILL
//! after a grace period, and every child is reaped.

use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How to start one role.
#[derive(Debug, Clone)]
pub struct Spec {
    pub role: String,
    pub exe: PathBuf,
    pub args: Vec<String>,
    pub env: Vec<(String, String)>,
    /// Added to `env` when the process is started again after a failure
    /// (in lockstep, the log it rebuilds its state from).
    pub restart_env: Vec<(String, String)>,
    /// File that receives the child's stdout and stderr.
    pub log: PathBuf,
    /// Restarts allowed after a failure (0: a failure stops the run).
    pub max_restarts: u32,
    /// Start the process at `SCHED_FIFO` with this priority (set between
    /// fork and exec, so a component in any language gets it).
    pub fifo_priority: Option<i32>,
    /// Start the process on these CPUs only (set between fork and exec;
    /// its threads and children inherit it). `None` = wherever allowed.
    pub cpus: Option<Vec<usize>>,
}

/// How one child ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Exit {
    /// Exit code.
    Code(i32),
    /// Killed by a signal.
    Signal(i32),
    /// Stopped by the supervisor (after another failure or an interrupt).
    Stopped(Box<Exit>),
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Exit::Code(c) => write!(f, "exit code {c}"),
            Exit::Signal(s) => write!(f, "killed by signal {s} ({})", signal_name(*s)),
            Exit::Stopped(e) => write!(f, "stopped by the launcher ({e})"),
        }
    }
}

fn signal_name(s: i32) -> &'static str {
    match s {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGSTOP => "SIGSTOP",
        _ => "signal",
    }
}

impl Exit {
    fn of(s: ExitStatus) -> Self {
        use std::os::unix::process::ExitStatusExt;
        match (s.code(), s.signal()) {
            (Some(c), _) => Exit::Code(c),
            (None, Some(sig)) => Exit::Signal(sig),
            _ => Exit::Code(-1),
        }
    }

    /// Success.
    pub fn ok(&self) -> bool {
        *self == Exit::Code(0)
    }
}

/// The result of a supervised run.
#[derive(Debug)]
pub struct Report {
    /// Per role, in start order: how it ended.
    pub exits: Vec<(String, Exit)>,
    /// The first role that failed, and how.
    pub first_failure: Option<(String, Exit)>,
    /// The run was interrupted (Ctrl-C / SIGTERM to the launcher).
    pub interrupted: bool,
    /// The overall deadline passed.
    pub timed_out: bool,
    /// Restarts, in order: the role and how its process had ended.
    pub restarts: Vec<(String, Exit)>,
}

/// Why the processes could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SuperviseError {
    #[error("cannot create log file {path}: {source}")]
    Log {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot start role `{role}` ({exe}): {source}")]
    Spawn {
        role: String,
        exe: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "cannot start role `{role}` at SCHED_FIFO priority {priority} (runtime.realtime_priority): {source}"
    )]
    SpawnFifo {
        role: String,
        priority: i32,
        source: std::io::Error,
    },
    #[error("cannot start role `{role}` on CPUs {cpus} (runtime.cpus): {source}")]
    SpawnCpus {
        role: String,
        cpus: String,
        source: std::io::Error,
    },
    #[error(
        "role `{role}`: runtime.cpus {cpus}: CPU numbers must be below {}",
        atitude_runtime::sched::MAX_CPUS
    )]
    Cpus { role: String, cpus: String },
}

/// A started child, signalled through a pidfd: a signal can reach only
/// that process, never another one given its pid after its reaper thread
/// has waited for it (pid reuse).
struct Proc {
    pid: u32,
    /// `None` where the kernel has no pidfd (before Linux 5.3).
    fd: Option<std::os::fd::OwnedFd>,
}

impl Proc {
    /// Open the pidfd of `child` before anyone can wait for it, while its
    /// pid is certainly still its own (a zombie at worst).
    fn of(child: &Child) -> Self {
        let pid = child.id();
        let fd = rustix::process::Pid::from_raw(pid as i32).and_then(|p| {
            rustix::process::pidfd_open(p, rustix::process::PidfdFlags::empty()).ok()
        });
        Self { pid, fd }
    }

    /// Send `sig` (SIGKILL, SIGTERM or SIGSTOP). A process that has already
    /// ended and been reaped gets nothing (ESRCH), and nor does anyone else.
    fn signal(&self, sig: i32) {
        use rustix::process::Signal;
        let Some(fd) = &self.fd else {
            // SAFETY: kill(2) on our child's pid; without a pidfd this is
            // the best there is (the kernel is older than 5.3).
            unsafe {
                libc::kill(self.pid as i32, sig);
            }
            return;
        };
        let s = match sig {
            libc::SIGKILL => Signal::KILL,
            libc::SIGTERM => Signal::TERM,
            libc::SIGSTOP => Signal::STOP,
            _ => Signal::KILL,
        };
        if let Err(e) = rustix::process::pidfd_send_signal(fd, s) {
            tracing::debug!(
                pid = self.pid,
                sig = signal_name(sig),
                "no signal sent: {e}"
            );
        }
    }
}

/// What the launcher's poll asks of the supervisor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Poll {
    /// Carry on.
    Continue,
    /// Stop the run (Ctrl-C, SIGTERM).
    Interrupt,
    /// Send SIGKILL to this role now (an injected fault).
    Kill(String),
    /// Send SIGSTOP to this role now: it hangs (an injected fault).
    Hang(String),
    /// Send SIGKILL to this role now: it has stopped answering (the
    /// launcher's watchdog). It then fails, and is restarted if its policy
    /// says so.
    Unresponsive(String),
}

/// What the supervisor tells the launcher as the run goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Event<'a> {
    /// A child ended (any way: success, failure, stopped).
    Exited { role: &'a str, exit: &'a Exit },
    /// A failed child was started again: restart `n` of `max`.
    Restarted {
        role: &'a str,
        pid: u32,
        n: u32,
        max: u32,
    },
}

fn spawn(spec: &Spec, append: bool, rejoin: bool) -> Result<Child, SuperviseError> {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .append(append)
        .truncate(!append)
        .open(&spec.log)
        .map_err(|source| SuperviseError::Log {
            path: spec.log.clone(),
            source,
        })?;
    let err = log.try_clone().map_err(|source| SuperviseError::Log {
        path: spec.log.clone(),
        source,
    })?;
    let mut cmd = Command::new(&spec.exe);
    cmd.args(&spec.args)
        .stdin(Stdio::null())
        .stdout(Stdio::from(log))
        .stderr(Stdio::from(err));
    for (k, v) in &spec.env {
        cmd.env(k, v);
    }
    if append && rejoin {
        for (k, v) in &spec.restart_env {
            cmd.env(k, v);
        }
    }
    let cpus =
        match &spec.cpus {
            Some(list) => Some(atitude_runtime::sched::CpuSet::of(list).ok_or_else(|| {
                SuperviseError::Cpus {
                    role: spec.role.clone(),
                    cpus: atitude_runtime::sched::cpu_list(list),
                }
            })?),
            None => None,
        };
    // the CPUs first, so that the process never runs at its realtime
    // priority on the launcher's CPUs
    if let Some(set) = cpus {
        use std::os::unix::process::CommandExt as _;
        // SAFETY: the closure runs between fork and exec and only makes one
        // async-signal-safe system call, allocating nothing (the set was
        // built before the fork).
        unsafe {
            cmd.pre_exec(move || atitude_runtime::sched::set_affinity_raw(&set));
        }
    }
    if let Some(priority) = spec.fifo_priority {
        use std::os::unix::process::CommandExt as _;
        // SAFETY: as above.
        unsafe {
            cmd.pre_exec(move || atitude_runtime::sched::set_fifo_raw(priority));
        }
    }
    cmd.spawn().map_err(|source| match spec.fifo_priority {
        // exec itself does not fail with EPERM for a file we may run, so
        // this is the scheduling call before it
        Some(priority) if source.raw_os_error() == Some(libc::EPERM) => SuperviseError::SpawnFifo {
            role: spec.role.clone(),
            priority,
            source,
        },
        // nor with EINVAL: that is the affinity call, none of the CPUs
        // being online
        _ if spec.cpus.is_some() && source.raw_os_error() == Some(libc::EINVAL) => {
            SuperviseError::SpawnCpus {
                role: spec.role.clone(),
                cpus: atitude_runtime::sched::cpu_list(spec.cpus.as_deref().unwrap_or_default()),
                source,
            }
        }
        _ => SuperviseError::Spawn {
            role: spec.role.clone(),
            exe: spec.exe.clone(),
            source,
        },
    })
}

/// A thread that reaps `child` and reports its status as child `i` (`None`
/// if waiting for it failed, so that every child is reported exactly once).
fn reaper(
    i: usize,
    mut child: Child,
    tx: mpsc::Sender<(usize, Option<ExitStatus>)>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let _ = tx.send((i, child.wait().ok()));
    })
}

/// The wait before restart `n` (1, 2, …) of a role: none for the first, then
/// 100 ms doubling, so that a role that fails as it starts does not use up
/// its restarts at once.
fn backoff(n: u32) -> Duration {
    match n {
        0 | 1 => Duration::ZERO,
        n => Duration::from_millis(100 << (n - 2).min(6)),
    }
}

/// What watches a supervised run: it is polled every
/// [`Watch::poll_every`] (50 ms unless it says otherwise) and hears of
/// every exit and restart.
pub trait Watch {
    /// What to do now (honour Ctrl-C, the injected kills, the hang
    /// watchdog), given a test of whether a role's process is running now
    /// (not exited, not waiting for its restart).
    fn poll(&mut self, running: &dyn Fn(&str) -> bool) -> Poll;
    /// A child exited or was started again.
    fn event(&mut self, ev: Event<'_>);
    /// How soon to poll again.
    fn poll_every(&self) -> Duration {
        POLL_EVERY
    }
    /// Whether a restarted role gets its [`Spec::restart_env`] (the log to
    /// rebuild its state from): only once the loop has begun; a role that
    /// fails before that starts afresh and announces itself.
    fn loop_started(&self) -> bool {
        true
    }
}

/// The supervisor's default poll period.
pub const POLL_EVERY: Duration = Duration::from_millis(50);

/// A watch made of two closures: the poll and the event handler.
impl<P, E> Watch for (P, E)
where
    P: FnMut(&dyn Fn(&str) -> bool) -> Poll,
    E: FnMut(Event<'_>),
{
    fn poll(&mut self, running: &dyn Fn(&str) -> bool) -> Poll {
        (self.0)(running)
    }
    fn event(&mut self, ev: Event<'_>) {
        (self.1)(ev)
    }
}

/// Start every spec and supervise until all have exited. `deadline` bounds
/// the whole run; `watch` is polled every [`Watch::poll_every`] and hears
/// of every exit and restart.
pub fn run(
    specs: &[Spec],
    deadline: Option<Duration>,
    grace: Duration,
    watch: &mut dyn Watch,
) -> Result<Report, SuperviseError> {
    let (tx, rx) = mpsc::channel::<(usize, Option<ExitStatus>)>();
    let mut procs: Vec<Proc> = Vec::new();
    let mut threads = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        match spawn(spec, false, false) {
            Ok(c) => {
                procs.push(Proc::of(&c));
                threads.push(reaper(i, c, tx.clone()));
            }
            Err(e) => {
                // stop what was started, then report
                for p in &procs {
                    p.signal(libc::SIGKILL);
                }
                drop(tx);
                for t in threads {
                    let _ = t.join();
                }
                return Err(e);
            }
        }
    }
    let mut restarted = vec![0u32; specs.len()];
    let mut restarts = Vec::new();
    // failed roles waiting for their restart: index, when, how they ended
    let mut due: Vec<(usize, Instant, Exit)> = Vec::new();
    let mut any_finished = false;
    let n = specs.len();
    let mut exits: Vec<Option<Exit>> = vec![None; n];
    let mut first_failure = None;
    let mut stopping: Option<Instant> = None;
    let mut killed = false;
    let mut was_interrupted = false;
    let mut timed_out = false;
    let t0 = Instant::now();
    while exits.iter().any(Option::is_none) {
        let every = watch.poll_every();
        let wait = due
            .iter()
            .map(|d| d.1.saturating_duration_since(Instant::now()))
            .min()
            .unwrap_or(every)
            .min(every);
        match rx.recv_timeout(wait) {
            Ok((i, status)) => {
                let mut e = status.map_or(Exit::Code(-1), Exit::of);
                if stopping.is_some()
                    && !e.ok()
                    && first_failure
                        .as_ref()
                        .is_none_or(|(r, _)| r != &specs[i].role)
                {
                    e = Exit::Stopped(Box::new(e));
                }
                watch.event(Event::Exited {
                    role: &specs[i].role,
                    exit: &e,
                });
                let spec = &specs[i];
                if !e.ok()
                    && stopping.is_none()
                    && !any_finished
                    && restarted[i] < spec.max_restarts
                {
                    due.push((i, Instant::now() + backoff(restarted[i] + 1), e));
                } else {
                    any_finished |= e.ok();
                    if !e.ok() && first_failure.is_none() && stopping.is_none() {
                        first_failure = Some((specs[i].role.clone(), e.clone()));
                    }
                    exits[i] = Some(e);
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        // restarts that are due, while the run goes on; a run that is ending
        // takes the failure as final
        let now = Instant::now();
        let mut k = 0;
        while k < due.len() {
            let (i, at, _) = &due[k];
            let i = *i;
            let ending = stopping.is_some() || any_finished;
            if !ending && *at > now {
                k += 1;
                continue;
            }
            let (_, _, e) = due.swap_remove(k);
            let spec = &specs[i];
            if !ending {
                match spawn(spec, true, watch.loop_started()) {
                    Ok(c) => {
                        restarted[i] += 1;
                        procs[i] = Proc::of(&c);
                        watch.event(Event::Restarted {
                            role: &spec.role,
                            pid: c.id(),
                            n: restarted[i],
                            max: spec.max_restarts,
                        });
                        threads.push(reaper(i, c, tx.clone()));
                        restarts.push((spec.role.clone(), e));
                        continue;
                    }
                    Err(err) => tracing::error!("{err}"),
                }
            }
            if first_failure.is_none() && stopping.is_none() {
                first_failure = Some((spec.role.clone(), e.clone()));
            }
            exits[i] = Some(e);
        }
        if stopping.is_none() {
            let running = |role: &str| {
                specs
                    .iter()
                    .position(|s| s.role == role)
                    .is_some_and(|i| exits[i].is_none() && !due.iter().any(|d| d.0 == i))
            };
            match &watch.poll(&running) {
                Poll::Continue => {}
                Poll::Interrupt => was_interrupted = true,
                p @ (Poll::Kill(role) | Poll::Hang(role) | Poll::Unresponsive(role)) => {
                    let sig = if matches!(p, Poll::Hang(_)) {
                        libc::SIGSTOP
                    } else {
                        libc::SIGKILL
                    };
                    if let Some(i) = specs.iter().position(|s| s.role == *role)
                        && exits[i].is_none()
                        && !due.iter().any(|d| d.0 == i)
                    {
                        let why = if matches!(p, Poll::Unresponsive(_)) {
                            "stopped answering"
                        } else {
                            "injected fault"
                        };
                        tracing::info!(role, sig = signal_name(sig), "{why}");
                        procs[i].signal(sig);
                    }
                }
            }
        }
        if stopping.is_none() && deadline.is_some_and(|d| t0.elapsed() > d) {
            timed_out = true;
        }
        // a role waiting for its restart has no process to signal
        let running = |i: usize| exits[i].is_none() && !due.iter().any(|d| d.0 == i);
        if stopping.is_none() && (first_failure.is_some() || was_interrupted || timed_out) {
            stopping = Some(Instant::now());
            for i in (0..n).filter(|&i| running(i)) {
                procs[i].signal(libc::SIGTERM);
            }
        }
        if let Some(s) = stopping
            && !killed
            && s.elapsed() > grace
        {
            killed = true;
            for i in (0..n).filter(|&i| running(i)) {
                procs[i].signal(libc::SIGKILL);
            }
        }
    }
    for t in threads {
        let _ = t.join();
    }
    Ok(Report {
        exits: specs
            .iter()
            .zip(exits)
            .map(|(s, e)| (s.role.clone(), e.unwrap_or(Exit::Code(-1))))
            .collect(),
        first_failure,
        interrupted: was_interrupted,
        timed_out,
        restarts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A signal through the pidfd of a child that has ended and been
    /// reaped goes nowhere (the kernel says ESRCH), where kill(2) on its
    /// pid would hit whichever process has that pid now.
    #[test]
    fn a_reaped_child_gets_no_signal_and_nor_does_its_pid() {
        let mut child = Command::new("sleep").arg("30").spawn().expect("sleep");
        let p = Proc::of(&child);
        assert!(p.fd.is_some(), "this kernel has pidfds");
        p.signal(libc::SIGKILL);
        let st = child.wait().expect("reaped");
        assert_eq!(
            std::os::unix::process::ExitStatusExt::signal(&st),
            Some(libc::SIGKILL)
        );
        let fd = p.fd.as_ref().expect("pidfd");
        let e = rustix::process::pidfd_send_signal(fd, rustix::process::Signal::TERM)
            .expect_err("a reaped process");
        assert_eq!(e, rustix::io::Errno::SRCH);
    }

    fn spec(
        role: &str,
        exe: &str,
        args: &[&str],
        max_restarts: u32,
        dir: &std::path::Path,
    ) -> Spec {
        Spec {
            role: role.into(),
            exe: exe.into(),
            args: args.iter().map(|s| s.to_string()).collect(),
            env: Vec::new(),
            restart_env: Vec::new(),
            log: dir.join(format!("{role}.log")),
            max_restarts,
            fifo_priority: None,
            cpus: None,
        }
    }

    #[test]
    fn a_failing_role_is_restarted_until_its_restarts_are_used_up() {
        let dir = std::env::temp_dir().join(format!("atitude-sup-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch");
        let specs = [
            spec("bad", "/bin/sh", &["-c", "echo life; exit 3"], 2, &dir),
            spec("long", "/bin/sleep", &["30"], 0, &dir),
        ];
        let mut exited = Vec::new();
        let mut restarted = Vec::new();
        let r = run(
            &specs,
            Some(Duration::from_secs(20)),
            Duration::from_secs(2),
            &mut (
                |_: &dyn Fn(&str) -> bool| Poll::Continue,
                |ev: Event<'_>| match ev {
                    Event::Exited { role, exit } => exited.push((role.to_string(), exit.clone())),
                    Event::Restarted { role, n, max, .. } => {
                        restarted.push((role.to_string(), n, max))
                    }
                },
            ),
        )
        .expect("runs");
        // three lives of `bad`, the log appended to; then the run stops
        assert_eq!(restarted, [("bad".into(), 1, 2), ("bad".into(), 2, 2)]);
        assert_eq!(r.restarts.len(), 2);
        assert_eq!(r.first_failure, Some(("bad".into(), Exit::Code(3))));
        assert!(!r.timed_out);
        assert_eq!(exited.iter().filter(|(r, _)| r == "bad").count(), 3);
        let log = std::fs::read_to_string(dir.join("bad.log")).expect("log");
        assert_eq!(log.matches("life").count(), 3);
        // the other role was stopped by the launcher, not left running
        assert!(matches!(r.exits[1].1, Exit::Stopped(_)), "{:?}", r.exits[1]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_role_given_cpus_starts_on_them_and_keeps_them_after_a_restart() {
        let dir = std::env::temp_dir().join(format!("atitude-sup-cpus-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch");
        let first = atitude_runtime::sched::allowed_cpus().expect("affinity")[0];
        let script = "grep Cpus_allowed_list /proc/self/status; exit 3";
        let mut pinned = spec("pinned", "/bin/sh", &["-c", script], 1, &dir);
        pinned.cpus = Some(vec![first]);
        let r = run(
            &[pinned],
            Some(Duration::from_secs(20)),
            Duration::from_secs(2),
            &mut (|_: &dyn Fn(&str) -> bool| Poll::Continue, |_: Event<'_>| {}),
        )
        .expect("runs");
        assert_eq!(r.first_failure, Some(("pinned".into(), Exit::Code(3))));
        let log = std::fs::read_to_string(dir.join("pinned.log")).expect("log");
        let lists: Vec<&str> = log
            .lines()
            .filter_map(|l| l.strip_prefix("Cpus_allowed_list:"))
            .map(str::trim)
            .collect();
        // both lives, the first and the restarted one, on that CPU only
        assert_eq!(lists, [first.to_string(), first.to_string()], "{log}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn backoff_grows_after_the_first_restart() {
        assert_eq!(backoff(1), Duration::ZERO);
        assert_eq!(backoff(2), Duration::from_millis(100));
        assert_eq!(backoff(3), Duration::from_millis(200));
        assert_eq!(backoff(100), Duration::from_millis(6400));
    }
}
