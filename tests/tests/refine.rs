//! `refine = "discrete"` (issue 12) on the reference simulator: the refined plans arrive
//! on the discrete chain to the issue's bounds, at the same effort, and stay there.

use wavechain::sim::simulate;
use wavechain::summary::Summary;
use wavechain::Setup;
use wavechain_config::Scenario;
use wavechain_tests::{preset, setup, simulated};

fn run(s: Scenario) -> Summary {
    let setup = setup(s);
    if let Some(r) = setup.plan.refinement() {
        eprintln!("  {r:?}");
    }
    simulated(&setup)
}

/// (none, discrete) summaries of one case, c = 2, T = 2, Courant 0.5, run to T + 4/c
/// (N = 100) or T + 2/c.
fn pair(target: &str, method: &str, n: &str) -> (Summary, Summary) {
    let dur = if n == "100" { "4" } else { "3" };
    let o = |refine| {
        preset(
            target,
            &[("agents", n), ("method", method), ("courant", "0.5"), ("duration_secs", dur), ("refine", refine)],
        )
    };
    (run(o("none")), run(o("discrete")))
}

#[test]
fn refined_plans_meet_the_bounds_at_the_same_effort() {
    let cases = [
        ("circle", "two-sided", 1e-6),
        ("knot", "two-sided", 5e-4),
        ("knot", "one-sided", 2e-3),
        ("circle", "one-sided", 5e-4),
    ];
    for (target, method, bound) in cases {
        let mut refined_100 = f64::NAN;
        for n in ["100", "1000"] {
            let (none, disc) = pair(target, method, n);
            let (e0, e1) = (none.error.window_max, disc.error.window_max);
            let late = disc.error.late_window_max.unwrap_or(0.0);
            eprintln!(
                "{target} {method} N={n}: window none {e0:.3e} discrete {e1:.3e} late {late:.3e}; follower accel {:.4} -> {:.4}, leader {:.4} -> {:.4}",
                none.effort.follower_accel_max, disc.effort.follower_accel_max, none.effort.leader_accel_max, disc.effort.leader_accel_max
            );
            if n == "100" {
                assert!(e1 <= bound, "{target} {method} N={n}: refined window {e1:e} above {bound:e}");
                refined_100 = e1;
            } else {
                assert!(
                    e1 <= refined_100,
                    "{target} {method}: N=1000 refined {e1:e} above N=100 refined {refined_100:e}"
                );
            }
            let grow = |a: f64, b: f64| (b - a).abs() / a;
            assert!(
                grow(none.effort.follower_accel_max, disc.effort.follower_accel_max) <= 0.05,
                "{target} {method} N={n}: follower effort"
            );
            assert!(
                grow(none.effort.leader_accel_max, disc.effort.leader_accel_max) <= 0.05,
                "{target} {method} N={n}: leader effort"
            );
            // Undamped, nothing rings: the window after is as small as the first.
            if n == "100" {
                assert!(late <= 1.5 * e1.max(1e-12), "{target} {method} N={n}: late window {late:e} vs {e1:e}");
            }
        }
    }
}

fn legs_scenario(refine: &str) -> Scenario {
    // Circle at 2 s; the knot from 3 s to 6 s; the line from 7 s to 10 s: each leg's
    // window [T_i, T_i + 1 s] is cut by the next hand-over, one-sided plans, c = 2.
    let text = format!(
        r#"
agents = 100
dims = 3
refine = "{refine}"
duration_secs = 11.0
[target]
kind = "circle"
[[legs]]
t_start_secs = 3.0
t_arrive_secs = 6.0
[legs.target]
kind = "knot"
[[legs]]
t_start_secs = 7.0
t_arrive_secs = 10.0
[legs.target]
kind = "line"
from = [-1.0, 0.0, 0.0]
to = [1.0, 0.5, 0.0]
"#
    );
    wavechain_config::from_toml_str(&text, "legs.toml").unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn every_leg_of_a_reformation_is_refined_from_the_handover_state() {
    let legs = |refine| {
        let setup = Setup::new(legs_scenario(refine)).unwrap_or_else(|e| panic!("{e}"));
        simulate(&setup, &mut |_| {}).legs
    };
    let (none, disc) = (legs("none"), legs("discrete"));
    assert_eq!(none.len(), 3);
    for (i, (a, b)) in none.iter().zip(&disc).enumerate() {
        eprintln!(
            "leg {i}: window none {:.3e} discrete {:.3e} ({:.0}x)",
            a.window_max,
            b.window_max,
            a.window_max / b.window_max
        );
        assert!(b.window_max * 10.0 <= a.window_max, "leg {i}: {:e} vs {:e}", b.window_max, a.window_max);
    }
}

/// Other Courant numbers (dt not dividing T), a start formation in motion (a saved
/// state with velocities), a sampled-curve start: refinement still removes the residual.
#[test]
fn refines_any_courant_number_and_start_formation() {
    for (courant, method) in [("0.3", "two-sided"), ("0.77", "one-sided"), ("0.95", "two-sided")] {
        let case = |refine| {
            let s = preset(
                "circle",
                &[
                    ("agents", "60"),
                    ("courant", courant),
                    ("method", method),
                    ("refine", refine),
                    ("t_arrive_secs", "1.7"),
                ],
            );
            run(s).error.window_max
        };
        let (a, b) = (case("none"), case("discrete"));
        eprintln!("courant {courant} {method}: none {a:.3e} discrete {b:.3e}");
        assert!(b * 10.0 <= a, "courant {courant} {method}: {b:e} vs {a:e}");
    }
    // A start in motion: the chain's state half-way through a knot manoeuvre.
    let mid = preset("knot", &[("agents", "50"), ("duration_secs", "1.1")]);
    let setup = Setup::new(mid).unwrap_or_else(|e| panic!("{e}"));
    let out = simulate(&setup, &mut |_| {});
    let dir = std::env::temp_dir().join(format!("wavechain-refine-state-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let file = dir.join("final_state.bin");
    let state = wavechain_config::ChainState {
        step: out.steps_done,
        t_secs: setup.t_of(out.steps_done),
        positions: out.final_state.iter().map(|k| k.position).collect(),
        velocities: out.final_state.iter().map(|k| k.velocity).collect(),
    };
    assert!(state.velocities.iter().any(|v| v.iter().any(|x| x.abs() > 0.1)), "the start must be in motion");
    wavechain_config::write_state(&file, &state).unwrap_or_else(|e| panic!("{e}"));
    let from_state = |refine: &str| {
        let text = format!(
            "agents = 50\nrefine = \"{refine}\"\nmethod = \"two-sided\"\n[target]\nkind = \"circle\"\n[initial]\nkind = \"state\"\nfile = {:?}\n",
            file.display().to_string()
        );
        run(wavechain_config::from_toml_str(&text, "state.toml").unwrap_or_else(|e| panic!("{e}"))).error.window_max
    };
    let (a, b) = (from_state("none"), from_state("discrete"));
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!("start in motion: none {a:.3e} discrete {b:.3e}");
    assert!(b * 10.0 <= a, "start in motion: {b:e} vs {a:e}");
}
