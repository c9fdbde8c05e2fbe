//! Edge cost (D5) and safe collision (D2) against brute-force oracles.

mod common;

use common::*;
use glam::DVec3;
use needleplan::cost::{CpuEvaluator, EdgeEvaluator, EdgeQuery};
use needleplan::field::naive::exact_edt_mm;
use needleplan::field::DistanceFields;
use needleplan::geometry::Arc;
use needleplan::scenario::CostParams;
use needleplan::volume::Grid;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// A random arc inside the synthetic brain.
fn rand_arc(rng: &mut Pcg64Mcg, len: f64) -> Arc {
    loop {
        let a = DVec3::new(
            rng.random::<f64>() * 60.0 - 30.0,
            rng.random::<f64>() * 70.0 - 35.0,
            rng.random::<f64>() * 60.0 - 30.0,
        );
        let h = rand_unit(rng);
        let p = a + len * (h + 0.3 * rand_unit(rng)).normalize();
        if let Some(arc) = Arc::curve(a, h, p) {
            if arc.kappa <= 0.025 {
                return arc;
            }
        }
    }
}

#[test]
fn naive_edt_matches_brute_force_on_anisotropic_grids() {
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    for trial in 0..5 {
        let grid = Grid::axis_aligned(
            [9 + trial, 7, 6],
            DVec3::new(1.0, 1.5, 2.5),
            DVec3::new(-3.0, 1.0, 2.0),
        );
        let mask: Vec<bool> = (0..grid.len())
            .map(|_| rng.random::<f64>() < 0.05)
            .collect();
        let a = exact_edt_mm(&mask, &grid);
        let b = brute_edt(&mask, &grid);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-4 * (1.0 + y), "{x} vs {y}");
        }
    }
}

#[test]
fn splitting_an_edge_leaves_the_path_cost_unchanged() {
    let scn = synthetic_scenario();
    let (world, _, _) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let mut out = Vec::new();
    let mut nontrivial = 0;
    for _ in 0..300 {
        let len = 5.0 + 30.0 * rng.random::<f64>();
        let arc = rand_arc(&mut rng, len);
        let s0 = rng.random::<f64>() * 40.0;
        let l_min = 60.0;
        // Cut into 1..5 pieces at random arc lengths.
        let mut cuts: Vec<f64> = (0..rng.random_range(1..5usize))
            .map(|_| rng.random::<f64>() * arc.length)
            .collect();
        cuts.sort_by(f64::total_cmp);
        let mut pieces = Vec::new();
        let mut rest = arc;
        let mut done = 0.0;
        for c in cuts {
            let (a, b) = rest.split_at(c - done);
            pieces.push(EdgeQuery {
                arc: a,
                s0: s0 + done,
                l_min,
            });
            done = c;
            rest = b;
        }
        pieces.push(EdgeQuery {
            arc: rest,
            s0: s0 + done,
            l_min,
        });
        eval.evaluate(&[EdgeQuery { arc, s0, l_min }], &mut out)
            .unwrap();
        let whole = out[0];
        eval.evaluate(&pieces, &mut out).unwrap();
        // Exact clearance: the pieces cover the same points as the whole edge.
        assert_eq!(out.iter().any(|e| e.collides), whole.collides);
        if whole.collides {
            continue;
        }
        let sum: f64 = out.iter().map(|e| e.cost).sum();
        let sum_fd: f64 = out.iter().map(|e| e.f_d).sum();
        assert!(
            (sum - whole.cost).abs() <= 1e-9 * whole.cost,
            "{sum} vs {}",
            whole.cost
        );
        assert!((sum_fd - whole.f_d).abs() <= 1e-9 * whole.f_d);
        if whole.f_d > 1.05 * arc.length / l_min {
            nontrivial += 1;
        }
    }
    assert!(
        nontrivial > 50,
        "too few edges near obstacles: {nontrivial}"
    );
}

#[test]
fn a_straight_path_far_from_obstacles_costs_a1_plus_a2() {
    let grid = Grid::axis_aligned([40, 40, 40], DVec3::splat(2.0), DVec3::ZERO);
    let mut mask = vec![false; grid.len()];
    mask[grid.index(0, 0, 0)] = true;
    let fields =
        DistanceFields::from_masks(&grid, &["a", "b"], &[mask, vec![false; grid.len()]]).unwrap();
    for (a1, a2) in [(0.1, 0.9), (0.5, 0.5), (1.0, 0.0), (0.3, 0.2)] {
        let cost = CostParams {
            a1,
            a2,
            ..CostParams::default()
        };
        let eval = CpuEvaluator::new(&fields, &cost).unwrap();
        let a = DVec3::new(40.0, 40.0, 30.0);
        let b = DVec3::new(60.0, 70.0, 75.0);
        let q = EdgeQuery {
            arc: Arc::line(a, b),
            s0: 0.0,
            l_min: (b - a).length(),
        };
        let mut out = Vec::new();
        eval.evaluate(&[q], &mut out).unwrap();
        assert!((out[0].cost - (a1 + a2)).abs() < 1e-12, "{}", out[0].cost);
        assert!(!out[0].collides);
        assert!(out[0].elements >= 57);
    }
}

#[test]
fn f_d_rises_as_the_path_nears_an_obstacle() {
    // An obstacle slab at z = 0; straight edges parallel to it at decreasing heights.
    let grid = Grid::axis_aligned([30, 30, 30], DVec3::splat(1.0), DVec3::ZERO);
    let mask: Vec<bool> = (0..grid.len()).map(|i| grid.ijk(i)[2] == 0).collect();
    let fields = DistanceFields::from_masks(&grid, &["slab"], &[mask]).unwrap();
    let eval = CpuEvaluator::new(&fields, &CostParams::default()).unwrap();
    let mut prev = 0.0;
    let mut out = Vec::new();
    for z in [25.0, 18.0, 12.0, 8.0, 5.0, 3.5, 2.6] {
        let a = DVec3::new(3.0, 5.0, z);
        let b = DVec3::new(25.0, 20.0, z);
        let q = EdgeQuery {
            arc: Arc::line(a, b),
            s0: 0.0,
            l_min: 20.0,
        };
        eval.evaluate(&[q], &mut out).unwrap();
        let e = out[0];
        assert!(e.f_d > prev, "f_D {} at z = {z} not above {prev}", e.f_d);
        // The exact minimum over the path is the height above the slab's centres.
        let md = eval.path_min_dist(&[q.arc]).unwrap();
        assert!((md[0] - z).abs() < 1e-9, "{} vs {z}", md[0]);
        prev = e.f_d;
    }
}

#[test]
fn accepted_edges_are_clear_of_every_obstacle_voxel_centre() {
    let scn = synthetic_scenario();
    let (world, _, pts) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let mut rng = Pcg64Mcg::seed_from_u64(11);
    let (mut accepted, mut rejected, mut close) = (0, 0, 0);
    let mut out = Vec::new();
    // Edges aimed near the ventricle so that many graze the margin.
    let vc = DVec3::new(-6.0, -5.0, 22.0);
    for _ in 0..400 {
        let start = vc + rand_unit(&mut rng) * (10.0 + 15.0 * rng.random::<f64>());
        let aim = vc + rand_unit(&mut rng) * (5.0 + 6.0 * rng.random::<f64>());
        let h = ((aim - start).normalize() + 0.2 * rand_unit(&mut rng)).normalize();
        let Some(arc) = Arc::curve(start, h, start + (aim - start) * 2.0) else {
            continue;
        };
        let q = EdgeQuery {
            arc,
            s0: rng.random::<f64>() * 10.0,
            l_min: 50.0,
        };
        eval.evaluate(&[q], &mut out).unwrap();
        if out[0].collides {
            rejected += 1;
            continue;
        }
        accepted += 1;
        let n = (arc.length / 0.05).ceil() as usize;
        let mut min_d = f64::INFINITY;
        for i in 0..=n {
            let p = arc.point_at(arc.length * i as f64 / n as f64);
            for class in &pts {
                let d = exact_dist(p, class);
                assert!(d > scn.cost.r_c, "accepted edge passes at {d} mm");
                min_d = min_d.min(d);
            }
        }
        if min_d < scn.cost.r_c + 2.0 {
            close += 1;
        }
    }
    assert!(
        accepted > 50 && rejected > 50,
        "accepted {accepted}, rejected {rejected}"
    );
    assert!(
        close > 10,
        "too few accepted edges near the margin: {close}"
    );
}

#[test]
fn too_many_obstacle_classes_is_a_clear_error() {
    let grid = Grid::axis_aligned([4, 4, 4], DVec3::ONE, DVec3::ZERO);
    let fields = DistanceFields {
        grid: grid.clone(),
        names: (0..5).map(|i| format!("c{i}")).collect(),
        fields: vec![vec![1.0; grid.len()]; 5],
        features: Vec::new(),
    };
    let e = CpuEvaluator::new(&fields, &CostParams::default()).unwrap_err();
    assert!(e.to_string().contains("obstacle classes"), "{e}");
}

#[test]
fn a_capped_evaluation_stops_only_above_its_cap_and_is_exact_otherwise() {
    let scn = synthetic_scenario();
    let (world, _, _) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let mut rng = Pcg64Mcg::seed_from_u64(1709);
    let (mut stopped, mut kept, mut saved) = (0, 0, 0u64);
    for round in 0..40 {
        let queries: Vec<EdgeQuery> = (0..100)
            .map(|_| {
                let len = 2.0 + 60.0 * rng.random::<f64>();
                EdgeQuery {
                    arc: rand_arc(&mut rng, len),
                    s0: rng.random::<f64>() * 40.0,
                    l_min: 40.0 + 40.0 * rng.random::<f64>(),
                }
            })
            .collect();
        let mut full = Vec::new();
        eval.evaluate(&queries, &mut full).unwrap();
        // Caps around the true costs: below, at and above them, and none.
        let caps: Vec<f64> = full
            .iter()
            .map(|r| {
                let c = if r.cost.is_finite() { r.cost } else { 1.0 };
                match rng.random_range(0..4u32) {
                    0 => c * rng.random_range(0.0..1.0),
                    1 => c,
                    2 => c * rng.random_range(1.0..2.0),
                    _ => f64::INFINITY,
                }
            })
            .collect();
        let mut capped = Vec::new();
        eval.evaluate_capped(&queries, &caps, &mut capped).unwrap();
        assert_eq!(capped.len(), queries.len());
        for ((f, c), &cap) in full.iter().zip(&capped).zip(&caps) {
            if !c.collides && !c.cost.is_finite() {
                // Stopped: the full cost is above the cap, or the edge collides further on.
                assert!(
                    f.collides || f.cost > cap,
                    "round {round}: stopped at cap {cap}, cost {}",
                    f.cost
                );
                assert!(c.elements <= f.elements || f.collides);
                stopped += 1;
                saved += u64::from(f.elements.saturating_sub(c.elements));
            } else {
                assert_eq!(
                    f, c,
                    "round {round}: an edge not stopped is evaluated exactly"
                );
                kept += 1;
            }
        }
    }
    assert!(
        stopped > 200 && kept > 1000,
        "stopped {stopped}, kept {kept}"
    );
    assert!(saved > 0, "stopping early saved no element");
    // Mismatched lengths are an error, not a silent truncation.
    let q = EdgeQuery {
        arc: rand_arc(&mut rng, 10.0),
        s0: 0.0,
        l_min: 50.0,
    };
    assert!(eval.evaluate_capped(&[q], &[], &mut Vec::new()).is_err());
}
