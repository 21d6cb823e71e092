//! The processes of a run, derived from the loop's graph: which roles run
//! on this host, the executable and arguments of each, its restart budget,
//! its realtime priority and its CPUs; and the checks, before anything
//! starts, that the scheduling the scenario asks for is allowed here.

use std::path::PathBuf;

use atitude_msgs::graph::{BRIDGE, Graph, Kind, RoleSpec};
use atitude_runtime::domain::{DOMAIN_ENV, Domain};
use atitude_runtime::role::rejoin::REJOIN_ENV;
use atitude_runtime::role::{ROLE_ENV, ROLES_ENV, SINKS_ENV};
use atitude_scenario::{Clock, OnFailure, Scenario};

use crate::rundir::RunDir;
use crate::supervisor::Spec;

/// Why the processes of a run cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error(
        "the scenario spans hosts ({hosts}): on each machine run `atitude run SCENARIO --host NAME` (docs/multihost.md)"
    )]
    NeedsHost { hosts: String },
    #[error("--host {host}: the scenario has no [hosts] section, it runs on one host")]
    NoHosts { host: String },
    #[error("--host {host}: the scenario has no [hosts.{host}] (hosts: {hosts})")]
    UnknownHost { host: String, hosts: String },
    #[error("role `{role}`: {path} not found (build with `cargo build --release`)")]
    Executable { role: String, path: PathBuf },
    #[error("locating the atitude executable")]
    Me(#[source] std::io::Error),
    #[error("{0}")]
    Scheduling(String),
}

/// The roles `host` runs (every role when the scenario has no hosts), in
/// start order, or why `host` is wrong.
pub fn roles_here<'g>(
    graph: &'g Graph,
    sc: &Scenario,
    host: Option<&str>,
) -> Result<Vec<&'g RoleSpec>, SpecError> {
    let hosts = || sc.hosts.keys().cloned().collect::<Vec<_>>().join(", ");
    match host {
        None if sc.hosts.is_empty() => Ok(sc.roles_on(graph, None)),
        None => Err(SpecError::NeedsHost { hosts: hosts() }),
        Some(h) if sc.hosts.is_empty() => Err(SpecError::NoHosts { host: h.into() }),
        Some(h) if !sc.hosts.contains_key(h) => Err(SpecError::UnknownHost {
            host: h.into(),
            hosts: hosts(),
        }),
        Some(h) => Ok(sc.roles_on(graph, Some(h))),
    }
}

/// The executable that plays `role`: the scenario's `[roles.<name>] exec`,
/// else `atitude-<name>` next to this program.
pub fn executable(sc: &Scenario, role: &str) -> Result<PathBuf, SpecError> {
    if let Some(exe) = sc.roles.get(role).and_then(|r| r.exec.clone()) {
        return Ok(if exe.components().count() > 1 {
            sc.absolute(&exe)
        } else {
            exe
        });
    }
    shipped(role)
}

/// The shipped `atitude-<role>` next to this program (or one folder up:
/// `cargo test` puts the test binary in deps/).
pub fn shipped(role: &str) -> Result<PathBuf, SpecError> {
    let me = std::env::current_exe().map_err(SpecError::Me)?;
    let dir = me.parent().unwrap_or(std::path::Path::new("."));
    let candidates = [
        dir.join(format!("atitude-{role}")),
        dir.join("..").join(format!("atitude-{role}")),
    ];
    candidates
        .iter()
        .find(|p| p.exists())
        .cloned()
        .ok_or_else(|| SpecError::Executable {
            role: role.into(),
            path: candidates[0].clone(),
        })
}

/// The process specs of the roles `here` of a run in `dom`, with their
/// files in `rd`; with `host`, this host's bridge too. A viewer role serves
/// on `live` (`atitude run --live ADDR`).
pub fn process_specs(
    graph: &Graph,
    sc: &Scenario,
    here: &[&RoleSpec],
    host: Option<&str>,
    rd: &RunDir,
    dom: &Domain,
    live: Option<&str>,
) -> Result<Vec<Spec>, SpecError> {
    let off_loop = off_loop_cpus(sc, here);
    let scenario_arg = rd.scenario().to_string_lossy().into_owned();
    let common = |args: &mut Vec<String>| {
        args.extend([
            "--scenario".into(),
            scenario_arg.clone(),
            "--domain".into(),
            dom.name().into(),
        ]);
    };
    let awaited: Vec<&str> = graph.awaited().map(|r| r.name).collect();
    let sinks: Vec<&str> = graph.sinks().map(|r| r.name).collect();
    let env = [
        (DOMAIN_ENV.to_string(), dom.name().to_string()),
        (ROLES_ENV.to_string(), awaited.join(",")),
        (SINKS_ENV.to_string(), sinks.join(",")),
    ];
    // a role restarted in lockstep rebuilds its state from the log
    let restart_env = match sc.clock {
        Clock::Lockstep => vec![(
            REJOIN_ENV.to_string(),
            rd.log().to_string_lossy().into_owned(),
        )],
        Clock::Realtime => Vec::new(),
    };
    let spec = |role: &RoleSpec, exe: PathBuf, args: Vec<String>, max_restarts: u32| Spec {
        role: role.name.to_string(),
        exe,
        args,
        env: env
            .iter()
            .cloned()
            .chain([(ROLE_ENV.to_string(), role.name.to_string())])
            .collect(),
        restart_env: restart_env.clone(),
        log: rd.process_log(role.name),
        max_restarts,
        fifo_priority: sc.role_priority(role),
        cpus: role_cpus(sc, role, off_loop.as_deref()),
    };
    let mut specs = Vec::new();
    for role in here {
        let cfg = sc.role_cfg(role.name);
        let mut args = cfg.args.clone();
        common(&mut args);
        if role.kind == Kind::Recorder {
            args.extend(["--log".into(), rd.log().to_string_lossy().into_owned()]);
        }
        if role.kind == Kind::Viewer {
            if let Some(addr) = live {
                args.extend(["--addr".into(), addr.to_string()]);
            }
            args.extend([
                "--stats".into(),
                rd.viewer_stats().to_string_lossy().into_owned(),
            ]);
        }
        let restarts = if cfg.on_failure == OnFailure::Restart {
            cfg.max_restarts
        } else {
            0
        };
        specs.push(spec(role, executable(sc, role.name)?, args, restarts));
    }
    if let Some(h) = host {
        let mut args = Vec::new();
        common(&mut args);
        args.extend([
            "--host".into(),
            h.into(),
            "--stats".into(),
            rd.bridge_latency().to_string_lossy().into_owned(),
        ]);
        let restarts = if sc.bridge.on_failure == OnFailure::Restart {
            sc.bridge.max_restarts
        } else {
            0
        };
        specs.push(spec(&BRIDGE, executable(sc, BRIDGE.name)?, args, restarts));
    }
    Ok(specs)
}

/// `runtime.cpus` ([`check_cpus`]), then `runtime.realtime_priority`:
/// whether this process may give the roles of this host their `SCHED_FIFO`
/// priorities, tried on a scratch thread, so that a refusal is one message
/// before anything starts rather than one per role. Every role checks again
/// when it applies its own.
pub fn check_scheduling(sc: &Scenario, here: &[&RoleSpec]) -> Result<(), SpecError> {
    if runs_loop_roles(here) {
        check_cpus(sc)?;
    }
    let Some(top) = here.iter().filter_map(|r| sc.role_priority(r)).max() else {
        return Ok(());
    };
    let tried =
        std::thread::spawn(move || atitude_runtime::sched::fifo(top).map_err(|e| e.to_string()))
            .join()
            .map_err(|_| {
                SpecError::Scheduling(
                    "runtime.realtime_priority: the probe thread panicked".to_string(),
                )
            })?;
    tried.map_err(|e| {
        SpecError::Scheduling(format!(
            "runtime.realtime_priority = {}: {e}; without the key the loop runs at the default policy",
            sc.runtime.realtime_priority.unwrap_or(top)
        ))
    })
}

/// The CPUs of `role` under `runtime.cpus`: the loop's roles and the
/// bridge (across hosts it carries the loop's messages) on the CPUs named;
/// the recorder on `off_loop`, the launcher's other CPUs.
pub fn role_cpus(sc: &Scenario, role: &RoleSpec, off_loop: Option<&[usize]>) -> Option<Vec<usize>> {
    match role.kind {
        Kind::Recorder | Kind::Viewer => off_loop.map(<[usize]>::to_vec),
        _ => sc.runtime.cpus.clone(),
    }
}

/// Whether `here` (the roles of this host) holds one of the loop's roles,
/// the ones `runtime.cpus` pins.
fn runs_loop_roles(here: &[&RoleSpec]) -> bool {
    here.iter()
        .any(|r| !matches!(r.kind, Kind::Recorder | Kind::Viewer))
}

/// Under `runtime.cpus`: the CPUs the launcher may use that the loop's
/// roles do not, where the launcher and the recorder go, so that nothing
/// but the loop competes for the loop's CPUs. `None` without the key, on a
/// host without loop roles, or when there are no others.
pub fn off_loop_cpus(sc: &Scenario, here: &[&RoleSpec]) -> Option<Vec<usize>> {
    let loop_cpus = sc.runtime.cpus.as_ref().filter(|_| runs_loop_roles(here))?;
    let others: Vec<usize> = atitude_runtime::sched::allowed_cpus()
        .ok()?
        .into_iter()
        .filter(|c| !loop_cpus.contains(c))
        .collect();
    (!others.is_empty()).then_some(others)
}

/// Where the loop's roles run when the scenario does not say
/// (`runtime.cpus`): in lockstep, on a machine with fewer CPUs than this
/// host runs processes, all on one CPU, the last the launcher may use, and
/// the recorder and the launcher on the others. A lockstep loop is one
/// chain of hops: sharing one CPU, each spinning role yields to the next
/// one in the chain and finds its input in memory, while a hop between
/// two CPUs costs an inter-processor wake-up. One orbit of the nominal
/// loop on 2 CPUs: 10.0–13.7 k simulated s per wall s so, 5.7–9.3 k spread
/// by the kernel (docs/runtime.md §16). `Some` (the scenario with that
/// `runtime.cpus`) when it applies; `pack` false leaves it to the kernel
/// (a campaign running several loops side by side).
pub fn packed(sc: &Scenario, here: &[&RoleSpec], pack: bool) -> Option<Scenario> {
    if !pack || sc.clock != Clock::Lockstep || sc.runtime.cpus.is_some() || !runs_loop_roles(here) {
        return None;
    }
    let allowed = atitude_runtime::sched::allowed_cpus().ok()?;
    let last = *allowed.last()?;
    (allowed.len() >= 2 && allowed.len() < here.len()).then(|| {
        let mut sc = sc.clone();
        sc.runtime.cpus = Some(vec![last]);
        sc
    })
}

/// The calling thread moved to other CPUs for as long as this lives, then
/// back.
pub struct Moved(Vec<usize>);

impl Moved {
    /// Move the calling thread to `cpus`, if it may.
    pub fn to(cpus: &[usize]) -> Option<Self> {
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
pub fn check_cpus(sc: &Scenario) -> Result<(), SpecError> {
    use atitude_runtime::sched::{CpuSet, allowed_cpus, cpu_list, set_affinity_raw};
    let Some(want) = sc.runtime.cpus.clone() else {
        return Ok(());
    };
    let Some(set) = CpuSet::of(&want) else {
        return Err(SpecError::Scheduling(format!(
            "runtime.cpus = {want:?}: CPU numbers must be below {} here",
            atitude_runtime::sched::MAX_CPUS
        )));
    };
    let got = std::thread::spawn(move || {
        set_affinity_raw(&set)?;
        allowed_cpus()
    })
    .join()
    .map_err(|_| SpecError::Scheduling("runtime.cpus: the probe thread panicked".to_string()))?;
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
    Err(SpecError::Scheduling(format!(
        "runtime.cpus = {want:?}: CPU {} cannot run a process here{here}{}",
        cpu_list(&missing),
        got.err().map(|e| format!(" ({e})")).unwrap_or_default()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(text: &str) -> Scenario {
        Scenario::parse(text, std::path::Path::new("t.toml")).unwrap()
    }

    #[test]
    fn a_lockstep_loop_is_packed_on_one_cpu_only_where_cpus_are_fewer_than_processes() {
        let sc = scenario("seed = 1\n");
        let graph = sc.graph().unwrap();
        let here = roles_here(&graph, &sc, None).unwrap();
        assert_eq!(here.len(), 7);
        let allowed = atitude_runtime::sched::allowed_cpus().unwrap();
        let packed_cpus = packed(&sc, &here, true).and_then(|p| p.runtime.cpus);
        if (2..7).contains(&allowed.len()) {
            // the last CPU the launcher may use, the rest of the scenario as it was
            assert_eq!(packed_cpus, Some(vec![*allowed.last().unwrap()]));
            let p = packed(&sc, &here, true).unwrap();
            assert_eq!(p.seed, sc.seed);
        } else {
            // one CPU: nothing to move the recorder to; many: each role has one
            assert_eq!(packed_cpus, None, "{allowed:?}");
        }
        // never when not asked, in realtime, or when the scenario says
        assert!(packed(&sc, &here, false).is_none());
        let rt = scenario("seed = 1\nclock = \"realtime\"\n");
        assert!(packed(&rt, &roles_here(&graph, &rt, None).unwrap(), true).is_none());
        let own = scenario("seed = 1\n[runtime]\ncpus = [0]\n");
        assert!(packed(&own, &roles_here(&graph, &own, None).unwrap(), true).is_none());
        // a host with the recorder only runs no loop role
        let recorder: Vec<&RoleSpec> = here
            .iter()
            .copied()
            .filter(|r| r.kind == Kind::Recorder)
            .collect();
        assert!(packed(&sc, &recorder, true).is_none());
    }
}
