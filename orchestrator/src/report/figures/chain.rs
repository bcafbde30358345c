//! The chain in the plane: trajectories of some agents (paper Fig. 1) and snapshots of
//! all of them against the target (paper Fig. 2).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::super::data::RunData;
use super::{
    agent_color, bounds, equal_ranges, fmt_secs, label_font, padded, tick, time_markers, title_font, DrawResult, SANS,
};

/// Paper Fig. 1: trajectories of up to 10 agents. Kept whole: one chart's axes and
/// layers, for 1-, 2- and 3-dimensional chains.
pub(super) fn trajectories<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, run: &RunData) -> DrawResult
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

/// One snapshot panel: a frame, and the leg whose target it is drawn against when that is
/// not simply the leg in charge at the frame.
#[derive(Debug, Clone, Copy)]
pub(super) struct Panel {
    frame: usize,
    /// With `[[legs]]`: the leg whose target is drawn, and whether the panel is that
    /// leg's arrival T_i.
    leg: Option<(usize, bool)>,
}

/// The snapshot panels of a run. One manoeuvre: t = 0.1 s, 0.5 s and T against the
/// target. With `[[legs]]`: 0.1 s against leg 0's target, then each leg's arrival T_i
/// against that leg's own target (at T_i the next leg may already be in charge: its
/// hand-over is at T_i).
pub(super) fn snapshot_panels(run: &RunData) -> Vec<Panel> {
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

/// Paper Fig. 2: every agent at each panel's frame against its target. Kept whole: one
/// panel's caption, axes and layers, for 1-, 2- and 3-dimensional chains.
pub(super) fn snapshots<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, run: &RunData) -> DrawResult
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
