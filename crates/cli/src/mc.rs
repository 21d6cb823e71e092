//! `atitude mc`: Monte Carlo campaigns (in one process per job, or each run
//! a full multi-process loop in its own iceoryx2 domain) and the robustness
//! matrix of method.md §10.2 T8. The statistics are those of
//! [`atitude_sim::campaign`]; this module runs them, writes the campaign
//! folder (`campaign.json`, `runs.csv`, `epochs.csv`, `report.md`, plots) and
//! prints the tables.

use std::fmt::Write as _;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use anyhow::Context;
use atitude_sim::Scenario;
use atitude_sim::campaign::{Campaign, EpochRow, InProcess, RunOne, RunRow, STATES, campaign};
use atitude_sim::harness::Observer;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::launch::{self, Outcome};
use crate::report::{AXES, Area, COLORS, H, W, err, font, range};

/// Each run as seven processes, in its own domain and run folder
/// (`<dir>/run-NNNN`).
pub struct MultiProcess {
    pub dir: PathBuf,
    /// Set on Ctrl-C: the remaining runs are not started.
    pub interrupted: AtomicBool,
}

impl RunOne for MultiProcess {
    fn run(&self, index: usize, sc: &Scenario, obs: &mut dyn Observer) -> Result<(), String> {
        if self.interrupted.load(Ordering::Relaxed) {
            return Err("not started: the campaign was interrupted".into());
        }
        launch::check_scheduling(sc, &atitude_sim::scenario::ROLES)?;
        let dir = self.dir.join(format!("run-{index:04}"));
        match launch::run_observed(sc, &dir, None, false, obs, |_| {}) {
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
    pub runs: usize,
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

/// Run the campaign of `sc` with a progress bar.
pub fn run_campaign(sc: &Scenario, plan: &Plan) -> Ran {
    let bar = crate::progress::RunsBar::new(plan.runs);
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
                && let Some(s) = &row.summary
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
    let (campaign, interrupted) = match &plan.multiprocess {
        None => (campaign(sc, plan.runs, plan.jobs, &InProcess, &done), false),
        Some(dir) => {
            let mp = MultiProcess {
                dir: dir.clone(),
                interrupted: AtomicBool::new(false),
            };
            let c = campaign(sc, plan.runs, plan.jobs, &mp, &done);
            (c, mp.interrupted.load(Ordering::Relaxed))
        }
    };
    bar.finish();
    Ran {
        campaign,
        interrupted,
        wall_s: t0.elapsed().as_secs_f64(),
    }
}

/// Write `campaign.json`, `runs.csv`, `epochs.csv`, the plots and
/// `report.md` into `dir`; returns the files written. A failure to plot
/// (no font) is reported in `report.md`, not fatal.
pub fn write_outputs(dir: &Path, sc: &Scenario, c: &Campaign) -> anyhow::Result<Vec<PathBuf>> {
    fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut files = Vec::new();
    let path = dir.join("campaign.json");
    fs::write(&path, serde_json::to_string_pretty(c)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    files.push(path);
    let path = dir.join("scenario.toml");
    fs::write(&path, launch::resolved(sc)?)
        .with_context(|| format!("writing {}", path.display()))?;
    files.push(path);
    files.push(write_runs_csv(dir, c)?);
    files.push(write_epochs_csv(dir, c)?);
    let plots = plots(dir, c);
    let mut md = String::new();
    let _ = writeln!(md, "# Campaign `{}`\n", c.scenario);
    let _ = writeln!(
        md,
        "{} runs, seeds {}–{}; {} ok, {} failed. Scenario: `scenario.toml`. Definitions: docs/campaigns.md.\n",
        c.runs_requested,
        c.seed,
        c.seed + c.runs_requested.saturating_sub(1) as u64,
        c.runs_ok,
        c.runs_failed
    );
    let _ = writeln!(md, "```\n{c}```\n");
    match &plots {
        Ok(p) => {
            for (file, caption) in p {
                let _ = writeln!(
                    md,
                    "## {caption}\n\n![{caption}]({})\n",
                    file.file_name().unwrap_or_default().to_string_lossy()
                );
            }
        }
        Err(e) => {
            let _ = writeln!(md, "No plots: {e:#}\n");
        }
    }
    let path = dir.join("report.md");
    fs::write(&path, md).with_context(|| format!("writing {}", path.display()))?;
    files.push(path);
    if let Ok(p) = plots {
        files.extend(p.into_iter().map(|(f, _)| f));
    }
    Ok(files)
}

fn write_runs_csv(dir: &Path, c: &Campaign) -> anyhow::Result<PathBuf> {
    let path = dir.join("runs.csv");
    let mut f = std::io::BufWriter::new(
        fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?,
    );
    let mut head = "index,seed,ok".to_string();
    for a in AXES {
        head += &format!(",pointing_p997_{a}_deg");
    }
    for a in AXES {
        head += &format!(",rate_p997_{a}_deg_s");
    }
    head +=
        ",settling_s,saturated_fraction,max_wheel_momentum_nms,nees_mean,requirements_met,error";
    writeln!(f, "{head}")?;
    for r in &c.runs {
        match &r.summary {
            Some(s) => {
                let p = s.pointing_p997_deg;
                let q = s.rate_p997_deg_s;
                writeln!(
                    f,
                    "{},{},1,{},{},{},{},{},{},{},{},{},{},{},",
                    r.index,
                    r.seed,
                    p[0],
                    p[1],
                    p[2],
                    q[0],
                    q[1],
                    q[2],
                    s.settling_s.map_or(String::new(), |v| v.to_string()),
                    s.saturated_fraction,
                    s.max_wheel_momentum_nms,
                    s.nees_mean,
                    s.requirements_met as u8
                )?;
            }
            None => writeln!(
                f,
                "{},{},0,,,,,,,,,,,,\"{}\"",
                r.index,
                r.seed,
                r.error.as_deref().unwrap_or("").replace('"', "'")
            )?,
        }
    }
    f.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

fn write_epochs_csv(dir: &Path, c: &Campaign) -> anyhow::Result<PathBuf> {
    let path = dir.join("epochs.csv");
    let mut f = std::io::BufWriter::new(
        fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?,
    );
    let mut head =
        "t_s,in_window,runs,nees_mean,nees_lo,nees_hi,nis_mean,nis_lo,nis_hi".to_string();
    for s in STATES {
        let u = if s.starts_with("drift") {
            "deg_h"
        } else {
            "deg"
        };
        head += &format!(",{s}_err_min_{u},{s}_err_max_{u},{s}_err_rms_{u},{s}_sigma_rms_{u}");
    }
    writeln!(f, "{head}")?;
    for e in &c.epochs {
        let mut line = format!(
            "{},{},{},{},{},{},{},{},{}",
            e.t_s,
            e.in_window as u8,
            e.runs,
            e.nees_mean,
            e.nees_band[0],
            e.nees_band[1],
            e.nis_mean,
            e.nis_band[0],
            e.nis_band[1]
        );
        for i in 0..6 {
            let _ = write!(
                line,
                ",{},{},{},{}",
                e.err_min[i], e.err_max[i], e.err_rms[i], e.sigma_rms[i]
            );
        }
        writeln!(f, "{line}")?;
    }
    f.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// The legend box, the same on every campaign plot.
fn legend<'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
    pos: SeriesLabelPosition,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)
}

fn save(
    path: &Path,
    rows: usize,
    draw: impl FnOnce(&[Area<'_>]) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (W, H * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let areas = root.split_evenly((rows, 1));
    draw(&areas)?;
    root.present().map_err(err)?;
    Ok(())
}

/// At most this many points per line.
const MAX_POINTS: usize = 4000;

fn thin(e: &[EpochRow]) -> impl Iterator<Item = &EpochRow> {
    e.iter().step_by(e.len().div_ceil(MAX_POINTS).max(1))
}

/// The campaign plots, with their captions.
fn plots(dir: &Path, c: &Campaign) -> anyhow::Result<Vec<(PathBuf, String)>> {
    font()?;
    let mut out = Vec::new();
    if c.epochs.len() >= 2 {
        let p = dir.join("nees.png");
        save(&p, 2, |a| {
            nees_panel(&a[0], c, "6-state NEES, run-averaged", |e| {
                (e.nees_mean, e.nees_band)
            })?;
            nees_panel(&a[1], c, "NIS, run-averaged", |e| (e.nis_mean, e.nis_band))
        })?;
        out.push((
            p,
            "Run-averaged NEES and NIS over time, with the 95 % χ² band".into(),
        ));
        let p = dir.join("envelopes.png");
        save(&p, 3, |a| {
            for i in 0..3 {
                envelope_panel(&a[i], c, i)?;
            }
            Ok(())
        })?;
        out.push((
            p,
            "Estimation error of every run (envelope) against ±3√P".into(),
        ));
    }
    if let (Some((angles, rates)), Some(s)) = (&c.window_samples, &c.pooled)
        && !angles[0].is_empty()
    {
        let p = dir.join("histograms.png");
        save(&p, 2, |a| {
            hist_panel(
                &a[0],
                "pooled steady-state |angle| (all runs) against the pointing requirement",
                "|angle| [deg]",
                angles,
                &s.pointing_limit_deg,
                &s.pointing_p997_deg,
            )?;
            hist_panel(
                &a[1],
                "pooled steady-state |rate relative to O| against the rate requirement",
                "|rate| [deg/s]",
                rates,
                &s.rate_limit_deg_s,
                &s.rate_p997_deg_s,
            )
        })?;
        out.push((
            p,
            "Pooled pointing and rate errors, p99.7 and the requirement lines".into(),
        ));
    }
    Ok(out)
}

fn nees_panel(
    area: &Area<'_>,
    c: &Campaign,
    what: &str,
    f: impl Fn(&EpochRow) -> (f64, [f64; 2]),
) -> anyhow::Result<()> {
    let t_end = c.epochs.last().map_or(1.0, |e| e.t_s);
    let hi = c
        .epochs
        .iter()
        .filter(|e| e.in_window)
        .map(|e| {
            let (m, b) = f(e);
            m.max(b[1])
        })
        .fold(0.0, f64::max)
        * 1.3;
    let hi = if hi > 0.0 { hi } else { 10.0 };
    let clip = |v: f64| v.clamp(0.0, hi);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{what} over {} runs, with its 95 % band", c.runs_ok),
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..t_end, 0f64..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(what)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    let grey = RGBColor(120, 120, 120);
    for k in 0..2 {
        let s = chart
            .draw_series(LineSeries::new(
                thin(&c.epochs).map(|e| (e.t_s, clip(f(e).1[k]))),
                grey.stroke_width(2),
            ))
            .map_err(err)?;
        if k == 0 {
            s.label("95 % band").legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(2))
            });
        }
    }
    chart
        .draw_series(LineSeries::new(
            thin(&c.epochs).map(|e| (e.t_s, clip(f(e).0))),
            COLORS[0].stroke_width(1),
        ))
        .map_err(err)?
        .label("run average")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], COLORS[0].stroke_width(2)));
    if let Some(w) = c.epochs.iter().find(|e| e.in_window) {
        let t = w.t_s;
        chart
            .draw_series(LineSeries::new(
                [(t, 0.0), (t, hi)],
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(err)?
            .label("steady-state window starts")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.5).stroke_width(1))
            });
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

fn envelope_panel(area: &Area<'_>, c: &Campaign, i: usize) -> anyhow::Result<()> {
    let t_end = c.epochs.last().map_or(1.0, |e| e.t_s);
    // the y range from the steady part: the first tenth of the run (P₀,
    // acquisition) would flatten everything else
    let t_from = 0.1 * t_end;
    let (lo, hi) = range(c.epochs.iter().filter(|e| e.t_s >= t_from).flat_map(|e| {
        [
            e.err_min[i],
            e.err_max[i],
            3.0 * e.sigma_rms[i],
            -3.0 * e.sigma_rms[i],
        ]
    }));
    let m = hi.abs().max(lo.abs());
    let clip = |v: f64| v.clamp(-m, m);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "{} estimation error: every run's min–max envelope, rms, ±3√P ({} runs)",
                AXES[i], c.runs_ok
            ),
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0f64..t_end, -m..m)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(format!("{} error [deg]", AXES[i]))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    let pts: Vec<&EpochRow> = thin(&c.epochs).collect();
    let mut poly: Vec<(f64, f64)> = pts.iter().map(|e| (e.t_s, clip(e.err_max[i]))).collect();
    poly.extend(pts.iter().rev().map(|e| (e.t_s, clip(e.err_min[i]))));
    let fill = COLORS[i].mix(0.25);
    chart
        .draw_series(std::iter::once(Polygon::new(poly, fill.filled())))
        .map_err(err)?
        .label("min–max over the runs")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], fill.filled()));
    chart
        .draw_series(LineSeries::new(
            pts.iter().map(|e| (e.t_s, clip(e.err_rms[i]))),
            COLORS[i].stroke_width(2),
        ))
        .map_err(err)?
        .label("rms over the runs")
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], COLORS[i].stroke_width(2))
        });
    for sign in [1.0, -1.0] {
        let s = chart
            .draw_series(LineSeries::new(
                pts.iter()
                    .map(|e| (e.t_s, clip(sign * 3.0 * e.sigma_rms[i]))),
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
        if sign > 0.0 {
            s.label("±3√P").legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1))
            });
        }
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

fn hist_panel(
    area: &Area<'_>,
    title: &str,
    xlabel: &str,
    samples: &[Vec<f64>; 3],
    limits: &[f64; 3],
    p997: &[f64; 3],
) -> anyhow::Result<()> {
    let lo_v = samples
        .iter()
        .flat_map(|s| s.iter().copied())
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let hi_v = samples
        .iter()
        .flat_map(|s| s.iter().copied())
        .chain(limits.iter().copied())
        .fold(0.0, f64::max);
    let x0 = 10f64.powf((lo_v.max(hi_v * 1e-4)).log10().floor());
    let x1 = 10f64.powf((hi_v * 1.5).log10().ceil());
    let nb = 60usize;
    let edges: Vec<f64> = (0..=nb)
        .map(|k| x0 * (x1 / x0).powf(k as f64 / nb as f64))
        .collect();
    let mut curves = Vec::new();
    let mut ymax = 1.0f64;
    for s in samples {
        let mut counts = vec![0usize; nb];
        let lk = (x1 / x0).ln();
        for &v in s {
            let k = ((v.max(x0) / x0).ln() / lk * nb as f64).floor() as usize;
            counts[k.min(nb - 1)] += 1;
        }
        let n = s.len().max(1) as f64;
        let pts: Vec<(f64, f64)> = edges
            .windows(2)
            .zip(&counts)
            .flat_map(|(w, &c)| {
                let y = 100.0 * c as f64 / n;
                [(w[0], y), (w[1], y)]
            })
            .collect();
        ymax = pts.iter().map(|p| p.1).fold(ymax, f64::max);
        curves.push(pts);
    }
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((x0..x1).log_scale(), 0f64..ymax * 1.15)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc("samples per bin [%]")
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (i, pts) in curves.iter().enumerate() {
        let c = COLORS[i];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(err)?
            .label(format!("{} (p99.7 {:.2e})", AXES[i], p997[i]))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(
                [(p997[i], 0.0), (p997[i], ymax * 1.15)],
                c.mix(0.6).stroke_width(1),
            ))
            .map_err(err)?;
    }
    let mut seen: Vec<f64> = Vec::new();
    for &l in limits {
        if seen.contains(&l) {
            continue;
        }
        seen.push(l);
        let axes: Vec<&str> = (0..3)
            .filter(|&j| limits[j] == l)
            .map(|j| AXES[j])
            .collect();
        chart
            .draw_series(LineSeries::new(
                [(l, 0.0), (l, ymax * 1.15)],
                BLACK.stroke_width(3),
            ))
            .map_err(err)?
            .label(format!("requirement {l:.1e} ({})", axes.join(", ")))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(3))
            });
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)
}

// ---------------------------------------------------------------- matrix

/// What a case of the matrix should do against the requirements (T5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Pass,
    Fail,
}

/// `launch/matrix.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MatrixFile {
    /// Runs per case (`--runs` overrides).
    #[serde(default = "default_runs")]
    pub runs: usize,
    /// First seed of every case (else each scenario's own seed).
    pub seed: Option<u64>,
    #[serde(rename = "case")]
    pub cases: Vec<Case>,
}

fn default_runs() -> usize {
    20
}

/// One row of the matrix.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    pub name: String,
    /// Scenario file, relative to the matrix file.
    pub scenario: PathBuf,
    /// method.md §9's verdict against the requirements.
    pub paper: Verdict,
    /// §9's words.
    pub paper_text: String,
    /// What this implementation is expected to give, when it differs from
    /// `paper` (then `note` says why).
    pub expect: Option<Verdict>,
    pub note: Option<String>,
}

/// One computed row.
#[derive(Debug, Clone, Serialize)]
pub struct MatrixRow {
    pub name: String,
    pub scenario: String,
    pub runs_ok: usize,
    pub runs_failed: usize,
    pub pointing_p997_deg: [f64; 3],
    pub rate_p997_deg_s: [f64; 3],
    pub pointing_ok: [bool; 3],
    pub rate_ok: [bool; 3],
    pub worst_run_ok: bool,
    pub saturated_fraction: f64,
    pub settling_max_s: Option<f64>,
    pub nees_mean: f64,
    pub verdict: Verdict,
    pub paper: Verdict,
    pub paper_text: String,
    pub expect: Verdict,
    /// `verdict == expect`.
    pub as_expected: bool,
    pub note: Option<String>,
}

/// Why a matrix file was refused.
#[derive(Debug, thiserror::Error)]
pub enum MatrixError {
    #[error("{path}: {reason}")]
    Read { path: String, reason: String },
    #[error("{path}: case `{case}`: {reason}")]
    Case {
        path: String,
        case: String,
        reason: String,
    },
}

/// Load a matrix file and every scenario it names.
pub fn load_matrix(path: &Path) -> Result<(MatrixFile, Vec<Scenario>), MatrixError> {
    let p = path.display().to_string();
    let text = fs::read_to_string(path).map_err(|e| MatrixError::Read {
        path: p.clone(),
        reason: e.to_string(),
    })?;
    let m: MatrixFile = toml::from_str(&text).map_err(|e| MatrixError::Read {
        path: p.clone(),
        reason: e.to_string().trim_end().to_string(),
    })?;
    if m.cases.is_empty() {
        return Err(MatrixError::Read {
            path: p,
            reason: "no [[case]]".into(),
        });
    }
    if m.runs == 0 {
        return Err(MatrixError::Read {
            path: p,
            reason: "runs = 0: at least one run per case".into(),
        });
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let mut scs = Vec::new();
    for c in &m.cases {
        let case_err = |reason: String| MatrixError::Case {
            path: p.clone(),
            case: c.name.clone(),
            reason,
        };
        if c.expect.is_some_and(|e| e != c.paper) && c.note.is_none() {
            return Err(case_err(
                "`expect` differs from `paper`: add a `note` saying why".into(),
            ));
        }
        let sc = Scenario::load(&base.join(&c.scenario)).map_err(|e| case_err(e.to_string()))?;
        scs.push(sc);
    }
    Ok((m, scs))
}

/// The row of a finished case.
pub fn matrix_row(case: &Case, sc: &Scenario, c: &Campaign) -> MatrixRow {
    let nan3 = [f64::NAN; 3];
    let s = c.pooled.as_ref();
    let met = c.requirements.as_ref().is_some_and(|r| r.met) && c.runs_failed == 0;
    let verdict = if met { Verdict::Pass } else { Verdict::Fail };
    let expect = case.expect.unwrap_or(case.paper);
    MatrixRow {
        name: case.name.clone(),
        scenario: case.scenario.display().to_string(),
        runs_ok: c.runs_ok,
        runs_failed: c.runs_failed,
        pointing_p997_deg: s.map_or(nan3, |s| s.pointing_p997_deg),
        rate_p997_deg_s: s.map_or(nan3, |s| s.rate_p997_deg_s),
        pointing_ok: s.map_or([false; 3], |s| s.pointing_ok),
        rate_ok: s.map_or([false; 3], |s| s.rate_ok),
        worst_run_ok: c.requirements.as_ref().is_some_and(|r| r.worst_run_ok),
        saturated_fraction: s.map_or(f64::NAN, |s| s.saturated_fraction),
        settling_max_s: c.settling.max_s,
        nees_mean: c.consistency.as_ref().map_or(f64::NAN, |t| t.nees_mean),
        verdict,
        paper: case.paper,
        paper_text: case.paper_text.clone(),
        expect,
        as_expected: verdict == expect,
        note: case.note.clone(),
    }
    .with_name_of(sc)
}

impl MatrixRow {
    fn with_name_of(mut self, sc: &Scenario) -> Self {
        if self.name.is_empty() {
            self.name = sc.name.clone();
        }
        self
    }
}

fn v(ok: bool) -> &'static str {
    if ok { "" } else { "✗" }
}

/// The matrix as a Markdown table (printed and written to `matrix.md`).
pub fn matrix_table(rows: &[MatrixRow], runs: usize) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "Robustness matrix (method.md §10.2 T8), {runs} runs per case; p99.7 pooled over the runs' steady-state samples; ✗ = above the limit (1° pointing; 3e-3/3e-3/5e-3 °/s rate)\n"
    );
    let _ = writeln!(
        t,
        "| case | pointing p99.7 r/p/y [deg] | rate p99.7 r/p/y [deg/s] | sat. | verdict | method.md §9 | as expected |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|---|");
    for r in rows {
        let p = r.pointing_p997_deg;
        let q = r.rate_p997_deg_s;
        let verdict = match r.verdict {
            Verdict::Pass => "pass",
            Verdict::Fail => "FAIL",
        };
        let expected = match (r.as_expected, r.expect == r.paper) {
            (true, true) => "yes".to_string(),
            (true, false) => "yes, differs from §9 (note)".to_string(),
            (false, _) => "**NO**".to_string(),
        };
        let _ = writeln!(
            t,
            "| {} | {:.3}{} / {:.3}{} / {:.3}{} | {:.2e}{} / {:.2e}{} / {:.2e}{} | {:.1} % | {verdict}{} | {} | {expected} |",
            r.name,
            p[0],
            v(r.pointing_ok[0]),
            p[1],
            v(r.pointing_ok[1]),
            p[2],
            v(r.pointing_ok[2]),
            q[0],
            v(r.rate_ok[0]),
            q[1],
            v(r.rate_ok[1]),
            q[2],
            v(r.rate_ok[2]),
            100.0 * r.saturated_fraction,
            if r.runs_failed > 0 {
                format!(" ({} runs failed)", r.runs_failed)
            } else {
                String::new()
            },
            r.paper_text,
        );
    }
    let notes: Vec<&MatrixRow> = rows.iter().filter(|r| r.note.is_some()).collect();
    if !notes.is_empty() {
        let _ = writeln!(t, "\nNotes:");
        for r in notes {
            let _ = writeln!(t, "- {}: {}", r.name, r.note.as_deref().unwrap_or(""));
        }
    }
    t
}
