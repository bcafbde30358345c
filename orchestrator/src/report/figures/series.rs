//! Curves over time: the agents' errors (paper Fig. 3), the leaders' plan, the max error
//! of several runs.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::super::data::RunData;
use super::{
    agent_color, label_font, labelled_line, log_floor, padded, sci, tick, time_markers, title_font, DrawResult, SANS,
};

pub(super) fn errors<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &RunData,
    log: bool,
    top: f64,
) -> DrawResult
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

pub(super) fn plan<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &RunData) -> DrawResult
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

pub(super) fn max_error<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, runs: &[&RunData]) -> DrawResult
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
