//! The search budget and its evidence (D6, D14): results do not depend on how the
//! volume is stored (flipped along x, with the affine to match), `max_iterations =
//! iterations` is the paper's fixed budget, every entry records the iterations it used,
//! and infeasible entries carry failure evidence that is true of their trees.

use std::collections::HashMap;

use glam::{DMat4, DVec3};
use needleplan::cost::CpuEvaluator;
use needleplan::planner::{plan_one, EntryPlanner};
use needleplan::scenario::PlanMethod;
use needleplan::sweep::{self, Entry};
use needleplan::volume::{nifti_io, phantom, Grid, Volume};
use needleplan::Scenario;

/// Every entry whose position falls in a fixed position-based subset (not an id-based
/// stride, which depends on the voxel order).
fn pick(entries: &[Entry], keep: usize) -> Vec<Entry> {
    entries
        .iter()
        .filter(|e| (sweep::entry_seed(1, e.pos, 0) % keep as u64) == 0)
        .cloned()
        .collect()
}

fn key(p: [f64; 3]) -> [i64; 3] {
    p.map(|x| (x * 1000.0).round() as i64)
}

#[test]
fn the_same_anatomy_stored_flipped_along_x_gives_identical_results() {
    let dir = tempfile::tempdir().unwrap();
    let vol = phantom::generate(2.0);
    let d = vol.grid.dims;
    let mut flipped = Volume::filled(vol.grid.clone(), 0u32);
    for k in 0..d[2] {
        for j in 0..d[1] {
            for i in 0..d[0] {
                flipped.data[vol.grid.index(d[0] - 1 - i, j, k)] =
                    vol.data[vol.grid.index(i, j, k)];
            }
        }
    }
    // voxel i' = n − 1 − i: world = A·(n − 1 − i', j, k).
    let flip = DMat4::from_cols_array(&[
        -1.0,
        0.0,
        0.0,
        0.0, //
        0.0,
        1.0,
        0.0,
        0.0, //
        0.0,
        0.0,
        1.0,
        0.0, //
        (d[0] - 1) as f64,
        0.0,
        0.0,
        1.0,
    ]);
    flipped.grid = Grid {
        world_from_voxel: vol.grid.world_from_voxel * flip,
        ..vol.grid.clone()
    };
    assert_eq!(
        flipped.grid.world([0, 3, 4]),
        vol.grid.world([d[0] - 1, 3, 4]),
        "the flipped affine maps the same voxel to the same place"
    );
    let a_path = dir.path().join("a.nii.gz");
    let b_path = dir.path().join("b.nii.gz");
    nifti_io::write_labels(&a_path, &vol).unwrap();
    nifti_io::write_labels(&b_path, &flipped).unwrap();
    let run = |path: &std::path::Path, method: PlanMethod| {
        let mut scn = Scenario::default();
        scn.planner.method = method;
        scn.volume.path = path.display().to_string();
        scn.planner.iterations = 120;
        scn.planner.max_iterations = 360;
        let prep = sweep::prepare(&scn, None).unwrap();
        let entries = pick(&prep.entries, 6);
        let eval = CpuEvaluator::new(&prep.world.fields, &prep.world.cost).unwrap();
        let lines = sweep::plan_entries(&prep.world, &eval, &entries, 3, 8, true).unwrap();
        lines
            .into_iter()
            .map(|l| (key(l.row.position), l))
            .collect::<HashMap<_, _>>()
    };
    // The map search (D17) too: cells and heading bins live in world space, and points
    // halfway between voxel centres go to the same one. Its decisions are the same;
    // its costs agree to 1e-3, not 1e-9: f_D takes the nearest of the feature-transform
    // features of the voxels around a point, and a voxel with two equidistant nearest
    // obstacle voxels keeps the first in storage order, so a flipped volume can offer
    // another candidate (found on a 75 mm arc: 3.43860 vs 3.43819), and the feasible set,
    // the method and (to 1e-3) the cost must not change.
    let a = run(&a_path, PlanMethod::Map);
    let b = run(&b_path, PlanMethod::Map);
    assert_eq!(a.len(), b.len(), "the same entries");
    let (mut map, mut same_search) = (0, 0);
    for (k, la) in &a {
        let (ra, rb) = (
            &la.row,
            &b.get(k).expect("entry found in both storages").row,
        );
        assert_eq!(ra.method, rb.method, "method at {k:?}");
        same_search += usize::from(ra.edges_evaluated == rb.edges_evaluated);
        match (ra.map_cost, rb.map_cost) {
            (Some(x), Some(y)) => assert!((x - y).abs() <= 1e-3 * x, "cost {x} vs {y} at {k:?}"),
            (None, None) => {}
            _ => panic!("map feasibility differs at {k:?}"),
        }
        map += usize::from(ra.map_feasible);
    }
    assert!(map >= 10, "only {map} map paths compared");
    // Those candidates can move a search across one of its ending thresholds; most
    // searches are the same edge for edge.
    assert!(
        same_search * 10 >= a.len() * 9,
        "{same_search} of {} searches the same",
        a.len()
    );
    let a = run(&a_path, PlanMethod::Paper);
    let b = run(&b_path, PlanMethod::Paper);
    assert!(a.len() >= 20, "only {} entries compared", a.len());
    assert_eq!(a.len(), b.len(), "the same entries");
    let mut rrt = 0;
    for (k, la) in &a {
        let lb = b.get(k).expect("entry found in both storages");
        let (ra, rb) = (&la.row, &lb.row);
        assert_eq!(ra.position, rb.position);
        assert_eq!(ra.heading, rb.heading, "heading at {k:?}");
        assert_eq!(ra.method, rb.method, "method at {k:?}");
        assert_eq!(ra.rrt_feasible, rb.rrt_feasible, "RRT* at {k:?}");
        assert_eq!(ra.rrt_first_iteration, rb.rrt_first_iteration, "{k:?}");
        assert_eq!(ra.iterations_used, rb.iterations_used, "{k:?}");
        assert_eq!(ra.edges_evaluated, rb.edges_evaluated, "{k:?}");
        assert_eq!(ra.failure.is_some(), rb.failure.is_some(), "{k:?}");
        for (x, y) in [(ra.cost, rb.cost), (ra.rrt_cost, rb.rrt_cost)] {
            match (x, y) {
                (Some(x), Some(y)) => {
                    assert!((x - y).abs() <= 1e-9 * x.abs(), "cost {x} vs {y} at {k:?}")
                }
                (None, None) => {}
                _ => panic!("feasibility differs at {k:?}"),
            }
        }
        rrt += usize::from(ra.rrt_feasible);
    }
    assert!(rrt >= 5, "only {rrt} RRT* paths compared");
}

fn phantom_prep(n: usize, m: usize) -> sweep::Prepared {
    let mut scn = Scenario::default();
    scn.planner.method = PlanMethod::Paper; // the D14 budget is RRT*'s
    scn.planner.iterations = n;
    scn.planner.max_iterations = m;
    sweep::prepare(&scn, None).unwrap()
}

#[test]
fn a_fixed_budget_runs_exactly_n_iterations_and_the_default_runs_at_least_n() {
    let prep = phantom_prep(150, 150);
    let entries = pick(&prep.entries, 10);
    let eval = CpuEvaluator::new(&prep.world.fields, &prep.world.cost).unwrap();
    let fixed = sweep::plan_entries(&prep.world, &eval, &entries, 0, 8, true).unwrap();
    assert!(fixed.len() >= 10);
    for l in &fixed {
        assert_eq!(l.row.iterations_used, 150, "entry {}", l.row.id);
    }
    // A longer allowance: entries with a solution by N keep going no further than the
    // policy says and never below N; the first N iterations are the same run.
    let mut w = prep.world.clone();
    w.planner.max_iterations = 900;
    let long = sweep::plan_entries(&w, &eval, &entries, 0, 8, true).unwrap();
    let mut longer = 0;
    for (f, l) in fixed.iter().zip(&long) {
        assert!(l.row.iterations_used >= 150 && l.row.iterations_used <= 900);
        if let Some(i) = f.row.rrt_first_iteration {
            assert_eq!(l.row.rrt_first_iteration, Some(i), "same first solution");
            assert!(l.row.rrt_cost.unwrap() <= f.row.rrt_cost.unwrap() + 1e-12);
        }
        longer += usize::from(l.row.iterations_used > 150);
        if let (None, Some(i)) = (f.row.rrt_first_iteration, l.row.rrt_first_iteration) {
            assert!(i > 150, "a solution the fixed run missed comes after N");
        }
    }
    assert!(longer > 0, "no entry used more than N iterations");
}

#[test]
fn failure_evidence_is_true_of_the_tree() {
    let prep = phantom_prep(200, 200);
    let w = &prep.world;
    let eval = CpuEvaluator::new(&w.fields, &w.cost).unwrap();
    let g = &w.fields.grid;
    let goal: Vec<DVec3> = w
        .goal_voxels
        .iter()
        .map(|&i| g.world(g.ijk(i as usize)))
        .collect();
    let mut seen = (0, 0);
    for e in pick(&prep.entries, 4).iter().take(60) {
        let h = e.headings[0];
        let out = plan_one(w, &eval, e.pos, h, 9).unwrap();
        let Some(f) = out.failure else {
            assert!(out.rrt.is_some());
            continue;
        };
        assert!(out.rrt.is_none());
        // Re-grow the same tree and check the numbers against it.
        let mut p = EntryPlanner::new(w, e.pos, h, 9);
        let (mut qs, mut rs) = (Vec::new(), Vec::new());
        while p.propose(w, &mut qs) {
            needleplan::cost::EdgeEvaluator::evaluate(&eval, &qs, &mut rs).unwrap();
            p.accept(w, &rs);
            qs.clear();
        }
        let t = p.tree();
        let closest = t
            .pos
            .iter()
            .flat_map(|&v| goal.iter().map(move |&c| (c - v).length()))
            .fold(f64::INFINITY, f64::min);
        let extent = t
            .pos
            .iter()
            .map(|&v| (v - e.pos).length())
            .fold(0.0, f64::max);
        assert!(
            (closest - f.closest_goal_mm).abs() < 1e-9,
            "{closest} vs {f:?}"
        );
        assert!(
            (extent - f.tree_extent_mm).abs() < 1e-9,
            "{extent} vs {f:?}"
        );
        assert_eq!(f.tree_vertices, t.len());
        assert_eq!(f.heading_blocked, t.len() == 1);
        let near_obstacle = w
            .fields
            .fields
            .iter()
            .flat_map(|fl| (0..g.len()).filter(move |&i| fl[i] == 0.0))
            .any(|i| (g.world(g.ijk(i)) - e.pos).length() <= w.cost.r_c);
        assert_eq!(f.start_blocked, near_obstacle);
        if f.start_blocked {
            assert!(f.heading_blocked, "no edge can leave a blocked start");
        }
        seen.0 += 1;
        seen.1 += usize::from(f.heading_blocked);
    }
    assert!(seen.0 >= 3, "only {} infeasible entries checked", seen.0);
}
