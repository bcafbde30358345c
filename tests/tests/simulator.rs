//! Oracles 2-5 of the math note on the reference simulator.

use wavechain::summary::Summary;
use wavechain_config::Scenario;
use wavechain_tests::{preset, setup, simulated};

fn run(s: Scenario) -> Summary {
    simulated(&setup(s))
}

// Oracle 2: at the magic step (Courant 1) leapfrog reproduces d'Alembert exactly, so the
// continuum plan lands on the target to round-off, for every N.
#[test]
fn courant_one_lands_exactly() {
    for name in ["line", "circle", "knot"] {
        for n in ["100", "1000"] {
            for method in ["one-sided", "two-sided"] {
                let s = run(preset(name, &[("agents", n), ("courant", "1"), ("method", method)]));
                assert!(s.error.at_arrival_max < 1e-11, "{name} N={n} {method}: {:e}", s.error.at_arrival_max);
                assert!(s.error.window_max < 1e-10, "{name} N={n} {method}: window {:e}", s.error.window_max);
            }
        }
    }
}

// Oracle 3: at Courant <= 0.5 the residual is dispersion, O(N^-2).
#[test]
fn window_error_falls_about_4x_per_doubling() {
    let e = |n: &str| run(preset("circle", &[("agents", n), ("courant", "0.5")])).error.window_max;
    let (e100, e200, e1000) = (e("100"), e("200"), e("1000"));
    let per_doubling = e100 / e200;
    assert!(per_doubling > 3.0 && per_doubling < 5.5, "100 -> 200: {per_doubling}x ({e100:e} -> {e200:e})");
    assert!(e100 / e1000 >= 20.0, "100 -> 1000: {}x ({e100:e} -> {e1000:e})", e100 / e1000);
    assert!(e1000 < 1e-3, "N = 1000 window error {e1000:e}");
}

// Oracle 4: Courant 1.01 grows without bound; Courant 1 does not. The config refuses
// 1.01, so the scenario is edited after validation to reach the simulator.
#[test]
fn courant_above_one_diverges() {
    let mut s = preset("circle", &[("agents", "60"), ("duration_secs", "8")]);
    s.courant = Some(1.01);
    let bad = run(s);
    // NaN (overflowed) counts as diverged.
    let late = bad.error.late_window_max.unwrap_or(f64::INFINITY);
    assert!(late.is_nan() || late >= 1e3, "Courant 1.01 stayed bounded: {:?}", bad.error);
    let good = run(preset("circle", &[("agents", "60"), ("duration_secs", "8"), ("courant", "1")]));
    assert!(good.error.later_window_max.is_some_and(|e| e < 1e-9), "{:?}", good.error);
}

// Oracle 5: the control effort does not grow with N (the paper's headline claim).
#[test]
fn peak_accelerations_are_independent_of_n() {
    for name in ["line", "circle", "knot"] {
        let a = run(preset(name, &[("agents", "100")]));
        let b = run(preset(name, &[("agents", "1000")]));
        for (what, x, y) in [
            ("follower", a.effort.follower_accel_max, b.effort.follower_accel_max),
            ("leader", a.effort.leader_accel_max, b.effort.leader_accel_max),
        ] {
            assert!(x > 0.0 && y > 0.0);
            assert!((x - y).abs() / x < 0.2, "{name} {what}: N=100 {x} vs N=1000 {y}");
        }
    }
}

#[test]
fn simulation_is_deterministic() {
    let a = run(preset("knot", &[]));
    let b = run(preset("knot", &[]));
    assert_eq!(a.error, b.error);
    assert_eq!(a.effort, b.effort);
}

#[test]
fn rk4_agrees_with_verlet_at_small_steps() {
    let v = run(preset("circle", &[("courant", "0.25")]));
    let r = run(preset("circle", &[("courant", "0.25"), ("integrator", "rk4")]));
    let rel = (v.error.window_max - r.error.window_max).abs() / v.error.window_max;
    assert!(rel < 0.1, "verlet {:e} rk4 {:e}", v.error.window_max, r.error.window_max);
}
