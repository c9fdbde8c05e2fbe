//! `ARCHITECTURE.md` must match the code (issue 24): every path it names in backticks
//! (`src/...`, `tests/...`, `shaders/...`, `benches/...`, `assets/...`) exists, every
//! module of `src/lib.rs` is named there, the library's top-level modules import each
//! other without a cycle (the layers it describes), and a file under `src/` longer than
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

#[test]
fn library_modules_import_each_other_without_a_cycle() {
    let graph = import_graph();
    assert!(graph.contains_key("sweep") && graph.contains_key("scenario"));
    // Depth-first search; a back edge closes a cycle, reported with its path.
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        stack.push(m.to_string());
        for d in &graph[m] {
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
            if let Some(c) = visit(m, &graph, &mut state, &mut Vec::new()) {
                panic!("import cycle among src/ modules: {}", c.join(" → "));
            }
        }
    }
}

/// Lines a file under `src/` may have unless `ARCHITECTURE.md` lists it under "Long
/// files" with its reason.
const MAX_LINES: usize = 700;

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
