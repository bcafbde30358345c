//! experiment.csv: its error and blast-radius columns against the swept column.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::super::data::CsvTable;
use super::{label_font, padded, sci, title_font, DrawResult, SANS};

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

pub(super) fn experiment<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, t: &CsvTable) -> DrawResult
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
