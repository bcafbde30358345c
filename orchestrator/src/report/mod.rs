//! `wavechain report DIR`: a run's (or an experiment's) output directory turned into
//! figures (PNG and SVG, drawn with plotters) and a `report.md` with the summary table.
//!
//! Figures of a run directory (`simulate`, `run`):
//! - `trajectories`: 10 evenly spaced agents from the start to the target (paper Fig. 1);
//! - `snapshots`: all agents at t = 0.1 s, 0.5 s and T with the target (paper Fig. 2);
//!   with `[[legs]]`, at 0.1 s and at each leg's arrival T_i against that leg's target;
//! - `error`, `error_log`: |z_j - p_j| of 10 agents over time (paper Fig. 3), every
//!   arrival (each T_i with `[[legs]]`) marked;
//! - `plan`: the leaders' planned position, velocity and acceleration (plan.csv);
//! - `error_heatmap`: the error over (time, agent): waves and fault blast radii.
//!
//! An experiment directory (one holding `experiment.csv`, one row per run) gets
//! `experiment`: every numeric `*error*` / `blast_radius*` column against the first one.

pub mod animation;
pub mod data;
pub mod figures;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::Value;

pub use data::{load_run, RunData};
pub use figures::{save, Figure};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{}: missing (is this the output directory of `simulate`, `run` or `experiment`?)", file.display())]
    Missing { file: PathBuf },
    #[error("{}: corrupt: {reason}", file.display())]
    Corrupt { file: PathBuf, reason: String },
    #[error("{}: cannot read: {source}", file.display())]
    Read { file: PathBuf, source: std::io::Error },
    #[error("{}: not a directory", dir.display())]
    NotADirectory { dir: PathBuf },
    #[error("{}: drawing failed: {reason}", file.display())]
    Draw { file: PathBuf, reason: String },
    #[error("{}: cannot write: {source}", file.display())]
    Write { file: PathBuf, source: std::io::Error },
}

impl ReportError {
    /// Bad input (exit code 2) rather than a failure to write (exit code 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, ReportError::Missing { .. } | ReportError::Corrupt { .. } | ReportError::NotADirectory { .. })
    }
}

/// What `report` wrote.
#[derive(Debug, Clone, Default)]
pub struct Written {
    pub figures: Vec<PathBuf>,
    pub report: Option<PathBuf>,
}

/// Figure stems of a run directory, in the order of report.md, with their captions.
pub const RUN_FIGURES: [(&str, &str); 6] = [
    ("trajectories", "Trajectories of 10 evenly spaced agents from the start to the target curve (black)."),
    ("snapshots", "All agents at t = 0.1 s, 0.5 s and T, with the target curve."),
    ("error", "Tracking error |z_j - p_j| of 10 agents over time; dashed: T and T + 2/c."),
    ("error_log", "The same on a log scale."),
    ("plan", "The leaders' planned position, velocity and acceleration."),
    ("error_heatmap", "The error over (time, agent), log colour scale: waves travel along the chain."),
];

/// Write the figures and report.md of `dir` into `dir`.
pub fn report(dir: &Path) -> Result<Written, ReportError> {
    if !dir.is_dir() {
        return Err(ReportError::NotADirectory { dir: dir.to_path_buf() });
    }
    let experiment = dir.join("experiment.csv");
    let has_experiment = experiment.is_file();
    let mut written = Written::default();
    let mut md = String::new();
    let title = dir.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| dir.display().to_string());
    let _ = writeln!(md, "# Report: {title}\n");

    if has_experiment {
        let table = data::read_numeric_csv(&experiment)?;
        if table.rows.is_empty() {
            return Err(ReportError::Corrupt { file: experiment, reason: "has no rows".into() });
        }
        written.figures.extend(save(&Figure::Experiment(&table), dir, "experiment")?);
        let _ = writeln!(md, "## Experiment\n");
        md.push_str(&csv_markdown(&table));
        let _ = writeln!(md, "\n![Errors and blast radii against {}](experiment.png)\n", table.columns[0]);
    }
    if !has_experiment || data::is_run_dir(dir) {
        let run = load_run(dir)?;
        written.figures.extend(run_figures(&run, dir)?);
        md.push_str(&run_markdown(&run, ""));
    }
    let f = dir.join("report.md");
    std::fs::write(&f, md).map_err(|e| ReportError::Write { file: f.clone(), source: e })?;
    written.report = Some(f);
    Ok(written)
}

/// Every figure of one run, into `out`.
pub fn run_figures(run: &RunData, out: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    files.extend(save(&Figure::Trajectories(vec![run]), out, "trajectories")?);
    files.extend(save(&Figure::Snapshots(vec![run]), out, "snapshots")?);
    if run.errors.is_some() {
        files.extend(save(&Figure::Errors { runs: vec![run], log: false }, out, "error")?);
        files.extend(save(&Figure::Errors { runs: vec![run], log: true }, out, "error_log")?);
    }
    files.extend(save(&Figure::Plan(run), out, "plan")?);
    if run.errors.is_some() {
        files.extend(save(&Figure::Heatmap(run), out, "error_heatmap")?);
    }
    files.push(animation::write(run, out)?);
    Ok(files)
}

/// The summary table and figures of one run, as Markdown; `prefix` is the figures'
/// path relative to the Markdown file.
pub fn run_markdown(run: &RunData, prefix: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "## Run: {}\n", run.label());
    let _ = writeln!(md, "| quantity | value |\n|---|---|");
    let mut rows = Vec::new();
    flatten("", &run.summary, &mut rows);
    for (k, v) in rows {
        let _ = writeln!(md, "| `{k}` | {v} |");
    }
    md.push('\n');
    md.push_str(&legs_markdown(run));
    for note in &run.notes {
        let _ = writeln!(md, "> Note: {note}\n");
    }
    let _ = writeln!(
        md,
        "![The chain forming (animated PNG; time and max error on each frame)]({prefix}{}.png)\n",
        animation::STEM
    );
    for (stem, caption) in RUN_FIGURES {
        if run.errors.is_none() && stem.starts_with("error") {
            continue;
        }
        // With `[[legs]]` the snapshots and the markers are per leg.
        let caption = match stem {
            _ if run.legs.len() <= 1 => caption,
            "snapshots" => "All agents at t = 0.1 s and at each leg's arrival T_i, against that leg's target curve.",
            "error" => "Tracking error |z_j - p_j| of 10 agents over time, against the leg in charge; dashed: each T_i and the last T_i + 2/c.",
            _ => caption,
        };
        let _ = writeln!(md, "![{caption}]({prefix}{stem}.png)\n\n*{caption}* ([SVG]({prefix}{stem}.svg))\n");
    }
    md
}

/// With `[[legs]]`: a table per leg, each against its own target: `summary.json`'s
/// numbers (the simulator's, every step) when it has them, else the recorded frames'.
fn legs_markdown(run: &RunData) -> String {
    let mut md = String::new();
    if run.leg_errors.is_empty() {
        return md;
    }
    let _ = writeln!(md, "### Legs: each against its own target\n");
    let c = run.wave_speed;
    let stride = run.summary.get("record_stride").and_then(Value::as_u64).unwrap_or(0);
    for (i, l) in run.leg_errors.iter().enumerate() {
        let _ = writeln!(md, "#### Leg {i}: {}\n", l.kind);
        let _ = writeln!(md, "| quantity | value |\n|---|---|");
        let _ = writeln!(md, "| target | {} |", l.kind);
        if i == 0 {
            let _ = writeln!(md, "| in charge from [s] | 0 |");
        } else {
            let _ = writeln!(md, "| in charge from [s] | {} (hand-over from leg {}) |", secs(l.start_secs), i - 1);
        }
        let _ = writeln!(md, "| arrival T_{i} [s] | {} |", secs(l.t_arrive_secs));
        let at = if l.from_summary || (l.at_arrival_secs - l.t_arrive_secs).abs() < 1e-9 {
            format!("{:.6e}", l.at_arrival_max)
        } else {
            format!("{:.6e} (at the recorded frame t = {} s)", l.at_arrival_max, secs(l.at_arrival_secs))
        };
        let _ = writeln!(md, "| max error at T_{i} | {at} |");
        let taken_over_at_arrival = l.cut_by_next.filter(|&next| next <= l.t_arrive_secs + 1e-9);
        let window = match (l.window_max, taken_over_at_arrival) {
            (Some(w), Some(next)) => format!(
                "empty: leg {} takes over at {} s, the arrival, so no step after it is this leg's; the arrival step alone: {w:.6e}",
                i + 1,
                secs(next)
            ),
            (Some(w), None) => format!("{w:.6e}"),
            (None, Some(next)) => format!(
                "empty: leg {} takes over at {} s, the arrival, so no step after it is this leg's{}",
                i + 1,
                secs(next),
                if l.from_summary { "" } else { " (and the recorded frames miss the arrival step)" }
            ),
            (None, None) => format!(
                "empty: no recorded frame in [T_{i}, {} s] (every {stride} steps recorded; `record_stride = 1` records every step)",
                secs(l.window_end_secs)
            ),
        };
        let _ = writeln!(md, "| window max over [T_{i}, end] | {window} |");
        let end = match l.cut_by_next {
            Some(next) if taken_over_at_arrival.is_none() => {
                format!(
                    "{} (leg {} takes over at {} s, before T_{i} + 2/c)",
                    secs(l.window_end_secs),
                    i + 1,
                    secs(next)
                )
            }
            Some(_) => secs(l.window_end_secs),
            None => format!(
                "{} (T_{i} + 2/c = {} s, or the run's end)",
                secs(l.window_end_secs),
                secs(l.t_arrive_secs + 2.0 / c)
            ),
        };
        let _ = writeln!(md, "| window end [s] | {end} |");
        let source = if l.from_summary {
            "summary.json's `legs` (every step)".to_string()
        } else if stride == 1 {
            "the recorded frames (every step)".to_string()
        } else {
            format!("the recorded frames (every {stride} steps; `record_stride = 1` gives every step)")
        };
        let _ = writeln!(md, "| from | {source} |\n");
    }
    md
}

/// Seconds as the tables show them: up to 6 decimals, no trailing zeros.
fn secs(t: f64) -> String {
    format!("{}", (t * 1e6).round() / 1e6)
}

/// The summary's fields as table rows: nested objects by dotted key, lists of numbers
/// or words joined, lists of objects one row per field (`key[i].field`). `legs` is left
/// out: it has a table per leg.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    match v {
        Value::Object(m) => {
            for (k, v) in m {
                if prefix.is_empty() && k == "legs" {
                    continue;
                }
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&key, v, out);
            }
        }
        Value::Array(a) if a.iter().all(|x| !x.is_object() && !x.is_array()) => {
            let cells: Vec<String> = a
                .iter()
                .map(|x| {
                    let mut one = Vec::new();
                    flatten("", x, &mut one);
                    one.pop().map(|(_, s)| s).unwrap_or_default()
                })
                .collect();
            out.push((prefix.to_string(), if cells.is_empty() { "—".into() } else { cells.join(", ") }));
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), x, out);
            }
        }
        Value::Number(n) => {
            let s = match (n.as_u64(), n.as_i64(), n.as_f64()) {
                (Some(u), _, _) => u.to_string(),
                (_, Some(i), _) => i.to_string(),
                (_, _, Some(f)) if f != 0.0 && (f.abs() < 1e-3 || f.abs() >= 1e6) => format!("{f:.4e}"),
                (_, _, Some(f)) => format!("{}", (f * 1e6).round() / 1e6),
                _ => n.to_string(),
            };
            out.push((prefix.to_string(), s));
        }
        Value::Null => out.push((prefix.to_string(), "—".into())),
        Value::String(s) => out.push((prefix.to_string(), s.clone())),
        Value::Bool(b) => out.push((prefix.to_string(), b.to_string())),
    }
}

fn csv_markdown(t: &data::CsvTable) -> String {
    let mut md = String::new();
    // A quoted field may hold a `|`: escaped, it stays in its cell.
    let cell = |c: &String| c.replace('|', "\\|").replace('\n', " ");
    let _ = writeln!(md, "| {} |", t.columns.iter().map(cell).collect::<Vec<_>>().join(" | "));
    let _ = writeln!(md, "|{}|", vec!["---"; t.columns.len()].join("|"));
    for r in &t.raw {
        let _ = writeln!(md, "| {} |", r.iter().map(cell).collect::<Vec<_>>().join(" | "));
    }
    md
}
