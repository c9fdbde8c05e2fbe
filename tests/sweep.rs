//! The exhaustive sweep (issue 5) on a thinned phantom: results independent of
//! threads, group size, backend (within tolerance), sharding + merge and kill + resume;
//! every reported path meets the planner invariants against brute-force distances; the
//! NIfTI maps read back with the input's grid and the entries' values.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use glam::DVec3;
use needleplan::gpu::Backend;
use needleplan::sweep::{self, results, SweepOptions};
use needleplan::volume::nifti_io;
use needleplan::Scenario;

/// The phantom STN scenario, thinned for speed (every 8th entry, N = 150, at most 300 iterations).
fn scenario() -> Scenario {
    let mut scn = Scenario::default();
    scn.planner.iterations = 150;
    scn.planner.max_iterations = 300;
    scn.entry.stride = 8;
    scn
}

fn opts(out: &Path) -> SweepOptions {
    SweepOptions {
        out: out.to_path_buf(),
        backend: Backend::Cpu,
        progress: false,
        group: 16,
        chunk: 16,
        ..SweepOptions::default()
    }
}

fn run_in_pool(threads: usize, scn: &Scenario, o: &SweepOptions) -> sweep::SweepReport {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool")
        .install(|| sweep::run_sweep(scn, o))
        .expect("sweep")
}

fn read(dir: &Path, name: &str) -> Vec<u8> {
    std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(name).display()))
}

fn assert_same_results(a: &Path, b: &Path) {
    for f in ["results.csv", "results.json", "paths.json", "profiles.json"] {
        assert!(
            read(a, f) == read(b, f),
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// The reference run (2 threads, group 16), shared by the tests.
fn baseline() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().expect("tempdir");
        let r = run_in_pool(2, &scenario(), &opts(d.path()));
        let s = r.summary.expect("complete run");
        assert!(s.entries > 100, "too few entries: {}", s.entries);
        d
    })
    .path()
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

#[test]
fn a_finished_run_hands_over_what_it_wrote() {
    // The report of a sweep takes the results, paths and profiles from the run instead
    // of reading them back: they must be the files' contents exactly.
    let d = tmp();
    let rep = run_in_pool(2, &scenario(), &opts(d.path()));
    let w = rep
        .written
        .expect("a finished run hands over what it wrote");
    assert_eq!(w.results, results::read_results(d.path()).unwrap());
    assert_eq!(w.paths, results::read_paths(d.path()).unwrap());
    assert_eq!(
        w.profiles,
        needleplan::report::read_profiles(d.path()).unwrap()
    );
    assert!(!w.paths.is_empty() && !w.profiles.is_empty());
}

#[test]
fn one_and_two_threads_give_identical_results() {
    let d = tmp();
    run_in_pool(1, &scenario(), &opts(d.path()));
    assert_same_results(baseline(), d.path());
}

#[test]
fn group_size_does_not_change_results() {
    for group in [1, 5, 64] {
        let d = tmp();
        let mut o = opts(d.path());
        o.group = group;
        o.chunk = 23;
        run_in_pool(2, &scenario(), &o);
        assert_same_results(baseline(), d.path());
    }
}

#[test]
fn shards_merged_equal_a_single_run() {
    let root = tmp();
    let dirs: Vec<PathBuf> = (0..3)
        .map(|k| root.path().join(format!("shard{k}")))
        .collect();
    // Shards in a scrambled order, as a job array may finish them. They share one
    // cost-to-go field file: the first writes it, the others read it (D17).
    let field = root.path().join("cost_to_go.bin");
    for k in [2, 0, 1] {
        let mut o = opts(&dirs[k]);
        o.shard = Some((k, 3));
        o.cost_to_go = Some(field.clone());
        run_in_pool(2, &scenario(), &o);
        assert!(field.exists(), "the first shard writes the field");
    }
    let merged = root.path().join("merged");
    let order = vec![dirs[1].clone(), dirs[2].clone(), dirs[0].clone()];
    let s = sweep::merge(&order, &merged).expect("merge");
    assert_same_results(baseline(), &merged);
    let single = results::read_results(baseline()).expect("baseline results");
    assert_eq!(s.entries, single.entries.len());
}

#[test]
fn merge_refuses_missing_duplicate_and_foreign_shards() {
    let root = tmp();
    let shard = |k: usize, seed: u64, name: &str| {
        let dir = root.path().join(name);
        let mut scn = scenario();
        scn.planner.seed = seed;
        let mut o = opts(&dir);
        o.shard = Some((k, 4));
        run_in_pool(2, &scn, &o);
        dir
    };
    let s0 = shard(0, 1, "s0");
    let s1 = shard(1, 1, "s1");
    let s3 = shard(3, 1, "s3");
    let other = shard(2, 99, "other2");
    let out = root.path().join("out");
    let err = |dirs: &[PathBuf]| {
        sweep::merge(dirs, &out)
            .expect_err("merge must refuse")
            .to_string()
    };

    let e = err(&[s0.clone(), s3.clone()]);
    assert!(e.contains("missing shards 1, 2 of 4"), "{e}");
    let e = err(&[s0.clone(), s1.clone(), s1.clone(), s3.clone()]);
    assert!(e.contains("duplicate shards 1"), "{e}");
    let e = err(&[s0.clone(), s1.clone(), other.clone(), s3.clone()]);
    assert!(
        e.contains("another scenario") && e.contains("other2"),
        "{e}"
    );
    assert!(
        !out.join("results.csv").exists(),
        "a refused merge wrote results"
    );
}

#[test]
fn a_killed_run_resumed_equals_an_uninterrupted_run() {
    let d = tmp();
    let mut o = opts(d.path());
    // Not a multiple of the chunk, so the kill lands inside a chunk.
    o.stop_after = Some(37);
    let r = run_in_pool(2, &scenario(), &o);
    assert!(
        r.summary.is_none(),
        "a stopped run must not write final results"
    );
    assert_eq!(r.planned_now, 37);
    assert!(!d.path().join("results.csv").exists());
    assert!(
        d.path().join("cost_to_go.bin").exists(),
        "the field is written before planning, for --resume to read"
    );
    let (lines, _) = results::read_journal(&d.path().join("journal.jsonl")).expect("journal");
    assert_eq!(lines.len(), 37);
    let mut o = opts(d.path());
    o.resume = true;
    let r = run_in_pool(2, &scenario(), &o);
    assert_eq!(r.resumed, 37);
    assert_eq!(r.planned_now + r.resumed, r.entries_in_run);
    assert_same_results(baseline(), d.path());
}

#[test]
fn a_cost_to_go_field_of_another_cost_is_refused() {
    let d = tmp();
    let mut o = opts(&d.path().join("a"));
    o.stop_after = Some(1);
    run_in_pool(2, &scenario(), &o);
    let field = d.path().join("a").join("cost_to_go.bin");
    assert!(field.exists());
    let mut other = scenario();
    other.cost.a1 = 0.5;
    other.cost.a2 = 0.5;
    let mut o = opts(&d.path().join("b"));
    o.cost_to_go = Some(field);
    let e = sweep::run_sweep(&other, &o)
        .expect_err("a foreign field must be refused")
        .to_string();
    assert!(
        e.contains("cost_to_go.bin") && e.contains("another world"),
        "{e}"
    );
    assert!(!e.contains('\n'), "one line: {e}");
    assert!(!d.path().join("b").join("results.csv").exists());
}

#[test]
fn gpu_and_cpu_sweeps_agree_within_tolerance() {
    let Some(_ctx) = needleplan::gpu::test_context() else {
        return;
    };
    let d = tmp();
    let mut o = opts(d.path());
    o.backend = Backend::Gpu;
    let r = run_in_pool(2, &scenario(), &o);
    assert!(!r.compute_device.starts_with("CPU"), "{}", r.compute_device);
    let a = results::read_results(baseline())
        .expect("cpu results")
        .entries;
    let b = results::read_results(d.path())
        .expect("gpu results")
        .entries;
    assert_eq!(a.len(), b.len());
    let rel = |x: f64, y: f64| (x - y).abs() <= 1e-4 * x.abs().max(y.abs());
    let (mut flips, mut compared, mut other_method) = (0usize, 0usize, 0usize);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.id, y.id);
        assert_eq!(x.position, y.position);
        let pairs = [
            (x.line_cost, y.line_cost),
            (x.curve_cost, y.curve_cost),
            (x.rrt_cost, y.rrt_cost),
            (x.cost, y.cost),
        ];
        let mut flipped = false;
        for (k, (cx, cy)) in pairs.iter().enumerate() {
            match (cx, cy) {
                (Some(cx), Some(cy)) => {
                    // An RRT* tree that saw one flipped edge decision grows differently
                    // from there; only entries without a flip must match in cost.
                    if k < 2 || !flipped {
                        compared += 1;
                        assert!(rel(*cx, *cy), "entry {}: cost {k} cpu {cx} gpu {cy}", x.id);
                    }
                }
                (None, None) => {}
                _ => flipped = true,
            }
        }
        flips += usize::from(flipped);
        other_method += usize::from(x.method != y.method);
    }
    eprintln!("gpu vs cpu sweep: {} entries, {compared} costs compared, {flips} feasibility flips, {other_method} other methods", a.len());
    assert!(compared > a.len(), "too few feasible entries compared");
    assert!(
        flips * 50 <= a.len(),
        "feasibility flips not rare: {flips} of {}",
        a.len()
    );
}

/// Obstacle voxel centres bucketed in cubes of `cell` mm, for exact "any centre
/// within r" queries.
struct Buckets {
    cell: f64,
    map: HashMap<[i64; 3], Vec<DVec3>>,
}

impl Buckets {
    fn new(pts: Vec<DVec3>, cell: f64) -> Buckets {
        let mut map: HashMap<[i64; 3], Vec<DVec3>> = HashMap::new();
        for p in pts {
            map.entry(Self::key(p, cell)).or_default().push(p);
        }
        Buckets { cell, map }
    }
    fn key(p: DVec3, cell: f64) -> [i64; 3] {
        let k = (p / cell).floor();
        [k.x as i64, k.y as i64, k.z as i64]
    }
    /// Exact distance to the nearest centre when it is below `cell`, else ≥ `cell`.
    fn near_dist(&self, p: DVec3) -> f64 {
        let k = Self::key(p, self.cell);
        let mut best = f64::INFINITY;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(v) = self.map.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        for q in v {
                            best = best.min((*q - p).length());
                        }
                    }
                }
            }
        }
        best
    }
}

#[test]
fn every_reported_path_meets_the_planner_invariants() {
    let scn = scenario();
    let prep = sweep::prepare(&scn, None).expect("prepare");
    let grid = &prep.vol.grid;
    let r_c = scn.cost.r_c;
    let buckets: Vec<Buckets> = scn
        .labels
        .obstacles
        .iter()
        .map(|o| {
            let m = prep.vol.mask_of(&o.labels);
            let pts = (0..grid.len())
                .filter(|&i| m[i])
                .map(|i| grid.world(grid.ijk(i)))
                .collect();
            Buckets::new(pts, r_c + 1.0)
        })
        .collect();
    let res = results::read_results(baseline()).expect("results");
    // The files say what a cost is (an estimate of eq. 3: `cost::COST_MODEL_NOTE`).
    assert_eq!(res.cost_model, needleplan::cost::COST_MODEL_NOTE);
    let summary: results::Summary = serde_json::from_str(
        &std::fs::read_to_string(baseline().join("summary.json")).expect("summary.json"),
    )
    .expect("summary.json parses");
    assert_eq!(summary.cost_model, needleplan::cost::COST_MODEL_NOTE);
    let text = std::fs::read_to_string(baseline().join("paths.json")).expect("paths.json");
    #[derive(serde::Deserialize)]
    struct Item {
        id: usize,
        path: results::PathRecord,
    }
    let paths: Vec<Item> = serde_json::from_str(&text).expect("paths.json parses");
    let rows: HashMap<usize, &results::EntryRow> = res.entries.iter().map(|r| (r.id, r)).collect();
    assert_eq!(
        paths.len(),
        res.entries.iter().filter(|r| r.feasible()).count()
    );
    let mut methods = HashMap::new();
    let mut joints = 0usize;
    // Costs recounted by the literal eq. 3 (every obstacle voxel centre): each reported
    // cost is the exact one (`planner::recount`), not the evaluator's estimate.
    let brute = needleplan::cost::brute::BruteEvaluator::new(&scn, &prep.vol, &scn.cost)
        .expect("brute-force evaluator");
    let mut worst_cost = 0.0f64;
    let mut near_checked = 0usize;
    for it in &paths {
        let row = rows[&it.id];
        let p = &it.path;
        *methods.entry(p.method.clone()).or_insert(0) += 1;
        assert_eq!(Some(&p.method), row.method.as_ref());
        assert!(!p.arcs.is_empty());
        // Records hold start, heading, κ and length; the end point (next start, or the
        // polyline's last point) fixes the bending plane.
        let end_of = |i: usize| match p.arcs.get(i + 1) {
            Some(n) => DVec3::from_array(n.start),
            None => DVec3::from_array(*p.polyline.last().expect("polyline")),
        };
        let arcs: Vec<needleplan::geometry::Arc> = (0..p.arcs.len())
            .map(|i| arc_from_record(&p.arcs[i], end_of(i)))
            .collect();
        let start = DVec3::from_array(row.position);
        assert!(
            (arcs[0].start - start).length() < 1e-9,
            "entry {}: path starts off the entry",
            it.id
        );
        let mut len = 0.0;
        // Per class, the smallest distance at the 0.1 mm samples below.
        let mut sampled = vec![f64::INFINITY; buckets.len()];
        for (i, a) in arcs.iter().enumerate() {
            assert!(
                a.kappa <= scn.needle.kappa_max * (1.0 + 1e-9),
                "entry {} arc {i}: κ {}",
                it.id,
                a.kappa
            );
            len += a.length;
            if i + 1 < arcs.len() {
                joints += 1;
                let b = &arcs[i + 1];
                let end = a.point_at(a.length);
                assert!(
                    (end - b.start).length() < 1e-6,
                    "entry {} joint {i}: gap",
                    it.id
                );
                let t = a.tangent_at(a.length);
                let ang = t.dot(b.head).clamp(-1.0, 1.0).acos();
                assert!(ang < 1e-6, "entry {} joint {i}: G1 angle {ang}", it.id);
            }
            // Exact clearance at 0.1 mm steps along the arc.
            let n = (a.length / 0.1).ceil().max(1.0) as usize;
            for k in 0..=n {
                let q = a.point_at(a.length * k as f64 / n as f64);
                for (c, b) in buckets.iter().enumerate() {
                    let d = b.near_dist(q);
                    assert!(
                        d > r_c,
                        "entry {} arc {i}: {d} mm from class {c} (r_c {r_c})",
                        it.id
                    );
                    sampled[c] = sampled[c].min(d);
                }
            }
        }
        // The reported clearance is the exact minimum over the continuous path (for a
        // map sweep, its profile's closest approach): above r_c, and where the samples
        // come within the buckets' exact reach (r_c + 1 mm), at most their minimum and
        // at most half a sample step (distance is 1-Lipschitz) below it.
        for (c, &m) in sampled.iter().enumerate() {
            let d = row.min_dist_mm[c].expect("a reported clearance");
            assert!(d > r_c, "entry {} class {c}: clearance {d}", it.id);
            if m < r_c + 1.0 {
                assert!(
                    d <= m + 1e-9 && d >= m - 0.05 - 1e-9,
                    "entry {} class {c}: clearance {d} against {m} sampled every 0.1 mm",
                    it.id
                );
                near_checked += 1;
            }
        }
        assert!((len - p.length_mm).abs() < 1e-6 * len.max(1.0));
        let l_min = prep.world.l_min(start);
        let mut s0 = 0.0;
        let mut literal = 0.0;
        for a in &arcs {
            let q = needleplan::cost::EdgeQuery { arc: *a, s0, l_min };
            literal += brute.evaluate_one(&q).eval.cost;
            s0 += a.length;
        }
        let rel = (literal - p.cost).abs() / literal;
        worst_cost = worst_cost.max(rel);
        assert!(
            rel <= 1e-9,
            "entry {}: cost {} against {literal} by brute force",
            it.id,
            p.cost
        );
        assert_eq!(row.cost, Some(p.cost), "entry {}: row and path cost", it.id);
        let last = arcs.last().expect("arcs");
        let end = last.point_at(last.length);
        assert!(
            prep.world.in_goal(end),
            "entry {}: path ends outside the goal",
            it.id
        );
    }
    eprintln!(
        "checked {} paths, {joints} joints: {methods:?}; largest cost difference to brute force {worst_cost:e}; {near_checked} clearances against the samples",
        paths.len()
    );
    assert!(joints > 0, "no multi-arc path, so G1 was not checked");
    assert!(
        near_checked > 0,
        "no path came within r_c + 1 mm, so no clearance was checked against the samples"
    );
    assert!(
        methods.len() >= 2,
        "expected several methods among {methods:?}"
    );
}

/// An arc from its record and its end point; checks κ and length against the record.
fn arc_from_record(a: &results::ArcRecord, end: DVec3) -> needleplan::geometry::Arc {
    let start = DVec3::from_array(a.start);
    let head = DVec3::from_array(a.heading);
    let arc = needleplan::geometry::Arc::curve(start, head, end).expect("end ahead of the start");
    assert!(
        (arc.kappa - a.curvature).abs() < 1e-6,
        "κ {} vs record {}",
        arc.kappa,
        a.curvature
    );
    assert!(
        (arc.length - a.length).abs() < 1e-6,
        "length {} vs record {}",
        arc.length,
        a.length
    );
    arc
}

#[test]
fn entry_maps_read_back_with_the_input_grid_and_entry_values() {
    let dir = baseline();
    let prep = sweep::prepare(&scenario(), None).expect("prepare");
    let grid = &prep.vol.grid;
    let res = results::read_results(dir).expect("results");
    let cost = nifti_io::read_float(&dir.join("map_cost.nii.gz")).expect("map_cost");
    let status = nifti_io::read_labels(&dir.join("map_feasible.nii.gz")).expect("map_feasible");
    for m in [&cost.grid, &status.grid] {
        assert_eq!(m.dims, grid.dims);
        let diff = (m.world_from_voxel - grid.world_from_voxel).to_cols_array();
        assert!(
            diff.iter().all(|x| x.abs() < 1e-4),
            "affine differs: {m:?} vs {grid:?}"
        );
    }
    let mut entry_voxels = std::collections::HashSet::new();
    for r in &res.entries {
        let v = grid
            .nearest_voxel(DVec3::from_array(r.position))
            .expect("entry inside the grid");
        let i = grid.index(v[0], v[1], v[2]);
        entry_voxels.insert(i);
        let want = r.cost.map(|c| c as f32).unwrap_or(-1.0);
        assert_eq!(cost.data[i], want, "entry {} cost", r.id);
        let s = if r.line_feasible {
            3
        } else if r.feasible() {
            2
        } else {
            1
        };
        assert_eq!(status.data[i], s, "entry {} status", r.id);
    }
    for (i, (&c, &s)) in cost.data.iter().zip(&status.data).enumerate() {
        if !entry_voxels.contains(&i) {
            assert!(
                c == 0.0 && s == 0,
                "voxel {i} off the entries holds {c}/{s}"
            );
        }
    }
    for name in &res.obstacle_classes {
        let m = nifti_io::read_float(&dir.join(format!("map_min_dist_{name}.nii.gz")))
            .expect("min dist map");
        for r in res.entries.iter().filter(|r| r.feasible()) {
            let v = grid
                .nearest_voxel(DVec3::from_array(r.position))
                .expect("inside");
            assert!(m.data[grid.index(v[0], v[1], v[2])] > scenario().cost.r_c as f32);
        }
    }
}

/// Placement tolerance (issue 23) against an independent walk: the brain surface
/// recomputed here from the labels, distances relaxed Bellman–Ford style over a dense
/// voxel index until nothing changes, from every entry without a path; and never below
/// the straight distance to the nearest such entry (brute force over all of them).
#[test]
fn placement_tolerance_matches_a_brute_force_surface_walk() {
    let dir = baseline();
    let prep = sweep::prepare(&scenario(), None).expect("prepare");
    let (grid, d) = (&prep.vol.grid, prep.vol.grid.dims);
    let res = results::read_results(dir).expect("results");
    let brain: Vec<bool> = prep
        .vol
        .data
        .iter()
        .map(|l| !prep.scn.labels.outside.contains(l))
        .collect();
    let inside = |i: i64, j: i64, k: i64| {
        i >= 0
            && j >= 0
            && k >= 0
            && (i as usize) < d[0]
            && (j as usize) < d[1]
            && (k as usize) < d[2]
    };
    let lin = |i: i64, j: i64, k: i64| i as usize + d[0] * (j as usize + d[1] * k as usize);
    // Dense node number per voxel (usize::MAX: not on the surface).
    let mut node = vec![usize::MAX; brain.len()];
    let mut pos = Vec::new();
    let mut ijk = Vec::new();
    for k in 0..d[2] as i64 {
        for j in 0..d[1] as i64 {
            for i in 0..d[0] as i64 {
                if !brain[lin(i, j, k)] {
                    continue;
                }
                let six = [
                    (1, 0, 0),
                    (-1, 0, 0),
                    (0, 1, 0),
                    (0, -1, 0),
                    (0, 0, 1),
                    (0, 0, -1),
                ];
                let surface = six.iter().any(|&(a, b, c)| {
                    !inside(i + a, j + b, k + c) || !brain[lin(i + a, j + b, k + c)]
                });
                if surface {
                    node[lin(i, j, k)] = pos.len();
                    pos.push(grid.world([i as usize, j as usize, k as usize]));
                    ijk.push((i, j, k));
                }
            }
        }
    }
    let node_of = |r: &results::EntryRow| {
        let v = grid
            .nearest_voxel(DVec3::from_array(r.position))
            .expect("on the grid");
        let n = node[grid.index(v[0], v[1], v[2])];
        assert_ne!(n, usize::MAX, "entry {} is not a surface voxel", r.id);
        n
    };
    let mut dist = vec![f64::INFINITY; pos.len()];
    let infeasible: Vec<DVec3> = res
        .entries
        .iter()
        .filter(|r| !r.feasible())
        .map(|r| {
            dist[node_of(r)] = 0.0;
            DVec3::from_array(r.position)
        })
        .collect();
    assert!(
        !infeasible.is_empty(),
        "the test needs entries without a path"
    );
    let mut changed = true;
    let mut sweeps = 0;
    while changed {
        changed = false;
        sweeps += 1;
        for a in 0..pos.len() {
            let (i, j, k) = ijk[a];
            for c in -1..=1 {
                for b in -1..=1 {
                    for e in -1..=1 {
                        if !inside(i + e, j + b, k + c) {
                            continue;
                        }
                        let n = node[lin(i + e, j + b, k + c)];
                        if n == usize::MAX || n == a {
                            continue;
                        }
                        let via = dist[n] + pos[n].distance(pos[a]);
                        if via < dist[a] {
                            dist[a] = via;
                            changed = true;
                        }
                    }
                }
            }
        }
    }
    let mut checked = 0;
    let mut beyond_one_step = 0;
    for r in &res.entries {
        if !r.feasible() {
            assert_eq!(r.placement_tolerance_mm, None, "entry {} has no path", r.id);
            continue;
        }
        let want = dist[node_of(r)];
        match r.placement_tolerance_mm {
            None => assert!(want.is_infinite(), "entry {}: expected {want} mm", r.id),
            Some(t) => {
                assert!(
                    (t - want).abs() < 1e-9,
                    "entry {}: {t} vs brute force {want}",
                    r.id
                );
                let p = DVec3::from_array(r.position);
                let straight = infeasible
                    .iter()
                    .map(|q| q.distance(p))
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    t >= straight - 1e-9,
                    "entry {}: {t} below the straight {straight}",
                    r.id
                );
                checked += 1;
                beyond_one_step += usize::from(t > 2.0 * grid.spacing().max_element());
            }
        }
    }
    assert!(
        checked > 20,
        "only {checked} feasible entries with a tolerance"
    );
    assert!(
        beyond_one_step > 0,
        "every tolerance is a single voxel step"
    );
    assert!(
        sweeps > 2,
        "the relaxation converged at once ({sweeps} sweeps)"
    );
    // The CSV carries the same values.
    let csv = String::from_utf8(read(dir, "results.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = head
        .iter()
        .position(|h| *h == "placement_tolerance_mm")
        .expect("column");
    for (line, r) in lines.zip(&res.entries) {
        let cell = line.split(',').nth(col).unwrap();
        assert_eq!(
            cell,
            r.placement_tolerance_mm
                .map(|t| t.to_string())
                .unwrap_or_default()
        );
    }
}

/// `profiles.json` (issue 23): one profile per feasible entry, in the format its docs
/// state, whose minimum per class is the entry's reported clearance.
#[test]
fn profiles_json_holds_each_best_path_profile_with_its_clearance() {
    let dir = baseline();
    let res = results::read_results(dir).unwrap();
    let text = std::fs::read_to_string(dir.join("profiles.json")).unwrap();
    let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(doc["format"], "needleplan-profiles-1");
    assert_eq!(
        doc["obstacle_classes"],
        serde_json::json!(res.obstacle_classes)
    );
    let items = doc["profiles"].as_array().unwrap();
    let feasible: Vec<_> = res.entries.iter().filter(|r| r.feasible()).collect();
    assert_eq!(items.len(), feasible.len());
    let kappa_max = scenario().needle.kappa_max;
    for (item, row) in items.iter().zip(&feasible) {
        assert_eq!(item["id"].as_u64().unwrap() as usize, row.id);
        let p: needleplan::planner::profile::ProfileRecord =
            serde_json::from_value(item["profile"].clone()).unwrap();
        assert_eq!(Some(&p.method), row.method.as_ref());
        let n = p.depth_mm.len();
        assert!(n as f64 >= row.length_mm.unwrap() / p.step_mm);
        assert!((p.depth_mm[n - 1] - row.length_mm.unwrap()).abs() <= 0.001);
        assert!(p
            .curvature_per_mm
            .iter()
            .all(|&k| (0.0..=kappa_max).contains(&k)));
        for c in 0..res.obstacle_classes.len() {
            let d = &p.dist_mm[c];
            assert_eq!((d.len(), p.nearest_ijk[c].len()), (n, 3 * n));
            let m = d.iter().copied().fold(f64::INFINITY, f64::min);
            assert!(
                (m - row.min_dist_mm[c].unwrap()).abs() < 0.01,
                "entry {}",
                row.id
            );
            assert_eq!(d[p.closest[c].unwrap()], m);
        }
    }
}

#[test]
fn entries_improved_by_the_neighbour_exchange_are_marked_and_report_their_map_path() {
    // The thinned phantom has entries whose neighbours' corridors are cheaper (D17).
    let res = results::read_results(baseline()).expect("baseline results");
    let marked: Vec<_> = res.entries.iter().filter(|r| r.map_exchange).collect();
    assert!(!marked.is_empty(), "no entry took a neighbour's corridor");
    for r in &marked {
        assert_eq!(r.method.as_deref(), Some("map"), "entry {}", r.id);
        assert!(r.map_feasible && r.map_cost == r.cost, "entry {}", r.id);
    }
    // The same run with the exchange off marks none and costs no less anywhere.
    let d = tmp();
    let mut scn = scenario();
    scn.planner.map_exchange_candidates = 0;
    run_in_pool(2, &scn, &opts(d.path()));
    let off = results::read_results(d.path()).expect("results");
    assert!(off.entries.iter().all(|r| !r.map_exchange));
    for (a, b) in res.entries.iter().zip(&off.entries) {
        assert_eq!(a.id, b.id);
        match (a.cost, b.cost) {
            (Some(x), Some(y)) => assert!(x <= y, "entry {}: {x} > {y}", a.id),
            (None, Some(_)) => panic!("entry {} lost its path", a.id),
            _ => {}
        }
        if !a.map_exchange && !a.map_second_look && !a.map_refined {
            assert_eq!(
                a.cost, b.cost,
                "entry {} changed without the exchange",
                a.id
            );
        }
    }
}

#[test]
fn entries_whose_turn_the_refinement_lengthened_are_marked_and_cost_less_than_without_it() {
    // The lattice turns in whole primitives; the refinement (D17, `planner::refine`)
    // tries each map path's last primitive at 1.25–2× its length and takes a cheaper
    // path. It runs last, so the same run without it differs only in the marked rows.
    let res = results::read_results(baseline()).expect("baseline results");
    let marked: Vec<_> = res.entries.iter().filter(|r| r.map_refined).collect();
    assert!(
        marked.len() >= 5,
        "only {} entries refined on the phantom",
        marked.len()
    );
    let d = tmp();
    let mut scn = scenario();
    scn.planner.map_refine = false;
    run_in_pool(2, &scn, &opts(d.path()));
    let off = results::read_results(d.path()).expect("results");
    assert!(off.entries.iter().all(|r| !r.map_refined));
    for (a, b) in res.entries.iter().zip(&off.entries) {
        assert_eq!(a.id, b.id);
        if a.map_refined {
            assert_eq!(a.method.as_deref(), Some("map"), "entry {}", a.id);
            let (x, y) = (a.cost.expect("a cost"), b.cost.expect("a cost"));
            assert!(x < y, "entry {}: {x} is not below {y}", a.id);
            assert!(a.map_feasible && a.map_cost == a.cost, "entry {}", a.id);
        } else {
            assert_eq!(a.cost, b.cost, "entry {}", a.id);
            assert_eq!(a.method, b.method, "entry {}", a.id);
        }
        assert_eq!(a.map_exchange, b.map_exchange, "entry {}", a.id);
        assert_eq!(a.map_second_look, b.map_second_look, "entry {}", a.id);
    }
}

#[test]
fn entries_improved_by_the_second_look_are_marked_and_cost_less_than_without_it() {
    // On the real 2 mm STN case entry 21 costs more than twice its cheapest neighbour,
    // and its second look finds a corridor 25 % cheaper (D17). Entry 1039's own search
    // was fooled by the estimate (its recounted cost more than 5 % above it), and its
    // search again with the tightened evaluator finds a path 1 % cheaper (2.543 against
    // 2.567).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    if !root
        .join("../shared/data/mni-dbs/dbs_labels_2mm.nii.gz")
        .exists()
    {
        eprintln!("skipping: ../shared/data/mni-dbs not found beside the crate");
        return;
    }
    let mut scn = Scenario::load(&root.join("scenarios/mni-stn-left-2mm.toml")).expect("scenario");
    // The second look alone: the turn refinement, which runs after it, off in both runs.
    scn.planner.map_refine = false;
    let on = tmp();
    run_in_pool(2, &scn, &opts(on.path()));
    let res = results::read_results(on.path()).expect("results");
    let looked: Vec<_> = res.entries.iter().filter(|r| r.map_second_look).collect();
    for id in [21, 1039] {
        assert!(
            looked.iter().any(|r| r.id == id),
            "entry {id} had no cheaper second look"
        );
    }
    for r in &looked {
        assert_eq!(r.method.as_deref(), Some("map"), "entry {}", r.id);
        assert!(r.map_feasible && r.map_cost == r.cost, "entry {}", r.id);
        assert!(!r.map_exchange, "entry {}", r.id);
    }
    let d = tmp();
    scn.planner.map_second_look = 0.0;
    run_in_pool(2, &scn, &opts(d.path()));
    let off = results::read_results(d.path()).expect("results");
    assert!(off.entries.iter().all(|r| !r.map_second_look));
    for (a, b) in res.entries.iter().zip(&off.entries) {
        assert_eq!(a.id, b.id);
        match (a.cost, b.cost) {
            (Some(x), Some(y)) => {
                assert!(x <= y, "entry {}: {x} > {y}", a.id);
                if a.map_second_look {
                    assert!(x < y, "entry {}: {x} is not below {y}", a.id);
                }
                if a.id == 21 {
                    assert!(x < 0.85 * y, "entry 21: {x} against {y}");
                }
                if a.id == 1039 {
                    assert!(x < 0.995 * y, "entry 1039: {x} against {y}");
                }
            }
            (None, Some(_)) => panic!("entry {} lost its path", a.id),
            _ => {}
        }
        // Up to the second look the two runs are the same run.
        if !a.map_exchange && !a.map_second_look {
            assert_eq!(a.cost, b.cost, "entry {}", a.id);
            assert_eq!(a.map_exchange, b.map_exchange, "entry {}", a.id);
        }
    }
}

#[test]
fn plan_from_the_sweep_reports_the_exchanged_path_of_an_entry() {
    // `plan --from` evaluates the sweep's path of an entry again and reports it when it
    // is cheaper than the entry's own search: for an entry the exchange improved, the
    // sweep's cost; without `--from`, the costlier path of its own search.
    let res = results::read_results(baseline()).expect("baseline results");
    let row = res
        .entries
        .iter()
        .find(|r| r.map_exchange)
        .expect("an entry the exchange improved");
    let swept = row.cost.expect("a cost");
    let d = tmp();
    let toml = d.path().join("scenario.toml");
    std::fs::write(&toml, scenario().to_toml()).expect("write scenario");
    let plan = |from: bool, out: &Path| -> serde_json::Value {
        let v3 = |v: [f64; 3]| format!("{},{},{}", v[0], v[1], v[2]);
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_needleplan"));
        cmd.arg("plan")
            .arg("-s")
            .arg(&toml)
            .arg(format!("--entry={}", v3(row.position)))
            .arg(format!("--heading={}", v3(row.heading)))
            .arg("--out")
            .arg(out);
        if from {
            cmd.arg("--from").arg(baseline());
        }
        let o = cmd.output().expect("run needleplan plan");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = std::fs::read_to_string(out.join("path.json")).expect("path.json");
        serde_json::from_str(&text).expect("path.json parses")
    };
    let cost = |v: &serde_json::Value| v["paths"]["map"]["cost"].as_f64();
    let with = plan(true, &d.path().join("with"));
    let own = plan(false, &d.path().join("own"));
    let c = cost(&with).expect("a map path with --from");
    assert!(
        (c - swept).abs() <= 1e-9 * swept,
        "{c} against the sweep's {swept}"
    );
    assert_eq!(with["best"], "map");
    let tol = scenario().planner.map_tolerance;
    assert!(
        cost(&own).is_none_or(|o| o > swept * (1.0 + 0.5 * tol)),
        "entry {}: its own search gives {:?}, the sweep {swept}",
        row.id,
        cost(&own)
    );
    // A sweep of another scenario is refused.
    let mut other = scenario();
    other.planner.map_tolerance = 0.02;
    std::fs::write(&toml, other.to_toml()).expect("write scenario");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_needleplan"))
        .args(["plan", "-s"])
        .arg(&toml)
        .arg(format!(
            "--entry={},{},{}",
            row.position[0], row.position[1], row.position[2]
        ))
        .arg("--from")
        .arg(baseline())
        .arg("--out")
        .arg(d.path().join("other"))
        .output()
        .expect("run needleplan plan");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("fingerprint"), "{err}");
}
