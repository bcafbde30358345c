//! Progress bars for long runs and for sweeps of runs (hidden on short runs and when
//! stderr is not a terminal).

use indicatif::{ProgressBar, ProgressStyle};

use crate::setup::Setup;

/// Work (agent-steps) below which a run is too short to deserve a bar: the simulator
/// does ~1e8 agent-steps a second, the multi-process runtime ~1e5.
const LONG_SIMULATION_AGENT_STEPS: f64 = 5e7;
const LONG_RUN_AGENT_STEPS: f64 = 5e5;

/// A bar over the run's steps; `what` is "run" for the multi-process runtime.
pub fn bar(setup: &Setup, what: &str) -> ProgressBar {
    let work = setup.n_agents as f64 * setup.steps as f64;
    let long = if what == "run" { LONG_RUN_AGENT_STEPS } else { LONG_SIMULATION_AGENT_STEPS };
    if work < long {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(setup.steps);
    let style = ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} steps ({eta})")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(what.to_string());
    bar
}

/// A bar over the runs of a sweep (`study`, `experiment`); `{msg}` may name the run in
/// progress. Hidden when stderr is not a terminal, as every indicatif bar on stderr.
pub fn runs_bar(what: &str, runs: u64) -> ProgressBar {
    let bar = ProgressBar::new(runs);
    let style = ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} runs ({eta}) {msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(what.to_string());
    bar
}
