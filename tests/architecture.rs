//! `ARCHITECTURE.md` must match the code (issue 24): every path it names in backticks
//! (`src/...`, `tests/...`, `shaders/...`, `benches/...`, `assets/...`) exists, every
//! module of `src/lib.rs` is named there, the library's top-level modules import each
//! other without a cycle (the layers it describes), so do the files under `src/` (a
//! `use` or path from one file into another: `super::x::`, `crate::a::b::`,
//! `use super::{...}`), and a file under `src/` longer than
//! 700 lines is listed under "Long files" with its reason.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOTS: [&str; 5] = ["src/", "tests/", "shaders/", "benches/", "assets/"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn architecture() -> String {
    std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md exists")
}

/// The backticked spans of `text` that are repository paths.
fn named_paths(text: &str) -> Vec<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter(|s| ROOTS.iter().any(|r| s.starts_with(r)))
        .map(str::to_string)
        .collect()
}

#[test]
fn every_path_named_in_architecture_md_exists() {
    let text = architecture();
    let paths = named_paths(&text);
    assert!(paths.len() > 40, "few paths found: {paths:?}");
    let missing: Vec<&String> = paths
        .iter()
        .filter(|p| !root().join(p.trim_end_matches('/')).exists())
        .collect();
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md names paths that do not exist: {missing:?}"
    );
}

#[test]
fn every_library_module_is_named_in_architecture_md() {
    let named: BTreeSet<String> = named_paths(&architecture()).into_iter().collect();
    let lib = std::fs::read_to_string(root().join("src/lib.rs")).unwrap();
    let mods: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|m| m.trim_end_matches(';'))
        .collect();
    assert!(mods.len() > 10, "modules of lib.rs: {mods:?}");
    for m in mods {
        let (file, dir) = (format!("src/{m}.rs"), format!("src/{m}/"));
        assert!(
            named.contains(&file) || named.contains(&dir),
            "module {m} of src/lib.rs is not named in ARCHITECTURE.md (as `{file}` or `{dir}`)"
        );
    }
}

/// The `.rs` files below `dir`.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The library's top-level modules and, per module, the others its code (tests and
/// comments aside) names as `crate::<module>`.
fn import_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = root().join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let top = top.trim_end_matches(".rs").to_string();
        // The binary (main.rs, cli/) and the crate root are not library modules.
        if matches!(top.as_str(), "main" | "lib" | "cli") {
            continue;
        }
        let text = std::fs::read_to_string(&f).unwrap();
        let code = text.split("#[cfg(test)]").next().unwrap();
        let deps = graph.entry(top.clone()).or_default();
        for line in code.lines().map(str::trim).filter(|l| !l.starts_with("//")) {
            for part in line.split("crate::").skip(1) {
                let name: String = part
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() && name != top {
                    deps.insert(name);
                }
            }
        }
    }
    let mods: BTreeSet<String> = graph.keys().cloned().collect();
    for deps in graph.values_mut() {
        deps.retain(|d| mods.contains(d));
    }
    graph
}

/// A cycle of `graph` (first node repeated at the end), if it has one: depth-first
/// search, where a back edge closes a cycle.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        stack.push(m.to_string());
        for d in graph.get(m).into_iter().flatten() {
            match state.get(d.as_str()).copied().unwrap_or(0) {
                0 => {
                    if let Some(c) = visit(d, graph, state, stack) {
                        return Some(c);
                    }
                }
                1 => {
                    let at = stack.iter().position(|s| s == d).unwrap();
                    let mut cycle = stack[at..].to_vec();
                    cycle.push(d.clone());
                    return Some(cycle);
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(m.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in graph.keys() {
        if state.get(m.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(m, graph, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn library_modules_import_each_other_without_a_cycle() {
    let graph = import_graph();
    assert!(graph.contains_key("sweep") && graph.contains_key("scenario"));
    if let Some(c) = find_cycle(&graph) {
        panic!("import cycle among src/ modules: {}", c.join(" → "));
    }
}

#[test]
fn files_import_each_other_without_a_cycle() {
    let graph = file_graph(&src_files());
    // The graph sees the imports it must: a few known edges.
    let has = |a: &str, b: &str| graph.get(a).is_some_and(|d| d.contains(b));
    assert!(
        has("src/sweep/run.rs", "src/planner/mod.rs"),
        "{:?}",
        graph.get("src/sweep/run.rs")
    );
    assert!(has("src/planner/mod.rs", "src/planner/map.rs"));
    assert!(has("src/sweep/results.rs", "src/sweep/tolerance.rs"));
    assert!(has("src/cli/sweep.rs", "src/sweep/mod.rs"));
    // Every cycle, one at a time: each found is cut at its closing edge.
    let (mut rest, mut cycles) = (graph.clone(), Vec::new());
    while let Some(c) = find_cycle(&rest) {
        let (a, b) = (&c[c.len() - 2], &c[c.len() - 1]);
        rest.get_mut(a).unwrap().remove(b);
        cycles.push(c.join(" → "));
    }
    assert!(
        cycles.is_empty(),
        "import cycles among src/ files (move the shared item to the file that owns it, or to a file of its own):\n{}",
        cycles.join("\n")
    );
}

#[test]
fn the_cycle_detector_finds_a_cycle_and_only_a_cycle() {
    let g = |edges: &[(&str, &str)]| {
        let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in edges {
            g.entry(a.to_string()).or_default().insert(b.to_string());
            g.entry(b.to_string()).or_default();
        }
        g
    };
    let cycle = find_cycle(&g(&[("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")]));
    assert_eq!(
        cycle,
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
    assert_eq!(
        find_cycle(&g(&[("a", "b"), ("b", "c"), ("a", "c"), ("d", "a")])),
        None
    );
    assert!(find_cycle(&g(&[("x", "y"), ("y", "x")])).is_some());
}

#[test]
fn the_file_graph_sees_every_kind_of_path() {
    // A synthetic crate: src/lib.rs, src/p/mod.rs and its children a, b, c, d, e.
    let files: BTreeMap<String, (Module, String)> = [
        ("src/lib.rs", "pub mod p;"),
        ("src/p/mod.rs", "pub mod a; pub mod b; pub mod c; pub mod d; pub mod e;\npub use a::A;\npub struct World;"),
        // a → b (group), a → c (module imported, then used), not a → mod.rs (its parent).
        ("src/p/a.rs", "use super::{b::{B, B2}, c, World};\npub struct A;\nfn f() { c::g(); }"),
        // b → d by a crate path inside a function; comments, strings and test items do not count.
        ("src/p/b.rs", "pub struct B; pub struct B2;\n// super::e::E\nfn h() { let s = \"super::e::E\"; crate::p::d::D::new(); }\n#[cfg(test)]\nmod tests { use super::super::e::E; }"),
        ("src/p/c.rs", "pub fn g() {}"),
        // d → a, closing a → b → d → a.
        ("src/p/d.rs", "pub struct D; impl D { fn new() -> super::a::A { super::a::A } }"),
        ("src/p/e.rs", "pub struct E;"),
    ]
    .into_iter()
    .map(|(f, t)| (f.to_string(), (module_of(Path::new(f.strip_prefix("src/").unwrap())), t.to_string())))
    .collect();
    let graph = file_graph(&files);
    let deps = |f: &str| graph[f].iter().map(String::as_str).collect::<Vec<_>>();
    assert_eq!(deps("src/p/a.rs"), ["src/p/b.rs", "src/p/c.rs"]);
    assert_eq!(deps("src/p/b.rs"), ["src/p/d.rs"]);
    assert_eq!(deps("src/p/d.rs"), ["src/p/a.rs"]);
    assert_eq!(deps("src/p/mod.rs"), ["src/p/a.rs"]);
    assert_eq!(
        find_cycle(&graph),
        Some(
            ["src/p/a.rs", "src/p/b.rs", "src/p/d.rs", "src/p/a.rs"]
                .map(String::from)
                .to_vec()
        )
    );
}

/// Lines a file under `src/` may have unless `ARCHITECTURE.md` lists it under "Long
/// files" with its reason.
const MAX_LINES: usize = 700;

/// Lines no file under `src/` may have, listed or not.
const HARD_MAX_LINES: usize = 900;

#[test]
fn long_files_are_listed_in_architecture_md() {
    let text = architecture();
    let section = text
        .split("## Long files")
        .nth(1)
        .expect("ARCHITECTURE.md has a section \"Long files\"");
    let section = section.split("\n## ").next().unwrap();
    let listed: BTreeSet<String> = named_paths(section).into_iter().collect();
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    for f in files {
        let n = std::fs::read_to_string(&f).unwrap().lines().count();
        let rel = f
            .strip_prefix(root())
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        assert!(
            n <= HARD_MAX_LINES,
            "{rel} has {n} lines (more than {HARD_MAX_LINES}, listed or not): split it"
        );
        assert!(
            n <= MAX_LINES || listed.contains(&rel),
            "{rel} has {n} lines (more than {MAX_LINES}): split it, or list it under \"Long files\" in ARCHITECTURE.md with the reason"
        );
    }
}

#[test]
fn the_scenario_imports_only_the_error_type() {
    let graph = import_graph();
    let deps: Vec<&String> = graph["scenario"].iter().collect();
    assert_eq!(
        deps,
        ["error"],
        "src/scenario/ is data: it must not load volumes"
    );
}

// ---------------------------------------------------------------------------------
// File-level imports: no two files under `src/` may name each other in a cycle.

/// `text` with comments removed and the contents of string and character literals
/// blanked (newlines kept), so that braces and paths in them do not count.
fn code_only(text: &str) -> String {
    let c: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < c.len() {
        let at = |k: usize| c.get(k).copied().unwrap_or('\0');
        if c[i] == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if c[i] == '/' && at(i + 1) == '*' {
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
                        out.push('\n');
                    }
                    i += 1;
                }
            }
        } else if c[i] == 'r'
            && (at(i + 1) == '"' || (at(i + 1) == '#' && (at(i + 2) == '"' || at(i + 2) == '#')))
            && !(i > 0 && (c[i - 1].is_alphanumeric() || c[i - 1] == '_'))
        {
            // A raw string r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while at(j) == '#' {
                hashes += 1;
                j += 1;
            }
            j += 1;
            out.push_str("\"\"");
            while j < c.len() {
                if c[j] == '"' && (0..hashes).all(|h| at(j + 1 + h) == '#') {
                    j += 1 + hashes;
                    break;
                }
                if c[j] == '\n' {
                    out.push('\n');
                }
                j += 1;
            }
            i = j;
        } else if c[i] == '"' {
            i += 1;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    i += 1;
                }
                if at(i) == '\n' {
                    out.push('\n');
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else if c[i] == '\'' && (at(i + 1) == '\\' || at(i + 2) == '\'') {
            // A character literal ('x', '\n', '\u{..}'); else a lifetime.
            i += 1;
            while i < c.len() && c[i] != '\'' {
                if c[i] == '\\' {
                    i += 1;
                }
                i += 1;
            }
            i += 1;
            out.push_str("' '");
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

/// The tokens of comment-free code: identifiers, `::` and single punctuation
/// characters.
fn tokens(code: &str) -> Vec<String> {
    let c: Vec<char> = code.chars().collect();
    let mut t = Vec::new();
    let mut i = 0;
    while i < c.len() {
        if c[i].is_alphanumeric() || c[i] == '_' {
            let s = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            t.push(c[s..i].iter().collect());
        } else if c[i] == ':' && c.get(i + 1) == Some(&':') {
            t.push("::".into());
            i += 2;
        } else {
            if !c[i].is_whitespace() {
                t.push(c[i].to_string());
            }
            i += 1;
        }
    }
    t
}

/// `toks` without the items under `#[cfg(test)]` (test modules and test helpers).
fn without_test_items(toks: Vec<String>) -> Vec<String> {
    let mut out = Vec::new();
    let mut i = 0;
    let is = |toks: &[String], i: usize, s: &[&str]| {
        s.iter()
            .enumerate()
            .all(|(k, s)| toks.get(i + k).is_some_and(|t| t == s))
    };
    while i < toks.len() {
        if is(&toks, i, &["#", "[", "cfg", "(", "test", ")", "]"]) {
            i += 7;
            // Skip to the item's end: its `;`, or its closing brace.
            let mut depth = 0i32;
            while i < toks.len() {
                match toks[i].as_str() {
                    "{" => depth += 1,
                    "}" => {
                        depth -= 1;
                        if depth == 0 {
                            i += 1;
                            break;
                        }
                    }
                    ";" if depth == 0 => {
                        i += 1;
                        break;
                    }
                    _ => {}
                }
                i += 1;
            }
        } else {
            out.push(toks[i].clone());
            i += 1;
        }
    }
    out
}

/// A module: its crate (`lib` or `bin`) and path from the crate root.
type Module = (String, Vec<String>);

/// The module a file under `src/` is (`rel` relative to `src/`).
fn module_of(rel: &Path) -> Module {
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs").to_string();
    let krate = if parts.first().is_some_and(|p| p == "cli") || stem == "main" && parts.is_empty() {
        "bin"
    } else {
        "lib"
    };
    if !matches!(stem.as_str(), "mod" | "lib" | "main") {
        parts.push(stem);
    }
    (krate.to_string(), parts)
}

/// Expands the use tree starting at `toks[*i]` (after `use`) into full paths of
/// segments with their alias (`as`, else the last segment; `self` the prefix's last).
fn use_paths(
    toks: &[String],
    i: &mut usize,
    prefix: &[String],
    out: &mut Vec<(Vec<String>, String)>,
) {
    let mut path = prefix.to_vec();
    while *i < toks.len() {
        let t = toks[*i].as_str();
        match t {
            "{" => {
                *i += 1;
                loop {
                    use_paths(toks, i, &path, out);
                    match toks.get(*i).map(String::as_str) {
                        Some(",") => {
                            *i += 1;
                            if toks.get(*i).is_some_and(|t| t == "}") {
                                *i += 1;
                                return;
                            }
                        }
                        Some("}") => {
                            *i += 1;
                            return;
                        }
                        _ => return,
                    }
                }
            }
            "::" => *i += 1,
            "*" => {
                *i += 1;
                out.push((path.clone(), String::new()));
                return;
            }
            "self" if !path.is_empty() => {
                *i += 1;
                let alias = path.last().cloned().unwrap_or_default();
                let alias = if toks.get(*i).is_some_and(|t| t == "as") {
                    *i += 2;
                    toks[*i - 1].clone()
                } else {
                    alias
                };
                out.push((path.clone(), alias));
                return;
            }
            "," | "}" | ";" => {
                if path.len() > prefix.len() {
                    let alias = path.last().cloned().unwrap_or_default();
                    out.push((path.clone(), alias));
                }
                return;
            }
            "as" => {
                let alias = toks.get(*i + 1).cloned().unwrap_or_default();
                *i += 2;
                out.push((path.clone(), alias));
                return;
            }
            _ => {
                path.push(t.to_string());
                *i += 1;
            }
        }
    }
}

/// The file-level import graph of a crate's files: `files` maps each file (a name such as
/// `src/planner/map.rs`) to its module and source text. A file depends on another when
/// its code (comments and `#[cfg(test)]` items aside) names a path into it, by
/// `crate::`, `super::`, `self::`, `needleplan::`, a child module or an imported module
/// (`use super::{x::A, y}`, `use crate::a::{self}` then `a::b::C`, …). A path is
/// followed through modules as far as they go; a file naming its own ancestor module
/// (`super::World` in a child of `mod.rs`) is not an edge: the parent declares and
/// re-exports its children, so that is the usual shape of a Rust module, not a cycle.
fn file_graph(files: &BTreeMap<String, (Module, String)>) -> BTreeMap<String, BTreeSet<String>> {
    let by_module: BTreeMap<&Module, &String> = files.iter().map(|(f, (m, _))| (m, f)).collect();
    let is_module = |m: &Module| by_module.contains_key(m);
    let mut graph = BTreeMap::new();
    for (file, (me, text)) in files {
        let toks = without_test_items(tokens(&code_only(text)));
        // Resolves a path's leading segment to a module; `None` for an external crate,
        // a type or a local name.
        let start = |seg: &str, aliases: &BTreeMap<String, Module>| -> Option<(Module, usize)> {
            match seg {
                "crate" => Some(((me.0.clone(), vec![]), 1)),
                "needleplan" => Some((("lib".to_string(), vec![]), 1)),
                "self" => Some((me.clone(), 1)),
                "super" => {
                    let mut p = me.1.clone();
                    p.pop();
                    Some(((me.0.clone(), p), 1))
                }
                _ => {
                    let mut child = me.clone();
                    child.1.push(seg.to_string());
                    if is_module(&child) {
                        Some((child, 1))
                    } else {
                        aliases.get(seg).map(|m| (m.clone(), 1))
                    }
                }
            }
        };
        // The module a path leads into, as far as its segments are modules, and whether
        // all of them are (a path to a module, not to an item).
        let resolve =
            |path: &[String], aliases: &BTreeMap<String, Module>| -> Option<(Module, bool)> {
                let (mut m, mut k) = start(path.first()?, aliases)?;
                while k < path.len() {
                    if path[k] == "super" {
                        m.1.pop();
                    } else {
                        let mut next = m.clone();
                        next.1.push(path[k].clone());
                        if !is_module(&next) {
                            return Some((m, false));
                        }
                        m = next;
                    }
                    k += 1;
                }
                Some((m, true))
            };
        // The uses first (their aliases serve the whole file), then every other path.
        let mut aliases: BTreeMap<String, Module> = BTreeMap::new();
        let mut named: Vec<Module> = Vec::new();
        let mut in_use = vec![false; toks.len()];
        for pass in 0..2 {
            let mut i = 0;
            while i < toks.len() {
                if toks[i] == "use" {
                    let s = i;
                    i += 1;
                    let mut paths = Vec::new();
                    use_paths(&toks, &mut i, &[], &mut paths);
                    while i < toks.len() && toks[i] != ";" {
                        i += 1;
                    }
                    in_use[s..i.min(toks.len())]
                        .iter_mut()
                        .for_each(|x| *x = true);
                    for (p, alias) in paths {
                        if let Some((m, whole)) = resolve(&p, &aliases) {
                            if whole && !alias.is_empty() {
                                aliases.insert(alias, m.clone());
                            }
                            if pass == 1 {
                                named.push(m);
                            }
                        }
                    }
                }
                i += 1;
            }
        }
        // Paths outside uses: runs of `a::b::c` not preceded by `::`.
        let mut i = 0;
        while i < toks.len() {
            let starts = !in_use[i]
                && toks[i]
                    .chars()
                    .next()
                    .is_some_and(|c| c.is_alphabetic() || c == '_')
                && toks.get(i + 1).is_some_and(|t| t == "::")
                && (i == 0 || toks[i - 1] != "::");
            if starts {
                let mut path = vec![toks[i].clone()];
                let mut j = i + 1;
                while toks.get(j).is_some_and(|t| t == "::")
                    && toks.get(j + 1).is_some_and(|t| {
                        t.chars()
                            .next()
                            .is_some_and(|c| c.is_alphabetic() || c == '_')
                    })
                {
                    path.push(toks[j + 1].clone());
                    j += 2;
                }
                if let Some((m, _)) = resolve(&path, &aliases) {
                    named.push(m);
                }
                i = j;
            } else {
                i += 1;
            }
        }
        let deps: &mut BTreeSet<String> = graph.entry(file.clone()).or_default();
        for m in named {
            let ancestor = m.0 == me.0 && m.1.len() < me.1.len() && me.1.starts_with(&m.1);
            if ancestor || &m == me {
                continue;
            }
            if let Some(f) = by_module.get(&m) {
                deps.insert((*f).clone());
            }
        }
    }
    graph
}

/// The files under `src/`, each with its module and text.
fn src_files() -> BTreeMap<String, (Module, String)> {
    let src = root().join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files
        .into_iter()
        .map(|f| {
            let rel = f.strip_prefix(&src).unwrap();
            let name = format!("src/{}", rel.to_string_lossy().replace('\\', "/"));
            (name, (module_of(rel), std::fs::read_to_string(&f).unwrap()))
        })
        .collect()
}
