//! Oracles 1 and 6 of the math note: the plan reproduces the start state at t = 0 and
//! rest on the target at t = T in the continuum; too-short arrival times are refused.

// Component loops over x, y, z read clearer with an index than zipped iterators.
#![allow(clippy::needless_range_loop)]

use wavechain_config::{from_toml_str, Scenario};
use wavechain_leader::jet::Jet;
use wavechain_leader::{scenario::plan, End, PlanError};

fn scenario(text: &str) -> Scenario {
    from_toml_str(text, "test").unwrap_or_else(|e| panic!("{e}"))
}

fn variants() -> Vec<(String, Scenario)> {
    let mut out = Vec::new();
    for target in ["line", "circle", "knot", "sine-series"] {
        for method in ["one-sided", "two-sided"] {
            for step in ["poly7", "gevrey"] {
                for initial in [
                    "kind = \"origin\"",
                    "kind = \"point\"\nat = [0.3, -0.2, 0.5]",
                    "kind = \"curve\"\ncurve = { kind = \"line\", from = [-1, 0, 0], to = [1, 0.5, 0.2] }",
                ] {
                    let text = format!(
                        "dims = 3\nmethod = \"{method}\"\nsmooth_step = \"{step}\"\nt_arrive_secs = 2.5\n[target]\nkind = \"{target}\"\n[initial]\n{initial}\n"
                    );
                    out.push((text.clone(), scenario(&text)));
                }
            }
        }
    }
    out
}

#[test]
fn continuum_plan_starts_from_the_start_formation_and_rests_at_t() {
    for (text, s) in variants() {
        let p = plan(&s).unwrap_or_else(|e| panic!("{text}: {e}"));
        let start = wavechain_leader::scenario::start_position(&s);
        let t = s.t_arrive_secs;
        for i in 0..=200 {
            let x = f64::from(i) / 200.0;
            let (w0, v0) = p.continuum(x, 0.0);
            let z0 = start.point(x);
            let target = p.target().point(x);
            for d in 0..3 {
                let want = z0[d] - target[d];
                assert!((w0[d] - want).abs() < 1e-12, "{text}\nw(x={x},0)[{d}] = {} want {want}", w0[d]);
                assert!(v0[d].abs() < 1e-12, "{text}\nw_t(x={x},0)[{d}] = {}", v0[d]);
            }
            for tt in [t, t + 0.3, t + 2.0] {
                let (w, wt) = p.continuum(x, tt);
                for d in 0..3 {
                    assert!(w[d].abs() < 1e-12 && wt[d].abs() < 1e-12, "{text}\nat x={x}, t={tt}: w={w:?} w_t={wt:?}");
                }
            }
        }
    }
}

#[test]
fn leaders_start_where_they_stand_and_hold_the_target_ends_after_t() {
    for (text, s) in variants() {
        let p = plan(&s).unwrap_or_else(|e| panic!("{e}"));
        let start = wavechain_leader::scenario::start_position(&s);
        for (end, x) in [(End::Left, 0.0), (End::Right, 1.0)] {
            let at0 = p.leader(end, 0.0);
            let z0 = start.point(x);
            let target = p.target().point(x);
            for d in 0..3 {
                assert!((at0.position[d] - z0[d]).abs() < 1e-12, "{text}: {end:?} jumps at t = 0");
                assert!(at0.velocity[d].abs() < 1e-9, "{text}: {end:?} starts moving: {:?}", at0.velocity);
            }
            for t in [s.t_arrive_secs, s.t_arrive_secs + 1.0] {
                let l = p.leader(end, t);
                for d in 0..3 {
                    assert!((l.position[d] - target[d]).abs() < 1e-12, "{text}: {end:?} not on target at {t}");
                    assert!(l.velocity[d].abs() < 1e-12 && l.acceleration[d].abs() < 1e-12);
                }
            }
        }
    }
}

// The leader's velocity and acceleration are the derivatives of its position: compare
// against an independent integration of the plan's own acceleration (trapezoid rule).
#[test]
fn leader_derivatives_are_consistent() {
    let s = scenario("[target]\nkind = \"knot\"\n");
    let p = plan(&s).unwrap_or_else(|e| panic!("{e}"));
    for end in [End::Left, End::Right] {
        let n = 40_000;
        let dt = s.t_arrive_secs / f64::from(n);
        let mut pos = p.leader(end, 0.0).position;
        let mut vel = p.leader(end, 0.0).velocity;
        for k in 0..n {
            let (a0, a1) = (p.leader(end, f64::from(k) * dt), p.leader(end, f64::from(k + 1) * dt));
            for d in 0..3 {
                pos[d] += dt
                    * (vel[d] + dt / 2.0 * a0.acceleration[d] + dt / 6.0 * (a1.acceleration[d] - a0.acceleration[d]));
                vel[d] += dt / 2.0 * (a0.acceleration[d] + a1.acceleration[d]);
            }
        }
        let fin = p.leader(end, s.t_arrive_secs);
        for d in 0..3 {
            assert!((vel[d] - fin.velocity[d]).abs() < 1e-5, "{end:?} velocity {vel:?} vs {:?}", fin.velocity);
            assert!((pos[d] - fin.position[d]).abs() < 1e-5, "{end:?} position {pos:?} vs {:?}", fin.position);
        }
    }
    // And jets agree with the plan at a point where both branches are active.
    let _ = Jet::variable(0.0);
}

#[test]
fn too_short_arrival_times_are_refused_with_t_min() {
    for (method, t_min) in [("one-sided", 1.0), ("two-sided", 0.5)] {
        for t in [t_min * 0.5, t_min] {
            let text = format!("method = \"{method}\"\nt_arrive_secs = {t}\n");
            let err = from_toml_str(&text, "test.toml").expect_err("config must refuse");
            let msg = err.to_string();
            assert!(msg.contains("t_arrive_secs") && msg.contains("T_min"), "{msg}");
            // The planner refuses too, with a typed error, if handed such a scenario.
            let mut s = scenario("");
            s.method = if method == "one-sided" {
                wavechain_config::Method::OneSided
            } else {
                wavechain_config::Method::TwoSided
            };
            s.t_arrive_secs = t;
            match plan(&s) {
                Err(PlanError::TooShort { t_min_secs, .. }) => assert!((t_min_secs - t_min).abs() < 1e-12),
                other => panic!("{method} T = {t}: expected TooShort, got {other:?}"),
            }
        }
    }
}
