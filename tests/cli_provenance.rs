//! Outputs a user can trust and find (issue 14): each scenario's runs land in their own
//! folder `output/<scenario name>/`, and `figures` refuses a sweep made from another
//! scenario than the one it is given, naming both.

mod cli_common;

use cli_common::{expect_error, run_in, stderr, Fixture};

/// A quick scenario named `name` on the fixture's phantom (coarse entries, few iterations).
fn quick(fx: &Fixture, name: &str, seed: u64) -> String {
    fx.default_scenario(&format!("{name}.toml"), "vol.nii", |t| {
        t.replace("name = \"phantom-stn-left\"", &format!("name = \"{name}\""))
            .replace("stride = 1", "stride = 3")
            .replace("iterations = 1000", "iterations = 60")
            .replace("seed = 0", &format!("seed = {seed}"))
    })
}

#[test]
fn sweeps_of_two_scenarios_land_in_their_own_folders_and_figures_refuse_a_mismatch() {
    let fx = Fixture::new();
    let a = quick(&fx, "quick-a", 3);
    let b = quick(&fx, "quick-b", 4);
    for s in [&a, &b] {
        let o = run_in(
            fx.path(),
            &["sweep", "-s", s, "--backend", "cpu", "--no-figures"],
            &[],
        );
        assert!(o.status.success(), "sweep failed:\n{}", stderr(&o));
    }
    let da = fx.p("output/quick-a");
    let db = fx.p("output/quick-b");
    for d in [&da, &db] {
        assert!(
            d.join("results.json").is_file(),
            "{} has no results",
            d.display()
        );
    }
    let ma = std::fs::read_to_string(da.join("manifest.json")).unwrap();
    let mb = std::fs::read_to_string(db.join("manifest.json")).unwrap();
    assert!(ma.contains("\"scenario_name\": \"quick-a\""), "{ma}");
    assert!(mb.contains("\"scenario_name\": \"quick-b\""), "{mb}");
    assert!(!fx.p("output/results.json").exists());

    // The case: figures of scenario B drawn from A's sweep.
    let figs = fx.p("figs");
    let o = run_in(
        fx.path(),
        &[
            "figures",
            "-s",
            &b,
            "--from",
            &da.display().to_string(),
            "--out",
            &figs.display().to_string(),
        ],
        &[],
    );
    expect_error(&o, &["quick-a", "quick-b"]);
    assert!(!figs.exists(), "a refused figures run created its --out");

    // The same scenario passes the check (before any drawing, so an --entry that does
    // not exist is the next error, not the provenance one).
    let o = run_in(
        fx.path(),
        &[
            "figures", "-s", &a, "--entry", "999999", "--size", "160x120",
        ],
        &[],
    );
    let line = expect_error(&o, &["999999"]);
    assert!(!line.contains("quick-b"), "{line}");
}

#[test]
fn a_sweep_with_overridden_iterations_still_matches_its_scenario() {
    let fx = Fixture::new();
    let a = quick(&fx, "quick-a", 3);
    let o = run_in(
        fx.path(),
        &[
            "sweep",
            "-s",
            &a,
            "--backend",
            "cpu",
            "--no-figures",
            "--iterations",
            "40",
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // An edited scenario file with the same name is another scenario.
    let edited = fx.default_scenario("quick-a-edited.toml", "vol.nii", |t| {
        t.replace("name = \"phantom-stn-left\"", "name = \"quick-a\"")
            .replace("stride = 1", "stride = 3")
            .replace("iterations = 1000", "iterations = 60")
            .replace("seed = 0", "seed = 3")
            .replace("r_c = 2.0", "r_c = 2.5")
    });
    let o = run_in(
        fx.path(),
        &["figures", "-s", &edited, "--entry", "999999"],
        &[],
    );
    expect_error(&o, &["quick-a", "different settings"]);
    let o = run_in(fx.path(), &["figures", "-s", &a, "--entry", "999999"], &[]);
    expect_error(&o, &["--entry 999999"]);
}

#[test]
fn fields_and_plan_default_to_subfolders_of_the_scenario_folder() {
    let fx = Fixture::new();
    let a = quick(&fx, "quick-a", 3);
    let o = run_in(fx.path(), &["fields", "-s", &a, "--backend", "cpu"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(fx.p("output/quick-a/fields/sulcal_depth.nii.gz").is_file());
    assert!(fx.p("output/quick-a/fields/manifest.json").is_file());
    let o = run_in(
        fx.path(),
        &["plan", "-s", &a, "--entry=-60,-10,30", "--iterations", "20"],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(fx.p("output/quick-a/plan/path.json").is_file());
}
