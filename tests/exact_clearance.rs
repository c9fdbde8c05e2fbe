//! Exact clearance (D2): the feature transform (CPU against brute force, GPU against
//! CPU, chunked too), exact point and piece distances against brute force, the exact
//! evaluator's collisions and path minima against dense brute-force sampling, and the
//! straight-feasibility recount on the real 2 mm STN case.

mod common;

use common::{
    brute_edt, centres, exact_dist, mni_stn_left_2mm, rand_unit, synthetic_scenario,
    synthetic_world,
};
use glam::{DMat4, DVec3, DVec4};
use needleplan::cost::brute::BruteEvaluator;
use needleplan::cost::{CpuEvaluator, EdgeEvaluator, EdgeQuery};
use needleplan::field::cpu::{edt_ft, NO_FEATURE};
use needleplan::field::exact::{site_piece_dist2, ExactDistance};
use needleplan::field::{DistanceFields, EdtPipeline};
use needleplan::geometry::Arc;
use needleplan::scenario::Clearance;
use needleplan::volume::Grid;
use needleplan::Scenario;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

fn random_mask(rng: &mut Pcg64Mcg, n: usize, density: f64) -> Vec<bool> {
    (0..n).map(|_| rng.random::<f64>() < density).collect()
}

fn grids() -> Vec<Grid> {
    let rot = DMat4::from_cols(
        DVec4::new(0.0, -1.5, 0.0, 0.0),
        DVec4::new(1.0, 0.0, 0.0, 0.0),
        DVec4::new(0.0, 0.0, -1.25, 0.0),
        DVec4::new(3.0, 4.0, -5.0, 1.0),
    );
    vec![
        Grid::axis_aligned([17, 11, 13], DVec3::splat(2.0), DVec3::ZERO),
        Grid::axis_aligned(
            [9, 14, 12],
            DVec3::new(1.0, 1.5, 0.75),
            DVec3::new(-3.0, 2.0, 1.0),
        ),
        Grid {
            dims: [12, 10, 9],
            world_from_voxel: rot,
        },
        Grid::axis_aligned([30, 1, 7], DVec3::ONE, DVec3::ZERO),
    ]
}

#[test]
fn cpu_feature_transform_points_at_a_nearest_obstacle_voxel_centre() {
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    for grid in grids() {
        for density in [0.002, 0.02, 0.2] {
            let mask = random_mask(&mut rng, grid.len(), density);
            let (d, f) = edt_ft(&mask, &grid).unwrap();
            let want = brute_edt(&mask, &grid);
            let any = mask.iter().any(|&m| m);
            for i in 0..grid.len() {
                assert!(
                    (d[i] - want[i]).abs() <= 1e-4 * want[i].max(1.0),
                    "distance at {i}"
                );
                if !any {
                    assert_eq!(f[i], NO_FEATURE);
                    continue;
                }
                let fi = f[i] as usize;
                assert!(
                    mask[fi],
                    "feature {fi} of voxel {i} is not an obstacle voxel"
                );
                let df = (grid.world(grid.ijk(fi)) - grid.world(grid.ijk(i))).length();
                assert!(
                    (df - want[i] as f64).abs() <= 1e-4 * df.max(1.0),
                    "feature not nearest at {i}: {df} vs {}",
                    want[i]
                );
            }
        }
    }
}

/// The same voxels stored otherwise: new axis b holds old axis `perm[b]`, reversed
/// where `flip[b]`, with the affine to match. Returns the grid, the mask and, per old
/// voxel, its new linear index.
fn restored(
    grid: &Grid,
    mask: &[bool],
    perm: [usize; 3],
    flip: [bool; 3],
) -> (Grid, Vec<bool>, Vec<usize>) {
    let d = grid.dims;
    let nd: [usize; 3] = std::array::from_fn(|b| d[perm[b]]);
    // Old voxel v = M·u + t for new voxel u.
    let mut cols = [DVec4::ZERO; 4];
    cols[3].w = 1.0;
    for b in 0..3 {
        let mut c = DVec4::ZERO;
        c[perm[b]] = if flip[b] { -1.0 } else { 1.0 };
        cols[b] = c;
        if flip[b] {
            cols[3][perm[b]] = (nd[b] - 1) as f64;
        }
    }
    let m = DMat4::from_cols(cols[0], cols[1], cols[2], cols[3]);
    let g = Grid {
        dims: nd,
        world_from_voxel: grid.world_from_voxel * m,
    };
    let mut to = vec![0; grid.len()];
    let mut nm = vec![false; grid.len()];
    for (i, slot) in to.iter_mut().enumerate() {
        let v = grid.ijk(i);
        let u: [usize; 3] = std::array::from_fn(|b| {
            if flip[b] {
                nd[b] - 1 - v[perm[b]]
            } else {
                v[perm[b]]
            }
        });
        let j = g.index(u[0], u[1], u[2]);
        *slot = j;
        nm[j] = mask[i];
    }
    (g, nm, to)
}

/// Ties among equidistant obstacle voxels go by world position, so the features (as
/// world points) do not depend on the storage order, and they are the first of all the
/// nearest voxels in that order (brute force), on grids with exact arithmetic where
/// ties are common.
#[test]
fn features_are_the_first_nearest_voxel_by_world_position_in_any_storage() {
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let grids = [
        Grid::axis_aligned([11, 9, 8], DVec3::splat(2.0), DVec3::new(-7.0, 3.0, 1.0)),
        Grid::axis_aligned([9, 7, 10], DVec3::new(1.0, 1.5, 0.75), DVec3::ZERO),
    ];
    let storages = [
        ([0, 1, 2], [true, false, false]),
        ([0, 2, 1], [false, true, false]),
        ([2, 0, 1], [true, true, true]),
    ];
    for grid in grids {
        for density in [0.01, 0.05, 0.3] {
            let mask = random_mask(&mut rng, grid.len(), density);
            let (d, f) = edt_ft(&mask, &grid).unwrap();
            assert_eq!(
                f,
                common::brute_features(&mask, &grid),
                "brute force, density {density}"
            );
            for (perm, flip) in storages {
                let (g2, m2, to) = restored(&grid, &mask, perm, flip);
                let (d2, f2) = edt_ft(&m2, &g2).unwrap();
                for i in 0..grid.len() {
                    let j = to[i];
                    assert_eq!(d[i], d2[j], "distance at {i}, storage {perm:?} {flip:?}");
                    assert_eq!(
                        grid.world(grid.ijk(f[i] as usize)),
                        g2.world(g2.ijk(f2[j] as usize)),
                        "feature at {i}, storage {perm:?} {flip:?}, density {density}"
                    );
                }
            }
        }
    }
}

#[test]
fn gpu_feature_transform_equals_cpu_chunked_and_not() {
    let Some(ctx) = needleplan::gpu::test_context() else {
        return;
    };
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let grid = Grid::axis_aligned([23, 19, 17], DVec3::splat(2.0), DVec3::ZERO);
    let pipe = EdtPipeline::new(&ctx).unwrap();
    let small = EdtPipeline::new(&ctx)
        .unwrap()
        .with_chunk_limit(23 * 19 * 17);
    for density in [0.0, 0.001, 0.01, 0.1] {
        let mask = random_mask(&mut rng, grid.len(), density);
        // Also stored with axes permuted and flipped: the ties' order on the GPU.
        let (g2, m2, _) = restored(&grid, &mask, [2, 0, 1], [true, false, true]);
        for (grid, mask) in [(&grid, &mask), (&g2, &m2)] {
            let want = edt_ft(mask, grid).unwrap();
            for p in [&pipe, &small] {
                let got = p.run_ft(&ctx, mask, grid).unwrap();
                assert_eq!(got.0, want.0, "distances, density {density}");
                assert_eq!(got.1, want.1, "features, density {density}");
            }
        }
    }
}

/// The synthetic world's fields from the fast feature transform (not brute force).
fn fast_fields(scn: &Scenario) -> (DistanceFields, Vec<Vec<DVec3>>, BruteEvaluator) {
    let s = common::synthetic_volume();
    let (masks, names) = common::obstacle_masks(scn, &s.vol);
    let f = DistanceFields::from_masks(&s.vol.grid, &names, &masks).unwrap();
    let pts = masks.iter().map(|m| centres(m, &s.vol.grid)).collect();
    let brute = BruteEvaluator::new(scn, &s.vol, &scn.cost).unwrap();
    (f, pts, brute)
}

#[test]
fn exact_point_distance_equals_brute_force_and_candidates_bound_it() {
    let scn = synthetic_scenario();
    let (fields, pts, _) = fast_fields(&scn);
    let x = ExactDistance::new(&fields).unwrap();
    let g = &fields.grid;
    let lo = g.world([0, 0, 0]);
    let hi = g.world([g.dims[0] - 1, g.dims[1] - 1, g.dims[2] - 1]);
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let (mut exact_cand, mut n) = (0usize, 0usize);
    for _ in 0..4000 {
        // Some points a little outside the grid too.
        let t = DVec3::new(rng.random(), rng.random(), rng.random()) * 1.1 - 0.05;
        let p = lo + (hi - lo) * t;
        for (c, pc) in pts.iter().enumerate() {
            let want = exact_dist(p, pc);
            let got = x.distance(c, p);
            assert!(
                (got - want).abs() <= 1e-9 * want.max(1.0),
                "class {c} at {p}: {got} vs {want}"
            );
            let cand = x.candidate(c, x.voxel(p));
            assert!(cand >= want - 1e-9, "candidate {cand} below exact {want}");
            exact_cand += usize::from(cand - want <= 1e-9);
            n += 1;
        }
    }
    // Most candidates are exact already.
    assert!(exact_cand as f64 > 0.95 * n as f64, "{exact_cand} of {n}");
}

#[test]
fn piece_minimum_equals_dense_sampling() {
    let scn = synthetic_scenario();
    let (fields, pts, _) = fast_fields(&scn);
    let x = ExactDistance::new(&fields).unwrap();
    let mut rng = Pcg64Mcg::seed_from_u64(4);
    let vc = DVec3::new(-6.0, -5.0, 22.0);
    for it in 0..300 {
        let start = vc + rand_unit(&mut rng) * (4.0 + 12.0 * rng.random::<f64>());
        let h = rand_unit(&mut rng);
        let arc = if it % 3 == 0 {
            Arc::line(start, start + h * 8.0)
        } else {
            let p = start + (h + 0.6 * rand_unit(&mut rng)) * 8.0;
            match Arc::curve(start, h, p) {
                Some(a) => a,
                None => continue,
            }
        };
        let a = rng.random::<f64>() * 0.5 * arc.length;
        let b = a + rng.random::<f64>() * (arc.length - a);
        for (c, pc) in pts.iter().enumerate() {
            let n = 4000;
            let mut want = f64::INFINITY;
            for i in 0..=n {
                let p = arc.point_at(a + (b - a) * i as f64 / n as f64);
                want = want.min(exact_dist(p, pc));
            }
            let got = x.piece_min(c, &arc, a, b, f64::INFINITY);
            // Dense sampling overestimates by at most (Δs/2)²/(2 d) plus rounding.
            assert!(got <= want + 1e-9, "piece min {got} above sampled {want}");
            assert!(
                got >= want - 1e-4,
                "piece min {got} far below sampled {want}"
            );
            // With a cap: exact below it, above it otherwise.
            let cap = want - 0.5;
            let capped = x.piece_min(c, &arc, a, b, cap);
            assert!(capped > cap, "capped {capped} vs cap {cap}");
            // Closed form against sampling for one obstacle centre.
            let q = pc[it % pc.len()];
            let mut w2 = f64::INFINITY;
            for i in 0..=n {
                w2 = w2.min(
                    arc.point_at(a + (b - a) * i as f64 / n as f64)
                        .distance_squared(q),
                );
            }
            let g2 = site_piece_dist2(&arc, a, b, q);
            assert!(
                g2 <= w2 + 1e-9 && g2.sqrt() >= w2.sqrt() - 1e-4,
                "site: {g2} vs {w2}"
            );
        }
    }
}

#[test]
fn exact_evaluator_decides_collisions_to_a_hundredth_of_a_millimetre() {
    let scn = synthetic_scenario();
    let (fields, pts, brute) = fast_fields(&scn);
    let eval = CpuEvaluator::new(&fields, &scn.cost).unwrap();
    assert_eq!(eval.clearance(), Clearance::Exact);
    let mut bound_cost = scn.cost.clone();
    bound_cost.clearance = Clearance::Bound;
    let bound = CpuEvaluator::new(&fields, &bound_cost).unwrap();
    let r_c = scn.cost.r_c;
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let vc = DVec3::new(-6.0, -5.0, 22.0);
    let (mut clear, mut hit, mut rescued) = (0, 0, 0);
    let mut out = Vec::new();
    let mut outb = Vec::new();
    for _ in 0..400 {
        let start = vc + rand_unit(&mut rng) * (8.0 + 12.0 * rng.random::<f64>());
        let aim = vc + rand_unit(&mut rng) * (4.0 + 7.0 * rng.random::<f64>());
        let h = ((aim - start).normalize() + 0.2 * rand_unit(&mut rng)).normalize();
        let Some(arc) = Arc::curve(start, h, start + (aim - start) * 1.5) else {
            continue;
        };
        let q = EdgeQuery {
            arc,
            s0: rng.random::<f64>() * 10.0,
            l_min: 50.0,
        };
        eval.evaluate(&[q], &mut out).unwrap();
        bound.evaluate(&[q], &mut outb).unwrap();
        // Continuous minimum by dense sampling (0.02 mm) against every obstacle centre.
        let n = (arc.length / 0.02).ceil() as usize;
        let mut min_d = f64::INFINITY;
        for i in 0..=n {
            let p = arc.point_at(arc.length * i as f64 / n as f64);
            for pc in &pts {
                min_d = min_d.min(exact_dist(p, pc));
            }
        }
        if out[0].collides {
            hit += 1;
            assert!(
                min_d <= r_c + 0.01,
                "rejected an edge that clears by {min_d} mm"
            );
        } else {
            clear += 1;
            assert!(
                min_d > r_c - 1e-6,
                "accepted an edge that passes at {min_d} mm"
            );
            // f_D from exact distances at the element points: brute agrees closely.
            let b = brute.evaluate_one(&q).eval;
            assert!(!b.collides);
            assert!(
                (out[0].f_d - b.f_d).abs() <= 0.02 * b.f_d,
                "f_D {} vs brute {}",
                out[0].f_d,
                b.f_d
            );
        }
        // The bound never accepts what the exact model rejects.
        if !outb[0].collides {
            assert!(!out[0].collides);
        } else if !out[0].collides {
            rescued += 1;
        }
        // Paths: the reported minimum is the continuous one.
        if !out[0].collides {
            let md = eval.path_min_dist(&[arc]).unwrap();
            let mut want = f64::INFINITY;
            let mut got = f64::INFINITY;
            for (c, pc) in pts.iter().enumerate() {
                let mut m = f64::INFINITY;
                for i in 0..=n {
                    m = m.min(exact_dist(
                        arc.point_at(arc.length * i as f64 / n as f64),
                        pc,
                    ));
                }
                assert!(
                    md[c] <= m + 1e-9 && md[c] >= m - 0.01,
                    "class {c}: {} vs sampled {m}",
                    md[c]
                );
                want = want.min(m);
                got = got.min(md[c]);
            }
            assert!((got - want).abs() <= 0.01);
        }
    }
    assert!(clear > 50 && hit > 50, "clear {clear}, hit {hit}");
    assert!(
        rescued > 0,
        "the exact model should accept some edges the bound rejects"
    );
}

#[test]
fn exact_clearance_refuses_fields_without_features() {
    let scn = synthetic_scenario();
    let (w, _, _) = synthetic_world(&scn);
    let mut f = w.fields.clone();
    f.features.clear();
    let e = CpuEvaluator::new(&f, &scn.cost).unwrap_err();
    assert!(e.to_string().contains("feature transform"), "{e}");
    let mut bound = scn.cost.clone();
    bound.clearance = Clearance::Bound;
    assert!(CpuEvaluator::new(&f, &bound).is_ok());
}

/// Straight feasibility of every entry of the real 2 mm STN case, recounted by brute
/// force: exact distance to every obstacle voxel centre at 0.1 mm samples of the line.
#[test]
fn real_anatomy_straight_feasibility_equals_brute_force_recount() {
    let Some((scn, prep)) = mni_stn_left_2mm() else {
        return;
    };
    let w = &prep.world;
    let eval = CpuEvaluator::new(&w.fields, &w.cost).unwrap();
    let brute = BruteEvaluator::new(&scn, &prep.vol, &scn.cost).unwrap();
    let r_c = scn.cost.r_c;
    let (mut feasible, mut brute_feasible, mut near_margin, mut differ) = (0, 0, 0, 0);
    let mut out = Vec::new();
    let queries: Vec<EdgeQuery> = prep
        .entries
        .iter()
        .map(|e| needleplan::planner::linear::query(w, e.pos))
        .collect();
    eval.evaluate(&queries, &mut out).unwrap();
    for (q, r) in queries.iter().zip(&out) {
        // Only obstacle centres within r_c + 0.1 mm can decide; farther ones are capped.
        let reach = r_c + 0.1;
        let m = (0..brute.classes())
            .map(|c| brute.sampled_min(c, &[q.arc], 0.1, reach))
            .fold(f64::INFINITY, f64::min);
        let brute_ok = m > r_c;
        feasible += usize::from(!r.collides);
        brute_feasible += usize::from(brute_ok);
        if (m - r_c).abs() <= 0.01 {
            near_margin += 1;
        } else if brute_ok == r.collides {
            differ += 1;
        }
    }
    eprintln!(
        "{} entries: exact {feasible} straight-feasible, brute force {brute_feasible}, {near_margin} within 0.01 mm of r_c",
        prep.entries.len()
    );
    assert_eq!(
        differ, 0,
        "straight feasibility differs from brute force on {differ} entries"
    );
    assert!(feasible > 400, "{feasible}");
}
