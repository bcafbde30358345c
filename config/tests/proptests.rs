//! Property tests: no input panics; whatever is accepted satisfies the invariants.

use proptest::prelude::*;
use proptest::strategy::ValueTree;
use wavechain_config::{from_toml_str, load, InitialSpec, Scenario, Source, TargetSpec};

const KEYS: &[&str] = &[
    "agents",
    "dims",
    "wave_speed",
    "t_arrive_secs",
    "method",
    "smooth_step",
    "gevrey_sigma",
    "courant",
    "dt_secs",
    "duration_secs",
    "integrator",
    "record_stride",
    "seed",
    "closed_curve",
    "refine",
    "kind",
    "from",
    "to",
    "center",
    "radius",
    "plane",
    "start_angle_rad",
    "frequencies",
    "phases",
    "amplitude",
    "coefficients",
    "file",
    "closed",
    "at",
    "curve",
    "step_deadline_secs",
    "startup_deadline_secs",
    "real_time_factor",
    "shutdown_grace_secs",
    "agnets",
    "target",
    "initial",
    "runtime",
    "target.kind",
    "target.radius",
    "initial.curve.kind",
];

const VALUES: &[&str] = &[
    "0",
    "1",
    "3",
    "-1",
    "100",
    "1e9",
    "0.5",
    "1.0",
    "1.01",
    "2",
    "-0.0",
    "inf",
    "-inf",
    "nan",
    "\"line\"",
    "\"circle\"",
    "\"knot\"",
    "\"sine-series\"",
    "\"points\"",
    "\"curve\"",
    "\"point\"",
    "\"origin\"",
    "\"two-sided\"",
    "\"one-sided\"",
    "\"gevrey\"",
    "\"rk4\"",
    "\"xz\"",
    "\"spaced\"",
    "\"\"",
    "true",
    "[]",
    "[1]",
    "[1, 2, 3]",
    "[1, 2, 3, 4]",
    "[[1, 2], [3]]",
    "[[], [], [], []]",
    "[\"a\"]",
    "{}",
    "{ kind = \"line\" }",
    "{ kind = \"knot\", phases = [nan] }",
    "9223372036854775807",
    "1979-05-27",
    "\"/nonexistent.csv\"",
];

const HEADERS: &[&str] =
    &["[target]", "[initial]", "[initial.curve]", "[runtime]", "[target.x]", "[[target]]", "[agents]", "[[x]]"];

fn fragment() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (prop::sample::select(KEYS), prop::sample::select(VALUES))
            .prop_map(|(k, v)| format!("{k} = {v}")),
        1 => prop::sample::select(HEADERS).prop_map(str::to_string),
        1 => "[ -~]{0,12}",
    ]
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn curve_finite(t: &TargetSpec) -> bool {
    match t {
        TargetSpec::Line { from, to } => finite3(from) && finite3(to),
        TargetSpec::Circle { center, radius, start_angle_rad, .. } => {
            finite3(center) && radius.is_finite() && *radius > 0.0 && start_angle_rad.is_finite()
        }
        TargetSpec::Knot { frequencies, phases, amplitude, center } => {
            finite3(frequencies) && finite3(phases) && finite3(amplitude) && finite3(center)
        }
        TargetSpec::SineSeries { coefficients, from, to } => {
            (1..=3).contains(&coefficients.len())
                && coefficients.iter().flatten().all(|c| c.is_finite())
                && finite3(from)
                && finite3(to)
        }
        TargetSpec::Points { points, .. } => points.len() >= 4 && points.iter().all(finite3),
    }
}

fn check_invariants(s: &Scenario) -> Result<(), TestCaseError> {
    prop_assert!((3..=100_000).contains(&s.agents));
    prop_assert!((1..=3).contains(&s.dims()));
    prop_assert!(s.wave_speed.is_finite() && s.wave_speed > 0.0);
    prop_assert!(s.courant() > 0.0 && s.courant() <= 1.0, "courant {}", s.courant());
    prop_assert!(s.dt_secs() * s.wave_speed / s.h() <= 1.0 + 1e-12);
    prop_assert!(s.dt_secs().is_finite() && s.dt_secs() > 0.0);
    prop_assert!(s.t_arrive_secs.is_finite() && s.t_arrive_secs > s.t_min_secs());
    prop_assert!(s.duration_secs().is_finite() && s.duration_secs() > 0.0);
    prop_assert!(s.steps() >= 1 && s.steps() <= 50_000_000);
    prop_assert!(s.agents as f64 * s.steps() as f64 <= 2e10);
    prop_assert!(s.record_stride() >= 1);
    prop_assert!(s.gevrey_sigma.is_finite() && s.gevrey_sigma > 1.0);
    prop_assert!(!(s.courant.is_some() && s.dt_secs.is_some()));
    prop_assert!(curve_finite(&s.target));
    match &s.initial {
        InitialSpec::Origin => {}
        InitialSpec::Point { at } => prop_assert!(finite3(at)),
        InitialSpec::Curve { curve } => prop_assert!(curve_finite(curve)),
        InitialSpec::State { state, .. } => {
            prop_assert!(state.positions.len() == s.agents);
            prop_assert!(state.positions.iter().chain(&state.velocities).all(finite3));
        }
    }
    let r = &s.runtime;
    prop_assert!(r.step_deadline_secs.is_finite() && r.step_deadline_secs > 0.0);
    prop_assert!(r.startup_deadline_secs.is_finite() && r.startup_deadline_secs > 0.0);
    prop_assert!(r.real_time_factor.is_finite() && r.real_time_factor >= 0.0);
    prop_assert!(r.shutdown_grace_secs.is_finite() && r.shutdown_grace_secs >= 0.0);
    prop_assert!(s.validate().is_empty());
    Ok(())
}

/// A float written as TOML, including some invalid ones.
fn float_text() -> impl Strategy<Value = String> {
    prop_oneof![
        16 => (0.01f64..20.0).prop_map(|v| format!("{v}")),
        1 => (-5.0f64..0.0).prop_map(|v| format!("{v}")),
        1 => prop::sample::select(&["0.0", "1.0", "inf", "-inf", "nan", "1e300", "1e-300"][..])
            .prop_map(str::to_string),
    ]
}

fn optional<S: Strategy<Value = String>>(s: S) -> impl Strategy<Value = Option<String>> {
    prop::option::weighted(0.4, s)
}

fn target_text() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(String::new()),
        (float_text(), float_text())
            .prop_map(|(a, b)| format!("[target]\nkind = \"line\"\nfrom = [{a}, 0]\nto = [1, {b}, 0]\n")),
        (float_text(), prop::sample::select(&["xy", "xz", "yz"][..]))
            .prop_map(|(r, p)| format!("[target]\nkind = \"circle\"\nradius = {r}\nplane = \"{p}\"\n")),
        float_text().prop_map(|f| format!("[target]\nkind = \"knot\"\nfrequencies = [3, 2, {f}]\n")),
        (prop::collection::vec(prop::collection::vec(-2.0f64..2.0, 0..5), 0..5))
            .prop_map(|rows| format!("[target]\nkind = \"sine-series\"\ncoefficients = {rows:?}\n")),
    ]
}

fn scenario_text() -> impl Strategy<Value = String> {
    (
        prop_oneof![3 => 0usize..2_000, 1 => 0usize..200_000],
        optional((0u8..6).prop_map(|d| d.to_string())),
        (float_text(), float_text()),
        prop::sample::select(&["one-sided", "two-sided"][..]),
        (optional(float_text()), optional((0.0f64..0.02).prop_map(|v| format!("{v}")))),
        (optional(float_text()), optional((0u64..2_000).prop_map(|v| v.to_string()))),
        float_text(),
        target_text(),
        (float_text(), float_text()),
    )
        .prop_map(
            |(agents, dims, (c, t), method, (courant, dt), (dur, stride), sigma, target, (sd, rtf))| {
                let mut s = format!(
                    "agents = {agents}\nwave_speed = {c}\nt_arrive_secs = {t}\nmethod = \"{method}\"\ngevrey_sigma = {sigma}\n"
                );
                for (k, v) in [
                    ("dims", dims),
                    ("courant", courant),
                    ("dt_secs", dt),
                    ("duration_secs", dur),
                    ("record_stride", stride),
                ] {
                    if let Some(v) = v {
                        s.push_str(&format!("{k} = {v}\n"));
                    }
                }
                s.push_str(&target);
                s.push_str(&format!(
                    "[runtime]\nstep_deadline_secs = {sd}\nreal_time_factor = {rtf}\n"
                ));
                s
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_text_never_panics(text in ".{0,200}") {
        let _ = from_toml_str(&text, "fuzz.toml");
    }

    #[test]
    fn plausible_toml_never_panics(frags in prop::collection::vec(fragment(), 0..12)) {
        let text = frags.join("\n");
        match from_toml_str(&text, "fuzz.toml") {
            Ok(s) => check_invariants(&s)?,
            Err(e) => {
                prop_assert!(!e.problems.is_empty());
                prop_assert_eq!(e.to_string().lines().count() >= e.problems.len(), true);
            }
        }
    }

    #[test]
    fn overrides_never_panic(
        pairs in prop::collection::vec(
            (prop_oneof![prop::sample::select(KEYS).prop_map(str::to_string), "[a-z.\\-]{0,10}"],
             prop_oneof![prop::sample::select(VALUES).prop_map(str::to_string), ".{0,10}"]),
            0..6),
        preset in prop::option::of(prop::sample::select(&["line", "circle", "knot", "sine", "nope"][..])),
    ) {
        let source = Source {
            preset: preset.map(str::to_string),
            file: None,
            overrides: pairs,
        };
        match load(&source) {
            Ok(s) => check_invariants(&s)?,
            Err(e) => {
                prop_assert!(!e.problems.is_empty());
                let keys: Vec<String> = source
                    .overrides
                    .iter()
                    .map(|(k, _)| k.trim().trim_start_matches('-').replace('-', "_"))
                    .collect();
                for p in &e.problems {
                    // A problem at a key the command line set last points at the command line.
                    if keys.contains(&p.key) {
                        prop_assert!(p.origin.starts_with("command line"), "{}", p);
                    }
                }
            }
        }
    }

    #[test]
    fn generated_scenarios_are_rejected_or_sound(text in scenario_text()) {
        if let Ok(s) = from_toml_str(&text, "gen.toml") {
            check_invariants(&s)?;
        }
    }

    #[test]
    fn validate_agrees_with_invariants(
        agents in 0usize..120_000,
        c in -1.0f64..10.0,
        t in -1.0f64..5.0,
        courant in prop::option::of(-0.5f64..1.5),
        dt in prop::option::of(0.0f64..0.01),
        dims in prop::option::of(0u8..5),
    ) {
        let s = Scenario {
            agents,
            wave_speed: c,
            t_arrive_secs: t,
            courant,
            dt_secs: dt,
            dims,
            ..Scenario::default()
        };
        // Never panics, whatever the values.
        let _ = (s.h(), s.steps(), s.record_stride(), s.dims(), s.courant(), s.dt_secs());
        if s.validate().is_empty() {
            check_invariants(&s)?;
        }
    }
}

#[test]
fn generated_scenarios_are_not_all_rejected() {
    // The generator must exercise the accepting path too, or the invariant test is vacuous.
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let mut accepted = 0;
    for _ in 0..256 {
        let text = scenario_text().new_tree(&mut runner).unwrap().current();
        if from_toml_str(&text, "gen.toml").is_ok() {
            accepted += 1;
        }
    }
    assert!(accepted >= 25, "only {accepted} of 256 generated scenarios accepted");
    println!("accepted {accepted} of 256");
}
