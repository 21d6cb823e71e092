//! `atitude`: attitude control flight software of Ferraresi & Orlando (INPE)
//! as separate processes over iceoryx2, and its in-process twin.

use std::fs;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use atitude_sim::summary::Summary;
use atitude_sim::trajectory::Trajectory;
use atitude_sim::{Accumulator, Components, Scenario, ScenarioError};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "atitude", version, about = "Three-axis attitude control from the small-angle kinematics alone (Ferraresi & Orlando, INPE)", long_about = None)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario in one process (the reference the multi-process loop must match bit for bit).
    Sim(SimArgs),
}

#[derive(clap::Args)]
struct SimArgs {
    /// Scenario file (TOML), e.g. launch/nominal.toml.
    scenario: PathBuf,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override the simulated duration, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Write trajectory.csv, summary.txt and summary.json to this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write the summary as JSON to this file.
    #[arg(long)]
    summary_json: Option<PathBuf>,
    /// Exit with status 1 when the requirements are not met.
    #[arg(long)]
    check: bool,
}

/// A configuration error: exit code 2.
struct ConfigError(String);

fn load(path: &Path, seed: Option<u64>, duration: Option<f64>) -> Result<Scenario, ConfigError> {
    let sc = Scenario::load(path).map_err(|e: ScenarioError| ConfigError(e.to_string()))?;
    sc.with_overrides(seed, duration)
        .map_err(|e| ConfigError(format!("{}: command line: {e}", path.display())))
}

fn header(sc: &Scenario) -> String {
    let mode = if sc.open_loop.is_some() {
        "open loop (torque profile)".to_string()
    } else {
        format!(
            "law {:?}, Δt {} s",
            sc.controller.law, sc.controller.period_s
        )
    };
    format!(
        "{}: seed {}, {} s simulated, {mode}",
        sc.name, sc.seed, sc.duration_s
    )
}

fn write_summary(dir: &Path, sc: &Scenario, s: &Summary) -> anyhow::Result<()> {
    fs::write(dir.join("summary.txt"), format!("{}\n{s}\n", header(sc)))
        .with_context(|| format!("writing {}", dir.join("summary.txt").display()))?;
    write_json(&dir.join("summary.json"), s)
}

fn write_json(path: &Path, s: &Summary) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(s)?;
    fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

fn sim(a: SimArgs) -> anyhow::Result<Result<bool, ConfigError>> {
    let sc = match load(&a.scenario, a.seed, a.duration) {
        Ok(s) => s,
        Err(e) => return Ok(Err(e)),
    };
    let mut comps = match Components::new(&sc) {
        Ok(c) => c,
        Err(e) => return Ok(Err(ConfigError(e.to_string()))),
    };
    let n = sc.n_steps();
    let mut acc = Accumulator::new(&sc.summary, n as usize + 1);
    let t0 = Instant::now();
    if let Some(dir) = &a.out {
        fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join("trajectory.csv");
        let f = fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let traj = Trajectory::new(BufWriter::with_capacity(1 << 20, f))?;
        let mut obs = (acc, traj);
        atitude_sim::run(&mut comps, n, &mut obs);
        let (a2, traj) = obs;
        acc = a2;
        traj.finish()
            .with_context(|| format!("writing {}", path.display()))?;
    } else {
        atitude_sim::run(&mut comps, n, &mut acc);
    }
    let summary = acc.summary();
    let wall = t0.elapsed().as_secs_f64();
    println!("{}", header(&sc));
    println!("{summary}");
    println!("  ({:.0} simulated s per wall s)", sc.duration_s / wall);
    if let Some(dir) = &a.out {
        write_summary(dir, &sc, &summary)?;
        println!(
            "wrote {}/{{trajectory.csv,summary.txt,summary.json}}",
            dir.display()
        );
    }
    if let Some(p) = &a.summary_json {
        write_json(p, &summary)?;
    }
    Ok(Ok(!a.check || summary.requirements_met))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Sim(a) => sim(a),
    };
    match r {
        Ok(Ok(true)) => ExitCode::SUCCESS,
        Ok(Ok(false)) => ExitCode::from(1),
        Ok(Err(ConfigError(msg))) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
