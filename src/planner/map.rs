//! The map search (D17): one cost-to-go field per target, shared by every entry, and a
//! best-first search over needle motion primitives per entry that it guides.
//!
//! A path costs (1/L_min)·∫(a1 + a2·ḡ(s)) ds (D5): only L_min depends on the entry.
//! So one field serves the whole map:
//!
//! 1. **Cost-to-go** ([`CostToGo`], once per target): a Dijkstra search backward from
//!    the goal voxels over the free voxels (26 neighbours); a step between two voxel
//!    centres costs its length times the smaller of their densities a1 + a2·ḡ (ḡ at the
//!    centre). Centres within r_c − r_cell of an obstacle (r_cell = half the voxel
//!    diagonal) have no clear point in their cell and are closed. The field ignores the
//!    heading and is an *estimate*, not a bound: measured on the real 2 mm STN case, a
//!    scaled-down admissible version (26-neighbour metric ratio, densities at d + r_cell)
//!    needed 2.7× the time for the same settling window, and in about the same time left
//!    185 entries more than 5 % above a long search's cost against 57. So the rules below
//!    make no optimality claim; how good the answers are is measured (`docs/method.md`).
//!    With the field comes a *direction* per voxel: toward the voxel 6 mm further along
//!    its cheapest chain. A needle pointing θ away from it must first turn; a needle of
//!    radius R = 1/κ_max bound for a far point at angle θ needs R·(θ − sin θ) more length
//!    than the straight line (planar Dubins). The *pose estimate* adds that length at
//!    the smallest density a1 + a2 to the field ([`CostToGo::at_pose`]). It orders the
//!    queue; pruning uses the position-only field, and settling a *floor* between the
//!    two: the field plus half the turning term ([`MapParams::floor_turning`]).
//! 2. **Primitive search** ([`MapPlanner`], per entry): best-first (A*) over poses
//!    (position, heading, arc length) from the entry's pose. A pose's children are the
//!    straight arc and the arcs at κ_max bent toward n directions around the heading, all
//!    of length ℓ, plus *goal connections*: the single arcs `Curve(q, t)` (D3) to the
//!    nearest goal points t that they reach within κ_max (this covers the one- and
//!    two-arc paths of a resolution-complete planner). A child whose arc enters the goal
//!    is cut where it enters. Children are lazy: queued on g(parent) plus
//!    (a1 + a2)·ℓ/L_min plus the child's pose estimate, their edge is evaluated (exactly,
//!    in a batch: D9) only when taken from the queue (a goal edge with a cost cap,
//!    [`MapPlanner::propose_capped`]: above it, it could not become the best); a child
//!    whose floor (the same with the position-only field) is not below the best cost is
//!    dropped. Poses are merged per (cell, heading bin), cells
//!    being cubes of ℓ/4 mm in world space (the same lattice on any voxel grid) and bins
//!    16·2^level per face of the heading cube: a pose is dropped when its cell and bin
//!    already hold a cheaper one. Every walked point of every arc must be free (inside
//!    the brain, not an obstacle voxel): at the voxel spacing where the arc cannot be in
//!    the goal, at the element spacing after ([`walk_arc_split`]), and a child far from
//!    the goal is walked only after the cheaper tests kept it.
//! 3. **Ending.** The search of an entry stops when its best path costs at most (1 + δ)
//!    × the smallest floor still queued (*settled*; on the real 2 mm case, half the
//!    turning term in the floor took 12 % off the planning for a mean cost 0.07 %
//!    higher, the whole term 25 % for 0.2 %: `docs/method.md`); when, with a path,
//!    the last W edges brought no fall of the best cost by more than δ (*no gain*; W = the window
//!    × (best cost / root estimate)², at most `settle_growth` times the window: an entry
//!    whose path costs far more than the estimate promised searches longer); when the
//!    queue runs dry without a path (the lattice is *exhausted*: ℓ and n are refined to
//!    ℓ/2 and 2n, up to `max_level`, and the search restarts); or at `max_edges` edges
//!    (*budget*, a cap on the time of one entry). An entry that spent its budget without a
//!    path is searched once more by the position-only field ([`search_lockstep`]).
//!
//! Every edge of a returned path was evaluated by the exact evaluator at its own arc
//! length from the entry (`s0`), so its cost is the forward evaluation of D5: the same
//! number the other methods report. Paths are G1 by construction (every child starts
//! along its parent's end heading) with κ ≤ κ_max on every arc. The search has no
//! randomness: heap ties go to the earlier child, so results depend only on the entry's
//! pose, never on threads, groups or entry order.

//!
//! The parts, each a file of `src/planner/map/`: the poses and queue items
//! (`node.rs`), the search of one entry (`search.rs`: state, loop, ending rules,
//! outcome) and the children of a pose (`expand.rs`), and the drivers of many entries
//! (`drive.rs`: lockstep groups, fallback pass, second look). Here: the parameters,
//! outcomes, the field and goal points the searches share, and the walks along arcs.

mod drive;
mod expand;
mod node;
mod search;

use glam::DVec3;

pub use super::cost_to_go::CostToGo;
use super::{FailureEvidence, PathResult, World};
use crate::geometry::Arc;
pub use drive::{search_lockstep, search_lockstep_with, search_second_look, SECOND_LOOKS};
pub use search::MapPlanner;

/// Parameters of the map search.
#[derive(Clone, Debug, PartialEq)]
pub struct MapParams {
    /// Primitive arc length ℓ (mm) at level 0.
    pub step_mm: f64,
    /// Bending directions n at level 0.
    pub directions: usize,
    /// Resolution levels after the first (each halves ℓ and doubles n).
    pub max_level: u32,
    /// Convergence tolerance δ: stop once the best cost ≤ (1 + δ) × the smallest bound.
    pub tolerance: f64,
    /// Edge evaluations per entry over all levels (the budget).
    pub max_edges: u64,
    /// Edges one planner sends to the evaluator per round.
    pub batch: usize,
    /// Goal connections tried from each expanded pose.
    pub goal_connections: usize,
    /// Goal points the connections aim at (the goal's boundary voxels, thinned).
    pub goal_points: usize,
    /// Settling: once a path exists, stop after this many edge evaluations without a
    /// fall of the best cost by more than `tolerance` (relative).
    pub settle_edges: u64,
    /// Largest factor by which the settling window grows on an entry whose best cost
    /// exceeds the root's estimate (factor (best/estimate)², capped here).
    pub settle_growth: f64,
    /// The share (0..=1) of the turning term that the settling floor counts: the floor
    /// is the field plus this share of the pose estimate's turning length (0: the field
    /// alone). Pruning always uses the field alone.
    pub floor_turning: f64,
}

impl MapParams {
    /// The parameters of a world's scenario (`planner.map_*`; ℓ = η when unset).
    pub fn for_world(world: &World) -> MapParams {
        let p = &world.planner;
        MapParams {
            step_mm: p.map_step_mm.unwrap_or(p.eta),
            directions: p.map_directions,
            max_level: p.map_levels,
            tolerance: p.map_tolerance,
            max_edges: p.map_max_edges,
            batch: 16,
            goal_connections: 3,
            goal_points: 64,
            settle_edges: p.map_settle_edges,
            settle_growth: p.map_settle_growth,
            floor_turning: p.map_floor_turning,
        }
    }
}

/// How the map search of one entry ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SearchEnd {
    /// The entry lies within r_c of an obstacle voxel centre: no path can start there.
    BlockedAtEntry,
    /// The best cost is within the tolerance of the smallest estimate still queued.
    Settled,
    /// The best cost fell by no more than the tolerance over the last `edges` edges.
    NoGain { edges: u64 },
    /// The queue ran dry at the finest level without a path: no lattice path exists at
    /// primitive length `step_mm`.
    Exhausted { step_mm: f64 },
    /// The edge budget ran out (a path may still have been found).
    Budget,
}

impl SearchEnd {
    /// A short label for tables: `blocked at entry`, `settled`, `no gain`,
    /// `exhausted at 2 mm`, `budget`.
    pub fn label(&self) -> String {
        match self {
            SearchEnd::BlockedAtEntry => "blocked at entry".into(),
            SearchEnd::Settled => "settled".into(),
            SearchEnd::NoGain { .. } => "no gain".into(),
            SearchEnd::Exhausted { step_mm } => format!("exhausted at {step_mm} mm"),
            SearchEnd::Budget => "budget".into(),
        }
    }
}

/// What the map search gives for one entry.
#[derive(Clone, Debug, PartialEq)]
pub struct MapOutcome {
    pub path: Option<PathResult>,
    pub end: SearchEnd,
    /// Resolution level at which the search ended.
    pub level: u32,
    /// Edges sent to the evaluator.
    pub edges_evaluated: u64,
    /// Poses expanded.
    pub expansions: u64,
    /// Why there is no path (over the poses of the last level); `None` with a path.
    pub failure: Option<FailureEvidence>,
    /// The path came from the fallback pass of [`search_lockstep`] (the first pass spent
    /// its budget without one).
    pub fallback: bool,
}

/// Goal points and per-world constants the planners of one target share.
#[derive(Clone, Debug)]
pub struct MapShared {
    pub params: MapParams,
    pub ctg: CostToGo,
    /// The points goal connections aim at (world mm).
    pub goal_points: Vec<DVec3>,
    /// With a target point and a final straight: the poses (t − L·u, u) where the
    /// final straight can start (from the goal voxels, thinned like the goal points,
    /// inside the cone), which finishing biarcs aim at.
    pub goal_poses: Vec<(DVec3, DVec3)>,
    /// Spacing (mm) of the free/goal walk along arcs near the goal.
    walk: f64,
    /// Spacing (mm) of the free walk far from the goal.
    coarse_walk: f64,
}

impl MapShared {
    /// Builds the field and the goal points of `world` (deterministic).
    pub fn new(world: &World, params: MapParams) -> MapShared {
        MapShared::with_field(world, params, CostToGo::build(world))
    }

    /// The goal points of `world` around a field `ctg` built for it (by
    /// [`CostToGo::build`], or read back after [`CostToGo::fingerprint`] matched).
    pub fn with_field(world: &World, params: MapParams, ctg: CostToGo) -> MapShared {
        let g = &world.fields.grid;
        // Boundary goal voxels (a 6-neighbour outside the goal), in world order.
        let boundary: Vec<u32> = world
            .goal_voxels
            .iter()
            .copied()
            .filter(|&i| {
                let [x, y, z] = g.ijk(i as usize);
                let c = [x as i64, y as i64, z as i64];
                (0..3).any(|a| {
                    [-1i64, 1].iter().any(|&s| {
                        let mut q = c;
                        q[a] += s;
                        !g.index_signed(q).is_some_and(|j| world.goal[j])
                    })
                })
            })
            .filter(|&i| ctg.values[i as usize].is_finite())
            .collect();
        let pool = if boundary.is_empty() {
            world.goal_voxels.clone()
        } else {
            boundary
        };
        let stride = pool.len().div_ceil(params.goal_points.max(1)).max(1);
        let goal_points = match world.finish.point {
            // A target point is the one point every finishing connection aims at.
            Some(t) => vec![t],
            None => pool
                .iter()
                .step_by(stride)
                .map(|&i| g.world(g.ijk(i as usize)))
                .collect(),
        };
        let mut goal_poses = Vec::new();
        if let (Some(t), true) = (world.finish.point, world.finish.straight > 0.0) {
            let l = world.finish.straight;
            let all: Vec<(DVec3, DVec3)> = world
                .goal_voxels
                .iter()
                .filter_map(|&i| (t - g.world(g.ijk(i as usize))).try_normalize())
                .filter(|u| world.finish.cone.is_none_or(|c| c.contains(*u)))
                .map(|u| (t - l * u, u))
                .collect();
            let stride = all.len().div_ceil(params.goal_points.max(1)).max(1);
            goal_poses = all.into_iter().step_by(stride).collect();
        }
        MapShared {
            params,
            ctg,
            goal_points,
            goal_poses,
            walk: world.element_spacing,
            coarse_walk: world
                .fields
                .grid
                .spacing()
                .min_element()
                .max(world.element_spacing),
        }
    }
}

impl MapShared {
    /// The goal points ahead of the pose (`p`, unit `head`) that one arc of curvature at
    /// most `kmax` reaches (eq. 4, κ = 2‖c × h‖/‖c‖², tested before any arc is built),
    /// into `out` as (squared chord, index), nearest first (ties by index).
    pub fn goal_points_ahead(&self, p: DVec3, head: DVec3, kmax: f64, out: &mut Vec<(f64, usize)>) {
        out.clear();
        for (i, &t) in self.goal_points.iter().enumerate() {
            let c = t - p;
            let c2 = c.length_squared();
            if c.dot(head) > 0.0 && 2.0 * c.cross(head).length() <= kmax * c2 {
                out.push((c2, i));
            }
        }
        out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    }

    /// The search's walk of an arc ([`walk_arc_split`]): at the voxel spacing over the
    /// part that cannot be in the goal (farther from the goal's box than its start's
    /// distance), at the element spacing after.
    pub fn walk(&self, world: &World, arc: &Arc) -> Option<Option<f64>> {
        let (lo, hi) = self.ctg.goal_box;
        let gap = if world.terminal_goal() {
            (lo - arc.start)
                .max(arc.start - hi)
                .max(DVec3::ZERO)
                .length()
        } else {
            f64::INFINITY
        };
        walk_arc_split(world, arc, gap, self.coarse_walk, self.walk)
    }
}

/// The map search's field of a world: read from or written to a file, taken over.
impl World {
    /// Takes the map search's field from `path` when that file exists (refusing one
    /// built for another world, [`CostToGo::read`]); else builds it and writes it
    /// there. Returns true when it was read. Call before the first
    /// [`World::map_shared`]; after it, the field already built stays (and is written).
    /// A world planned by the paper's method (no map search) leaves the file alone.
    pub fn cost_to_go_file(&self, path: &std::path::Path) -> crate::error::Result<bool> {
        if self.planner.method != crate::scenario::PlanMethod::Map {
            return Ok(false);
        }
        let fp = CostToGo::fingerprint(self);
        if path.exists() && self.map_shared.0.get().is_none() {
            let t = std::time::Instant::now();
            let ctg = CostToGo::read(path, fp)?;
            self.install_cost_to_go(ctg);
            log::info!(
                "map search: cost-to-go field read from {} in {:.3} s",
                path.display(),
                t.elapsed().as_secs_f64()
            );
            return Ok(true);
        }
        if path.exists() {
            // Built already: the file must still be this world's.
            CostToGo::read(path, fp)?;
            return Ok(false);
        }
        let shared = self.map_shared();
        let t = std::time::Instant::now();
        shared.ctg.write(path, fp)?;
        log::info!(
            "map search: cost-to-go field written to {} in {:.3} s",
            path.display(),
            t.elapsed().as_secs_f64()
        );
        Ok(false)
    }

    /// The map search's field, if built (or installed) already.
    pub fn built_cost_to_go(&self) -> Option<&CostToGo> {
        self.map_shared.0.get().map(|m| &m.ctg)
    }

    /// Installs `ctg` as this world's map-search field, unless one is built already.
    /// The caller vouches that it was built for this world: read back after its
    /// [`CostToGo::fingerprint`] matched, or taken from a world of that fingerprint.
    pub fn install_cost_to_go(&self, ctg: CostToGo) {
        let shared = MapShared::with_field(self, MapParams::for_world(self), ctg);
        let _ = self.map_shared.0.set(std::sync::Arc::new(shared));
    }
}

/// Walks `arc` at (at most) `spacing` mm, from its first step to its end: `None` when a
/// point is not free before the goal is reached; else the arc length at which it first
/// enters the goal (if it does). Points outside the grid are not free.
pub fn walk_arc(world: &World, arc: &Arc, spacing: f64) -> Option<Option<f64>> {
    walk_arc_split(world, arc, 0.0, spacing, spacing)
}

/// [`walk_arc`] at `fine` mm, except over the first `far` mm of `arc` (a part that
/// cannot be in the goal): there only enough of its points are checked to be free that
/// consecutive checked points are at most `coarse` mm apart. The points from `far` on,
/// and so the arc length at which the arc enters the goal, are those of `walk_arc` at
/// `fine`. A goal connection, which ends in the goal, is walked finely only near it.
pub fn walk_arc_split(
    world: &World,
    arc: &Arc,
    far: f64,
    coarse: f64,
    fine: f64,
) -> Option<Option<f64>> {
    let l = arc.length;
    // Entering the goal ends a path only without a finish to reach (`World::finish`).
    let terminal = world.terminal_goal();
    let n = (l / fine).ceil().max(1.0) as usize;
    let at = |k: usize| l * k as f64 / n as f64;
    let mut last = 0.0;
    let mut points = arc.walk(l / n as f64, l / n as f64);
    for k in 1..=n {
        let s = at(k);
        let p = points.next().expect("an endless walk");
        if k < n && s < far {
            let next = at(k + 1);
            if next < far && next - last <= coarse {
                continue;
            }
        }
        last = s;
        let i = world.voxel_index(p)?;
        if terminal && world.goal[i] && world.free[i] {
            return Some(Some(s));
        }
        if !world.free[i] {
            return None;
        }
    }
    Some(None)
}
