//! The map search (D17, issue 21) on the synthetic world: every path it returns is
//! feasible by brute force (κ, G1, start pose, clearance to every obstacle voxel centre,
//! end in the goal), its cost is the forward evaluation of its edges, results do not
//! depend on entry order or grouping, and the search ends as documented.

mod common;

use common::*;
use glam::DVec3;
use needleplan::cost::{CpuEvaluator, EdgeEvaluator, EdgeQuery};
use needleplan::planner::map::{search_lockstep, CostToGo, MapParams, MapShared, SearchEnd};
use needleplan::planner::{PathResult, World};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Every promise of the module docs for one returned path, checked independently: the
/// geometry ([`check_g1_path`]) and its cost, the forward evaluation of its arcs.
fn check_path(
    world: &World,
    eval: &CpuEvaluator,
    p: &PathResult,
    pts: &[Vec<DVec3>],
    entry: DVec3,
    heading: DVec3,
) {
    check_g1_path(world, &p.arcs, p.length, pts, entry, Some(heading));
    let (mut s0, mut cost) = (0.0, 0.0);
    let l_min = world.l_min(entry);
    let mut out = Vec::new();
    for a in &p.arcs {
        eval.evaluate(&[EdgeQuery { arc: *a, s0, l_min }], &mut out)
            .unwrap();
        assert!(!out[0].collides);
        cost += out[0].cost;
        s0 += a.length;
    }
    assert!(
        (cost - p.cost).abs() < 1e-12 * cost,
        "cost {} is not the forward evaluation {cost}",
        p.cost
    );
}

/// The checks of a path the planner reports ([`needleplan::planner::plan_by_method`]):
/// the geometry ([`check_g1_path`]), and its cost recounted by the literal eq. 3
/// (`brute`, every obstacle voxel centre) to 1e-9 relative; the evaluator's forward
/// evaluation, the searches' estimate, is at most that.
fn check_reported(
    world: &World,
    eval: &CpuEvaluator,
    brute: &needleplan::cost::brute::BruteEvaluator,
    p: &PathResult,
    pts: &[Vec<DVec3>],
    entry: DVec3,
    heading: DVec3,
) {
    check_g1_path(world, &p.arcs, p.length, pts, entry, Some(heading));
    let (mut s0, mut est, mut literal) = (0.0, 0.0, 0.0);
    let l_min = world.l_min(entry);
    let mut out = Vec::new();
    for a in &p.arcs {
        let q = EdgeQuery { arc: *a, s0, l_min };
        eval.evaluate(&[q], &mut out).unwrap();
        est += out[0].cost;
        literal += brute.evaluate_one(&q).eval.cost;
        s0 += a.length;
    }
    assert!(
        (literal - p.cost).abs() <= 1e-9 * literal,
        "cost {} is not eq. 3's {literal}",
        p.cost
    );
    assert!(
        est <= p.cost * (1.0 + 1e-12),
        "estimate {est} above {}",
        p.cost
    );
}

/// `n` random free entries on a shell 30–45 mm around `target`, each with a random
/// heading roughly toward it (seeded).
fn shell_tasks(world: &World, target: DVec3, seed: u64, n: usize) -> Vec<(DVec3, DVec3)> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut tasks = Vec::new();
    while tasks.len() < n {
        let e = target + rand_unit(&mut rng) * rng.random_range(30.0..45.0);
        if !world.is_free(e) {
            continue;
        }
        let h = ((target - e).normalize() + 0.6 * rand_unit(&mut rng)).normalize();
        tasks.push((e, h));
    }
    tasks
}

#[test]
fn map_paths_are_feasible_by_brute_force_and_cost_their_forward_evaluation() {
    let scn = synthetic_scenario();
    let (world, s, pts) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let shared = MapShared::new(&world, MapParams::for_world(&world));
    // The entry above the ventricle: straight down is blocked, the needle must bend.
    let down = DVec3::new(0.0, 0.0, -1.0);
    let out = search_lockstep(&world, &shared, &eval, &[(s.entry, down)], 1).unwrap();
    let p = out[0]
        .path
        .as_ref()
        .expect("a curved path around the ventricle");
    check_path(&world, &eval, p, &pts, s.entry, down);
    assert!(p.arcs.iter().any(|a| a.kappa > 0.0), "the path bends");
    let tasks = shell_tasks(&world, s.target, 21, 24);
    let outs = search_lockstep(&world, &shared, &eval, &tasks, 5).unwrap();
    let mut found = 0;
    for (o, &(e, h)) in outs.iter().zip(&tasks) {
        match (&o.path, o.end) {
            (Some(p), SearchEnd::Settled | SearchEnd::NoGain { .. } | SearchEnd::Budget) => {
                check_path(&world, &eval, p, &pts, e, h);
                found += 1;
            }
            (None, SearchEnd::Exhausted { .. } | SearchEnd::Budget | SearchEnd::BlockedAtEntry) => {
            }
            (p, end) => panic!("path {:?} with end {end:?}", p.is_some()),
        }
        // The budget, plus the fallback pass's share of it (first level only).
        let prm = &shared.params;
        let cap = prm.max_edges + prm.max_edges / (u64::from(prm.max_level) + 1);
        assert!(o.edges_evaluated <= cap, "{} > {cap}", o.edges_evaluated);
    }
    assert!(found >= 18, "paths for {found} of 24 entries");
}

#[test]
fn results_do_not_depend_on_entry_order_or_grouping() {
    let scn = synthetic_scenario();
    let (world, s, _) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let shared = MapShared::new(&world, MapParams::for_world(&world));
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    let mut tasks = Vec::new();
    while tasks.len() < 10 {
        let e = s.target + rand_unit(&mut rng) * 38.0;
        if world.is_free(e) {
            tasks.push((e, (s.target - e).normalize()));
        }
    }
    let one = search_lockstep(&world, &shared, &eval, &tasks, 1).unwrap();
    let grouped = search_lockstep(&world, &shared, &eval, &tasks, 4).unwrap();
    let mut rev = tasks.clone();
    rev.reverse();
    let mut reversed = search_lockstep(&world, &shared, &eval, &rev, 3).unwrap();
    reversed.reverse();
    assert_eq!(one, grouped);
    assert_eq!(one, reversed);
    // A second field built from the same world is the same field.
    let again = MapShared::new(&world, MapParams::for_world(&world));
    assert_eq!(shared.ctg.values, again.ctg.values);
}

#[test]
fn an_entry_within_r_c_of_an_obstacle_is_settled_without_search() {
    let scn = synthetic_scenario();
    let (world, _, pts) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let shared = MapShared::new(&world, MapParams::for_world(&world));
    // 1 mm beside a ventricle voxel centre.
    let e = pts[world
        .fields
        .names
        .iter()
        .position(|n| n == "ventricles")
        .unwrap()][0]
        + DVec3::new(1.0, 0.0, 0.0);
    let o = &search_lockstep(&world, &shared, &eval, &[(e, DVec3::Z)], 1).unwrap()[0];
    assert_eq!(o.end, SearchEnd::BlockedAtEntry);
    assert!(o.path.is_none());
    assert_eq!(o.edges_evaluated, 0);
}

#[test]
fn a_needle_that_cannot_turn_back_exhausts_the_lattice() {
    let mut scn = synthetic_scenario();
    scn.needle.kappa_max = 0.002; // r_min = 500 mm: it cannot turn within the brain
    let (world, s, _) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let shared = MapShared::new(&world, MapParams::for_world(&world));
    let up = DVec3::new(0.0, 0.0, 1.0); // away from the target, out of the brain
    let o = &search_lockstep(&world, &shared, &eval, &[(s.entry, up)], 1).unwrap()[0];
    assert!(o.path.is_none());
    let finest = shared.params.step_mm / f64::from(1u32 << shared.params.max_level);
    assert_eq!(o.end, SearchEnd::Exhausted { step_mm: finest });
    assert_eq!(o.level, shared.params.max_level);
}

#[test]
fn the_cost_to_go_is_zero_in_the_goal_and_at_least_the_straight_cost_elsewhere() {
    let scn = synthetic_scenario();
    let (world, _, _) = synthetic_world(&scn);
    let ctg = CostToGo::build(&world);
    let g = &world.fields.grid;
    let goal = centres(&world.goal, g);
    let w = scn.cost.a1 + scn.cost.a2;
    let mut finite = 0;
    for i in 0..g.len() {
        let v = ctg.values[i] as f64;
        if world.goal[i] {
            assert_eq!(v, 0.0);
        }
        if !world.free[i] {
            assert!(v.is_infinite(), "no value outside free space");
        }
        if v.is_finite() {
            finite += 1;
            // A chain of centres is at least as long as the straight line, and every
            // density is at least a1 + a2.
            let p = g.world(g.ijk(i));
            let d = goal
                .iter()
                .map(|q| (*q - p).length())
                .fold(f64::INFINITY, f64::min);
            assert!(
                v >= w * d * (1.0 - 1e-5) - 1e-4,
                "value {v} below {}",
                w * d
            );
        }
    }
    assert!(
        finite > world.free_count / 2,
        "the goal reaches most free voxels"
    );
}

#[test]
fn the_pose_estimate_adds_the_turning_excess_along_the_fields_direction() {
    let scn = synthetic_scenario();
    let (world, _, _) = synthetic_world(&scn);
    let ctg = CostToGo::build(&world);
    let g = &world.fields.grid;
    let r = 1.0 / world.needle.kappa_max;
    let w = scn.cost.a1 + scn.cost.a2;
    let (mut aimed, mut ahead) = (0, 0);
    for i in 0..g.len() {
        let v = ctg.values[i] as f64;
        let d = ctg.direction(i);
        if !v.is_finite() || world.goal[i] {
            assert_eq!(
                d,
                DVec3::ZERO,
                "no direction in the goal or where unreachable"
            );
            continue;
        }
        assert!((d.length() - 1.0).abs() < 1e-5, "unit direction");
        aimed += 1;
        let p = g.world(g.ijk(i));
        // The direction leads to a cheaper voxel (downhill along the chain).
        let q = p + 2.0 * g.spacing().min_element() * d;
        if ctg.at(q) < v {
            ahead += 1;
        }
        // Along the direction the estimate is the field; turned away by θ it adds
        // w·r·(θ − sin θ), up to w·r·π when reversed.
        let a = ctg.at_pose(p, d, r, w);
        assert!((a - ctg.at(p)).abs() <= 1e-3 * v.max(1.0), "{a} vs {v}");
        let back = ctg.at_pose(p, -d, r, w);
        assert!((back - v - w * r * std::f64::consts::PI).abs() < 1e-3 * (v + w * r));
        let side = d.any_orthonormal_vector();
        let th = std::f64::consts::FRAC_PI_2;
        let turn = ctg.at_pose(p, side, r, w);
        assert!((turn - v - w * r * (th - 1.0)).abs() < 1e-3 * (v + w * r));
    }
    assert!(aimed > world.free_count / 2);
    assert!(
        ahead * 10 >= aimed * 9,
        "the direction leads downhill at {ahead} of {aimed} voxels"
    );
}

#[test]
fn the_default_policy_takes_the_cheapest_method_and_settles_blocked_entries_at_once() {
    use needleplan::planner::{plan_by_method, Method};
    let scn = synthetic_scenario();
    assert_eq!(scn.planner.method, needleplan::scenario::PlanMethod::Map);
    let (world, s, pts) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let brute = needleplan::cost::brute::BruteEvaluator::new(&scn, &s.vol, &scn.cost).unwrap();
    let ventricle = pts[world
        .fields
        .names
        .iter()
        .position(|n| n == "ventricles")
        .unwrap()][0];
    let side = DVec3::new(-40.0, -5.0, 2.0);
    let tasks = vec![
        (s.entry, DVec3::new(0.0, 0.0, -1.0), 1),
        (side, (s.target - side).normalize(), 2),
        (ventricle + DVec3::new(1.0, 0.0, 0.0), DVec3::Z, 3),
    ];
    let outs = plan_by_method(&world, &eval, &tasks, 2).unwrap();
    for (o, &(e, h, _)) in outs.iter().zip(&tasks) {
        let paths: Vec<_> = [&o.line, &o.curve, &o.rrt, &o.map]
            .into_iter()
            .flatten()
            .collect();
        if let Some(b) = o.best_path() {
            assert!(paths.iter().all(|p| b.cost <= p.cost), "MinimumCost");
            assert!(o.failure.is_none());
        }
        if let Some(m) = &o.map {
            check_reported(&world, &eval, &brute, m, &pts, e, h);
            assert_eq!(m.method, Method::Map);
        }
    }
    assert!(
        outs[0].map.is_some() && outs[0].line.is_none(),
        "around the ventricle"
    );
    assert!(outs[1].line.is_some(), "the side entry sees the target");
    let blocked = &outs[2];
    assert_eq!(blocked.map_end, Some(SearchEnd::BlockedAtEntry));
    assert!(blocked.best.is_none() && blocked.line.is_none() && blocked.rrt.is_none());
    assert_eq!(blocked.edges_evaluated, 0, "nothing searched");
    assert!(blocked.failure.is_some_and(|f| f.start_blocked));
}

#[test]
fn a_written_field_reads_back_equal_and_a_foreign_or_truncated_one_is_refused() {
    let scn = synthetic_scenario();
    let (world, _, _) = synthetic_world(&scn);
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("cost_to_go.bin");
    // Missing: built and written; present: read back, the same field.
    assert!(!world.cost_to_go_file(&file).unwrap(), "first call builds");
    let built = CostToGo::build(&world);
    let fp = CostToGo::fingerprint(&world);
    let back = CostToGo::read(&file, fp).unwrap();
    assert_eq!(back.values.len(), built.values.len());
    assert!(back
        .values
        .iter()
        .zip(&built.values)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    assert_eq!(back.ahead, built.ahead);
    assert_eq!(back.goal_box, built.goal_box);
    let (fresh, _, _) = synthetic_world(&scn);
    assert!(
        fresh.cost_to_go_file(&file).unwrap(),
        "second world reads it"
    );
    let p = DVec3::new(3.0, -2.0, 4.0);
    assert_eq!(fresh.map_shared().ctg.at(p), built.at(p));
    // Another cost changes the fingerprint: refused with a message naming the file.
    let mut other = synthetic_scenario();
    other.cost.a2 = 0.5;
    other.cost.a1 = 0.5;
    let (w2, _, _) = synthetic_world(&other);
    assert_ne!(CostToGo::fingerprint(&w2), fp);
    let e = w2.cost_to_go_file(&file).unwrap_err().to_string();
    assert!(
        e.contains("cost_to_go.bin") && e.contains("another world"),
        "{e}"
    );
    // Truncated, and not a field at all.
    let bytes = std::fs::read(&file).unwrap();
    let cut = tmp.path().join("cut.bin");
    std::fs::write(&cut, &bytes[..bytes.len() - 5]).unwrap();
    let e = CostToGo::read(&cut, fp).unwrap_err().to_string();
    assert!(e.contains("truncated"), "{e}");
    std::fs::write(&cut, b"hello").unwrap();
    let e = CostToGo::read(&cut, fp).unwrap_err().to_string();
    assert!(e.contains("not a needleplan cost-to-go field"), "{e}");
    // A field of the older format 1 (every voxel stored) is refused by name.
    let mut old = bytes.clone();
    old[..8].copy_from_slice(b"NPCTG001");
    std::fs::write(&cut, &old).unwrap();
    let e = CostToGo::read(&cut, fp).unwrap_err().to_string();
    assert!(
        e.contains("older needleplan") && e.contains("cut.bin"),
        "{e}"
    );
    // The file stores a bit per voxel and the value and voxel ahead of the reachable ones.
    let finite = built.values.iter().filter(|v| v.is_finite()).count();
    assert_eq!(
        bytes.len(),
        8 + 8 + 24 + 48 + 128 + built.values.len().div_ceil(8) + 8 * finite
    );
}

/// A 5 × 5 patch of entries 2 mm apart above the ventricle, all heading down, and their
/// map search paths.
fn patch(
    world: &World,
    eval: &CpuEvaluator,
    s: &Synthetic,
) -> Vec<((DVec3, DVec3), Option<PathResult>)> {
    let shared = MapShared::new(world, MapParams::for_world(world));
    let down = DVec3::new(0.0, 0.0, -1.0);
    let mut poses = Vec::new();
    for i in -2..=2 {
        for j in -2..=2 {
            poses.push((
                s.entry + DVec3::new(2.0 * i as f64, 2.0 * j as f64, 0.0),
                down,
            ));
        }
    }
    let outs = search_lockstep(world, &shared, eval, &poses, 4).unwrap();
    poses
        .into_iter()
        .zip(outs.into_iter().map(|o| o.path))
        .collect()
}

#[test]
fn the_neighbour_exchange_never_raises_a_cost_and_does_not_depend_on_entry_order() {
    use needleplan::planner::exchange::{exchange, ExchangeParams};
    let scn = synthetic_scenario();
    let (world, s, pts) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let mut items = patch(&world, &eval, &s);
    // Take the centre's path away: a neighbour's corridor must give it one.
    let centre = 12;
    let own = items[centre]
        .1
        .take()
        .expect("the centre has a path of its own");
    let prm = ExchangeParams::for_world(&world);
    let run = |items: &[((DVec3, DVec3), Option<PathResult>)]| {
        let poses: Vec<(DVec3, DVec3)> = items.iter().map(|x| x.0).collect();
        let mut paths: Vec<Option<PathResult>> = items.iter().map(|x| x.1.clone()).collect();
        let blocked = vec![false; poses.len()];
        let rep = exchange(&world, &eval, &poses, &mut paths, &blocked, &prm).unwrap();
        (paths, rep)
    };
    let (after, rep) = run(&items);
    assert!(rep.rounds >= 1 && rep.gained >= 1, "{rep:?}");
    for (k, (((e, h), before), now)) in items.iter().zip(&after).enumerate() {
        match (before, now) {
            (Some(b), Some(n)) => {
                assert!(n.cost <= b.cost, "entry {k}: {} > {}", n.cost, b.cost);
                if rep.changed[k] {
                    assert!(n.cost < b.cost * (1.0 - prm.tolerance));
                }
            }
            (None, Some(_)) => assert!(rep.changed[k]),
            (Some(_), None) => panic!("entry {k} lost its path"),
            (None, None) => {}
        }
        if let Some(n) = now {
            check_path(&world, &eval, n, &pts, *e, *h);
        }
    }
    let gained = after[centre].as_ref().expect("the centre gained a path");
    assert!(
        gained.cost >= own.cost * 0.5,
        "implausibly cheap: {} vs {}",
        gained.cost,
        own.cost
    );
    // The same entries in reverse order: the same paths.
    let mut rev = items.clone();
    rev.reverse();
    let (mut back, rep2) = run(&rev);
    back.reverse();
    assert_eq!(after, back);
    assert_eq!(rep.rounds, rep2.rounds);
    // An evaluator that ignores the connectors' cost caps (as the GPU's does): the same
    // paths and the same report.
    let poses: Vec<(DVec3, DVec3)> = items.iter().map(|x| x.0).collect();
    let mut full: Vec<Option<PathResult>> = items.iter().map(|x| x.1.clone()).collect();
    let blocked = vec![false; poses.len()];
    let uncapped = Probe::new(&eval, false);
    let rep3 = exchange(&world, &uncapped, &poses, &mut full, &blocked, &prm).unwrap();
    assert_eq!(after, full);
    assert_eq!(rep, rep3);
}

#[test]
fn the_split_walk_checks_fine_points_only_and_agrees_with_the_fine_walk() {
    use needleplan::geometry::Arc;
    use needleplan::planner::map::{walk_arc, walk_arc_split};
    let scn = synthetic_scenario();
    let (world, s, _) = synthetic_world(&scn);
    let shared = MapShared::new(&world, MapParams::for_world(&world));
    let (lo, hi) = shared.ctg.goal_box;
    let fine = world.element_spacing;
    let coarse = 2.0 * fine;
    let kmax = world.needle.kappa_max;
    let mut rng = Pcg64Mcg::seed_from_u64(2117);
    let (mut reached, mut blocked, mut split_only) = (0, 0, 0);
    for _ in 0..3000 {
        // Arcs from random points around the target, most of them aimed near it, of
        // random curvature and length (goal connections reach 60 mm).
        let start = s.target
            + DVec3::new(
                rng.random_range(-30.0..30.0),
                rng.random_range(-30.0..30.0),
                rng.random_range(-30.0..30.0),
            );
        let aim = (s.target - start).normalize_or_zero();
        let head = (aim
            + 0.5
                * DVec3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                ))
        .normalize();
        let mut normal = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        normal = (normal - normal.dot(head) * head).normalize();
        let kappa = if rng.random_bool(0.2) {
            0.0
        } else {
            rng.random_range(0.0..kmax)
        };
        let arc = Arc {
            start,
            head,
            kappa,
            length: rng.random_range(1.0..60.0),
            normal: if kappa == 0.0 { DVec3::ZERO } else { normal },
        };
        // The part of the arc that cannot be in a goal voxel's cell.
        let gap = (lo - start).max(start - hi).max(DVec3::ZERO).length();
        let fine_walk = walk_arc(&world, &arc, fine);
        let split = walk_arc_split(&world, &arc, gap, coarse, fine);
        match fine_walk {
            // Every point the split walk checks is a point of the fine walk, and the
            // fine walk finds no goal before `gap`: where the fine walk passes, the
            // split walk passes and enters the goal at the same arc length.
            Some(e) => {
                assert_eq!(split, Some(e), "arc {arc:?}, gap {gap}");
                reached += usize::from(e.is_some());
            }
            // It may miss a blocked point before `gap` (it checks fewer there), never one
            // after it.
            None => match split {
                None => blocked += 1,
                Some(Some(_)) => {
                    panic!("the split walk entered the goal past a blocked point: {arc:?}")
                }
                Some(None) => {
                    split_only += 1;
                    // Then every point from `gap` on is free: the blocked fine point lies
                    // before `gap`.
                    let n = (arc.length / fine).ceil().max(1.0) as usize;
                    let first_bad = (1..=n)
                        .map(|k| arc.length * k as f64 / n as f64)
                        .find(|&t| {
                            world
                                .voxel_index(arc.point_at(t))
                                .is_none_or(|i| !world.free[i])
                        })
                        .expect("the fine walk was blocked");
                    assert!(
                        first_bad < gap,
                        "blocked at {first_bad} ≥ gap {gap}: {arc:?}"
                    );
                }
            },
        }
    }
    assert!(
        reached > 100 && blocked > 20,
        "reached {reached}, blocked {blocked}"
    );
    eprintln!("reached {reached}, blocked {blocked}, passed only by the split walk {split_only}");
}

/// The CPU evaluator, forwarding cost caps (and counting the edges it stopped at
/// theirs) or ignoring them as the GPU evaluator does.
struct Probe<'a> {
    eval: &'a CpuEvaluator<'a>,
    caps: bool,
    stopped: std::sync::atomic::AtomicUsize,
}

impl<'a> Probe<'a> {
    fn new(eval: &'a CpuEvaluator<'a>, caps: bool) -> Probe<'a> {
        Probe {
            eval,
            caps,
            stopped: Default::default(),
        }
    }
}

impl EdgeEvaluator for Probe<'_> {
    fn evaluate(
        &self,
        edges: &[EdgeQuery],
        out: &mut Vec<needleplan::cost::EdgeEval>,
    ) -> needleplan::error::Result<()> {
        self.eval.evaluate(edges, out)
    }
    fn evaluate_capped(
        &self,
        edges: &[EdgeQuery],
        caps: &[f64],
        out: &mut Vec<needleplan::cost::EdgeEval>,
    ) -> needleplan::error::Result<()> {
        if !self.caps {
            return self.eval.evaluate(edges, out);
        }
        self.eval.evaluate_capped(edges, caps, out)?;
        let n = out
            .iter()
            .filter(|r| !r.collides && !r.cost.is_finite())
            .count();
        self.stopped
            .fetch_add(n, std::sync::atomic::Ordering::Relaxed);
        Ok(())
    }
}

#[test]
fn capped_goal_edges_change_no_answer_of_the_map_search() {
    let scn = synthetic_scenario();
    let (world, s, _) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let shared = MapShared::new(&world, MapParams::for_world(&world));
    let mut rng = Pcg64Mcg::seed_from_u64(99);
    let mut poses = vec![(s.entry, DVec3::new(0.0, 0.0, -1.0))];
    while poses.len() < 40 {
        let e = s.target + 38.0 * rand_unit(&mut rng);
        if world.voxel_index(e).is_some_and(|i| world.free[i]) {
            let h = ((s.target - e).normalize() + 0.4 * rand_unit(&mut rng)).normalize();
            poses.push((e, h));
        }
    }
    let counting = Probe::new(&eval, true);
    let capped = search_lockstep(&world, &shared, &counting, &poses, 8).unwrap();
    let stopped = counting.stopped.into_inner();
    assert!(stopped > 0, "no goal edge was stopped at its cap");
    let full = search_lockstep(&world, &shared, &Probe::new(&eval, false), &poses, 8).unwrap();
    let with_path = capped.iter().filter(|o| o.path.is_some()).count();
    assert!(with_path >= 10, "only {with_path} entries found a path");
    for (k, (a, b)) in capped.iter().zip(&full).enumerate() {
        assert_eq!(
            a, b,
            "entry {k}: stopping goal edges at their cap changed the outcome"
        );
    }
}

#[test]
fn the_turn_refinement_only_lowers_costs_and_each_new_path_passes_every_check() {
    use needleplan::planner::refine::refine;
    let scn = synthetic_scenario();
    let (world, s, pts) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let shared = MapShared::new(&world, MapParams::for_world(&world));
    let tasks = shell_tasks(&world, s.target, 6, 40);
    let first: Vec<Option<PathResult>> = search_lockstep(&world, &shared, &eval, &tasks, 8)
        .unwrap()
        .into_iter()
        .map(|o| o.path)
        .collect();
    let blocked = vec![false; tasks.len()];
    let tol = 0.001;
    let run = |tasks: &[(DVec3, DVec3)], paths: &[Option<PathResult>], e: &dyn EdgeEvaluator| {
        let mut p = paths.to_vec();
        let rep = refine(&world, &shared, e, tasks, &mut p, &blocked, tol).unwrap();
        (p, rep)
    };
    let (after, rep) = run(&tasks, &first, &eval);
    let mut changed = 0;
    for (k, ((b, n), &(e, h))) in first.iter().zip(&after).zip(&tasks).enumerate() {
        match (b, n) {
            (Some(b), Some(n)) if rep.changed[k] => {
                assert!(
                    n.cost < b.cost * (1.0 - tol),
                    "entry {k}: {} against {}",
                    n.cost,
                    b.cost
                );
                check_path(&world, &eval, n, &pts, e, h);
                // Everything before the last primitive is kept; the primitive grows.
                let m = b.arcs.len() - 2;
                assert_eq!(n.arcs.len(), m + 2, "entry {k}");
                assert_eq!(n.arcs[..m], b.arcs[..m], "entry {k}");
                assert!(n.arcs[m].length > b.arcs[m].length, "entry {k}");
                changed += 1;
            }
            (b, n) => {
                assert!(!rep.changed[k]);
                assert_eq!(b, n, "entry {k} changed unmarked");
            }
        }
    }
    assert!(changed >= 2, "{changed} paths of 40 refined");
    // Reverse order, and an evaluator that ignores the caps: the same paths.
    let (mut rt, mut rp) = (tasks.clone(), first.clone());
    rt.reverse();
    rp.reverse();
    let (mut back, _) = run(&rt, &rp, &eval);
    back.reverse();
    assert_eq!(after, back);
    let uncapped = Probe::new(&eval, false);
    let (full, rep2) = run(&tasks, &first, &uncapped);
    assert_eq!(after, full);
    assert_eq!(rep, rep2);
}

#[test]
fn the_second_look_returns_only_paths_below_its_bound_and_each_passes_every_check() {
    use needleplan::planner::map::{search_second_look, SECOND_LOOKS};
    let scn = synthetic_scenario();
    let (world, s, pts) = synthetic_world(&scn);
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let shared = MapShared::new(&world, MapParams::for_world(&world));
    let tasks = shell_tasks(&world, s.target, 1212, 16);
    let first = search_lockstep(&world, &shared, &eval, &tasks, 4).unwrap();
    let prm = &shared.params;
    // One level's share of the budget per order.
    let share = SECOND_LOOKS.len() as u64 * prm.max_edges / (u64::from(prm.max_level) + 1);
    // A loose bound (twice the first pass's cost, or none without a path), then a
    // bound nothing can beat.
    let loose: Vec<f64> = first
        .iter()
        .map(|o| o.path.as_ref().map_or(f64::INFINITY, |p| 2.0 * p.cost))
        .collect();
    let outs = search_second_look(&world, &shared, &eval, &tasks, &loose).unwrap();
    let mut found = 0;
    for ((o, &(e, h)), &b) in outs.iter().zip(&tasks).zip(&loose) {
        assert!(
            o.edges_evaluated <= share,
            "{} > {share}",
            o.edges_evaluated
        );
        if let Some(p) = &o.path {
            assert!(p.cost < b, "{} is not below its bound {b}", p.cost);
            check_path(&world, &eval, p, &pts, e, h);
            found += 1;
        }
    }
    assert!(
        found >= 10,
        "paths below twice the first cost for {found} of 16"
    );
    // The same entries in reverse order: the same outcomes.
    let (mut rt, mut rb) = (tasks.clone(), loose.clone());
    rt.reverse();
    rb.reverse();
    let mut back = search_second_look(&world, &shared, &eval, &rt, &rb).unwrap();
    back.reverse();
    assert_eq!(outs, back);
    // A bound of zero settles every search before its first edge.
    let zero = vec![0.0; tasks.len()];
    for o in search_second_look(&world, &shared, &eval, &tasks, &zero).unwrap() {
        assert!(o.path.is_none());
        assert_eq!(o.edges_evaluated, 0);
        assert!(
            matches!(o.end, SearchEnd::Settled | SearchEnd::BlockedAtEntry),
            "{:?}",
            o.end
        );
    }
}

/// The cases behind the second look (D17), on the real 2 mm STN case. Entry 21 starts
/// 2.2 mm from a vessel; its first pass settles in a corridor that costs 3.90, and the
/// second look (two orders on a lattice of 3/4 ℓ) finds one that is at least 15 %
/// cheaper. Entry 1286's first pass settles at 2.82; the second look finds a path at
/// least 5 % cheaper. Each path is checked by brute force against
/// every obstacle voxel centre of the volume: the start pose, κ, G1, clearance every
/// 0.1 mm and the end in the target. Its cost recounted with exact distances is at
/// least the search's (whose distances are upper bounds: `cost::COST_MODEL_NOTE`) and
/// still below the fraction of the first pass's cost (itself at most its recount).
#[test]
fn real_anatomy_the_second_look_finds_cheaper_corridors_for_entries_21_and_1286_checked_by_brute_force(
) {
    use needleplan::cost::brute::BruteEvaluator;
    use needleplan::planner::map::search_second_look;
    let Some((scn, prep)) = mni_stn_left_2mm() else {
        return;
    };
    let w = &prep.world;
    let brute = BruteEvaluator::new(&scn, &prep.vol, &scn.cost).unwrap();
    let eval = CpuEvaluator::new(&w.fields, &w.cost).unwrap();
    let shared = w.map_shared();
    for (id, factor) in [(21, 0.85), (1286, 0.95)] {
        let e = prep.entries.iter().find(|e| e.id == id).expect("the entry");
        let pose = (e.pos, e.headings[0]);
        let first = search_lockstep(w, shared, &eval, &[pose], 1).unwrap();
        let c1 = first[0].path.as_ref().expect("a first path").cost;
        let look = search_second_look(w, shared, &eval, &[pose], &[c1]).unwrap();
        let p = look[0].path.as_ref().expect("a cheaper corridor");
        assert!(p.cost < factor * c1, "entry {id}: {} against {c1}", p.cost);
        let exact = check_by_brute_force(w, &brute, p, pose);
        assert!(
            exact >= p.cost * (1.0 - 1e-12),
            "entry {id}: recount {exact} below the search's cost {}",
            p.cost
        );
        assert!(
            exact < factor * c1,
            "entry {id}: recount {exact} against {c1}"
        );
    }
}

/// The checks of a real-anatomy path by brute force (see above); returns the path's cost
/// with exact distances.
fn check_by_brute_force(
    w: &World,
    brute: &needleplan::cost::brute::BruteEvaluator,
    p: &PathResult,
    pose: (DVec3, DVec3),
) -> f64 {
    let first_arc = p.arcs.first().unwrap();
    assert!((first_arc.start - pose.0).length() < 1e-9);
    assert!(first_arc.head.angle_between(pose.1) < 1e-6);
    let (mut s0, mut cost) = (0.0, 0.0);
    let l_min = w.l_min(pose.0);
    for (i, a) in p.arcs.iter().enumerate() {
        assert!(
            a.kappa <= w.needle.kappa_max + 1e-12,
            "κ {} on arc {i}",
            a.kappa
        );
        if let Some(b) = p.arcs.get(i + 1) {
            assert!((a.end() - b.start).length() < 1e-9, "continuous at {i}");
            assert!(a.end_heading().angle_between(b.head) < 1e-6, "G1 at {i}");
        }
        let r = brute.evaluate_one(&EdgeQuery { arc: *a, s0, l_min });
        assert!(!r.eval.collides, "arc {i} collides by brute force");
        cost += r.eval.cost;
        s0 += a.length;
    }
    for c in 0..brute.classes() {
        let d = brute.sampled_min(c, &p.arcs, 0.1, 50.0);
        assert!(
            d > w.cost.r_c,
            "class {c}: {d} mm from an obstacle voxel centre"
        );
    }
    assert!(
        w.in_goal(p.arcs.last().unwrap().end()),
        "ends in the target"
    );
    cost
}
