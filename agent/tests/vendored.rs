//! The vendored crates (`vendor/<crate>`, in place of the released ones through the
//! workspace's `[patch.crates-io]`) are exactly the released crates plus their patches
//! (`vendor/patches/<crate>.patch`), less the files their omit lists name
//! (`vendor/patches/<crate>.omit`): no other change can hide in them. The released crates
//! come from cargo's registry cache: `cargo metadata` on `vendor/released/Cargo.toml`
//! downloads them if they are not there yet, and says where they are.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// One file's part of a unified diff.
#[derive(Debug)]
struct FilePatch {
    /// The file, relative to the crate (`a/` and `b/` stripped).
    path: String,
    /// `--- /dev/null`: the patch creates the file.
    creates: bool,
    /// `+++ /dev/null`: the patch deletes the file.
    deletes: bool,
    hunks: Vec<Hunk>,
}

#[derive(Debug)]
struct Hunk {
    /// The first old line, 1-based (the line after which to insert if `old` is empty).
    old_start: usize,
    /// The old lines (context and removed), each with its line end.
    old: Vec<String>,
    /// The new lines (context and added), each with its line end.
    new: Vec<String>,
}

fn strip_label(label: &str, prefix: &str) -> Option<String> {
    // A timestamp (diff without --label) follows a tab.
    let label = label.split('\t').next().unwrap_or(label);
    if label == "/dev/null" {
        return None;
    }
    Some(label.strip_prefix(prefix).unwrap_or(label).to_string())
}

fn range(text: &str) -> Result<(usize, usize), String> {
    let (start, len) = text.split_once(',').unwrap_or((text, "1"));
    let start = start.parse().map_err(|_| format!("bad hunk range {text:?}"))?;
    let len = len.parse().map_err(|_| format!("bad hunk range {text:?}"))?;
    Ok((start, len))
}

/// Parses a unified diff (`diff -u`, `git diff`): text before the first `--- ` line and
/// between files (a description, `diff --git` and `index` lines) is skipped.
fn parse_patch(text: &str) -> Result<Vec<FilePatch>, String> {
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    let mut files = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let Some(old_label) = lines[i].strip_prefix("--- ") else {
            i += 1;
            continue;
        };
        let new_label = lines
            .get(i + 1)
            .and_then(|l| l.strip_prefix("+++ "))
            .ok_or_else(|| format!("line {}: `--- ` without `+++ `", i + 1))?;
        let old = strip_label(old_label.trim_end_matches('\n'), "a/");
        let new = strip_label(new_label.trim_end_matches('\n'), "b/");
        let path =
            new.clone().or_else(|| old.clone()).ok_or_else(|| format!("line {}: /dev/null to /dev/null", i + 1))?;
        if let (Some(o), Some(n)) = (&old, &new) {
            if o != n {
                return Err(format!("line {}: a rename ({o} to {n})", i + 1));
            }
        }
        let mut file = FilePatch { path, creates: old.is_none(), deletes: new.is_none(), hunks: Vec::new() };
        i += 2;
        while let Some(header) = lines.get(i).and_then(|l| l.strip_prefix("@@ -")) {
            let ranges = header.split(" @@").next().unwrap_or_default();
            let (old_range, new_range) =
                ranges.split_once(" +").ok_or_else(|| format!("line {}: bad hunk header", i + 1))?;
            let (old_start, old_len) = range(old_range)?;
            let (_, new_len) = range(new_range)?;
            let mut hunk = Hunk { old_start, old: Vec::new(), new: Vec::new() };
            i += 1;
            while hunk.old.len() < old_len || hunk.new.len() < new_len {
                let line = lines.get(i).ok_or_else(|| format!("{}: a hunk ends early", file.path))?;
                let (tag, body) = line.split_at(line.len().min(1));
                // "\ No newline at end of file": the line before has no line end.
                let no_newline = lines.get(i + 1).is_some_and(|l| l.starts_with('\\'));
                let mut body = body.to_string();
                if no_newline {
                    body = body.trim_end_matches('\n').to_string();
                }
                match tag {
                    " " => {
                        hunk.old.push(body.clone());
                        hunk.new.push(body);
                    }
                    "-" => hunk.old.push(body),
                    "+" => hunk.new.push(body),
                    // An empty context line, as some editors leave it.
                    "\n" => {
                        hunk.old.push("\n".into());
                        hunk.new.push("\n".into());
                    }
                    _ => return Err(format!("{}: line {} of a hunk: {line:?}", file.path, i + 1)),
                }
                i += if no_newline { 2 } else { 1 };
            }
            if hunk.old.len() != old_len || hunk.new.len() != new_len {
                return Err(format!("{}: a hunk is longer than its header says", file.path));
            }
            file.hunks.push(hunk);
        }
        files.push(file);
    }
    Ok(files)
}

/// Applies one file's hunks exactly: each hunk's old lines must be at the line its header
/// names (no offset, no fuzz).
fn apply(original: &str, patch: &FilePatch) -> Result<String, String> {
    let lines: Vec<&str> = original.split_inclusive('\n').collect();
    let mut out = String::with_capacity(original.len());
    let mut next = 0;
    for hunk in &patch.hunks {
        let at = if hunk.old.is_empty() { hunk.old_start } else { hunk.old_start.saturating_sub(1) };
        if at < next || at + hunk.old.len() > lines.len() {
            return Err(format!("{}: the hunk at line {} is out of place", patch.path, hunk.old_start));
        }
        out.extend(lines[next..at].iter().copied());
        if lines[at..at + hunk.old.len()].iter().zip(&hunk.old).any(|(a, b)| a != b) {
            return Err(format!(
                "{}: the hunk at line {} does not match the released file",
                patch.path, hunk.old_start
            ));
        }
        out.extend(hunk.new.iter().map(String::as_str));
        next = at + hunk.old.len();
    }
    out.extend(lines[next..].iter().copied());
    Ok(out)
}

/// Every file under `root`, relative, with `/` separators.
fn files(root: &Path) -> Result<BTreeSet<String>, String> {
    let mut found = BTreeSet::new();
    let mut dirs = vec![root.to_path_buf()];
    while let Some(dir) = dirs.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| format!("reading {}: {e}", dir.display()))?;
        for entry in entries {
            let path = entry.map_err(|e| format!("reading {}: {e}", dir.display()))?.path();
            if path.is_dir() {
                dirs.push(path);
            } else {
                let rel = path.strip_prefix(root).map_err(|e| e.to_string())?;
                found.insert(rel.to_string_lossy().replace('\\', "/"));
            }
        }
    }
    Ok(found)
}

/// An omit list: a path a line, a trailing `/` for a directory, `#` comments.
fn omit_list(text: &str) -> Vec<String> {
    text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).map(String::from).collect()
}

fn omitted(path: &str, omit: &[String]) -> bool {
    omit.iter().any(|o| if o.ends_with('/') { path.starts_with(o.as_str()) } else { path == o })
}

/// What differs between `vendored` and `released` plus `patch` less `omit` (empty if
/// nothing does). `.cargo-ok`, cargo's mark of a finished unpacking, is not part of a crate.
fn differences(released: &Path, vendored: &Path, patch: &str, omit: &str) -> Vec<String> {
    let mut problems = Vec::new();
    let patches = match parse_patch(patch) {
        Ok(p) => p,
        Err(e) => return vec![format!("the patch does not parse: {e}")],
    };
    let omit = omit_list(omit);
    let (released_files, vendored_files) = match (files(released), files(vendored)) {
        (Ok(r), Ok(v)) => (r, v),
        (Err(e), _) | (_, Err(e)) => return vec![e],
    };
    let released_files: BTreeSet<String> = released_files.into_iter().filter(|f| f != ".cargo-ok").collect();
    for o in &omit {
        if !released_files.iter().any(|f| omitted(f, std::slice::from_ref(o))) {
            problems.push(format!("the omit list names {o}, which the released crate does not have"));
        }
    }
    // What vendor/<crate> must hold: each kept released file, patched where its patch says.
    let mut expected: BTreeMap<String, Option<String>> = BTreeMap::new();
    for f in released_files.iter().filter(|f| !omitted(f, &omit)) {
        expected.insert(f.clone(), None);
    }
    let mut patched = BTreeSet::new();
    for p in &patches {
        if !patched.insert(p.path.clone()) {
            problems.push(format!("{}: patched twice", p.path));
            continue;
        }
        if omitted(&p.path, &omit) {
            problems.push(format!("{}: patched and omitted", p.path));
            continue;
        }
        let original = if p.creates {
            if released_files.contains(&p.path) {
                problems.push(format!("{}: created by the patch but released", p.path));
                continue;
            }
            String::new()
        } else {
            match std::fs::read_to_string(released.join(&p.path)) {
                Ok(t) => t,
                Err(e) => {
                    problems.push(format!("{}: patched, but the released file cannot be read: {e}", p.path));
                    continue;
                }
            }
        };
        match apply(&original, p) {
            Ok(_) if p.deletes => {
                expected.remove(&p.path);
            }
            Ok(text) => {
                expected.insert(p.path.clone(), Some(text));
            }
            Err(e) => problems.push(e),
        }
    }
    for (f, text) in &expected {
        if !vendored_files.contains(f) {
            problems.push(format!("{f}: missing from the vendored crate (and not in its omit list)"));
            continue;
        }
        let want = match text {
            Some(t) => Ok(t.clone().into_bytes()),
            None => std::fs::read(released.join(f)),
        };
        match (want, std::fs::read(vendored.join(f))) {
            (Ok(want), Ok(got)) if want == got => {}
            (Ok(_), Ok(_)) => problems.push(format!(
                "{f}: differs from the released file{}",
                if text.is_some() { " plus its patch" } else { " (and the patch does not touch it)" }
            )),
            (Err(e), _) | (_, Err(e)) => problems.push(format!("{f}: {e}")),
        }
    }
    for f in vendored_files.iter().filter(|f| !expected.contains_key(*f)) {
        let why = if omitted(f, &omit) { "in the omit list" } else { "neither released nor made by the patch" };
        problems.push(format!("{f}: in the vendored crate but {why}"));
    }
    problems
}

/// `name-version` of each released crate `vendor/released/Cargo.toml` depends on, and its
/// directory in cargo's registry cache (downloaded by `cargo metadata` if need be).
fn released_crates() -> BTreeMap<String, PathBuf> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| env!("CARGO").into());
    let manifest = workspace().join("vendor/released/Cargo.toml");
    let output = Command::new(cargo)
        .args(["metadata", "--locked", "--format-version", "1", "--filter-platform", "x86_64-unknown-linux-gnu"])
        .arg("--manifest-path")
        .arg(&manifest)
        .output()
        .expect("running cargo metadata");
    assert!(
        output.status.success(),
        "cargo metadata --manifest-path {} failed: {}",
        manifest.display(),
        String::from_utf8_lossy(&output.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&output.stdout).expect("cargo metadata's JSON");
    let mut crates = BTreeMap::new();
    for package in meta["packages"].as_array().expect("packages") {
        let source = package["source"].as_str().unwrap_or_default();
        if !source.starts_with("registry+") && !source.starts_with("sparse+") {
            continue;
        }
        let (Some(name), Some(version), Some(path)) =
            (package["name"].as_str(), package["version"].as_str(), package["manifest_path"].as_str())
        else {
            continue;
        };
        let dir = Path::new(path).parent().expect("a manifest's directory").to_path_buf();
        crates.insert(format!("{name}-{version}"), dir);
    }
    crates
}

/// The `version` of a crate's `Cargo.toml` (`[package]` comes first in a published one).
fn version_of(manifest: &Path) -> String {
    let text = std::fs::read_to_string(manifest).unwrap_or_else(|e| panic!("reading {}: {e}", manifest.display()));
    text.lines()
        .find_map(|l| l.strip_prefix("version = \"").and_then(|v| v.strip_suffix('"')))
        .unwrap_or_else(|| panic!("no version in {}", manifest.display()))
        .to_string()
}

#[test]
fn every_vendored_crate_is_the_released_one_plus_its_patch() {
    let vendor = workspace().join("vendor");
    let cargo_toml = std::fs::read_to_string(workspace().join("Cargo.toml")).expect("the workspace's Cargo.toml");
    let released_toml =
        std::fs::read_to_string(vendor.join("released/Cargo.toml")).expect("vendor/released/Cargo.toml");
    let released = released_crates();
    let mut vendored = Vec::new();
    for entry in std::fs::read_dir(&vendor).expect("vendor/") {
        let path = entry.expect("an entry of vendor/").path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        if path.join("Cargo.toml").is_file() && name != "released" {
            vendored.push(name);
        }
    }
    vendored.sort();
    assert!(!vendored.is_empty(), "no vendored crate found in {}", vendor.display());
    // Every [patch.crates-io] path entry is a vendored crate that this test checks.
    let patch_entries: Vec<&str> =
        cargo_toml.lines().filter_map(|l| l.split_once(" = { path = \"vendor/")).map(|(name, _)| name.trim()).collect();
    assert_eq!(patch_entries, vendored, "[patch.crates-io] entries against vendor/'s crates");

    let mut problems = Vec::new();
    for name in &vendored {
        let version = version_of(&vendor.join(name).join("Cargo.toml"));
        if !released_toml.contains(&format!("\n{name} = \"={version}\"")) {
            problems.push(format!("{name}: vendor/released/Cargo.toml does not name {name} ={version}"));
            continue;
        }
        let Some(released_dir) = released.get(&format!("{name}-{version}")) else {
            problems.push(format!("{name}: no released {name} {version} in cargo's registry cache"));
            continue;
        };
        let read = |what: &str| {
            let path = vendor.join("patches").join(format!("{name}.{what}"));
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
        };
        let patch = read("patch");
        assert!(
            patch.contains("\n@@ -"),
            "vendor/patches/{name}.patch changes nothing: then {name} need not be vendored"
        );
        for p in differences(released_dir, &vendor.join(name), &patch, &read("omit")) {
            problems.push(format!("vendor/{name}/{p}"));
        }
    }
    assert!(
        problems.is_empty(),
        "vendor/ is not the released crates plus vendor/patches/:\n  {}",
        problems.join("\n  ")
    );
}

/// The check above finds each kind of difference (a test of the test, on crates of its own).
#[test]
fn a_changed_missing_or_extra_file_or_a_stale_patch_is_found() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("vendored-{}", std::process::id()));
    let (released, vendored) = (root.join("released"), root.join("vendored"));
    let write = |dir: &Path, file: &str, text: &str| {
        let path = dir.join(file);
        std::fs::create_dir_all(path.parent().expect("a parent")).expect("a directory");
        std::fs::write(path, text).expect("writing");
    };
    let _ = std::fs::remove_dir_all(&root);
    write(&released, ".cargo-ok", "{\"v\":1}");
    write(&released, "src/lib.rs", "mod a;\nmod b;\n");
    write(&released, "src/a.rs", "fn a() {\n    slow();\n}\n");
    write(&released, "src/other/os.rs", "fn os() {}\n");
    write(&vendored, "src/lib.rs", "mod a;\nmod b;\n");
    write(&vendored, "src/a.rs", "fn a() {\n    fast();\n}\n");
    let patch = "A change.\n--- a/src/a.rs\n+++ b/src/a.rs\n@@ -1,3 +1,3 @@\n fn a() {\n-    slow();\n+    fast();\n }\n--- /dev/null\n+++ b/src/b.rs\n@@ -0,0 +1 @@\n+fn b() {}\n\\ No newline at end of file\n";
    write(&vendored, "src/b.rs", "fn b() {}");
    let omit = "# the other platform\nsrc/other/\n";
    assert_eq!(differences(&released, &vendored, patch, omit), Vec::<String>::new());

    // A vendored file changed beyond its patch, or one the patch does not touch.
    write(&vendored, "src/a.rs", "fn a() {\n    fast();\n}\n// more\n");
    write(&vendored, "src/lib.rs", "mod a;\nmod b;\nmod c;\n");
    let found = differences(&released, &vendored, patch, omit);
    assert!(found.iter().any(|p| p.starts_with("src/a.rs: differs")), "{found:?}");
    assert!(found.iter().any(|p| p.starts_with("src/lib.rs: differs")), "{found:?}");
    write(&vendored, "src/a.rs", "fn a() {\n    fast();\n}\n");
    write(&vendored, "src/lib.rs", "mod a;\nmod b;\n");

    // A file that the released crate lacks, an omitted one kept, a kept one missing.
    write(&vendored, "src/extra.rs", "");
    write(&vendored, "src/other/os.rs", "fn os() {}\n");
    std::fs::remove_file(vendored.join("src/b.rs")).expect("removing");
    let found = differences(&released, &vendored, patch, omit);
    assert!(found.iter().any(|p| p.starts_with("src/extra.rs: in the vendored crate but neither")), "{found:?}");
    assert!(found.iter().any(|p| p.starts_with("src/other/os.rs: in the vendored crate but in the omit")), "{found:?}");
    assert!(found.iter().any(|p| p.starts_with("src/b.rs: missing")), "{found:?}");
    std::fs::remove_file(vendored.join("src/extra.rs")).expect("removing");
    std::fs::remove_dir_all(vendored.join("src/other")).expect("removing");
    write(&vendored, "src/b.rs", "fn b() {}");

    // A patch whose context the released file no longer has, an omit line that matches
    // nothing, a patch that does not parse.
    let stale = patch.replace(" fn a() {", " fn a(x: u8) {");
    let found = differences(&released, &vendored, &stale, omit);
    assert!(found.iter().any(|p| p.contains("does not match the released file")), "{found:?}");
    let found = differences(&released, &vendored, patch, "src/other/\nsrc/gone.rs\n");
    assert!(found.iter().any(|p| p.contains("names src/gone.rs")), "{found:?}");
    let found = differences(&released, &vendored, "--- a/src/a.rs\n+++ b/src/a.rs\n@@ -1,3 +1,3 @@\n fn a() {\n", omit);
    assert!(found.iter().any(|p| p.contains("does not parse")), "{found:?}");
    std::fs::remove_dir_all(&root).expect("removing the test's files");
}
