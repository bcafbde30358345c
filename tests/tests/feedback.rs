//! Beyond the paper, on the reference simulator: feedback after arrival (math note,
//! section 8) and re-formation through several targets.

use wavechain::summary::Summary;
use wavechain_config::{load, Scenario, Source};
use wavechain_tests::{preset, setup, simulated};

fn scenario(preset: Option<&str>, text: Option<&str>, overrides: &[(&str, &str)]) -> Result<Scenario, String> {
    let file = text.map(|t| {
        let dir = std::env::temp_dir().join(format!("wavechain-feedback-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join(format!("s{}.toml", t.len() ^ (t.as_ptr() as usize)));
        std::fs::write(&f, t).unwrap();
        f
    });
    let source = Source {
        preset: preset.map(Into::into),
        file,
        overrides: overrides.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
    };
    load(&source).map_err(|e| e.to_string())
}

fn run(s: Scenario) -> Summary {
    simulated(&setup(s))
}

/// T + 6/c with the paper's T = 2, c = 2.
const DURATION: &str = "5";

#[test]
fn damping_after_arrival_removes_the_knot_residual() {
    let open = run(preset("knot", &[("duration_secs", DURATION)]));
    let damped = run(preset("knot", &[("duration_secs", DURATION), ("post_arrival.damping", "0.02")]));
    let (o, d) = (open.error.late_window_max.unwrap(), damped.error.late_window_max.unwrap());
    eprintln!("knot N=100 late window: open {o:e}, damped {d:e}: {}x", o / d);
    assert!(o / d >= 100.0, "open {o:e} damped {d:e}: only {}x", o / d);
    // Before T nothing changes.
    assert_eq!(open.error.at_arrival_max, damped.error.at_arrival_max);
}

#[test]
fn damping_and_absorbing_leader_at_n_1000() {
    let base = [("agents", "1000"), ("duration_secs", DURATION)];
    let with = |extra: &[(&'static str, &'static str)]| {
        let mut o = base.to_vec();
        o.extend_from_slice(extra);
        run(preset("circle", &o))
    };
    let open = with(&[]);
    // One exchange a step (damping_substeps = 1): the low modes are left to the leader.
    let both = with(&[
        ("post_arrival.damping", "0.02"),
        ("post_arrival.damping_substeps", "1"),
        ("post_arrival.absorbing_leader", "true"),
    ]);
    let absorb = with(&[("post_arrival.absorbing_leader", "true")]);
    let late = |s: &Summary| s.error.late_window_max.unwrap();
    let later = |s: &Summary| s.error.later_window_max.unwrap();
    eprintln!(
        "circle N=1000 late: open {:e} both {:e} ({}x); later: open {:e} absorbing {:e} ({}x)",
        late(&open),
        late(&both),
        late(&open) / late(&both),
        later(&open),
        later(&absorb),
        later(&open) / later(&absorb)
    );
    assert!(late(&open) / late(&both) >= 20.0);
    assert!(later(&open) / later(&absorb) >= 5.0);
}

const KNOT: &str =
    "kind = \"knot\"\nfrequencies = [3.0, 2.0, 7.0]\nphases = [0.7, 0.2, 0.0]\namplitude = [1.0, 1.0, 1.0]\n";
const CIRCLE: &str = "kind = \"circle\"\nradius = 1.0\n";
const LINE: &str = "kind = \"line\"\nfrom = [-1.0, 0.0, 0.0]\nto = [1.0, 0.5, 0.0]\n";

/// The same manoeuvre from rest on the previous curve: `initial` = `from`, `target` = `to`.
fn from_rest(from: &str, to: &str, duration: f64) -> Summary {
    let text = format!(
        "refine = \"none\"\ndims = 3\nt_arrive_secs = {duration}\n[target]\n{to}\n[initial]\nkind = \"curve\"\n[initial.curve]\n{from}\n"
    );
    run(scenario(None, Some(&text), &[]).unwrap_or_else(|e| panic!("{e}")))
}

// The paper's (continuum) plans: the legs must behave as fresh manoeuvres do (the refined
// legs are `tests/tests/refine.rs`). Circle at 2 s, knot at 6 s, line at 10 s, holding each target for 2/c before the next
// hand-over so every leg's window [T_i, T_i + 2/c] is complete.
#[test]
fn reformation_circle_knot_line_matches_fresh_manoeuvres() {
    let text = format!(
        "refine = \"none\"\ndims = 3\nt_arrive_secs = 2.0\n[target]\n{CIRCLE}\n\
         [[legs]]\nt_start_secs = 3.0\nt_arrive_secs = 6.0\n[legs.target]\n{KNOT}\n\
         [[legs]]\nt_start_secs = 7.0\nt_arrive_secs = 10.0\n[legs.target]\n{LINE}\n"
    );
    let chain = run(scenario(None, Some(&text), &[]).unwrap_or_else(|e| panic!("{e}")));
    assert_eq!(chain.legs.len(), 3);
    assert_eq!(chain.steps_done, chain.steps);
    let first = run(scenario(None, Some(&format!("refine = \"none\"\ndims = 3\n[target]\n{CIRCLE}\n")), &[]).unwrap());
    let refs = [
        first.error.window_max,
        from_rest(CIRCLE, KNOT, 3.0).error.window_max,
        from_rest(KNOT, LINE, 3.0).error.window_max,
    ];
    for (i, (leg, r)) in chain.legs.iter().zip(refs).enumerate() {
        eprintln!("leg {i}: window {:e} (fresh {r:e}), at arrival {:e}", leg.window_max, leg.at_arrival_max);
        assert!(leg.window_max <= 2.0 * r, "leg {i}: {:e} vs fresh {r:e}", leg.window_max);
    }
    // The last leg is the summary's window.
    assert_eq!(chain.error.window_max, chain.legs[2].window_max);
}

// Back to back (each leg hands over at the previous arrival, the example): the
// last target is still reached as well as from rest.
#[test]
fn reformation_back_to_back() {
    let text = format!(
        "refine = \"none\"\ndims = 3\nt_arrive_secs = 2.0\n[target]\n{CIRCLE}\n\
         [[legs]]\nt_arrive_secs = 5.0\n[legs.target]\n{KNOT}\n\
         [[legs]]\nt_arrive_secs = 8.0\n[legs.target]\n{LINE}\n"
    );
    let chain = run(scenario(None, Some(&text), &[]).unwrap_or_else(|e| panic!("{e}")));
    let fresh = from_rest(KNOT, LINE, 3.0);
    eprintln!(
        "back to back: last window {:e} (fresh {:e}); legs {:?}",
        chain.error.window_max, fresh.error.window_max, chain.legs
    );
    assert!(chain.error.window_max <= 2.0 * fresh.error.window_max);
    assert!(chain.legs.iter().all(|l| l.at_arrival_max.is_finite()), "{:?}", chain.legs);
}

#[test]
fn legs_are_validated() {
    let e = scenario(Some("circle"), Some("[[legs]]\nt_arrive_secs = 2.5\n"), &[]).unwrap_err();
    assert!(e.contains("legs[0].t_arrive_secs") && e.contains("T_min = 1"), "{e}");
    let e = scenario(Some("circle"), Some("[[legs]]\nt_arrive_secs = 9.0\nt_start_secs = 1.0\n"), &[]).unwrap_err();
    assert!(e.contains("legs[0].t_start_secs"), "{e}");
    let e = scenario(
        Some("circle"),
        Some("[[legs]]\nt_arrive_secs = 9.0\n[legs.target]\nkind = \"circle\"\nradius = -1\n"),
        &[],
    )
    .unwrap_err();
    assert!(e.contains("legs[0].target.radius"), "{e}");
    let e = scenario(Some("circle"), Some("[[legs]]\ntarget = { kind = \"line\" }\n"), &[]).unwrap_err();
    assert!(e.contains("t_arrive_secs"), "{e}");
    let s = scenario(Some("circle"), Some("[[legs]]\nt_arrive_secs = 4.0\n"), &[]).unwrap();
    assert_eq!(s.duration_secs(), 5.0, "default duration ends 2/c after the last arrival");
}

// At the default Courant number 0.5 every beta is stable: a huge one stays bounded.
#[test]
fn large_damping_is_stable_at_default_courant() {
    let s = run(preset("circle", &[("agents", "60"), ("duration_secs", "5"), ("post_arrival.damping", "100")]));
    assert!(s.error.later_window_max.is_some_and(|e| e < 0.1), "{:?}", s.error);
    let s = run(preset(
        "circle",
        &[
            ("agents", "60"),
            ("duration_secs", "5"),
            ("post_arrival.damping", "100"),
            ("post_arrival.damping_substeps", "1"),
        ],
    ));
    assert!(s.error.later_window_max.is_some_and(|e| e < 0.1), "{:?}", s.error);
}

// Above Courant 1/sqrt(2) the split update has a stability limit: settings past it are
// refused, naming the key and the largest stable beta; just past it the chain diverges.
#[test]
fn unstable_damping_is_refused() {
    let e = scenario(Some("circle"), None, &[("courant", "0.9"), ("post_arrival.damping", "0.02")]).unwrap_err();
    assert!(e.contains("post_arrival.damping") && e.contains("largest stable damping"), "{e}");
    let s = preset("circle", &[("agents", "60"), ("courant", "0.9")]);
    let max = wavechain_config::max_stable_damping(s.h(), s.dt_secs(), 0.9).unwrap();
    let ok = preset(
        "circle",
        &[
            ("agents", "60"),
            ("courant", "0.9"),
            ("duration_secs", "8"),
            ("post_arrival.damping", &format!("{}", 0.99 * max)),
        ],
    );
    let good = run(ok.clone());
    assert!(good.error.later_window_max.is_some_and(|e| e < 0.1), "{:?}", good.error);
    let mut bad = ok;
    bad.post_arrival.damping = 1.5 * max;
    let bad = run(bad);
    let late = bad.error.later_window_max.unwrap_or(f64::INFINITY);
    assert!(late.is_nan() || late > 1.0, "beta past the limit stayed bounded: {:?}", bad.error);
}
