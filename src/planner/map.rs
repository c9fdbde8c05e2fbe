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

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};

use glam::DVec3;

pub use super::cost_to_go::CostToGo;
use super::{FailureEvidence, Method, PathResult, World};
use crate::cost::{EdgeEval, EdgeQuery, MAX_CLASSES};
use crate::field::FAR;
use crate::geometry::Arc;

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

// ---------------------------------------------------------------------------------
// Primitive search

/// A fast, deterministic hasher for the packed (cell, heading bin) keys.
#[derive(Default)]
struct MulHasher(u64);

impl Hasher for MulHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u64(&mut self, x: u64) {
        let z = (self.0 ^ x).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = z ^ (z >> 29);
    }
    fn write_u128(&mut self, x: u128) {
        self.write_u64(x as u64);
        self.write_u64((x >> 64) as u64);
    }
}

type KeyMap = HashMap<u128, f64, BuildHasherDefault<MulHasher>>;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    /// Queued on a lower bound; its edge is not evaluated yet.
    Lazy,
    /// Evaluated and clear: queued on g + h, to be expanded.
    Ready,
    /// Evaluated and ends in the goal: a solution.
    Solution,
    /// Collides, or dropped as a duplicate.
    Dead,
}

#[derive(Clone, Copy, Debug)]
struct Node {
    parent: u32,
    /// The edge from the parent (the root holds a zero-length arc).
    arc: Arc,
    pos: DVec3,
    head: DVec3,
    /// Arc length from the entry (mm).
    s: f64,
    /// Cost from the entry (exact once evaluated; the parent's before).
    g: f64,
    key: u128,
    goal: bool,
    state: State,
    /// Times the node was queued; its live queue items carry this count.
    gen: u32,
    /// In the queue (pushed and not popped since).
    queued: bool,
    min_dist: [f32; MAX_CLASSES],
    /// A link of a finishing connection ([`crate::planner::finish`]): its chain in
    /// `MapPlanner::chains` and the arc's place in it (`u32::MAX`: a primitive).
    chain: u32,
    link: u8,
}

/// A queue item: smaller `f` first, then the earlier node. The order compares `f`
/// rounded to 1e-9 (`rank`), so that values equal but for the last bits of floating
/// point (an anatomy stored flipped interpolates with other rounding) tie, and the tie
/// goes to the earlier child, whose order does not depend on the storage.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Item {
    f: f64,
    rank: u64,
    id: u32,
    /// The node's push count when queued: an item of an older push is stale.
    gen: u32,
}

impl Item {
    fn new(f: f64, id: u32, gen: u32) -> Item {
        let rank = if f.is_finite() {
            (f.max(0.0) * 1e9).round() as u64
        } else {
            u64::MAX
        };
        Item { f, rank, id, gen }
    }
}

impl Eq for Item {}

impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.rank.cmp(&self.rank).then(o.id.cmp(&self.id))
    }
}

impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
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

/// `x.floor() as i64` (saturating, NaN → 0) without the library call that `floor` is on
/// the baseline x86-64 target: truncation, less one where it rounded up.
#[inline]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t.saturating_sub(i64::from((t as f64) > x))
}

/// The heading frame of a direction: two unit vectors perpendicular to `h` and each
/// other, from the world axis least aligned with `h` (a fixed rule: deterministic).
fn frame(h: DVec3) -> (DVec3, DVec3) {
    let a = h.abs();
    let axis = if a.x <= a.y && a.x <= a.z {
        DVec3::X
    } else if a.y <= a.z {
        DVec3::Y
    } else {
        DVec3::Z
    };
    let u = (axis - axis.dot(h) * h).normalize();
    (u, h.cross(u))
}

/// The per-entry primitive search (module docs), steppable so that many entries run in
/// lockstep: [`MapPlanner::propose`] gathers a batch of edges, [`MapPlanner::accept`]
/// takes their evaluations.
#[derive(Debug)]
pub struct MapPlanner {
    entry: DVec3,
    heading: DVec3,
    l_min: f64,
    level: u32,
    nodes: Vec<Node>,
    /// The open poses, ordered by the pose estimate (cost so far + edge bound + the
    /// field with its turning term).
    heap: BinaryHeap<Item>,
    /// The same poses ordered by the position-only value (cost so far + edge bound +
    /// the field): the floor that *settled* and pruning compare the best cost with
    /// (items of popped or re-queued poses are skipped).
    floor: BinaryHeap<Item>,
    /// Cheapest evaluated cost per (cell, heading bin).
    best_key: KeyMap,
    /// The cheapest solution node and its cost.
    best: Option<(u32, f64)>,
    pending: Vec<u32>,
    edges: u64,
    expansions: u64,
    end: Option<SearchEnd>,
    /// The estimate at the root (cost units).
    h_root: f64,
    /// Edges evaluated when the current level started.
    level_start: u64,
    /// Edges evaluated when the best cost last fell by more than the tolerance.
    settled_from: u64,
    /// Scratch: goal connection candidates (length, point index).
    conn: Vec<(f64, usize)>,
    /// The finishing connections queued so far (their links are nodes).
    chains: Vec<Vec<Arc>>,
    /// The fallback pass: ordered by the position-only field (no turning term).
    plain: bool,
    /// The edge budget and the finest level of this search (the fallback pass: a
    /// third of the budget, at the first level only).
    max_edges: u64,
    max_level: u32,
    /// [`MapParams::floor_turning`].
    floor_turning: f64,
    /// Weight of the turning term in the queue's order (1; one of [`SECOND_LOOKS`]'s
    /// in a second look). Settling and pruning never see it.
    turn: f64,
    /// Factor on the primitive length ℓ of every level (1; one of [`SECOND_LOOKS`]'s
    /// in a second look).
    step_scale: f64,
    /// A cost already reached from this pose by another search (a second look's
    /// incumbent; infinite otherwise): it prunes, caps and settles like a best path (the
    /// no-gain window, counted from the start, is then the widest:
    /// `settle_edges × settle_growth`), and a path is kept only below it.
    bound: f64,
}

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

impl MapPlanner {
    /// A planner for `entry` with start `heading` (a zero heading points at the goal).
    pub fn new(world: &World, shared: &MapShared, entry: DVec3, heading: DVec3) -> MapPlanner {
        MapPlanner::new_with(world, shared, entry, heading, false)
    }

    /// [`MapPlanner::new`], ordered by the position-only field when `plain` (the
    /// fallback pass of [`search_lockstep`]).
    pub fn new_with(
        world: &World,
        shared: &MapShared,
        entry: DVec3,
        heading: DVec3,
        plain: bool,
    ) -> MapPlanner {
        let pass = if plain { Pass::Fallback } else { Pass::First };
        MapPlanner::for_pass(world, shared, entry, heading, pass)
    }

    /// A planner for one of the passes of [`search_lockstep`] and
    /// [`search_second_look`].
    fn for_pass(
        world: &World,
        shared: &MapShared,
        entry: DVec3,
        heading: DVec3,
        pass: Pass,
    ) -> MapPlanner {
        let plain = pass == Pass::Fallback;
        // The fallback pass and the second look get a level's share of the budget, at
        // the first level only.
        let short = pass != Pass::First;
        let (turn, bound, step_scale) = match pass {
            Pass::SecondLook { bound, turn, step } => (turn, bound, step),
            _ => (1.0, f64::INFINITY, 1.0),
        };
        let heading = heading
            .try_normalize()
            .or_else(|| (world.goal_point - entry).try_normalize())
            .unwrap_or(DVec3::Z);
        let mut p = MapPlanner {
            entry,
            heading,
            l_min: world.l_min(entry),
            level: 0,
            nodes: Vec::new(),
            heap: BinaryHeap::new(),
            floor: BinaryHeap::new(),
            best_key: KeyMap::default(),
            best: None,
            pending: Vec::new(),
            edges: 0,
            expansions: 0,
            end: None,
            h_root: shared.ctg.at(entry) / world.l_min(entry),
            level_start: 0,
            settled_from: 0,
            conn: Vec::new(),
            chains: Vec::new(),
            plain,
            step_scale,
            max_edges: if short {
                shared.params.max_edges / (u64::from(shared.params.max_level) + 1)
            } else {
                shared.params.max_edges
            },
            max_level: if short { 0 } else { shared.params.max_level },
            floor_turning: shared.params.floor_turning,
            turn,
            bound,
        };
        if world.obstacle_within(entry, world.cost.r_c).is_some() {
            p.end = Some(SearchEnd::BlockedAtEntry);
        } else {
            p.restart(world, shared);
        }
        p
    }

    /// The floor and the estimate that orders the queue at a pose, divided by L_min:
    /// the field, and the field plus the turning term of [`CostToGo::at_pose`] at radius
    /// 1/κ_max and the smallest density a1 + a2 (in the fallback pass,
    /// [`MapPlanner::plain`], the field alone).
    fn estimates(&self, world: &World, shared: &MapShared, p: DVec3, head: DVec3) -> (f64, f64) {
        let (h0, h) = if self.plain {
            let v = shared.ctg.at(p);
            (v, v)
        } else {
            let c = &world.cost;
            let (v, w) = shared
                .ctg
                .at_and_pose(p, head, 1.0 / world.needle.kappa_max, c.a1 + c.a2);
            if self.turn == 1.0 {
                (v, w)
            } else {
                (v, v + self.turn * (w - v))
            }
        };
        (h0 / self.l_min, h / self.l_min)
    }

    /// The cost a new path must beat: the best path's, or the bound when lower.
    fn incumbent(&self) -> Option<f64> {
        let b = self.best.map_or(self.bound, |(_, b)| b.min(self.bound));
        b.is_finite().then_some(b)
    }

    fn step(&self, shared: &MapShared) -> f64 {
        self.step_scale * shared.params.step_mm / f64::from(1u32 << self.level)
    }

    /// Starts (or restarts, one level finer) from the root.
    fn restart(&mut self, world: &World, shared: &MapShared) {
        self.level_start = self.edges;
        self.nodes.clear();
        self.chains.clear();
        self.heap.clear();
        self.floor.clear();
        self.best_key.clear();
        let root = Node {
            parent: 0,
            arc: Arc::line(self.entry, self.entry),
            pos: self.entry,
            head: self.heading,
            s: 0.0,
            g: 0.0,
            key: u128::MAX,
            goal: false,
            state: State::Ready,
            gen: 0,
            queued: false,
            min_dist: [FAR; MAX_CLASSES],
            chain: u32::MAX,
            link: 0,
        };
        self.nodes.push(root);
        let (h0, h) = self.estimates(world, shared, self.entry, self.heading);
        if h0.is_finite() || (world.terminal_goal() && world.in_goal(self.entry)) {
            self.enqueue(0, h, h0);
        }
    }

    /// The (cell, heading bin) key of a pose at the current level.
    fn key(&self, shared: &MapShared, p: DVec3, h: DVec3) -> u128 {
        // Cells of ℓ/4 (world mm, the same lattice on any voxel grid) and 16·2^level
        // heading bins per cube face.
        let scale = f64::from(1u32 << self.level);
        let v = p / (0.25 * self.step(shared));
        let cell = |x: f64| ((floor_i64(x) + (1 << 23)).clamp(0, (1 << 24) - 1)) as u128;
        let m = 16.0 * scale;
        let a = h.abs();
        let (face, u, w) = if a.x >= a.y && a.x >= a.z {
            (u128::from(h.x < 0.0), h.y / a.x, h.z / a.x)
        } else if a.y >= a.z {
            (2 + u128::from(h.y < 0.0), h.x / a.y, h.z / a.y)
        } else {
            (4 + u128::from(h.z < 0.0), h.x / a.z, h.y / a.z)
        };
        let bins = m as i64;
        let bin = |t: f64| floor_i64((t + 1.0) * 0.5 * m).clamp(0, bins - 1) as u128;
        // 24 bits per cell coordinate, 3 for the cube face, 16 per face bin.
        cell(v.x) | cell(v.y) << 24 | cell(v.z) << 48 | face << 72 | bin(u) << 75 | bin(w) << 91
    }

    /// The distance (mm) from the start of `arc` to the goal cells' box: no point of the
    /// arc within that arc length of its start can lie in a goal voxel's cell.
    fn goal_gap(world: &World, shared: &MapShared, arc: &Arc) -> f64 {
        if !world.terminal_goal() {
            return f64::INFINITY;
        }
        let (lo, hi) = shared.ctg.goal_box;
        (lo - arc.start)
            .max(arc.start - hi)
            .max(DVec3::ZERO)
            .length()
    }

    /// Queues a lazy child along `arc` from `parent` (cut where it enters the goal).
    ///
    /// Every walked point must be free ([`walk_arc_split`]: at the voxel spacing where
    /// the arc cannot be in the goal, at the element spacing after). An arc that may
    /// reach the goal is walked first, since the walk finds where it enters the goal.
    /// Any other arc cannot enter the goal, so the cheap tests (duplicate key, bound)
    /// come first and only a child that passes them is walked: the same children are
    /// queued either way.
    fn push_child(&mut self, world: &World, shared: &MapShared, parent: u32, arc: Arc) {
        let gap = Self::goal_gap(world, shared, &arc);
        let far = gap > arc.length;
        let entered = if far {
            None
        } else {
            match walk_arc_split(world, &arc, gap, shared.coarse_walk, shared.walk) {
                Some(e) => e,
                None => return,
            }
        };
        let arc = match entered {
            Some(s) if s < arc.length => arc.split_at(s).0,
            _ => arc,
        };
        let goal = entered.is_some();
        let pn = self.nodes[parent as usize];
        let c = &world.cost;
        let lb_edge = (c.a1 + c.a2) * arc.length / self.l_min;
        let pos = arc.end();
        let head = arc.end_heading();
        let (key, h, h0) = if goal {
            (u128::MAX, 0.0, 0.0)
        } else {
            let key = self.key(shared, pos, head);
            let (h0, h) = self.estimates(world, shared, pos, head);
            if !h0.is_finite() {
                return;
            }
            if self
                .best_key
                .get(&key)
                .is_some_and(|&b| b <= pn.g + lb_edge)
            {
                return;
            }
            (key, h, h0)
        };
        let lb = pn.g + lb_edge;
        if self.incumbent().is_some_and(|b| lb + h0 >= b) {
            return;
        }
        if far && walk_arc(world, &arc, shared.coarse_walk).is_none() {
            return;
        }
        let id = self.nodes.len() as u32;
        self.nodes.push(Node {
            parent,
            arc,
            pos,
            head,
            s: pn.s + arc.length,
            g: pn.g,
            key,
            goal,
            state: State::Lazy,
            gen: 0,
            queued: false,
            min_dist: [FAR; MAX_CLASSES],
            chain: u32::MAX,
            link: 0,
        });
        self.enqueue(id, lb + h, lb + h0);
    }

    /// Queues link `link` of finishing connection `chain` as a lazy child of `parent`
    /// (the first link at expansion, each next one once the one before is clear). It
    /// is queued on its parent's cost plus the least cost of the chain's remaining
    /// length; the last link is a solution. A chain whose arcs leave free space, or
    /// whose bound is not below the best cost, is dropped.
    fn push_link(&mut self, world: &World, shared: &MapShared, parent: u32, chain: u32, link: u8) {
        let arcs = &self.chains[chain as usize];
        let arc = arcs[link as usize];
        let last = link as usize + 1 == arcs.len();
        let rest: f64 = arcs[link as usize..].iter().map(|a| a.length).sum();
        let pn = self.nodes[parent as usize];
        let c = &world.cost;
        let lb = pn.g + (c.a1 + c.a2) * rest / self.l_min;
        if self.incumbent().is_some_and(|b| lb >= b) {
            return;
        }
        if link == 0
            && arcs
                .iter()
                .any(|a| walk_arc(world, a, shared.coarse_walk).is_none())
        {
            return;
        }
        let id = self.nodes.len() as u32;
        self.nodes.push(Node {
            parent,
            arc,
            pos: arc.end(),
            head: arc.end_heading(),
            s: pn.s + arc.length,
            g: pn.g,
            key: u128::MAX,
            goal: last,
            state: State::Lazy,
            gen: 0,
            queued: false,
            min_dist: [FAR; MAX_CLASSES],
            chain,
            link,
        });
        self.enqueue(id, lb, lb);
    }

    /// Queues node `id` on `f` (order) and `f0` (floor).
    fn enqueue(&mut self, id: u32, f: f64, f0: f64) {
        // `f − f0` is the turning term times `turn`; the floor counts it unweighted.
        let floor = f0 + self.floor_turning * (f - f0) / self.turn;
        let n = &mut self.nodes[id as usize];
        n.gen += 1;
        n.queued = true;
        self.heap.push(Item::new(f, id, n.gen));
        self.floor.push(Item::new(floor, id, n.gen));
    }

    /// The smallest floor value still queued (stale items dropped).
    fn floor_min(&mut self) -> Option<f64> {
        while let Some(t) = self.floor.peek() {
            let n = &self.nodes[t.id as usize];
            if n.gen == t.gen && n.queued {
                return Some(t.f);
            }
            self.floor.pop();
        }
        None
    }

    /// Expands a ready pose: its primitives and goal connections.
    fn expand(&mut self, world: &World, shared: &MapShared, id: u32) {
        self.expansions += 1;
        let q = self.nodes[id as usize];
        let l = self.step(shared);
        let kmax = world.needle.kappa_max;
        let n = shared.params.directions << self.level;
        let (u, v) = frame(q.head);
        let straight = Arc {
            start: q.pos,
            head: q.head,
            kappa: 0.0,
            length: l,
            normal: DVec3::ZERO,
        };
        self.push_child(world, shared, id, straight);
        for k in 0..n {
            let psi = std::f64::consts::TAU * k as f64 / n as f64;
            let arc = Arc {
                start: q.pos,
                head: q.head,
                kappa: kmax,
                length: l,
                normal: u * psi.cos() + v * psi.sin(),
            };
            self.push_child(world, shared, id, arc);
        }
        if world.finish.active() {
            self.expand_finishing(world, shared, id);
            return;
        }
        // Goal connections: single arcs to the nearest goal points ahead within κ_max.
        shared.goal_points_ahead(q.pos, q.head, kmax, &mut self.conn);
        let take = self.conn.len().min(shared.params.goal_connections);
        for c in 0..take {
            let t = shared.goal_points[self.conn[c].1];
            if let Some(a) = Arc::curve(q.pos, q.head, t).filter(|a| a.kappa <= kmax) {
                self.push_child(world, shared, id, a);
            }
        }
    }

    /// The finishing connections of an expanded pose ([`crate::planner::finish`]): to
    /// the target point, or to the nearest goal points that lie ahead.
    fn expand_finishing(&mut self, world: &World, shared: &MapShared, id: u32) {
        let q = self.nodes[id as usize];
        let kmax = world.needle.kappa_max;
        let mut aims: Vec<DVec3> = Vec::new();
        if world.finish.point.is_some() {
            aims.extend_from_slice(&shared.goal_points);
        } else {
            // Goal points ahead (any curvature: the straight changes what one arc
            // reaches), nearest first.
            self.conn.clear();
            for (i, &t) in shared.goal_points.iter().enumerate() {
                let c = t - q.pos;
                if c.dot(q.head) > 0.0 {
                    self.conn.push((c.length_squared(), i));
                }
            }
            self.conn
                .sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let take = self.conn.len().min(shared.params.goal_connections);
            aims.extend(self.conn[..take].iter().map(|c| shared.goal_points[c.1]));
        }
        let mut chains = Vec::new();
        // Biarcs to the nearest goal poses ahead (a pose of the map as the goal).
        if let Some(t) = world.finish.point {
            self.conn.clear();
            for (i, &(g, _)) in shared.goal_poses.iter().enumerate() {
                let c = g - q.pos;
                if c.dot(q.head) > 0.0 {
                    self.conn.push((c.length_squared(), i));
                }
            }
            self.conn
                .sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut built = 0;
            for c in 0..self.conn.len() {
                if built == shared.params.goal_connections {
                    break;
                }
                let u = shared.goal_poses[self.conn[c].1].1;
                if let Some(ch) = world.finish.biarc_to(q.pos, q.head, t, u, kmax) {
                    chains.push(ch);
                    built += 1;
                }
            }
            for ch in chains.drain(..) {
                let k = self.chains.len() as u32;
                self.chains.push(ch);
                self.push_link(world, shared, id, k, 0);
            }
        }
        for t in aims {
            world.finish.connections(q.pos, q.head, t, kmax, &mut chains);
            for ch in chains.drain(..) {
                let k = self.chains.len() as u32;
                self.chains.push(ch);
                self.push_link(world, shared, id, k, 0);
            }
        }
    }

    /// True once the search has ended.
    pub fn done(&self) -> bool {
        self.end.is_some()
    }

    /// Gathers the next batch of edges into `out`; false when the search has ended.
    pub fn propose(&mut self, world: &World, shared: &MapShared, out: &mut Vec<EdgeQuery>) -> bool {
        let mut caps = Vec::new();
        self.propose_capped(world, shared, out, &mut caps)
    }

    /// [`MapPlanner::propose`] with a cost cap per edge for
    /// [`crate::cost::EdgeEvaluator::evaluate_capped`]: a goal edge is a solution, and
    /// one whose cost exceeds the best path's less its parent's cost (plus 1e-9 of it,
    /// for rounding) would not become the best, so the evaluator may stop it there;
    /// every other edge is uncapped (its cost decides which poses survive).
    pub fn propose_capped(
        &mut self,
        world: &World,
        shared: &MapShared,
        out: &mut Vec<EdgeQuery>,
        caps: &mut Vec<f64>,
    ) -> bool {
        if self.end.is_some() {
            return false;
        }
        let prm = &shared.params;
        self.pending.clear();
        let window = self.incumbent().map(|b| {
            // A second look has the widest window: it is given only to entries whose
            // cost already stands far above their neighbours'.
            let r = if self.bound.is_finite() {
                prm.settle_growth
            } else {
                (b / self.h_root.max(1e-9))
                    .powi(2)
                    .clamp(1.0, prm.settle_growth)
            };
            (prm.settle_edges as f64 * r) as u64
        });
        if window.is_some_and(|w| self.edges - self.settled_from >= w) {
            self.end = Some(SearchEnd::NoGain {
                edges: window.unwrap_or(0),
            });
            return false;
        }
        loop {
            // Without a path, each level but the finest gets an equal share of the
            // budget before the search moves one level finer.
            let share = self.max_edges / (u64::from(self.max_level) + 1);
            if self.best.is_none()
                && self.level < self.max_level
                && self.edges + self.pending.len() as u64 >= self.level_start + share
            {
                if !self.pending.is_empty() {
                    break;
                }
                self.level += 1;
                self.restart(world, shared);
                continue;
            }
            if self.edges + self.pending.len() as u64 >= self.max_edges {
                if self.pending.is_empty() {
                    self.end = Some(SearchEnd::Budget);
                    return false;
                }
                break;
            }
            let Some(top) = self.heap.peek().copied() else {
                if !self.pending.is_empty() {
                    break;
                }
                if self.best.is_some() {
                    self.end = Some(SearchEnd::Settled);
                    return false;
                }
                if self.level < self.max_level {
                    self.level += 1;
                    self.restart(world, shared);
                    continue;
                }
                self.end = Some(SearchEnd::Exhausted {
                    step_mm: self.step(shared),
                });
                return false;
            };
            if let Some(b) = self.incumbent() {
                let fl = self.floor_min().unwrap_or(top.f);
                if b <= (1.0 + prm.tolerance) * fl {
                    if !self.pending.is_empty() {
                        break;
                    }
                    self.end = Some(SearchEnd::Settled);
                    return false;
                }
            }
            self.heap.pop();
            self.nodes[top.id as usize].queued = false;
            let node = self.nodes[top.id as usize];
            match node.state {
                State::Ready => {
                    // Skip a pose that a cheaper one of its key has overtaken.
                    if node.key != u128::MAX
                        && self.best_key.get(&node.key).is_some_and(|&b| b < node.g)
                    {
                        continue;
                    }
                    self.expand(world, shared, top.id);
                }
                State::Lazy => {
                    // A cheaper pose of its key may have been evaluated since it was
                    // queued: then it cannot be kept, so it is not evaluated.
                    if node.key != u128::MAX {
                        let c = &world.cost;
                        let lb = node.g + (c.a1 + c.a2) * node.arc.length / self.l_min;
                        if self.best_key.get(&node.key).is_some_and(|&b| b <= lb) {
                            continue;
                        }
                    }
                    self.pending.push(top.id);
                    if self.pending.len() >= prm.batch {
                        break;
                    }
                }
                State::Solution | State::Dead => {}
            }
        }
        for &id in &self.pending {
            let n = &self.nodes[id as usize];
            let parent_s = n.s - n.arc.length;
            out.push(EdgeQuery {
                arc: n.arc,
                s0: parent_s,
                l_min: self.l_min,
            });
            caps.push(match self.incumbent() {
                // `g` of a lazy node is its parent's cost.
                Some(b) if n.goal => (b - n.g) + 1e-9 * b,
                _ => f64::INFINITY,
            });
        }
        true
    }

    /// Takes the evaluations of the edges of the last [`MapPlanner::propose`], in order.
    pub fn accept(&mut self, world: &World, shared: &MapShared, evals: &[EdgeEval]) {
        self.edges += evals.len() as u64;
        for (k, r) in evals.iter().enumerate() {
            let id = self.pending[k];
            let parent = self.nodes[id as usize].parent;
            let pg = self.nodes[parent as usize].g;
            let n = &mut self.nodes[id as usize];
            if r.collides || !r.cost.is_finite() {
                n.state = State::Dead;
                continue;
            }
            n.g = pg + r.cost;
            n.min_dist = r.min_dist;
            if n.chain != u32::MAX && !n.goal {
                // A clear link of a finishing connection: its next link follows.
                n.state = State::Ready;
                let (chain, link) = (n.chain, n.link + 1);
                self.push_link(world, shared, id, chain, link);
                continue;
            }
            if n.goal {
                n.state = State::Solution;
                let g = n.g;
                if self.incumbent().is_none_or(|b| g < b) {
                    let big = self
                        .incumbent()
                        .is_none_or(|b| g < b * (1.0 - shared.params.tolerance));
                    if big {
                        self.settled_from = self.edges;
                    }
                    self.best = Some((id, g));
                }
                continue;
            }
            let g = n.g;
            let key = n.key;
            if self.best_key.get(&key).is_some_and(|&b| b <= g) {
                self.nodes[id as usize].state = State::Dead;
                continue;
            }
            self.best_key.insert(key, g);
            let nd = self.nodes[id as usize];
            let (h0, h) = self.estimates(world, shared, nd.pos, nd.head);
            self.nodes[id as usize].state = State::Ready;
            if self.incumbent().is_none_or(|b| g + h0 < b) {
                self.enqueue(id, g + h, g + h0);
            }
        }
    }

    /// The outcome: the cheapest solution's path and how the search ended.
    pub fn finish(&self, world: &World) -> MapOutcome {
        let n_o = world.fields.classes();
        let path = self.best.map(|(id, cost)| {
            let mut arcs = Vec::new();
            let mut md = vec![f64::INFINITY; n_o];
            let mut u = id;
            while u != 0 {
                let n = &self.nodes[u as usize];
                arcs.push(n.arc);
                for (c, m) in md.iter_mut().enumerate() {
                    *m = m.min(n.min_dist[c] as f64);
                }
                u = n.parent;
            }
            arcs.reverse();
            PathResult {
                method: Method::Map,
                length: arcs.iter().map(|a| a.length).sum(),
                arcs,
                cost,
                min_dist: md,
            }
        });
        let failure = path.is_none().then(|| self.failure_evidence(world));
        MapOutcome {
            failure,
            fallback: false,
            path,
            end: self.end.unwrap_or(SearchEnd::Budget),
            level: self.level,
            edges_evaluated: self.edges,
            expansions: self.expansions,
        }
    }
}

impl MapPlanner {
    /// Why the search found no path: closest approach of its clear poses to a goal voxel
    /// centre, their extent from the entry, and the blocked flags.
    fn failure_evidence(&self, world: &World) -> FailureEvidence {
        let clear: Vec<DVec3> = self
            .nodes
            .iter()
            .filter(|n| matches!(n.state, State::Ready | State::Solution))
            .map(|n| n.pos)
            .collect();
        let clear = if clear.is_empty() {
            vec![self.entry]
        } else {
            clear
        };
        let (closest_goal_mm, tree_extent_mm) = super::approach(world, self.entry, &clear);
        let blocked = self.end == Some(SearchEnd::BlockedAtEntry);
        FailureEvidence {
            closest_goal_mm,
            tree_extent_mm,
            tree_vertices: clear.len(),
            start_blocked: blocked,
            heading_blocked: !blocked && clear.len() <= 1,
        }
    }
}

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

/// Which search a planner runs.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Pass {
    /// The pose estimate's order, every level, the whole budget.
    First,
    /// The position-only field's order (the fallback pass of [`search_lockstep`]).
    Fallback,
    /// [`search_second_look`] below cost `bound`, with the turning term weighted `turn`
    /// and primitives of `step` × ℓ.
    SecondLook { bound: f64, turn: f64, step: f64 },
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
    let mut batch = super::Batch::default();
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

#[cfg(test)]
mod tests {
    use super::floor_i64;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn floor_i64_is_floor_then_cast() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1064);
        for i in 0..400_000u64 {
            let s: u64 = rng.random();
            let u: f64 = rng.random();
            let x = match i % 3 {
                0 => (u - 0.5) * 2e4,
                1 => ((s % 2001) as f64) - 1000.0,
                _ => f64::from_bits((((s % 200) as f64) - 100.0).to_bits() ^ (s >> 62)),
            };
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
        for x in [-0.0, 0.0, -0.5, 0.5, -1.0, f64::NAN, 1e300, -1e300] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }
}
