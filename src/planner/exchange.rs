//! The neighbour exchange of the map search (D17): entries next to each other on the
//! cortex share their corridors.
//!
//! The per-entry search ([`super::map`]) can settle an entry in a poorer corridor than
//! its neighbour found, 2–4 mm away. The integrand of the cost is the same for every
//! entry (D5: only 1/L_min depends on the entry), so the part of a neighbour's path
//! beyond some point costs, from there on, about what it cost the neighbour. The
//! exchange therefore offers every entry B the paths of its neighbours A:
//!
//! 1. **Connection points.** Along each source path, at every joint and every
//!    `spacing_mm` of arc length inside an arc (not at the path's end). The path's
//!    pieces between them are evaluated once from A's entry, so each point carries the
//!    raw cost of the path before it and after it (cost × L_min of A).
//! 2. **Candidates.** From B's entry pose, a G1 biarc ([`crate::geometry::biarc`],
//!    both curvatures ≤ κ_max) to the pose of a connection point, then A's remaining
//!    arcs. Its estimate is the biarc's length at the density of A's path before that
//!    point, plus A's raw cost after it, divided by B's L_min (the chord bounds the
//!    biarc's length, so points whose chord already fails are skipped unbuilt). Per
//!    entry, the `candidates` cheapest estimates below (1 − δ) × its best cost (any
//!    estimate for an entry without a path) are kept; their biarcs are walked on the
//!    voxel grid (every point free; a biarc that enters the goal ends there).
//! 3. **Evaluation**, exact, from B's entry (each arc at its own arc length `s0` and B's
//!    L_min: D5's element grid from B), in batches (D9): first the connectors of every
//!    kept candidate; the clear ones are ranked again by their exact cost plus A's raw
//!    cost after the joint / B's L_min, and the suffixes of the best 2 (`FINALS`) are
//!    evaluated. An entry takes its cheapest clear candidate when it costs less than
//!    (1 − δ) × its best path (or it had none).
//! 4. **Rounds.** Round 1 offers every path; each later round offers only the paths
//!    that changed in the round before, to the neighbours of those entries. Each round
//!    reads only the previous round's paths (Jacobi), so the result does not depend on
//!    threads or entry order. It stops when no entry changed, or after `rounds` rounds
//!    (a cap on the time; the shipped scenarios stop on their own: 5–7 rounds on the real
//!    anatomy, 12 on the phantom; see `docs/method.md`).
//!
//! A path taken over is reported as the map search's (`map`); its cost, length and
//! clearance come from its own forward evaluation, like every other path.

use glam::DVec3;
use rayon::prelude::*;

use super::map::walk_arc;
use super::{Method, PathResult, World};
use crate::cost::{EdgeEval, EdgeEvaluator, EdgeQuery};
use crate::error::Result;
use crate::geometry::{biarc, Arc};

/// Parameters of the exchange.
#[derive(Clone, Debug, PartialEq)]
pub struct ExchangeParams {
    /// Neighbours are entries within this distance (mm).
    pub radius_mm: f64,
    /// Connection points inside an arc, every this many mm of arc length.
    pub spacing_mm: f64,
    /// Candidates evaluated per entry and round.
    pub candidates: usize,
    /// Relative improvement δ a candidate must bring.
    pub tolerance: f64,
    /// The most rounds.
    pub rounds: usize,
}

impl ExchangeParams {
    /// The parameters of a world: neighbours within 2.3 voxel spacings (the largest:
    /// the 18 nearest lattice neighbours of a surface voxel), connection points every
    /// ℓ/2 (half the primitive length), `planner.map_exchange_candidates` candidates,
    /// δ = the map search's tolerance, at most 16 rounds.
    pub fn for_world(world: &World) -> ExchangeParams {
        let sp = world.fields.grid.spacing().max_element();
        let p = &world.planner;
        ExchangeParams {
            radius_mm: 2.3 * sp,
            spacing_mm: 0.5 * p.map_step_mm.unwrap_or(p.eta),
            candidates: p.map_exchange_candidates,
            tolerance: p.map_tolerance,
            rounds: 16,
        }
    }
}

/// What the exchange did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExchangeReport {
    /// Rounds run.
    pub rounds: usize,
    /// Entries that had no path before the exchange gave them one.
    pub gained: usize,
    /// Per entry: edges evaluated for it (its candidates, and its path's pieces when it
    /// was a source).
    pub edges: Vec<u64>,
    /// Per entry: its path came from the exchange.
    pub changed: Vec<bool>,
    /// Per entry: the evaluator's cost of the path it had when it was first offered as
    /// a source (the sum of its pieces), which may be below that path's reported,
    /// recounted cost (`planner::recount`).
    pub estimates: Vec<Option<f64>>,
}

impl ExchangeReport {
    /// Entries whose path the exchange changed.
    pub fn improved(&self) -> usize {
        self.changed.iter().filter(|&&c| c).count()
    }
}

/// A point of a source path where another entry may join it.
#[derive(Clone, Copy, Debug)]
struct Joint {
    /// Index of the arc that starts at the point, after splitting.
    arc: usize,
    /// Local arc length in that arc where the point lies.
    local: f64,
    pos: DVec3,
    head: DVec3,
    /// Arc length of the source path to the point (mm).
    sigma: f64,
    /// Raw cost (cost × L_min) before and after the point.
    before: f64,
    after: f64,
}

struct Source {
    joints: Vec<Joint>,
}

/// The connection points of `arcs`, with the pieces between them as queries.
fn joints_of(arcs: &[Arc], spacing: f64) -> Vec<(usize, f64, f64)> {
    // (arc, local, sigma), the path's start first.
    let mut out = vec![(0, 0.0, 0.0)];
    let mut s0 = 0.0;
    for (i, a) in arcs.iter().enumerate() {
        if i > 0 {
            out.push((i, 0.0, s0));
        }
        let mut k = 1;
        while (k as f64) * spacing < a.length - 1e-9 {
            out.push((i, k as f64 * spacing, s0 + k as f64 * spacing));
            k += 1;
        }
        s0 += a.length;
    }
    out
}

/// The arcs of `arcs` from the point `(arc, local)` on.
fn suffix(arcs: &[Arc], arc: usize, local: f64) -> Vec<Arc> {
    let mut v = Vec::with_capacity(arcs.len() - arc);
    if local > 0.0 {
        v.push(arcs[arc].split_at(local).1);
    } else {
        v.push(arcs[arc]);
    }
    v.extend_from_slice(&arcs[arc + 1..]);
    v
}

/// Entries within `r` of each entry (ascending index, itself excluded), from a hash of
/// cubes of side `r`.
fn neighbours(pos: &[DVec3], r: f64) -> Vec<Vec<u32>> {
    use std::collections::HashMap;
    let cell = |p: DVec3| {
        let c = (p / r).floor();
        (c.x as i64, c.y as i64, c.z as i64)
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
    for (i, &p) in pos.iter().enumerate() {
        grid.entry(cell(p)).or_default().push(i as u32);
    }
    pos.par_iter()
        .enumerate()
        .map(|(i, &p)| {
            let (x, y, z) = cell(p);
            let mut v = Vec::new();
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(c) = grid.get(&(x + dx, y + dy, z + dz)) {
                            v.extend(
                                c.iter().copied().filter(|&j| {
                                    j as usize != i && pos[j as usize].distance(p) <= r
                                }),
                            );
                        }
                    }
                }
            }
            v.sort_unstable();
            v
        })
        .collect()
}

/// One candidate: its arcs (the connector, then the source's suffix) and its estimate.
struct Candidate {
    est: f64,
    arcs: Vec<Arc>,
    /// Arcs of the connector (the biarc, or its first arc when that enters the goal).
    head: usize,
    /// Raw cost of the source's path after the joint (0 when the connector ends in the
    /// goal).
    after: f64,
}

/// Candidates whose suffix is evaluated, per entry and round (after their connectors
/// were evaluated and the candidates re-ranked by connector cost + the source's cost
/// after the joint).
const FINALS: usize = 2;

/// A fresh source path's connection points: (entry, its first query, the points as
/// `(arc, local, sigma)`).
type Span = (usize, usize, Vec<(usize, f64, f64)>);

/// Runs the exchange over `poses` (entry, heading) and their best paths `paths`
/// (updated in place). `blocked` entries (within r_c of an obstacle) are left alone.
pub fn exchange(
    world: &World,
    eval: &dyn EdgeEvaluator,
    poses: &[(DVec3, DVec3)],
    paths: &mut [Option<PathResult>],
    blocked: &[bool],
    prm: &ExchangeParams,
) -> Result<ExchangeReport> {
    let fresh: Vec<bool> = paths.iter().map(Option::is_some).collect();
    exchange_from(world, eval, poses, paths, blocked, prm, fresh)
}

/// The `eligible` entries (ascending) with a path whose cost exceeds `ratio` times the
/// cheapest path of their neighbours (the entries within `radius_mm`, eligible or not;
/// blocked ones have none), at most `most` of them: those with the largest ratio (ties
/// to the lower index).
/// The integrand of the cost is the same for every entry and L_min varies little over
/// a few millimetres, so such a gap points at a corridor the entry's search missed.
pub fn outliers(
    poses: &[(DVec3, DVec3)],
    paths: &[Option<PathResult>],
    eligible: &[bool],
    radius_mm: f64,
    ratio: f64,
    most: usize,
) -> Vec<usize> {
    let nb = neighbours(&poses.iter().map(|p| p.0).collect::<Vec<_>>(), radius_mm);
    let mut out: Vec<(f64, usize)> = (0..poses.len())
        .filter_map(|i| {
            let c = paths[i].as_ref().filter(|_| eligible[i])?.cost;
            let low = nb[i]
                .iter()
                .filter_map(|&j| paths[j as usize].as_ref().map(|p| p.cost))
                .fold(f64::INFINITY, f64::min);
            (c > ratio * low).then_some((c / low, i))
        })
        .collect();
    out.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    out.truncate(most);
    let mut ids: Vec<usize> = out.into_iter().map(|(_, i)| i).collect();
    ids.sort_unstable();
    ids
}

/// [`exchange`] whose first round offers only the paths of the entries marked `fresh`
/// (the later rounds, as always, those that changed in the round before).
pub fn exchange_from(
    world: &World,
    eval: &dyn EdgeEvaluator,
    poses: &[(DVec3, DVec3)],
    paths: &mut [Option<PathResult>],
    blocked: &[bool],
    prm: &ExchangeParams,
    mut fresh: Vec<bool>,
) -> Result<ExchangeReport> {
    let n = poses.len();
    let kmax = world.needle.kappa_max;
    let l_min: Vec<f64> = poses.iter().map(|p| world.l_min(p.0)).collect();
    let nb = neighbours(
        &poses.iter().map(|p| p.0).collect::<Vec<_>>(),
        prm.radius_mm,
    );
    let mut rep = ExchangeReport {
        edges: vec![0; n],
        changed: vec![false; n],
        estimates: vec![None; n],
        ..ExchangeReport::default()
    };
    let mut evals: Vec<EdgeEval> = Vec::new();
    for _round in 0..prm.rounds {
        if !fresh.iter().any(|&f| f) {
            break;
        }
        rep.rounds += 1;
        // 1. The connection points of the fresh paths, with their raw costs: one piece
        //    per point, to the next point (every joint is a point, so a piece lies on
        //    one arc).
        let mut queries = Vec::new();
        let mut spans: Vec<Span> = Vec::new();
        for i in 0..n {
            let Some(p) = paths[i].as_ref().filter(|_| fresh[i]) else {
                continue;
            };
            let mut js = joints_of(&p.arcs, prm.spacing_mm);
            if world.finish.straight > 0.0 {
                // A joint inside the final straight would leave less than L of it.
                let last = p.arcs.len() - 1;
                js.retain(|&(ai, local, _)| ai < last || local == 0.0);
            }
            let first = queries.len();
            for (k, &(ai, local, sigma)) in js.iter().enumerate() {
                let hi = match js.get(k + 1) {
                    Some(&(an, ln, _)) if an == ai => ln,
                    _ => p.arcs[ai].length,
                };
                queries.push(EdgeQuery {
                    arc: Arc {
                        length: (hi - local).max(0.0),
                        ..p.arcs[ai].split_at(local).1
                    },
                    s0: sigma,
                    l_min: l_min[i],
                });
            }
            spans.push((i, first, js));
        }
        eval.evaluate(&queries, &mut evals)?;
        let mut sources: Vec<Option<Source>> = (0..n).map(|_| None).collect();
        for (i, first, js) in &spans {
            let i = *i;
            rep.edges[i] += js.len() as u64;
            let p = paths[i].as_ref().expect("a fresh source has a path");
            let raw: Vec<f64> = evals[*first..*first + js.len()]
                .iter()
                .map(|r| r.cost * l_min[i])
                .collect();
            let total: f64 = raw.iter().sum();
            rep.estimates[i].get_or_insert(total / l_min[i]);
            let mut before = 0.0;
            let mut joints = Vec::new();
            for (&(ai, local, sigma), &piece) in js.iter().zip(&raw) {
                if sigma > 0.0 {
                    let a = &p.arcs[ai];
                    let (pos, head) = if local > 0.0 {
                        (a.point_at(local), a.tangent_at(local).normalize())
                    } else {
                        (a.start, a.head)
                    };
                    joints.push(Joint {
                        arc: ai,
                        local,
                        pos,
                        head,
                        sigma,
                        before,
                        after: (total - before).max(0.0),
                    });
                }
                before += piece;
            }
            sources[i] = Some(Source { joints });
        }
        // 2. Candidates per entry, from its fresh neighbours.
        let cands: Vec<Vec<Candidate>> = (0..n)
            .into_par_iter()
            .map(|b| {
                if blocked[b] {
                    return Vec::new();
                }
                let (pb, hb) = poses[b];
                let bound = paths[b]
                    .as_ref()
                    .map_or(f64::INFINITY, |p| p.cost * (1.0 - prm.tolerance));
                let mut v: Vec<Candidate> = Vec::new();
                for &a in &nb[b] {
                    let a = a as usize;
                    let (Some(src), Some(pa)) = (sources[a].as_ref(), paths[a].as_ref()) else {
                        continue;
                    };
                    for j in &src.joints {
                        // The biarc is at least as long as its chord: a lower bound on
                        // the estimate, checked before the biarc is built.
                        let dens = j.before / j.sigma;
                        if !((j.pos.distance(pb) * dens + j.after) / l_min[b] < bound) {
                            continue;
                        }
                        let Some((c1, c2)) = biarc(pb, hb, j.pos, j.head, kmax) else {
                            continue;
                        };
                        let est = ((c1.length + c2.length) * dens + j.after) / l_min[b];
                        if !(est < bound) {
                            continue;
                        }
                        let mut arcs = vec![c1, c2];
                        arcs.extend(suffix(&pa.arcs, j.arc, j.local));
                        v.push(Candidate {
                            est,
                            arcs,
                            head: 2,
                            after: j.after,
                        });
                    }
                }
                v.sort_by(|x, y| x.est.total_cmp(&y.est));
                // Walk the biarcs; keep the first `candidates` that are free.
                let mut kept = Vec::new();
                for mut c in v {
                    if kept.len() >= prm.candidates {
                        break;
                    }
                    let mut ok = true;
                    for k in 0..2 {
                        match walk_arc(world, &c.arcs[k], world.element_spacing) {
                            None => {
                                ok = false;
                                break;
                            }
                            Some(Some(s)) => {
                                c.arcs[k] = c.arcs[k].split_at(s).0;
                                c.arcs.truncate(k + 1);
                                c.head = k + 1;
                                c.after = 0.0;
                                break;
                            }
                            Some(None) => {}
                        }
                    }
                    if ok {
                        kept.push(c);
                    }
                }
                kept
            })
            .collect();
        // 3. Evaluate the connectors from each entry, in one batch; re-rank by their
        //    exact cost plus the source's cost after the joint; evaluate the suffixes of
        //    the best `FINALS` (continuing the entry's arc length), in a second batch.
        //    A connector whose estimate reaches the entry's bound is dropped, so each
        //    connector arc goes with a cap: the bound, less the source's cost after the
        //    joint and the other connector arc's lower bound (a1 + a2)·length / L_min
        //    (g ≥ 1), plus 1e-9 of the bound for rounding. An arc stopped there is dropped
        //    as it would have been ([`EdgeEvaluator::evaluate_capped`]).
        let mut queries = Vec::new();
        let mut caps = Vec::new();
        let dens_min = world.cost.a1 + world.cost.a2;
        for (b, cs) in cands.iter().enumerate() {
            let bound = paths[b]
                .as_ref()
                .map_or(f64::INFINITY, |p| p.cost * (1.0 - prm.tolerance));
            for c in cs {
                let mut s = 0.0;
                let head = &c.arcs[..c.head];
                let floor: f64 = head
                    .iter()
                    .map(|a| dens_min * a.length / l_min[b] * (1.0 - 1e-9))
                    .sum();
                for a in head {
                    queries.push(EdgeQuery {
                        arc: *a,
                        s0: s,
                        l_min: l_min[b],
                    });
                    let own = dens_min * a.length / l_min[b] * (1.0 - 1e-9);
                    caps.push(bound - c.after / l_min[b] - (floor - own) + 1e-9 * bound);
                    s += a.length;
                }
            }
        }
        eval.evaluate_capped(&queries, &caps, &mut evals)?;
        let heads = std::mem::take(&mut evals);
        let mut finals: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut queries = Vec::new();
        let mut k = 0;
        for (b, cs) in cands.iter().enumerate() {
            let bound = paths[b]
                .as_ref()
                .map_or(f64::INFINITY, |p| p.cost * (1.0 - prm.tolerance));
            let mut ranked: Vec<(f64, usize)> = Vec::new();
            for (ci, c) in cs.iter().enumerate() {
                let r = &heads[k..k + c.head];
                k += c.head;
                rep.edges[b] += c.head as u64;
                if r.iter().any(|e| e.collides || !e.cost.is_finite()) {
                    continue;
                }
                let est = r.iter().map(|e| e.cost).sum::<f64>() + c.after / l_min[b];
                if est < bound {
                    ranked.push((est, ci));
                }
            }
            ranked.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            ranked.truncate(FINALS);
            for &(_, ci) in &ranked {
                let c = &cs[ci];
                let mut s: f64 = c.arcs[..c.head].iter().map(|a| a.length).sum();
                for a in &c.arcs[c.head..] {
                    queries.push(EdgeQuery {
                        arc: *a,
                        s0: s,
                        l_min: l_min[b],
                    });
                    s += a.length;
                }
            }
            finals[b] = ranked.into_iter().map(|x| x.1).collect();
        }
        eval.evaluate(&queries, &mut evals)?;
        // Where each candidate's connector evaluations start in `heads`.
        let mut head_at: Vec<usize> = Vec::new();
        let mut h = 0;
        for cs in &cands {
            for c in cs {
                head_at.push(h);
                h += c.head;
            }
        }
        let mut next = vec![false; n];
        let mut k = 0;
        let mut ci0 = 0;
        for (b, cs) in cands.iter().enumerate() {
            let mut best: Option<PathResult> = None;
            for &ci in &finals[b] {
                let c = &cs[ci];
                let tail_n = c.arcs.len() - c.head;
                let hs = &heads[head_at[ci0 + ci]..head_at[ci0 + ci] + c.head];
                let ts = &evals[k..k + tail_n];
                k += tail_n;
                rep.edges[b] += tail_n as u64;
                if ts.iter().any(|e| e.collides || !e.cost.is_finite()) {
                    continue;
                }
                let r: Vec<&EdgeEval> = hs.iter().chain(ts).collect();
                let cost: f64 = r.iter().map(|e| e.cost).sum();
                if best.as_ref().is_none_or(|p| cost < p.cost) {
                    let classes = world.fields.classes();
                    best = Some(PathResult {
                        method: Method::Map,
                        length: c.arcs.iter().map(|a| a.length).sum(),
                        arcs: c.arcs.clone(),
                        cost,
                        min_dist: (0..classes)
                            .map(|o| {
                                r.iter()
                                    .map(|e| e.min_dist[o] as f64)
                                    .fold(f64::INFINITY, f64::min)
                            })
                            .collect(),
                    });
                }
            }
            ci0 += cs.len();
            if let Some(p) = best {
                let take = paths[b]
                    .as_ref()
                    .is_none_or(|q| p.cost < q.cost * (1.0 - prm.tolerance));
                if take {
                    if paths[b].is_none() {
                        rep.gained += 1;
                    }
                    rep.changed[b] = true;
                    next[b] = true;
                    paths[b] = Some(p);
                }
            }
        }
        fresh = next;
    }
    Ok(rep)
}
