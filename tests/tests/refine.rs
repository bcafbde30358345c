//! `refine = "discrete"` (issue 12) on the reference simulator: the refined plans arrive
//! on the discrete chain to the bounds, at the same effort, and stay there.

use wavechain::sim::simulate;
use wavechain::summary::{PerfSummary, Summary};
use wavechain::Setup;
use wavechain_config::{load, Scenario, Source};

fn preset(name: &str, overrides: &[(&str, &str)]) -> Scenario {
    let source = Source {
        preset: Some(name.into()),
        file: None,
        overrides: overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
    };
    load(&source).unwrap_or_else(|e| panic!("{e}"))
}

fn run(s: Scenario) -> Summary {
    let setup = Setup::new(s).unwrap_or_else(|e| panic!("{e}"));
    if let Some(r) = setup.plan.refinement() {
        eprintln!("  {r:?}");
    }
    let out = simulate(&setup, &mut |_| {});
    Summary::new("simulate", &setup, &out.metrics, out.steps_done, PerfSummary::default())
}

/// (none, discrete) summaries of one case, c = 2, T = 2, Courant 0.5, run to T + 4/c.
fn pair(target: &str, method: &str, n: &str) -> (Summary, Summary) {
    let o = |refine| {
        preset(target, &[("agents", n), ("method", method), ("courant", "0.5"), ("duration_secs", "4"), ("refine", refine)])
    };
    (run(o("none")), run(o("discrete")))
}

#[test]
fn refined_plans_meet_the_bounds_at_the_same_effort() {
    let cases = [("circle", "two-sided", 1e-6), ("knot", "two-sided", 5e-4), ("knot", "one-sided", 2e-3), ("circle", "one-sided", 5e-4)];
    for (target, method, bound) in cases {
        let mut refined_100 = f64::NAN;
        for n in ["100", "1000"] {
            let (none, disc) = pair(target, method, n);
            let (e0, e1) = (none.error.window_max, disc.error.window_max);
            let late = disc.error.late_window_max.unwrap_or(f64::NAN);
            eprintln!(
                "{target} {method} N={n}: window none {e0:.3e} discrete {e1:.3e} late {late:.3e}; follower accel {:.4} -> {:.4}, leader {:.4} -> {:.4}",
                none.effort.follower_accel_max, disc.effort.follower_accel_max, none.effort.leader_accel_max, disc.effort.leader_accel_max
            );
            if n == "100" {
                assert!(e1 <= bound, "{target} {method} N={n}: refined window {e1:e} above {bound:e}");
                refined_100 = e1;
            } else {
                assert!(e1 <= refined_100, "{target} {method}: N=1000 refined {e1:e} above N=100 refined {refined_100:e}");
            }
            let grow = |a: f64, b: f64| (b - a).abs() / a;
            assert!(grow(none.effort.follower_accel_max, disc.effort.follower_accel_max) <= 0.05, "{target} {method} N={n}: follower effort");
            assert!(grow(none.effort.leader_accel_max, disc.effort.leader_accel_max) <= 0.05, "{target} {method} N={n}: leader effort");
            // Undamped, nothing rings: the window after is as small as the first.
            assert!(late <= 2.0 * e1.max(1e-12), "{target} {method} N={n}: late window {late:e} vs {e1:e}");
        }
    }
}
