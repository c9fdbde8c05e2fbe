//! Every WGSL file in `shaders/` parses and validates with naga (no GPU needed). The
//! directory is globbed, so shaders added later are covered too.

use std::path::Path;

#[test]
fn all_shaders_parse_and_validate() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("shaders/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no .wgsl files in {}", dir.display());
    let mut failures = Vec::new();
    for path in &files {
        let src = std::fs::read_to_string(path).expect("readable shader");
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        // A helper file without entry points (common.wgsl) is validated as a module too.
        match naga::front::wgsl::parse_str(&src) {
            Err(e) => failures.push(format!("{name}: parse: {}", e.emit_to_string(&src))),
            Ok(module) => {
                let mut v = naga::valid::Validator::new(
                    naga::valid::ValidationFlags::all(),
                    naga::valid::Capabilities::default(),
                );
                if let Err(e) = v.validate(&module) {
                    failures.push(format!("{name}: validate: {}", e.emit_to_string(&src)));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
