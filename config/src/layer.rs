//! Layering (preset, file, command line), provenance of every key, and locating
//! deserialization errors at the key (and line) that caused them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use toml::{Table, Value};

use crate::formation::{InitialSpec, TargetSpec};
use crate::types::Scenario;
use crate::{ConfigError, Problem, Source};

/// Where a key's value came from.
#[derive(Debug, Clone)]
struct Loc {
    origin: String,
    line: Option<usize>,
    column: Option<usize>,
}

/// One TOML text to layer, with its name.
struct Layer {
    text: String,
    origin: String,
}

/// The merged document and the provenance of every key in it.
#[derive(Default)]
struct Merged {
    table: Table,
    prov: BTreeMap<String, Loc>,
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Line and column (1-based, column in characters) of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut off = offset.min(text.len());
    while off > 0 && !text.is_char_boundary(off) {
        off -= 1;
    }
    let before = &text[..off];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

/// The kind a tagged table has when `kind` is not written.
fn default_kind(path: &str) -> Option<&'static str> {
    match path {
        "target" | "initial.curve" => Some("circle"),
        "initial" => Some("origin"),
        _ => None,
    }
}

fn effective_kind<'a>(table: &'a Table, path: &str) -> Option<&'a str> {
    match table.get("kind") {
        Some(Value::String(s)) => Some(s.as_str()),
        Some(_) => None,
        None => default_kind(path),
    }
}

/// Whether `top` changes the kind of the tagged table `base` (then `top` replaces it).
fn kind_changes(base: &Table, top: &Table, path: &str) -> bool {
    default_kind(path).is_some() && top.contains_key("kind") && effective_kind(base, path) != effective_kind(top, path)
}

fn remove_prov_under(prov: &mut BTreeMap<String, Loc>, path: &str) {
    let prefix = format!("{path}.");
    prov.retain(|k, _| k != path && !k.starts_with(&prefix));
}

fn parse_layer(layer: &Layer) -> Result<Merged, Vec<Problem>> {
    let table: Table = match toml::from_str(&layer.text) {
        Ok(t) => t,
        Err(e) => {
            let (line, column) = match e.span() {
                Some(span) => {
                    let (l, c) = line_col(&layer.text, span.start);
                    (Some(l), Some(c))
                }
                None => (None, None),
            };
            return Err(vec![Problem {
                origin: layer.origin.clone(),
                line,
                column,
                key: String::new(),
                message: format!("invalid TOML: {}", e.message().trim()),
            }]);
        }
    };
    let mut prov = BTreeMap::new();
    if let Ok(doc) = toml::de::DeTable::parse(&layer.text) {
        collect_spans(doc.get_ref(), "", &layer.text, &layer.origin, &mut prov);
    }
    Ok(Merged { table, prov })
}

fn collect_spans(
    table: &toml::de::DeTable<'_>,
    prefix: &str,
    text: &str,
    origin: &str,
    prov: &mut BTreeMap<String, Loc>,
) {
    for (k, v) in table.iter() {
        let path = join(prefix, k.get_ref());
        let (line, column) = line_col(text, k.span().start);
        prov.insert(path.clone(), Loc { origin: origin.to_string(), line: Some(line), column: Some(column) });
        match v.get_ref() {
            toml::de::DeValue::Table(t) => collect_spans(t, &path, text, origin, prov),
            // Arrays of tables ([[fault]]): element i is `path[i]`, its keys `path[i].key`.
            toml::de::DeValue::Array(items) => {
                for (i, item) in items.iter().enumerate() {
                    if let toml::de::DeValue::Table(t) = item.get_ref() {
                        let elem = format!("{path}[{i}]");
                        let (line, column) = line_col(text, item.span().start);
                        prov.insert(
                            elem.clone(),
                            Loc { origin: origin.to_string(), line: Some(line), column: Some(column) },
                        );
                        collect_spans(t, &elem, text, origin, prov);
                    }
                }
            }
            _ => {}
        }
    }
}

/// Merge `top` into `base`, key by key for nested tables; a tagged table whose
/// `kind` changes is replaced as a whole.
fn merge_into(base: &mut Table, top: Table, prefix: &str, prov: &mut BTreeMap<String, Loc>) {
    for (k, v) in top {
        let path = join(prefix, &k);
        match (base.get_mut(&k), v) {
            (Some(Value::Table(bt)), Value::Table(tt)) if !kind_changes(bt, &tt, &path) => {
                merge_into(bt, tt, &path, prov);
            }
            (_, v) => {
                remove_prov_under(prov, &path);
                base.insert(k, v);
            }
        }
    }
}

impl Merged {
    fn apply_layer(&mut self, layer: Merged) {
        merge_into(&mut self.table, layer.table, "", &mut self.prov);
        self.prov.extend(layer.prov);
    }

    /// Set a dotted key from the command line.
    fn apply_override(&mut self, typed: &str, text: &str) -> Result<(), Problem> {
        let bare = typed.trim().trim_start_matches('-');
        let key = bare.replace('-', "_");
        // `--fault` is appended as `fault[]`; the user typed `--fault`.
        let origin = format!("command line: --{}", bare.strip_suffix("[]").unwrap_or(bare));
        let fail =
            |message: String| Problem { origin: origin.clone(), line: None, column: None, key: key.clone(), message };
        // `name[]` appends a value to the array `name` (the CLI's repeatable --fault).
        if let Some(name) = key.strip_suffix("[]") {
            if name.is_empty() || name.contains('.') {
                return Err(fail("only top-level arrays can be appended to".to_string()));
            }
            let value = parse_value(text);
            let entry = self.table.entry(name.to_string()).or_insert_with(|| Value::Array(Vec::new()));
            let Value::Array(items) = entry else {
                return Err(fail(format!("cannot append: `{name}` is not an array")));
            };
            let index = items.len();
            items.push(value);
            self.prov.entry(name.to_string()).or_insert_with(|| Loc {
                origin: origin.clone(),
                line: None,
                column: None,
            });
            self.prov.insert(format!("{name}[{index}]"), Loc { origin, line: None, column: None });
            return Ok(());
        }
        let segments: Vec<&str> = key.split('.').collect();
        if segments.iter().any(|s| s.is_empty()) {
            return Err(fail("is not a valid dotted key".to_string()));
        }
        let value = parse_value(text);
        let Some((last, parents)) = segments.split_last() else {
            return Err(fail("is not a valid dotted key".to_string()));
        };
        let mut table = &mut self.table;
        let mut path = String::new();
        for seg in parents {
            path = join(&path, seg);
            let entry = table.entry(seg.to_string()).or_insert_with(|| Value::Table(Table::new()));
            match entry {
                Value::Table(t) => table = t,
                other => return Err(fail(format!("cannot set it: `{path}` is a {}, not a table", other.type_str()))),
            }
        }
        if *last == "kind" && default_kind(&path).is_some() {
            let mut probe = Table::new();
            probe.insert("kind".to_string(), value.clone());
            if kind_changes(table, &probe, &path) {
                table.clear();
                remove_prov_under(&mut self.prov, &path);
            }
        }
        table.insert(last.to_string(), value);
        remove_prov_under(&mut self.prov, &key);
        self.prov.insert(key.clone(), Loc { origin, line: None, column: None });
        Ok(())
    }

    /// Provenance of a key: its own location if it was written, else (no line) the
    /// origin of the nearest written ancestor, else `default`.
    fn locate(&self, key: &str, default: &str) -> Loc {
        // The key itself, then its array element (`fault[2]`), then without the index.
        if let Some(loc) = self.prov.get(key) {
            return loc.clone();
        }
        if let Some((elem, _)) = key.rsplit_once('.').filter(|(e, _)| e.ends_with(']')) {
            if let Some(loc) = self.prov.get(elem) {
                return loc.clone();
            }
        }
        let base = key.split('[').next().unwrap_or(key);
        if let Some(loc) = self.prov.get(base) {
            return loc.clone();
        }
        let mut path = base;
        while let Some(i) = path.rfind('.') {
            path = &path[..i];
            if let Some(loc) = self.prov.get(path) {
                return Loc { origin: loc.origin.clone(), line: None, column: None };
            }
        }
        Loc { origin: default.to_string(), line: None, column: None }
    }

    fn place(&self, mut p: Problem, default: &str) -> Problem {
        let loc = self.locate(&p.key, default);
        p.origin = loc.origin;
        p.line = loc.line;
        p.column = loc.column;
        p
    }
}

/// A command-line value: a TOML value if it parses as one, else a plain string.
fn parse_value(text: &str) -> Value {
    let doc = format!("v = {text}");
    if let Ok(mut t) = toml::from_str::<Table>(&doc) {
        if t.len() == 1 {
            if let Some(v) = t.remove("v") {
                return v;
            }
        }
    }
    Value::String(text.to_string())
}

fn deserialize(table: &Table) -> Result<Scenario, String> {
    Scenario::deserialize_table(table.clone())
}

impl Scenario {
    fn deserialize_table(table: Table) -> Result<Scenario, String> {
        use serde::Deserialize;
        Scenario::deserialize(Value::Table(table)).map_err(|e| e.message().trim().to_string())
    }
}

/// Wrap a table found at `path` (dotted) into a full document, keeping the `kind`
/// of every tagged ancestor so the table is read as the right variant.
fn wrap(root: &Table, path: &[&str], inner: Table) -> Table {
    let mut doc = inner;
    for depth in (0..path.len()).rev() {
        let mut outer = Table::new();
        if depth > 0 {
            if let Some(kind) = lookup_table(root, &path[..depth]).and_then(|t| t.get("kind")) {
                outer.insert("kind".to_string(), kind.clone());
            }
        }
        outer.insert(path[depth].to_string(), Value::Table(doc));
        doc = outer;
    }
    doc
}

fn lookup_table<'a>(root: &'a Table, path: &[&str]) -> Option<&'a Table> {
    let mut t = root;
    for seg in path {
        t = t.get(*seg)?.as_table()?;
    }
    Some(t)
}

/// Find the keys whose values make deserialization fail, by deserializing each key
/// on its own (everything else defaulted). Returns (dotted key, message) pairs.
fn locate_type_errors(root: &Table) -> Vec<(String, String)> {
    let mut found = Vec::new();
    locate_in(root, &[], &mut found);
    found
}

fn locate_in(root: &Table, path: &[&str], found: &mut Vec<(String, String)>) {
    let Some(table) = lookup_table(root, path) else {
        return;
    };
    let dotted = path.join(".");
    let tagged = !path.is_empty() && default_kind(&dotted).is_some();
    let mut skeleton = Table::new();
    if tagged {
        if let Some(kind) = table.get("kind") {
            skeleton.insert("kind".to_string(), kind.clone());
        }
        if let Err(msg) = deserialize(&wrap(root, path, skeleton.clone())) {
            let key = if table.contains_key("kind") { join(&dotted, "kind") } else { dotted.clone() };
            found.push((key, msg));
            return;
        }
    }
    for (k, v) in table {
        if tagged && k == "kind" {
            continue;
        }
        let mut candidate = skeleton.clone();
        candidate.insert(k.clone(), v.clone());
        let doc = if path.is_empty() { candidate } else { wrap(root, path, candidate) };
        if let Err(msg) = deserialize(&doc) {
            let key = join(&dotted, k);
            let nested = v.is_table()
                && matches!(
                    key.as_str(),
                    "target" | "initial" | "runtime" | "initial.curve" | "post_arrival" | "law" | "ros2"
                );
            if nested {
                let before = found.len();
                let mut sub: Vec<&str> = path.to_vec();
                sub.push(k);
                locate_in(root, &sub, found);
                if found.len() > before {
                    continue;
                }
            }
            found.push((key, msg));
        }
    }
}

fn remove_key(root: &mut Table, key: &str) {
    let segments: Vec<&str> = key.split('.').collect();
    let Some((last, parents)) = segments.split_last() else {
        return;
    };
    let mut t = root;
    for seg in parents {
        match t.get_mut(*seg).and_then(Value::as_table_mut) {
            Some(next) => t = next,
            None => return,
        }
    }
    t.remove(*last);
}

/// Where relative points paths are resolved.
struct PathContext<'a> {
    file_origin: Option<&'a str>,
    file_dir: Option<&'a Path>,
}

fn load_points(
    target: &mut TargetSpec,
    prefix: &str,
    merged: &Merged,
    ctx: &PathContext<'_>,
    default_origin: &str,
    problems: &mut Vec<Problem>,
) {
    let TargetSpec::Points { file, points, .. } = target else {
        return;
    };
    if file.as_os_str().is_empty() {
        return;
    }
    let key = format!("{prefix}.file");
    let loc = merged.locate(&key, default_origin);
    if file.is_relative() {
        if let (Some(fo), Some(dir)) = (ctx.file_origin, ctx.file_dir) {
            if loc.origin == fo {
                *file = dir.join(&*file);
            }
        }
    }
    match crate::points::read_points(file, &key) {
        Ok((p, _columns)) => *points = p,
        Err(e) => {
            // A problem with the file as a whole (missing, too big, too few points) is
            // reported where the scenario names the file; one inside it, at its own line.
            for mut p in e {
                if p.line.is_none() {
                    p.message = format!("points file {}: {}", file.display(), p.message);
                    p.origin = loc.origin.clone();
                    p.line = loc.line;
                    p.column = loc.column;
                }
                problems.push(p);
            }
        }
    }
}

/// The layers parsed and merged in order, then the overrides applied (`kind` first);
/// `None` if a layer did not parse (or `fatal`), its problems added to `problems`.
fn merge(layers: &[Layer], overrides: &[(String, String)], fatal: bool, problems: &mut Vec<Problem>) -> Option<Merged> {
    let mut merged = Merged::default();
    let mut parse_failed = fatal;
    for layer in layers {
        match parse_layer(layer) {
            Ok(m) => merged.apply_layer(m),
            Err(mut e) => {
                problems.append(&mut e);
                parse_failed = true;
            }
        }
    }
    if parse_failed {
        return None;
    }
    // `kind` overrides first, so the other keys land in the right variant.
    let mut ordered: Vec<&(String, String)> = overrides.iter().collect();
    ordered.sort_by_key(|(k, _)| !(k.ends_with(".kind") || k == "kind"));
    for (k, v) in ordered {
        if let Err(p) = merged.apply_override(k, v) {
            problems.push(p);
        }
    }
    Some(merged)
}

/// The files a scenario names, read into it: the `points` of every curve and the start
/// state; their problems at the key that names the file (or inside the file).
fn load_files(
    s: &mut Scenario,
    merged: &Merged,
    ctx: &PathContext<'_>,
    default_origin: &str,
    problems: &mut Vec<Problem>,
) {
    load_points(&mut s.target, "target", merged, ctx, default_origin, problems);
    if let InitialSpec::Curve { curve } = &mut s.initial {
        load_points(curve, "initial.curve", merged, ctx, default_origin, problems);
    }
    if let InitialSpec::State { file, state } = &mut s.initial {
        let loc = merged.locate("initial.file", default_origin);
        if file.is_relative() {
            if let (Some(fo), Some(dir)) = (ctx.file_origin, ctx.file_dir) {
                if loc.origin == fo {
                    *file = dir.join(&*file);
                }
            }
        }
        match crate::state_file::read(file) {
            Ok(st) => *state = st,
            Err(message) => problems.push(Problem {
                origin: loc.origin,
                line: loc.line,
                column: loc.column,
                key: "initial.file".into(),
                message: format!("{}: {message}", file.display()),
            }),
        }
    }
    for (i, leg) in s.legs.iter_mut().enumerate() {
        load_points(&mut leg.target, &format!("legs[{i}].target"), merged, ctx, default_origin, problems);
    }
}

/// Parse, layer, deserialize, load points files and validate.
fn build(
    layers: Vec<Layer>,
    overrides: &[(String, String)],
    ctx: PathContext<'_>,
    default_origin: &str,
    mut problems: Vec<Problem>,
    fatal: bool,
) -> Result<Scenario, ConfigError> {
    let Some(mut merged) = merge(&layers, overrides, fatal, &mut problems) else {
        return Err(ConfigError { problems });
    };

    // The faults are parsed on their own, table by table, so that each problem names
    // its own key (`fault[2].p`) and the good faults are still checked against the rest.
    let mut faults = Vec::new();
    let mut fault_problems = Vec::new();
    if let Some(items) = merged.table.remove("fault") {
        let (parsed, bad) = crate::faults::parse_all(&items);
        faults = parsed;
        fault_problems =
            bad.into_iter().map(|(key, msg)| merged.place(Problem::new(key, msg), default_origin)).collect();
    }

    let mut scenario = match deserialize(&merged.table) {
        Ok(s) => Some(s),
        Err(whole) => {
            let located = locate_type_errors(&merged.table);
            if located.is_empty() {
                problems.push(merged.place(Problem::new("", whole), default_origin));
                None
            } else {
                let mut rest = merged.table.clone();
                let mut type_problems = Vec::new();
                for (key, msg) in located {
                    remove_key(&mut rest, &key);
                    type_problems.push(merged.place(Problem::new(key, msg), default_origin));
                }
                type_problems.append(&mut fault_problems);
                // Report in reading order (the table itself is sorted by key).
                type_problems.sort_by_key(|p| (p.line.is_none(), p.line, p.column));
                problems.append(&mut type_problems);
                // Without the offending keys the rest may deserialize; then its
                // semantic problems are reported too.
                deserialize(&rest).ok()
            }
        }
    };

    if !fault_problems.is_empty() {
        fault_problems.sort_by_key(|p| (p.line.is_none(), p.line, p.column));
        problems.append(&mut fault_problems);
    }

    if let Some(s) = scenario.as_mut() {
        s.fault = faults.iter().map(|(_, f)| f.clone()).collect();
        let before = problems.len();
        load_files(s, &merged, &ctx, default_origin, &mut problems);
        let file_keys: Vec<String> = problems[before..].iter().map(|p| p.key.clone()).collect();
        let indexed: Vec<(usize, &crate::Fault)> = faults.iter().map(|(i, f)| (*i, f)).collect();
        for p in crate::validate::validate_with(s, &indexed) {
            if file_keys.contains(&p.key) {
                continue; // already reported with the points file's own location
            }
            problems.push(merged.place(p, default_origin));
        }
    }

    match scenario {
        Some(s) if problems.is_empty() => Ok(s),
        _ => Err(ConfigError { problems }),
    }
}

/// See [`crate::load`].
pub fn load(source: &Source) -> Result<Scenario, ConfigError> {
    let mut problems = Vec::new();
    let mut layers = Vec::new();
    let mut default_origin = String::from("scenario");
    if let Some(name) = &source.preset {
        match crate::presets::preset_toml(name) {
            Some(text) => {
                default_origin = format!("preset {name}");
                layers.push(Layer { text: text.to_string(), origin: default_origin.clone() });
            }
            None => problems.push(Problem {
                origin: "command line: --preset".to_string(),
                line: None,
                column: None,
                key: "preset".to_string(),
                message: format!(
                    "unknown preset `{name}`; the presets are: {}",
                    crate::presets::preset_names().join(", ")
                ),
            }),
        }
    }
    let mut fatal = false;
    let mut file_dir: Option<PathBuf> = None;
    let mut file_origin: Option<String> = None;
    if let Some(path) = &source.file {
        let origin = path.display().to_string();
        match std::fs::read_to_string(path) {
            Ok(text) => {
                layers.push(Layer { text, origin: origin.clone() });
            }
            Err(e) => {
                fatal = true;
                problems.push(Problem {
                    origin: origin.clone(),
                    line: None,
                    column: None,
                    key: String::new(),
                    message: format!("cannot read scenario file: {e}"),
                });
            }
        }
        file_dir = Some(path.parent().map(Path::to_path_buf).unwrap_or_default());
        default_origin = origin.clone();
        file_origin = Some(origin);
    }
    if source.file.is_none() && source.preset.is_none() && !source.overrides.is_empty() {
        default_origin = "command line".to_string();
    }
    let ctx = PathContext { file_origin: file_origin.as_deref(), file_dir: file_dir.as_deref() };
    build(layers, &source.overrides, ctx, &default_origin, problems, fatal)
}

/// See [`crate::from_toml_str`].
pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ConfigError> {
    let layers = vec![Layer { text: text.to_string(), origin: origin.to_string() }];
    let ctx = PathContext { file_origin: None, file_dir: None };
    build(layers, &[], ctx, origin, Vec::new(), false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_chars() {
        assert_eq!(line_col("a = 1\nbé = 2", 9), (2, 3));
        assert_eq!(line_col("", 5), (1, 1));
    }

    #[test]
    fn override_values() {
        assert_eq!(parse_value("7"), Value::Integer(7));
        assert_eq!(parse_value("two-sided"), Value::String("two-sided".into()));
        assert_eq!(parse_value("\"x\""), Value::String("x".into()));
        assert_eq!(parse_value("1\nagents = 5"), Value::String("1\nagents = 5".into()));
    }
}
