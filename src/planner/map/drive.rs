//! The map search of many entries: lockstep groups with the fallback pass
//! ([`search_lockstep`]), and the second look ([`search_second_look`]) with its
//! searches ([`SECOND_LOOKS`]).

use glam::DVec3;

use super::search::{MapPlanner, Pass};
use super::{MapOutcome, MapShared, SearchEnd};
use crate::planner::World;

/// The searches of a second look ([`search_second_look`]), each a search of its own:
/// (weight of the turning term in its queue order, its primitive length as a share of
/// the first pass's ℓ).
///
/// *Orders.* Both are greedier than the first pass's (weight 1). The greedier an
/// order, the sooner it follows the field's direction, and the sooner it leaves a
/// corridor that needs a wider turn first; no one weight served both entries of the
/// real 2 mm STN case that needed a second look (`docs/method.md`):
/// entry 21 found its corridor from scratch after 14 617 edges at weight 1, 7 721 at 2,
/// 4 089 at 4, 2 361 at 8 and 1 289 at 16, and with its cost as the incumbent and 2000
/// edges at 8 and 16 only; entry 1286 found a path 2.61 (against 2.82) at weight 3
/// within 1500 edges, and none cheaper at 2, 5, 6, 8 or 16 within 3000.
///
/// *Lattices.* The greedy search runs on a lattice of 3/4 ℓ, whose turns end where the
/// first pass's cannot (at ℓ = 8 mm a needle turns for 8, 16 or 24 mm; at 6 mm for 6,
/// 12, 18 or 24), the milder one on the first pass's. Measured against both on the
/// first pass's lattice, on the real 2 mm STN and 1 mm STN cases and the two
/// phantom cases (`docs/method.md`): no entry's cost rose and 4, 9, 12 and
/// 5 fell (2 mm: entry 21 from 3.067 to 2.917, 1286 from 2.616 to 2.518), with about
/// as many edges. Both on 3/4 ℓ found as much at 2 mm but raised 6 phantom-fornix
/// entries and one 1 mm entry (a neighbour's second look that fed its exchange found
/// another corridor); the weight-3 search alone on 3/4 ℓ left entry 1286 at 2.58.
pub const SECOND_LOOKS: [(f64, f64); 2] = [(16.0, 0.75), (3.0, 1.0)];

/// Runs the map search for many entries, `group` at a time in lockstep (one batch of
/// edges per round for the whole group). Results equal a one-at-a-time run.
///
/// An entry whose search spent its budget without a path is searched once more, ordered
/// by the position-only field (the *fallback pass*, a third of the budget at the first
/// level): the turning term steers away from headings that a detour needs. Its outcome
/// counts the edges of both passes; without a path it keeps the first pass's ending.
pub fn search_lockstep(
    world: &World,
    shared: &MapShared,
    eval: &dyn crate::cost::EdgeEvaluator,
    entries: &[(DVec3, DVec3)],
    group: usize,
) -> crate::error::Result<Vec<MapOutcome>> {
    search_lockstep_with(
        world,
        shared,
        eval,
        entries,
        group,
        &vec![true; entries.len()],
    )
}

/// [`search_lockstep`] with the fallback pass only for the entries whose `fallback`
/// flag is set (the default policy leaves out those a line or arc already reaches).
pub fn search_lockstep_with(
    world: &World,
    shared: &MapShared,
    eval: &dyn crate::cost::EdgeEvaluator,
    entries: &[(DVec3, DVec3)],
    group: usize,
    fallback: &[bool],
) -> crate::error::Result<Vec<MapOutcome>> {
    let mut out = search_pass(world, shared, eval, entries, group, false)?;
    let again: Vec<usize> = (0..out.len())
        .filter(|&i| {
            fallback.get(i).copied().unwrap_or(true)
                && out[i].path.is_none()
                && out[i].end == SearchEnd::Budget
        })
        .collect();
    if !again.is_empty() {
        let poses: Vec<(DVec3, DVec3)> = again.iter().map(|&i| entries[i]).collect();
        let second = search_pass(world, shared, eval, &poses, group, true)?;
        for (&i, o) in again.iter().zip(second) {
            let first = &mut out[i];
            first.edges_evaluated += o.edges_evaluated;
            first.expansions += o.expansions;
            if o.path.is_some() {
                // Else the first pass's ending (budget, at its finest level) stands.
                first.path = o.path;
                first.failure = None;
                first.fallback = true;
            }
        }
    }
    Ok(out)
}

/// The *second look* (D17) from each of `entries`: the map search twice more, once per
/// search of [`SECOND_LOOKS`] (the turning term weighted greedier than the first
/// pass's, on a lattice of its own), each at the first level with a level's share of
/// the budget and the cost the entry already has, `bounds[i]`, as its incumbent (it
/// prunes and settles as a path of that cost would, and the no-gain window is the widest,
/// `settle_edges × settle_growth`, counted from the start). The two searches of an entry
/// are independent; its outcome is the cheaper of their paths (the first order's on a
/// tie), and it holds a path only when that is cheaper than its bound. Its edge count
/// is that of both; its ending and level are those of the search whose path it holds
/// (of the first order's when neither found one). The exchange stage gives a second
/// look to the entries whose cost stands far above their neighbours'
/// (`sweep::exchange`). They are few, so each search runs on its own (in parallel:
/// rayon) rather than in lockstep groups.
pub fn search_second_look(
    world: &World,
    shared: &MapShared,
    eval: &(dyn crate::cost::EdgeEvaluator + Sync),
    entries: &[(DVec3, DVec3)],
    bounds: &[f64],
) -> crate::error::Result<Vec<MapOutcome>> {
    use rayon::prelude::*;
    let orders = SECOND_LOOKS.len();
    let one = |t: usize| {
        let (k, (turn, step)) = (t / orders, SECOND_LOOKS[t % orders]);
        let pass = [Pass::SecondLook {
            bound: bounds[k],
            turn,
            step,
        }];
        search_passes(world, shared, eval, &entries[k..=k], &pass, 1)
    };
    let outs: Vec<MapOutcome> = (0..entries.len() * orders)
        .into_par_iter()
        .map(one)
        .collect::<crate::error::Result<Vec<Vec<MapOutcome>>>>()?
        .into_iter()
        .flatten()
        .collect();
    Ok(outs.chunks(orders).map(cheaper_of).collect())
}

/// One outcome from the searches of one entry ([`search_second_look`]): the cheapest
/// path (the earliest on a tie), with the edges of all.
fn cheaper_of(outs: &[MapOutcome]) -> MapOutcome {
    let cost = |o: &MapOutcome| o.path.as_ref().map_or(f64::INFINITY, |p| p.cost);
    let mut k = 0;
    for (i, o) in outs.iter().enumerate() {
        if cost(o) < cost(&outs[k]) {
            k = i;
        }
    }
    let mut out = outs[k].clone();
    out.edges_evaluated = outs.iter().map(|o| o.edges_evaluated).sum();
    out.expansions = outs.iter().map(|o| o.expansions).sum();
    out
}

fn search_pass(
    world: &World,
    shared: &MapShared,
    eval: &dyn crate::cost::EdgeEvaluator,
    entries: &[(DVec3, DVec3)],
    group: usize,
    plain: bool,
) -> crate::error::Result<Vec<MapOutcome>> {
    let pass = if plain { Pass::Fallback } else { Pass::First };
    search_passes(
        world,
        shared,
        eval,
        entries,
        &vec![pass; entries.len()],
        group,
    )
}

fn search_passes(
    world: &World,
    shared: &MapShared,
    eval: &dyn crate::cost::EdgeEvaluator,
    entries: &[(DVec3, DVec3)],
    passes: &[Pass],
    group: usize,
) -> crate::error::Result<Vec<MapOutcome>> {
    let group = group.max(1);
    let mut out = Vec::with_capacity(entries.len());
    let mut batch = crate::planner::Batch::default();
    for (chunk, kinds) in entries.chunks(group).zip(passes.chunks(group)) {
        let mut planners: Vec<MapPlanner> = chunk
            .iter()
            .zip(kinds)
            .map(|(&(e, h), &k)| MapPlanner::for_pass(world, shared, e, h, k))
            .collect();
        batch.run_capped(
            &mut planners,
            eval,
            |p, q, caps| p.propose_capped(world, shared, q, caps),
            |p, r| p.accept(world, shared, r),
        )?;
        out.extend(planners.iter().map(|p| p.finish(world)));
    }
    Ok(out)
}
