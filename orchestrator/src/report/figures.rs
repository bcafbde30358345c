//! The figures, drawn with plotters on any backend: each figure is written as PNG and
//! SVG from the same drawing code. Text goes through ab_glyph with the DejaVu Sans subset
//! embedded in the binary (`orchestrator/assets/`), so no system font library is needed.
//!
//! Here: the figures, how one is saved, and the axes, ticks and styles they share; each
//! kind of figure is drawn in a module of its own: the chain in the plane ([`chain`]:
//! trajectories, snapshots), curves over time ([`series`]: errors, plan, max error),
//! the error map ([`heatmap`]) and an experiment's columns ([`experiment`]).

mod chain;
mod experiment;
mod heatmap;
mod series;

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::data::{CsvTable, RunData};
use super::ReportError;
use chain::{snapshot_panels, snapshots, trajectories};
use experiment::{experiment, experiment_groups};
use heatmap::heatmap;
use series::{errors, max_error, plan};

/// The font every text of every figure uses (DejaVu Sans, Bitstream Vera licence; see
/// `orchestrator/assets/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans-subset.ttf");
pub(super) const SANS: &str = "sans-serif";

pub type DrawError = Box<dyn std::error::Error + Send + Sync>;
type DrawResult = Result<(), DrawError>;

pub(super) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold, FontStyle::Italic, FontStyle::Oblique] {
            // The font is embedded and known good; a failure would only lose the text.
            let _ = plotters::style::register_font(SANS, style, FONT);
        }
    });
}

/// One figure: what it draws and on how many pixels.
pub enum Figure<'a> {
    /// Paper Fig. 1: trajectories of 10 agents (planar view), one panel per run.
    Trajectories(Vec<&'a RunData>),
    /// Paper Fig. 2: all agents at t = 0.1 s, 0.5 s, T with the target; one row per run.
    /// With `[[legs]]`: at 0.1 s and at each leg's arrival T_i against that leg's target.
    Snapshots(Vec<&'a RunData>),
    /// Paper Fig. 3: |z_j - p_j| of 10 agents over time; one panel per run.
    Errors { runs: Vec<&'a RunData>, log: bool },
    /// The leaders' planned position, velocity and acceleration.
    Plan(&'a RunData),
    /// log10 |z_j - p_j| over (time, agent).
    Heatmap(&'a RunData),
    /// Max error over the agents against time, one line per run (log scale).
    MaxError(Vec<&'a RunData>),
    /// experiment.csv: error and blast-radius columns against the first column.
    Experiment(&'a CsvTable),
}

impl Figure<'_> {
    pub fn size(&self) -> (u32, u32) {
        match self {
            Figure::Trajectories(r) => grid_size(r.len(), 640, 600),
            Figure::Snapshots(r) => {
                let panels = r.iter().map(|run| snapshot_panels(run).len()).max().unwrap_or(3);
                (500 * panels.max(3) as u32, 40 + 500 * r.len().max(1) as u32)
            }
            Figure::Errors { runs, .. } => (if runs.len() > 1 { 1500 } else { 1000 }, 600),
            Figure::Plan(_) => (1000, 1000),
            Figure::Heatmap(_) => (1100, 700),
            Figure::MaxError(_) => (1100, 650),
            Figure::Experiment(t) => (1000, if experiment_groups(t).len() > 1 { 900 } else { 560 }),
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, svg: bool) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        match self {
            Figure::Trajectories(runs) => {
                let (cols, rows) = grid(runs.len());
                for (area, run) in root.split_evenly((rows, cols)).iter().zip(runs) {
                    trajectories(area, run)?;
                }
            }
            Figure::Snapshots(runs) => {
                let (title, body) = root.split_vertically(40);
                title.draw(&Text::new(
                    "Agents (blue) converging to the target curve (black)",
                    (20, 8),
                    (SANS, 26).into_font(),
                ))?;
                for (area, run) in body.split_evenly((runs.len().max(1), 1)).iter().zip(runs) {
                    snapshots(area, run)?;
                }
            }
            Figure::Errors { runs, log } => {
                // Side by side panels share the y range, so the eye compares them.
                let top = runs.iter().filter_map(|r| r.errors.as_ref()).flatten().fold(0.0f64, |a, &b| a.max(b));
                for (area, run) in root.split_evenly((1, runs.len().max(1))).iter().zip(runs) {
                    errors(area, run, *log, top)?;
                }
            }
            Figure::Plan(run) => plan(root, run)?,
            Figure::Heatmap(run) => heatmap(root, run, svg)?,
            Figure::MaxError(runs) => max_error(root, runs)?,
            Figure::Experiment(table) => experiment(root, table)?,
        }
        root.present()?;
        Ok(())
    }
}

fn grid(k: usize) -> (usize, usize) {
    match k {
        0 | 1 => (1, 1),
        2 => (2, 1),
        k => (2, k.div_ceil(2)),
    }
}

fn grid_size(k: usize, w: u32, h: u32) -> (u32, u32) {
    let (c, r) = grid(k);
    (w * c as u32, h * r as u32)
}

/// Write `stem.png` and `stem.svg` into `dir`; returns their paths.
pub fn save(fig: &Figure<'_>, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, ReportError> {
    register_font();
    let size = fig.size();
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    let fail = |file: &Path, e: DrawError| ReportError::Draw { file: file.to_path_buf(), reason: e.to_string() };
    let mut pixels = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        fig.draw(&root, false).map_err(|e| fail(&png, e))?;
    }
    write_png(&png, size, &pixels).map_err(|e| fail(&png, e))?;
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        fig.draw(&root, true).map_err(|e| fail(&svg, e))?;
    }
    Ok(vec![png, svg])
}

/// RGB pixels to PNG, with the best compression and adaptive filtering.
fn write_png(path: &Path, (w, h): (u32, u32), rgb: &[u8]) -> Result<(), DrawError> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Best);
    enc.set_filter(png::FilterType::Sub);
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = enc.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(())
}

/// The lower end of a log axis that spans the data: half a decade under the smallest
/// positive value (rounded down to a power of ten). Exact zeros are drawn at it (the
/// bool says whether there were any, for the caption).
pub(super) fn log_floor(values: impl Iterator<Item = f64>, top: f64) -> (f64, bool) {
    let (mut min, mut zeros) = (f64::INFINITY, false);
    for v in values {
        if v > 0.0 && v.is_finite() {
            min = min.min(v);
        } else if v == 0.0 {
            zeros = true;
        }
    }
    let min = if min.is_finite() { min } else { top * 1e-6 };
    (10f64.powf((min / 3.0).log10().floor()).min(top * 0.1), zeros)
}

/// Tick labels without trailing zeros ("2", "0.5", "1e-3").
fn tick(v: &f64) -> String {
    sci(v)
}

fn int_tick(v: &f64) -> String {
    format!("{}", v.round() as i64)
}

// ---------------------------------------------------------------------------------------
// Helpers

fn agent_color(i: usize, k: usize) -> RGBColor {
    // Blue (left leader) through green to red (right end): the order along the chain.
    let h = if k <= 1 { 0.0 } else { i as f64 / (k - 1) as f64 };
    let c = ViridisRGB.get_color(h as f32 * 0.92);
    RGBColor(c.0, c.1, c.2)
}

pub(super) fn padded(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    let span = (hi - lo).abs().max(1e-9);
    (lo - frac * span, hi + frac * span)
}

pub(super) fn bounds(points: impl Iterator<Item = [f64; 3]>) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    for d in 0..3 {
        if !lo[d].is_finite() {
            (lo[d], hi[d]) = (-1.0, 1.0);
        }
    }
    (lo, hi)
}

/// Ranges of equal length around two spans (so a circle looks round on a square panel).
pub(super) fn equal_ranges(lo: [f64; 3], hi: [f64; 3], a: usize, b: usize) -> ((f64, f64), (f64, f64)) {
    let half = ((hi[a] - lo[a]).max(hi[b] - lo[b]) / 2.0).max(1e-6) * 1.08;
    let (ca, cb) = ((lo[a] + hi[a]) / 2.0, (lo[b] + hi[b]) / 2.0);
    ((ca - half, ca + half), (cb - half, cb + half))
}

pub(super) fn fmt_secs(t: f64) -> String {
    let s = format!("{t:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    format!("{s} s")
}

pub(super) fn sci(v: &f64) -> String {
    let v = *v;
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e-2 && v.abs() < 1e5 {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        let s = format!("{v:.2e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
    }
}

fn title_font() -> TextStyle<'static> {
    (SANS, 22).into_font().into()
}

fn label_font() -> TextStyle<'static> {
    (SANS, 17).into_font().into()
}

/// One labelled curve, solid or dashed, with a matching legend swatch.
fn labelled_line<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    pts: Vec<(f64, f64)>,
    color: RGBColor,
    dashed: Option<(u32, u32)>,
    width: u32,
    label: String,
) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let style = color.stroke_width(width);
    let anno = match dashed {
        Some((dash, gap)) => chart.draw_series(DashedLineSeries::new(pts, dash, gap, style))?,
        None => chart.draw_series(LineSeries::new(pts, style))?,
    };
    let swatch = if dashed.is_some() { 8 } else { 20 };
    anno.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + swatch, y)], style));
    Ok(())
}

/// Vertical dashed markers at T and T + 2/c.
fn time_markers<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    run: &RunData,
    y0: f64,
    y1: f64,
) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    // Every arrival: T, or with `[[legs]]` each leg's T_i; the window end after the last.
    let arrivals = run.arrivals();
    let w = run.window_end();
    let label = if arrivals.len() > 1 {
        arrivals.iter().enumerate().map(|(i, &t)| format!("T_{i} = {}", fmt_secs(t))).collect::<Vec<_>>().join(", ")
    } else {
        format!("T = {}", fmt_secs(run.t_arrive))
    };
    for (i, &t) in arrivals.iter().enumerate() {
        let s = chart.draw_series(DashedLineSeries::new(vec![(t, y0), (t, y1)], 8, 5, BLACK.stroke_width(2)))?;
        if i == 0 {
            s.label(label.clone()).legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        }
    }
    if w <= run.times.last().copied().unwrap_or(0.0) + 1e-9 {
        chart
            .draw_series(DashedLineSeries::new(vec![(w, y0), (w, y1)], 3, 4, BLACK.stroke_width(1)))?
            .label(if arrivals.len() > 1 {
                format!("T_{} + 2/c = {}", arrivals.len() - 1, fmt_secs(w))
            } else {
                format!("T + 2/c = {}", fmt_secs(w))
            })
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1)));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fig. 1: trajectories

// ---------------------------------------------------------------------------------------
// Fig. 2: snapshots

// ---------------------------------------------------------------------------------------
// Fig. 3: errors of 10 agents

// ---------------------------------------------------------------------------------------
// Fig. 4: the leaders' plan

// ---------------------------------------------------------------------------------------
// Heat map of the error over (time, agent)

// ---------------------------------------------------------------------------------------
// Max error of several runs (the paper's claim: N = 1000 closer than N = 100 after T)

// ---------------------------------------------------------------------------------------
// Experiments
