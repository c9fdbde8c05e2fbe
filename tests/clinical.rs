//! Clinical targets (`planner::finish`, `scenario::clinical`): every reported path of a
//! sweep to a target point, with a final straight segment and (or not) an approach
//! cone, checked by brute force on the phantom and on the real 2 mm case: it starts at
//! the entry along its heading, κ ≤ κ_max, G1, clear by r_c every 0.1 mm against every
//! obstacle voxel centre, its cost the literal eq. 3, its tip within the tolerance of
//! the point, its last L mm one straight segment (collinear within 1e-6 mm) inside the
//! cone. And: an AC-PC target from markups equals the same point in world mm; bad
//! clinical keys get one error naming them.

mod common;

use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;
use needleplan::gpu::Backend;
use needleplan::scenario::clinical::{AcpcFiducials, Approach};
use needleplan::sweep::{self, results, SweepOptions};
use needleplan::Scenario;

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

/// The phantom's left STN: a voxel centre near its middle.
const PHANTOM_POINT: [f64; 3] = [-11.0, -13.0, -7.0];

fn phantom_point(l: f64, approach: Option<Approach>) -> Scenario {
    let mut scn = Scenario::default();
    scn.entry.stride = 6;
    scn.planner.iterations = 150;
    scn.planner.max_iterations = 150;
    scn.target.point = Some(PHANTOM_POINT);
    scn.target.final_straight_mm = l;
    scn.target.approach = approach;
    scn
}

/// Obstacle voxel centres per class, bucketed for exact "nearest within reach" queries.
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

/// The arcs of a stored path: start, heading, κ and length from the record, the
/// bending plane from the next arc's start (or the polyline's end).
fn arcs_of(p: &results::PathRecord) -> Vec<needleplan::geometry::Arc> {
    (0..p.arcs.len())
        .map(|i| {
            let a = &p.arcs[i];
            let end = match p.arcs.get(i + 1) {
                Some(n) => DVec3::from_array(n.start),
                None => DVec3::from_array(*p.polyline.last().expect("polyline")),
            };
            let start = DVec3::from_array(a.start);
            let head = DVec3::from_array(a.heading);
            if a.curvature == 0.0 {
                return needleplan::geometry::Arc {
                    start,
                    head,
                    kappa: 0.0,
                    length: a.length,
                    normal: DVec3::ZERO,
                };
            }
            let arc = needleplan::geometry::Arc::curve(start, head, end).expect("end ahead");
            assert!((arc.kappa - a.curvature).abs() < 1e-6 && (arc.length - a.length).abs() < 1e-6);
            arc
        })
        .collect()
}

/// Sweeps `scn` into a temporary folder and checks every reported path by brute force;
/// returns (paths, methods).
fn sweep_and_check(scn: &Scenario) -> (usize, HashMap<String, usize>) {
    let dir = tempfile::tempdir().expect("tempdir");
    let rep = sweep::run_sweep(scn, &opts(dir.path())).expect("sweep");
    rep.summary.expect("a complete run");
    let prep = sweep::prepare(scn, None).expect("prepare");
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
    let brute = needleplan::cost::brute::BruteEvaluator::new(scn, &prep.vol, &scn.cost)
        .expect("brute-force evaluator");
    let res = results::read_results(dir.path()).expect("results");
    let rows: HashMap<usize, &results::EntryRow> = res.entries.iter().map(|r| (r.id, r)).collect();
    #[derive(serde::Deserialize)]
    struct Item {
        id: usize,
        path: results::PathRecord,
    }
    let text = std::fs::read_to_string(dir.path().join("paths.json")).expect("paths.json");
    let items: Vec<Item> = serde_json::from_str(&text).expect("paths.json parses");
    let t = DVec3::from_array(scn.target.point.expect("a point target"));
    let tol = scn.target.tolerance_mm.unwrap_or(1.0);
    let l = scn.target.final_straight_mm;
    let cone = scn.target.approach.map(|a| {
        (
            DVec3::from_array(a.direction).normalize(),
            a.max_angle_deg.to_radians().cos(),
        )
    });
    let csv = std::fs::read_to_string(dir.path().join("results.csv")).expect("csv");
    assert!(
        csv.lines().next().expect("header").ends_with(
            "tip_error_mm,final_heading_x,final_heading_y,final_heading_z,approach_angle_deg,final_straight_mm,in_target_mm"
        ),
        "the clinical columns close the header"
    );
    let mut methods = HashMap::new();
    for it in &items {
        let row = rows[&it.id];
        *methods.entry(it.path.method.clone()).or_insert(0) += 1;
        let arcs = arcs_of(&it.path);
        let entry = DVec3::from_array(row.position);
        let head = DVec3::from_array(row.heading).normalize();
        assert!(
            (arcs[0].start - entry).length() < 1e-9,
            "entry {}: start",
            it.id
        );
        if it.path.method != "line" {
            assert!(
                arcs[0].head.dot(head) > 1.0 - 1e-9,
                "entry {}: start heading",
                it.id
            );
        }
        let mut s0 = 0.0;
        let mut literal = 0.0;
        let l_min = (t - entry).length();
        for (i, a) in arcs.iter().enumerate() {
            assert!(
                a.kappa <= scn.needle.kappa_max * (1.0 + 1e-9),
                "entry {}: κ {}",
                it.id,
                a.kappa
            );
            if let Some(b) = arcs.get(i + 1) {
                assert!(
                    (a.end() - b.start).length() < 1e-6,
                    "entry {} joint {i}: gap",
                    it.id
                );
                assert!(
                    a.end_heading().angle_between(b.head) < 1e-6,
                    "entry {} joint {i}: G1",
                    it.id
                );
            }
            let n = (a.length / 0.1).ceil().max(1.0) as usize;
            for k in 0..=n {
                let q = a.point_at(a.length * k as f64 / n as f64);
                for b in &buckets {
                    let d = b.near_dist(q);
                    assert!(d > r_c, "entry {} arc {i}: {d} mm from an obstacle", it.id);
                }
            }
            literal += brute
                .evaluate_one(&needleplan::cost::EdgeQuery { arc: *a, s0, l_min })
                .eval
                .cost;
            s0 += a.length;
        }
        let rel = (literal - it.path.cost).abs() / literal;
        assert!(
            rel <= 1e-9,
            "entry {}: cost {} against {literal}",
            it.id,
            it.path.cost
        );
        // The end: tip, final straight, cone.
        let last = arcs.last().expect("arcs");
        let tip = last.end();
        assert!(
            (tip - t).length() <= tol,
            "entry {}: tip {} mm off",
            it.id,
            (tip - t).length()
        );
        let u = last.end_heading();
        if l > 0.0 {
            // The last L mm: every point on the line through the tip along u.
            let total: f64 = arcs.iter().map(|a| a.length).sum();
            let mut s = 0.0;
            for a in &arcs {
                let n = (a.length / 0.05).ceil().max(1.0) as usize;
                for k in 0..=n {
                    let at = s + a.length * k as f64 / n as f64;
                    if at >= total - l {
                        let q = a.point_at(a.length * k as f64 / n as f64);
                        let off = (q - tip) - (q - tip).dot(u) * u;
                        assert!(
                            off.length() < 1e-6,
                            "entry {}: {} mm off the final line",
                            it.id,
                            off.length()
                        );
                    }
                }
                s += a.length;
            }
            let e = row.end.as_ref().expect("the clinical columns");
            assert!(e.final_straight_mm.expect("a final straight") >= l - 1e-6);
        }
        if let Some((axis, cos)) = cone {
            assert!(
                u.dot(axis) >= cos - 1e-9,
                "entry {}: heading out of the cone",
                it.id
            );
        }
        let e = row.end.as_ref().expect("the clinical columns");
        assert!(e.tip_error_mm.expect("a tip error") <= tol);
    }
    (items.len(), methods)
}

#[test]
fn phantom_point_target_paths_pass_brute_force_checks() {
    for approach in [
        None,
        Some(Approach {
            direction: [0.226, -0.487, -0.843],
            max_angle_deg: 20.0,
        }),
    ] {
        let (n, methods) = sweep_and_check(&phantom_point(10.0, approach));
        eprintln!("phantom, cone {approach:?}: {n} paths {methods:?}");
        assert!(n > 20, "too few paths to check: {n}");
        assert!(methods.contains_key("map"), "{methods:?}");
    }
    // L = 0: the tip at the point, any final heading.
    let (n, _) = sweep_and_check(&phantom_point(0.0, None));
    assert!(n > 20);
}

#[test]
fn real_2mm_point_target_paths_pass_brute_force_checks() {
    if common::mni_dir().is_none() {
        return;
    }
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios/mni-stn-left-2mm-point.toml");
    let scn = Scenario::load(&path).expect("scenario");
    let (n, methods) = sweep_and_check(&scn);
    eprintln!("real 2 mm point target: {n} paths {methods:?}");
    assert!(n > 800, "{n} paths");
}

#[test]
fn an_acpc_target_from_markups_equals_the_same_point_in_world_mm() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Fiducials in RAS, written as LPS control points as Slicer does.
    let f = AcpcFiducials {
        ac: [-0.3, 1.9, -4.4],
        pc: [0.1, -24.6, -1.7],
        midline: [0.4, -9.0, 45.0],
    };
    let lps = |p: [f64; 3]| [-p[0], -p[1], p[2]];
    let doc = serde_json::json!({"markups": [{"type": "Fiducial", "coordinateSystem": "LPS",
        "controlPoints": [
            {"label": "AC", "position": lps(f.ac)},
            {"label": "PC", "position": lps(f.pc)},
            {"label": "MS", "position": lps(f.midline)}]}]});
    std::fs::write(dir.path().join("acpc.mrk.json"), doc.to_string()).expect("write");
    let mut a = Scenario::default();
    a.base_dir = dir.path().to_path_buf();
    a.target.acpc_markups = Some("acpc.mrk.json".into());
    a.target.point_acpc = Some([-11.0, 0.5, -3.0]);
    let w = a.target_point().expect("acpc").expect("a point");
    let mut b = Scenario::default();
    b.target.point = Some(w.to_array());
    let mut c = Scenario::default();
    c.target.acpc = Some(f);
    c.target.point_acpc = a.target.point_acpc;
    let wc = c.target_point().expect("acpc").expect("a point");
    assert!((w - wc).length() < 1e-9, "{w} {wc}");
    // The worlds plan to the same point.
    let wa = sweep::prepare(&a, None).expect("prepare").world;
    let wb = sweep::prepare(&b, None).expect("prepare").world;
    assert!((wa.goal_point - wb.goal_point).length() < 1e-9);
    assert!((wa.goal_point - w).length() < 1e-9);
}

#[test]
fn bad_clinical_keys_get_one_error_naming_them() {
    let err = |scn: Scenario| scn.validate().unwrap_err().to_string();
    let mut s = Scenario::default();
    s.target.point = Some(PHANTOM_POINT);
    s.target.approach = Some(Approach {
        direction: [0.0, 0.0, -1.0],
        max_angle_deg: 95.0,
    });
    assert!(err(s.clone()).contains("target.approach.max_angle_deg"));
    s.target.approach = Some(Approach {
        direction: [0.0, 0.0, 0.0],
        max_angle_deg: 10.0,
    });
    assert!(err(s.clone()).contains("target.approach.direction"));
    s.target.approach = None;
    s.target.final_straight_mm = -1.0;
    assert!(err(s.clone()).contains("target.final_straight_mm"));
    s.target.final_straight_mm = 0.0;
    s.target.point_acpc = Some([1.0, 2.0, 3.0]);
    assert!(err(s.clone()).contains("use one"));
    s.target.point = None;
    assert!(err(s.clone()).contains("fiducials"));
    s.target.acpc = Some(AcpcFiducials {
        ac: [0.0, 10.0, 0.0],
        pc: [0.0, -10.0, 0.0],
        midline: [0.0, 30.0, 0.0],
    });
    assert!(err(s.clone()).contains("collinear"));
    // A point outside the volume is refused when the world is built.
    let mut o = Scenario::default();
    o.target.point = Some([0.0, 0.0, 200.0]);
    let e = sweep::prepare(&o, None).err().expect("refused").to_string();
    assert!(e.contains("target point") && e.contains("outside"), "{e}");
}

#[test]
fn acpc_command_prints_the_world_point_and_refuses_collinear_fiducials() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scn = dir.path().join("acpc.toml");
    let write = |midline: &str| {
        std::fs::write(
            &scn,
            format!(
                "name = \"acpc\"\n[target]\npoint_acpc = [-12.0, -2.0, -4.0]\nacpc = {{ ac = [0.5, 1.5, -4.0], pc = [0.5, -24.5, -2.0], midline = {midline} }}\n"
            ),
        )
        .expect("write");
    };
    write("[0.5, -10.0, 40.0]");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_needleplan"))
        .args(["acpc", "-s"])
        .arg(&scn)
        .output()
        .expect("run");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    // The hand-computed point of `scenario::clinical`'s test: MCP (0.5, −11.5, −3) −12 x
    // − 2 y − 4 z with y = (0, 13, −1)/√170, z = (0, 1, 13)/√170.
    let s = 170f64.sqrt();
    let want = format!(
        "target point: world ({:.3}, {:.3}, {:.3}) mm",
        -11.5,
        -11.5 - 30.0 / s,
        -3.0 - 50.0 / s
    );
    assert!(text.contains(&want), "{text} lacks {want}");
    write("[0.5, -50.5, 0.0]");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_needleplan"))
        .args(["acpc", "-s"])
        .arg(&scn)
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("collinear"), "{err}");
}
