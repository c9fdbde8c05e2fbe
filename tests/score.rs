//! `needleplan score` (issue 17): trajectories from 3D Slicer markups and CSV files are
//! scored with exact clearances (checked against brute force over every obstacle voxel
//! centre), exact-distance cost (checked against the literal evaluator), curvature and
//! target tests; the binary writes its three outputs and refuses bad files in one line.

mod cli_common;
mod common;

use glam::DVec3;
use needleplan::cost::brute::BruteEvaluator;
use needleplan::cost::EdgeQuery;
use needleplan::geometry::Arc;
use needleplan::score::{self, input, CoordinateSystem, Trajectory};

use cli_common::{expect_error, no_partial, run_in};
use common::{exact_dist, synthetic_scenario, synthetic_world};

/// Minimum over dense samples (every `step` mm) of the exact distance to `pts`.
fn sampled_clearance(points: &[DVec3], pts: &[DVec3], step: f64) -> f64 {
    let mut best = f64::INFINITY;
    for w in points.windows(2) {
        let l = (w[1] - w[0]).length();
        let n = (l / step).ceil() as usize;
        for i in 0..=n {
            let p = w[0] + (w[1] - w[0]) * (i as f64 / n as f64);
            best = best.min(exact_dist(p, pts));
        }
    }
    best
}

fn write(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn markups_and_csv_clearances_equal_brute_force() {
    let scn = synthetic_scenario();
    let (world, syn, pts) = synthetic_world(&scn);
    let classes = score::classes_from_labels(&scn, &syn.vol, &world.fields).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (e, t) = (syn.entry, syn.target);
    // The same trajectories in LPS markups and in a RAS CSV.
    let lps = |p: DVec3| format!("[{}, {}, {}]", -p.x, -p.y, p.z);
    let bend = DVec3::new(-22.0, -6.0, 20.0);
    let side = DVec3::new(-24.0, 10.0, 40.0);
    let mrk = format!(
        r#"{{"@schema": "x", "markups": [
          {{"type": "Line", "name": "straight", "coordinateSystem": "LPS", "coordinateUnits": "mm",
            "controlPoints": [{{"position": {}}}, {{"position": {}}}]}},
          {{"type": "Curve", "name": "bent", "coordinateSystem": "LPS",
            "controlPoints": [{{"position": {}}}, {{"position": {}}}, {{"position": {}}}]}},
          {{"type": "Line", "name": "side", "coordinateSystem": "RAS",
            "controlPoints": [{{"position": [{}, {}, {}]}}, {{"position": [{}, {}, {}]}}]}}
        ]}}"#,
        lps(e),
        lps(t),
        lps(e),
        lps(bend),
        lps(t),
        side.x,
        side.y,
        side.z,
        t.x,
        t.y,
        t.z
    );
    let csv = format!(
        "name,entry_x,entry_y,entry_z,target_x,target_y,target_z\nstraight,{},{},{},{},{},{}\nside,{},{},{},{},{},{}\n",
        e.x, e.y, e.z, t.x, t.y, t.z, side.x, side.y, side.z, t.x, t.y, t.z
    );
    let from_mrk = input::read_trajectories(
        &write(dir.path(), "p.mrk.json", &mrk),
        CoordinateSystem::Ras,
    )
    .unwrap();
    let from_csv =
        input::read_trajectories(&write(dir.path(), "p.csv", &csv), CoordinateSystem::Ras).unwrap();
    assert_eq!(from_mrk.len(), 3);
    for (a, b) in from_mrk[0].points.iter().zip(&from_csv[0].points) {
        assert!((*a - *b).length() < 1e-12, "LPS markups = RAS CSV");
    }
    let opts = score::ScoreOptions { seed: 0 };
    for trajs in [&from_mrk, &from_csv] {
        let scores = score::score(&world, &classes, trajs, &opts).unwrap();
        assert_eq!(scores.len(), trajs.len());
        for (s, tr) in scores.iter().zip(trajs.iter()) {
            for (c, cl) in s.given.clearance.iter().enumerate() {
                let cl = cl.expect("both classes have voxels");
                let brute = sampled_clearance(&tr.points, &pts[c], 0.002);
                // Exact minimum over the continuous path: never above a sample, and
                // within half a sample step of the best one.
                assert!(cl.distance <= brute + 1e-9, "{}: {cl:?} > {brute}", tr.name);
                assert!(
                    brute - cl.distance <= 0.001 + 1e-9,
                    "{}: {cl:?} vs {brute}",
                    tr.name
                );
                // Where: the point is at that distance from that obstacle voxel centre,
                // which is one of the class's.
                assert!(((cl.point - cl.site).length() - cl.distance).abs() < 1e-9);
                assert!(exact_dist(cl.site, &pts[c]) < 1e-9);
            }
            let l: f64 = tr.points.windows(2).map(|w| (w[1] - w[0]).length()).sum();
            assert!((s.given.length_mm - l).abs() < 1e-9);
            assert!(s.given.ends_in_target, "{}", tr.name);
            // Our path: clear, within κ_max, in the target, and its clearance exact.
            if let Some(o) = &s.ours {
                assert!(o.score.clear && o.score.within_kappa_max && o.score.ends_in_target);
                for (c, cl) in o.score.clearance.iter().enumerate() {
                    let cl = cl.unwrap();
                    let mut best = f64::INFINITY;
                    for a in &o.arcs {
                        for p in a.sample(0.002) {
                            best = best.min(exact_dist(p, &pts[c]));
                        }
                    }
                    assert!(cl.distance <= best + 1e-9 && best - cl.distance <= 0.001 + 1e-9);
                }
            }
        }
        // The straight entry→target line passes through the ventricle blob.
        assert!(!scores[0].given.clear);
        assert_eq!(scores[0].given.max_curvature, 0.0);
    }
    let bent = &score::score(&world, &classes, &from_mrk[1..2], &opts).unwrap()[0];
    assert!(bent.given.max_curvature > 0.0);
}

#[test]
fn cost_equals_the_literal_evaluator() {
    let scn = synthetic_scenario();
    let (world, syn, _) = synthetic_world(&scn);
    let classes = score::classes_from_labels(&scn, &syn.vol, &world.fields).unwrap();
    let brute = BruteEvaluator::new(&scn, &syn.vol, &scn.cost).unwrap();
    let mut rng = <rand_pcg::Pcg64Mcg as rand::SeedableRng>::seed_from_u64(5);
    for _ in 0..20 {
        let a = syn.entry + common::rand_unit(&mut rng) * 6.0;
        let b = syn.target + common::rand_unit(&mut rng) * 3.0;
        let arc = Arc::line(a, b);
        let s = score::score_arcs(&world, &classes, &[arc], 0.0);
        let q = EdgeQuery {
            arc,
            s0: 0.0,
            l_min: world.l_min(a),
        };
        let lit = brute.evaluate_one(&q).eval;
        assert!(
            (s.cost - lit.cost).abs() <= 1e-12 * lit.cost,
            "{} vs {}",
            s.cost,
            lit.cost
        );
        assert!((s.f_d - lit.f_d).abs() <= 1e-12 * lit.f_d);
    }
}

#[test]
fn trajectories_outside_the_volume_are_refused() {
    let scn = synthetic_scenario();
    let (world, syn, _) = synthetic_world(&scn);
    let classes = score::classes_from_labels(&scn, &syn.vol, &world.fields).unwrap();
    let t = Trajectory {
        name: "far".into(),
        kind: input::Kind::Straight,
        points: vec![syn.entry, DVec3::new(500.0, 0.0, 0.0)],
    };
    let m = score::score(&world, &classes, &[t], &score::ScoreOptions { seed: 0 })
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("\"far\": point 2") && m.contains("outside the volume"),
        "{m}"
    );
}

#[test]
fn the_binary_scores_a_csv_and_refuses_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The built-in phantom: a straight trajectory to the left STN and a polyline.
    write(
        d,
        "ok.csv",
        "name,entry_x,entry_y,entry_z,target_x,target_y,target_z\na,-30,-20,60,-11,-13,-7\n",
    );
    let out = d.join("out");
    let o = run_in(
        d,
        &[
            "score",
            "--paths",
            "ok.csv",
            "--iterations",
            "200",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("scores.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv
        .lines()
        .nth(1)
        .unwrap()
        .starts_with("a,given,straight,-30,-20,60,"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scores.json")).unwrap()).unwrap();
    assert_eq!(json["trajectories"][0]["name"], "a");
    assert!(json["trajectories"][0]["given"]["clearance"]["vessels"]["min_mm"].is_number());
    let mrk: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("needleplan_paths.mrk.json")).unwrap(),
    )
    .unwrap();
    assert!(mrk["markups"].is_array());
    if !json["trajectories"][0]["needleplan"].is_null() {
        assert_eq!(mrk["markups"][0]["coordinateSystem"], "RAS");
    }
    assert!(out.join("manifest.json").exists());
    no_partial(&out);

    write(
        d,
        "xyz.mrk.json",
        r#"{"markups": [{"type": "Line", "name": "t1", "coordinateSystem": "XYZ", "controlPoints": [{"position": [1, 2, 3]}, {"position": [4, 5, 6]}]}]}"#,
    );
    write(
        d,
        "short.mrk.json",
        r#"{"markups": [{"type": "Curve", "name": "c1", "coordinateSystem": "RAS", "controlPoints": [{"position": [-30, -20, 60]}]}]}"#,
    );
    write(
        d,
        "outside.csv",
        "name,entry_x,entry_y,entry_z,target_x,target_y,target_z\nfar,-30,-20,60,-11,-13,-700\n",
    );
    for (file, extra, needles) in [
        (
            "xyz.mrk.json",
            None,
            vec!["xyz.mrk.json", "unknown coordinate system", "XYZ"],
        ),
        (
            "short.mrk.json",
            None,
            vec!["short.mrk.json", "c1", "at least 2"],
        ),
        (
            "outside.csv",
            None,
            vec!["outside.csv", "\"far\"", "point 2", "outside the volume"],
        ),
        (
            "ok.csv",
            Some("LSP"),
            vec!["--csv-coordinates", "unknown coordinate system", "LSP"],
        ),
    ] {
        let bad_out = d.join(format!("bad_{file}"));
        let mut args = vec!["score", "--paths", file, "--out", bad_out.to_str().unwrap()];
        if let Some(x) = extra {
            args.extend(["--csv-coordinates", x]);
        }
        let o = run_in(d, &args, &[]);
        expect_error(&o, &needles);
        assert!(
            !bad_out.exists(),
            "{file}: nothing is written for a bad file"
        );
    }
}
