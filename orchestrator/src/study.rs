//! `wavechain study`: planning and feedback studies on the in-process simulator, printed
//! as markdown tables (and written to `study.md` with `--out DIR`). Every simulation of
//! every study is queued first and run on all cores; the tables are made from the
//! results in queue order, so they are the same as run one after another.
//!
//! 1. Error after arrival vs N, open loop and with each post-arrival feedback.
//! 2. Window error vs T for the one-sided and two-sided plans ("refused" at T <= T_min).
//! 3. Peak accelerations vs N.
//! 4. The continuum plan against the plan refined for the discrete chain
//!    (`refine = "discrete"`): window error, late window, effort and planning time vs N.

use std::fmt::Write as _;
use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::Context;
use clap::Args;
use wavechain_config::{load, Scenario, Source};

use crate::error::CliError;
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
    /// Simulations run at once [default: one per core]; the tables do not depend on it.
    #[arg(long)]
    pub jobs: Option<std::num::NonZeroUsize>,
}

fn scenario(preset: &str, overrides: &[(&str, String)]) -> Result<Scenario, CliError> {
    let source = Source {
        preset: Some(preset.to_string()),
        file: None,
        overrides: overrides.iter().map(|(k, v)| (k.to_string(), v.clone())).collect(),
    };
    load(&source).map_err(CliError::bad_input)
}

/// One in-process run of a study and what it gave: its summary and how long making
/// its plan took (`Setup::new`).
struct Done {
    summary: Summary,
    plan_secs: f64,
}

/// Every run a study needs, queued in table order before any starts; each run's
/// result is taken back by its index, so the tables come out as a sequential study's.
#[derive(Default)]
struct Runs {
    scenarios: Vec<Scenario>,
}

impl Runs {
    /// Queue a run; its index into [`Runs::run_all`]'s results.
    fn add(&mut self, s: Scenario) -> usize {
        self.scenarios.push(s);
        self.scenarios.len() - 1
    }

    /// Run every queued scenario on `jobs` threads (default: one per core), each taking
    /// the next simulation when it is free, with a progress bar; the results in queue
    /// order. Each run is independent and deterministic, so the results are the
    /// sequential run's; only the plan times see the other threads.
    fn run_all(self, jobs: Option<NonZeroUsize>) -> Result<Vec<Done>, CliError> {
        let total = self.scenarios.len();
        let bar = crate::progress::runs_bar("study", total as u64);
        let cores = std::thread::available_parallelism().map_or(1, NonZeroUsize::get);
        let threads = jobs.map_or(cores, NonZeroUsize::get).min(total.max(1));
        let next = AtomicUsize::new(0);
        let slots: Vec<Mutex<Option<Result<Done, CliError>>>> = (0..total).map(|_| Mutex::new(None)).collect();
        std::thread::scope(|scope| {
            for _ in 0..threads {
                scope.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(s) = self.scenarios.get(i) else { return };
                    if crate::signals::interrupted().is_some() {
                        return;
                    }
                    let done = run(s.clone());
                    if let Ok(mut slot) = slots[i].lock() {
                        *slot = Some(done);
                    }
                    bar.inc(1);
                });
            }
        });
        bar.finish_and_clear();
        slots
            .into_iter()
            .map(|m| {
                m.into_inner()
                    .ok()
                    .flatten()
                    .unwrap_or_else(|| Err(anyhow::anyhow!("the study was interrupted").into()))
            })
            .collect()
    }
}

fn run(s: Scenario) -> Result<Done, CliError> {
    let t0 = std::time::Instant::now();
    let setup = Setup::new(s).map_err(CliError::bad_input)?;
    let plan_secs = t0.elapsed().as_secs_f64();
    let out = simulate(&setup, &mut |_| {});
    Ok(Done {
        summary: Summary::new("simulate", &setup, &out.metrics, out.steps_done, PerfSummary::default()),
        plan_secs,
    })
}

fn e(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.2e}"))
}

/// The feedback variants of study 1, in column order.
const FEEDBACK: [&[(&str, &str)]; 5] = [
    &[],
    &[("post_arrival.damping", "BETA")],
    &[("post_arrival.damping", "BETA"), ("post_arrival.damping_substeps", "1")],
    &[("post_arrival.absorbing_leader", "true")],
    &[("post_arrival.damping", "BETA"), ("post_arrival.absorbing_leader", "true")],
];

/// Run the studies (every simulation on all cores) and print the tables.
/// Kept whole: every study's runs are queued here, run at once, and their tables printed
/// in queue order; split, the queue and its results would pass from part to part.
pub fn cmd_study(a: &StudyArgs) -> Result<(), CliError> {
    let mut md = String::new();
    let p = &a.preset;
    let s0 = scenario(p, &[])?;
    let (c, t) = (s0.wave_speed, s0.t_arrive_secs);
    let dur = format!("{}", t + 6.0 / c);
    let beta = format!("{}", a.damping);

    // Every scenario first (a bad one is refused before any run), then all runs at once.
    let mut runs = Runs::default();
    let mut feedback = Vec::new();
    for &n in &a.sizes {
        let base = vec![("agents", n.to_string()), ("duration_secs", dur.clone())];
        let mut row = Vec::new();
        for extra in FEEDBACK {
            let mut o = base.clone();
            o.extend(extra.iter().map(|(k, v)| (*k, if *v == "BETA" { beta.clone() } else { v.to_string() })));
            row.push(runs.add(scenario(p, &o)?));
        }
        feedback.push((n, row));
    }
    let mut by_t = Vec::new();
    for &tt in &a.times {
        let mut row = Vec::new();
        for m in ["one-sided", "two-sided"] {
            let o = [("t_arrive_secs", format!("{tt}")), ("method", m.to_string())];
            row.push(match scenario(p, &o) {
                Ok(s) => Ok(runs.add(s)),
                Err(_) => Err(format!("refused (T <= T_min = {} s)", if m == "one-sided" { 2.0 / c } else { 1.0 / c })),
            });
        }
        by_t.push((tt, row));
    }
    let refine_dur = format!("{}", t + 4.0 / c);
    let mut refine = Vec::new();
    for &n in &a.sizes {
        for m in ["one-sided", "two-sided"] {
            let mut pair = Vec::new();
            for r in ["none", "discrete"] {
                let o = [
                    ("agents", n.to_string()),
                    ("method", m.into()),
                    ("duration_secs", refine_dur.clone()),
                    ("refine", r.into()),
                ];
                pair.push(runs.add(scenario(p, &o)?));
            }
            refine.push((n, m, pair));
        }
    }
    let done = runs.run_all(a.jobs)?;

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
    let cell = |s: &Summary| format!("{} / {}", e(s.error.late_window_max), e(s.error.later_window_max));
    for (n, row) in &feedback {
        let cells: Vec<String> = row.iter().map(|&i| cell(&done[i].summary)).collect();
        writeln!(md, "| {n} | {} |", cells.join(" | ")).ok();
    }

    writeln!(md, "\n### Window error vs T ({p}, N = 100, c = {c})\n").ok();
    writeln!(md, "Max error over [T, T+2/c]; T_min = 2/c = {} s one-sided, 1/c = {} s two-sided.\n", 2.0 / c, 1.0 / c)
        .ok();
    writeln!(md, "| T (s) | one-sided | two-sided |\n|---|---|---|").ok();
    for (tt, row) in &by_t {
        let cells: Vec<String> = row
            .iter()
            .map(|r| match r {
                Ok(i) => e(Some(done[*i].summary.error.window_max)),
                Err(refused) => refused.clone(),
            })
            .collect();
        writeln!(md, "| {tt} | {} |", cells.join(" | ")).ok();
    }

    writeln!(md, "\n### Peak accelerations vs N ({p}, one-sided, T = {t} s, open loop)\n").ok();
    writeln!(md, "| N | window error | peak follower accel | peak leader accel |\n|---|---|---|---|").ok();
    for (n, row) in &feedback {
        let open = &done[row[0]].summary;
        writeln!(
            md,
            "| {n} | {:.2e} | {:.3} | {:.3} |",
            open.error.window_max, open.effort.follower_accel_max, open.effort.leader_accel_max
        )
        .ok();
    }

    refine_table(&mut md, &s0, p, &refine, &done);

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
fn refine_table(md: &mut String, s0: &Scenario, p: &str, rows: &[(usize, &str, Vec<usize>)], done: &[Done]) {
    let (c, t) = (s0.wave_speed, s0.t_arrive_secs);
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
    for (n, m, pair) in rows {
        let (none, disc) = (&done[pair[0]], &done[pair[1]]);
        let w = |s: &Summary| format!("{} / {}", e(Some(s.error.window_max)), e(s.error.late_window_max));
        writeln!(
            md,
            "| {n} | {m} | {} | {} | {:.0}x | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} |",
            w(&none.summary),
            w(&disc.summary),
            none.summary.error.window_max / disc.summary.error.window_max,
            none.summary.effort.follower_accel_max,
            disc.summary.effort.follower_accel_max,
            none.summary.effort.leader_accel_max,
            disc.summary.effort.leader_accel_max,
            none.plan_secs,
            disc.plan_secs
        )
        .ok();
    }
}
