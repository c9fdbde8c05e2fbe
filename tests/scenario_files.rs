//! Scenario tests against volumes: labels missing from the volume, unknown keys, the
//! default's TOML round trip, and every shipped file in `scenarios/`.

use std::path::{Path, PathBuf};

use needleplan::Scenario;

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")
}

#[test]
fn a_target_label_absent_from_the_volume_is_named() {
    let s = Scenario::from_toml("[target]\nlabel = 9\n", Path::new(".")).unwrap();
    let m = s.load_volume().unwrap_err().to_string();
    assert!(m.contains("label 9") && m.contains("phantom"), "{m}");
    assert!(!m.contains('\n'), "{m}");
}

#[test]
fn an_obstacle_label_absent_from_the_volume_is_named() {
    let text = "[labels]\nobstacles = [{ name = \"vessels\", labels = [3] }, { name = \"nerves\", labels = [42] }]\n";
    let s = Scenario::from_toml(text, Path::new(".")).unwrap();
    let m = s.load_volume().unwrap_err().to_string();
    assert!(m.contains("nerves") && m.contains("42"), "{m}");
    // The same scenario with only labels the phantom has loads.
    let ok = "[labels]\nobstacles = [{ name = \"vessels\", labels = [3] }, { name = \"ventricles\", labels = [2] }]\n";
    let vol = Scenario::from_toml(ok, Path::new("."))
        .unwrap()
        .load_volume()
        .unwrap();
    assert!(vol.count(4) > 0);
}

#[test]
fn unknown_keys_are_named() {
    for (text, key) in [
        ("colour = 1\n", "colour"),
        ("[volume]\npaht = \"x.nii\"\n", "paht"),
        ("[target]\nlabel = 4\nsidee = \"left\"\n", "sidee"),
        ("[planner]\niterationz = 5\n", "iterationz"),
        ("[bogus]\nx = 1\n", "bogus"),
    ] {
        let m = Scenario::from_toml(text, Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(m.contains(key), "{text}: {m}");
        assert!(!m.contains('\n'), "{m}");
    }
}

#[test]
fn the_default_round_trips_through_toml() {
    let d = Scenario::default();
    let text = d.to_toml();
    let back = Scenario::from_toml(&text, Path::new(".")).unwrap();
    assert_eq!(back, d);
    // And the default really is the phantom scenario shipped in scenarios/.
    let shipped = Scenario::load(&scenarios_dir().join("phantom-stn-left.toml")).unwrap();
    assert_eq!(shipped.volume, d.volume);
    assert_eq!(shipped.target, d.target);
}

#[test]
fn every_shipped_scenario_parses_and_its_volume_loads() {
    let mut n = 0;
    let mut entries: Vec<_> = std::fs::read_dir(scenarios_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    entries.sort();
    for path in entries {
        let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        n += 1;
        if s.uses_phantom() {
            let vol = s
                .load_volume()
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(vol.count(s.target.label) > 0);
            continue;
        }
        let mut s = s;
        if !s.resolve(&s.volume.path).exists() {
            // The files name the data as `../../shared/...` from scenarios/, i.e. a
            // `shared/` folder beside the crate (CI). In a worktree at /work/wt/X the
            // data sit one level higher: resolve from the crate root instead.
            s.base_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        }
        let vol_path = s.resolve(&s.volume.path);
        if !vol_path.exists() {
            eprintln!(
                "skipping the volume of {}: {} not found (the mni-dbs data live beside the crate)",
                path.display(),
                vol_path.display()
            );
            continue;
        }
        let vol = s
            .load_volume()
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(vol.count(s.target.label) > 0, "{}", path.display());
    }
    assert!(n >= 4, "only {n} scenarios found");
}
