//! The crate graph enforces the architecture's invariants: the planner (`wavechain-leader`)
//! and the scenario schema (`wavechain-config`) are pure, so nothing of the runtime
//! (iceoryx2, the robot crate, the orchestrator, async or network stacks) may be among
//! their dependencies, direct or transitive. Read from `Cargo.lock`, which lists every
//! package's dependencies (all kinds: this over-approximates the normal ones).

use std::collections::{BTreeMap, BTreeSet};

fn lock() -> BTreeMap<String, BTreeSet<String>> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.lock");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut deps: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for p in doc.get("package").and_then(|p| p.as_array()).into_iter().flatten() {
        let name = p.get("name").and_then(|n| n.as_str()).unwrap_or_default().to_string();
        let of = p.get("dependencies").and_then(|d| d.as_array()).into_iter().flatten();
        // "name", "name version" or "name version (source)".
        let names = of.filter_map(|d| d.as_str()).filter_map(|d| d.split_whitespace().next()).map(String::from);
        deps.entry(name).or_default().extend(names);
    }
    deps
}

fn closure(deps: &BTreeMap<String, BTreeSet<String>>, root: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![root.to_string()];
    while let Some(p) = todo.pop() {
        for d in deps.get(&p).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

#[test]
fn the_planner_and_the_schema_depend_on_nothing_of_the_runtime() {
    let deps = lock();
    for root in ["wavechain-leader", "wavechain-config"] {
        assert!(deps.contains_key(root), "{root} is not in Cargo.lock");
        let all = closure(&deps, root);
        let runtime: Vec<&String> = all
            .iter()
            .filter(|d| {
                d.starts_with("iceoryx2")
                    || d.starts_with("zenoh")
                    || ["wavechain-agent", "wavechain", "tokio"].contains(&d.as_str())
            })
            .collect();
        assert!(runtime.is_empty(), "{root} depends on {runtime:?}");
    }
    // The check can fail: the runtime crates do have these dependencies.
    assert!(closure(&deps, "wavechain-agent").iter().any(|d| d.starts_with("iceoryx2")));
}
