//! `wavechain study`: planning and feedback studies on the in-process simulator, printed
//! as markdown tables (and written to `study.md` with `--out DIR`).
//!
//! 1. Error after arrival vs N, open loop and with each post-arrival feedback.
//! 2. Window error vs T for the one-sided and two-sided plans ("refused" at T <= T_min).
//! 3. Peak accelerations vs N.
//! 4. The continuum plan against the plan refined for the discrete chain
//!    (`refine = "discrete"`): window error, late window, effort and planning time vs N.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use wavechain_config::{load, Scenario, Source};

use crate::cli::CliError;
use crate::setup::Setup;
use crate::sim::simulate;
use crate::summary::{PerfSummary, Summary};

#[derive(Args, Debug, Clone)]
pub struct StudyArgs {
    /// Target preset of the studies.
    #[arg(long, default_value = "circle")]
    pub preset: String,
    /// Chain lengths of the N studies.
    #[arg(long, value_delimiter = ',', default_value = "100,200,500,1000")]
    pub sizes: Vec<usize>,
    /// Arrival times of the T study (N = 100).
    #[arg(long, value_delimiter = ',', default_value = "0.6,0.8,1.0,1.2,1.5,2,3")]
    pub times: Vec<f64>,
    /// The damping beta of the feedback study.
    #[arg(long, default_value_t = 0.02)]
    pub damping: f64,
    /// Also write the tables to DIR/study.md.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn scenario(preset: &str, overrides: &[(&str, String)]) -> Result<Scenario, CliError> {
    let source = Source {
        preset: Some(preset.to_string()),
        file: None,
        overrides: overrides.iter().map(|(k, v)| (k.to_string(), v.clone())).collect(),
    };
    load(&source).map_err(CliError::bad_input)
}

fn run(s: Scenario) -> Result<Summary, CliError> {
    let setup = Setup::new(s).map_err(CliError::bad_input)?;
    let out = simulate(&setup, &mut |_| {});
    Ok(Summary::new("simulate", &setup, &out.metrics, out.steps_done, PerfSummary::default()))
}

fn e(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.2e}"))
}

/// Run the studies and print the tables.
pub fn cmd_study(a: &StudyArgs) -> Result<(), CliError> {
    let mut md = String::new();
    let p = &a.preset;
    let c = scenario(p, &[])?.wave_speed;
    let t = scenario(p, &[])?.t_arrive_secs;
    let dur = format!("{}", t + 6.0 / c);
    let beta = format!("{}", a.damping);

    writeln!(md, "### Error after arrival vs N ({p}, one-sided, T = {t} s, c = {c}, beta = {beta})\n").ok();
    writeln!(
        md,
        "Max over agents of |z_j - p_j| over [T+2/c, T+4/c] / [T+4/c, T+6/c]; damping with the default \
         (auto) sub-steps, and with one exchange a step (`damping_substeps = 1`).\n"
    )
    .ok();
    writeln!(
        md,
        "| N | open loop | damping | damping, 1 sub-step | absorbing leader | damping + absorbing |\n|---|---|---|---|---|---|"
    )
    .ok();
    let mut efforts = Vec::new();
    for &n in &a.sizes {
        let base = vec![("agents", n.to_string()), ("duration_secs", dur.clone())];
        let with = |extra: &[(&'static str, &str)]| -> Result<Summary, CliError> {
            let mut o = base.clone();
            o.extend(extra.iter().map(|(k, v)| (*k, v.to_string())));
            run(scenario(p, &o)?)
        };
        eprintln!("study: N = {n} ...");
        let open = with(&[])?;
        let damp = with(&[("post_arrival.damping", &beta)])?;
        let damp1 = with(&[("post_arrival.damping", &beta), ("post_arrival.damping_substeps", "1")])?;
        let absorb = with(&[("post_arrival.absorbing_leader", "true")])?;
        let both = with(&[("post_arrival.damping", &beta), ("post_arrival.absorbing_leader", "true")])?;
        let cell = |s: &Summary| format!("{} / {}", e(s.error.late_window_max), e(s.error.later_window_max));
        writeln!(
            md,
            "| {n} | {} | {} | {} | {} | {} |",
            cell(&open),
            cell(&damp),
            cell(&damp1),
            cell(&absorb),
            cell(&both)
        )
        .ok();
        efforts.push((n, open.error.window_max, open.effort.follower_accel_max, open.effort.leader_accel_max));
    }

    writeln!(md, "\n### Window error vs T ({p}, N = 100, c = {c})\n").ok();
    writeln!(md, "Max error over [T, T+2/c]; T_min = 2/c = {} s one-sided, 1/c = {} s two-sided.\n", 2.0 / c, 1.0 / c)
        .ok();
    writeln!(md, "| T (s) | one-sided | two-sided |\n|---|---|---|").ok();
    for &tt in &a.times {
        let mut row = format!("| {tt} |");
        for m in ["one-sided", "two-sided"] {
            let o = [("t_arrive_secs", format!("{tt}")), ("method", m.to_string())];
            let cell = match scenario(p, &o) {
                Ok(s) => e(Some(run(s)?.error.window_max)),
                Err(_) => format!("refused (T <= T_min = {} s)", if m == "one-sided" { 2.0 / c } else { 1.0 / c }),
            };
            write!(row, " {cell} |").ok();
        }
        writeln!(md, "{row}").ok();
    }

    writeln!(md, "\n### Peak accelerations vs N ({p}, one-sided, T = {t} s, open loop)\n").ok();
    writeln!(md, "| N | window error | peak follower accel | peak leader accel |\n|---|---|---|---|").ok();
    for (n, w, f, l) in efforts {
        writeln!(md, "| {n} | {w:.2e} | {f:.3} | {l:.3} |").ok();
    }

    refine_table(&mut md, a)?;

    out!("{md}");
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let f = dir.join("study.md");
        std::fs::write(&f, &md).with_context(|| format!("writing {}", f.display()))?;
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}

/// Study 4: `refine = "none"` vs `"discrete"`, both methods, at every size.
fn refine_table(md: &mut String, a: &StudyArgs) -> Result<(), CliError> {
    let p = &a.preset;
    let s0 = scenario(p, &[])?;
    let (c, t) = (s0.wave_speed, s0.t_arrive_secs);
    let dur = format!("{}", t + 4.0 / c);
    writeln!(
        md,
        "\n### Continuum plan vs plan refined for the discrete chain ({p}, T = {t} s, c = {c}, Courant {})\n",
        s0.courant()
    )
    .ok();
    writeln!(
        md,
        "Max error over [T, T+2/c] (and [T+2/c, T+4/c]), no feedback; peak follower / leader acceleration; \
         plan time: making the plan (the refinement is nearly all of it for `discrete`).\n"
    )
    .ok();
    writeln!(
        md,
        "| N | method | none: window / late | discrete: window / late | gain | peak follower none / discrete | peak leader none / discrete | plan time none / discrete (s) |\n|---|---|---|---|---|---|---|---|"
    )
    .ok();
    for &n in &a.sizes {
        for m in ["one-sided", "two-sided"] {
            eprintln!("study: refine, N = {n}, {m} ...");
            let mut cells = Vec::new();
            for r in ["none", "discrete"] {
                let sc = scenario(
                    p,
                    &[
                        ("agents", n.to_string()),
                        ("method", m.into()),
                        ("duration_secs", dur.clone()),
                        ("refine", r.into()),
                    ],
                )?;
                let t0 = std::time::Instant::now();
                let setup = Setup::new(sc).map_err(CliError::bad_input)?;
                let plan_secs = t0.elapsed().as_secs_f64();
                let out = simulate(&setup, &mut |_| {});
                cells.push((
                    Summary::new("simulate", &setup, &out.metrics, out.steps_done, PerfSummary::default()),
                    plan_secs,
                ));
            }
            let (none, disc) = (&cells[0], &cells[1]);
            let w = |s: &Summary| format!("{} / {}", e(Some(s.error.window_max)), e(s.error.late_window_max));
            writeln!(
                md,
                "| {n} | {m} | {} | {} | {:.0}x | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} |",
                w(&none.0),
                w(&disc.0),
                none.0.error.window_max / disc.0.error.window_max,
                none.0.effort.follower_accel_max,
                disc.0.effort.follower_accel_max,
                none.0.effort.leader_accel_max,
                disc.0.effort.leader_accel_max,
                none.1,
                disc.1
            )
            .ok();
        }
    }
    Ok(())
}
