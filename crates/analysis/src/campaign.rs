//! The campaign folder: `campaign.json`, `runs.csv`, `epochs.csv`, the
//! plots (run-averaged NEES against its χ² band, the error envelopes, the
//! histograms of the per-run figures) and `report.md`. The statistics are
//! those of [`atitude_sim::campaign`].

use std::fmt::Write as _;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use atitude_model::Nanos;
use atitude_scenario::Scenario;
use atitude_sim::campaign::{Campaign, EpochRow, STATES};
use plotters::prelude::*;

use crate::plot::{AXES, Area, COLORS, err, font, legend, page, range};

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
    fs::write(&path, sc.resolved_toml()?).with_context(|| format!("writing {}", path.display()))?;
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
        match &r.figures {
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
                    s.settling_s
                        .map_or(String::new(), |v| Nanos::from_s(v).to_string()),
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
            // the epoch's exact time (t_s is its integer nanoseconds × 1e-9)
            Nanos::from_s(e.t_s),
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
        page(&p, 2, |a| {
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
        page(&p, 3, |a| {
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
    if let (Some((angles, rates)), Some(s)) = (&c.distributions, &c.pooled)
        && !angles[0].is_empty()
    {
        let p = dir.join("histograms.png");
        page(&p, 2, |a| {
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
    buckets: &[Vec<(f64, u64)>; 3],
    limits: &[f64; 3],
    p997: &[f64; 3],
) -> anyhow::Result<()> {
    let values = || buckets.iter().flat_map(|s| s.iter().map(|b| b.0));
    let lo_v = values().filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min);
    let hi_v = values().chain(limits.iter().copied()).fold(0.0, f64::max);
    let x0 = 10f64.powf((lo_v.max(hi_v * 1e-4)).log10().floor());
    let x1 = 10f64.powf((hi_v * 1.5).log10().ceil());
    let nb = 60usize;
    let edges: Vec<f64> = (0..=nb)
        .map(|k| x0 * (x1 / x0).powf(k as f64 / nb as f64))
        .collect();
    let mut curves = Vec::new();
    let mut ymax = 1.0f64;
    for s in buckets {
        // the sketch's buckets (2⁻¹⁰ wide) into 60 log bins
        let mut counts = vec![0u64; nb];
        let lk = (x1 / x0).ln();
        for &(v, c) in s {
            let k = ((v.max(x0) / x0).ln() / lk * nb as f64).floor() as usize;
            counts[k.min(nb - 1)] += c;
        }
        let n = counts.iter().sum::<u64>().max(1) as f64;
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
