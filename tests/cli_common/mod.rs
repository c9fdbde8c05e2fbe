//! Helpers for the tests that run the `needleplan` binary: running it, checking that a
//! failure is clean, and a scratch folder with a phantom volume and scenarios.
#![allow(dead_code, reason = "each test binary uses a subset of the helpers")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use needleplan::volume::{nifti_io, phantom};

pub const BIN: &str = env!("CARGO_BIN_EXE_needleplan");

/// Runs the binary with `args` in `cwd` (CPU backend unless the test says otherwise).
pub fn run_in(cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(BIN);
    c.args(args).current_dir(cwd).env_remove("RUST_LOG");
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // Mesa's Vulkan driver prints its own "error: XDG_RUNTIME_DIR is invalid" lines
        // when this is unset (headless CI); give it a private folder so that stderr
        // holds only what needleplan itself says.
        let xdg = std::env::temp_dir().join(format!("needleplan-xdg-{}", std::process::id()));
        std::fs::create_dir_all(&xdg).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&xdg, std::fs::Permissions::from_mode(0o700)).unwrap();
        c.env("XDG_RUNTIME_DIR", &xdg);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("the binary runs")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts a clean failure: non-zero exit, no panic, exactly one `error: ` line on
/// stderr, and that line mentions every one of `needles` (case-insensitive).
pub fn expect_error(o: &Output, needles: &[&str]) -> String {
    let err = stderr(o);
    assert!(
        !o.status.success(),
        "expected failure, got success; stderr:\n{err}"
    );
    assert!(!err.contains("panicked"), "panic:\n{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(
        lines.len(),
        1,
        "want exactly one error line, stderr:\n{err}"
    );
    let line = lines[0].to_lowercase();
    for n in needles {
        assert!(
            line.contains(&n.to_lowercase()),
            "error line does not name {n:?}: {}",
            lines[0]
        );
    }
    lines[0].to_string()
}

/// Asserts that no temporary (`partial`) file is left anywhere under `dir`.
pub fn no_partial(dir: &Path) {
    if !dir.is_dir() {
        return;
    }
    for e in std::fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().into_owned();
        assert!(
            !name.contains("partial"),
            "half-written file left: {}",
            e.path().display()
        );
        if e.path().is_dir() {
            no_partial(&e.path());
        }
    }
}

/// A scratch folder holding a 2 mm phantom as uncompressed `vol.nii`.
pub struct Fixture {
    pub dir: tempfile::TempDir,
}

impl Fixture {
    pub fn new() -> Fixture {
        let dir = tempfile::tempdir().unwrap();
        let vol = phantom::generate(2.0);
        nifti_io::write_labels(&dir.path().join("vol.nii"), &vol).unwrap();
        Fixture { dir }
    }
    pub fn path(&self) -> &Path {
        self.dir.path()
    }
    pub fn p(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    pub fn s(&self, name: &str) -> String {
        self.p(name).display().to_string()
    }
    /// Writes a copy of `vol.nii` patched by `f` as `name`.
    pub fn patched(&self, name: &str, f: impl FnOnce(&mut Vec<u8>)) -> String {
        let mut b = std::fs::read(self.p("vol.nii")).unwrap();
        f(&mut b);
        std::fs::write(self.p(name), &b).unwrap();
        self.s(name)
    }
    /// Writes a scenario `name` on `volume` (relative to the folder): `body` (top-level
    /// keys and sections) followed by the `[volume]` section; defaults for the rest.
    pub fn scenario(&self, name: &str, volume: &str, body: &str) -> String {
        let text = format!("name = \"bad\"\n{body}\n[volume]\npath = \"{volume}\"\n");
        std::fs::write(self.p(name), text).unwrap();
        self.s(name)
    }
    /// The default scenario's TOML on `volume` with `edit` applied to the text.
    pub fn default_scenario(
        &self,
        name: &str,
        volume: &str,
        edit: impl FnOnce(String) -> String,
    ) -> String {
        let o = run_in(self.path(), &["scenario", "--print-default"], &[]);
        assert!(o.status.success());
        let text = String::from_utf8(o.stdout)
            .unwrap()
            .replace("path = \"phantom\"", &format!("path = \"{volume}\""));
        std::fs::write(self.p(name), edit(text)).unwrap();
        self.s(name)
    }
}
