//! `atitude report RUN_DIR`: `report.md` and PNG plots of a run folder
//! written by `atitude sim --out` or `atitude run`: the paper's Fig. 2
//! (true angles), Fig. 3 (true body rates), Fig. 4 per axis (estimation
//! error with ±1σ and ±3σ), drifts, wheel torques and momenta, pointing and
//! rate against the requirement lines, and the latency of every hop by
//! percentile.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use atitude_scenario::Scenario;
use plotters::prelude::*;

use crate::plot::{AXES, Area, COLORS, err, font, legend, range};

/// Points per series at most (the CSV has one row per 0.1 s).
const MAX_POINTS: usize = 5000;

/// The trajectory file, column by column.
struct Traj {
    cols: HashMap<String, Vec<f64>>,
}

impl Traj {
    fn load(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut lines = text.lines();
        let names: Vec<String> = lines
            .next()
            .context("empty trajectory")?
            .split(',')
            .map(str::to_string)
            .collect();
        let mut data: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
        for (i, l) in lines.enumerate() {
            for (j, v) in l.split(',').enumerate() {
                let x: f64 = v
                    .parse()
                    .with_context(|| format!("{}:{}: `{v}`", path.display(), i + 2))?;
                if let Some(c) = data.get_mut(j) {
                    c.push(x);
                }
            }
        }
        Ok(Self {
            cols: names.into_iter().zip(data).collect(),
        })
    }

    fn col(&self, name: &str) -> anyhow::Result<&[f64]> {
        self.cols
            .get(name)
            .map(Vec::as_slice)
            .with_context(|| format!("trajectory has no column `{name}`"))
    }
}

fn series(t: &[f64], y: &[f64], f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    t.iter()
        .zip(y)
        .step_by(crate::plot::stride(t.len(), MAX_POINTS))
        .map(|(&a, &b)| (a, f(b)))
        .collect()
}

/// A line: legend (empty = none), points, colour, thin.
type Line = (String, Vec<(f64, f64)>, RGBColor, bool);
/// A line of a log panel: legend, points, colour.
type LogLine = (String, Vec<(f64, f64)>, RGBColor);

/// One panel: lines over time.
fn panel(
    area: &Area<'_>,
    title: &str,
    ylabel: &str,
    t_end: f64,
    lines: &[Line],
    hlines: &[(f64, RGBColor)],
) -> anyhow::Result<()> {
    let (lo, hi) = range(
        lines
            .iter()
            .flat_map(|l| l.1.iter().map(|p| p.1))
            .chain(hlines.iter().map(|h| h.0)),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0f64..t_end, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(ylabel)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (name, pts, color, dashed) in lines {
        let style = color.stroke_width(if *dashed { 1 } else { 2 });
        let s = chart
            .draw_series(LineSeries::new(pts.iter().copied(), style))
            .map_err(err)?;
        if !name.is_empty() {
            // the legend's line as thick as the series' own
            s.label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    for (y, color) in hlines {
        chart
            .draw_series(LineSeries::new(
                [(0.0, *y), (t_end, *y)],
                color.stroke_width(1),
            ))
            .map_err(err)?;
    }
    if lines.iter().any(|l| !l.0.is_empty()) {
        // upper right: the transients are at the left, and at the right the
        // settled traces are usually below the top of the range, where the
        // default (middle right) legend would hide them
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// A panel of |x| on a log scale with a requirement line per axis.
fn log_panel(
    area: &Area<'_>,
    title: &str,
    ylabel: &str,
    t_end: f64,
    lines: &[LogLine],
    limits: &[(String, f64, RGBColor)],
) -> anyhow::Result<()> {
    let floor = 1e-7;
    let hi = lines
        .iter()
        .flat_map(|l| l.1.iter().map(|p| p.1))
        .chain(limits.iter().map(|l| l.1))
        .fold(floor, f64::max)
        * 2.0;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0f64..t_end, (floor..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(ylabel)
        .label_style(("sans-serif", 14))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(err)?;
    for (name, pts, color) in lines {
        let c = *color;
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|&(t, y)| (t, y.max(floor))),
                c.stroke_width(1),
            ))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    for (name, y, color) in limits {
        let c = *color;
        chart
            .draw_series(LineSeries::new([(0.0, *y), (t_end, *y)], c.stroke_width(3)))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, yy)| {
                PathElement::new(vec![(x, yy), (x + 20, yy)], c.stroke_width(3))
            });
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// One line per axis: legend `legend(name)`, column `column(name)` mapped by `f`.
fn axis_lines(
    tj: &Traj,
    t: &[f64],
    names: [&str; 3],
    legend: impl Fn(&str) -> String,
    column: impl Fn(&str) -> String,
    f: impl Fn(f64) -> f64 + Copy,
) -> anyhow::Result<Vec<Line>> {
    names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            Ok((
                legend(n),
                series(t, tj.col(&column(n))?, f),
                COLORS[i],
                false,
            ))
        })
        .collect()
}

/// The same for a log panel.
fn log_lines(
    tj: &Traj,
    t: &[f64],
    names: [&str; 3],
    legend: impl Fn(&str) -> String,
    column: impl Fn(&str) -> String,
) -> anyhow::Result<Vec<LogLine>> {
    Ok(axis_lines(tj, t, names, legend, column, f64::abs)?
        .into_iter()
        .map(|(l, p, c, _)| (l, p, c))
        .collect())
}

/// A run folder being reported on: its scenario, its trajectory, the
/// files written so far.
struct Run<'a> {
    dir: &'a Path,
    sc: Scenario,
    tj: Traj,
    t: Vec<f64>,
    t_end: f64,
    out: std::cell::RefCell<Vec<PathBuf>>,
}

impl Run<'_> {
    /// Draw one PNG of `rows` panels into the run folder.
    fn png(
        &self,
        name: &str,
        rows: usize,
        draw: &dyn Fn(&[Area<'_>]) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let path = self.dir.join(name);
        crate::plot::page(&path, rows, draw)?;
        self.out.borrow_mut().push(path);
        Ok(())
    }
}

/// Write the plots and `report.md`; returns the files written. The latency
/// comes from the run folder's flight log, if it has one.
pub fn report(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    report_with(dir, None)
}

/// [`report`], with the latency of the run already at hand (`atitude run`
/// has just computed it: the log is not read again).
pub fn report_with(
    dir: &Path,
    known: Option<&crate::latency::LatencyReport>,
) -> anyhow::Result<Vec<PathBuf>> {
    font()?;
    let sc = Scenario::load(&dir.join("scenario.toml"))
        .or_else(|_| Scenario::parse("", &dir.join("scenario.toml")))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let tj = Traj::load(&dir.join("trajectory.csv"))?;
    let t = tj.col("t_s")?.to_vec();
    if t.len() < 2 {
        bail!(
            "{}: fewer than two rows",
            dir.join("trajectory.csv").display()
        );
    }
    let t_end = *t.last().expect("two rows");
    let r = Run {
        dir,
        sc,
        tj,
        t,
        t_end,
        out: Default::default(),
    };
    fig2(&r)?;
    fig3(&r)?;
    fig4(&r)?;
    drifts(&r)?;
    wheels(&r)?;
    requirements(&r)?;
    let latency_md = latency(&r, known)?;
    markdown(&r, &latency_md)?;
    Ok(r.out.into_inner())
}

/// Plotted as they are.
fn deg(v: f64) -> f64 {
    v
}

/// Fig. 2 of the paper: the true angles.
fn fig2(r: &Run<'_>) -> anyhow::Result<()> {
    r.png("fig2_angles.png", 1, &|a| {
        let lines = axis_lines(
            &r.tj,
            &r.t,
            AXES,
            |ax| ax.to_string(),
            |ax| format!("{ax}_deg"),
            deg,
        )?;
        panel(
            &a[0],
            "Fig. 2 — true attitude of B relative to the orbit frame",
            "angle [deg]",
            r.t_end,
            &lines,
            &[],
        )
    })?;
    Ok(())
}

/// Fig. 3: the true body rates relative to I.
fn fig3(r: &Run<'_>) -> anyhow::Result<()> {
    r.png("fig3_rates.png", 1, &|a| {
        let lines = axis_lines(
            &r.tj,
            &r.t,
            ["wx", "wy", "wz"],
            |w| format!("{w} (B rel. I)"),
            |w| format!("{w}_bi_rps"),
            |r| r.to_degrees(),
        )?;
        let w0 = r.sc.params().orbit.w0_rps().to_degrees();
        panel(
            &a[0],
            &format!("Fig. 3 — true body rates (wy → w0 = {w0:.4} deg/s)"),
            "rate [deg/s]",
            r.t_end,
            &lines,
            &[(w0, RGBColor(120, 120, 120))],
        )
    })?;
    Ok(())
}

/// Fig. 4, one per axis: the estimation error with the filter's ±1σ and ±3σ.
fn fig4(r: &Run<'_>) -> anyhow::Result<()> {
    for (i, ax) in AXES.iter().enumerate() {
        let truth = r.tj.col(&format!("{ax}_deg"))?;
        let est = r.tj.col(&format!("{ax}_est_deg"))?;
        let sd = r.tj.col(&format!("sqrtp_{ax}_deg"))?;
        let e: Vec<f64> = est.iter().zip(truth).map(|(a, b)| a - b).collect();
        // the first tens of seconds (3° prior) would flatten the rest: start after 20 s
        let t0 = 20.0f64.min(r.t_end / 4.0);
        let keep = |v: &[f64], k: f64| -> Vec<(f64, f64)> {
            series(&r.t, v, |x| k * x)
                .into_iter()
                .filter(|p| p.0 >= t0)
                .collect()
        };
        r.png(&format!("fig4_{ax}_error.png"), 1, &|a| {
            let lines = vec![
                (
                    format!("{ax} error (estimate − truth)"),
                    keep(&e, 1.0),
                    COLORS[i],
                    false,
                ),
                ("±1σ (√P)".to_string(), keep(sd, 1.0), BLACK, true),
                (String::new(), keep(sd, -1.0), BLACK, true),
                (
                    "±3σ".to_string(),
                    keep(sd, 3.0),
                    RGBColor(150, 150, 150),
                    true,
                ),
                (String::new(), keep(sd, -3.0), RGBColor(150, 150, 150), true),
            ];
            panel(
                &a[0],
                &format!(
                    "Fig. 4 — {ax} estimation error and the filter's ±1σ, ±3σ (from t = {t0:.0} s)"
                ),
                "error [deg]",
                r.t_end,
                &lines,
                &[],
            )
        })?;
    }
    Ok(())
}

/// The gyro drifts, estimated and true.
fn drifts(r: &Run<'_>) -> anyhow::Result<()> {
    r.png("drifts.png", 1, &|a| {
        let mut lines = Vec::new();
        for (i, b) in ["bx", "by", "bz"].iter().enumerate() {
            lines.push((
                format!("{b} estimated"),
                series(&r.t, r.tj.col(&format!("{b}_est_deg_h"))?, deg),
                COLORS[i],
                false,
            ));
            lines.push((
                format!("{b} true"),
                series(&r.t, r.tj.col(&format!("{b}_deg_h"))?, deg),
                COLORS[i],
                true,
            ));
        }
        panel(
            &a[0],
            "gyro drifts: estimated (thick) and true (thin)",
            "drift [deg/h]",
            r.t_end,
            &lines,
            &[],
        )
    })?;
    Ok(())
}

/// The control torques and the wheel momenta.
fn wheels(r: &Run<'_>) -> anyhow::Result<()> {
    r.png("wheels.png", 2, &|a| {
        let u = axis_lines(
            &r.tj,
            &r.t,
            ["ux", "uy", "uz"],
            |c| format!("{c} (body)"),
            |c| format!("{c}_nm"),
            deg,
        )?;
        let tau = r.sc.spacecraft.max_torque_nm;
        panel(
            &a[0],
            "control torque applied to the body (u = −ḣ)",
            "torque [N m]",
            r.t_end,
            &u,
            &[
                (tau, RGBColor(150, 150, 150)),
                (-tau, RGBColor(150, 150, 150)),
            ],
        )?;
        let h = axis_lines(
            &r.tj,
            &r.t,
            ["hx", "hy", "hz"],
            |c| c.to_string(),
            |c| format!("{c}_nms"),
            deg,
        )?;
        panel(&a[1], "wheel momenta", "momentum [N m s]", r.t_end, &h, &[])
    })?;
    Ok(())
}

/// Pointing and residual rate against the requirement lines.
fn requirements(r: &Run<'_>) -> anyhow::Result<()> {
    let lim_p = r.sc.summary.pointing_limit_deg;
    let lim_r = r.sc.summary.rate_limit_deg_s;
    r.png("requirements.png", 2, &|a| {
        let p = log_lines(
            &r.tj,
            &r.t,
            AXES,
            |ax| format!("|{ax}|"),
            |ax| format!("{ax}_deg"),
        )?;
        log_panel(
            &a[0],
            "pointing error against the requirement (3σ per axis)",
            "|angle| [deg]",
            r.t_end,
            &p,
            &[(format!("limit {} deg", lim_p[0]), lim_p[0], BLACK)],
        )?;
        let rl = log_lines(
            &r.tj,
            &r.t,
            ["wx", "wy", "wz"],
            |w| format!("|{w}| rel. O"),
            |w| format!("{w}_bo_deg_s"),
        )?;
        let limits = vec![
            (
                format!("limit roll/pitch {:.0e} deg/s", lim_r[0]),
                lim_r[0],
                BLACK,
            ),
            (
                format!("limit yaw {:.0e} deg/s", lim_r[2]),
                lim_r[2],
                RGBColor(120, 120, 120),
            ),
        ];
        log_panel(
            &a[1],
            "residual rate relative to the orbit frame against the requirement",
            "|rate| [deg/s]",
            r.t_end,
            &rl,
            &limits,
        )
    })?;
    Ok(())
}

/// The latency plot of a multi-process run, and its table for `report.md`.
fn latency(r: &Run<'_>, known: Option<&crate::latency::LatencyReport>) -> anyhow::Result<String> {
    let log = r.dir.join("flight.mcap");
    let read;
    let rep = match known {
        Some(rep) => rep,
        None if log.exists() => {
            let contents = atitude_runtime::log::read(&log)?;
            read = crate::latency::of_run(&r.sc, &contents.records);
            &read
        }
        None => return Ok(String::new()),
    };
    let samples: Vec<&(String, Vec<f64>)> =
        rep.samples.iter().filter(|s| !s.1.is_empty()).collect();
    if !samples.is_empty() {
        r.png("latency.png", 1, &|a| latency_panel(&a[0], &samples))?;
    }
    Ok(format!("```\n{rep}```\n"))
}

/// `report.md`: the summary and every plot with its caption.
fn markdown(r: &Run<'_>, latency_md: &str) -> anyhow::Result<()> {
    let summary = std::fs::read_to_string(r.dir.join("summary.txt")).unwrap_or_default();
    let mut md = String::new();
    let _ = writeln!(md, "# Run report: {}\n", r.sc.name);
    if !r.sc.description.is_empty() {
        let _ = writeln!(md, "{}\n", r.sc.description);
    }
    let _ = writeln!(md, "## Summary\n\n```\n{}```\n", summary);
    let figs = [
        (
            "fig2_angles.png",
            "Fig. 2 of the paper: the true roll, pitch and yaw converging from the initial errors.",
        ),
        (
            "fig3_rates.png",
            "Fig. 3: true body rates relative to I; wx, wz → 0 and wy → w0.",
        ),
        (
            "fig4_roll_error.png",
            "Fig. 4: roll estimation error inside the filter's ±1σ/±3σ.",
        ),
        ("fig4_pitch_error.png", "Pitch estimation error."),
        ("fig4_yaw_error.png", "Yaw estimation error."),
        (
            "drifts.png",
            "Gyro drifts: the filter's estimates and the truth.",
        ),
        ("wheels.png", "Wheel torques and momenta."),
        (
            "requirements.png",
            "Pointing and residual rate against the requirement lines (log scale).",
        ),
        (
            "latency.png",
            "Latency of every hop and of the whole chain (multi-process runs).",
        ),
    ];
    let _ = writeln!(md, "## Plots\n");
    for (f, caption) in figs {
        if r.dir.join(f).exists() {
            let _ = writeln!(md, "### {f}\n\n{caption}\n\n![{f}]({f})\n");
        }
    }
    if !latency_md.is_empty() {
        let _ = writeln!(md, "## Latency\n\n{latency_md}");
    }
    let md_path = r.dir.join("report.md");
    std::fs::write(&md_path, md).with_context(|| format!("writing {}", md_path.display()))?;
    r.out.borrow_mut().push(md_path);

    Ok(())
}

/// The latency of every hop and of the whole chain against its percentile,
/// as HdrHistogram's plots show it: x is 1/(1 − q) on a log axis (labelled
/// 0 %, 90 %, 99 %, 99.9 %, …), so the tail, p99.9 and the maximum are as
/// visible as the median; y is the latency on a log axis.
fn latency_panel(area: &Area<'_>, samples: &[&(String, Vec<f64>)]) -> anyhow::Result<()> {
    // at most this many nines: the largest sample set decides
    let n_max = samples.iter().map(|s| s.1.len()).max().unwrap_or(1).max(2) as f64;
    let x_max = n_max;
    let mut curves = Vec::new();
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for s in samples {
        let mut v: Vec<f64> =
            s.1.iter()
                .copied()
                .filter(|x| x.is_finite() && *x > 0.0)
                .collect();
        if v.is_empty() {
            continue;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        // 200 points, evenly spaced in log(1/(1 − q)), up to the maximum
        let top = (n as f64).ln();
        let pts: Vec<(f64, f64)> = (0..=200)
            .map(|i| {
                let x = (top * i as f64 / 200.0).exp();
                let q = 1.0 - 1.0 / x;
                let idx = ((q * n as f64).ceil() as usize).clamp(1, n) - 1;
                (x, v[idx])
            })
            .collect();
        lo = lo.min(v[0]);
        hi = hi.max(v[n - 1]);
        curves.push((s.0.clone(), pts));
    }
    if curves.is_empty() {
        return Ok(());
    }
    let mut chart = ChartBuilder::on(area)
        .caption(
            "latency per hop and end to end, by percentile",
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(
            (1f64..x_max).log_scale(),
            ((lo * 0.8).max(0.1)..hi * 1.25).log_scale(),
        )
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("latency [µs]")
        .x_label_formatter(&|x| {
            let q = 100.0 * (1.0 - 1.0 / x);
            if q < 0.5 {
                "0 %".to_string()
            } else {
                let digits = (-(1.0 - q / 100.0).log10()).round().max(2.0) as usize - 2;
                format!("{q:.digits$} %")
            }
        })
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (i, (name, pts)) in curves.iter().enumerate() {
        let c = crate::plot::palette(i);
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)
}
