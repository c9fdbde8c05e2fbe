//! Tests write only under temporary folders (issue 14): runs the figure tests (the
//! `render` test binary that `cargo test` built beside this one) and checks that the
//! project's `output/` folder, where users keep their results, is exactly as before.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// Every file under `dir`, with its size and modification time.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, (u64, Option<SystemTime>)> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            let Ok(md) = e.metadata() else { continue };
            if md.is_dir() {
                stack.push(p.clone());
            }
            out.insert(p, (md.len(), md.modified().ok()));
        }
    }
    out
}

/// The newest `render-<hash>` test executable in this binary's folder.
fn render_test_binary() -> PathBuf {
    let me = std::env::current_exe().expect("own path");
    let dir = me.parent().expect("deps folder");
    std::fs::read_dir(dir)
        .expect("deps folder readable")
        .flatten()
        .filter(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.strip_prefix("render-")
                .is_some_and(|h| h.len() == 16 && h.chars().all(|c| c.is_ascii_hexdigit()))
        })
        .max_by_key(|e| e.metadata().and_then(|m| m.modified()).ok())
        .map(|e| e.path())
        .expect("cargo test builds the render test binary beside this one")
}

#[test]
fn figure_tests_leave_output_unchanged() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let output = root.join("output");
    let before = snapshot(&output);
    let bin = render_test_binary();
    let o = std::process::Command::new(&bin)
        .current_dir(root)
        .env_remove("NEEDLEPLAN_UPDATE_GOLDEN")
        .arg("--test-threads=2")
        .output()
        .expect("the render tests run");
    assert!(
        o.status.success(),
        "{} failed:\n{}",
        bin.display(),
        String::from_utf8_lossy(&o.stdout)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("test result: ok") && !stdout.contains(" 0 passed"),
        "no figure tests ran:\n{stdout}"
    );
    let after = snapshot(&output);
    let changed: Vec<String> = after
        .iter()
        .filter(|(p, v)| before.get(*p) != Some(*v))
        .map(|(p, _)| p.display().to_string())
        .chain(
            before
                .keys()
                .filter(|p| !after.contains_key(*p))
                .map(|p| format!("{} (removed)", p.display())),
        )
        .collect();
    assert!(
        changed.is_empty(),
        "the figure tests changed output/: {changed:?}"
    );
}
