//! `[ros2]`: its defaults, and each bad value reported with its file, line and key.

use wavechain_config::{from_toml_str, load, ros2_namespace, ConfigError, Ros2Qos, Source};

fn err(text: &str) -> ConfigError {
    match from_toml_str(text, "s.toml") {
        Ok(s) => panic!("expected an error for {text:?}, got {:?}", s.ros2),
        Err(e) => e,
    }
}

#[test]
fn the_defaults_are_off_wavechain_reliable_and_the_live_views_rate() {
    let s = from_toml_str("", "empty").unwrap_or_else(|e| panic!("{e}"));
    assert!(!s.ros2.enabled);
    assert_eq!(s.ros2.namespace, "/wavechain");
    assert_eq!(s.ros2.qos, Ros2Qos::Reliable);
    assert_eq!(s.ros2.rate_hz, 30.0);
    let s =
        from_toml_str("[ros2]\nenabled = true\nnamespace = \"/a/b_2\"\nqos = \"best_effort\"\nrate_hz = 5.0\n", "t")
            .unwrap_or_else(|e| panic!("{e}"));
    assert!(s.ros2.enabled && s.ros2.qos == Ros2Qos::BestEffort && s.ros2.rate_hz == 5.0);
    assert_eq!(s.ros2.namespace, "/a/b_2");
}

#[test]
fn bad_values_are_reported_together_with_line_and_key() {
    let e = err("agents = 10\n[ros2]\nnamespace = \"wavechain\"\nrate_hz = 0.0\n");
    let at = |key: &str| e.problems.iter().find(|p| p.key == key).unwrap_or_else(|| panic!("no {key}: {e}"));
    assert_eq!((at("ros2.namespace").origin.as_str(), at("ros2.namespace").line), ("s.toml", Some(3)), "{e}");
    assert!(at("ros2.namespace").message.contains("start with `/`"), "{e}");
    assert_eq!(at("ros2.rate_hz").line, Some(4), "{e}");
    assert_eq!(e.problems.len(), 2, "{e}");
    let e = err("[ros2]\nqos = \"sometimes\"\n");
    assert_eq!(e.problems[0].key, "ros2.qos", "{e}");
    assert!(e.problems[0].message.contains("best_effort"), "{e}");
    let e = err("[ros2]\nrate_hz = 1e6\n");
    assert!(e.problems[0].message.contains("at most 1000"), "{e}");
    let e = err("[ros2]\nport = 3\n");
    assert!(e.to_string().contains("port"), "{e}");
}

#[test]
fn namespaces_follow_the_ros_2_name_rules() {
    for ok in ["/", "/wavechain", "/a/b", "/_x1/y_2"] {
        assert_eq!(ros2_namespace(ok), Ok(()), "{ok}");
    }
    for bad in ["", "wavechain", "/a/", "//a", "/a//b", "/1a", "/a-b", "/a__b", "/a b"] {
        assert!(ros2_namespace(bad).is_err(), "{bad:?} accepted");
    }
}

#[test]
fn the_flag_sets_enabled_and_a_dotted_flag_names_itself() {
    let src = |k: &str, v: &str| Source { overrides: vec![(k.into(), v.into())], ..Source::default() };
    let s = load(&src("ros2.enabled", "true")).unwrap_or_else(|e| panic!("{e}"));
    assert!(s.ros2.enabled);
    let e = load(&src("ros2.namespace", "no-slash")).expect_err("a bad namespace");
    assert_eq!(e.problems[0].key, "ros2.namespace", "{e}");
    assert!(e.problems[0].origin.contains("command line"), "{e}");
}
