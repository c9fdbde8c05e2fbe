//! Unit tests of the scenario's parsing (`src/scenario/mod.rs`).

use super::*;

#[test]
fn default_round_trips_through_toml() {
    let d = Scenario::default();
    let back = Scenario::from_toml(&d.to_toml(), Path::new(".")).unwrap();
    assert_eq!(back, d);
}

#[test]
fn minimal_scenario_takes_defaults() {
    let s = Scenario::from_toml("[volume]\npath = \"x.nii.gz\"\n", Path::new("/a")).unwrap();
    assert_eq!(s.volume.path, "x.nii.gz");
    assert_eq!(s.resolve(&s.volume.path), PathBuf::from("/a/x.nii.gz"));
    assert_eq!(s.cost, CostParams::default());
}

#[test]
fn unknown_key_is_an_error_naming_it() {
    let e = Scenario::from_toml("[cost]\nfoo = 1\n", Path::new(".")).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("foo"), "{m}");
    assert!(!m.contains('\n'), "{m}");
}

#[test]
fn presets_map_their_labels_and_every_list_is_overridable() {
    let fs = Scenario::from_toml(
        "[labels]\npreset = \"freesurfer-aseg\"\n[target]\nlabel = 10\n",
        Path::new("."),
    )
    .unwrap();
    assert_eq!(fs.labels.outside, vec![0]);
    assert_eq!(fs.labels.no_entry, vec![24]);
    assert_eq!(fs.labels.obstacles.len(), 1);
    assert_eq!(fs.labels.obstacles[0].name, "ventricles");
    assert_eq!(
        fs.labels.obstacles[0].labels,
        vec![4, 5, 14, 15, 43, 44, 72]
    );
    // A resolved scenario prints every list and the preset, and reads back equal.
    let back = Scenario::from_toml(&fs.to_toml(), Path::new(".")).unwrap();
    assert_eq!(back, fs);
    // "mni-dbs" is today's default roles.
    let mni = Scenario::from_toml("[labels]\npreset = \"mni-dbs\"\n", Path::new(".")).unwrap();
    assert_eq!(
        Labels {
            preset: None,
            ..mni.labels.clone()
        },
        Labels::default()
    );
    // Each list beside a preset replaces the preset's.
    let o = Scenario::from_toml(
        "[labels]\npreset = \"freesurfer-aseg\"\noutside = [0, 7]\nno_entry = []\n\
         obstacles = [{ name = \"vessels\", labels = [30, 62] }, \
         { name = \"ventricles\", labels = [4, 43] }]\n[target]\nlabel = 10\n",
        Path::new("."),
    )
    .unwrap();
    assert_eq!(o.labels.outside, vec![0, 7]);
    assert!(o.labels.no_entry.is_empty());
    assert_eq!(o.labels.obstacles[0].labels, vec![30, 62]);
    assert_eq!(o.labels.obstacles[1].labels, vec![4, 43]);
    // With the default target label 4 (a ventricle in aseg) the file is refused.
    let m = Scenario::from_toml("[labels]\npreset = \"freesurfer-aseg\"\n", Path::new("."))
        .unwrap_err()
        .to_string();
    assert!(m.contains("target label 4 is an obstacle"), "{m}");
}

#[test]
fn an_unknown_preset_is_one_line_naming_it() {
    let m = Scenario::from_toml("[labels]\npreset = \"aseg\"\n", Path::new("."))
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("\"aseg\"") && m.contains("freesurfer-aseg"),
        "{m}"
    );
    assert!(!m.contains('\n'), "{m}");
    let m = Scenario::from_toml("[labels]\nobstacle = []\n", Path::new("."))
        .unwrap_err()
        .to_string();
    assert!(m.contains("obstacle"), "{m}");
}

#[test]
fn absurd_parameters_are_refused() {
    for (t, key) in [
        ("[needle]\nkappa_max = 0.0\n", "kappa_max"),
        ("[needle]\nkappa_max = -1.0\n", "kappa_max"),
        ("[cost]\nr_c = 30.0\n", "r_c"),
        ("[planner]\niterations = 0\n", "iterations"),
        ("[planner]\neta = nan\n", "eta"),
    ] {
        let m = Scenario::from_toml(t, Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(m.contains(key), "{t}: {m}");
    }
}
