//! The exact recount of a reported path (D5 with exact distances, D2).
//!
//! The edge evaluators take d at each element point from the feature-transform
//! candidate (`cost::cpu`): the nearest of the obstacle voxel centres that are features
//! of the 8 voxels around the point. That is an upper bound on the exact distance, so
//! an edge's cost is at most eq. 3 with exact distances; the searches rank and prune
//! with it (it is fast, and it is a lower bound). Near obstacles the bound can be loose
//! by up to a cell diagonal, and a search that minimises the cost finds such places: on
//! the real 2 mm STN case, without this recount, 426 of the default's 883 reported costs
//! would be below the exact eq. 3 by more than 1e-9 relative, and one by 17.8 %
//! (`docs/method.md`).
//!
//! So every path that is reported gets its cost recounted here, with the exact distance
//! to the nearest obstacle voxel centre of each class at every element point, on each
//! class's own grid where the world has one: the numbers a brute-force scan over every
//! obstacle voxel centre gives. Per element point and class, the first that applies:
//! 1. the distance field at the point's nearest voxel centre, less the point's offset
//!    from it, is at least ε_d (distance is 1-Lipschitz): g = 1;
//! 2. the candidate is certainly exact ([`ExactDistance::candidate_certified`]: all 8
//!    corners of the point's cell share one feature);
//! 3. otherwise the k-d tree of the class's obstacle voxel centres (`planner::site_tree`).
//!
//! The elements, weights, L_min and g are those of the evaluators, so the recount
//! differs from the evaluator's cost only where a candidate was not the exact distance.
//! MinimumCost chooses on the recounted costs ([`measure`]), and the exact clearance of
//! the chosen path (or of every path) is measured with it.

use glam::DVec3;

use super::profile::{class_queries, class_sites};
use super::site_tree::ClassSites;
use super::{minimum_cost, multigrid, Method, PlanOutcome, World};
use crate::cost::cpu::{elements, g_of};
use crate::cost::EdgeQuery;
use crate::error::Result;
use crate::field::exact::ExactDistance;
use crate::geometry::Arc;
use crate::volume::Grid;

/// What a world's recounts need, built once ([`World::recount`]): per class a k-d tree
/// of its obstacle voxel centres and its grid.
#[derive(Clone, Debug)]
pub struct Recount {
    sites: Vec<ClassSites>,
    grids: Vec<Grid>,
}

impl Recount {
    /// The recount of `world`'s exact clearance model (an error when its fields carry
    /// no feature transform).
    pub fn new(world: &World) -> Result<Recount> {
        let (grids, sites) = class_sites(world, &class_queries(world)?);
        Ok(Recount { sites, grids })
    }

    /// The cost of the path `arcs` (entry first) in `world` with the exact distance at
    /// every element point: per arc, a1·l/L_min + a2·(1/L_min)·Σ w·mean g(min(d, ε_d)),
    /// each arc at its own arc length from the entry (D5), L_min that of the first
    /// arc's start. A class without voxels counts as g = 1.
    pub fn path_cost(&self, world: &World, arcs: &[Arc]) -> Result<f64> {
        let Some(first) = arcs.first() else {
            return Ok(0.0);
        };
        let queries = class_queries(world)?;
        let c = &world.cost;
        let g = |d: f64| g_of(d, c.epsilon_d, c.r_c);
        let n_o = self.sites.len();
        let l_min = world.l_min(first.start);
        let h = world.element_spacing;
        // The previous element's nearest centre per class starts the next query.
        let mut hints = vec![None; n_o];
        let (mut s0, mut cost) = (0.0, 0.0);
        for arc in arcs {
            let q = EdgeQuery {
                arc: *arc,
                s0,
                l_min,
            };
            let mut sum_wg = 0.0;
            for (s_local, w) in elements(&q, h) {
                let p = arc.point_at(s_local);
                let mut gsum = 0.0;
                for (k, hint) in hints.iter_mut().enumerate() {
                    let (x, xc) = &queries[k];
                    let f = &x.fields().fields[*xc];
                    if let Some(d) = quick_distance(x, *xc, &self.grids[k], f, p, c.epsilon_d) {
                        gsum += g(d);
                        continue;
                    }
                    gsum += match self.sites[k].nearest(f, &self.grids[k], p, *hint) {
                        Some((d2, _, i, own)) => {
                            if own {
                                *hint = Some(i);
                            }
                            g(d2.sqrt())
                        }
                        None => 1.0,
                    };
                }
                sum_wg += w * gsum / n_o as f64;
            }
            cost += c.a1 * arc.length / l_min + c.a2 * (sum_wg / l_min);
            s0 += arc.length;
        }
        Ok(cost)
    }
}

/// The exact distance (mm) at `p` of class `xc` of `x` (field `f` on grid `g`) when
/// steps 1 or 2 of the module docs give it (step 1 as ε_d, where g is 1); `None`
/// otherwise.
fn quick_distance(
    x: &ExactDistance<'_>,
    xc: usize,
    g: &Grid,
    f: &[f32],
    p: DVec3,
    eps: f64,
) -> Option<f64> {
    let v = x.voxel(p);
    let d = g.dims;
    let mut ijk = [0usize; 3];
    for a in 0..3 {
        let r = v[a].round();
        if !(r >= 0.0 && r <= (d[a] - 1) as f64) {
            return None;
        }
        ijk[a] = r as usize;
    }
    let centre = g.world(ijk);
    // The field is f32: its value is taken a little low.
    let at = f[g.index(ijk[0], ijk[1], ijk[2])] as f64;
    if at * (1.0 - 1e-6) - 1e-6 - (p - centre).length() >= eps {
        return Some(eps);
    }
    let (cand, exact) = x.candidate_certified(xc, v);
    exact.then_some(cand)
}

/// Which paths of a [`PlanOutcome`] get their exact clearance (D2) measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Clearances {
    /// Every path of every method (what `plan` prints).
    Every,
    /// MinimumCost's choice only, the one path a sweep reports; the other paths'
    /// `min_dist` is left empty (not measured). On the real 2 mm STN case this measures
    /// 883 paths instead of about 2000.
    Best,
    /// None: every path's `min_dist` is left empty, for a caller that measures the
    /// clearance of the path it reports another way (a map sweep takes it from the
    /// chosen path's clearance profile, whose closest approach per class is exact:
    /// `sweep::exchange::fill_profiles`).
    Later,
}

/// Under the exact clearance model: recounts the cost of every path of `o` (the RRT*
/// path only when `with_rrt`: the default policy's RRT* paths come recounted and
/// measured), sets MinimumCost's choice from the recounted costs, and measures the
/// exact clearance of `which` paths with `exact` (the others' `min_dist` is cleared,
/// an RRT* path that came measured included). Under the bound model only the choice is
/// set (its costs and clearances are the bound's, as documented for that model).
pub(crate) fn measure(
    world: &World,
    exact: Option<&[crate::cost::CpuEvaluator<'_>]>,
    o: &mut PlanOutcome,
    which: Clearances,
    with_rrt: bool,
) -> Result<()> {
    let Some(ev) = exact else {
        o.best = minimum_cost(o);
        return Ok(());
    };
    let rc = world.recount()?;
    let measured = |m: Method| m == Method::RrtStar && !with_rrt;
    for (m, slot) in paths_of(o) {
        if let Some(p) = slot.as_mut().filter(|_| !measured(m)) {
            p.cost = rc.path_cost(world, &p.arcs)?;
        }
    }
    o.best = minimum_cost(o);
    let best = o.best;
    for (m, slot) in paths_of(o) {
        let Some(p) = slot.as_mut() else { continue };
        if which == Clearances::Later || (which == Clearances::Best && best != Some(m)) {
            p.min_dist.clear();
        } else if !measured(m) {
            p.min_dist = multigrid::path_min_dist(ev, &p.arcs)?;
        }
    }
    Ok(())
}

/// The path slots of an outcome, by method.
fn paths_of(o: &mut PlanOutcome) -> [(Method, &mut Option<super::PathResult>); 4] {
    [
        (Method::Line, &mut o.line),
        (Method::Curve, &mut o.curve),
        (Method::RrtStar, &mut o.rrt),
        (Method::Map, &mut o.map),
    ]
}
