//! The field table (`FIELDS`) that the command line's flags and `--help` are made of:
//! one entry per scalar field of the schema, its choices exactly the accepted ones, its
//! default read from the schema's defaults.

use std::collections::BTreeSet;

use wavechain_config::{load, Field, Scenario, Source, FIELDS};

/// Tables (and arrays of tables) of the schema: not scalar fields, no entry. (`[hosts]`
/// holds lists; `run`'s `--hosts`, `--slices`, `--slice-weights`, `--zenoh-config`
/// override its keys.)
const TABLES: &[&str] = &["target", "initial", "fault", "legs", "runtime", "post_arrival", "law", "hosts", "ros2"];
/// Nested tables whose scalar fields are entries (`runtime.step_deadline_secs`).
const NESTED: &[&str] = &["runtime", "post_arrival", "ros2"];

/// Every scalar key of the schema: the serialized default with every optional field set.
fn schema_keys() -> BTreeSet<String> {
    let mut s = Scenario {
        dims: Some(2),
        courant: Some(0.5),
        dt_secs: Some(0.01),
        duration_secs: Some(3.0),
        record_stride: Some(2),
        refine: Some(wavechain_config::Refine::None),
        ..Scenario::default()
    };
    s.post_arrival.damping_substeps = Some(1);
    let table: toml::Table = toml::from_str(&toml::to_string(&s).unwrap_or_default()).unwrap_or_default();
    let mut keys = BTreeSet::new();
    for (k, v) in &table {
        if NESTED.contains(&k.as_str()) {
            for sub in v.as_table().map(|t| t.keys().cloned().collect::<Vec<_>>()).unwrap_or_default() {
                keys.insert(format!("{k}.{sub}"));
            }
        } else if !TABLES.contains(&k.as_str()) {
            keys.insert(k.clone());
        }
    }
    keys
}

#[test]
fn every_scalar_field_has_exactly_one_entry() {
    let keys = schema_keys();
    assert!(keys.contains("agents") && keys.contains("runtime.step_deadline_secs"), "{keys:?}");
    let entries: Vec<&str> = FIELDS.iter().map(|f| f.key).collect();
    let unique: BTreeSet<String> = entries.iter().map(|k| k.to_string()).collect();
    assert_eq!(unique.len(), entries.len(), "a key listed twice: {entries:?}");
    assert_eq!(unique, keys, "the table and the schema differ");
    for f in FIELDS {
        assert!(!f.doc.is_empty() && !f.doc.contains('\n'), "{}: one line of description", f.key);
        assert!(!f.value.is_empty(), "{}", f.key);
    }
}

#[test]
fn a_default_is_a_value_or_says_what_unset_means() {
    let d = Scenario::default();
    assert_eq!(Field::get("agents").map(|f| f.default_text()), Some(d.agents.to_string()));
    assert_eq!(Field::get("on_neighbor_loss").map(|f| f.default_text()), Some("abort".to_string()));
    assert_eq!(Field::get("runtime.step_deadline_secs").map(|f| f.default_text()), Some("5.0".to_string()));
    assert!(Field::get("agents").map(|f| f.help()).unwrap_or_default().ends_with("[default: 100]"));
    // Optional fields (unset by default) explain the unset case; the others must not.
    let optional =
        ["dims", "courant", "dt_secs", "duration_secs", "record_stride", "refine", "post_arrival.damping_substeps"];
    for f in FIELDS {
        assert_eq!(f.unset.is_some(), optional.contains(&f.key), "{}", f.key);
        assert_ne!(f.default_text(), "unset", "{}", f.key);
    }
}

#[test]
fn listed_choices_are_exactly_the_accepted_ones() {
    let with = |key: &str, value: &str| {
        load(&Source { overrides: vec![(key.to_string(), value.to_string())], ..Source::default() })
    };
    let mut checked = 0;
    for f in FIELDS.iter().filter(|f| f.value.contains('|')) {
        let listed: BTreeSet<&str> = f.value.split('|').collect();
        for v in &listed {
            assert!(with(f.key, v).is_ok(), "{} = {v} is listed but refused", f.key);
        }
        if listed.iter().all(|v| v.parse::<f64>().is_ok()) {
            continue;
        }
        // The loader's "unknown variant" message names every accepted value.
        let e = with(f.key, "no-such-choice").expect_err(f.key).to_string();
        let after = e.split("no-such-choice`").nth(1).unwrap_or("");
        let accepted: BTreeSet<&str> = after.split('`').skip(1).step_by(2).collect();
        assert_eq!(accepted, listed, "{}: {e}", f.key);
        checked += 1;
    }
    assert!(checked >= 5, "only {checked} enum fields checked");
}

#[test]
fn the_example_file_lists_every_field() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/full.toml")).unwrap_or_default();
    for f in FIELDS {
        let name = f.key.rsplit('.').next().unwrap_or(f.key);
        let listed = text.lines().any(|l| l.trim_start_matches(['#', ' ']).starts_with(&format!("{name} =")));
        assert!(listed, "{} is not in config/examples/full.toml", f.key);
    }
}
