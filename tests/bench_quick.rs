//! `needleplan bench --quick` as a smoke test of every stage (issue 7), and the
//! brute-force literal evaluator against exact point distances.

mod common;

use glam::DVec3;
use needleplan::cost::brute::BruteEvaluator;
use needleplan::volume::phantom;
use needleplan::Scenario;
use rand::{RngExt, SeedableRng};

#[test]
fn bench_quick_runs_every_stage_and_passes_its_checks() {
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("bench.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_needleplan"))
        .args(["bench", "--quick", "--json"])
        .arg(&json)
        .output()
        .expect("run needleplan");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "bench --quick failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json written")).expect("json");
    for stage in [
        "machine", "prepare", "edt", "edges", "planning", "sweep", "figures", "scaling",
    ] {
        assert!(
            v.get(stage).is_some_and(|s| !s.is_null()),
            "stage {stage} missing"
        );
        assert!(stdout.contains(stage), "table lacks {stage}");
    }
    assert_eq!(v["checks_passed"], true, "{}", v["failed_checks"]);
    // Its labels say what it measured: the targets are the full run's (other subsets,
    // budgets and sizes), so none is printed, and nothing speaks of an "issue".
    let stderr = String::from_utf8_lossy(&out.stderr);
    let json_text = std::fs::read_to_string(&json).unwrap();
    for (what, text) in [
        ("stdout", &*stdout),
        ("stderr", &*stderr),
        ("json", &*json_text),
    ] {
        let issue: Vec<&str> = text
            .lines()
            .filter(|l| l.to_lowercase().contains("issue"))
            .collect();
        assert!(issue.is_empty(), "{what} mentions an issue: {issue:?}");
    }
    let targets: Vec<&str> = stdout
        .lines()
        .filter(|l| l.to_lowercase().contains("target"))
        .collect();
    assert!(targets.is_empty(), "--quick prints targets: {targets:?}");
    assert!(v["edges"]["target_speedup"].is_null());
    assert!(v["sweep"]["clearance"]["target_ratio"].is_null());
    // Under the map search, N is the RRT* fallback's budget, and the labels say so.
    assert!(
        stdout.contains("map search, RRT* fallback N = "),
        "{stdout}"
    );
    assert_eq!(v["edges"]["check_brute"]["passed"], true);
    assert!(v["edges"]["edges"].as_u64().unwrap_or(0) > 0);
    assert!(
        v["edges"]["brute_1thread"]["edges_per_s"]
            .as_f64()
            .unwrap_or(0.0)
            > 0.0
    );
    assert!(v["sweep"]["cpu"]["entries_per_s"].as_f64().unwrap_or(0.0) > 0.0);
    assert_eq!(v["scaling"]["iterations"].as_array().map(Vec::len), Some(2));
    assert_eq!(v["scaling"]["grids"].as_array().map(Vec::len), Some(2));
    assert!(v["prepare"]["peak_rss_mib"].as_f64().unwrap_or(0.0) > 0.0);
    if std::env::var("NEEDLEPLAN_REQUIRE_GPU").is_ok_and(|x| x == "1") {
        assert!(!v["machine"]["adapter"].is_null(), "no adapter");
        assert_eq!(v["edges"]["gpu"]["passed"], true);
        assert!(v["figures"]["panel_s"].as_f64().is_some());
        assert!(v["sweep"]["gpu"]["entries_per_s"].as_f64().is_some());
    }
}

#[test]
fn brute_distance_equals_exact_distance_within_epsilon() {
    let scn = Scenario::default();
    let vol = phantom::generate(2.0);
    let brute = BruteEvaluator::new(&scn, &vol, &scn.cost).expect("brute");
    let eps = scn.cost.epsilon_d;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(17);
    let lo = vol.grid.world([0, 0, 0]);
    let hi = vol.grid.world([
        vol.grid.dims[0] - 1,
        vol.grid.dims[1] - 1,
        vol.grid.dims[2] - 1,
    ]);
    let mut near = 0;
    for (c, class) in scn.labels.obstacles.iter().enumerate() {
        let pts = common::centres(&vol.mask_of(&class.labels), &vol.grid);
        for _ in 0..200 {
            let t = DVec3::new(rng.random(), rng.random(), rng.random());
            let p = lo + (hi - lo) * t;
            let want = common::exact_dist(p, &pts).min(eps);
            let got = brute.distance(c, p);
            assert!(
                (got - want).abs() < 1e-9,
                "class {c} at {p}: {got} vs {want}"
            );
            near += usize::from(want < eps);
        }
    }
    assert!(near > 20, "too few samples within ε_d ({near})");
}
