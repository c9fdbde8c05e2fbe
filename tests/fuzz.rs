//! Bounded fuzzing (proptest-driven) of the two parsers that read user files: the
//! NIfTI reader and the scenario parser. Every input must give `Ok` or a one-line
//! `Err`, never a panic or a runaway allocation. Case counts are fixed so CI time is
//! bounded; `NEEDLEPLAN_FUZZ_CASES` raises them for a longer local run.

use std::path::Path;

use glam::DVec3;
use needleplan::volume::{nifti_io, Grid, Volume};
use needleplan::Scenario;
use proptest::prelude::*;

fn cases(default: u32) -> u32 {
    std::env::var("NEEDLEPLAN_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A valid little NIfTI file (uncompressed) to mutate.
fn seed_file() -> Vec<u8> {
    let grid = Grid::axis_aligned(
        [5, 4, 3],
        DVec3::new(1.0, 2.0, 3.0),
        DVec3::new(-2.0, 3.0, 1.0),
    );
    let data: Vec<u32> = (0..grid.len() as u32).map(|i| i % 7).collect();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("seed.nii");
    nifti_io::write_labels(&p, &Volume { grid, data }).unwrap();
    std::fs::read(p).unwrap()
}

fn check_reader(bytes: &[u8], gz: bool) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(if gz { "f.nii.gz" } else { "f.nii" });
    std::fs::write(&p, bytes).unwrap();
    for r in [
        nifti_io::read_labels(&p).map(|_| ()),
        nifti_io::read_float(&p).map(|_| ()),
    ] {
        if let Err(e) = r {
            let m = e.to_string();
            assert!(!m.contains('\n'), "multi-line error: {m}");
            assert!(m.contains("f.nii"), "error does not name the file: {m}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(1500), ..ProptestConfig::default() })]

    /// Random byte edits anywhere in a valid file (header fields included).
    #[test]
    fn nifti_reader_survives_mutations(edits in prop::collection::vec((0usize..400, any::<u8>()), 1..12),
                                       cut in prop::option::of(0usize..420)) {
        let mut b = seed_file();
        for (pos, val) in edits {
            if pos < b.len() { b[pos] = val; }
        }
        if let Some(c) = cut { b.truncate(c.min(b.len())); }
        check_reader(&b, false);
    }

    /// Header fields that decide allocation and layout, set to hostile values.
    #[test]
    fn nifti_reader_survives_hostile_headers(dims in prop::array::uniform8(any::<i16>()),
                                             datatype in any::<i16>(), bitpix in any::<i16>(),
                                             vox_offset in any::<f32>(),
                                             pixdim in prop::array::uniform4(any::<f32>())) {
        let mut b = seed_file();
        for (i, d) in dims.iter().enumerate() { b[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes()); }
        b[70..72].copy_from_slice(&datatype.to_le_bytes());
        b[72..74].copy_from_slice(&bitpix.to_le_bytes());
        for (i, p) in pixdim.iter().enumerate() { b[76 + 4 * i..80 + 4 * i].copy_from_slice(&p.to_le_bytes()); }
        b[108..112].copy_from_slice(&vox_offset.to_le_bytes());
        // sform off, so the pixdim path is taken half of the time
        if datatype % 2 == 0 { b[254..256].copy_from_slice(&0i16.to_le_bytes()); b[252..254].copy_from_slice(&0i16.to_le_bytes()); }
        check_reader(&b, false);
    }

    /// Compressed garbage and compressed truncations.
    #[test]
    fn nifti_reader_survives_bad_gzip(junk in prop::collection::vec(any::<u8>(), 0..300), cut in 0usize..200) {
        let mut gz = vec![0x1f, 0x8b];
        gz.extend(junk);
        check_reader(&gz, true);
        use std::io::Write;
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        enc.write_all(&seed_file()).unwrap();
        let mut z = enc.finish().unwrap();
        z.truncate(cut.min(z.len()));
        check_reader(&z, true);
    }
}

/// Scenario text built from real keys with random values, plus random junk keys.
fn scenario_text() -> impl Strategy<Value = String> {
    let value = prop_oneof![
        any::<i64>().prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| if v.is_finite() {
            format!("{v:?}")
        } else {
            "nan".into()
        }),
        Just("\"phantom\"".to_string()),
        Just("\"left\"".to_string()),
        Just("true".to_string()),
        Just("[1, 2]".to_string()),
        Just("[]".to_string()),
        Just("{ min_mm = 1.0, max_mm = 0.5 }".to_string()),
        "[a-z]{0,6}".prop_map(|s| format!("\"{s}\"")),
    ];
    let key = prop_oneof![
        Just(("needle", "kappa_max")),
        Just(("cost", "a1")),
        Just(("cost", "a2")),
        Just(("cost", "r_c")),
        Just(("cost", "epsilon_d")),
        Just(("cost", "element_spacing_vox")),
        Just(("planner", "iterations")),
        Just(("planner", "eta")),
        Just(("planner", "w_d")),
        Just(("planner", "goal_bias")),
        Just(("planner", "gamma")),
        Just(("target", "label")),
        Just(("target", "side")),
        Just(("target", "shell")),
        Just(("entry", "stride")),
        Just(("entry", "heading")),
        Just(("entry", "cone_samples")),
        Just(("volume", "path")),
        Just(("volume", "phantom_resolution_mm")),
        Just(("labels", "outside")),
        Just(("labels", "bogus")),
    ];
    prop::collection::vec((key, value), 0..8).prop_map(|kv| {
        let mut s = String::new();
        for ((table, k), v) in kv {
            s.push_str(&format!("[{table}]\n{k} = {v}\n"));
        }
        s
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(3000), ..ProptestConfig::default() })]

    #[test]
    fn scenario_parser_never_panics(text in scenario_text()) {
        match Scenario::from_toml(&text, Path::new(".")) {
            Ok(s) => {
                // Whatever parses must also validate and print back to itself.
                prop_assert!(s.validate().is_ok());
                let back = Scenario::from_toml(&s.to_toml(), Path::new(".")).unwrap();
                prop_assert_eq!(back, s);
            }
            Err(e) => prop_assert!(!e.to_string().contains('\n'), "multi-line error: {}", e),
        }
    }

    #[test]
    fn scenario_parser_survives_arbitrary_text(text in "\\PC{0,200}") {
        if let Err(e) = Scenario::from_toml(&text, Path::new(".")) {
            prop_assert!(!e.to_string().contains('\n'));
        }
    }
}
