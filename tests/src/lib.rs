//! Integration tests for wavechain live in `tests/tests/`; this library holds what the
//! pure (in-process) tests share: a preset scenario with overrides, and a simulator run
//! summarised as `summary.json` would be.

use wavechain::sim::simulate;
use wavechain::summary::{PerfSummary, Summary};
use wavechain::Setup;
use wavechain_config::{load, Scenario, Source};

/// The preset `name` with `overrides` (scenario keys and values, as on the command line).
pub fn preset(name: &str, overrides: &[(&str, &str)]) -> Scenario {
    let source = Source {
        preset: Some(name.into()),
        file: None,
        overrides: overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
    };
    load(&source).unwrap_or_else(|e| panic!("{e}"))
}

/// The setup of a scenario the test expects to be valid.
pub fn setup(s: Scenario) -> Setup {
    Setup::new(s).unwrap_or_else(|e| panic!("{e}"))
}

/// `simulate` of `setup`, summarised (per-leg figures included).
pub fn simulated(setup: &Setup) -> Summary {
    let out = simulate(setup, &mut |_| {});
    let mut summary = Summary::new("simulate", setup, &out.metrics, out.steps_done, PerfSummary::default());
    summary.legs = out.legs;
    summary
}
