//! The figures, drawn with plotters on any backend: each figure is written as PNG and
//! SVG from the same drawing code. Text goes through ab_glyph with the DejaVu Sans subset
//! embedded in the binary (`orchestrator/assets/`), so no system font library is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::data::{CsvTable, RunData};
use super::ReportError;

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

fn trajectories<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, run: &RunData) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let agents = run.sample_agents(10);
    let k = agents.len();
    if run.dims == 1 {
        // One dimension: position against time.
        let (lo, hi) = bounds(agents.iter().flat_map(|&j| (0..run.frames()).map(move |f| run.at(f, j))));
        let (y0, y1) = padded(lo[0], hi[0], 0.05);
        let t1 = run.times.last().copied().unwrap_or(1.0);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("Trajectories of {k} agents ({})", run.label()), title_font())
            .margin(14)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc("x [m]")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style(label_font())
            .draw()?;
        for (i, &j) in agents.iter().enumerate() {
            let c = agent_color(i, k);
            chart
                .draw_series(LineSeries::new(
                    (0..run.frames()).map(|f| (run.times[f], run.at(f, j)[0])),
                    c.stroke_width(2),
                ))?
                .label(format!("agent {j}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        if let Some(p) = run.leg_target(run.frames() - 1).map(|l| &l.targets) {
            chart.draw_series(agents.iter().map(|&j| Circle::new((t1, p[j][0]), 4, BLACK.filled())))?;
        }
        time_markers(&mut chart, run, y0, y1)?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(label_font())
            .draw()?;
        return Ok(());
    }
    let all = agents.iter().flat_map(|&j| (0..run.frames()).map(move |f| run.at(f, j)));
    let (lo, hi) = bounds(all.chain(run.all_curve_points()));
    let ((x0, x1), (y0, y1)) = equal_ranges(lo, hi, 0, 1);
    let view = if run.dims >= 3 { " (x-y projection)" } else { "" };
    let mut chart = ChartBuilder::on(area)
        .caption(format!("Trajectories of {k} agents{view}: {}", run.label()), title_font())
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(label_font())
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    // With `[[legs]]` the earlier targets in grey, the last one in black.
    let last_leg = run.frame_leg.last().copied().unwrap_or(0);
    for (i, leg) in run.legs.iter().enumerate().filter(|(i, _)| *i != last_leg) {
        let grey = RGBColor(170, 170, 170);
        let s = chart.draw_series(LineSeries::new(leg.curve.iter().map(|p| (p[0], p[1])), grey.stroke_width(2)))?;
        if i == 0 || (i == 1 && last_leg == 0) {
            s.label("earlier targets")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(2)));
        }
    }
    if let Some(curve) = run.legs.get(last_leg).map(|l| &l.curve) {
        chart
            .draw_series(LineSeries::new(curve.iter().map(|p| (p[0], p[1])), BLACK.stroke_width(3)))?
            .label("target curve")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(3)));
    }
    for (i, &j) in agents.iter().enumerate() {
        let c = agent_color(i, k);
        chart
            .draw_series(LineSeries::new(
                (0..run.frames()).map(|f| (run.at(f, j)[0], run.at(f, j)[1])),
                c.stroke_width(2),
            ))?
            .label(format!("agent {j}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        let end = run.at(run.frames() - 1, j);
        chart.draw_series(std::iter::once(Circle::new((end[0], end[1]), 4, c.filled())))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((SANS, 14))
        .draw()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fig. 2: snapshots

/// One snapshot panel: a frame, and the leg whose target it is drawn against when that is
/// not simply the leg in charge at the frame.
#[derive(Debug, Clone, Copy)]
struct Panel {
    frame: usize,
    /// With `[[legs]]`: the leg whose target is drawn, and whether the panel is that
    /// leg's arrival T_i.
    leg: Option<(usize, bool)>,
}

/// The snapshot panels of a run. One manoeuvre: t = 0.1 s, 0.5 s and T against the
/// target. With `[[legs]]`: 0.1 s against leg 0's target, then each leg's arrival T_i
/// against that leg's own target (at T_i the next leg may already be in charge: its
/// hand-over is at T_i).
fn snapshot_panels(run: &RunData) -> Vec<Panel> {
    if run.legs.len() <= 1 {
        return [0.1, 0.5, run.t_arrive].iter().map(|&t| Panel { frame: run.frame_near(t), leg: None }).collect();
    }
    std::iter::once(Panel { frame: run.frame_near(0.1), leg: Some((0, false)) })
        .chain(
            run.legs
                .iter()
                .enumerate()
                .map(|(i, l)| Panel { frame: run.frame_near(l.t_arrive_secs), leg: Some((i, true)) }),
        )
        .collect()
}

fn snapshots<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, run: &RunData) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let panels = snapshot_panels(run);
    let target_of = |p: &Panel| match p.leg {
        Some((i, _)) => run.legs.get(i),
        None => run.leg_target(p.frame),
    };
    let all = panels.iter().flat_map(|p| (0..run.n).map(move |j| run.at(p.frame, j)));
    let curves = panels.iter().filter_map(target_of).flat_map(|l| l.curve.iter().copied());
    let (lo, hi) = bounds(all.chain(curves));
    for (panel, p) in area.split_evenly((1, panels.len())).iter().zip(&panels) {
        let f = p.frame;
        let target = target_of(p);
        let caption = match (p.leg, target) {
            (Some((i, true)), Some(t)) => {
                // The recorded frame nearest T_i, when it is not T_i itself, says its time.
                let at = if (run.times[f] - t.t_arrive_secs).abs() > 1e-9 {
                    format!(" (frame at {})", fmt_secs(run.times[f]))
                } else {
                    String::new()
                };
                format!("T_{i} = {}: leg {i}, {} target{at}", fmt_secs(t.t_arrive_secs), t.kind)
            }
            (Some((i, false)), Some(t)) => format!("t = {}: leg {i}, {} target", fmt_secs(run.times[f]), t.kind),
            _ => format!("{}: t = {}", run.label(), fmt_secs(run.times[f])),
        };
        if run.dims >= 3 {
            let (x0, x1) = padded(lo[0], hi[0], 0.05);
            let (y0, y1) = padded(lo[1], hi[1], 0.05);
            let (z0, z1) = padded(lo[2], hi[2], 0.05);
            // plotters' vertical axis is its y: draw (x, z, y) so the data's z is up.
            let mut chart = ChartBuilder::on(panel).caption(caption, title_font()).margin(10).build_cartesian_3d(
                x0..x1,
                z0..z1,
                y0..y1,
            )?;
            chart.with_projection(|mut p| {
                p.pitch = 0.45;
                p.yaw = 0.7;
                p.scale = 0.72;
                p.into_matrix()
            });
            chart.configure_axes().label_style((SANS, 13)).max_light_lines(3).draw()?;
            if let Some(curve) = target.map(|l| &l.curve) {
                chart
                    .draw_series(LineSeries::new(curve.iter().map(|p| (p[0], p[2], p[1])), BLACK.stroke_width(2)))?
                    .label("target")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
            }
            chart
                .draw_series((0..run.n).map(|j| {
                    let p = run.at(f, j);
                    Circle::new((p[0], p[2], p[1]), 3, BLUE.filled())
                }))?
                .label(format!("{} agents", run.n))
                .legend(|(x, y)| Circle::new((x + 10, y), 4, BLUE.filled()));
            let axis = (SANS, 16).into_font();
            chart.draw_series([
                Text::new("x [m]", (x1, z0, y0), axis.clone()),
                Text::new("y [m]", (x0, z0, y1), axis.clone()),
                Text::new("z [m]", (x0, z1, y0), axis),
            ])?;
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((SANS, 14))
                .draw()?;
        } else {
            let ((x0, x1), (y0, y1)) = equal_ranges(lo, hi, 0, 1);
            let mut chart = ChartBuilder::on(panel)
                .caption(caption, title_font())
                .margin(10)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, y0..y1)?;
            chart
                .configure_mesh()
                .x_desc("x [m]")
                .y_desc("y [m]")
                .x_label_formatter(&tick)
                .y_label_formatter(&tick)
                .label_style(label_font())
                .draw()?;
            if let Some(curve) = target.map(|l| &l.curve) {
                chart
                    .draw_series(LineSeries::new(curve.iter().map(|p| (p[0], p[1])), BLACK.stroke_width(2)))?
                    .label("target")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
            }
            chart
                .draw_series((0..run.n).map(|j| Circle::new((run.at(f, j)[0], run.at(f, j)[1]), 3, BLUE.filled())))?
                .label(format!("{} agents", run.n))
                .legend(|(x, y)| Circle::new((x + 10, y), 4, BLUE.filled()));
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((SANS, 14))
                .draw()?;
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fig. 3: errors of 10 agents

fn errors<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, run: &RunData, log: bool, top: f64) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let Some(_) = &run.errors else {
        area.draw(&Text::new("no target: errors unavailable", (20, 20), title_font()))?;
        return Ok(());
    };
    let agents = run.sample_agents(10);
    let k = agents.len();
    let t1 = run.times.last().copied().unwrap_or(1.0).max(1e-9);
    let top = top.max(1e-12);
    let caption = format!("Tracking error |z_j - p_j| of {k} agents: {}", run.label());
    let mut builder = ChartBuilder::on(area);
    builder.caption(caption, title_font()).margin(14).x_label_area_size(50).y_label_area_size(80);
    macro_rules! body {
        ($chart:expr, $y0:expr, $y1:expr, $floor:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc("|z_j - p_j| [m]")
                .x_label_formatter(&tick)
                .y_label_formatter(&sci)
                .label_style(label_font())
                .draw()?;
            for (i, &j) in agents.iter().enumerate() {
                let c = agent_color(i, k);
                let pts: Vec<(f64, f64)> =
                    (0..run.frames()).map(|f| (run.times[f], run.error(f, j).unwrap_or(0.0).max($floor))).collect();
                chart
                    .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
                    .label(format!("agent {j}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
            }
            time_markers(&mut chart, run, $y0, $y1)?;
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((SANS, 14))
                .draw()?;
        }};
    }
    if log {
        let shown = agents.iter().flat_map(|&j| (0..run.frames()).filter_map(move |f| run.error(f, j)));
        let (floor, _) = log_floor(shown, top);
        let y1 = top * 2.0;
        body!(builder.build_cartesian_2d(0.0..t1, (floor..y1).log_scale())?, floor, y1, floor);
    } else {
        let y1 = top * 1.05;
        body!(builder.build_cartesian_2d(0.0..t1, 0.0..y1)?, 0.0, y1, 0.0);
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fig. 4: the leaders' plan

fn plan<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &RunData) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let Some(t) = run.plan.column("t_secs") else {
        return Ok(());
    };
    let t1 = t.last().copied().unwrap_or(1.0).max(1e-9);
    let (title, body) = root.split_vertically(40);
    title.draw(&Text::new(
        format!("Leaders' plan ({}; solid: left leader, dashed: right leader)", run.label()),
        (20, 8),
        (SANS, 24).into_font(),
    ))?;
    let quantities = [("", "position", "m"), ("v", "velocity", "m/s"), ("a", "acceleration", "m/s²")];
    let axes = ["x", "y", "z"];
    let colors = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44)];
    for (area, (prefix, name, unit)) in body.split_evenly((3, 1)).iter().zip(quantities) {
        let mut series: Vec<(String, usize, bool, Vec<f64>)> = Vec::new();
        for (who, dashed) in [("left", false), ("right", true)] {
            for (d, ax) in axes.iter().enumerate().take(run.dims.max(1)) {
                if let Some(col) = run.plan.column(&format!("{who}_{prefix}{ax}")) {
                    series.push((format!("{who} {prefix}{ax}"), d, dashed, col));
                }
            }
        }
        let lo = series.iter().flat_map(|s| &s.3).fold(f64::INFINITY, |a, &b| a.min(b));
        let hi = series.iter().flat_map(|s| &s.3).fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        let (y0, y1) = if lo.is_finite() { padded(lo, hi, 0.08) } else { (-1.0, 1.0) };
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name} [{unit}]"), (SANS, 19))
            .margin(10)
            .x_label_area_size(42)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(format!("{name} [{unit}]"))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style((SANS, 15))
            .draw()?;
        for (label, d, dashed, col) in series {
            let c = colors[d];
            let pts: Vec<(f64, f64)> = t.iter().copied().zip(col).collect();
            labelled_line(&mut chart, pts, c, dashed.then_some((10, 6)), 2, label.to_string())?;
        }
        time_markers(&mut chart, run, y0, y1)?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((SANS, 13))
            .draw()?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Heat map of the error over (time, agent)

fn heatmap<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &RunData, svg: bool) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let Some(_) = &run.errors else {
        root.draw(&Text::new("no target: errors unavailable", (20, 20), title_font()))?;
        return Ok(());
    };
    // Cells: at most one per pixel in PNG; coarser in SVG (one element per cell).
    let (max_cols, max_rows) = if svg { (100, 64) } else { (800, 520) };
    let cols = run.frames().min(max_cols).max(1);
    let rows = run.n.min(max_rows).max(1);
    let mut cells = vec![0.0f64; cols * rows];
    for f in 0..run.frames() {
        let c = f * cols / run.frames();
        for j in 0..run.n {
            let r = j * rows / run.n;
            let e = run.error(f, j).unwrap_or(0.0);
            let cell = &mut cells[r * cols + c];
            *cell = cell.max(e);
        }
    }
    let top = cells.iter().fold(0.0f64, |a, &b| a.max(b)).max(1e-12);
    let (lmin, lmax) = ((top * 1e-4).log10(), top.log10());
    let color = |e: f64| {
        let v = ((e.max(1e-300).log10() - lmin) / (lmax - lmin)).clamp(0.0, 1.0);
        ViridisRGB.get_color(v as f32)
    };
    // Cell edges in time: frame f covers [t_f, t_{f+1}).
    let t_of = |c: usize| {
        let f = (c * run.frames()).div_ceil(cols).min(run.frames() - 1);
        run.times[f]
    };
    let t1 = run.times.last().copied().unwrap_or(1.0).max(1e-9);
    let (main, bar) = root.split_horizontally(root.dim_in_pixel().0 - 130);
    let mut chart = ChartBuilder::on(&main)
        .caption(format!("Tracking error |z_j - p_j| over agents and time: {}", run.label()), title_font())
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t1, 0.0..run.n as f64)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("t [s]")
        .y_desc("agent j")
        .x_label_formatter(&tick)
        .y_label_formatter(&int_tick)
        .label_style(label_font())
        .draw()?;
    chart.draw_series((0..rows).flat_map(|r| {
        let (a0, a1) = ((r * run.n) as f64 / rows as f64, ((r + 1) * run.n) as f64 / rows as f64);
        let cells = &cells;
        (0..cols).map(move |c| {
            let x1 = if c + 1 == cols { t1 } else { t_of(c + 1) };
            Rectangle::new([(t_of(c), a0), (x1, a1)], color(cells[r * cols + c]).filled())
        })
    }))?;
    let (arrivals, w) = (run.arrivals(), run.window_end());
    let label = (SANS, 16).into_font().color(&WHITE).pos(Pos::new(HPos::Right, VPos::Top));
    for (i, &t) in arrivals.iter().enumerate() {
        chart.draw_series(DashedLineSeries::new(vec![(t, 0.0), (t, run.n as f64)], 8, 5, WHITE.stroke_width(2)))?;
        let name = if arrivals.len() > 1 { format!("T_{i} ") } else { "T ".to_string() };
        chart.draw_series(std::iter::once(Text::new(name, (t, run.n as f64 * 0.98), label.clone())))?;
    }
    if w <= t1 + 1e-9 {
        chart.draw_series(DashedLineSeries::new(vec![(w, 0.0), (w, run.n as f64)], 3, 4, WHITE.stroke_width(1)))?;
    }
    // Colour bar.
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(50)
        .margin_bottom(64)
        .margin_right(8)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, (10f64.powf(lmin)..10f64.powf(lmax)).log_scale())?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("|z_j - p_j| [m]")
        .y_label_formatter(&sci)
        .label_style((SANS, 14))
        .draw()?;
    let steps = 100;
    cb.draw_series((0..steps).map(|i| {
        let l0 = lmin + (lmax - lmin) * i as f64 / steps as f64;
        let l1 = lmin + (lmax - lmin) * (i + 1) as f64 / steps as f64;
        Rectangle::new([(0.0, 10f64.powf(l0)), (1.0, 10f64.powf(l1))], color(10f64.powf((l0 + l1) / 2.0)).filled())
    }))?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Max error of several runs (the paper's claim: N = 1000 closer than N = 100 after T)

fn max_error<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, runs: &[&RunData]) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let curves: Vec<(&RunData, Vec<f64>)> = runs.iter().filter_map(|r| Some((*r, r.max_error_per_frame()?))).collect();
    let top = curves.iter().flat_map(|c| &c.1).fold(0.0f64, |a, &b| a.max(b)).max(1e-12);
    let (floor, zeros) = log_floor(curves.iter().flat_map(|c| c.1.iter().copied()), top);
    let t1 = runs.iter().filter_map(|r| r.times.last().copied()).fold(1e-9f64, f64::max);
    let caption = if zeros {
        format!("Largest tracking error over the chain, max_j |z_j - p_j| (exact zeros at {})", sci(&floor))
    } else {
        "Largest tracking error over the chain, max_j |z_j - p_j|".to_string()
    };
    let mut chart = ChartBuilder::on(root)
        .caption(caption, title_font())
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t1, (floor..top * 2.0).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("max_j |z_j - p_j| [m]")
        .x_label_formatter(&tick)
        .y_label_formatter(&sci)
        .label_style(label_font())
        .draw()?;
    let palette = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];
    let mut kinds: Vec<String> = Vec::new();
    let sizes: Vec<usize> = {
        let mut s: Vec<usize> = runs.iter().map(|r| r.n).collect();
        s.sort_unstable();
        s.dedup();
        s
    };
    for (run, maxes) in &curves {
        let kind = run.scenario.target.kind_name().to_string();
        if !kinds.contains(&kind) {
            kinds.push(kind.clone());
        }
        let c = palette[kinds.iter().position(|k| *k == kind).unwrap_or(0) % palette.len()];
        let thin = sizes.first() == Some(&run.n) && sizes.len() > 1;
        let pts: Vec<(f64, f64)> = run.times.iter().copied().zip(maxes.iter().map(|e| e.max(floor))).collect();
        labelled_line(&mut chart, pts, c, thin.then_some((9, 5)), if thin { 2 } else { 3 }, run.label())?;
    }
    if let Some(run) = runs.first() {
        time_markers(&mut chart, run, floor, top * 2.0)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((SANS, 15))
        .draw()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Experiments

/// The plotted columns of experiment.csv, grouped by panel: errors, then blast radii.
pub fn experiment_groups(t: &CsvTable) -> Vec<(&'static str, Vec<usize>)> {
    let numeric = |i: usize| !t.rows.is_empty() && t.rows.iter().all(|r| r[i].is_some());
    let mut groups = Vec::new();
    let pick = |f: &dyn Fn(&str) -> bool| -> Vec<usize> {
        (1..t.columns.len()).filter(|&i| f(&t.columns[i].to_lowercase()) && numeric(i)).collect()
    };
    let errors = pick(&|c| c.contains("error"));
    let blast = pick(&|c| c.contains("blast_radius"));
    if !errors.is_empty() {
        groups.push(("error [m]", errors));
    }
    if !blast.is_empty() {
        groups.push(("blast radius [agents]", blast));
    }
    groups
}

fn experiment<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, t: &CsvTable) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let groups = experiment_groups(t);
    let xname = t.columns.first().cloned().unwrap_or_default();
    // A numeric first column is the x axis; otherwise the rows are categories.
    let numeric_x = !t.rows.is_empty() && t.rows.iter().all(|r| r[0].is_some());
    let xs: Vec<f64> = if numeric_x {
        t.rows.iter().map(|r| r[0].unwrap_or(0.0)).collect()
    } else {
        (0..t.rows.len()).map(|i| i as f64).collect()
    };
    let labels: Vec<String> = t.raw.iter().map(|r| r[0].clone()).collect();
    let (x0, x1) = if xs.is_empty() {
        (0.0, 1.0)
    } else {
        let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        padded(lo, hi, 0.05)
    };
    if groups.is_empty() {
        root.draw(&Text::new("experiment.csv has no numeric *error* or blast_radius* column", (20, 20), title_font()))?;
        return Ok(());
    }
    let palette = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(23, 190, 207),
    ];
    let xfmt = |v: &f64| -> String {
        if numeric_x {
            sci(v)
        } else {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                labels[i as usize].clone()
            } else {
                String::new()
            }
        }
    };
    for (area, (desc, cols)) in root.split_evenly((groups.len(), 1)).iter().zip(&groups) {
        let vals = cols.iter().flat_map(|&c| t.rows.iter().filter_map(move |r| r[c]));
        let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let log = desc.starts_with("error") && lo > 0.0 && hi / lo > 50.0;
        let mut builder = ChartBuilder::on(area);
        builder
            .caption(format!("{desc} against {xname}"), title_font())
            .margin(14)
            .x_label_area_size(50)
            .y_label_area_size(80);
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                let mut mesh = chart.configure_mesh();
                mesh.x_desc(xname.as_str())
                    .y_desc(*desc)
                    .x_label_formatter(&xfmt)
                    .y_label_formatter(&sci)
                    .label_style(label_font());
                if !numeric_x {
                    mesh.x_labels(labels.len().max(2));
                }
                mesh.draw()?;
                for (i, &c) in cols.iter().enumerate() {
                    let col = palette[i % palette.len()];
                    let pts: Vec<(f64, f64)> =
                        xs.iter().copied().zip(t.rows.iter().map(|r| r[c].unwrap_or(0.0))).collect();
                    chart
                        .draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?
                        .label(t.columns[c].clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
                    chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, col.filled())))?;
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font((SANS, 14))
                    .draw()?;
            }};
        }
        if log {
            body!(builder.build_cartesian_2d(x0..x1, (lo / 1.5..hi * 1.5).log_scale())?);
        } else {
            let (y0, y1) = padded(lo.min(0.0), hi, 0.08);
            body!(builder.build_cartesian_2d(x0..x1, y0..y1)?);
        }
    }
    Ok(())
}
