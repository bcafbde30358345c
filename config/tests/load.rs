//! Loading, layering and error reporting.

use std::path::{Path, PathBuf};

use wavechain_config::{
    from_toml_str, load, preset_names, preset_toml, ConfigError, InitialSpec, Method, Plane, Problem, Scenario, Source,
    TargetSpec,
};

fn err(text: &str) -> ConfigError {
    match from_toml_str(text, "scenario.toml") {
        Ok(s) => panic!("expected an error for {text:?}, got {s:?}"),
        Err(e) => e,
    }
}

fn find<'a>(e: &'a ConfigError, key: &str) -> &'a Problem {
    e.problems.iter().find(|p| p.key == key).unwrap_or_else(|| panic!("no problem with key {key}: {e}"))
}

/// A fresh temporary directory for one test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wavechain-config-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn empty_file_is_the_default() {
    let s = from_toml_str("", "empty.toml").unwrap();
    assert_eq!(s, Scenario::default());
    assert_eq!(s.agents, 100);
    assert_eq!(s.wave_speed, 2.0);
    assert_eq!(s.t_arrive_secs, 2.0);
    assert_eq!(s.method, Method::OneSided);
    assert_eq!(s.dims(), 2);
    assert_eq!(s.courant(), 0.5);
    assert!((s.h() - 1.0 / 99.0).abs() < 1e-15);
    assert!((s.dt_secs() - 0.5 / 99.0 / 2.0).abs() < 1e-15);
    assert_eq!(s.duration_secs(), 3.0);
    assert_eq!(s.t_min_secs(), 1.0);
    assert_eq!(s.steps(), 1188);
    assert_eq!(s.record_stride(), 2);
    assert!(s.validate().is_empty());
    match s.target {
        TargetSpec::Circle { center, radius, plane, start_angle_rad } => {
            assert_eq!(center, [0.0; 3]);
            assert_eq!(radius, 1.0);
            assert_eq!(plane, Plane::Xy);
            assert_eq!(start_angle_rad, 0.0);
        }
        other => panic!("default target is {other:?}"),
    }
    assert_eq!(s.initial, InitialSpec::Origin);
}

#[test]
fn presets_load_with_the_paper_values() {
    assert_eq!(preset_names()[..3], ["line", "circle", "knot"]);
    for name in preset_names() {
        let text = preset_toml(name).unwrap();
        assert!(text.trim_start().starts_with('#'), "preset {name} has no comment");
        let s = load(&Source { preset: Some(name.to_string()), ..Source::default() })
            .unwrap_or_else(|e| panic!("preset {name}: {e}"));
        assert_eq!(s.agents, 100, "{name}");
        assert_eq!(s.t_arrive_secs, 2.0, "{name}");
        assert_eq!(s.wave_speed, 2.0, "{name}");
        assert_eq!(s.method, Method::OneSided, "{name}");
        assert_eq!(s.initial, InitialSpec::Origin, "{name}");
    }
    let line = load(&Source { preset: Some("line".into()), ..Source::default() }).unwrap();
    assert_eq!(line.target, TargetSpec::Line { from: [0.0; 3], to: [1.0, 1.0, 0.0] });
    assert_eq!(line.dims(), 2);
    let circle = load(&Source { preset: Some("circle".into()), ..Source::default() }).unwrap();
    assert_eq!(circle.target, TargetSpec::default());
    assert!(circle.target.is_closed());
    let knot = load(&Source { preset: Some("knot".into()), ..Source::default() }).unwrap();
    assert_eq!(
        knot.target,
        TargetSpec::Knot {
            frequencies: [3.0, 2.0, 7.0],
            phases: [0.7, 0.2, 0.0],
            amplitude: [1.0; 3],
            center: [0.0; 3]
        }
    );
    assert_eq!(knot.dims(), 3);
    assert!(knot.target.is_closed());
    // The knot preset equals the knot defaults.
    assert_eq!(from_toml_str("[target]\nkind = \"knot\"", "x").unwrap().target, knot.target);
    let sine = load(&Source { preset: Some("sine".into()), ..Source::default() }).unwrap();
    assert_eq!(sine.dims(), 1);
}

#[test]
fn unknown_preset_lists_the_names() {
    let e = load(&Source { preset: Some("helix".into()), ..Source::default() }).unwrap_err();
    let p = find(&e, "preset");
    assert!(p.message.contains("helix"), "{p}");
    for name in ["line", "circle", "knot"] {
        assert!(p.message.contains(name), "{p}");
    }
}

#[test]
fn example_full_toml_loads_and_is_the_default() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/full.toml");
    let s = load(&Source { file: Some(path), ..Source::default() }).unwrap();
    assert_eq!(s, Scenario::default());
}

#[test]
fn typo_names_key_file_and_line() {
    let e = err("agnets = 100\n");
    assert_eq!(e.problems.len(), 1, "{e}");
    let p = &e.problems[0];
    assert_eq!(p.key, "agnets");
    assert_eq!(p.origin, "scenario.toml");
    assert_eq!(p.line, Some(1));
    assert_eq!(p.column, Some(1));
    let shown = e.to_string();
    assert!(shown.starts_with("scenario.toml:1:1: key `agnets`"), "{shown}");

    let e = err("seed = 3\n\n[target]\nkind = \"circle\"\nradiuss = 2\n");
    let p = find(&e, "target.radiuss");
    assert_eq!(p.line, Some(5));
    assert!(p.message.contains("radiuss"), "{p}");

    let e = err("[runtime]\nstep_deadline = 1\n");
    assert_eq!(find(&e, "runtime.step_deadline").line, Some(2));
}

#[test]
fn wrong_type_names_key_and_line() {
    let e = err("seed = 1\nagents = \"many\"\n");
    let p = find(&e, "agents");
    assert_eq!(p.line, Some(2));
    assert_eq!(p.origin, "scenario.toml");

    let e = err("[target]\nkind = \"line\"\nfrom = [0, \"a\", 0]\n");
    assert_eq!(find(&e, "target.from").line, Some(3));

    let e = err("[target]\nkind = \"spiral\"\n");
    let p = find(&e, "target.kind");
    assert_eq!(p.line, Some(2));
    assert!(p.message.contains("spiral") && p.message.contains("knot"), "{p}");

    let e = err("method = \"three-sided\"\n");
    assert_eq!(find(&e, "method").line, Some(1));
}

#[test]
fn syntax_error_has_a_line() {
    let e = err("agents = 100\nwave_speed = = 2\n");
    assert_eq!(e.problems.len(), 1);
    assert_eq!(e.problems[0].line, Some(2));
    assert_eq!(e.problems[0].origin, "scenario.toml");
}

#[test]
fn arrival_time_below_minimum_names_t_min() {
    let e = err("wave_speed = 2\n\n\nt_arrive_secs = 0.8\n");
    let p = find(&e, "t_arrive_secs");
    assert_eq!(p.line, Some(4));
    assert_eq!(
        p.to_string(),
        "scenario.toml:4:1: key `t_arrive_secs`: 0.8 s is at or below the minimum arrival time \
         T_min = 1 s of method one-sided (2/c with c = 2)"
    );
    // Exactly T_min is refused too; two-sided has T_min = 1/c.
    assert!(from_toml_str("t_arrive_secs = 1.0", "x").is_err());
    assert!(from_toml_str("t_arrive_secs = 0.6\nmethod = \"two-sided\"", "x").is_ok());
    let e = err("t_arrive_secs = 0.5\nmethod = \"two-sided\"");
    assert!(find(&e, "t_arrive_secs").message.contains("T_min = 0.5"));
}

#[test]
fn courant_above_one_is_refused() {
    let e = err("courant = 1.01\n");
    let p = find(&e, "courant");
    assert!(p.message.contains("(0, 1]"), "{p}");
    assert!(p.message.contains("unstable"), "{p}");
    assert!(from_toml_str("courant = 1.0", "x").is_ok());
    assert!(from_toml_str("courant = 0.0", "x").is_err());
}

#[test]
fn courant_and_dt_together_are_refused() {
    let e = err("courant = 0.5\ndt_secs = 0.001\n");
    let p = find(&e, "dt_secs");
    assert_eq!(p.line, Some(2));
    assert!(p.message.contains("courant"), "{p}");
}

#[test]
fn dt_too_large_names_the_largest_dt() {
    // N = 100, c = 2: h/c = 1/198.
    let e = err("dt_secs = 0.01\n");
    let p = find(&e, "dt_secs");
    assert!(p.message.contains("largest allowed"), "{p}");
    let ok = from_toml_str("dt_secs = 0.005", "x").unwrap();
    assert!((ok.courant() - 0.005 * 2.0 * 99.0).abs() < 1e-12);
    // The printed largest dt is itself accepted.
    let dt_max: String = p.message.split("h/c = ").nth(1).unwrap().split(' ').next().unwrap().to_string();
    let s = from_toml_str(&format!("dt_secs = {dt_max}"), "x").unwrap();
    assert!(s.courant() <= 1.0);
}

#[test]
fn many_problems_are_reported_together() {
    let text = "agents = 2\nwave_speed = -1\ncourant = 1.5\ngevrey_sigma = 1.0\n\
                record_stride = 0\n[target]\nradius = -3\n[runtime]\nstep_deadline_secs = 0\n\
                real_time_factor = -1\n";
    let e = err(text);
    for (key, line) in [
        ("agents", 1),
        ("wave_speed", 2),
        ("courant", 3),
        ("gevrey_sigma", 4),
        ("record_stride", 5),
        ("target.radius", 7),
        ("runtime.step_deadline_secs", 9),
        ("runtime.real_time_factor", 10),
    ] {
        assert_eq!(find(&e, key).line, Some(line), "{key}: {e}");
    }
    assert_eq!(e.to_string().lines().count(), e.problems.len());
}

#[test]
fn type_errors_and_semantic_problems_together() {
    let e = err("agnets = 5\nagents = 2\nseed = \"x\"\n");
    find(&e, "agnets");
    find(&e, "seed");
    assert_eq!(find(&e, "agents").line, Some(2));
}

#[test]
fn non_finite_numbers_are_refused() {
    let e = err("wave_speed = inf\n[target]\nkind = \"knot\"\nphases = [0, nan, 0]\n");
    find(&e, "wave_speed");
    let p = find(&e, "target.phases[1]");
    assert_eq!(p.line, Some(4));
    let e = err("[target]\nkind = \"sine-series\"\ncoefficients = [[1, 2], [3, -inf]]\n");
    find(&e, "target.coefficients[1][1]");
    let e = err("[initial]\nkind = \"point\"\nat = [1, inf]\n");
    find(&e, "initial.at[1]");
}

#[test]
fn work_is_bounded() {
    let e = err("agents = 100000\nduration_secs = 1000\n");
    assert!(!e.problems.is_empty());
    assert!(e.to_string().contains("limit"), "{e}");
    // Defaults: steps = 4 (N-1) * 3 s; N = 50000 needs 6e5 steps, 3e10 agent-steps.
    assert!(from_toml_str("agents = 20000\n", "x").is_ok());
    let e = err("agents = 50000\n");
    let p = find(&e, "agents");
    assert!(p.message.contains("agent-steps"), "{p}");
    let e = err("agents = 100001\n");
    find(&e, "agents");
}

#[test]
fn defaulted_key_has_no_line() {
    // T = 2 is the default; c = 4 is written, so T_min = 0.5 fine; with c = 0.5 T_min = 4.
    let e = err("wave_speed = 0.5\n");
    let p = find(&e, "t_arrive_secs");
    assert_eq!(p.line, None);
    assert_eq!(p.origin, "scenario.toml");
}

#[test]
fn target_kinds_and_dims() {
    let s = from_toml_str("[target]\nkind = \"line\"\nto = [1, 1, 1]", "x").unwrap();
    assert_eq!(s.dims(), 3);
    let s = from_toml_str("dims = 1\n[target]\nkind = \"knot\"", "x").unwrap();
    assert_eq!(s.dims(), 1);
    let s = from_toml_str("[target]\nplane = \"xz\"", "x").unwrap();
    assert_eq!(s.dims(), 3);
    let s = from_toml_str("[target]\nkind = \"sine-series\"\ncoefficients = [[1], [0, 1]]", "x").unwrap();
    assert_eq!(s.dims(), 2);
    assert!(!s.target.is_closed());
    let s = from_toml_str("[target]\nkind = \"knot\"\nfrequencies = [1.5, 2, 3]", "x").unwrap();
    assert!(!s.target.is_closed());
    let e = err("dims = 4\n");
    find(&e, "dims");
    let e = err("[target]\nkind = \"sine-series\"\ncoefficients = [[], [], [], []]\n");
    find(&e, "target.coefficients");
    let s = from_toml_str("[initial]\nkind = \"curve\"\n[initial.curve]\nkind = \"knot\"\n", "x").unwrap();
    assert!(matches!(s.initial, InitialSpec::Curve { curve: TargetSpec::Knot { .. } }));
    let e = err("[initial]\nkind = \"curve\"\n[initial.curve]\nkind = \"line\"\nradius = 1\n");
    assert_eq!(find(&e, "initial.curve.radius").line, Some(5));
}

#[test]
fn serialized_default_round_trips() {
    let s = Scenario {
        dims: Some(3),
        courant: Some(0.9),
        record_stride: Some(7),
        initial: InitialSpec::Point { at: [1.0, 2.0, 3.0] },
        ..Scenario::default()
    };
    let text = toml::to_string(&s).unwrap();
    assert_eq!(from_toml_str(&text, "x").unwrap(), s);
}

#[test]
fn points_file_missing_names_file_and_key() {
    let dir = temp_dir("missing");
    let scenario = write(&dir, "s.toml", "[target]\nkind = \"points\"\nfile = \"nope.csv\"\n");
    let e = load(&Source { file: Some(scenario), ..Source::default() }).unwrap_err();
    let p = find(&e, "target.file");
    // Named where the scenario names it: the scenario file, its line, and the path.
    assert!(p.origin.ends_with("s.toml"), "{p}");
    assert_eq!(p.line, Some(3), "{p}");
    assert!(p.message.contains("nope.csv"), "{p}");
    assert_eq!(e.problems.len(), 1, "{e}");
}

#[test]
fn points_file_malformed_names_its_line() {
    let dir = temp_dir("malformed");
    write(&dir, "c.csv", "x,y\n0,0\n1,abc\n2,0\n3,1\n");
    let scenario = write(&dir, "s.toml", "[target]\nkind = \"points\"\nfile = \"c.csv\"\n");
    let e = load(&Source { file: Some(scenario), ..Source::default() }).unwrap_err();
    let p = find(&e, "target.file");
    assert!(p.origin.ends_with("c.csv"), "{p}");
    assert_eq!(p.line, Some(3));
    assert!(p.message.contains("abc"), "{p}");

    for (text, line) in [
        ("0,0\n1,1\n2\n3,3\n", Some(3)),
        // Too few points: a problem of the file as a whole, at the scenario's `file =` line.
        ("0\n1\n2\n", Some(3)),
        ("0,0\n1,1\n2,inf\n3,3\n", Some(3)),
        ("0,0,0,0\n", Some(1)),
    ] {
        write(&dir, "c.csv", text);
        let e = load(&Source { file: Some(dir.join("s.toml")), ..Source::default() }).unwrap_err();
        assert_eq!(find(&e, "target.file").line, line, "{text:?}: {e}");
        assert_eq!(e.problems.len(), 1, "{e}");
    }
}

#[test]
fn good_points_file_loads() {
    let dir = temp_dir("good");
    write(&dir, "c.csv", "# a square\nx,y\n0,0\n1,0\n\n1,1  # corner\n0,1\n0,0\n");
    let scenario = write(&dir, "s.toml", "[target]\nkind = \"points\"\nfile = \"c.csv\"\nclosed = true\n");
    let s = load(&Source { file: Some(scenario), ..Source::default() }).unwrap();
    match &s.target {
        TargetSpec::Points { file, closed, points } => {
            assert!(*closed);
            assert_eq!(file, &dir.join("c.csv"));
            assert_eq!(points.len(), 5);
            assert_eq!(points[2], [1.0, 1.0, 0.0]);
        }
        other => panic!("{other:?}"),
    }
    assert!(s.target.is_closed());
    assert_eq!(s.dims(), 2);
}

#[test]
fn overrides_apply() {
    let s = load(&Source {
        preset: Some("circle".into()),
        file: None,
        overrides: vec![
            ("agents".into(), "1000".into()),
            ("method".into(), "two-sided".into()),
            ("target.radius".into(), "2".into()),
            ("t-arrive-secs".into(), "1.5".into()),
        ],
    })
    .unwrap();
    assert_eq!(s.agents, 1000);
    assert_eq!(s.method, Method::TwoSided);
    assert_eq!(s.t_arrive_secs, 1.5);
    match s.target {
        TargetSpec::Circle { radius, .. } => assert_eq!(radius, 2.0),
        other => panic!("{other:?}"),
    }
}

#[test]
fn overrides_win_over_file_over_preset() {
    let dir = temp_dir("layers");
    let scenario = write(&dir, "s.toml", "agents = 50\n[target]\nradius = 3\n");
    let s = load(&Source {
        preset: Some("circle".into()),
        file: Some(scenario.clone()),
        overrides: vec![("agents".into(), "60".into())],
    })
    .unwrap();
    assert_eq!(s.agents, 60);
    assert!(matches!(s.target, TargetSpec::Circle { radius, center, .. } if radius == 3.0 && center == [0.0; 3]));

    // Changing the kind replaces the preset's table instead of merging into it.
    let s = load(&Source {
        preset: Some("circle".into()),
        file: None,
        overrides: vec![("target.to".into(), "[2, 0]".into()), ("target.kind".into(), "line".into())],
    })
    .unwrap();
    assert_eq!(s.target, TargetSpec::Line { from: [0.0; 3], to: [2.0, 0.0, 0.0] });

    // Same when the file changes the preset's kind.
    let to_line = write(&dir, "line.toml", "[target]\nkind = \"line\"\n");
    let s = load(&Source { preset: Some("circle".into()), file: Some(to_line), overrides: vec![] }).unwrap();
    assert_eq!(s.target, TargetSpec::Line { from: [0.0; 3], to: [1.0, 1.0, 0.0] });

    // A semantic problem caused by the file points at the file.
    let bad = write(&dir, "bad.toml", "seed = 1\nagents = 2\n");
    let e = load(&Source { preset: Some("knot".into()), file: Some(bad.clone()), overrides: vec![] }).unwrap_err();
    let p = find(&e, "agents");
    assert_eq!(p.origin, bad.display().to_string());
    assert_eq!(p.line, Some(2));
}

#[test]
fn bad_override_names_command_line_and_key() {
    let e =
        load(&Source { preset: None, file: None, overrides: vec![("target.radius".into(), "-2".into())] }).unwrap_err();
    let p = find(&e, "target.radius");
    assert!(p.origin.starts_with("command line"), "{p}");
    assert!(p.to_string().contains("command line: --target.radius"), "{p}");

    let e =
        load(&Source { preset: Some("line".into()), file: None, overrides: vec![("agents".into(), "lots".into())] })
            .unwrap_err();
    let p = find(&e, "agents");
    assert!(p.origin.starts_with("command line"), "{p}");

    let e = load(&Source { overrides: vec![("agnets".into(), "5".into())], ..Source::default() }).unwrap_err();
    assert!(find(&e, "agnets").origin.starts_with("command line"));

    let e = load(&Source {
        overrides: vec![("seed".into(), "1".into()), ("seed.x".into(), "5".into())],
        ..Source::default()
    })
    .unwrap_err();
    find(&e, "seed.x");
}

#[test]
fn problem_from_preset_names_the_preset() {
    let e = load(&Source {
        preset: Some("circle".into()),
        overrides: vec![("wave_speed".into(), "0.5".into())],
        ..Source::default()
    })
    .unwrap_err();
    // T = 2 written by the preset, too small for c = 0.5.
    let p = find(&e, "t_arrive_secs");
    assert_eq!(p.origin, "preset circle");
    assert!(p.line.is_some());
}

#[test]
fn missing_scenario_file_is_a_problem() {
    let e =
        load(&Source { file: Some(PathBuf::from("/nonexistent/wavechain/s.toml")), ..Source::default() }).unwrap_err();
    assert_eq!(e.problems.len(), 1);
    assert!(e.problems[0].origin.contains("s.toml"));
}

#[test]
fn deep_nesting_does_not_overflow() {
    for depth in [100, 10_000, 200_000] {
        let text = format!("a = {}{}", "[".repeat(depth), "]".repeat(depth));
        assert!(from_toml_str(&text, "deep.toml").is_err());
        let text = format!("[target]\ncoefficients = {}{}", "[".repeat(depth), "]".repeat(depth));
        assert!(from_toml_str(&text, "deep.toml").is_err());
        let text = format!("x = {}1{}", "{a = ".repeat(depth), "}".repeat(depth));
        assert!(from_toml_str(&text, "deep.toml").is_err());
    }
}

#[test]
fn a_law_table_is_a_name_and_numbers() {
    let s = wavechain_config::from_toml_str("[law]\nkind = \"saturated\"\na_max = 20\n", "law")
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.law.kind, "saturated");
    assert_eq!(s.law.params.get("a_max"), Some(&20.0));
    assert_eq!(Scenario::default().law.kind, "paper");
    let e = err("[law]\nkind = \"bad name\"\n");
    assert!(e.problems.iter().any(|p| p.key == "law.kind"), "{e}");
    let e = err("[law]\nkind = \"saturated\"\na_max = \"big\"\n");
    assert!(e.problems.iter().any(|p| p.key.starts_with("law")), "{e}");
}
