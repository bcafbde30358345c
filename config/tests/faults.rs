//! `[[fault]]` tables and `--fault` flags: parsed into typed faults, every problem at
//! its own key and line, and reported together with the rest of the scenario's.

use wavechain_config::{
    fault_flag_to_toml, from_toml_str, load, AgentSel, At, ConfigError, CorruptValue, Fault, FaultKind, Noise, Problem,
    Scenario, Source, Window,
};

fn err(text: &str) -> ConfigError {
    match from_toml_str(text, "s.toml") {
        Ok(s) => panic!("expected an error for {text:?}, got {s:?}"),
        Err(e) => e,
    }
}

fn find<'a>(e: &'a ConfigError, key: &str) -> &'a Problem {
    e.problems.iter().find(|p| p.key == key).unwrap_or_else(|| panic!("no problem with key {key}: {e}"))
}

#[test]
fn three_unrelated_problems_are_reported_together_each_with_file_line_and_key() {
    // Bad N (a semantic problem), bad tolerance, and a bad fault: all three at once.
    let text = "agents = 2\nblast_tolerance = -1.0\n\n[[fault]]\nkind = \"drop\"\nagent = 1\np = 1.5\n";
    let e = err(text);
    for (key, line) in [("agents", 1), ("blast_tolerance", 2), ("fault[0].p", 7)] {
        let p = find(&e, key);
        assert_eq!((p.origin.as_str(), p.line), ("s.toml", Some(line)), "{p}");
    }
    assert_eq!(e.problems.len(), 3, "{e}");
    // The same with a value of the wrong type and an unknown fault kind.
    let text = "agents = \"two\"\nblast_tolerance = 0.0\n[[fault]]\nagent = 1\nkind = \"explode\"\n";
    let e = err(text);
    for (key, line) in [("agents", 1), ("blast_tolerance", 2), ("fault[0].kind", 5)] {
        assert_eq!(find(&e, key).line, Some(line), "{e}");
    }
    assert!(find(&e, "fault[0].kind").message.contains("explode"), "{e}");
    assert_eq!(e.problems.len(), 3, "{e}");
}

#[test]
fn every_kind_parses_into_its_variant() {
    let text = r#"
[[fault]]
kind = "crash"
agent = 3
at_step = 10
[[fault]]
kind = "kill"
agent = "right-leader"
at_secs = 0.5
[[fault]]
kind = "freeze"
agent = [2, 4]
at_secs = 0.1
duration_secs = 0.3
[[fault]]
kind = "drop"
agent = "leaders"
p = 0.25
until_secs = 1.0
[[fault]]
kind = "delay"
agent = 5
steps = 2
at_step = 50
until_step = 60
[[fault]]
kind = "sensor-noise"
agent = 6
sigma = 0.001
[[fault]]
kind = "actuator-noise"
agent = "left-leader"
bias = [0.01, 0, 0]
[[fault]]
kind = "corrupt"
agent = 7
at_secs = 1
value = "absurd"
"#;
    let s = from_toml_str(text, "s.toml").unwrap_or_else(|e| panic!("{e}"));
    let all = Window::default();
    let want = [
        Fault { agent: AgentSel::One(3), kind: FaultKind::Crash { at: At::Step(10) } },
        Fault { agent: AgentSel::RightLeader, kind: FaultKind::Kill { at_secs: 0.5 } },
        Fault {
            agent: AgentSel::Range { first: 2, last: 4 },
            kind: FaultKind::Freeze { at_secs: 0.1, duration_secs: 0.3 },
        },
        Fault {
            agent: AgentSel::Leaders,
            kind: FaultKind::Drop { p: 0.25, window: Window { from: None, until: Some(At::Secs(1.0)) } },
        },
        Fault {
            agent: AgentSel::One(5),
            kind: FaultKind::Delay { steps: 2, window: Window { from: Some(At::Step(50)), until: Some(At::Step(60)) } },
        },
        Fault {
            agent: AgentSel::One(6),
            kind: FaultKind::SensorNoise { noise: Noise { sigma: 0.001, bias: [0.0; 3] }, window: all },
        },
        Fault {
            agent: AgentSel::LeftLeader,
            kind: FaultKind::ActuatorNoise { noise: Noise { sigma: 0.0, bias: [0.01, 0.0, 0.0] }, window: all },
        },
        Fault { agent: AgentSel::One(7), kind: FaultKind::Corrupt { at: At::Secs(1.0), value: CorruptValue::Absurd } },
    ];
    assert_eq!(s.fault, want);
    assert_eq!(s.fault[0].agent.indices(s.agents), vec![3]);
    assert_eq!(s.fault[3].agent.indices(s.agents), vec![0, 99]);
    assert_eq!(s.fault[2].agent.indices(s.agents), vec![2, 3, 4]);
    let (dt, steps) = (s.dt_secs(), s.steps());
    assert_eq!((s.fault[4].start_step(dt), s.fault[4].end_step(dt, steps)), (50, 60));
    assert_eq!(s.fault[3].end_step(dt, steps), (1.0 / dt + 1e-9).floor() as u64);
    assert_eq!(s.fault[5].end_step(dt, steps), steps);

    // Serialized as written, it parses back to itself (scenario.json, faults.json).
    let again = from_toml_str(&toml::to_string(&s).unwrap_or_default(), "again").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(again.fault, s.fault);
    let json = serde_json::to_string(&s).unwrap_or_default();
    let back: Scenario = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"));
    assert_eq!(back.fault, s.fault);
}

#[test]
fn the_flag_syntax_gives_the_same_fault_as_the_table() {
    let flag = |spec: &str| {
        let table = fault_flag_to_toml(spec).unwrap_or_else(|e| panic!("{e}"));
        let source = Source { overrides: vec![("fault[]".into(), table)], ..Source::default() };
        load(&source).unwrap_or_else(|e| panic!("{spec}: {e}")).fault
    };
    let file = |text: &str| from_toml_str(text, "s.toml").unwrap_or_else(|e| panic!("{e}")).fault;
    assert_eq!(flag("crash:agent=37,at_secs=1"), file("[[fault]]\nkind = \"crash\"\nagent = 37\nat_secs = 1.0\n"));
    assert_eq!(
        flag("sensor-noise:agent=[20,22],sigma=0.001,bias=[0,0.1,0]"),
        file("[[fault]]\nkind = \"sensor-noise\"\nagent = [20, 22]\nsigma = 0.001\nbias = [0, 0.1, 0]\n")
    );
    assert_eq!(
        flag("corrupt:agent=left-leader,at_step=3,value=nan"),
        file("[[fault]]\nkind = \"corrupt\"\nagent = \"left-leader\"\nat_step = 3\nvalue = \"nan\"\n")
    );
    // A bad flag is named by its origin and key.
    let table = fault_flag_to_toml("drop:agent=3,p=-1").unwrap_or_default();
    let e = load(&Source { overrides: vec![("fault[]".into(), table)], ..Source::default() }).unwrap_err();
    let p = find(&e, "fault[0].p");
    assert_eq!(p.origin, "command line: --fault", "{p}");
}

#[test]
fn keys_of_another_kind_missing_keys_and_bad_values_are_each_named() {
    // A key of another kind, at its own line.
    let e = err("[[fault]]\nkind = \"crash\"\nagent = 3\nat_step = 5\np = 0.5\n");
    let p = find(&e, "fault[0].p");
    assert_eq!(p.line, Some(5), "{p}");
    assert!(p.message.contains("crash"), "{p}");
    // A missing key: at the table's header.
    let e = err("agents = 10\n[[fault]]\nkind = \"crash\"\nagent = 3\n");
    assert_eq!(find(&e, "fault[0].at_step").line, Some(2), "{e}");
    let e = err("[[fault]]\nkind = \"drop\"\n");
    find(&e, "fault[0].agent");
    find(&e, "fault[0].p");
    // Both forms of a time.
    find(&err("[[fault]]\nkind = \"crash\"\nagent = 3\nat_step = 5\nat_secs = 0.1\n"), "fault[0].at_step");
    // A wall-clock kind at a step.
    let e = err("[[fault]]\nkind = \"kill\"\nagent = 3\nat_step = 5\n");
    assert!(find(&e, "fault[0].at_step").message.contains("wall-clock"), "{e}");
    assert_eq!(e.problems.len(), 1, "{e}");
    // Bad values, each at its key.
    for (text, key) in [
        ("kind = \"freeze\"\nagent = 3\nat_secs = 1\nduration_secs = 0", "fault[0].duration_secs"),
        ("kind = \"delay\"\nagent = 3\nsteps = 0", "fault[0].steps"),
        ("kind = \"sensor-noise\"\nagent = 3\nsigma = -1", "fault[0].sigma"),
        ("kind = \"actuator-noise\"\nagent = 3", "fault[0].sigma"),
        ("kind = \"actuator-noise\"\nagent = 3\nbias = [1, 2, 3, 4]", "fault[0].bias"),
        ("kind = \"corrupt\"\nagent = 3\nat_step = 1\nvalue = \"zero\"", "fault[0].value"),
        ("kind = \"crash\"\nagent = [5, 2]\nat_step = 1", "fault[0].agent"),
        ("kind = \"crash\"\nagent = \"middle\"\nat_step = 1", "fault[0].agent"),
        ("kind = \"crash\"\nagent = 3\nat_secs = -1", "fault[0].at_secs"),
        ("kind = \"drop\"\nagent = 3\np = \"half\"", "fault[0].p"),
    ] {
        let e = err(&format!("[[fault]]\n{text}\n"));
        let p = find(&e, key);
        assert!(p.line.is_some(), "{text}: {p}");
    }
}

#[test]
fn faults_that_parse_are_checked_against_the_chain_when_others_do_not() {
    // fault[0] does not parse; fault[1] names a robot past N, fault[2] a step past the run.
    let text = "agents = 10\n[[fault]]\nkind = \"explode\"\nagent = 1\n[[fault]]\nkind = \"crash\"\nagent = 10\n\
                at_step = 5\n[[fault]]\nkind = \"crash\"\nagent = 1\nat_step = 999999\n";
    let e = err(text);
    assert_eq!(find(&e, "fault[0].kind").line, Some(3), "{e}");
    let p = find(&e, "fault[1].agent");
    assert_eq!(p.line, Some(7), "{p}");
    assert!(p.message.contains("out of range"), "{p}");
    let p = find(&e, "fault[2].at_step");
    assert_eq!(p.line, Some(12), "{p}");
    assert!(p.message.contains("past"), "{p}");
    assert_eq!(e.problems.len(), 3, "{e}");
    // A window that ends before it starts.
    let e = err("[[fault]]\nkind = \"drop\"\nagent = 1\np = 0.1\nat_step = 50\nuntil_step = 40\n");
    assert_eq!(find(&e, "fault[0].until_step").line, Some(6), "{e}");
    // With N itself bad, a robot index is not judged against it.
    let e = err("agents = 1\n[[fault]]\nkind = \"crash\"\nagent = 5\nat_step = 1\n");
    assert_eq!(e.problems.len(), 1, "{e}");
    find(&e, "agents");
}
