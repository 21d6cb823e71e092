//! `atitude`: attitude control flight software of Ferraresi & Orlando (INPE)
//! as separate processes over iceoryx2, and its in-process twin.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use atitude_analysis::runlog;
use atitude_launch::Outcome;
use atitude_msgs::graph::{BRIDGE, LOOP, VIEWER};
use atitude_runtime::exit;
use atitude_scenario::{Scenario, ScenarioError};
use atitude_sim::Components;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "atitude",
    version,
    about = "Three-axis attitude control from the small-angle kinematics alone (Ferraresi & Orlando, INPE)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario in one process (the reference the multi-process loop matches bit for bit).
    Sim(SimArgs),
    /// Run a scenario as separate processes over iceoryx2 shared memory.
    Run(RunArgs),
    /// Turn a recorder log into one CSV file per topic.
    Export(ExportArgs),
    /// Repair a flight log its recorder did not finish: summary, index and footer, as `mcap recover` would.
    #[command(
        long_about = "Repair a flight log the recorder did not finish (it was killed, with the launcher or without it): the file is moved beside itself as <name>.cut.mcap, and LOG is written again from every whole record it holds, with zstd chunks, summary, chunk index, footer and the viewers' derived channels, so that indexed readers (Foxglove, Lichtblick, the Python make_reader) open it. `atitude run` does this itself after a run that ended badly; this is for a log whose launcher died too. A finished log is left as it is.

Exit codes: 0 repaired or already whole, 1 not repaired (the reason is printed; LOG still reads to its last whole record), 2 not a flight log."
    )]
    Repair(RepairArgs),
    /// Remove iceoryx2 resources left by runs that were killed.
    Clean(CleanArgs),
    /// Per-hop and end-to-end latency, period jitter and deadline misses of a run.
    Latency(LatencyArgs),
    /// Write report.md and PNG plots into a run folder (also done by `sim --out` and `run`).
    Report(ReportArgs),
    /// Monte Carlo campaign of a scenario (T4 filter consistency, T5 requirements), or the robustness matrix.
    #[command(
        long_about = "Monte Carlo campaign: N runs of a scenario, run i with seed S+i (its own initial attitude, \
rates, truth gyro drift and noise, drawn as in method.md §8), pooled into the T4 filter-consistency and T5 \
requirement statistics of method.md §10.2. Runs go in parallel over --jobs threads (in one process each), or \
with --multiprocess each run is the full multi-process loop in its own iceoryx2 domain. A failed run is \
reported and left out of the statistics; the campaign goes on.\n\nWith --matrix FILE (launch/matrix.toml), \
every case of the robustness matrix is a campaign, and one table compares each with method.md §9's verdict.\n\n\
Writes to --out [default runs/mc-<scenario> or runs/matrix]: campaign.json, runs.csv, epochs.csv, report.md, \
nees.png, envelopes.png, histograms.png (matrix: matrix.md, matrix.json and one folder per case).\n\n\
With --shard I/K (I from 0 to K-1, or auto/K to take I from $ATITUDE_SHARD_INDEX, $SLURM_ARRAY_TASK_ID or \
$JOB_COMPLETION_INDEX), only the I-th of K blocks of the runs is run, and its mergeable state is written to \
--out/shard-IIII-of-KKKK.mcshard; `atitude mc merge DIR...` turns a whole set of shards into the campaign folder, \
the same byte for byte as the unsharded campaign's campaign.json. docs/campaigns.md shows it on Slurm, \
Kubernetes and GNU parallel.\n\n\
Exit codes: 0 done, 1 with --check when T4/T5 fail (or a matrix verdict is not as expected) or a run failed, \
2 bad arguments or files, 130 interrupted."
    )]
    Mc(McArgs),
    /// Feed one role the recorded inputs of a run, in lockstep, and compare its outputs with the recorded ones.
    #[command(
        long_about = "Feed one role the inputs recorded in a run's log, in order and in \
lockstep, and compare what it publishes with what the run recorded, field by field, bit for bit (all fields but \
header.seq and the CLOCK_MONOTONIC stamps). Without --with the shipped program plays the role: the outputs must \
be identical. With --with EXE, your program plays it, and the command prints a table of the fields that differ.\n\n\
Exit codes: 0 identical (or, with --with and without --check, any difference), 1 different with --check or an \
error, 2 bad arguments or log."
    )]
    Replay(ReplayArgs),
}

#[derive(clap::Args)]
struct Common {
    /// Scenario file (TOML), e.g. launch/nominal.toml.
    scenario: PathBuf,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override the simulated duration, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Write the summary as JSON to this file too.
    #[arg(long)]
    summary_json: Option<PathBuf>,
    /// Exit with status 1 when the requirements are not met.
    #[arg(long)]
    check: bool,
}

#[derive(clap::Args)]
struct SimArgs {
    #[command(flatten)]
    common: Common,
    /// Write scenario.toml, trajectory.csv, summary.txt, summary.json, report.md and the plots to this folder.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(clap::Args)]
struct RunArgs {
    #[command(flatten)]
    common: Common,
    /// Run folder [default: runs/<scenario name>, on a host other than the
    /// plant's runs/<scenario name>-<host>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// In a scenario with [hosts]: the host this machine is. Only its roles
    /// and its Zenoh bridge run here (docs/multihost.md).
    #[arg(long, conflicts_with = "live")]
    host: Option<String>,
    /// Serve the run live over the Foxglove WebSocket protocol while it
    /// runs (one more process, the viewer role, that holds nobody): in
    /// Foxglove, Open connection → Foxglove WebSocket → ws://ADDR, then
    /// import the run folder's foxglove-layout.json.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = atitude_msgs::graph::VIEWER_ADDR)]
    live: Option<String>,
}

#[derive(clap::Args)]
struct RepairArgs {
    /// A recorder log (flight.mcap in a run folder).
    log: PathBuf,
}

#[derive(clap::Args)]
struct ExportArgs {
    /// A recorder log (flight.mcap in a run folder).
    log: PathBuf,
    /// Folder for the CSV files [default: <log folder>/export].
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(clap::Args)]
struct LatencyArgs {
    /// A run folder written by `atitude run`.
    run_dir: PathBuf,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct ReportArgs {
    /// A run folder written by `atitude run` or `atitude sim --out`.
    run_dir: PathBuf,
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct McArgs {
    #[command(subcommand)]
    cmd: Option<McCmd>,
    /// Scenario file (TOML), e.g. launch/nominal.toml; not with --matrix.
    #[arg(required_unless_present = "matrix", conflicts_with = "matrix")]
    scenario: Option<PathBuf>,
    /// Run only shard I of K (0 ≤ I < K; `auto/K` reads I from $ATITUDE_SHARD_INDEX, $SLURM_ARRAY_TASK_ID or $JOB_COMPLETION_INDEX) and write its state to --out/shard-IIII-of-KKKK.mcshard, for `atitude mc merge`.
    #[arg(long, value_name = "I/K", conflicts_with_all = ["matrix", "check"])]
    shard: Option<String>,
    /// A robustness matrix (e.g. launch/matrix.toml) instead of one scenario.
    #[arg(long)]
    matrix: Option<PathBuf>,
    /// Number of runs [default: 20, or the matrix file's `runs`].
    #[arg(long)]
    runs: Option<usize>,
    /// Parallel jobs [default: the number of CPUs].
    #[arg(long)]
    jobs: Option<usize>,
    /// First seed (run i uses seed + i) [default: the scenario's seed].
    #[arg(long)]
    seed: Option<u64>,
    /// Override the simulated duration of every run, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Campaign folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run each member as the seven-process loop, in its own iceoryx2 domain.
    #[arg(long)]
    multiprocess: bool,
    /// Print one line per run.
    #[arg(long, short)]
    verbose: bool,
    /// Exit with status 1 when a T4/T5 criterion fails, a run fails, or a matrix verdict is not as expected.
    #[arg(long)]
    check: bool,
}

#[derive(Subcommand)]
enum McCmd {
    /// Merge the shards of a campaign (`atitude mc --shard I/K`) into its campaign folder.
    #[command(
        long_about = "Merge the shard files of one campaign (written by `atitude mc SCENARIO --runs N --shard I/K`) \
into the campaign folder: campaign.json, runs.csv, epochs.csv, report.md and the plots. The merge is exact: \
campaign.json is the unsharded campaign's byte for byte, whatever K and the order of the shards.\n\n\
Refused, naming the shard and the reason: a shard missing or given twice, shards of another scenario, seed, \
number of runs or of shards, or made by another atitude version, a file cut short or corrupt.\n\n\
Exit codes: 0 done, 1 with --check when T4/T5 fail or a run failed, 2 a refused or unreadable shard."
    )]
    Merge(MergeArgs),
}

#[derive(clap::Args)]
struct MergeArgs {
    /// Shard files, or folders whose *.mcshard files are all taken.
    #[arg(required = true, value_name = "DIR_OR_FILE")]
    shards: Vec<PathBuf>,
    /// Campaign folder [default: the folder of the first shard].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Exit with status 1 when a T4/T5 criterion fails or a run failed.
    #[arg(long)]
    check: bool,
}

#[derive(clap::Args)]
struct ReplayArgs {
    /// A recorder log (flight.mcap in a run folder; its scenario.toml is read too).
    log: PathBuf,
    /// The role to replay.
    #[arg(long)]
    role: String,
    /// Play the role with this program instead of the shipped one.
    #[arg(long)]
    with: Option<PathBuf>,
    /// An argument for that program (repeat for several), placed before --scenario and --domain.
    #[arg(long = "arg", allow_hyphen_values = true)]
    args: Vec<String>,
    /// Write the comparison as JSON to this file too.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Exit with status 1 when the outputs differ.
    #[arg(long)]
    check: bool,
}

#[derive(clap::Args)]
struct CleanArgs {
    /// Remove the resources of every atitude domain, not only those of dead launchers.
    #[arg(long)]
    all: bool,
}

/// How a command ended; [`End::code`] is the one place that turns it into
/// an exit code (the numbers are `atitude_runtime::exit`'s and the loop's
/// graph's).
enum End {
    Ok,
    RequirementsNotMet,
    Config(String),
    /// A role (or a host's bridge) failed first: its exit code.
    RoleFailed(u8),
    Interrupted,
    Failed,
}

impl End {
    fn code(&self) -> u8 {
        match self {
            End::Ok => exit::DONE,
            End::RequirementsNotMet | End::Failed => exit::FAILED,
            End::Config(_) => exit::CONFIG,
            End::RoleFailed(c) => *c,
            End::Interrupted => exit::INTERRUPTED,
        }
    }
}

/// The exit code of a failure of `role` in `atitude run`.
fn role_failed(role: &str) -> End {
    match LOOP.role(role) {
        Some(r) => End::RoleFailed(exit::role_failed(r)),
        None if role == BRIDGE.name => End::RoleFailed(exit::role_failed(&BRIDGE)),
        None if role == VIEWER.name => End::RoleFailed(exit::role_failed(&VIEWER)),
        None => End::Failed,
    }
}

fn load(c: &Common) -> Result<Scenario, End> {
    let sc = Scenario::load(&c.scenario).map_err(|e: ScenarioError| End::Config(e.to_string()))?;
    sc.with_overrides(c.seed, c.duration)
        .map_err(|e| End::Config(format!("{}: command line: {e}", c.scenario.display())))
}

fn finish(c: &Common, s: &atitude_sim::Summary, run_dir: Option<&Path>) -> anyhow::Result<End> {
    if let Some(p) = &c.summary_json {
        match run_dir {
            // the run folder's summary.json, latency included
            Some(d) => {
                std::fs::copy(d.join("summary.json"), p)?;
            }
            None => runlog::write_json(p, s)?,
        }
    }
    Ok(match s.requirements {
        atitude_sim::Verdict::NotMet if c.check => End::RequirementsNotMet,
        atitude_sim::Verdict::NotJudged if c.check => {
            eprintln!(
                "note: --check: the requirements were not judged (no sample in the steady-state window from {} s): the run is shorter than it",
                s.steady_state_start_s
            );
            End::Ok
        }
        _ => End::Ok,
    })
}

fn sim(a: SimArgs) -> anyhow::Result<End> {
    let sc = match load(&a.common) {
        Ok(s) => s,
        Err(e) => return Ok(e),
    };
    let mut comps = match Components::new(&sc) {
        Ok(c) => c,
        Err(e) => return Ok(End::Config(e.to_string())),
    };
    let t0 = Instant::now();
    let n = sc.n_steps();
    let bar = atitude_launch::progress::Bar::new(n, sc.duration_s);
    let summary = runlog::outputs(&sc, a.out.as_deref(), |obs| {
        let mut both = Both(obs, atitude_launch::progress::Follow(&bar));
        atitude_sim::run(&mut comps, n, &mut both);
        Ok(())
    })?;
    bar.finish();
    let wall = t0.elapsed().as_secs_f64();
    println!("{}", runlog::header(&sc));
    println!("{summary}");
    println!(
        "  ({:.0} simulated s per wall s, in one process)",
        sc.duration_s / wall
    );
    if let Some(dir) = &a.out {
        std::fs::write(dir.join("scenario.toml"), sc.resolved_toml()?)?;
        println!(
            "wrote {}/{{scenario.toml,trajectory.csv,summary.txt,summary.json}}",
            dir.display()
        );
        auto_report(dir, None);
    }
    finish(&a.common, &summary, None)
}

/// Two observers, one of them borrowed.
struct Both<'a, B>(&'a mut dyn atitude_sim::harness::Observer, B);

impl<B: atitude_sim::harness::Observer> atitude_sim::harness::Observer for Both<'_, B> {
    fn on_step(&mut self, rec: &atitude_sim::StepRecord<'_>) {
        self.0.on_step(rec);
        self.1.on_step(rec);
    }
}

fn run(a: RunArgs) -> anyhow::Result<End> {
    let sc = match load(&a.common) {
        Ok(s) => s,
        Err(e) => return Ok(e),
    };
    if let Some(addr) = &a.live
        && addr.parse::<std::net::SocketAddr>().is_err()
    {
        return Ok(End::Config(format!(
            "--live {addr}: not an address to serve on (IP:PORT, e.g. {}); put --live after the scenario, or write --live=ADDR",
            atitude_msgs::graph::VIEWER_ADDR
        )));
    }
    // the shipped roles and the scenario's own
    let own = match sc.graph() {
        Ok(g) => g,
        Err(e) => return Ok(End::Config(format!("{}: {e}", a.common.scenario.display()))),
    };
    let with_viewer = own.clone().with(VIEWER);
    let graph = if a.live.is_some() { &with_viewer } else { &own };
    let here = match atitude_launch::specs::roles_here(graph, &sc, a.host.as_deref()) {
        Ok(r) => r,
        Err(e) => return Ok(End::Config(e.to_string())),
    };
    if let Err(e) = atitude_launch::specs::check_scheduling(&sc, &here) {
        return Ok(End::Config(format!("{}: {e}", a.common.scenario.display())));
    }
    let primary = own.clock().is_some_and(|c| here.contains(&c));
    let dir = a.out.clone().unwrap_or_else(|| match &a.host {
        Some(h) if !primary => Path::new("runs").join(format!("{}-{h}", sc.name)),
        _ => Path::new("runs").join(&sc.name),
    });
    let what = match &a.host {
        None => format!("{} processes", here.len()),
        Some(h) => format!(
            "host `{h}` of {}: {} processes and the bridge",
            sc.hosts.len(),
            here.len()
        ),
    };
    println!(
        "{} — {what}, {:?} clock, run folder {}",
        runlog::header(&sc),
        sc.clock,
        dir.display()
    );
    let opts = atitude_launch::Options {
        graph: &own,
        host: a.host.as_deref(),
        progress: true,
        live: a.live.as_deref(),
        report: true,
        pack: true,
    };
    let outcome =
        atitude_launch::run_observed(&opts, &sc, &dir, &mut (), |line| println!("  {line}"))?;
    match outcome {
        Outcome::Ok(out) => {
            let atitude_launch::Finished {
                summary,
                latency,
                report,
                ..
            } = *out;
            println!("{summary}");
            print!("{latency}");
            println!(
                "wrote {}/{{flight.mcap,foxglove-layout.json,logs/,trajectory.csv,summary.txt,summary.json}}",
                dir.display()
            );
            match report {
                Some(Ok(files)) => println!(
                    "wrote {} and {} plots",
                    dir.join("report.md").display(),
                    files.len().saturating_sub(1)
                ),
                Some(Err(e)) => eprintln!("warning: no report: {e}"),
                None => {}
            }
            finish(&a.common, &summary, Some(&dir))
        }
        Outcome::Failed { role, message } => {
            eprintln!("error: {message}");
            if primary {
                eprintln!(
                    "  the recorder's log up to the failure: atitude export {}",
                    dir.join("flight.mcap").display()
                );
            }
            Ok(role_failed(&role))
        }
        Outcome::Interrupted => {
            eprintln!("interrupted: every process stopped, shared memory removed");
            Ok(End::Interrupted)
        }
        Outcome::TimedOut => {
            eprintln!("error: the run exceeded runtime.run_timeout_s; every process stopped");
            Ok(End::Failed)
        }
        Outcome::Served {
            host,
            processes,
            wall_s,
        } => {
            println!(
                "host `{host}`: done, {processes} processes, {wall_s:.2} s wall; the log, summary and plots are on host `{}`. Process logs: {}",
                sc.primary_host(&own).unwrap_or_default(),
                dir.join("logs").display()
            );
            Ok(End::Ok)
        }
    }
}

fn export(a: ExportArgs) -> anyhow::Result<End> {
    let contents = match atitude_runtime::log::read(&a.log) {
        Ok(c) => c,
        Err(e) => return Ok(End::Config(e.to_string())),
    };
    let dir = a
        .out
        .unwrap_or_else(|| a.log.parent().unwrap_or(Path::new(".")).join("export"));
    let files = atitude_runtime::log::export_csv(&contents.records, &dir)?;
    for (p, rows) in &files {
        println!("wrote {} ({rows} rows)", p.display());
    }
    if let Some(t) = contents.tail {
        println!(
            "note: the log was not finished: {t}; everything before it ({} messages) was exported",
            contents.records.len()
        );
    }
    Ok(End::Ok)
}

fn repair(a: RepairArgs) -> anyhow::Result<End> {
    let contents = match atitude_runtime::log::read(&a.log) {
        Ok(c) => c,
        Err(e) => return Ok(End::Config(e.to_string())),
    };
    let Some(tail) = &contents.tail else {
        println!(
            "{}: finished by its recorder; nothing to repair",
            a.log.display()
        );
        return Ok(End::Ok);
    };
    println!("{}: not finished: {tail}", a.log.display());
    // the control period of the latency channel: the run's scenario, as the
    // recorder wrote it into the log
    let scenario = contents.metadata.get("scenario").map(String::as_str);
    let sc = match scenario.map(|t| Scenario::parse(t, &a.log)) {
        Some(Ok(sc)) => sc,
        Some(Err(e)) => {
            eprintln!("error: the log's scenario does not parse: {e}");
            return Ok(End::Failed);
        }
        None => {
            eprintln!("error: the log holds no scenario (metadata `atitude`): not repaired");
            return Ok(End::Failed);
        }
    };
    let cut = atitude_runtime::log::cut_path(&a.log);
    match atitude_runtime::log::repair(&a.log, &cut, &LOOP, sc.ctl_steps(), &contents) {
        Ok(()) => {
            println!(
                "repaired: {} ({} messages; summary, index, footer); the cut original: {}",
                a.log.display(),
                contents.records.len(),
                cut.display()
            );
            Ok(End::Ok)
        }
        Err(e) => {
            eprintln!("error: {}", atitude_runtime::exit::chain(&e));
            Ok(End::Failed)
        }
    }
}

fn latency(a: LatencyArgs) -> anyhow::Result<End> {
    let sc = match Scenario::load(&a.run_dir.join("scenario.toml")) {
        Ok(s) => s,
        Err(e) => {
            return Ok(End::Config(format!(
                "{} is not a run folder: {e}",
                a.run_dir.display()
            )));
        }
    };
    let contents = match atitude_runtime::log::read(&a.run_dir.join("flight.mcap")) {
        Ok(c) => c,
        Err(e) => return Ok(End::Config(e.to_string())),
    };
    let report = atitude_analysis::latency::of_run(&sc, &contents.records);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    Ok(End::Ok)
}

fn report(a: ReportArgs) -> anyhow::Result<End> {
    let files = atitude_analysis::report::report(&a.run_dir)?;
    println!(
        "wrote {} ({} plots)",
        a.run_dir.join("report.md").display(),
        files.len() - 1
    );
    Ok(End::Ok)
}

/// The report at the end of a run; a failure to plot is reported, not fatal.
fn auto_report(dir: &Path, latency: Option<&atitude_analysis::latency::LatencyReport>) {
    match atitude_analysis::report::report_with(dir, latency) {
        Ok(files) => println!(
            "wrote {} and {} plots",
            dir.join("report.md").display(),
            files.len() - 1
        ),
        Err(e) => eprintln!("warning: no report: {e:#}"),
    }
}

fn mc(a: McArgs) -> anyhow::Result<End> {
    use atitude_launch::campaign::{Plan, run_campaign};
    use atitude_launch::matrix;
    if let Some(McCmd::Merge(m)) = a.cmd {
        return mc_merge(m);
    }
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 || a.runs == Some(0) {
        return Ok(End::Config("--jobs and --runs need at least 1".into()));
    }
    let prepare = |sc: Scenario, label: &Path| -> Result<Scenario, End> {
        sc.with_overrides(a.seed, a.duration)
            .map_err(|e| End::Config(format!("{}: command line: {e}", label.display())))
    };
    let plan = |runs: usize, dir: &Path| Plan {
        runs,
        range: 0..runs,
        jobs,
        multiprocess: a.multiprocess.then(|| dir.join("runs")),
        verbose: a.verbose,
    };
    if let Some(path) = &a.matrix {
        let (file, scs) = match matrix::load_matrix(path) {
            Ok(x) => x,
            Err(e) => return Ok(End::Config(e.to_string())),
        };
        let runs = a.runs.unwrap_or(file.runs);
        let dir = a
            .out
            .clone()
            .unwrap_or_else(|| Path::new("runs").join("matrix"));
        let mut prepared = Vec::new();
        for (case, sc) in file.cases.iter().zip(scs) {
            let mut sc = match prepare(sc, &case.scenario) {
                Ok(s) => s,
                Err(e) => return Ok(e),
            };
            if a.seed.is_none()
                && let Some(s) = file.seed
            {
                sc.seed = s;
            }
            prepared.push(sc);
        }
        let m = matrix::run_matrix(&file, prepared, &dir, runs, &plan, &mut |l| println!("{l}"))?;
        if m.interrupted {
            eprintln!("interrupted: every process stopped, shared memory removed");
            return Ok(End::Interrupted);
        }
        println!("\n{}", matrix::matrix_table(&m.rows, runs));
        let bad = m.rows.iter().filter(|r| !r.as_expected).count();
        println!(
            "{} cases in {:.1} s; {bad} not as expected; wrote {}/{{matrix.md,matrix.json}} and one folder per case",
            m.rows.len(),
            m.wall_s,
            dir.display()
        );
        return Ok(if a.check && bad > 0 {
            End::RequirementsNotMet
        } else {
            End::Ok
        });
    }
    let path = a
        .scenario
        .clone()
        .expect("clap requires SCENARIO without --matrix");
    let sc = match Scenario::load(&path) {
        Ok(s) => s,
        Err(e) => return Ok(End::Config(e.to_string())),
    };
    let sc = match prepare(sc, &path) {
        Ok(s) => s,
        Err(e) => return Ok(e),
    };
    let runs = a.runs.unwrap_or(20);
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(format!("mc-{}", sc.name)));
    if let Some(text) = &a.shard {
        let spec = match atitude_launch::shard::ShardSpec::parse(text, |v| std::env::var(v).ok()) {
            Ok(s) => s,
            Err(e) => return Ok(End::Config(e)),
        };
        return mc_shard(&sc, runs, spec, &dir, plan(runs, &dir));
    }
    println!(
        "{} — campaign of {runs} runs on {jobs} jobs{}, folder {}",
        runlog::header(&sc),
        if a.multiprocess {
            ", each run the multi-process loop"
        } else {
            ", in process"
        },
        dir.display()
    );
    let ran = run_campaign(&sc, &plan(runs, &dir));
    let c = &ran.campaign;
    print!("{c}");
    println!(
        "  ({runs} runs of {} s in {:.1} s wall: {:.0} runs per minute)",
        sc.duration_s,
        ran.wall_s,
        runs as f64 / ran.wall_s * 60.0
    );
    let files = atitude_analysis::campaign::write_outputs(&dir, &sc, c)?;
    println!(
        "wrote {} files to {}{}",
        files.len(),
        dir.display(),
        peak_memory()
    );
    if ran.interrupted {
        eprintln!("interrupted: every process stopped, shared memory removed");
        return Ok(End::Interrupted);
    }
    Ok(if a.check && !c.passed() {
        End::RequirementsNotMet
    } else {
        End::Ok
    })
}

/// `, peak memory N MB` (the process's high-water resident set), or
/// nothing where /proc does not say.
fn peak_memory() -> String {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map_or(String::new(), |kb| {
            format!(", peak memory {:.0} MB", kb / 1024.0)
        })
}

/// `atitude mc SCENARIO --shard I/K`: run the shard's runs, write its state.
fn mc_shard(
    sc: &Scenario,
    runs: usize,
    spec: atitude_launch::shard::ShardSpec,
    dir: &Path,
    plan: atitude_launch::campaign::Plan,
) -> anyhow::Result<End> {
    use atitude_launch::{campaign::Plan, campaign::run_runs, shard};
    let range = spec.range(runs);
    println!(
        "{} — shard {spec} of a campaign of {runs} runs: runs {}–{} (seeds {}–{}), {} jobs, folder {}",
        runlog::header(sc),
        range.start,
        range.end.saturating_sub(1),
        sc.seed.wrapping_add(range.start as u64),
        sc.seed.wrapping_add(range.end.saturating_sub(1) as u64),
        plan.jobs,
        dir.display()
    );
    let ran = run_runs(
        sc,
        &Plan {
            range: range.clone(),
            ..plan
        },
    );
    if ran.interrupted {
        eprintln!(
            "interrupted: no shard file written; every process stopped, shared memory removed"
        );
        return Ok(End::Interrupted);
    }
    let failed = ran.state.failed_runs();
    let path = match shard::write(dir, sc, runs, spec, ran.state) {
        Ok(p) => p,
        Err(e) => return Ok(End::Config(e.to_string())),
    };
    println!(
        "shard {spec}: {} runs in {:.1} s wall ({:.0} runs per minute), {failed} failed; wrote {}{}",
        range.len(),
        ran.wall_s,
        range.len() as f64 / ran.wall_s.max(1e-9) * 60.0,
        path.display(),
        peak_memory()
    );
    println!(
        "when every shard is done: atitude mc merge {}",
        dir.display()
    );
    Ok(End::Ok)
}

/// `atitude mc merge DIR...`.
fn mc_merge(a: MergeArgs) -> anyhow::Result<End> {
    use atitude_launch::shard;
    let merged = shard::find(&a.shards).and_then(|files| {
        let m = shard::merge(&files)?;
        Ok((files, m))
    });
    let (files, m) = match merged {
        Ok(x) => x,
        Err(e) => return Ok(End::Config(e.to_string())),
    };
    let dir = a.out.clone().unwrap_or_else(|| {
        let first = &a.shards[0];
        if first.is_dir() {
            first.clone()
        } else {
            first
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .map_or_else(|| PathBuf::from("."), Path::to_owned)
        }
    });
    let c = &m.campaign;
    println!(
        "{} — {} shards merged ({} files): campaign of {} runs",
        runlog::header(&m.scenario),
        m.shards,
        files.len(),
        c.runs_requested
    );
    print!("{c}");
    let written = atitude_analysis::campaign::write_outputs(&dir, &m.scenario, c)?;
    println!(
        "wrote {} files to {}{}",
        written.len(),
        dir.display(),
        peak_memory()
    );
    Ok(if a.check && !c.passed() {
        End::RequirementsNotMet
    } else {
        End::Ok
    })
}

fn replay(a: ReplayArgs) -> anyhow::Result<End> {
    use atitude_launch::replay;
    let can = replay::replayable(&LOOP);
    if !can.iter().any(|r| r.name == a.role) {
        let list: Vec<String> = can
            .iter()
            .map(|r| {
                let outs: Vec<&str> = r
                    .publishes
                    .iter()
                    .filter(|t| LOOP.logged().contains(t))
                    .map(|t| t.short())
                    .collect();
                format!("{} (→ {})", r.name, outs.join(", "))
            })
            .collect();
        return Ok(End::Config(format!(
            "--role {}: replay supports {}",
            a.role,
            list.join(", ")
        )));
    }
    if !a.log.exists() {
        return Ok(End::Config(format!("{}: no such log", a.log.display())));
    }
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    let r = replay::replay(&LOOP, &a.log, &a.role, a.with.as_deref(), &a.args)?;
    print!("{r}");
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&r)? + "\n")?;
    }
    let must_match = a.with.is_none() || a.check;
    Ok(if must_match && !r.identical {
        End::RequirementsNotMet
    } else {
        End::Ok
    })
}

fn clean(a: CleanArgs) -> anyhow::Result<End> {
    let removed = atitude_runtime::domain::clean_stale(a.all);
    if removed.is_empty() {
        println!("nothing to clean");
    }
    for d in removed {
        println!("removed iceoryx2 resources of domain {}", d.name());
    }
    Ok(End::Ok)
}

/// The command line, with the help texts that name the loop's roles made
/// from its graph.
fn parse() -> Cli {
    use clap::{CommandFactory, FromArgMatches};
    let roles = LOOP.names().join(", ");
    let codes: Vec<String> = LOOP
        .roles()
        .iter()
        .map(|r| format!("{} {}", exit::role_failed(r), r.name))
        .collect();
    let long = format!(
        "Three-axis attitude control from the small-angle kinematics alone (Ferraresi & Orlando, INPE).\n\n\
`atitude sim` runs a scenario in one process; `atitude run` runs the same scenario as {} processes \
({roles}) over iceoryx2 shared memory, and gives the same trajectory bit for bit.\n\n\
Exit codes: {} done, {} error, {} bad scenario or arguments; a role of `atitude run` failed: {}; \
{} the Zenoh bridge of a multi-host run failed; {} the live viewer (--live) failed; {} interrupted.",
        LOOP.roles().len(),
        exit::DONE,
        exit::FAILED,
        exit::CONFIG,
        codes.join(", "),
        exit::role_failed(&BRIDGE),
        exit::role_failed(&VIEWER),
        exit::INTERRUPTED
    );
    let replayable: Vec<&str> = atitude_launch::replay::replayable(&LOOP)
        .iter()
        .map(|r| r.name)
        .collect();
    let cmd = Cli::command()
        .long_about(long)
        .mut_subcommand("replay", |c| {
            c.mut_arg("role", |a| {
                a.help(format!("The role to replay: {}", replayable.join(", ")))
            })
        });
    Cli::from_arg_matches(&cmd.get_matches()).unwrap_or_else(|e| e.exit())
}

fn main() -> ExitCode {
    // a closed pipe (`atitude sim … | head`) ends the program quietly, as
    // for any Unix tool, instead of a panic on the next print
    // SAFETY: restoring the default disposition of SIGPIPE at start-up.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = parse();
    // the command's own events (ATITUDE_LOG=debug shows the phases of a run)
    atitude_runtime::init_tracing_with("atitude", "warn");
    let r = match cli.cmd {
        Cmd::Sim(a) => sim(a),
        Cmd::Run(a) => run(a),
        Cmd::Export(a) => export(a),
        Cmd::Repair(a) => repair(a),
        Cmd::Clean(a) => clean(a),
        Cmd::Latency(a) => latency(a),
        Cmd::Report(a) => report(a),
        Cmd::Mc(a) => mc(a),
        Cmd::Replay(a) => replay(a),
    };
    let end = r.unwrap_or_else(|e| {
        eprintln!("error: {e:#}");
        End::Failed
    });
    if let End::Config(msg) = &end {
        eprintln!("error: {msg}");
    }
    ExitCode::from(end.code())
}
