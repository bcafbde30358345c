//! `wavechain paper`: the paper's whole evidence in one go. Line, circle and knot for
//! N = 100 and N = 1000 (the paper's Sect. 5), each run through the multi-process runtime
//! (or the simulator with `--in-process`) into `<out>/<target>-<N>/` with its own report,
//! then side-by-side figures and `<out>/paper.md` with the table of window errors and
//! peak accelerations. Next to the paper's numbers the table has the window error of the
//! same scenario with `refine = "discrete"` (in-process); the figures stay the paper's plan.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use wavechain_config::Source;

use crate::error::CliError;
use crate::report::{self, Figure, RunData};
use crate::runtime::{RobotBin, RuntimeError};
use crate::setup::Setup;

/// What to run: every target at every size.
#[derive(Debug, Clone)]
pub struct PaperPlan {
    pub out: PathBuf,
    pub targets: Vec<String>,
    pub sizes: Vec<usize>,
    pub in_process: bool,
    pub robot_bin: RobotBin,
}

/// Run everything, write the figures and paper.md; returns paper.md's path.
pub fn paper(plan: &PaperPlan) -> Result<PathBuf, CliError> {
    // Every scenario is loaded and planned before anything runs: bad input fails first.
    let mut jobs = Vec::new();
    for target in &plan.targets {
        for &n in &plan.sizes {
            let source =
                Source { preset: Some(target.clone()), file: None, overrides: vec![("agents".into(), n.to_string())] };
            let scenario = wavechain_config::load(&source).map_err(CliError::bad_input)?;
            let setup = Setup::new(scenario).map_err(CliError::bad_input)?;
            jobs.push((target.clone(), n, setup));
        }
    }
    std::fs::create_dir_all(&plan.out).with_context(|| format!("creating {}", plan.out.display()))?;
    let mode = if plan.in_process { "simulator" } else { "multi-process runtime" };
    eprintln!("paper: {} runs ({mode}) into {}", jobs.len(), plan.out.display());
    let started = Instant::now();
    let mut runs: Vec<RunData> = Vec::new();
    let mut refined: Vec<f64> = Vec::new();
    for (i, (target, n, setup)) in jobs.iter().enumerate() {
        let dir = plan.out.join(format!("{target}-{n}"));
        eprintln!(
            "[{}/{}] {target}, N = {n}: {} steps of {:.2e} s ({} s) ...",
            i + 1,
            jobs.len(),
            setup.steps,
            setup.dt_secs,
            setup.scenario.duration_secs()
        );
        let t0 = Instant::now();
        let summary = if plan.in_process {
            let bar = crate::progress::bar(setup, &format!("{target} {n}"));
            let s = crate::execute::run_in_process(setup, &dir, &mut |k| bar.set_position(k));
            bar.finish_and_clear();
            let s = s?;
            if let crate::sim::Ended::Failed(e) = &s.ended {
                let context = format!("{target}, N = {n}: recorded steps kept in {}", dir.display());
                return Err(CliError::from(anyhow::Error::new(e.clone()).context(context)));
            }
            s.summary
        } else {
            // The runtime path `run` uses (its own progress bar, on a terminal).
            let x = crate::execute::run_multiprocess(setup, &dir, plan.robot_bin.clone(), true)?;
            if let Err(e) = x.result {
                let code = match &e {
                    RuntimeError::Interrupted { .. } => crate::error::EXIT_INTERRUPTED,
                    e if e.is_robot_failure() => crate::error::EXIT_ABORTED,
                    _ => crate::error::EXIT_FAILURE,
                };
                let context = format!("{target}, N = {n}: run aborted; recorded steps kept in {}", dir.display());
                return Err(CliError { code, error: anyhow::Error::new(e).context(context) });
            }
            x.summary
        };
        let data = report::load_run(&dir).map_err(|e| anyhow::Error::new(e).context("reading the run back"))?;
        report::run_figures(&data, &dir).map_err(anyhow::Error::new)?;
        let md = report::run_markdown(&data, "");
        let f = dir.join("report.md");
        std::fs::write(&f, format!("# Report: {target}-{n}\n\n{md}"))
            .with_context(|| format!("writing {}", f.display()))?;
        eprintln!(
            "      done in {:.1} s: window error max {:.3e} m, rms {:.3e} m; peak accel followers {:.3} leaders {:.3} m/s^2",
            t0.elapsed().as_secs_f64(),
            summary.error.window_max,
            summary.error.window_rms,
            summary.effort.follower_accel_max,
            summary.effort.leader_accel_max
        );
        runs.push(data);
        refined.push(refined_window_max(&setup.scenario)?);
    }
    eprintln!("paper: figures ...");
    let md = composite(&runs, &refined, &plan.out, mode).map_err(anyhow::Error::new)?;
    let f = plan.out.join("paper.md");
    std::fs::write(&f, md).with_context(|| format!("writing {}", f.display()))?;
    eprintln!("paper: done in {:.1} s; wrote {}", started.elapsed().as_secs_f64(), f.display());
    Ok(f)
}

/// The window error of the same scenario with the plan refined for the discrete chain
/// (simulator: the same trajectory as the runtime's).
fn refined_window_max(s: &wavechain_config::Scenario) -> Result<f64, CliError> {
    let mut s = s.clone();
    s.refine = Some(wavechain_config::Refine::Discrete);
    let setup = Setup::new(s).map_err(CliError::bad_input)?;
    let out = crate::sim::simulate(&setup, &mut |_| {});
    let summary = crate::summary::Summary::new("simulate", &setup, &out.metrics, out.steps_done, Default::default());
    Ok(summary.error.window_max)
}

fn find<'a>(runs: &'a [RunData], target: &str) -> Vec<&'a RunData> {
    let mut v: Vec<&RunData> = runs.iter().filter(|r| r.scenario.target.kind_name() == target).collect();
    v.sort_by_key(|r| r.n);
    v
}

/// The side-by-side figures and paper.md.
/// Kept whole: it writes paper.md top to bottom (table, the paper's claim checked,
/// figures), in the order the file reads.
fn composite(runs: &[RunData], refined: &[f64], out: &Path, mode: &str) -> Result<String, report::ReportError> {
    let mut md = String::new();
    let _ = writeln!(md, "# The paper's evidence, regenerated\n");
    let _ = writeln!(
        md,
        "Elamvazhuthi & Berman, Sect. 5: N robots start at rest at the origin and reach the target curve at \
         T = 2 s (c = 2, one-sided plan); every run lasts T + 2/c. Runs: {mode}. Regenerate with \
         `wavechain paper` (add `--in-process` to use the simulator).\n"
    );
    let _ = writeln!(
        md,
        "| target | N | error at T, max [m] | window [T, T+2/c] max [m] | window max, refined plan [m] | window rms [m] | peak follower accel [m/s²] | peak leader accel [m/s²] | wall [s] |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (i, r) in runs.iter().enumerate() {
        let g = |k: &str| r.summary_f64(k).map_or("—".to_string(), |v| format!("{v:.3e}"));
        let a = |k: &str| r.summary_f64(k).map_or("—".to_string(), |v| format!("{v:.4}"));
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.scenario.target.kind_name(),
            r.n,
            g("error.at_arrival_max"),
            g("error.window_max"),
            refined.get(i).map_or("—".to_string(), |v| format!("{v:.3e}")),
            g("error.window_rms"),
            a("effort.follower_accel_max"),
            a("effort.leader_accel_max"),
            r.summary_f64("perf.wall_secs").map_or("—".to_string(), |v| format!("{v:.2}")),
        );
    }
    let _ = writeln!(
        md,
        "\n*Refined plan*: the same scenario with `refine = \"discrete\"` (simulator), the leaders' paths \
         corrected for the discrete chain (`docs/refine.md`); every figure below is the paper's plan.\n"
    );
    // The paper's claim, checked: the larger chain stays closer to the target after T.
    let mut targets: Vec<&str> = runs.iter().map(|r| r.scenario.target.kind_name()).collect();
    targets.dedup();
    for t in &targets {
        let v = find(runs, t);
        if let (Some(small), Some(large)) = (v.first(), v.last()) {
            if small.n != large.n {
                let (es, el) = (small.summary_f64("error.window_rms"), large.summary_f64("error.window_rms"));
                if let (Some(es), Some(el)) = (es, el) {
                    let verdict = if el < es { "closer" } else { "NOT closer" };
                    let _ = writeln!(
                        md,
                        "- {t}: N = {} is {verdict} to the target over [T, T+2/c] than N = {} (rms {el:.3e} m vs {es:.3e} m, {:.1}x).",
                        large.n,
                        small.n,
                        es / el.max(1e-300)
                    );
                }
            }
        }
    }
    md.push('\n');

    let fig = |md: &mut String, figure: Figure<'_>, stem: &str, caption: &str| -> Result<(), report::ReportError> {
        report::save(&figure, out, stem)?;
        let _ = writeln!(md, "![{caption}]({stem}.png)\n\n*{caption}* ([SVG]({stem}.svg))\n");
        Ok(())
    };
    let planar: Vec<&RunData> = ["line", "circle"].iter().flat_map(|t| find(runs, t)).collect();
    if !planar.is_empty() {
        fig(
            &mut md,
            Figure::Trajectories(planar),
            "fig1_trajectories",
            "Fig. 1: trajectories of 10 agents to the target line and circle (black), N = 100 and N = 1000.",
        )?;
    }
    let knot = find(runs, "knot");
    if !knot.is_empty() {
        fig(
            &mut md,
            Figure::Snapshots(knot),
            "fig2_knot",
            "Fig. 2: all agents at t = 0.1 s, 0.5 s and T converging to the knot (black).",
        )?;
    }
    let circle = find(runs, "circle");
    if !circle.is_empty() {
        fig(
            &mut md,
            Figure::Errors { runs: circle.clone(), log: false },
            "fig3_circle_error",
            "Fig. 3: errors of 10 agents to the circle; both panels share the y axis.",
        )?;
        fig(&mut md, Figure::Errors { runs: circle, log: true }, "fig3_circle_error_log", "Fig. 3 on a log scale.")?;
    }
    let all: Vec<&RunData> = runs.iter().collect();
    fig(
        &mut md,
        Figure::MaxError(all),
        "max_error",
        "Largest error over the chain against time, every run (dashed: the smaller N).",
    )?;
    let _ = writeln!(
        md,
        "Each run's own report: {}.",
        runs.iter()
            .map(|r| {
                let name = r.dir.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                format!("[{name}]({name}/report.md)")
            })
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(md)
}
