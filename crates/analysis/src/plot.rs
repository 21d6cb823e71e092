//! What every plot of atitude shares: the font, the page size, the colours
//! of the three axes, the legend box, a page of panels written as one PNG.
//! The run report ([`crate::report`]) and the campaign plots
//! ([`crate::campaign`]) draw on it.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

/// Width of a plot, px.
pub const W: u32 = 1100;
/// Height of one panel, px.
pub const H: u32 = 520;

const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// The colours of roll, pitch and yaw (x, y, z) on every plot.
pub const COLORS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
];

/// The colour of the `i`-th of many series (the latency plot's hops).
pub fn palette(i: usize) -> RGBColor {
    let c = Palette99::COLORS[i % Palette99::COLORS.len()];
    RGBColor(c.0, c.1, c.2)
}

/// The axes, in [`COLORS`] order.
pub const AXES: [&str; 3] = ["roll", "pitch", "yaw"];

/// One panel of a page.
pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// A drawing error, as an error with its cause.
pub fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing: {e:?}")
}

/// Register a font for the plots: `$ATITUDE_FONT`, else DejaVu Sans.
pub fn font() -> anyhow::Result<()> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        let path = std::env::var("ATITUDE_FONT")
            .ok()
            .or_else(|| FONT_PATHS.iter().find(|p| Path::new(p).exists()).map(|p| p.to_string()))
            .ok_or("no TrueType font for the plots: install fonts-dejavu-core (launch/setup.sh does) or set ATITUDE_FONT")?;
        let bytes = std::fs::read(&path).map_err(|e| format!("reading font {path}: {e}"))?;
        plotters::style::register_font("sans-serif", FontStyle::Normal, Box::leak(bytes.into_boxed_slice()))
            .map_err(|_| format!("{path} is not a usable TrueType font"))
    })
    .clone()
    .map_err(anyhow::Error::msg)
}

/// A page of `rows` panels, one above the other, drawn by `draw` and
/// written to `path`.
pub fn page(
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

/// The legend box, the same on every plot.
pub fn legend<'a, CT: plotters::coord::CoordTranslate>(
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

/// The y range of `vals` (finite ones), padded by 5 %.
pub fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-12);
    (lo - pad, hi + pad)
}

/// The step that keeps at most `max` of `n` points.
pub fn stride(n: usize, max: usize) -> usize {
    n.div_ceil(max).max(1)
}
