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

/// A journal line as storage-independent data: the row without its id (ids follow the
/// voxel order), the path, and the profile with its nearest voxels as world points
/// (not voxel indices) of `grid`.
fn comparable(l: &sweep::JournalLine, grid: &Grid) -> serde_json::Value {
    let mut row = serde_json::to_value(&l.row).unwrap();
    row.as_object_mut().unwrap().remove("id");
    let profile = l.profile.as_ref().map(|p| {
        let mut v = serde_json::to_value(p).unwrap();
        let world: Vec<Vec<[f64; 3]>> = p
            .nearest_ijk
            .iter()
            .map(|c| {
                c.chunks(3)
                    .map(|v| {
                        grid.world([v[0] as usize, v[1] as usize, v[2] as usize])
                            .to_array()
                    })
                    .collect()
            })
            .collect();
        v["nearest_ijk"] = serde_json::json!(world);
        v
    });
    serde_json::json!({"row": row, "path": l.path, "profile": profile})
}

/// The largest difference between two values of the same shape, each number's relative
/// to its magnitude (at least 1: mm, cost units), and where it is; `Err` where their
/// shapes, strings, flags or presence differ.
fn max_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    at: &str,
) -> Result<(f64, String), String> {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            Ok((
                (x - y).abs() / x.abs().max(y.abs()).max(1.0),
                at.to_string(),
            ))
        }
        (V::Array(x), V::Array(y)) if x.len() == y.len() => {
            let mut worst = (0.0, String::new());
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                let d = max_difference(x, y, &format!("{at}[{i}]"))?;
                if d.0 > worst.0 {
                    worst = d;
                }
            }
            Ok(worst)
        }
        (V::Object(x), V::Object(y)) if x.len() == y.len() => {
            let mut worst = (0.0, String::new());
            for (k, x) in x {
                let y = y.get(k).ok_or_else(|| format!("{at}.{k} missing"))?;
                let d = max_difference(x, y, &format!("{at}.{k}"))?;
                if d.0 > worst.0 {
                    worst = d;
                }
            }
            Ok(worst)
        }
        _ if a == b => Ok((0.0, String::new())),
        _ => Err(format!("{at}: {a} vs {b}")),
    }
}

/// Every entry of `a` and `b` (two storages of one anatomy) the same, paths, costs,
/// clearances and profiles within 1e-9 (relative, [`max_difference`]); returns the
/// largest difference.
fn same_results(
    a: &HashMap<[i64; 3], sweep::JournalLine>,
    ga: &Grid,
    b: &HashMap<[i64; 3], sweep::JournalLine>,
    gb: &Grid,
) -> f64 {
    assert_eq!(a.len(), b.len(), "the same entries");
    let mut worst: f64 = 0.0;
    let mut differ = Vec::new();
    for (k, la) in a {
        let lb = b.get(k).expect("entry found in both storages");
        let (va, vb) = (comparable(la, ga), comparable(lb, gb));
        match max_difference(&va, &vb, "") {
            Ok((d, at)) => {
                if d > 1e-9 {
                    differ.push(format!("{k:?}: {at} differs by {d:e} (relative)"));
                }
                worst = worst.max(d);
            }
            Err(e) => differ.push(format!("{k:?}: {e}")),
        }
    }
    differ.sort();
    assert!(
        differ.is_empty(),
        "{} of {} entries differ:\n{}",
        differ.len(),
        a.len(),
        differ.join("\n")
    );
    worst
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
        let lines = lines
            .into_iter()
            .map(|l| (key(l.row.position), l))
            .collect::<HashMap<_, _>>();
        (lines, prep.vol.grid.clone())
    };
    // The map search (D17) too: cells and heading bins live in world space, points
    // halfway between voxel centres go to the same one, and of equidistant obstacle
    // voxels the feature transform, the exact clearance and the profile take the first
    // by world position (`field::TieOrder`), so every entry gets the same path, cost,
    // clearances and profile (within 1e-9: the affines round differently), edge for edge.
    let ((a, ga), (b, gb)) = (run(&a_path, PlanMethod::Map), run(&b_path, PlanMethod::Map));
    let worst = same_results(&a, &ga, &b, &gb);
    eprintln!(
        "map search: {} entries, largest relative difference {worst:e}",
        a.len()
    );
    let map = a.values().filter(|l| l.row.map_feasible).count();
    assert!(map >= 10, "only {map} map paths compared");
    for (k, la) in &a {
        assert_eq!(la.row.edges_evaluated, b[k].row.edges_evaluated, "{k:?}");
    }
    let ((a, ga), (b, gb)) = (
        run(&a_path, PlanMethod::Paper),
        run(&b_path, PlanMethod::Paper),
    );
    let worst = same_results(&a, &ga, &b, &gb);
    eprintln!(
        "paper: {} entries, largest relative difference {worst:e}",
        a.len()
    );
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
