//! `chain.png`: an animated PNG (APNG) of the chain forming, drawn with plotters like
//! the still figures and encoded with the `png` crate (no extra dependency). x-y for
//! planar targets, a slowly rotating 3-D view for 3-D ones; each frame shows the time
//! and the current max error. Bounded: at most [`MAX_FRAMES`] frames of
//! [`SIZE`] pixels (a few MB at most; the test checks < 5 MB).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::data::RunData;
use super::figures::{bounds, equal_ranges, fmt_secs, padded, register_font, sci, DrawError, SANS};
use super::ReportError;

pub const MAX_FRAMES: usize = 120;
pub const SIZE: (u32, u32) = (480, 420);
pub const STEM: &str = "chain";

/// The run's frames picked evenly in time (first and last included).
pub fn picked_frames(run: &RunData) -> Vec<usize> {
    super::data::sample_indices(run.frames(), MAX_FRAMES)
}

/// Write `out/chain.png`.
pub fn write(run: &RunData, out: &Path) -> Result<PathBuf, ReportError> {
    register_font();
    let file = out.join(format!("{STEM}.png"));
    let fail = |e: DrawError| ReportError::Draw { file: file.clone(), reason: e.to_string() };
    let frames = picked_frames(run);
    let maxes = run.max_error_per_frame();
    let (w, h) = SIZE;
    let io = std::fs::File::create(&file).map_err(|e| ReportError::Write { file: file.clone(), source: e })?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(io), w, h);
    // Indexed on the 6x6x6 colour cube: a third of the raw size and far better
    // compression than RGB, exact for white, black, blue and the greys of the axes.
    enc.set_color(png::ColorType::Indexed);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_palette(
        (0..216u32).flat_map(|i| [i / 36, (i / 6) % 6, i % 6].map(|c| (c * 51) as u8)).collect::<Vec<u8>>(),
    );
    enc.set_compression(png::Compression::Best);
    enc.set_animated(frames.len() as u32, 0).map_err(|e| fail(e.into()))?;
    // About 8 s for the whole run, at least 40 ms a frame.
    enc.set_frame_delay(((8000 / frames.len().max(1)) as u16).max(40), 1000).map_err(|e| fail(e.into()))?;
    let mut writer = enc.write_header().map_err(|e| fail(e.into()))?;
    let all = (0..run.frames()).flat_map(|f| (0..run.n).map(move |j| run.at(f, j)));
    let (lo, hi) = bounds(all.chain(run.all_curve_points()));
    let mut pixels = vec![255u8; (w * h * 3) as usize];
    for (i, &f) in frames.iter().enumerate() {
        pixels.fill(255);
        {
            let root = BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area();
            let max = maxes.as_ref().map(|m| m[f]);
            draw_frame(&root, run, f, max, lo, hi, i as f64 / frames.len().max(1) as f64).map_err(fail)?;
            root.present().map_err(|e| fail(e.into()))?;
        }
        writer.write_image_data(&indexed(&pixels)).map_err(|e| fail(e.into()))?;
    }
    writer.finish().map_err(|e| fail(e.into()))?;
    Ok(file)
}

/// RGB to the nearest entry of the 6x6x6 cube.
fn indexed(rgb: &[u8]) -> Vec<u8> {
    let level = |c: u8| ((c as u32 * 5 + 127) / 255) as u8;
    rgb.chunks_exact(3).map(|p| level(p[0]) * 36 + level(p[1]) * 6 + level(p[2])).collect()
}

fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    run: &RunData,
    f: usize,
    max_error: Option<f64>,
    lo: [f64; 3],
    hi: [f64; 3],
    turn: f64,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let mut caption = format!("{}   t = {}", run.label(), fmt_secs(run.times[f]));
    if let Some(e) = max_error {
        caption.push_str(&format!("   max error {}", sci(&e)));
    }
    let curve = run.leg_target(f).map(|l| l.curve.clone()).unwrap_or_default();
    let agents = (0..run.n).map(|j| run.at(f, j));
    let leader = |j: usize| j == 0 || j + 1 == run.n;
    if run.dims >= 3 {
        let (x0, x1) = padded(lo[0], hi[0], 0.05);
        let (y0, y1) = padded(lo[1], hi[1], 0.05);
        let (z0, z1) = padded(lo[2], hi[2], 0.05);
        let mut chart =
            ChartBuilder::on(root).caption(caption, (SANS, 15)).margin(8).build_cartesian_3d(x0..x1, z0..z1, y0..y1)?;
        chart.with_projection(|mut p| {
            p.pitch = 0.45;
            p.yaw = 0.7 + turn * std::f64::consts::TAU;
            p.scale = 0.75;
            p.into_matrix()
        });
        chart.configure_axes().label_style((SANS, 11)).max_light_lines(2).draw()?;
        chart.draw_series(LineSeries::new(curve.iter().map(|p| (p[0], p[2], p[1])), BLACK.stroke_width(2)))?;
        chart.draw_series(LineSeries::new(agents.clone().map(|p| (p[0], p[2], p[1])), BLUE.mix(0.4)))?;
        chart.draw_series(agents.enumerate().map(|(j, p)| {
            let c = if leader(j) { RGBColor(255, 128, 0) } else { BLUE };
            Circle::new((p[0], p[2], p[1]), if leader(j) { 5 } else { 3 }, c.filled())
        }))?;
    } else {
        let ((x0, x1), (y0, y1)) = equal_ranges(lo, hi, 0, 1);
        let mut chart = ChartBuilder::on(root)
            .caption(caption, (SANS, 15))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart.configure_mesh().label_style((SANS, 11)).light_line_style(WHITE.mix(0.0)).draw()?;
        chart.draw_series(LineSeries::new(curve.iter().map(|p| (p[0], p[1])), BLACK.stroke_width(2)))?;
        chart.draw_series(LineSeries::new(agents.clone().map(|p| (p[0], p[1])), BLUE.mix(0.4)))?;
        chart.draw_series(agents.enumerate().map(|(j, p)| {
            let c = if leader(j) { RGBColor(255, 128, 0) } else { BLUE };
            Circle::new((p[0], p[1]), if leader(j) { 5 } else { 3 }, c.filled())
        }))?;
    }
    Ok(())
}
