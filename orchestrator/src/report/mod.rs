//! `wavechain report DIR`: a run's (or an experiment's) output directory turned into
//! figures (PNG and SVG, drawn with plotters) and a `report.md` with the summary table.
//!
//! Figures of a run directory (`simulate`, `run`):
//! - `trajectories`: 10 evenly spaced agents from the start to the target (paper Fig. 1);
//! - `snapshots`: all agents at t = 0.1 s, 0.5 s and T with the target (paper Fig. 2);
//! - `error`, `error_log`: |z_j - p_j| of 10 agents over time (paper Fig. 3);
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
        let _ = writeln!(md, "![{caption}]({prefix}{stem}.png)\n\n*{caption}* ([SVG]({prefix}{stem}.svg))\n");
    }
    md
}

/// With `[[legs]]`: each leg's error against its own target (from the recorded frames;
/// equal to `summary.json`'s `legs` of `simulate` when every step is recorded).
fn legs_markdown(run: &RunData) -> String {
    let mut md = String::new();
    if run.leg_errors.is_empty() {
        return md;
    }
    let _ = writeln!(
        md,
        "### Legs: each against its own target
"
    );
    let _ = writeln!(
        md,
        "| leg | target | arrival T_i [s] | max error at T_i | at frame t [s] | window max over [T_i, end] | window end [s] |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for (i, l) in run.leg_errors.iter().enumerate() {
        let _ = writeln!(
            md,
            "| {i} | {} | {} | {:.6e} | {} | {:.6e} | {} |",
            l.kind, l.t_arrive_secs, l.at_arrival_max, l.at_arrival_secs, l.window_max, l.window_end_secs
        );
    }
    let stride = run.summary.get("record_stride").and_then(Value::as_u64).unwrap_or(0);
    if stride != 1 {
        let _ = writeln!(
            md,
            "\nRead from the recorded frames (every {stride} steps): `record_stride = 1` gives the figures of every step."
        );
    }
    md.push('\n');
    md
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    match v {
        Value::Object(m) => {
            for (k, v) in m {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&key, v, out);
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
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

fn csv_markdown(t: &data::CsvTable) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "| {} |", t.columns.join(" | "));
    let _ = writeln!(md, "|{}|", vec!["---"; t.columns.len()].join("|"));
    for r in &t.raw {
        let _ = writeln!(md, "| {} |", r.join(" | "));
    }
    md
}
