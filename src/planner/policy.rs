//! The default policy (D17): per entry LinearPath, CurvePath and the map search, then
//! RRT* (Alg. 1 with the D14 budget) only where it can still change an answer, then
//! MinimumCost.
//!
//! * An entry within r_c of an obstacle voxel centre is settled at once (`blocked at
//!   entry`): no edge can leave it, so nothing is searched.
//! * The map search's fallback pass ([`map::search_lockstep_with`]) runs only for
//!   entries that neither LinearPath nor CurvePath reaches.
//! * RRT* runs for an entry only when the map search stopped by its budget without a
//!   path (or with one from the fallback pass alone) and neither LinearPath nor
//!   CurvePath found one. Where the line was feasible, RRT* at the D14 budget never beat
//!   it (0 of 53 such entries of the phantom, which took 30 % of its RRT* iterations).
//!   Measured on the shipped scenarios (`docs/method.md`): where the lattice
//!   was exhausted at the finest resolution, RRT* at fixed N = 10000 found no path
//!   either; where the map search found a path, RRT* at N = 10000 was more than 5 %
//!   cheaper on 1 of 849 entries (real 2 mm STN), 19 of 881 (fornix) and 3 of 1344
//!   (1 mm), at 31× the time of N = 1000 for every entry.

use glam::DVec3;

use super::map::{self, MapShared, SearchEnd};
use super::{
    curve, linear, plan_lockstep_with, recount, Clearances, Method, PathResult, PlanOutcome, World,
};
use crate::cost::{EdgeEvaluator, EdgeQuery};
use crate::error::Result;

/// Plans `entries` (position, heading, seed) by the default policy, `group` at a time
/// in lockstep (D9), measuring the clearances of `which` paths. Results do not depend
/// on `group`, threads or entry order.
pub fn plan_default_lockstep(
    world: &World,
    shared: &MapShared,
    eval: &dyn EdgeEvaluator,
    entries: &[(DVec3, DVec3, u64)],
    group: usize,
    which: Clearances,
) -> Result<Vec<PlanOutcome>> {
    // LinearPath and CurvePath of every entry that is not blocked (within r_c of an
    // obstacle voxel centre: the map search settles those at once), in one batch.
    let blocked: Vec<bool> = entries
        .iter()
        .map(|&(e, _, _)| world.obstacle_within(e, world.cost.r_c).is_some())
        .collect();
    let mut queries: Vec<EdgeQuery> = Vec::new();
    // (entry, method, first query, queries): CurvePath has two edges with a final
    // straight.
    let mut slots: Vec<(usize, Method, usize, usize)> = Vec::new();
    for (i, &(e, h, _)) in entries.iter().enumerate() {
        if blocked[i] {
            continue;
        }
        slots.push((i, Method::Line, queries.len(), 1));
        queries.push(linear::query(world, e));
        let cq = curve::queries(world, e, h);
        if !cq.is_empty() {
            slots.push((i, Method::Curve, queries.len(), cq.len()));
            queries.extend(cq);
        }
    }
    let mut evals = Vec::new();
    eval.evaluate(&queries, &mut evals)?;
    let mut singles: Vec<(Option<PathResult>, Option<PathResult>)> =
        vec![(None, None); entries.len()];
    for &(i, method, k, n) in &slots {
        let p = if n == 1 {
            super::single_path(world, method, queries[k].arc, &evals[k])
        } else {
            let arcs = queries[k..k + n].iter().map(|q| q.arc).collect();
            super::chain_path(world, method, arcs, &evals[k..k + n])
        };
        match method {
            Method::Line => singles[i].0 = p,
            _ => singles[i].1 = p,
        }
    }
    // The map search; its fallback pass only where neither single edge has a path (on
    // the phantom it found paths for 6 entries, none of them with a feasible line or arc).
    let poses: Vec<(DVec3, DVec3)> = entries.iter().map(|&(e, h, _)| (e, h)).collect();
    let fallback: Vec<bool> = singles
        .iter()
        .map(|(l, c)| l.is_none() && c.is_none())
        .collect();
    let maps = map::search_lockstep_with(world, shared, eval, &poses, group, &fallback)?;
    let mut outs: Vec<PlanOutcome> = maps
        .iter()
        .zip(singles)
        .map(|(m, (line, curve))| PlanOutcome {
            line,
            curve,
            rrt: None,
            map: m.path.clone(),
            map_end: Some(m.end),
            best: None,
            rrt_first_iteration: None,
            iterations: 0,
            best_cost_per_iteration: Vec::new(),
            edges_evaluated: m.edges_evaluated,
            failure: m.failure,
        })
        .collect();
    for &(i, _, _, n) in &slots {
        outs[i].edges_evaluated += n as u64;
    }
    // RRT* where the map search ran out of budget without a path, and neither the line
    // nor the arc has one.
    let rerun: Vec<usize> = (0..entries.len())
        .filter(|&i| {
            fallback[i]
                && (maps[i].path.is_none() || maps[i].fallback)
                && maps[i].end == SearchEnd::Budget
        })
        .collect();
    if !rerun.is_empty() {
        let tasks: Vec<(DVec3, DVec3, u64)> = rerun.iter().map(|&i| entries[i]).collect();
        let rrts = plan_lockstep_with(world, eval, &tasks, group, Clearances::Every)?;
        for (&i, r) in rerun.iter().zip(rrts) {
            let o = &mut outs[i];
            o.rrt = r.rrt;
            o.rrt_first_iteration = r.rrt_first_iteration;
            o.iterations = r.iterations;
            o.best_cost_per_iteration = r.best_cost_per_iteration;
            o.edges_evaluated += r.edges_evaluated;
            if o.rrt.is_some() {
                o.failure = None;
            } else if let (Some(a), Some(b)) = (o.failure.as_mut(), r.failure) {
                // Keep the closer approach of the two searches.
                if b.closest_goal_mm < a.closest_goal_mm {
                    *a = b;
                }
            }
        }
    }
    // Exact clearance (D2) over the paths that RRT*'s run did not already measure.
    let exact = super::exact_evaluators(world)?;
    for o in &mut outs {
        recount::measure(world, exact.as_deref(), o, which, false)?;
        if o.best.is_some() {
            o.failure = None;
        }
    }
    Ok(outs)
}
