//! The junction refinement of the map search (D17): a turn's length off the lattice.
//!
//! The primitive search ([`super::map`]) turns in whole primitives of length ℓ, so a
//! path that should turn for 36 mm turns for 32 or 40 and then makes up the difference
//! with its goal connection, which may then pass closer to an obstacle (2 mm STN entry
//! 1084: 1.801 on ℓ = 8 mm against 1.713 on ℓ = 6 mm). For each path of two or more
//! arcs this step keeps everything before its last primitive P (the arc before the
//! final one), gives P the lengths [`FRACTIONS`] × its own (same start, curvature and
//! bending plane), and from each end pose connects to the goal by one arc (κ ≤ κ_max):
//! to the path's own end point and to the [`TARGETS`] nearest goal points (by chord)
//! within reach, as the search's goal connections do.
//!
//! Evaluation is exact and in batches (D9), from the entry's element grid (each arc at
//! its own arc length `s0`): first the path's arcs before P and P's extension cut at
//! the fractions (a split edge sums to the same cost, see [`crate::cost`]); then the
//! goal arcs, each capped at the entry's bound less the cost before it. The bound of
//! an entry is (1 − δ) × its cost; a goal arc whose lower bound (a1 + a2)·length / L_min
//! already reaches what is left of it is not evaluated. An entry takes its cheapest
//! candidate below the bound. Per entry and independent of the others, so the result
//! does not depend on threads or entry order.

use glam::DVec3;
use rayon::prelude::*;

use super::map::{walk_arc, MapShared};
use super::{Method, PathResult, World};
use crate::cost::{EdgeEval, EdgeEvaluator, EdgeQuery};
use crate::error::Result;
use crate::geometry::Arc;

/// The lengths given to the last primitive, as fractions of its own (1 itself is
/// taken with other goal points only).
pub const FRACTIONS: [f64; 4] = [1.25, 1.5, 1.75, 2.0];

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

/// One candidate of an entry: the fraction's index, the goal arc, and the cost before it.
struct Cand {
    frac: usize,
    goal: Arc,
    before: f64,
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
    let fmax = fr[fr.len() - 1];
    // 1. The arcs before the last primitive, and the primitive's extension in pieces.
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
    let mut queries = Vec::new();
    let mut first = vec![usize::MAX; n];
    for i in 0..n {
        let Some(p) = own(paths, &sel, i) else {
            continue;
        };
        first[i] = queries.len();
        let k = p.arcs.len() - 2;
        let mut s = 0.0;
        for a in &p.arcs[..k] {
            queries.push(EdgeQuery {
                arc: *a,
                s0: s,
                l_min: l_min[i],
            });
            s += a.length;
        }
        let prim = p.arcs[k];
        let mut lo = 0.0;
        for &f in fr {
            let hi = f * prim.length;
            let whole = Arc { length: hi, ..prim };
            queries.push(EdgeQuery {
                arc: Arc {
                    length: hi - lo,
                    ..whole.split_at(lo).1
                },
                s0: s + lo,
                l_min: l_min[i],
            });
            lo = hi;
        }
    }
    let mut evals: Vec<EdgeEval> = Vec::new();
    eval.evaluate(&queries, &mut evals)?;
    // 2. Goal arcs from each clear end pose, ranked by their lower bound.
    let cands: Vec<Vec<Cand>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let Some(p) = own(paths, &sel, i) else {
                return Vec::new();
            };
            let k = p.arcs.len() - 2;
            let r = &evals[first[i]..first[i] + k + fr.len()];
            if r[..k].iter().any(|e| e.collides || !e.cost.is_finite()) {
                return Vec::new();
            }
            let prefix: f64 = r[..k].iter().map(|e| e.cost).sum();
            let bound = p.cost * (1.0 - tolerance);
            let prim = p.arcs[k];
            let ext = Arc {
                length: fmax * prim.length,
                ..prim
            };
            let end = p.arcs[k + 1].end();
            // The extension's free walk once; per fraction only where it fails.
            let all_free = walk_arc(world, &ext, world.element_spacing) == Some(None);
            let mut before = prefix;
            let mut v = Vec::new();
            for (f, e) in r[k..].iter().enumerate() {
                if e.collides || !e.cost.is_finite() {
                    break;
                }
                before += e.cost;
                let t = fr[f] * prim.length;
                if !all_free
                    && walk_arc(world, &Arc { length: t, ..prim }, world.element_spacing)
                        != Some(None)
                {
                    break;
                }
                let (q, h) = (ext.point_at(t), ext.tangent_at(t).normalize());
                let mut aims: Vec<(f64, DVec3)> = shared
                    .goal_points
                    .iter()
                    .filter_map(|&g| {
                        let c = g - q;
                        let c2 = c.length_squared();
                        (c.dot(h) > 0.0 && 2.0 * c.cross(h).length() <= kmax * c2)
                            .then_some((c2, g))
                    })
                    .collect();
                aims.sort_by(|a, b| a.0.total_cmp(&b.0));
                aims.truncate(TARGETS);
                for g in std::iter::once(end).chain(aims.into_iter().map(|a| a.1)) {
                    let Some(a) = Arc::curve(q, h, g).filter(|a| a.kappa <= kmax) else {
                        continue;
                    };
                    // It must end in the goal: cut where it enters it.
                    let Some(Some(s)) = walk_arc(world, &a, world.element_spacing) else {
                        continue;
                    };
                    let a = a.split_at(s).0;
                    if before + dens_min * a.length / l_min[i] < bound {
                        v.push(Cand {
                            frac: f,
                            goal: a,
                            before,
                        });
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
        let k = p.arcs.len() - 2;
        let s: f64 = p.arcs[..k].iter().map(|a| a.length).sum();
        for c in cs {
            queries.push(EdgeQuery {
                arc: c.goal,
                s0: s + fr[c.frac] * p.arcs[k].length,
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
        if first[i] != usize::MAX {
            let k = paths[i].as_ref().map_or(0, |p| p.arcs.len() - 2);
            rep.edges[i] += (k + fr.len() + cs.len()) as u64;
        }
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
        let Some((cost, ci)) = best else { continue };
        let c = &cs[ci];
        let k = p.arcs.len() - 2;
        let mut arcs = p.arcs[..k].to_vec();
        arcs.push(Arc {
            length: fr[c.frac] * p.arcs[k].length,
            ..p.arcs[k]
        });
        arcs.push(c.goal);
        // Clearance per class over the kept pieces.
        let pre = &evals[first[i]..first[i] + k + c.frac + 1];
        let min_dist = (0..classes)
            .map(|o| {
                pre.iter()
                    .chain(std::iter::once(&r[ci]))
                    .map(|e| e.min_dist[o] as f64)
                    .fold(f64::INFINITY, f64::min)
            })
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
