//! GPU edge evaluator against its CPU twin (D9): random batches on a phantom-like grid,
//! real batches recorded from the planner on the phantom, and edges in planes of voxel
//! centres on the phantom stored in two voxel orders (the same costs in both, the GPU's
//! as the CPU's).
//!
//! Tolerances: f_D and cost within 1e-5 relative (1e-6 absolute near 0), min_dist
//! within 1e-4 mm, element counts equal. Exact clearance (the default): collision flags
//! equal on every edge (0 flips); colliding edges have no cost on either side. Bound
//! only: flags equal except where the CPU's safe clearance lies within 1e-3 mm of r_c
//! (counted; must stay rare), and colliding edges whose cost sits near the pole of g
//! get 1e-3 relative (counted; see `compare`).

mod common;

use std::sync::Mutex;

use common::*;
use glam::DVec3;
use needleplan::cost::{CpuEvaluator, EdgeEval, EdgeEvaluator, EdgeQuery, GpuEvaluator};
use needleplan::field::naive::exact_edt_mm;
use needleplan::field::DistanceFields;
use needleplan::geometry::Arc;
use needleplan::scenario::{Clearance, CostParams};
use needleplan::Scenario;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Half-width of the band around r_c where a flag may differ (mm).
const FLAG_BAND_MM: f64 = 1e-3;

/// A random edge: start in (and a little beyond) the grid box, straight or curved,
/// 0.5–90 mm long (so some leave the grid and some cross obstacles), random s0, L_min.
fn rand_query(rng: &mut Pcg64Mcg) -> EdgeQuery {
    loop {
        let a = DVec3::new(
            rng.random::<f64>() * 120.0 - 60.0,
            rng.random::<f64>() * 140.0 - 70.0,
            rng.random::<f64>() * 130.0 - 65.0,
        );
        let len = 0.5 + rng.random::<f64>() * 89.5;
        let h = rand_unit(rng);
        let arc = if rng.random::<f64>() < 0.3 {
            Some(Arc::line(a, a + len * h))
        } else {
            let bend = rng.random::<f64>() * 0.8;
            Arc::curve(a, h, a + len * (h + bend * rand_unit(rng)).normalize())
        };
        let Some(arc) = arc else { continue };
        if arc.kappa > 0.1 {
            continue;
        }
        return EdgeQuery {
            arc,
            s0: rng.random::<f64>() * 120.0,
            l_min: 10.0 + rng.random::<f64>() * 110.0,
        };
    }
}

fn close(g: f64, c: f64) -> bool {
    (g - c).abs() <= 1e-5 * c.abs() || (g - c).abs() <= 1e-6
}

/// Counts of one comparison.
#[derive(Debug, Default)]
struct Tally {
    edges: usize,
    colliding: usize,
    flag_flips_in_band: usize,
    /// Colliding edges that needed the looser cost tolerance.
    loose_colliding: usize,
}

/// Compares GPU and CPU on `batch`; panics on a disagreement outside tolerance.
fn compare(
    fields: &DistanceFields,
    cost: &CostParams,
    gpu: &GpuEvaluator,
    batch: &[EdgeQuery],
    tally: &mut Tally,
) {
    let cpu = CpuEvaluator::new(fields, cost).expect("cpu evaluator");
    let band = |dr: f64| {
        CpuEvaluator::new(
            fields,
            &CostParams {
                r_c: cost.r_c + dr,
                ..cost.clone()
            },
        )
        .expect("cpu")
    };
    let (lo, hi) = (band(-FLAG_BAND_MM), band(FLAG_BAND_MM));
    let mut c: Vec<EdgeEval> = Vec::new();
    let mut g: Vec<EdgeEval> = Vec::new();
    let mut c_lo = Vec::new();
    let mut c_hi = Vec::new();
    cpu.evaluate(batch, &mut c).expect("cpu eval");
    gpu.evaluate(batch, &mut g).expect("gpu eval");
    lo.evaluate(batch, &mut c_lo).expect("cpu eval");
    hi.evaluate(batch, &mut c_hi).expect("cpu eval");
    assert_eq!(c.len(), batch.len());
    assert_eq!(g.len(), batch.len());
    let n_o = fields.classes();
    let exact = cost.clearance == Clearance::Exact;
    for (i, q) in batch.iter().enumerate() {
        let (c, g) = (&c[i], &g[i]);
        assert_eq!(g.elements, c.elements, "edge {i} {q:?}: elements");
        if exact {
            assert_eq!(
                g.collides, c.collides,
                "edge {i} {q:?}: exact collision flag flipped"
            );
            tally.edges += 1;
            tally.colliding += usize::from(c.collides);
            if c.collides {
                assert!(g.cost.is_infinite() && c.cost.is_infinite());
                continue;
            }
        }
        if !(close(g.f_d, c.f_d) && close(g.cost, c.cost)) {
            // An element of a colliding edge can sit where g(d) = (ε−r_c)/(d−r_c) is
            // near its pole, which multiplies f32 rounding of d by up to 1e3; the
            // planner discards such edges, so their cost gets 1e-3 relative.
            let loose = |g: f64, c: f64| (g - c).abs() <= 1e-3 * c.abs();
            assert!(
                c.collides && loose(g.f_d, c.f_d) && loose(g.cost, c.cost),
                "edge {i} {q:?}: f_D gpu {} cpu {}, cost gpu {} cpu {}, collides {}",
                g.f_d,
                c.f_d,
                g.cost,
                c.cost,
                c.collides
            );
            tally.loose_colliding += 1;
        }
        for k in 0..n_o {
            let (gd, cd) = (g.min_dist[k] as f64, c.min_dist[k] as f64);
            assert!(
                (gd - cd).abs() <= 1e-4,
                "edge {i} {q:?}: min_dist[{k}] gpu {gd} cpu {cd}"
            );
        }
        if exact {
            continue;
        }
        tally.edges += 1;
        tally.colliding += usize::from(c.collides);
        if g.collides != c.collides {
            let in_band = c_lo[i].collides != c_hi[i].collides;
            assert!(
                in_band,
                "edge {i} {q:?}: collision gpu {} cpu {} outside the band",
                g.collides, c.collides
            );
            tally.flag_flips_in_band += 1;
        }
    }
}

/// Fields of the synthetic phantom by the exact EDT; `extra` adds the target as a
/// third obstacle class.
fn synthetic_fields(extra: bool) -> (DistanceFields, CostParams) {
    let scn = synthetic_scenario();
    let s = synthetic_volume();
    let mut masks: Vec<Vec<bool>> = scn
        .labels
        .obstacles
        .iter()
        .map(|o| s.vol.mask_of(&o.labels))
        .collect();
    let mut names: Vec<String> = scn
        .labels
        .obstacles
        .iter()
        .map(|o| o.name.clone())
        .collect();
    if extra {
        masks.push(s.vol.mask_of(&[4]));
        names.push("target".into());
    }
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let fields = DistanceFields::from_masks(&s.vol.grid, &names, &masks).expect("fields");
    // The EDT is the exact one of the oracle.
    for (f, m) in fields.fields.iter().zip(&masks) {
        assert_eq!(f.len(), exact_edt_mm(m, &s.vol.grid).len());
    }
    (fields, scn.cost.clone())
}

#[test]
fn gpu_matches_cpu_on_random_batches() {
    let Some(ctx) = needleplan::gpu::test_context() else {
        return;
    };
    let mut tally = Tally::default();
    for (extra, seeds) in [(false, 0..6u64), (true, 6..12u64)] {
        let (fields, mut cost) = synthetic_fields(extra);
        for seed in seeds {
            let mut rng = Pcg64Mcg::seed_from_u64(seed);
            // Vary the cost parameters a little so r_c and ε_d are not one fixed pair.
            cost.r_c = 1.0 + rng.random::<f64>();
            cost.epsilon_d = cost.r_c + 2.0 + rng.random::<f64>() * 8.0;
            // Both clearance models: exact on even seeds, the bound on odd ones.
            cost.clearance = if seed % 2 == 0 {
                Clearance::Exact
            } else {
                Clearance::Bound
            };
            let gpu = GpuEvaluator::new(&ctx, &fields, &cost).expect("gpu evaluator");
            let n = 200 + (seed as usize % 3) * 300;
            let batch: Vec<EdgeQuery> = (0..n).map(|_| rand_query(&mut rng)).collect();
            compare(&fields, &cost, &gpu, &batch, &mut tally);
        }
    }
    eprintln!("random batches: {tally:?}");
    assert!(
        tally.colliding > tally.edges / 50,
        "too few colliding edges to test flags: {tally:?}"
    );
    assert!(
        tally.colliding < tally.edges,
        "every edge collides: {tally:?}"
    );
    assert!(
        tally.flag_flips_in_band * 1000 <= tally.edges,
        "flag flips not rare: {tally:?}"
    );
    assert!(
        tally.loose_colliding * 100 <= tally.colliding,
        "loose tolerance not rare: {tally:?}"
    );
}

/// Passes batches to the CPU evaluator and keeps a copy of each.
struct Recorder<'a> {
    inner: CpuEvaluator<'a>,
    batches: Mutex<Vec<Vec<EdgeQuery>>>,
}

impl EdgeEvaluator for Recorder<'_> {
    fn evaluate(&self, edges: &[EdgeQuery], out: &mut Vec<EdgeEval>) -> needleplan::Result<()> {
        self.batches
            .lock()
            .expect("recorder lock")
            .push(edges.to_vec());
        self.inner.evaluate(edges, out)
    }
}

#[test]
fn gpu_matches_cpu_on_batches_recorded_from_the_phantom_planner() {
    let Some(ctx) = needleplan::gpu::test_context() else {
        return;
    };
    let mut scn = Scenario::default();
    scn.planner.iterations = 150;
    scn.planner.max_iterations = 300;
    let prep = needleplan::sweep::prepare(&scn, None).expect("prepare phantom");
    let world = &prep.world;
    let rec = Recorder {
        inner: CpuEvaluator::new(&world.fields, &scn.cost).expect("cpu"),
        batches: Mutex::new(Vec::new()),
    };
    let step = (prep.entries.len() / 24).max(1);
    let tasks: Vec<(DVec3, DVec3, u64)> = prep
        .entries
        .iter()
        .step_by(step)
        .map(|e| {
            (
                e.pos,
                e.headings[0],
                needleplan::sweep::entry_seed(7, e.pos, 0),
            )
        })
        .collect();
    needleplan::planner::plan_lockstep(world, &rec, &tasks, 8).expect("plan");
    let batches = rec.batches.into_inner().expect("recorder lock");
    assert!(
        batches.len() > 100,
        "expected many rounds, got {}",
        batches.len()
    );
    let mut tally = Tally::default();
    // Rounds are concatenated into larger batches (the evaluators are per-edge).
    let joined: Vec<EdgeQuery> = batches.iter().flatten().copied().collect();
    for clearance in [Clearance::Exact, Clearance::Bound] {
        let cost = CostParams {
            clearance,
            ..scn.cost.clone()
        };
        let gpu = GpuEvaluator::new(&ctx, &world.fields, &cost).expect("gpu evaluator");
        for b in joined.chunks(4096) {
            compare(&world.fields, &cost, &gpu, b, &mut tally);
        }
    }
    eprintln!("recorded batches: {tally:?}");
    assert!(
        tally.colliding > 0 && tally.colliding < tally.edges,
        "{tally:?}"
    );
    assert!(
        tally.flag_flips_in_band * 1000 <= tally.edges,
        "flag flips not rare: {tally:?}"
    );
}

/// The synthetic fields stored with x reversed (and the affine to match): the same
/// anatomy in another voxel order.
fn flipped(fields: &DistanceFields) -> DistanceFields {
    let g = &fields.grid;
    let d = g.dims;
    let flip = glam::DMat4::from_cols(
        glam::DVec4::new(-1.0, 0.0, 0.0, 0.0),
        glam::DVec4::Y,
        glam::DVec4::Z,
        glam::DVec4::new((d[0] - 1) as f64, 0.0, 0.0, 1.0),
    );
    let grid = needleplan::volume::Grid {
        dims: d,
        world_from_voxel: g.world_from_voxel * flip,
    };
    let masks: Vec<Vec<bool>> = fields
        .fields
        .iter()
        .map(|f| {
            let mut m = vec![false; g.len()];
            for (i, &v) in f.iter().enumerate() {
                let [x, y, z] = g.ijk(i);
                m[grid.index(d[0] - 1 - x, y, z)] = v == 0.0;
            }
            m
        })
        .collect();
    let names: Vec<&str> = fields.names.iter().map(String::as_str).collect();
    DistanceFields::from_masks(&grid, &names, &masks).expect("fields")
}

/// Edges that lie in planes of voxel centres (x constant on a voxel centre), where an
/// element point lies on the face of two trilinear cells: the evaluators take the cell
/// on the world's + side, so the costs do not depend on the voxel order (CPU, within
/// 1e-9), and the GPU takes the same cell as the CPU.
#[test]
fn edges_in_voxel_planes_cost_the_same_in_any_storage_and_on_the_gpu() {
    // The phantom: thin vessels, where the candidates of the two cells differ.
    let scn = Scenario::default();
    let vol = needleplan::volume::phantom::generate(2.0);
    let fields = needleplan::field::compute_fields(&scn, &vol, None).expect("fields");
    let cost = scn.cost.clone();
    let other = flipped(&fields);
    let g = &fields.grid;
    let mut rng = Pcg64Mcg::seed_from_u64(41);
    let near: Vec<usize> = (0..g.len())
        .filter(|&i| fields.fields.iter().any(|f| f[i] == 0.0))
        .collect();
    let batch: Vec<EdgeQuery> = (0..4000)
        .filter_map(|_| {
            // Near an obstacle voxel (where the candidate distance counts), on the
            // plane of voxel centres of one a few voxels from it.
            let o = near[(rng.random::<f64>() * near.len() as f64) as usize];
            let [i, j, k] = g.ijk(o);
            let i = (i as f64 + (rng.random::<f64>() * 9.0).floor() - 4.0)
                .clamp(1.0, (g.dims[0] - 2) as f64);
            let c = g.world([i as usize, j, k]);
            let a = c + DVec3::new(
                0.0,
                rng.random::<f64>() * 24.0 - 12.0,
                rng.random::<f64>() * 24.0 - 12.0,
            );
            let h =
                DVec3::new(0.0, rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5).normalize();
            let t =
                a + 30.0 * DVec3::new(0.0, rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5);
            let arc = if rng.random::<f64>() < 0.3 {
                Arc::line(a, t)
            } else {
                Arc::curve(a, h, t)?
            };
            (arc.kappa <= 0.1 && arc.length > 1.0).then_some(EdgeQuery {
                arc,
                s0: rng.random::<f64>() * 50.0,
                l_min: 60.0,
            })
        })
        .take(400)
        .collect();
    assert_eq!(batch.len(), 400);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    CpuEvaluator::new(&fields, &cost)
        .unwrap()
        .evaluate(&batch, &mut a)
        .unwrap();
    CpuEvaluator::new(&other, &cost)
        .unwrap()
        .evaluate(&batch, &mut b)
        .unwrap();
    let mut free = 0;
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x.collides, y.collides, "edge {i}");
        if x.collides {
            continue;
        }
        free += 1;
        assert!(
            (x.cost - y.cost).abs() <= 1e-9 * x.cost,
            "edge {i}: cost {} vs {} stored flipped",
            x.cost,
            y.cost
        );
        for k in 0..fields.classes() {
            assert!(
                (x.min_dist[k] - y.min_dist[k]).abs() <= 1e-5 * x.min_dist[k],
                "edge {i}"
            );
        }
    }
    assert!(free > 50, "only {free} clear edges");
    eprintln!("{free} clear edges");
    let Some(ctx) = needleplan::gpu::test_context() else {
        return;
    };
    let mut tally = Tally::default();
    for f in [&fields, &other] {
        let gpu = GpuEvaluator::new(&ctx, f, &cost).expect("gpu evaluator");
        compare(f, &cost, &gpu, &batch, &mut tally);
    }
    eprintln!("edges in voxel planes: {tally:?}");
}
