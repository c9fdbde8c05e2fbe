//! The clearance profile of a path (issue 23, `planner::profile`): its minimum per class
//! is the path's reported clearance, every sample agrees with a brute-force recount over
//! all obstacle voxel centres, the curvature column stays within κ_max, and the stored
//! record keeps those promises.

mod common;

use glam::DVec3;
use needleplan::planner::profile::{path_profile, ProfileRecord, SampleKind, PROFILE_STEP_MM};
use needleplan::planner::{self, PathResult};
use needleplan::sweep::Prepared;
use needleplan::Scenario;

use common::{centres, mni_dir};

/// Every feasible path of every method from `n` entries spread over the candidates.
fn planned_paths(prep: &Prepared, n: usize) -> Vec<PathResult> {
    let w = &prep.world;
    let eval = planner::multigrid::evaluator(w).unwrap();
    let stride = (prep.entries.len() / n).max(1);
    let tasks: Vec<(DVec3, DVec3, u64)> = prep
        .entries
        .iter()
        .step_by(stride)
        .map(|e| (e.pos, e.headings[0], 7))
        .collect();
    let outs = planner::plan_by_method(w, &*eval, &tasks, 8).unwrap();
    outs.into_iter()
        .flat_map(|o| [o.line, o.curve, o.rrt, o.map])
        .flatten()
        .collect()
}

/// The checks of the issue on `paths`; returns the number of samples checked.
fn check_profiles(prep: &Prepared, paths: &[PathResult]) -> usize {
    let w = &prep.world;
    let scn = &prep.scn;
    let sites: Vec<Vec<DVec3>> = scn
        .labels
        .obstacles
        .iter()
        .map(|o| centres(&prep.vol.mask_of(&o.labels), &prep.vol.grid))
        .collect();
    let masks: Vec<Vec<bool>> = scn
        .labels
        .obstacles
        .iter()
        .map(|o| prep.vol.mask_of(&o.labels))
        .collect();
    let mut checked = 0;
    for p in paths {
        let prof = path_profile(w, &p.arcs, PROFILE_STEP_MM).unwrap();
        let n_o = prof.classes.len();
        assert_eq!(n_o, p.min_dist.len());
        // Depth: from 0 to the length, non-decreasing, regular samples 0.5 mm apart.
        let first = &prof.samples[0];
        assert_eq!(first.depth_mm, 0.0);
        assert!((first.point - p.arcs[0].start).length() < 1e-9);
        let deepest = prof.samples.iter().map(|s| s.depth_mm).fold(0.0, f64::max);
        assert!(
            (deepest - p.length).abs() < 1e-9,
            "{deepest} vs {}",
            p.length
        );
        let ends = prof
            .samples
            .iter()
            .filter(|s| s.kind == SampleKind::End)
            .count();
        let on_step = (p.length / PROFILE_STEP_MM).fract() == 0.0;
        assert_eq!(ends, usize::from(!on_step), "the end is a sample");
        let steps: Vec<f64> = prof
            .samples
            .iter()
            .filter(|s| s.kind == SampleKind::Step)
            .map(|s| s.depth_mm)
            .collect();
        assert_eq!(
            steps.len(),
            (p.length / PROFILE_STEP_MM + 1e-9).floor() as usize + 1,
            "a regular sample every 0.5 mm"
        );
        for (k, d) in steps.iter().enumerate() {
            assert!((d - k as f64 * PROFILE_STEP_MM).abs() < 1e-9);
        }
        for pair in prof.samples.windows(2) {
            assert!(pair[0].depth_mm <= pair[1].depth_mm);
        }
        for s in &prof.samples {
            // The point lies on the path at its depth, and κ within κ_max.
            let mut rest = s.depth_mm;
            let mut on = None;
            for a in &p.arcs {
                if rest <= a.length + 1e-9 {
                    on = Some(a.point_at(rest.min(a.length)));
                    break;
                }
                rest -= a.length;
            }
            assert!((on.unwrap() - s.point).length() < 1e-6, "point at depth");
            assert!(s.curvature >= 0.0 && s.curvature <= w.needle.kappa_max + 1e-12);
            assert!(p.arcs.iter().any(|a| a.kappa == s.curvature));
            // Brute force over every obstacle voxel centre of each class.
            for c in 0..n_o {
                let brute = sites[c]
                    .iter()
                    .map(|q| (*q - s.point).length())
                    .fold(f64::INFINITY, f64::min);
                let n = s.nearest[c].expect("every class has voxels here");
                assert!(
                    (n.dist_mm - brute).abs() < 0.01,
                    "{} at depth {}: profile {} brute force {}",
                    prof.classes[c],
                    s.depth_mm,
                    n.dist_mm,
                    brute
                );
                // The nearest voxel named is an obstacle voxel of the class, that far.
                let ijk = n.ijk.map(|v| v as usize);
                assert!(masks[c][prep.vol.grid.index(ijk[0], ijk[1], ijk[2])]);
                assert!(((prep.vol.grid.world(ijk) - s.point).length() - brute).abs() < 0.01);
                assert!((n.world_mm - prep.vol.grid.world(ijk)).length() < 1e-9);
                checked += 1;
            }
        }
        // The minimum per class is the reported clearance, at the closest-approach
        // sample; and it is not above any sample.
        for c in 0..n_o {
            let min = prof.min_dist(c).unwrap();
            assert!(
                (min - p.min_dist[c]).abs() < 0.01,
                "{}: profile minimum {min} vs reported {}",
                prof.classes[c],
                p.min_dist[c]
            );
            let i = prof.closest[c].expect("closest approach");
            assert_eq!(prof.samples[i].kind, SampleKind::Closest(c));
            assert_eq!(prof.samples[i].nearest[c].unwrap().dist_mm, min);
        }
        // The stored record: same samples, rounded, same minima.
        let rec = ProfileRecord::of(p.method.name(), &prof);
        let back: ProfileRecord =
            serde_json::from_str(&serde_json::to_string(&rec).unwrap()).unwrap();
        assert_eq!(back, rec);
        assert_eq!(rec.depth_mm.len(), prof.samples.len());
        for c in 0..n_o {
            assert_eq!(rec.dist_mm[c].len(), prof.samples.len());
            assert_eq!(rec.nearest_ijk[c].len(), 3 * prof.samples.len());
            let m = rec.dist_mm[c].iter().copied().fold(f64::INFINITY, f64::min);
            assert!((m - p.min_dist[c]).abs() < 0.01);
            assert_eq!(rec.dist_mm[c][rec.closest[c].unwrap()], m);
        }
    }
    checked
}

#[test]
fn phantom_profiles_match_clearance_and_brute_force() {
    let prep = needleplan::sweep::prepare(&Scenario::default(), None).unwrap();
    let paths = planned_paths(&prep, 40);
    let curved = paths
        .iter()
        .filter(|p| p.arcs.iter().any(|a| a.kappa > 0.0))
        .count();
    assert!(
        paths.len() >= 20 && curved >= 5,
        "{} paths, {curved} curved",
        paths.len()
    );
    let n = check_profiles(&prep, &paths);
    eprintln!(
        "phantom: {} paths, {n} samples × classes checked",
        paths.len()
    );
}

#[test]
fn real_anatomy_profiles_match_clearance_and_brute_force() {
    let Some(_) = mni_dir() else {
        return;
    };
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/mni-stn-left-2mm.toml");
    let prep = needleplan::sweep::prepare(&Scenario::load(&path).unwrap(), None).unwrap();
    let paths = planned_paths(&prep, 30);
    assert!(paths.len() >= 10, "{} paths", paths.len());
    let n = check_profiles(&prep, &paths);
    eprintln!(
        "mni-stn-left-2mm: {} paths, {n} samples × classes checked",
        paths.len()
    );
}

#[test]
fn profile_refuses_an_empty_path_and_a_bad_step() {
    let prep = needleplan::sweep::prepare(&Scenario::default(), None).unwrap();
    assert!(path_profile(&prep.world, &[], 0.5).is_err());
    let a = needleplan::geometry::Arc::line(prep.entries[0].pos, prep.world.goal_point);
    assert!(path_profile(&prep.world, &[a], 0.0).is_err());
    assert!(path_profile(&prep.world, &[a], f64::NAN).is_err());
}
