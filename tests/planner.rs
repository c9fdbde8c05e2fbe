//! Planner properties (Alg. 1, D4, D6) on the synthetic phantom-like world.

mod common;

use std::time::Instant;

use common::*;
use glam::DVec3;
use needleplan::cost::{CpuEvaluator, EdgeEvaluator};
use needleplan::planner::{plan_lockstep, plan_one, EntryPlanner, Method, PathResult, World};

/// Checks every property D4/D6 promise for a returned path.
fn check_path(
    world: &World,
    p: &PathResult,
    pts: &[Vec<DVec3>],
    entry: DVec3,
    heading: Option<DVec3>,
) {
    check_g1_path(world, &p.arcs, p.length, pts, entry, heading);
}

fn heading_down() -> DVec3 {
    DVec3::new(0.0, 0.0, -1.0)
}

#[test]
fn straight_path_is_blocked_and_rrt_star_finds_safe_g1_paths() {
    let scn = synthetic_scenario();
    let (world, s, pts) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let t0 = Instant::now();
    let seeds = 100u64;
    let (mut ok, mut cost_sum, mut first_sum) = (0, 0.0, 0usize);
    for seed in 0..seeds {
        let out = plan_one(&world, &eval, s.entry, heading_down(), seed).unwrap();
        assert!(out.line.is_none(), "the straight path must be blocked");
        assert!(out.curve.is_none(), "the straight arc must be blocked");
        assert_eq!(out.best_cost_per_iteration.len(), out.iterations);
        assert!(
            out.iterations >= scn.planner.iterations
                && out.iterations <= scn.planner.max_iterations.max(scn.planner.iterations),
            "{} iterations outside the budget (D14)",
            out.iterations
        );
        if let Some(p) = &out.rrt {
            check_path(&world, p, &pts, s.entry, Some(heading_down()));
            assert_eq!(out.best, Some(Method::RrtStar));
            let fi = out.rrt_first_iteration.unwrap();
            assert!(out.best_cost_per_iteration[fi - 1].is_finite());
            assert!(fi == 1 || out.best_cost_per_iteration[fi - 2].is_infinite());
            for w in out.best_cost_per_iteration[fi - 1..].windows(2) {
                assert!(w[1] <= w[0], "anytime best cost never rises");
            }
            assert!((out.best_cost_per_iteration.last().unwrap() - p.cost).abs() < 1e-12);
            ok += 1;
            cost_sum += p.cost;
            first_sum += fi;
        } else {
            assert!(out.best_cost_per_iteration.iter().all(|c| c.is_infinite()));
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    eprintln!(
        "synthetic: success {ok}/{seeds}, mean cost {:.4}, mean first iteration {:.1}, {:.2} ms per entry (N = {})",
        cost_sum / ok.max(1) as f64,
        first_sum as f64 / ok.max(1) as f64,
        1e3 * dt / seeds as f64,
        scn.planner.iterations
    );
    assert!(ok >= 80, "success rate {ok}/{seeds}");
}

#[test]
fn line_and_curve_are_found_when_clear_and_minimum_cost_picks_the_best() {
    let scn = synthetic_scenario();
    let (world, s, pts) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    // An entry from the side: nothing between it and the target.
    let entry = DVec3::new(-40.0, -5.0, -8.0) + DVec3::new(0.0, 0.0, 10.0);
    let h = (s.target - entry).normalize();
    let tilted = (h + DVec3::new(0.0, 0.0, 0.1)).normalize();
    for heading in [h, tilted] {
        let out = plan_one(&world, &eval, entry, heading, 5).unwrap();
        let line = out.line.as_ref().expect("clear line");
        check_path(&world, line, &pts, entry, None);
        let curve = out.curve.as_ref().expect("clear curve");
        check_path(&world, curve, &pts, entry, Some(heading));
        let best = out.best_path().unwrap();
        for p in [&out.line, &out.curve, &out.rrt].into_iter().flatten() {
            assert!(best.cost <= p.cost);
        }
    }
}

#[test]
fn rewiring_never_raises_a_cost_nor_breaks_g1() {
    let scn = synthetic_scenario();
    let (world, s, _) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let mut rewires = 0;
    for seed in 0..6 {
        let mut p = EntryPlanner::new(&world, s.entry, heading_down(), seed);
        let mut q = Vec::new();
        let mut r = Vec::new();
        let mut prev_cost: Vec<f64> = Vec::new();
        let mut prev_parent: Vec<u32> = Vec::new();
        while {
            q.clear();
            p.propose(&world, &mut q)
        } {
            eval.evaluate(&q, &mut r).unwrap();
            p.accept(&world, &r);
            let t = p.tree();
            for v in 1..t.len() {
                let e = &t.edge[v];
                let par = t.parent[v] as usize;
                assert!((e.start - t.pos[par]).length() < 1e-9);
                assert!(
                    e.head.angle_between(t.head[par]) < 1e-6,
                    "G1 at the parent of {v}"
                );
                assert!((e.end() - t.pos[v]).length() < 1e-9);
                assert!(e.end_heading().angle_between(t.head[v]) < 1e-6);
                assert!(e.kappa <= world.needle.kappa_max);
                assert!((t.s[v] - t.s[par] - e.length).abs() < 1e-9);
                assert!(t.cost[v] > t.cost[par]);
                if v < prev_cost.len() {
                    assert!(t.cost[v] <= prev_cost[v], "cost of {v} rose");
                    if t.parent[v] != prev_parent[v] {
                        rewires += 1;
                    }
                }
            }
            prev_cost = t.cost.clone();
            prev_parent = t.parent.clone();
        }
    }
    eprintln!("rewires observed: {rewires}");
    assert!(
        rewires > 0,
        "no rewire happened; the check above was vacuous"
    );
}

#[test]
fn results_are_deterministic_and_lockstep_equals_one_by_one() {
    let scn = synthetic_scenario();
    let (world, s, _) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let entries: Vec<(DVec3, DVec3, u64)> = (0..6)
        .map(|i| {
            let e = s.entry + DVec3::new(i as f64 * 2.0 - 5.0, 0.0, -(i as f64));
            (e, heading_down(), 100 + i as u64)
        })
        .collect();
    let one: Vec<_> = entries
        .iter()
        .map(|&(e, h, k)| plan_one(&world, &eval, e, h, k).unwrap())
        .collect();
    let again = plan_one(&world, &eval, entries[0].0, entries[0].1, entries[0].2).unwrap();
    assert_eq!(again, one[0]);
    for group in [1, 4, 6] {
        assert_eq!(
            plan_lockstep(&world, &eval, &entries, group).unwrap(),
            one,
            "group {group}"
        );
    }
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let got = pool.install(|| plan_lockstep(&world, &eval, &entries, 6).unwrap());
        assert_eq!(got, one, "{threads} threads");
    }
    let other = plan_one(&world, &eval, entries[0].0, entries[0].1, 999).unwrap();
    assert_ne!(
        other.best_cost_per_iteration, one[0].best_cost_per_iteration,
        "the seed matters"
    );
}

#[test]
fn world_errors_are_clear() {
    let scn = synthetic_scenario();
    let s = synthetic_volume();
    let fields = needleplan::field::naive::naive_fields(&scn, &s.vol);
    let n = s.vol.grid.len();
    let e = needleplan::planner::build_world(&scn, &s.vol, fields.clone(), Some(vec![false; n]))
        .unwrap_err();
    assert!(e.to_string().contains("empty"), "{e}");
    let vent = s.vol.mask_of(&[2]);
    let e = needleplan::planner::build_world(&scn, &s.vol, fields, Some(vent)).unwrap_err();
    assert!(e.to_string().contains("inside obstacles"), "{e}");
}
