//! `atitude mc`: Monte Carlo campaigns, in one process per job or each run
//! a full multi-process loop in its own iceoryx2 domain, with a progress
//! bar. The statistics are those of [`atitude_sim::campaign`]; the
//! campaign folder is written by [`atitude_analysis::campaign`].

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use atitude_scenario::Scenario;
use atitude_sim::campaign::{
    Campaign, CampaignState, InProcess, RunOne, RunRow, finish, run_state,
};
use atitude_sim::harness::Observer;

use crate::run::{Options, Outcome, run_observed};
use crate::specs::check_scheduling;

/// Each run as seven processes, in its own domain and run folder
/// (`<dir>/run-NNNN`).
pub struct MultiProcess {
    pub dir: PathBuf,
    /// Set on Ctrl-C: the remaining runs are not started.
    pub interrupted: AtomicBool,
    /// One run at a time: each may place its loop on one CPU
    /// ([`Options::pack`]).
    pub pack: bool,
}

impl RunOne for MultiProcess {
    fn run(&self, index: usize, sc: &Scenario, obs: &mut dyn Observer) -> Result<(), String> {
        if self.interrupted.load(Ordering::Relaxed) {
            return Err("not started: the campaign was interrupted".into());
        }
        let graph = sc.graph().map_err(|e| e.to_string())?;
        check_scheduling(sc, &sc.roles_on(&graph, None)).map_err(|e| e.to_string())?;
        let dir = self.dir.join(format!("run-{index:04}"));
        let opts = Options {
            graph: &graph,
            host: None,
            progress: false,
            live: None,
            report: false,
            pack: self.pack,
        };
        match run_observed(&opts, sc, &dir, obs, |_| {}) {
            Ok(Outcome::Ok(_)) => Ok(()),
            Ok(Outcome::Failed { message, .. }) => Err(message.replace('\n', " ")),
            Ok(Outcome::Interrupted) => {
                self.interrupted.store(true, Ordering::Relaxed);
                Err("interrupted".into())
            }
            Ok(Outcome::TimedOut) => Err("the run exceeded runtime.run_timeout_s".into()),
            Ok(Outcome::Served { .. }) => {
                Err("a multi-host scenario is not a campaign member".into())
            }
            Err(e) => Err(format!("{e:#}")),
        }
    }
}

/// How to run a campaign.
pub struct Plan {
    /// The runs of the whole campaign.
    pub runs: usize,
    /// The runs to run here (all of them, or one shard's).
    pub range: std::ops::Range<usize>,
    pub jobs: usize,
    /// Each run as a multi-process loop, its folder under this one.
    pub multiprocess: Option<PathBuf>,
    /// Print one line per finished run (else only failures).
    pub verbose: bool,
}

/// Outcome of [`run_campaign`].
pub struct Ran {
    pub campaign: Campaign,
    pub interrupted: bool,
    pub wall_s: f64,
}

/// Run the whole campaign of `sc` (`plan.range` is ignored) with a
/// progress bar.
pub fn run_campaign(sc: &Scenario, plan: &Plan) -> Ran {
    let plan = Plan {
        range: 0..plan.runs,
        multiprocess: plan.multiprocess.clone(),
        ..*plan
    };
    let r = run_runs(sc, &plan);
    Ran {
        campaign: finish(sc, plan.runs, r.state),
        interrupted: r.interrupted,
        wall_s: r.wall_s,
    }
}

/// Outcome of [`run_runs`]: the mergeable state of the runs.
pub struct RanState {
    pub state: CampaignState,
    pub interrupted: bool,
    pub wall_s: f64,
}

/// Run the runs `plan.range` of the campaign of `sc`, with a progress bar.
pub fn run_runs(sc: &Scenario, plan: &Plan) -> RanState {
    let bar = crate::progress::RunsBar::new(plan.range.len());
    let failed = AtomicUsize::new(0);
    let done = |_: usize, row: &RunRow| {
        if let Some(e) = &row.error {
            let n = failed.fetch_add(1, Ordering::Relaxed) + 1;
            bar.println(&format!(
                "  run {} (seed {}) failed: {e}",
                row.index, row.seed
            ));
            bar.done(n);
        } else {
            if plan.verbose
                && let Some(s) = &row.figures
            {
                bar.println(&format!(
                    "  run {:>4} seed {:>6}: pointing p99.7 {:.4}/{:.4}/{:.4} deg, rate p99.7 {:.2e}/{:.2e}/{:.2e} deg/s, NEES {:.2}",
                    row.index,
                    row.seed,
                    s.pointing_p997_deg[0],
                    s.pointing_p997_deg[1],
                    s.pointing_p997_deg[2],
                    s.rate_p997_deg_s[0],
                    s.rate_p997_deg_s[1],
                    s.rate_p997_deg_s[2],
                    s.nees_mean
                ));
            }
            bar.done(failed.load(Ordering::Relaxed));
        }
    };
    if plan.multiprocess.is_some()
        && plan.jobs > 1
        && let Some(cpus) = &sc.runtime.cpus
    {
        bar.println(&format!(
            "warning: runtime.cpus = {cpus:?} with {} jobs: the loops running side by side share those CPUs, so their timing figures disturb each other (--jobs 1 keeps them apart)",
            plan.jobs
        ));
    }
    let t0 = std::time::Instant::now();
    let range = plan.range.clone();
    let (state, interrupted) = match &plan.multiprocess {
        None => (run_state(sc, range, plan.jobs, &InProcess, &done), false),
        Some(dir) => {
            let mp = MultiProcess {
                dir: dir.clone(),
                interrupted: AtomicBool::new(false),
                pack: plan.jobs == 1,
            };
            let c = run_state(sc, range, plan.jobs, &mp, &done);
            (c, mp.interrupted.load(Ordering::Relaxed))
        }
    };
    bar.finish();
    RanState {
        state,
        interrupted,
        wall_s: t0.elapsed().as_secs_f64(),
    }
}
