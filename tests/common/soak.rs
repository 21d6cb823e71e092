//! The soak of issue 22: short realtime runs of the nominal loop, each with
//! one random role killed and one random role hung at random times, and
//! `on_failure = "restart"` where a role may restart. Every run must end
//! either normally or with a named cause; none otherwise, and none may
//! leave a file in /dev/shm or a process behind. Used by `tests/soak.rs`
//! (10 runs, in CI) and `cargo bench --workspace --bench soak` (100 runs,
//! the table of docs/reliability.md).

use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};

/// The loop's roles that a fault may strike.
const ROLES: [&str; 7] = [
    "plant",
    "gyro",
    "horizon",
    "sun",
    "estimator",
    "controller",
    "recorder",
];

/// The roles that may be restarted in realtime.
const RESTARTABLE: [&str; 5] = ["gyro", "horizon", "sun", "estimator", "controller"];

/// The pace of every run.
pub const PACE: f64 = 50.0;

/// A kind of soak: how long its runs are, where their steady-state window
/// starts, when the faults strike, and which roles they strike.
#[derive(Debug, Clone, Copy)]
pub struct Kind {
    pub name: &'static str,
    pub duration_s: f64,
    pub window_start_s: f64,
    /// Faults strike uniformly in this interval, s.
    pub faults_s: (f64, f64),
    pub roles: &'static [&'static str],
}

/// Issue 22's soak: 120 s runs, faults in 20–100 s on any of the seven
/// roles, the window from 60 s. It asks that every run ends normally or
/// names its cause.
pub const SOAK: Kind = Kind {
    name: "soak",
    duration_s: 120.0,
    window_start_s: 60.0,
    faults_s: (20.0, 100.0),
    roles: &ROLES,
};

/// Issue 33's campaign: does the loop come back within the requirements?
/// The five roles that restart in realtime (a killed plant or recorder
/// ends the run by design, as the soak shows), 800 s runs with the
/// window from 500 s, where the nominal loop meets the requirements in
/// every seed (over a window from 60 s it does so in only 37 of 100: the
/// filter is still converging), and both faults inside the window, in
/// 500–700 s.
pub const RECOVERY: Kind = Kind {
    name: "recovery",
    duration_s: 800.0,
    window_start_s: 500.0,
    faults_s: (500.0, 700.0),
    roles: &RESTARTABLE,
};

/// One planned run.
#[derive(Debug, Clone)]
pub struct Plan {
    pub kind: Kind,
    pub index: usize,
    pub seed: u64,
    pub kill: (&'static str, f64),
    pub hang: (&'static str, f64),
    /// `controller.recovery` (off only to measure what it does).
    pub bounded_correction: bool,
}

impl Plan {
    /// `kill R at T s` and `hang R at T s`, joined by `sep`.
    pub fn faults(&self, sep: &str) -> String {
        format!(
            "kill {} at {} s{sep}hang {} at {} s",
            self.kill.0, self.kill.1, self.hang.0, self.hang.1
        )
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    /// Exit 0, requirements met over the window.
    Met,
    /// Exit 0, requirements not met (a fault left its mark).
    NotMet,
    /// A non-zero exit with an error that names its cause.
    Named(String),
    /// Anything else: a signal, a panic, a hang of the launcher, an exit
    /// without a reason. There must be none.
    Unexplained(String),
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub plan: Plan,
    pub ending: Ending,
    pub exit_code: Option<i32>,
    pub leaked_files: Vec<String>,
    pub leftover_processes: Vec<(u32, String)>,
    pub wall_s: f64,
    /// The summary's rate and pointing p99.7 (deg/s, deg), when it has one.
    pub rate_p997_deg_s: Option<[f64; 3]>,
    pub pointing_p997_deg: Option<[f64; 3]>,
}

/// `n` runs of `kind` drawn from `seed`: the faults' roles uniformly among
/// the kind's, their times uniformly in its interval.
pub fn plans(kind: Kind, seed: u64, n: usize) -> Vec<Plan> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (a, b) = kind.faults_s;
    (0..n)
        .map(|index| Plan {
            kind,
            index,
            seed: 1000 + index as u64,
            kill: (
                kind.roles[rng.random_range(0..kind.roles.len())],
                rng.random_range(a..b).round(),
            ),
            hang: (
                kind.roles[rng.random_range(0..kind.roles.len())],
                rng.random_range(a..b).round(),
            ),
            bounded_correction: true,
        })
        .collect()
}

/// The scenario of a planned run.
pub fn scenario(p: &Plan) -> String {
    let mut s = format!(
        "name = \"{}-{}\"\nseed = {}\nduration_s = {}\nclock = \"realtime\"\n\n\
         [runtime]\npace = {PACE}\ntimeout_s = 2.0\n\n[summary]\nsteady_state_start_s = {}\n",
        p.kind.name, p.index, p.seed, p.kind.duration_s, p.kind.window_start_s
    );
    if !p.bounded_correction {
        s += "\n[controller]\nrecovery = false\n";
    }
    for r in RESTARTABLE {
        let _ = write!(s, "\n[roles.{r}]\non_failure = \"restart\"\n");
    }
    let _ = write!(
        s,
        "\n[[faults]]\nkind = \"kill\"\nrole = \"{}\"\nat_s = {}\n\n[[faults]]\nkind = \"hang\"\nrole = \"{}\"\nat_s = {}\n",
        p.kill.0, p.kill.1, p.hang.0, p.hang.1
    );
    s
}

/// Run one planned run in `dir` (its own run folder and iceoryx2 domain),
/// with a deadline: a run still going after `deadline` is killed and
/// counted as unexplained.
pub fn run(p: &Plan, dir: &Path, deadline: Duration) -> Outcome {
    let sc = dir.join(format!("{}-{}.toml", p.kind.name, p.index));
    std::fs::write(&sc, scenario(p)).expect("scenario written");
    let out = dir.join(format!("run-{}", p.index));
    let t0 = Instant::now();
    let child = super::spawn_run(&sc, &out);
    let pid = child.id();
    let (ending, exit_code) = match super::wait_within(child, deadline) {
        Some(Ok(o)) => {
            let err = String::from_utf8_lossy(&o.stderr).into_owned();
            (classify(p, o.status.code(), &err, &out), o.status.code())
        }
        Some(Err(e)) => (Ending::Unexplained(format!("waiting for it: {e}")), None),
        None => (
            Ending::Unexplained(format!("still running after {deadline:?}: killed")),
            None,
        ),
    };
    let summary = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let triple = |key: &str| -> Option<[f64; 3]> {
        let v = summary.as_ref()?.get(key)?.as_array()?;
        Some([
            v.first()?.as_f64()?,
            v.get(1)?.as_f64()?,
            v.get(2)?.as_f64()?,
        ])
    };
    Outcome {
        rate_p997_deg_s: triple("rate_p997_deg_s"),
        pointing_p997_deg: triple("pointing_p997_deg"),
        plan: p.clone(),
        ending,
        exit_code,
        leaked_files: super::leftovers(pid),
        leftover_processes: super::processes_mentioning(&out.to_string_lossy()),
        wall_s: t0.elapsed().as_secs_f64(),
    }
}

/// Whether `e` names `role` (as the role that failed, stalled or stopped
/// answering) or one of the topics it publishes.
fn names(e: &str, role: &str) -> bool {
    let topics = atitude_msgs::LOOP
        .roles()
        .iter()
        .find(|r| r.name == role)
        .map(|r| r.publishes)
        .unwrap_or_default();
    e.contains(&format!("`{role}`")) || topics.iter().any(|t| e.contains(&format!("`{t}`")))
}

fn classify(p: &Plan, code: Option<i32>, stderr: &str, out: &Path) -> Ending {
    if stderr.contains("panicked") {
        return Ending::Unexplained(format!("a panic: {}", first_error(stderr)));
    }
    match code {
        Some(0) => {
            let met = std::fs::read_to_string(out.join("summary.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                .and_then(|v| v["requirements_met"].as_bool());
            match met {
                Some(true) => Ending::Met,
                Some(false) => Ending::NotMet,
                None => Ending::Unexplained("exit 0 without a summary.json".into()),
            }
        }
        Some(c) => {
            let mut e = first_error(stderr);
            // where the loop stalled, when the launcher found it in the log
            if let Some(stall) = stderr.lines().find_map(|l| {
                let l = l.trim();
                l.starts_with("the loop stalled at").then(|| l.to_string())
            }) {
                e += &format!("; {stall}");
            }
            // a cause is named: the role that was killed or the one that
            // was hung (or a topic it publishes), not any role
            if names(&e, p.kill.0) || names(&e, p.hang.0) {
                Ending::Named(format!("exit {c}: {e}"))
            } else {
                Ending::Unexplained(format!("exit {c}: {e}"))
            }
        }
        None => Ending::Unexplained("ended by a signal".into()),
    }
}

/// The first `error:` line of stderr (or its first line).
/// The launcher's error line, with the failed role's own last error when
/// the launcher quotes it on the next line (`  error: controller: no
/// message on topic ...`): that line names the input that went silent.
fn first_error(stderr: &str) -> String {
    let lines: Vec<&str> = stderr.lines().collect();
    let Some(i) = lines.iter().position(|l| l.starts_with("error:")) else {
        return lines.first().unwrap_or(&"(nothing on stderr)").to_string();
    };
    let mut e = lines[i].trim_start_matches("error: ").to_string();
    if let Some(own) = lines
        .get(i + 1)
        .and_then(|l| l.trim().strip_prefix("error: "))
    {
        e += &format!("; {own}");
    }
    e
}

/// The cause of a named ending, without its run-specific numbers: `role
/// \`gyro\` failed: killed by signal 9 (SIGKILL)` and the like.
fn cause(e: &str) -> String {
    let e = e.split_once(": ").map_or(e, |(_, rest)| rest);
    let head = e.split(['(', ',', ';']).next().unwrap_or(e).trim();
    match e.split_once("the loop stalled at ") {
        Some((_, at)) => format!(
            "{head}; the loop stalled at {}",
            at.split(':').next().unwrap_or(at)
        ),
        None => head.to_string(),
    }
}

/// The table of a soak: counts per ending, the named causes, any
/// unexplained ending, and what was left behind.
pub fn table(outcomes: &[Outcome]) -> String {
    let n = outcomes.len();
    let Some(kind) = outcomes.first().map(|o| o.plan.kind) else {
        return "no runs\n".into();
    };
    let count = |f: &dyn Fn(&Ending) -> bool| outcomes.iter().filter(|o| f(&o.ending)).count();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{n} realtime runs of {} s at pace {PACE} (window from {} s), each with one role killed and one hung at random among {}, at times in {}–{} s\n",
        kind.duration_s,
        kind.window_start_s,
        kind.roles.join(", "),
        kind.faults_s.0,
        kind.faults_s.1
    );
    let _ = writeln!(s, "| ending | runs |\n|---|---|");
    let _ = writeln!(
        s,
        "| completed, requirements met | {} |",
        count(&|e| *e == Ending::Met)
    );
    let _ = writeln!(
        s,
        "| completed, requirements not met | {} |",
        count(&|e| *e == Ending::NotMet)
    );
    let _ = writeln!(
        s,
        "| stopped with a named cause | {} |",
        count(&|e| matches!(e, Ending::Named(_)))
    );
    let _ = writeln!(
        s,
        "| anything else | {} |",
        count(&|e| matches!(e, Ending::Unexplained(_)))
    );
    let mut causes: std::collections::BTreeMap<String, usize> = Default::default();
    for o in outcomes {
        if let Ending::Named(e) = &o.ending {
            *causes.entry(cause(e)).or_default() += 1;
        }
    }
    if !causes.is_empty() {
        let _ = writeln!(s, "\n| named cause | runs |\n|---|---|");
        for (c, k) in &causes {
            let _ = writeln!(s, "| {} | {k} |", c.replace('|', "\\|"));
        }
    }
    let not_met: Vec<&Outcome> = outcomes
        .iter()
        .filter(|o| o.ending == Ending::NotMet)
        .collect();
    if !not_met.is_empty() {
        let _ = writeln!(
            s,
            "\n| not met: run (seed) | kill | hang | rate p99.7 (deg/s) | pointing p99.7 (deg) |\n|---|---|---|---|---|"
        );
        let f = |v: Option<[f64; 3]>, p: usize| {
            v.map_or("?".into(), |v| v.map(|x| format!("{x:.p$e}")).join(" / "))
        };
        for o in not_met {
            let _ = writeln!(
                s,
                "| {} ({}) | {} | {} | {} |",
                o.plan.index,
                o.plan.seed,
                o.plan.faults(" | "),
                f(o.rate_p997_deg_s, 2),
                f(o.pointing_p997_deg, 2)
            );
        }
    }
    for o in outcomes {
        if let Ending::Unexplained(e) = &o.ending {
            let _ = writeln!(
                s,
                "\nunexplained: run {} (seed {}, {}): {e}",
                o.plan.index,
                o.plan.seed,
                o.plan.faults(", "),
            );
        }
    }
    let files: usize = outcomes.iter().map(|o| o.leaked_files.len()).sum();
    let procs: usize = outcomes.iter().map(|o| o.leftover_processes.len()).sum();
    let wall: f64 = outcomes.iter().map(|o| o.wall_s).sum();
    let _ = writeln!(
        s,
        "\nleft behind: {files} files in /dev/shm, {procs} processes; {wall:.0} s of wall time"
    );
    s
}
