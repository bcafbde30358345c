//! The module graph of every crate is acyclic: no module depends, directly or through
//! others, on a module that depends on it. Read from the sources (`<crate>/src`, reached
//! from `lib.rs` through its `mod` declarations; not `agent/patches/`, not `vendor/`).
//!
//! What is a dependency: a `use` of a path into the crate (`crate::`, `super::`,
//! `self::`, or a module declared here), a path in code (`crate::a::f()`, `super::b::T`,
//! `$crate::...`, or one that starts with a name a `use` brought in), each followed
//! through re-exports (`pub use a::T;` in `lib.rs` makes `crate::T` a use of `a`) to the
//! module that defines what it names. Comments, doc links and string literals are not
//! code. Names brought in by a glob import (`use super::*`) are not followed: a glob
//! only ever imports from the enclosing module here (in unit tests), which is no edge.
//!
//! Granularity: the nodes are the crate's top-level modules, and inside a top-level
//! module that is a directory (has modules in files of its own: `hosts/`, `runtime/`,
//! `bench.rs` + `bench/`) its second-level modules too. Deeper modules count as the node
//! they are in. An edge joins two siblings: a use from `a::x` of `b::y` is the edge
//! `a -> b` between the top-level modules, a use from `hosts::relay` of `hosts::slice`
//! the edge `hosts::relay -> hosts::slice`. A module using its parent's items (`super::T`
//! in `runtime/launch.rs` of `runtime/mod.rs`'s `Swarm`) or its own children is no edge:
//! a parent is made of its children. A cycle is a strongly connected component of more
//! than one node.
//!
//! Unit tests (`#[cfg(test)] mod ...`) are left out: a test may build its input with
//! anything of the crate, as an integration test could, without making the module it
//! tests depend on it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

// ---------------------------------------------------------------------------------------
// Tokens.

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Ident,
    Punct,
    Literal,
}

#[derive(Debug, Clone)]
struct Tok {
    kind: Kind,
    text: String,
    line: usize,
}

/// Rust source as identifiers, `::` and single-character punctuation, with comments
/// dropped and every literal one opaque token (so neither a doc link nor a string
/// holding `crate::x` is a path, and a `'{'` is no brace).
fn lex(src: &str) -> Vec<Tok> {
    let c: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    let mut line = 1;
    let at = |j: usize| c.get(j).copied().unwrap_or('\0');
    let is_ident_start = |ch: char| ch.is_alphabetic() || ch == '_';
    let is_ident = |ch: char| ch.is_alphanumeric() || ch == '_';
    while i < c.len() {
        let ch = c[i];
        let start_line = line;
        if ch == '\n' {
            line += 1;
            i += 1;
        } else if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    if c[i] == '\n' {
                        line += 1;
                    }
                    i += 1;
                }
            }
        } else if let Some(len) = raw_string_start(&c, i) {
            // r"..", r#".."#, br"..", cr"..": no escapes, ends at `"` and as many `#`.
            let hashes = len - 1 - c[i..i + len].iter().take_while(|&&x| x != '#' && x != '"').count();
            i += len;
            loop {
                if i >= c.len() {
                    break;
                }
                if c[i] == '"' && (1..=hashes).all(|h| at(i + h) == '#') {
                    i += 1 + hashes;
                    break;
                }
                if c[i] == '\n' {
                    line += 1;
                }
                i += 1;
            }
            out.push(Tok { kind: Kind::Literal, text: "\"\"".into(), line: start_line });
        } else if ch == '"' || ((ch == 'b' || ch == 'c') && at(i + 1) == '"') {
            i += if ch == '"' { 1 } else { 2 };
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    i += 1;
                }
                if at(i) == '\n' {
                    line += 1;
                }
                i += 1;
            }
            i += 1;
            out.push(Tok { kind: Kind::Literal, text: "\"\"".into(), line: start_line });
        } else if ch == '\'' || (ch == 'b' && at(i + 1) == '\'') {
            let q = if ch == '\'' { i } else { i + 1 };
            if at(q + 1) == '\\' {
                // An escaped character literal: up to the closing quote.
                i = q + 2;
                while i < c.len() && c[i] != '\'' {
                    i += 1;
                }
                i += 1;
                out.push(Tok { kind: Kind::Literal, text: "''".into(), line: start_line });
            } else if at(q + 2) == '\'' {
                i = q + 3;
                out.push(Tok { kind: Kind::Literal, text: "''".into(), line: start_line });
            } else {
                // A lifetime or label.
                i = q + 1;
                while is_ident(at(i)) {
                    i += 1;
                }
                out.push(Tok { kind: Kind::Literal, text: "'".into(), line: start_line });
            }
        } else if is_ident_start(ch) {
            if ch == 'r' && at(i + 1) == '#' && is_ident_start(at(i + 2)) {
                i += 2; // A raw identifier: `r#type` is `type`.
            }
            let s = i;
            while is_ident(at(i)) {
                i += 1;
            }
            out.push(Tok { kind: Kind::Ident, text: c[s..i].iter().collect(), line: start_line });
        } else if ch.is_ascii_digit() {
            while is_ident(at(i)) || (at(i) == '.' && at(i + 1).is_ascii_digit()) {
                i += 1;
            }
            out.push(Tok { kind: Kind::Literal, text: "0".into(), line: start_line });
        } else if ch == ':' && at(i + 1) == ':' {
            out.push(Tok { kind: Kind::Punct, text: "::".into(), line: start_line });
            i += 2;
        } else {
            out.push(Tok { kind: Kind::Punct, text: ch.to_string(), line: start_line });
            i += 1;
        }
    }
    out
}

/// The length of a raw string literal's opening (`r"`, `r##"`, `br#"`, ...) at `i`.
fn raw_string_start(c: &[char], i: usize) -> Option<usize> {
    let mut j = i;
    if matches!(c.get(j), Some('b') | Some('c')) {
        j += 1;
    }
    if c.get(j) != Some(&'r') {
        return None;
    }
    // Not the end of an identifier (`bar"` is no raw string).
    if i > 0 && (c[i - 1].is_alphanumeric() || c[i - 1] == '_') {
        return None;
    }
    j += 1;
    while c.get(j) == Some(&'#') {
        j += 1;
    }
    (c.get(j) == Some(&'"')).then_some(j + 1 - i)
}

// ---------------------------------------------------------------------------------------
// One file: its module declarations, imports and paths.

/// A path as written (`crate`, `super`, `self` or a name first), in the module `scope`
/// (relative to the file's module: inline modules), at `line`.
#[derive(Debug, Clone)]
struct RawPath {
    scope: Vec<String>,
    segs: Vec<String>,
    line: usize,
}

#[derive(Debug, Default)]
struct FileScan {
    /// `mod name;` (a file) or `mod name { .. }` (inline), by scope; `true` if `#[cfg(test)]`.
    mods: Vec<(Vec<String>, String, bool, bool)>,
    /// Imports: the name they bind (None for a glob) and the path.
    uses: Vec<(Option<String>, RawPath)>,
    /// Paths in code.
    paths: Vec<RawPath>,
}

fn is(t: Option<&Tok>, s: &str) -> bool {
    t.is_some_and(|t| t.kind != Kind::Literal && t.text == s)
}

fn ident(t: Option<&Tok>) -> Option<&str> {
    t.filter(|t| t.kind == Kind::Ident).map(|t| t.text.as_str())
}

fn scan(src: &str) -> FileScan {
    let toks = lex(src);
    let mut out = FileScan::default();
    // Inline modules open here: (name, brace depth inside it).
    let mut stack: Vec<(String, usize)> = Vec::new();
    let mut depth = 0usize;
    let mut pending_test = false;
    let scope = |stack: &Vec<(String, usize)>| stack.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    let mut i = 0;
    while i < toks.len() {
        let t = &toks[i];
        if t.kind == Kind::Punct
            && t.text == "#"
            && (is(toks.get(i + 1), "[") || is(toks.get(i + 1), "!") && is(toks.get(i + 2), "["))
        {
            // An attribute: note `#[cfg(test)]`, skip the rest.
            let mut j = if is(toks.get(i + 1), "[") { i + 1 } else { i + 2 };
            let mut d = 0;
            let open = j;
            loop {
                match toks.get(j).map(|t| t.text.as_str()) {
                    Some("[") => d += 1,
                    Some("]") => {
                        d -= 1;
                        if d == 0 {
                            break;
                        }
                    }
                    None => break,
                    _ => {}
                }
                j += 1;
            }
            let a: Vec<&str> = toks[open..j.min(toks.len())].iter().map(|t| t.text.as_str()).collect();
            if a.windows(4).any(|w| w == ["cfg", "(", "test", ")"]) {
                pending_test = true;
            }
            i = j + 1;
            continue;
        }
        match (t.kind.clone(), t.text.as_str()) {
            (Kind::Punct, "{") => {
                depth += 1;
                pending_test = false;
            }
            (Kind::Punct, "}") => {
                if stack.last().is_some_and(|(_, d)| *d == depth) {
                    stack.pop();
                }
                depth = depth.saturating_sub(1);
                pending_test = false;
            }
            (Kind::Punct, ";") => pending_test = false,
            (Kind::Ident, "mod") if ident(toks.get(i + 1)).is_some() => {
                let name = toks[i + 1].text.clone();
                let inline = is(toks.get(i + 2), "{");
                out.mods.push((scope(&stack), name.clone(), inline, pending_test));
                if inline {
                    depth += 1;
                    stack.push((name, depth));
                    i += 3;
                } else {
                    i += 2;
                }
                pending_test = false;
                continue;
            }
            (Kind::Ident, "use") if !is(toks.get(i + 1), "<") => {
                let mut j = i + 1;
                let sc = scope(&stack);
                use_tree(&toks, &mut j, Vec::new(), &sc, toks[i].line, &mut out.uses);
                while j < toks.len() && !is(toks.get(j), ";") {
                    j += 1;
                }
                i = j;
                continue;
            }
            (Kind::Ident, first) if !is(toks.get(i.wrapping_sub(1)), "::") && is(toks.get(i + 1), "::") => {
                // `pub(in crate::a)` names a module without using it.
                let visibility = is(toks.get(i.wrapping_sub(1)), "in") && is(toks.get(i.wrapping_sub(2)), "(");
                if !visibility && first != "Self" {
                    let mut segs = vec![first.to_string()];
                    let mut j = i + 1;
                    while is(toks.get(j), "::") {
                        match ident(toks.get(j + 1)) {
                            Some(s) => segs.push(s.to_string()),
                            None => break,
                        }
                        j += 2;
                    }
                    out.paths.push(RawPath { scope: scope(&stack), segs, line: t.line });
                    i = j;
                    continue;
                }
            }
            _ => {}
        }
        i += 1;
    }
    out
}

/// One use tree (`a::b::{c, d::e as f, g::*}`) from `toks[*j]`, its leaves into `out`.
fn use_tree(
    toks: &[Tok],
    j: &mut usize,
    mut prefix: Vec<String>,
    scope: &[String],
    line: usize,
    out: &mut Vec<(Option<String>, RawPath)>,
) {
    if is(toks.get(*j), "::") {
        // `use ::name` is an external crate.
        if prefix.is_empty() {
            prefix.push("::".into());
        }
        *j += 1;
    }
    loop {
        let t = toks.get(*j);
        if is(t, "{") {
            *j += 1;
            while !is(toks.get(*j), "}") && *j < toks.len() {
                use_tree(toks, j, prefix.clone(), scope, line, out);
                if is(toks.get(*j), ",") {
                    *j += 1;
                }
            }
            *j += 1;
            return;
        }
        if is(t, "*") {
            *j += 1;
            out.push((None, RawPath { scope: scope.to_vec(), segs: prefix, line }));
            return;
        }
        let Some(name) = ident(t) else { return };
        let line = toks[*j].line;
        *j += 1;
        if is(toks.get(*j), "::") {
            prefix.push(name.to_string());
            *j += 1;
            continue;
        }
        let mut bound = name.to_string();
        if name != "self" {
            prefix.push(name.to_string());
        } else if let Some(last) = prefix.last() {
            bound = last.clone();
        }
        if is(toks.get(*j), "as") {
            bound = toks.get(*j + 1).map(|t| t.text.clone()).unwrap_or_default();
            *j += 2;
        }
        out.push((Some(bound), RawPath { scope: scope.to_vec(), segs: prefix, line }));
        return;
    }
}

// ---------------------------------------------------------------------------------------
// A crate: its module tree and the edges between sibling nodes.

#[derive(Debug, Default)]
struct Module {
    file: String,
    test: bool,
    children: BTreeSet<String>,
    /// Children declared `mod x;` (in files of their own).
    file_children: bool,
    /// Names its `use`s bind, and the paths (relative to this module).
    imports: BTreeMap<String, Vec<String>>,
}

type ModPath = Vec<String>;

/// Where a use was seen: file, line, the path as written.
#[derive(Debug, Clone)]
struct Site {
    file: String,
    line: usize,
    text: String,
}

#[derive(Debug, Default)]
struct Graph {
    modules: BTreeMap<ModPath, Module>,
    /// Sibling nodes `a -> b`, with every site that makes the edge.
    edges: BTreeMap<(ModPath, ModPath), Vec<Site>>,
    files: BTreeSet<String>,
}

/// Builds the graph of a crate whose files `read` returns (paths relative to the crate,
/// `src/lib.rs` first).
fn graph(read: &dyn Fn(&str) -> Option<String>) -> Graph {
    let mut g = Graph::default();
    let mut raw: Vec<(ModPath, String, RawPath)> = Vec::new();
    // (module path, file, directory its file children live in)
    let mut todo: Vec<(ModPath, String, String, bool)> = vec![(vec![], "src/lib.rs".into(), "src".into(), false)];
    while let Some((path, file, dir, test)) = todo.pop() {
        let src = read(&file).unwrap_or_else(|| panic!("{file}: not found (declared as module {})", show(&path)));
        g.files.insert(file.clone());
        g.modules.entry(path.clone()).or_default().file = file.clone();
        g.modules.get_mut(&path).expect("just made").test = test;
        let s = scan(&src);
        for (scope, name, inline, is_test) in s.mods {
            let parent: ModPath = path.iter().chain(&scope).cloned().collect();
            let child: ModPath = parent.iter().cloned().chain([name.clone()]).collect();
            let parent_test = g.modules.get(&parent).is_some_and(|m| m.test) || test;
            let m = g.modules.entry(parent.clone()).or_default();
            m.children.insert(name.clone());
            if inline {
                let c = g.modules.entry(child).or_default();
                c.file = file.clone();
                c.test = is_test || parent_test;
            } else {
                if !is_test {
                    g.modules.get_mut(&parent).expect("just made").file_children = true;
                }
                let sub: String =
                    std::iter::once(dir.clone()).chain(scope.iter().cloned()).collect::<Vec<_>>().join("/");
                let flat = format!("{sub}/{name}.rs");
                let nested = format!("{sub}/{name}/mod.rs");
                let (f, d) = if read(&flat).is_some() {
                    (flat, format!("{sub}/{name}"))
                } else {
                    (nested, format!("{sub}/{name}"))
                };
                // Vendored third-party code is not the crate's own design: not followed.
                if f.split('/').any(|c| c == VENDOR) {
                    continue;
                }
                todo.push((child, f, d, is_test || parent_test));
            }
        }
        for (bound, p) in s.uses {
            let at: ModPath = path.iter().chain(&p.scope).cloned().collect();
            if let Some(b) = bound {
                g.modules.entry(at.clone()).or_default().imports.insert(b, p.segs.clone());
            }
            raw.push((at, file.clone(), p));
        }
        for p in s.paths {
            let at: ModPath = path.iter().chain(&p.scope).cloned().collect();
            raw.push((at, file.clone(), p));
        }
    }
    for (at, file, p) in raw {
        if g.modules.get(&at).is_some_and(|m| m.test) {
            continue;
        }
        let Some(target) = resolve(&g.modules, &at, &p.segs, 0) else { continue };
        if g.modules.get(&target).is_some_and(|m| m.test) {
            continue;
        }
        let (a, b) = (node(&g.modules, &at), node(&g.modules, &target));
        if a.starts_with(&b) || b.starts_with(&a) {
            continue;
        }
        let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
        let edge = (a[..=common].to_vec(), b[..=common].to_vec());
        g.edges.entry(edge).or_default().push(Site { file, line: p.line, text: p.segs.join("::") });
    }
    g
}

/// The module a path written in `at` lands in (the deepest module it names, following
/// imports), or None if it leaves the crate.
fn resolve(mods: &BTreeMap<ModPath, Module>, at: &ModPath, segs: &[String], hops: usize) -> Option<ModPath> {
    assert!(hops < 32, "imports loop at {} resolving {}", show(at), segs.join("::"));
    let (first, rest) = segs.split_first()?;
    let mut cur: ModPath = match first.as_str() {
        "crate" => vec![],
        "self" => at.clone(),
        "super" => at[..at.len().checked_sub(1)?].to_vec(),
        "::" => return None,
        name => {
            let m = mods.get(at)?;
            if m.children.contains(name) {
                at.iter().cloned().chain([name.to_string()]).collect()
            } else if let Some(p) = m.imports.get(name).filter(|p| p.first() != Some(first)) {
                // `use anyhow::anyhow;` binds `anyhow` to a path that starts with the
                // crate `anyhow`, not with itself: such an import leaves the crate.
                let mut whole = p.clone();
                whole.extend(rest.iter().cloned());
                return resolve(mods, at, &whole, hops + 1);
            } else {
                return None; // an external crate, a type, an enum
            }
        }
    };
    for (k, s) in rest.iter().enumerate() {
        let m = mods.get(&cur)?;
        if s == "super" && first == "super" && rest[..k].iter().all(|x| x == "super") {
            cur = cur[..cur.len().checked_sub(1)?].to_vec();
        } else if m.children.contains(s) {
            cur.push(s.clone());
        } else if let Some(p) = m.imports.get(s) {
            let mut whole = p.clone();
            whole.extend(rest[k + 1..].iter().cloned());
            let from = cur.clone();
            return resolve(mods, &from, &whole, hops + 1);
        } else {
            break; // an item of `cur`
        }
    }
    Some(cur)
}

/// The node a module counts as: its top-level module, or the second-level one inside a
/// top-level module that has modules in files of its own.
fn node(mods: &BTreeMap<ModPath, Module>, path: &ModPath) -> ModPath {
    let Some(top) = path.first() else { return vec![] };
    let dir = mods.get(&vec![top.clone()]).is_some_and(|m| m.file_children);
    path[..path.len().min(if dir { 2 } else { 1 })].to_vec()
}

fn show(p: &ModPath) -> String {
    if p.is_empty() {
        "crate".into()
    } else {
        p.join("::")
    }
}

/// Strongly connected components of more than one node (Tarjan), each sorted.
fn cycles(edges: &BTreeMap<(ModPath, ModPath), Vec<Site>>) -> Vec<Vec<ModPath>> {
    let mut adj: BTreeMap<&ModPath, Vec<&ModPath>> = BTreeMap::new();
    for (a, b) in edges.keys() {
        adj.entry(a).or_default().push(b);
        adj.entry(b).or_default();
    }
    struct T<'a> {
        adj: BTreeMap<&'a ModPath, Vec<&'a ModPath>>,
        index: BTreeMap<&'a ModPath, usize>,
        low: BTreeMap<&'a ModPath, usize>,
        stack: Vec<&'a ModPath>,
        on: BTreeSet<&'a ModPath>,
        out: Vec<Vec<ModPath>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a ModPath) {
        let i = t.index.len();
        t.index.insert(v, i);
        t.low.insert(v, i);
        t.stack.push(v);
        t.on.insert(v);
        for w in t.adj[v].clone() {
            if !t.index.contains_key(w) {
                visit(t, w);
                let l = t.low[v].min(t.low[w]);
                t.low.insert(v, l);
            } else if t.on.contains(w) {
                let l = t.low[v].min(t.index[w]);
                t.low.insert(v, l);
            }
        }
        if t.low[v] == t.index[v] {
            let mut scc = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                scc.push(w.clone());
                if w == v {
                    break;
                }
            }
            if scc.len() > 1 {
                scc.sort();
                t.out.push(scc);
            }
        }
    }
    let nodes: Vec<&ModPath> = adj.keys().copied().collect();
    let mut t =
        T { adj, index: BTreeMap::new(), low: BTreeMap::new(), stack: vec![], on: BTreeSet::new(), out: vec![] };
    for v in nodes {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    t.out.sort();
    t.out
}

/// The cycles of `g` as the failure message: each component, one cycle through it, and
/// every edge inside it with where it is made.
fn report(name: &str, g: &Graph) -> Option<String> {
    let found = cycles(&g.edges);
    if found.is_empty() {
        return None;
    }
    let mut s = format!(
        "{name}: {} module cycle(s) (strongly connected components of sibling modules; \
         `a -> b` means a uses b):\n",
        found.len()
    );
    for (n, scc) in found.iter().enumerate() {
        let members: BTreeSet<&ModPath> = scc.iter().collect();
        s += &format!("\ncycle {}: {{{}}}\n", n + 1, scc.iter().map(show).collect::<Vec<_>>().join(", "));
        s += &format!(
            "  e.g. {}\n",
            shortest_cycle(&g.edges, &members).iter().map(show).collect::<Vec<_>>().join(" -> ")
        );
        for ((a, b), sites) in &g.edges {
            if members.contains(a) && members.contains(b) {
                s += &format!(
                    "  {} -> {}  ({} use{}):\n",
                    show(a),
                    show(b),
                    sites.len(),
                    if sites.len() == 1 { "" } else { "s" }
                );
                for site in sites {
                    s += &format!("    {}:{} `{}`\n", site.file, site.line, site.text);
                }
            }
        }
    }
    Some(s)
}

/// A shortest cycle through the first node of a component (breadth first inside it).
fn shortest_cycle(edges: &BTreeMap<(ModPath, ModPath), Vec<Site>>, members: &BTreeSet<&ModPath>) -> Vec<ModPath> {
    let start = *members.iter().next().expect("a component has nodes");
    let mut from: BTreeMap<&ModPath, &ModPath> = BTreeMap::new();
    let mut queue = std::collections::VecDeque::from([start]);
    while let Some(v) = queue.pop_front() {
        for (a, b) in edges.keys().filter(|(a, b)| a == v && members.contains(b)) {
            if b == start {
                let mut path = vec![start.clone(), a.clone()];
                let mut at = a;
                while at != start {
                    at = from[at];
                    path.push(at.clone());
                }
                path.reverse();
                return path;
            }
            if !from.contains_key(b) {
                from.insert(b, a);
                queue.push_back(b);
            }
        }
    }
    unreachable!("a strongly connected component has a cycle through each node")
}

fn nodes(g: &Graph) -> BTreeSet<ModPath> {
    g.modules.iter().filter(|(p, m)| !m.test && !p.is_empty()).map(|(p, _)| node(&g.modules, p)).collect()
}

// ---------------------------------------------------------------------------------------
// The crates.

/// A directory of vendored third-party code, inside a crate's `src/`: not checked.
const VENDOR: &str = "vendor";

/// Every member of the workspace, with the least number of nodes and edges its graph
/// has, so that a lexer or resolver that stops seeing paths fails the check instead of
/// passing it vacuously. A member whose library is one file (no modules) has none.
/// `agent/patches/` (patched iceoryx2 crates) are no members: never read.
const CRATES: &[(&str, usize, usize)] = &[
    ("config", 10, 15),
    ("leader", 7, 10),
    ("agent", 30, 40),
    ("orchestrator", 50, 120),
    ("tests", 0, 0),
    ("examples/custom-law", 0, 0),
];

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn rs_files(dir: &Path, base: &Path, out: &mut BTreeSet<String>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let p = e.expect("a directory entry").path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n == VENDOR) {
                continue;
            }
            rs_files(&p, base, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.insert(p.strip_prefix(base).expect("under base").to_string_lossy().replace('\\', "/"));
        }
    }
}

/// The graph of the crate at `root`, checked to have reached every library source file
/// (all of `src/` but `main.rs`, `src/bin/` and `vendor/`: the binaries are crates of
/// their own, each a `main` calling into the library). None if it has no library.
fn crate_graph(root: &Path) -> Option<Graph> {
    if !root.join("src/lib.rs").is_file() {
        return None;
    }
    let g = graph(&|f: &str| std::fs::read_to_string(root.join(f)).ok());
    let mut all = BTreeSet::new();
    rs_files(&root.join("src"), root, &mut all);
    all.retain(|f| f != "src/main.rs" && !f.starts_with("src/bin/"));
    let missed: Vec<&String> = all.difference(&g.files).collect();
    assert!(missed.is_empty(), "{}: files no `mod` reaches (the check would not see them): {missed:?}", root.display());
    Some(g)
}

/// A crate's cycles as the failure message, after checking its graph is not vacuous:
/// at least `min_nodes` nodes and `min_edges` edges were found.
fn check(krate: &str, min_nodes: usize, min_edges: usize) -> Option<String> {
    let Some(g) = crate_graph(&workspace().join(krate)) else {
        assert_eq!((min_nodes, min_edges), (0, 0), "{krate}: no src/lib.rs");
        return None;
    };
    let n = nodes(&g);
    assert!(n.len() >= min_nodes, "{krate}: {} modules found, expected at least {min_nodes}: {n:?}", n.len());
    assert!(g.edges.len() >= min_edges, "{krate}: {} edges found, expected at least {min_edges}", g.edges.len());
    report(&format!("{krate}/src"), &g)
}

/// Every crate of the workspace has no module cycle. One test for all, so that a crate
/// added to the workspace and not here fails it; the message lists every crate's cycles.
#[test]
fn no_crate_has_a_module_cycle() {
    let manifest = workspace().join("Cargo.toml");
    let text = std::fs::read_to_string(&manifest).unwrap_or_else(|e| panic!("{}: {e}", manifest.display()));
    let doc: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", manifest.display()));
    let members: BTreeSet<&str> = doc["workspace"]["members"]
        .as_array()
        .expect("workspace.members is a list")
        .iter()
        .filter_map(|m| m.as_str())
        .collect();
    let checked: BTreeSet<&str> = CRATES.iter().map(|(k, _, _)| *k).collect();
    assert_eq!(members, checked, "the workspace's members and the crates this test checks differ");
    let failures: Vec<String> = CRATES.iter().filter_map(|&(k, n, e)| check(k, n, e)).collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

// ---------------------------------------------------------------------------------------
// The check itself, on made-up crates.

fn synthetic(files: &[(&str, &str)]) -> Graph {
    let files: BTreeMap<String, String> = files.iter().map(|(f, s)| (f.to_string(), s.to_string())).collect();
    graph(&|f: &str| files.get(f).cloned())
}

fn names(found: &[Vec<ModPath>]) -> Vec<Vec<String>> {
    found.iter().map(|scc| scc.iter().map(show).collect()).collect()
}

#[test]
fn a_cycle_through_use_code_paths_and_super_is_found() {
    let g = synthetic(&[
        ("src/lib.rs", "mod a; mod b; pub mod c; mod d;"),
        ("src/a.rs", "use crate::b::{B, other::{X as Y}};"),
        ("src/b.rs", "pub struct B; fn f() { let _ = crate::c::C::new(); }"),
        ("src/c.rs", "pub struct C; impl C { fn g(&self) -> super::a::A { todo!() } }"),
        ("src/d.rs", "use crate::a; fn f() { a::A::make() }"),
    ]);
    assert_eq!(names(&cycles(&g.edges)), vec![vec!["a", "b", "c"]]);
    // d -> a is an edge, outside the cycle.
    assert!(g.edges.contains_key(&(vec!["d".into()], vec!["a".into()])));
    let msg = report("synthetic", &g).expect("a cycle");
    assert!(msg.contains("a -> b") && msg.contains("src/c.rs:1 `super::a::A`"), "{msg}");
}

#[test]
fn a_child_using_its_parent_is_no_cycle_but_two_siblings_in_a_directory_are() {
    let files = [
        ("src/lib.rs", "pub mod net; mod top;"),
        ("src/net/mod.rs", "mod wire; mod link; pub struct Config; fn f() { wire::encode(); link::open(); }"),
        ("src/net/wire.rs", "use super::Config; pub fn encode() {}"),
        ("src/net/link.rs", "use super::{wire, Config}; pub fn open() { wire::encode() }"),
        ("src/top.rs", "pub struct T;"),
    ];
    let g = synthetic(&files);
    assert!(cycles(&g.edges).is_empty(), "{:?}", g.edges.keys().collect::<Vec<_>>());
    assert_eq!(g.edges.len(), 1, "{:?}", g.edges.keys().collect::<Vec<_>>());
    // wire -> link through the crate root; link -> top through the root's re-export of
    // `top::T`, so `net -> top`, and `top -> net`.
    let mut cyclic = files;
    cyclic[2].1 = "fn g() { crate::net::link::open() }";
    cyclic[4].1 = "pub use crate::net::Config; pub struct T;";
    cyclic[0].1 = "pub mod net; mod top; pub use top::T;";
    cyclic[3].1 = "use crate::T; pub fn open() { super::wire::encode() }";
    let g = synthetic(&cyclic);
    assert_eq!(names(&cycles(&g.edges)), vec![vec!["net", "top"], vec!["net::link", "net::wire"]]);
}

#[test]
fn a_reexport_is_followed_to_the_module_that_defines_it() {
    let g = synthetic(&[
        ("src/lib.rs", "mod a; mod b; pub use b::B; pub use a::inner as renamed;"),
        ("src/a.rs", "pub mod inner { pub struct I; } fn f(_: crate::B) {}"),
        ("src/b.rs", "pub struct B(crate::renamed::I);"),
    ]);
    assert_eq!(names(&cycles(&g.edges)), vec![vec!["a", "b"]]);
}

#[test]
fn comments_strings_tests_and_visibility_are_no_uses() {
    let g = synthetic(&[
        ("src/lib.rs", "mod a; mod b;"),
        (
            "src/a.rs",
            r##"//! See [`crate::b::B`].
            /* crate::b::B /* nested crate::b::B */ */
            pub(in crate::a) fn f() -> &'static str { let _c = '{'; "crate::b::B" }
            fn g() -> &'static str { r#"crate::b::B"# }
            #[cfg(test)]
            mod tests { use crate::b::B; }"##,
        ),
        ("src/b.rs", "use crate::a::f; pub struct B;"),
    ]);
    assert!(cycles(&g.edges).is_empty(), "{:?}", g.edges);
    assert_eq!(g.edges.keys().cloned().collect::<Vec<_>>(), vec![(vec!["b".to_string()], vec!["a".to_string()])]);
}

/// The whole check, files and all, on a tiny crate written to disk: a cycle `a -> b -> a`
/// through a nested module is reported with the lines that make it; `vendor/` is not read.
#[test]
fn a_planted_cycle_on_disk_is_reported_with_its_use_lines() {
    let root = std::env::temp_dir().join(format!("wavechain-module-graph-{}", std::process::id()));
    let files = [
        ("src/lib.rs", "mod a;\nmod b;\n"),
        ("src/a.rs", "mod inner;\npub struct A;\n"),
        ("src/a/inner.rs", "use crate::b::B;\npub fn f(_: B) {}\n"),
        ("src/b.rs", "pub struct B;\n\nfn g() -> crate::a::A {\n    crate::a::A\n}\n"),
        ("src/main.rs", "fn main() {}\n"),
        ("src/vendor/x.rs", "use crate::a::A;\n"),
    ];
    for (f, src) in files {
        let p = root.join(f);
        std::fs::create_dir_all(p.parent().expect("a file has a directory")).expect("a temporary directory");
        std::fs::write(&p, src).expect("a temporary file");
    }
    let g = crate_graph(&root).expect("a library");
    std::fs::remove_dir_all(&root).expect("the temporary directory removed");
    assert_eq!(names(&cycles(&g.edges)), vec![vec!["a", "b"]]);
    let msg = report("planted", &g).expect("a cycle");
    assert!(msg.contains("a -> b  (1 use):\n    src/a/inner.rs:1 `crate::b::B`"), "{msg}");
    assert!(msg.contains("b -> a  (2 uses):\n    src/b.rs:3 `crate::a::A`\n    src/b.rs:4 `crate::a::A`"), "{msg}");
    assert!(!g.files.iter().any(|f| f.contains("vendor")), "{:?}", g.files);
}
