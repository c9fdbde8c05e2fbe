//! Shared test helpers: brute-force exact EDT (the oracle), exact point distances to
//! obstacle voxel centres, a synthetic phantom-like world, the MNI data folder and the
//! real 2 mm case prepared.
#![allow(dead_code, reason = "each test binary uses a subset of the helpers")]

use std::path::PathBuf;

use glam::DVec3;
use needleplan::field::{DistanceFields, FAR};
use needleplan::planner::World;
use needleplan::volume::{Grid, LabelVolume, Volume};
use needleplan::Scenario;
use rand::RngExt;
use rand_pcg::Pcg64Mcg;

/// A uniformly random unit vector (rejection sampling in the unit ball).
pub fn rand_unit(rng: &mut Pcg64Mcg) -> DVec3 {
    loop {
        let v = DVec3::new(
            rng.random::<f64>() * 2.0 - 1.0,
            rng.random::<f64>() * 2.0 - 1.0,
            rng.random::<f64>() * 2.0 - 1.0,
        );
        if v.length() > 0.1 && v.length() < 1.0 {
            return v.normalize();
        }
    }
}

/// World positions of the voxel centres where `mask` holds.
pub fn centres(mask: &[bool], grid: &Grid) -> Vec<DVec3> {
    (0..grid.len())
        .filter(|&i| mask[i])
        .map(|i| grid.world(grid.ijk(i)))
        .collect()
}

/// Exact distance (mm) from `p` to the nearest of `pts` (∞ when empty).
pub fn exact_dist(p: DVec3, pts: &[DVec3]) -> f64 {
    pts.iter()
        .map(|q| (*q - p).length_squared())
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

/// Brute-force EDT: at every voxel centre, the distance to the nearest obstacle centre.
pub fn brute_edt(mask: &[bool], grid: &Grid) -> Vec<f32> {
    let pts = centres(mask, grid);
    if pts.is_empty() {
        return vec![FAR; grid.len()];
    }
    (0..grid.len())
        .map(|i| exact_dist(grid.world(grid.ijk(i)), &pts) as f32)
        .collect()
}

/// Brute-force feature transform: at every voxel centre, the linear index of a nearest
/// obstacle centre (the first in `TieOrder` among equals, as the fast transform),
/// `u32::MAX` when there is none.
pub fn brute_features(mask: &[bool], grid: &Grid) -> Vec<u32> {
    let order = needleplan::field::TieOrder::of(grid);
    let idx: Vec<usize> = (0..grid.len()).filter(|&i| mask[i]).collect();
    let pts: Vec<DVec3> = idx.iter().map(|&i| grid.world(grid.ijk(i))).collect();
    (0..grid.len())
        .map(|i| {
            let p = grid.world(grid.ijk(i));
            let mut best = (f64::INFINITY, u32::MAX);
            for (&j, q) in idx.iter().zip(&pts) {
                let d = (*q - p).length_squared();
                if d < best.0 || (d == best.0 && order.before(j as u32, best.1)) {
                    best = (d, j as u32);
                }
            }
            best.1
        })
        .collect()
}

/// Distance fields and feature transforms of `masks` (one per class) by brute force.
pub fn brute_fields(masks: &[Vec<bool>], names: &[&str], grid: &Grid) -> DistanceFields {
    DistanceFields {
        grid: grid.clone(),
        names: names.iter().map(|s| s.to_string()).collect(),
        fields: masks.iter().map(|m| brute_edt(m, grid)).collect(),
        features: masks.iter().map(|m| brute_features(m, grid)).collect(),
    }
}

/// The synthetic phantom: ellipsoid brain (label 1), a ventricle blob (2) between the
/// top entry and the target, a vessel sphere (3) elsewhere, the target sphere (4).
pub struct Synthetic {
    pub vol: LabelVolume,
    pub entry: DVec3,
    pub target: DVec3,
}

pub fn synthetic_volume() -> Synthetic {
    let grid = Grid::axis_aligned(
        [53, 63, 58],
        DVec3::splat(2.0),
        DVec3::new(-52.0, -62.0, -57.0),
    );
    let target = DVec3::new(-10.0, -5.0, -8.0);
    let entry = DVec3::new(-10.0, -5.0, 48.0);
    let mut data = vec![0u32; grid.len()];
    for (i, d) in data.iter_mut().enumerate() {
        let p = grid.world(grid.ijk(i));
        if (p / DVec3::new(50.0, 60.0, 55.0)).length() < 1.0 {
            *d = 1;
        }
        if ((p - DVec3::new(-6.0, -5.0, 22.0)) / DVec3::new(5.0, 7.0, 5.0)).length() < 1.0 {
            *d = 2;
        }
        if (p - DVec3::new(20.0, 20.0, 20.0)).length() < 3.0 {
            *d = 3;
        }
        if (p - target).length() < 5.0 {
            *d = 4;
        }
    }
    Synthetic {
        vol: Volume { grid, data },
        entry,
        target,
    }
}

/// A scenario for the synthetic volume (target label 4 on the left, default parameters).
pub fn synthetic_scenario() -> Scenario {
    Scenario::default()
}

/// The mask and the name of each of the scenario's obstacle classes in `vol`.
pub fn obstacle_masks<'a>(scn: &'a Scenario, vol: &LabelVolume) -> (Vec<Vec<bool>>, Vec<&'a str>) {
    let obstacles = &scn.labels.obstacles;
    let masks = obstacles.iter().map(|o| vol.mask_of(&o.labels)).collect();
    let names = obstacles.iter().map(|o| o.name.as_str()).collect();
    (masks, names)
}

/// The synthetic world with brute-force fields; also returns the obstacle centres per class.
pub fn synthetic_world(scn: &Scenario) -> (World, Synthetic, Vec<Vec<DVec3>>) {
    let s = synthetic_volume();
    let (masks, names) = obstacle_masks(scn, &s.vol);
    let fields = brute_fields(&masks, &names, &s.vol.grid);
    let pts = masks.iter().map(|m| centres(m, &s.vol.grid)).collect();
    let w = needleplan::planner::build_world(scn, &s.vol, fields, None).expect("world");
    (w, s, pts)
}

/// The real 2 mm STN-left case (`scenarios/mni-stn-left-2mm.toml`), prepared: its
/// scenario and volume, fields, world and entries; `None` (with the reason printed)
/// when `../shared/data/mni-dbs/` is not there.
pub fn mni_stn_left_2mm() -> Option<(Scenario, needleplan::sweep::Prepared)> {
    mni_dir()?;
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/mni-stn-left-2mm.toml");
    let scn = Scenario::load(&path).expect("scenario");
    let prep = needleplan::sweep::prepare(&scn, None).expect("prepare");
    Some((scn, prep))
}

/// `../shared/data/mni-dbs/` beside the crate (CI) or two levels up (worktrees).
pub fn mni_dir() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for rel in ["../../shared/data/mni-dbs", "../shared/data/mni-dbs"] {
        let p = root.join(rel);
        if p.join("dbs_labels_2mm.nii.gz").exists() {
            return Some(p);
        }
    }
    eprintln!("skipping: ../shared/data/mni-dbs not found beside the crate");
    None
}

/// Every geometric promise of a returned path (D3, D4, D2), checked independently: it
/// starts at the entry (along `heading` when given), κ ≤ κ_max on every arc, continuous
/// and G1 at every vertex, every point (each 0.1 mm) farther than r_c from every obstacle
/// voxel centre of `pts`, `length` the arcs' sum, and it ends inside the target.
pub fn check_g1_path(
    world: &World,
    arcs: &[needleplan::geometry::Arc],
    length: f64,
    pts: &[Vec<DVec3>],
    entry: DVec3,
    heading: Option<DVec3>,
) {
    let first = arcs.first().expect("a path has edges");
    assert!((first.start - entry).length() < 1e-9, "starts at the entry");
    if let Some(h) = heading {
        assert!(
            first.head.angle_between(h) < 1e-6,
            "leaves along the entry heading"
        );
    }
    let mut len = 0.0;
    for (i, a) in arcs.iter().enumerate() {
        assert!(
            a.kappa <= world.needle.kappa_max + 1e-12,
            "κ = {} on edge {i}",
            a.kappa
        );
        len += a.length;
        if let Some(b) = arcs.get(i + 1) {
            assert!(
                (a.end() - b.start).length() < 1e-9,
                "continuous at vertex {i}"
            );
            let ang = a.end_heading().angle_between(b.head);
            assert!(ang < 1e-6, "G1 broken at vertex {i}: {ang} rad");
        }
        let n = (a.length / 0.1).ceil().max(1.0) as usize;
        for k in 0..=n {
            let q = a.point_at(a.length * k as f64 / n as f64);
            for class in pts {
                let d = exact_dist(q, class);
                assert!(
                    d > world.cost.r_c,
                    "edge {i} passes {d} mm from an obstacle centre"
                );
            }
        }
    }
    assert!((len - length).abs() < 1e-6 * len.max(1.0));
    assert!(
        world.in_goal(arcs.last().unwrap().end()),
        "ends inside the target"
    );
}
