//! Stage **exchange** (D17): once every entry of a map sweep is planned, the neighbour
//! exchange ([`planner::exchange`]) runs over the finished lines, then the second look
//! and, last, the turn refinement ([`planner::refine`]); each entry whose path they
//! improved gets the new path, cost and exact clearance. A map run computes
//! every profile after that, from the stored paths ([`fill_profiles`]).
//!
//! It reads only the lines (the journal), so a resumed run, and the merge of shards,
//! give the same result as one uninterrupted run. A shard holds only some entries (its
//! neighbours are in other shards), so a shard leaves the exchange to `merge`.

use glam::DVec3;
use rayon::prelude::*;

use super::results::JournalLine;
use super::{method_from_name, path_record};
use crate::cost::{EdgeEvaluator, EdgeQuery};
use crate::error::Result;
use crate::geometry::Arc;
use crate::planner::exchange::{exchange, ExchangeParams, ExchangeReport};
use crate::planner::profile::{ProfileIndex, ProfileRecord, PROFILE_STEP_MM};
use crate::planner::{self, PathResult, World};

/// The arcs of a stored path: each arc's start, heading, curvature and length as
/// stored, its bending direction from its chord (to the next arc's start, or the
/// path's last point).
pub fn arcs_of(rec: &super::PathRecord) -> Vec<Arc> {
    let n = rec.arcs.len();
    (0..n)
        .map(|i| {
            let a = &rec.arcs[i];
            let start = DVec3::from_array(a.start);
            let head = DVec3::from_array(a.heading);
            let end = if i + 1 < n {
                DVec3::from_array(rec.arcs[i + 1].start)
            } else {
                rec.polyline
                    .last()
                    .map_or(start + head * a.length, |p| DVec3::from_array(*p))
            };
            let c = end - start;
            let perp = c - c.dot(head) * head;
            let normal = if a.curvature > 0.0 {
                perp.try_normalize().unwrap_or(DVec3::ZERO)
            } else {
                DVec3::ZERO
            };
            Arc {
                start,
                head,
                kappa: if normal == DVec3::ZERO {
                    0.0
                } else {
                    a.curvature
                },
                length: a.length,
                normal,
            }
        })
        .collect()
}

/// What the exchange stage did (printed by `sweep` and `merge`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExchangeSummary {
    pub rounds: usize,
    /// Entries whose path the exchange made cheaper, and those of them that had none.
    pub improved: usize,
    pub gained: usize,
    /// Edges of the exchange's rounds.
    pub edges: u64,
    /// Entries given a second look, those it made cheaper (their path still its own
    /// at the end), and its edges.
    pub looked: usize,
    pub look_improved: usize,
    pub look_edges: u64,
    /// Paths the exchange, the second look or the refinement took whose exact recount
    /// was not below the entry's reported cost: the entry kept its path.
    pub reverted: usize,
    /// Entries whose path the turn refinement made cheaper ([`planner::refine`]).
    pub refined: usize,
    pub seconds: f64,
}

impl std::fmt::Display for ExchangeSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "map exchange: {} entries refined a turn; {} entries took a cheaper path from a neighbour's ({} of them had none), {} rounds, {} edges; second look: {} of {} entries cheaper, {} edges; {} taken paths not cheaper when recounted exactly (kept the old); {:.2} s",
            self.refined,
            self.improved,
            self.gained,
            self.rounds,
            self.edges,
            self.look_improved,
            self.looked,
            self.look_edges,
            self.reverted,
            self.seconds
        )
    }
}

/// Runs the exchange over `lines` (every entry of the run, in any order: they are
/// taken by entry id) and writes its gains into them. `None` when the scenario turns
/// it off (`planner.map_exchange_candidates = 0`) or does not plan by the map search.
pub fn apply(
    world: &World,
    eval: &(dyn EdgeEvaluator + Sync),
    lines: &mut [JournalLine],
) -> Result<Option<ExchangeSummary>> {
    if !enabled(&world.planner) {
        return Ok(None);
    }
    let t = std::time::Instant::now();
    lines.sort_by_key(|l| l.row.id);
    let mut summary = apply_with(world, eval, lines)?;
    summary.seconds = t.elapsed().as_secs_f64();
    Ok(Some(summary))
}

/// The planner parameters plan by the map search with the exchange on.
pub fn enabled(p: &crate::scenario::PlannerParams) -> bool {
    p.method == crate::scenario::PlanMethod::Map && p.map_exchange_candidates > 0
}

/// A stored path as a planner path: its arcs ([`arcs_of`]), cost and length as stored,
/// and the row's clearance `min_dist_mm` (a class without one: infinite). `None` for an
/// unknown method name.
pub fn path_result(rec: &super::PathRecord, min_dist_mm: &[Option<f64>]) -> Option<PathResult> {
    Some(PathResult {
        method: method_from_name(&rec.method)?,
        arcs: arcs_of(rec),
        cost: rec.cost,
        length: rec.length_mm,
        min_dist: min_dist_mm
            .iter()
            .map(|d| d.unwrap_or(f64::INFINITY))
            .collect(),
    })
}

/// A stored path evaluated again in `world`: forward from its entry (D5, its own s0 and
/// L_min) by `eval`, with its exact clearance (D2) and its exactly recounted cost
/// ([`planner::recount`]) under the exact model. `None` when one of its arcs collides,
/// or for an unknown method name. `plan --from` takes a sweep's path this way, so the
/// cost it reports is measured, not copied.
pub fn evaluate_stored(
    world: &World,
    eval: &dyn EdgeEvaluator,
    rec: &super::PathRecord,
) -> Result<Option<PathResult>> {
    let arcs = arcs_of(rec);
    let (Some(first), Some(method)) = (arcs.first(), method_from_name(&rec.method)) else {
        return Ok(None);
    };
    let l_min = world.l_min(first.start);
    let mut s0 = 0.0;
    let queries: Vec<EdgeQuery> = arcs
        .iter()
        .map(|a| {
            let q = EdgeQuery { arc: *a, s0, l_min };
            s0 += a.length;
            q
        })
        .collect();
    let mut evals = Vec::new();
    eval.evaluate(&queries, &mut evals)?;
    if evals.iter().any(|e| e.collides) {
        return Ok(None);
    }
    let n_o = world.fields.classes();
    let mut cost: f64 = evals.iter().map(|e| e.cost).sum();
    let min_dist = match planner::exact_evaluators(world)? {
        Some(ev) => {
            cost = world.recount()?.path_cost(world, &arcs)?;
            planner::multigrid::path_min_dist(&ev, &arcs)?
        }
        None => (0..n_o)
            .map(|c| {
                evals
                    .iter()
                    .map(|e| e.min_dist[c] as f64)
                    .fold(f64::INFINITY, f64::min)
            })
            .collect(),
    };
    Ok(Some(PathResult {
        method,
        arcs,
        cost,
        length: s0,
        min_dist,
    }))
}

/// An entry of a finished sweep (`plan --from`): its row and its stored best path.
#[derive(Clone, Debug)]
pub struct SweepEntry {
    pub row: super::EntryRow,
    pub path: Option<super::PathRecord>,
}

/// The entry of the finished sweep in `dir` at `entry` (world mm, to 1 µm: entries are
/// voxel centres, written with full precision in `results.csv`).
pub fn sweep_entry(dir: &std::path::Path, entry: [f64; 3]) -> Result<SweepEntry> {
    let res = super::results::read_results(dir)?;
    let e = DVec3::from_array(entry);
    let Some(row) = res
        .entries
        .into_iter()
        .find(|r| (DVec3::from_array(r.position) - e).length() <= 1e-3)
    else {
        return Err(crate::error::Error::Input(format!(
            "{}: the sweep has no entry at {entry:?} mm (take x_mm, y_mm, z_mm from its results.csv)",
            dir.display()
        )));
    };
    let path = super::results::read_path(dir, row.id)?;
    Ok(SweepEntry { row, path })
}

/// Puts the sweep's map path of `entry` in place of `out`'s (planned from the same pose,
/// `heading`) when it is cheaper: evaluated again in `world` by `eval`, it must
/// reproduce the sweep's cost. Returns the path's cost when it was taken; `None` when
/// the sweep's best is no map path, the heading differs, or it is not cheaper. Errors
/// when the stored path collides or costs otherwise here (another volume).
pub fn take_sweep_path(
    world: &World,
    eval: &dyn EdgeEvaluator,
    entry: &SweepEntry,
    heading: DVec3,
    out: &mut planner::PlanOutcome,
) -> Result<Option<f64>> {
    let (row, Some(rec)) = (&entry.row, &entry.path) else {
        return Ok(None);
    };
    if rec.method != "map" || (heading - DVec3::from_array(row.heading)).length() > 1e-9 {
        return Ok(None);
    }
    let bad =
        |what: String| crate::error::Error::Input(format!("entry {} of the sweep: {what}", row.id));
    let Some(p) = evaluate_stored(world, eval, rec)? else {
        return Err(bad(
            "its path collides in this world; is the sweep's volume the same?".into(),
        ));
    };
    if (p.cost - rec.cost).abs() > 1e-9 * rec.cost.abs().max(1.0) {
        return Err(bad(format!(
            "its path costs {} here against {} in the sweep",
            p.cost, rec.cost
        )));
    }
    if out.map.as_ref().is_some_and(|m| m.cost <= p.cost) {
        return Ok(None);
    }
    let cost = p.cost;
    out.map = Some(p);
    out.best = planner::minimum_cost(out);
    if out.best.is_some() {
        out.failure = None;
    }
    Ok(Some(cost))
}

/// Gives every line with a path and without a profile its path's clearance profile, in
/// parallel: a map run's lines after the exchange (its planning leaves them out), or a
/// journal written before profiles existed. Under the exact clearance model the line's
/// clearance per class becomes the profile's closest approach (the path's exact
/// clearance, D2; [`FAR`](crate::field::FAR) for a class without voxels, as
/// `CpuEvaluator::path_min_dist` gives it): a map run's planning and exchange leave it
/// to this stage (`sweep::Profiles::Later`). Returns false when no line needed one.
pub fn fill_profiles(world: &World, lines: &mut [JournalLine]) -> Result<bool> {
    if !lines
        .iter()
        .any(|l| l.path.is_some() && l.profile.is_none())
    {
        return Ok(false);
    }
    let ix = ProfileIndex::new(world)?;
    let exact = world.cost.clearance == crate::scenario::Clearance::Exact;
    lines.par_iter_mut().try_for_each(|l| -> Result<()> {
        if let (Some(rec), None) = (&l.path, &l.profile) {
            let arcs = arcs_of(rec);
            let prof = ix.profile(&arcs, PROFILE_STEP_MM)?;
            if exact {
                l.row.min_dist_mm = (0..prof.classes.len())
                    .map(|c| Some(prof.min_dist(c).unwrap_or(crate::field::FAR as f64)))
                    .collect();
            }
            l.profile = Some(ProfileRecord::of(&rec.method, &prof));
        }
        Ok(())
    })?;
    Ok(true)
}

fn apply_with(
    world: &World,
    eval: &(dyn EdgeEvaluator + Sync),
    lines: &mut [JournalLine],
) -> Result<ExchangeSummary> {
    let poses: Vec<(DVec3, DVec3)> = lines
        .iter()
        .map(|l| {
            (
                DVec3::from_array(l.row.position),
                DVec3::from_array(l.row.heading),
            )
        })
        .collect();
    let mut paths: Vec<Option<PathResult>> = lines
        .iter()
        .map(|l| path_result(l.path.as_ref()?, &l.row.min_dist_mm))
        .collect();
    let blocked: Vec<bool> = poses
        .iter()
        .map(|p| world.obstacle_within(p.0, world.cost.r_c).is_some())
        .collect();
    let prm = ExchangeParams::for_world(world);
    let original = paths.clone();
    let mut rep = exchange(world, eval, &poses, &mut paths, &blocked, &prm)?;
    // The exchange, the second look and the refinement compare the evaluator's costs,
    // which may be below the exact ones (`planner::recount`): a path they took is kept
    // only when its exact recount is below the cost the entry had before (itself
    // recounted).
    let mut reverted = keep_cheaper(world, &mut paths, &original, &mut rep.changed)?;
    // Per entry: its path came from the exchange (else from its own search or RRT*).
    let mut joined = rep.changed.clone();
    let mid = paths.clone();
    // The second look is for entries whose own search found a corridor and stopped.
    let found = |l: &JournalLine| {
        use crate::planner::map::SearchEnd;
        let ended = |e: SearchEnd| l.row.search_end.as_deref() == Some(e.label().as_str());
        ended(SearchEnd::Settled) || ended(SearchEnd::NoGain { edges: 0 })
    };
    let eligible: Vec<bool> = lines.iter().map(found).collect();
    let mut look = second_look(
        world, eval, &poses, &mut paths, &blocked, &eligible, &prm, &mut rep,
    )?;
    for (i, &c) in look.changed.iter().enumerate() {
        if c {
            joined[i] = false;
        }
    }
    let mut later = look.changed.clone();
    if let Some(again) = &look.exchange {
        rep.rounds += again.rounds;
        rep.gained += again.gained;
        for i in 0..rep.edges.len() {
            rep.edges[i] += again.edges[i];
            if again.changed[i] {
                joined[i] = true;
                later[i] = true;
            }
        }
    }
    let touched = later.clone();
    reverted += keep_cheaper(world, &mut paths, &mid, &mut later)?;
    for i in 0..later.len() {
        if touched[i] && !later[i] {
            look.changed[i] = false;
            joined[i] = rep.changed[i];
        }
    }
    // Last, every path's last turn off the lattice ([`planner::refine`]): it only
    // replaces a path by a cheaper one, so it changes nothing that came before.
    let mut turned = vec![false; paths.len()];
    // (Not with a finish to reach: it re-aims the last turn at the goal region.)
    if world.planner.map_refine && !world.finish.active() {
        let before = paths.clone();
        let refined = planner::refine::refine(
            world,
            world.map_shared(),
            eval,
            &poses,
            &mut paths,
            &blocked,
            prm.tolerance,
        )?;
        for (e, r) in rep.edges.iter_mut().zip(&refined.edges) {
            *e += r;
        }
        turned = refined.changed;
        reverted += keep_cheaper(world, &mut paths, &before, &mut turned)?;
    }
    let summary = ExchangeSummary {
        rounds: rep.rounds,
        improved: joined.iter().filter(|&&j| j).count(),
        gained: rep.gained,
        edges: rep.edges.iter().sum::<u64>() - look.edges,
        looked: look.entries,
        look_improved: (0..joined.len())
            .filter(|&i| look.changed[i] && !joined[i])
            .count(),
        look_edges: look.edges,
        reverted,
        refined: turned.iter().filter(|&&t| t).count(),
        seconds: 0.0,
    };
    let exact = world.cost.clearance == crate::scenario::Clearance::Exact;
    // The changed entries' rows. Their exact clearance comes with their profile
    // (`fill_profiles`); under the bound model it is the evaluator's.
    lines
        .par_iter_mut()
        .zip(paths.par_iter_mut())
        .enumerate()
        .try_for_each(|(i, (l, p))| -> Result<()> {
            l.row.edges_evaluated += rep.edges[i];
            if !(joined[i] || look.changed[i] || turned[i]) {
                return Ok(());
            }
            let mut p = p.take().expect("a changed entry has a path");
            if exact {
                p.min_dist.clear();
            }
            let r = &mut l.row;
            r.map_feasible = true;
            r.map_exchange = joined[i];
            r.map_second_look = look.changed[i] && !joined[i];
            r.map_refined = turned[i];
            r.map_cost = Some(p.cost);
            r.method = Some("map".into());
            r.cost = Some(p.cost);
            r.length_mm = Some(p.length);
            r.min_dist_mm = (0..r.min_dist_mm.len())
                .map(|c| p.min_dist.get(c).copied())
                .collect();
            r.failure = None;
            r.end = super::results::EndColumns::of(world, r.position, Some(&p.arcs));
            // The profile of the new path comes with the others (`fill_profiles`).
            l.profile = None;
            l.path = Some(path_record(&p));
            Ok(())
        })?;
    Ok(summary)
}

/// What [`second_look`] did.
struct Look {
    /// Entries searched again, and their edges.
    entries: usize,
    edges: u64,
    /// Per entry: the second look gave it a cheaper path.
    changed: Vec<bool>,
    /// The exchange run again from the entries it changed.
    exchange: Option<ExchangeReport>,
}

/// Under the exact model, for each entry marked `changed`: recounts its path's cost
/// ([`planner::recount`]); when that is not below the cost of its path in `before`, the
/// entry gets that path back and is unmarked. Returns how many were given back.
fn keep_cheaper(
    world: &World,
    paths: &mut [Option<PathResult>],
    before: &[Option<PathResult>],
    changed: &mut [bool],
) -> Result<usize> {
    if world.cost.clearance != crate::scenario::Clearance::Exact {
        return Ok(0);
    }
    let rc = world.recount()?;
    let exact: Vec<Option<f64>> = (0..paths.len())
        .into_par_iter()
        .map(|i| -> Result<Option<f64>> {
            match paths[i].as_ref().filter(|_| changed[i]) {
                Some(p) => Ok(Some(rc.path_cost(world, &p.arcs)?)),
                None => Ok(None),
            }
        })
        .collect::<Result<_>>()?;
    let mut back = 0;
    for (i, e) in exact.into_iter().enumerate() {
        let Some(e) = e else { continue };
        if before[i].as_ref().is_some_and(|b| e >= b.cost) {
            paths[i] = before[i].clone();
            changed[i] = false;
            back += 1;
        } else if let Some(p) = paths[i].as_mut() {
            p.cost = e;
        }
    }
    Ok(back)
}

/// The relative gap between an entry's recounted cost and its search's estimate of the
/// same path above which the estimate fooled the search, and the tolerance of the
/// tightened evaluator its second look uses ([`crate::cost::CpuEvaluator::tightened`]).
/// On the real 2 mm STN case one entry (1257: 2.811 against 3.419) is above 5 %; the
/// next is at 0.4 %.
const FOOLED_BY: f64 = 0.05;

/// The entries the estimate fooled (module `planner::recount`): eligible, path not
/// changed by the exchange, reported (recounted) cost above (1 + [`FOOLED_BY`]) × the
/// exchange's estimate of it; at most `most`, the largest gaps first (ties by index).
fn fooled(
    paths: &[Option<PathResult>],
    eligible: &[bool],
    rep: &ExchangeReport,
    most: usize,
) -> Vec<usize> {
    let mut v: Vec<(f64, usize)> = (0..paths.len())
        .filter(|&i| eligible[i] && !rep.changed[i])
        .filter_map(|i| {
            let cost = paths[i].as_ref()?.cost;
            let est = rep.estimates.get(i).copied().flatten()?;
            (cost > est * (1.0 + FOOLED_BY)).then_some((cost / est, i))
        })
        .collect();
    v.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    v.into_iter().take(most).map(|x| x.1).collect()
}

/// The map search's *second look* (D17), after the exchange: the entries whose cost is
/// more than `planner.map_second_look` times their cheapest neighbour's
/// ([`planner::exchange::outliers`]), among those whose own search ended with a path
/// (`eligible`: settled or no gain; one that spent its budget without a path has had
/// its fallback pass already, and on the phantom 1 of 99 such improved against 12 of
/// 91), at most 1 % of the entries with a path (the largest ratios first: a cap on the
/// time, as each search may take a level's share of the budget; the phantom has 190
/// entries above the ratio, whose second looks took 330 000 edges, 8 % of its
/// planning), are searched again
/// ([`planner::map::search_second_look`], their cost as the bound); an entry takes the
/// path it finds (cheaper than its own by construction), and the exchange runs again
/// from the entries that changed, so that their neighbours may join the new corridor.
/// An entry the estimate fooled ([`fooled`]) is searched again in full with the
/// tightened evaluator instead, in parallel with the others. The second look's edges
/// are counted in `rep.edges`.
fn second_look(
    world: &World,
    eval: &(dyn EdgeEvaluator + Sync),
    poses: &[(DVec3, DVec3)],
    paths: &mut [Option<PathResult>],
    blocked: &[bool],
    eligible: &[bool],
    prm: &ExchangeParams,
    rep: &mut ExchangeReport,
) -> Result<Look> {
    let n = poses.len();
    let mut look = Look {
        entries: 0,
        edges: 0,
        changed: vec![false; n],
        exchange: None,
    };
    let ratio = world.planner.map_second_look;
    if ratio <= 0.0 {
        return Ok(look);
    }
    let with_path = paths.iter().filter(|p| p.is_some()).count();
    let most = with_path.div_ceil(100);
    // An entry the estimate fooled is searched again as such (below), not as an outlier.
    let fooled = fooled(paths, eligible, rep, most);
    let ids: Vec<usize> =
        planner::exchange::outliers(poses, paths, eligible, prm.radius_mm, ratio, most)
            .into_iter()
            .filter(|i| !fooled.contains(i))
            .collect();
    if ids.is_empty() && fooled.is_empty() {
        return Ok(look);
    }
    let bound = |i: &usize| paths[*i].as_ref().map_or(f64::INFINITY, |p| p.cost);
    let pose = |i: &usize| poses[*i];
    let looks = || {
        planner::map::search_second_look(
            world,
            world.map_shared(),
            eval,
            &ids.iter().map(pose).collect::<Vec<_>>(),
            &ids.iter().map(bound).collect::<Vec<_>>(),
        )
    };
    // The estimate misled the entry's own search: that search once more, with an
    // evaluator whose costs are within FOOLED_BY of eq. 3 per element. Its path is kept
    // only when it is cheaper (recounted: `keep_cheaper`).
    let redos = || -> Result<Vec<planner::map::MapOutcome>> {
        if fooled.is_empty() {
            return Ok(Vec::new());
        }
        let tight = planner::multigrid::evaluator_tightened(world, FOOLED_BY)?;
        let poses: Vec<(DVec3, DVec3)> = fooled.iter().map(pose).collect();
        let mut v = planner::map::search_lockstep(world, world.map_shared(), &*tight, &poses, 1)?;
        for (o, i) in v.iter_mut().zip(&fooled) {
            if o.path.as_ref().is_some_and(|p| p.cost >= bound(i)) {
                o.path = None;
            }
        }
        Ok(v)
    };
    let (outs, redone) = rayon::join(looks, redos);
    let mut outs = outs?;
    outs.extend(redone?);
    let ids: Vec<usize> = ids.into_iter().chain(fooled).collect();
    look.entries = ids.len();
    for (&i, o) in ids.iter().zip(outs) {
        rep.edges[i] += o.edges_evaluated;
        look.edges += o.edges_evaluated;
        if let Some(p) = o.path {
            paths[i] = Some(p);
            look.changed[i] = true;
        }
    }
    if look.changed.iter().any(|&c| c) {
        look.exchange = Some(planner::exchange::exchange_from(
            world,
            eval,
            poses,
            paths,
            blocked,
            prm,
            look.changed.clone(),
        )?);
    }
    Ok(look)
}
