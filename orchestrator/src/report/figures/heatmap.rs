//! log10 of every agent's error over time, as an image.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::super::data::RunData;
use super::{int_tick, label_font, sci, tick, title_font, DrawResult, SANS};

pub(super) fn heatmap<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &RunData, svg: bool) -> DrawResult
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
