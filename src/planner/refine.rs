//! The turn refinement of the map search (D17): a last turn off the lattice.
//!
//! The primitive search ([`super::map`]) turns in whole primitives of length ℓ and in
//! a few bending directions, so a path that should turn for 36 mm turns for 32 or 40
//! and then makes up the difference with its goal connection, which may then pass
//! closer to an obstacle (2 mm STN entry 1084: 1.801 on ℓ = 8 mm against 1.713 on
//! ℓ = 6 mm). For each map path of two or more arcs this step keeps everything before
//! its last primitive P (the arc before the final one) and gives P the lengths
//! [`FRACTIONS`] × its own, from the same start and with the same curvature, in its
//! own bending plane and in the planes turned by ±15° about its start
//! heading. From each end pose one arc (κ ≤ κ_max) goes to the goal: to the path's own
//! end point and to the [`TARGETS`] nearest goal points (by chord) ahead and within
//! reach, as the search's goal connections do, cut where it enters the goal.
//!
//! Evaluation is exact and in batches (D9), from the entry's element grid (each arc at
//! its own arc length `s0`): first the path's arcs before its final one and every
//! extension cut at the fractions (a split edge sums to the same cost, see
//! [`crate::cost`]); then the goal arcs, each capped at the entry's bound less the cost
//! before it. The bound of an entry is (1 − δ) × its cost; a goal arc whose lower bound
//! (a1 + a2)·length / L_min already reaches what is left of it is not evaluated. An
//! entry takes its cheapest candidate below the bound. Per entry and independent of
//! the others, so the result does not depend on threads or entry order.

use glam::DVec3;
use rayon::prelude::*;

use super::map::MapShared;
use super::{Method, PathResult, World};
use crate::cost::{EdgeEval, EdgeEvaluator, EdgeQuery, MAX_CLASSES};
use crate::error::Result;
use crate::geometry::Arc;

/// The lengths given to the last primitive, as fractions of its own.
pub const FRACTIONS: [f64; 4] = [1.25, 1.5, 1.75, 2.0];

/// The bending planes of the last primitive: its own, and turned about its start
/// heading by ±15° (a third of the 45° between the default 8 directions), each with
/// how many of [`FRACTIONS`] it takes (the turned planes the two shortest). On the
/// 2 mm STN case ±22.5° left an entry above 1.05× the best known path; ±15° and ±30°,
/// or ±10° and ±20°, cost 58 % more edges for 5 to 7 fewer entries above 1.02×; the
/// turned planes at all four lengths, 15 % more edges for 2 more entries cheaper
/// (`docs/method.md`).
pub const PLANES: [(f64, usize); 3] = [(0.0, 4), (15.0, 2), (-15.0, 2)];

/// Goal points tried from each end pose besides the path's own end.
pub const TARGETS: usize = 1;

/// What the refinement did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RefineReport {
    /// Per entry: edges evaluated for it.
    pub edges: Vec<u64>,
    /// Per entry: its path was replaced.
    pub changed: Vec<bool>,
}

/// One candidate of an entry.
struct Cand {
    /// The last primitive at its new length, and the arc from its end to the goal.
    prim: Arc,
    goal: Arc,
    /// Cost of the path up to the goal arc, and its clearance per class there.
    before: f64,
    min_dist: [f32; MAX_CLASSES],
}

/// Refines every path in `paths` (in place) whose entry is not `blocked`; `poses` are the
/// entries' (position, heading), `tolerance` the relative gain δ a new path must bring.
pub fn refine(
    world: &World,
    shared: &MapShared,
    eval: &dyn EdgeEvaluator,
    poses: &[(DVec3, DVec3)],
    paths: &mut [Option<PathResult>],
    blocked: &[bool],
    tolerance: f64,
) -> Result<RefineReport> {
    let n = paths.len();
    let mut rep = RefineReport {
        edges: vec![0; n],
        changed: vec![false; n],
    };
    let kmax = world.needle.kappa_max;
    let dens_min = world.cost.a1 + world.cost.a2;
    let l_min: Vec<f64> = poses.iter().map(|p| world.l_min(p.0)).collect();
    let fr = &FRACTIONS;
    let sel: Vec<bool> = (0..n)
        .map(|i| {
            !blocked[i]
                && paths[i]
                    .as_ref()
                    .is_some_and(|p| p.method == Method::Map && p.arcs.len() >= 2)
        })
        .collect();
    fn own<'a>(paths: &'a [Option<PathResult>], sel: &[bool], i: usize) -> Option<&'a PathResult> {
        paths[i].as_ref().filter(|_| sel[i])
    }
    // The last primitive of a path, arc k = len − 2 (the one before the final arc), with
    // its bending plane turned by `deg` about its start heading (`None` for a turn of a
    // straight arc).
    let base = |p: &PathResult, deg: f64| -> Option<Arc> {
        let a = p.arcs[p.arcs.len() - 2];
        if deg == 0.0 {
            return Some(a);
        }
        if a.kappa == 0.0 {
            return None;
        }
        let (sin, cos) = deg.to_radians().sin_cos();
        let normal = a.normal * cos + a.head.cross(a.normal) * sin;
        Some(Arc { normal, ..a })
    };
    // 1. Every arc of the path but the last, and each variant's extension in pieces.
    let mut queries = Vec::new();
    let mut first = vec![usize::MAX; n];
    for i in 0..n {
        let Some(p) = own(paths, &sel, i) else {
            continue;
        };
        first[i] = queries.len();
        let k = p.arcs.len() - 2;
        let mut s = 0.0;
        for a in &p.arcs[..=k] {
            queries.push(EdgeQuery {
                arc: *a,
                s0: s,
                l_min: l_min[i],
            });
            s += a.length;
        }
        let s_k = s - p.arcs[k].length;
        for &(v, nf) in &PLANES {
            let Some(prim) = base(p, v) else {
                continue;
            };
            let mut lo = 0.0;
            for &f in &fr[..nf] {
                let hi = f * prim.length;
                let whole = Arc { length: hi, ..prim };
                queries.push(EdgeQuery {
                    arc: Arc {
                        length: hi - lo,
                        ..whole.split_at(lo).1
                    },
                    s0: s_k + lo,
                    l_min: l_min[i],
                });
                lo = hi;
            }
        }
    }
    let mut evals: Vec<EdgeEval> = Vec::new();
    eval.evaluate(&queries, &mut evals)?;
    let mut end = queries.len();
    for i in (0..n).rev() {
        if first[i] != usize::MAX {
            rep.edges[i] = (end - first[i]) as u64;
            end = first[i];
        }
    }
    // 2. Goal arcs from each clear end pose whose lower bound is below the bound.
    let cands: Vec<Vec<Cand>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let Some(p) = own(paths, &sel, i) else {
                return Vec::new();
            };
            let k = p.arcs.len() - 2;
            let r = &evals[first[i]..];
            let bound = p.cost * (1.0 - tolerance);
            let end = p.arcs[k + 1].end();
            let mut v = Vec::new();
            if r[..k].iter().any(|e| e.collides || !e.cost.is_finite()) {
                return v;
            }
            // The cost and the clearance per class of the path before its last primitive.
            let low = |m: [f32; MAX_CLASSES], e: &EdgeEval| -> [f32; MAX_CLASSES] {
                std::array::from_fn(|o| m[o].min(e.min_dist[o]))
            };
            let prefix: f64 = r[..k].iter().map(|e| e.cost).sum();
            let prefix_near = r[..k].iter().fold([f32::INFINITY; MAX_CLASSES], low);
            let mut aims = Vec::new();
            let mut at = k + 1;
            for &(var, nf) in &PLANES {
                let Some(prim) = base(p, var) else {
                    continue;
                };
                let pieces = &r[at..at + nf];
                at += nf;
                let ext = Arc {
                    length: fr[nf - 1] * prim.length,
                    ..prim
                };
                // The extension's free walk once; per fraction only where it fails.
                let all_free = shared.walk(world, &ext) == Some(None);
                let (mut before, mut near) = (prefix, prefix_near);
                for (f, e) in pieces.iter().enumerate() {
                    if e.collides || !e.cost.is_finite() {
                        break;
                    }
                    before += e.cost;
                    near = low(near, e);
                    let t = fr[f] * prim.length;
                    if !all_free && shared.walk(world, &Arc { length: t, ..prim }) != Some(None) {
                        break;
                    }
                    let (q, h) = (ext.point_at(t), ext.tangent_at(t).normalize());
                    shared.goal_points_ahead(q, h, kmax, &mut aims);
                    let near_goals = aims.iter().take(TARGETS).map(|a| shared.goal_points[a.1]);
                    for g in std::iter::once(end).chain(near_goals) {
                        let Some(a) = Arc::curve(q, h, g).filter(|a| a.kappa <= kmax) else {
                            continue;
                        };
                        // It must end in the goal: cut where it enters it.
                        let Some(Some(s)) = shared.walk(world, &a) else {
                            continue;
                        };
                        let a = a.split_at(s).0;
                        if before + dens_min * a.length / l_min[i] < bound {
                            v.push(Cand {
                                prim: Arc { length: t, ..prim },
                                goal: a,
                                before,
                                min_dist: near,
                            });
                        }
                    }
                }
            }
            v
        })
        .collect();
    // 3. The goal arcs, capped at what is left of each entry's bound.
    let mut queries = Vec::new();
    let mut caps = Vec::new();
    for (i, cs) in cands.iter().enumerate() {
        let Some(p) = own(paths, &sel, i) else {
            continue;
        };
        let bound = p.cost * (1.0 - tolerance);
        let s_k: f64 = p.arcs[..p.arcs.len() - 2].iter().map(|a| a.length).sum();
        for c in cs {
            queries.push(EdgeQuery {
                arc: c.goal,
                s0: s_k + c.prim.length,
                l_min: l_min[i],
            });
            caps.push(bound - c.before + 1e-9 * bound);
        }
    }
    let mut goals: Vec<EdgeEval> = Vec::new();
    eval.evaluate_capped(&queries, &caps, &mut goals)?;
    let classes = world.fields.classes();
    let mut g0 = 0;
    for (i, cs) in cands.iter().enumerate() {
        rep.edges[i] += cs.len() as u64;
        let r = &goals[g0..g0 + cs.len()];
        g0 += cs.len();
        let Some(p) = own(paths, &sel, i) else {
            continue;
        };
        let bound = p.cost * (1.0 - tolerance);
        let mut best: Option<(f64, usize)> = None;
        for (ci, (c, e)) in cs.iter().zip(r).enumerate() {
            if e.collides || !e.cost.is_finite() {
                continue;
            }
            let cost = c.before + e.cost;
            if cost < bound && best.is_none_or(|b| cost < b.0) {
                best = Some((cost, ci));
            }
        }
        let Some((cost, ci)) = best else {
            continue;
        };
        let c = &cs[ci];
        let mut arcs = p.arcs[..p.arcs.len() - 2].to_vec();
        arcs.push(c.prim);
        arcs.push(c.goal);
        let min_dist = (0..classes)
            .map(|o| f64::from(c.min_dist[o].min(r[ci].min_dist[o])))
            .collect();
        paths[i] = Some(PathResult {
            method: p.method,
            length: arcs.iter().map(|a| a.length).sum(),
            arcs,
            cost,
            min_dist,
        });
        rep.changed[i] = true;
    }
    Ok(rep)
}
