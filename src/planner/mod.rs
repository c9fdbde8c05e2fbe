//! Path planning (Alg. 1): LinearPath, CurvePath and RRTStarPath per entry point, then
//! MinimumCost, with steppable planners that many entries can run in lockstep (D9).
//!
//! The Q_goal point used by LinearPath and CurvePath is [`World::goal_point`]: the goal
//! centroid when its nearest voxel is a goal voxel, else the goal voxel centre nearest
//! to the centroid (so non-convex goals such as shells still get a point inside).

mod batch;
pub mod cost_to_go;
pub mod curve;
pub mod exchange;
pub mod export;
pub mod finish;
pub mod index;
pub mod linear;
pub mod map;
pub mod multigrid;
pub mod policy;
pub mod profile;
pub mod recount;
pub mod refine;
pub mod rrt_star;
mod site_tree;
mod voxel_order;

pub(crate) use batch::Batch;
pub use recount::Clearances;
pub(crate) use voxel_order::round_index;
use voxel_order::{jitter_axes, sort_by_world};
pub mod tree;
mod world;

use glam::{DMat4, DVec3};

pub use rrt_star::EntryPlanner;

use crate::cost::{EdgeEval, EdgeEvaluator, MAX_CLASSES};
use crate::error::{Error, Result};
use crate::field::DistanceFields;
use crate::geometry::Arc;
use crate::gpu::GpuContext;
use crate::scenario::{CostParams, Needle, PlannerParams, Scenario};
use crate::volume::LabelVolume;

/// World offset (mm) that breaks ties between equidistant voxel centres the same way
/// for any storage of the volume ([`World::voxel_index`]).
pub const TIE_NUDGE_MM: f64 = 1e-7;

/// Which planner produced a path.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    /// LinearPath: a rigid straight needle.
    Line,
    /// CurvePath: one constant-curvature arc.
    Curve,
    /// RRTStarPath: a G1 chain of arcs.
    RrtStar,
    /// The map search (D17): a G1 chain of motion primitives and goal connections.
    Map,
}

impl Method {
    /// Lower-case name for tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Method::Line => "line",
            Method::Curve => "curve",
            Method::RrtStar => "rrt_star",
            Method::Map => "map",
        }
    }
}

/// A feasible path.
#[derive(Clone, Debug, PartialEq)]
pub struct PathResult {
    pub method: Method,
    /// The path's edges from the entry to the goal.
    pub arcs: Vec<Arc>,
    /// Sum of the edges' costs (D5).
    pub cost: f64,
    /// Total arc length (mm).
    pub length: f64,
    /// Smallest distance (mm) along the path, per obstacle class: with
    /// `cost.clearance = "exact"` the exact minimum over the continuous path to the
    /// class's obstacle voxel centres; with `"bound"` the smallest interpolated distance
    /// at the element points (approximate).
    pub min_dist: Vec<f64>,
}

/// Everything Alg. 1 gives for one entry.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanOutcome {
    pub line: Option<PathResult>,
    pub curve: Option<PathResult>,
    pub rrt: Option<PathResult>,
    /// The map search's path (D17), when it ran and found one.
    pub map: Option<PathResult>,
    /// How the map search ended; `None` when it did not run (`--method paper`).
    pub map_end: Option<map::SearchEnd>,
    /// MinimumCost over the feasible paths (ties: line, then curve, then RRT*, then
    /// the map search).
    pub best: Option<Method>,
    /// 1-based iteration after which RRT* first had a solution.
    pub rrt_first_iteration: Option<usize>,
    /// RRT* iterations run (D14: N once a solution exists, up to `max_iterations`).
    pub iterations: usize,
    /// Best RRT* cost after each iteration (`f64::INFINITY` before the first solution).
    pub best_cost_per_iteration: Vec<f64>,
    /// Number of edges sent to the evaluator.
    pub edges_evaluated: u64,
    /// Why RRT* found no path; `None` when it found one.
    pub failure: Option<FailureEvidence>,
}

/// What an RRT* run without a solution shows about why (D14).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FailureEvidence {
    /// Closest approach of the tree to the goal: the smallest distance (mm) from a tree
    /// vertex to a goal voxel centre.
    pub closest_goal_mm: f64,
    /// How far the tree grew from the entry: the largest distance (mm) from the entry
    /// to a tree vertex (0 when only the root is there).
    pub tree_extent_mm: f64,
    /// Vertices in the tree, the root included.
    pub tree_vertices: usize,
    /// The entry lies within r_c of an obstacle voxel centre (exact distance): no
    /// edge can start there.
    pub start_blocked: bool,
    /// No edge from the entry was collision-free (the tree holds only the root): every
    /// sample that the entry could reach along its heading within κ_max was blocked.
    pub heading_blocked: bool,
}

/// The failure evidence of a search's positions `pts` (D14): the smallest distance (mm)
/// from one of them to a goal voxel centre, and the largest from `entry` to one of them.
fn approach(world: &World, entry: DVec3, pts: &[DVec3]) -> (f64, f64) {
    let g = &world.fields.grid;
    let goal: Vec<DVec3> = world
        .goal_voxels
        .iter()
        .map(|&i| g.world(g.ijk(i as usize)))
        .collect();
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for &p in &goal {
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let mut closest2 = f64::INFINITY;
    let mut extent2: f64 = 0.0;
    for &p in pts {
        extent2 = extent2.max((p - entry).length_squared());
        // The goal's bounding box bounds the distance from below.
        let gap = (lo - p).max(p - hi).max(DVec3::ZERO);
        if gap.length_squared() >= closest2 {
            continue;
        }
        for &c in &goal {
            closest2 = closest2.min((c - p).length_squared());
        }
    }
    (closest2.sqrt(), extent2.sqrt())
}

/// MinimumCost (Alg. 1): the method of the cheapest feasible path of `o` (ties: line,
/// curve, RRT*, map).
pub fn minimum_cost(o: &PlanOutcome) -> Option<Method> {
    let mut best: Option<(Method, f64)> = None;
    for p in [&o.line, &o.curve, &o.rrt, &o.map].into_iter().flatten() {
        if best.is_none_or(|(_, c)| p.cost < c) {
            best = Some((p.method, p.cost));
        }
    }
    best.map(|b| b.0)
}

impl PlanOutcome {
    /// The path MinimumCost chose.
    pub fn best_path(&self) -> Option<&PathResult> {
        match self.best? {
            Method::Line => self.line.as_ref(),
            Method::Curve => self.curve.as_ref(),
            Method::RrtStar => self.rrt.as_ref(),
            Method::Map => self.map.as_ref(),
        }
    }
}

/// The planning environment shared by all entries of a scenario.
#[derive(Clone, Debug)]
pub struct World {
    pub fields: DistanceFields,
    /// Inside the brain and not an obstacle (the search space).
    pub free: Vec<bool>,
    /// Goal voxels (Q_goal). With a target point ([`finish`]): the voxels from which
    /// the final straight can start (or, for L = 0, around the point), which guide the
    /// map search's field and RRT*'s goal bias; paths end only at the point then.
    pub goal: Vec<bool>,
    /// How paths must end ([`finish::Finish`]: point, final straight, approach cone).
    pub finish: finish::Finish,
    /// The target label's voxels when a target point replaced them as the goal (for
    /// `in_target_mm`); `None` when the goal is the region itself.
    pub region: Option<Vec<bool>>,
    /// Per goal voxel (in `goal_voxels` order), the estimated cost (mm) still to pay
    /// from it (the final straight's): empty when every goal voxel is a zero seed.
    pub goal_seed: Vec<f32>,
    /// Mean position of the goal voxels (world mm).
    pub goal_centroid: DVec3,
    /// The Q_goal point of LinearPath and CurvePath (see the module docs).
    pub goal_point: DVec3,
    pub needle: Needle,
    pub cost: CostParams,
    pub planner: PlannerParams,
    /// RRT* near-radius constant γ (mm), from the scenario or the free-space volume.
    pub gamma: f64,
    /// Normaliser of d in eq. (5): the grid diagonal (mm).
    pub diagonal: f64,
    /// Element spacing h (mm).
    pub element_spacing: f64,
    /// Linear indices of the free voxels (SampleFree draws from these), sorted by
    /// world position so that sampling does not depend on the voxel order (D6): built
    /// on first use ([`World::free_voxels`]), since only RRT* samples (the sort took
    /// 0.2 s of a 1 mm map sweep's preparation, in its critical path).
    free_voxels: std::sync::OnceLock<Vec<u32>>,
    /// The number of free voxels.
    pub free_count: usize,
    /// Linear indices of the goal voxels (goal bias draws from these), sorted likewise.
    pub goal_voxels: Vec<u32>,
    /// The voxel axes in world mm, each pointed along its largest world component and
    /// ordered by that component (x, y, z): SampleFree's jitter frame, the same for a
    /// volume stored flipped or with permuted axes.
    pub jitter_axes: [DVec3; 3],
    /// The world box of the voxel cells (centres ± half a voxel), `(lo, hi)`.
    pub bounds: (DVec3, DVec3),
    /// Obstacle classes on their own grids ([`multigrid`]): empty when every class
    /// lies on the working grid; else one single-class field per class, on the class's
    /// own grid (a copy of `fields`' class for those on the working grid). Edges are
    /// then evaluated on these, and `fields` (EDT of the classes read onto the working
    /// grid by nearest neighbour) only selects.
    pub class_fields: Vec<DistanceFields>,
    voxel_from_world: DMat4,
    /// The map search's shared part (D17), built on first use ([`World::map_shared`]).
    map_shared: MapCache,
    /// The exact recount of reported costs, built on first use ([`World::recount`]).
    recount: RecountCache,
}

/// The lazily built [`recount::Recount`] of a world (an error message when it cannot
/// be built). A clone starts empty, like [`MapCache`].
#[derive(Default)]
struct RecountCache(std::sync::OnceLock<std::result::Result<recount::Recount, String>>);

impl Clone for RecountCache {
    fn clone(&self) -> Self {
        RecountCache::default()
    }
}

impl std::fmt::Debug for RecountCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.get().is_some() {
            "RecountCache(built)"
        } else {
            "RecountCache(empty)"
        })
    }
}

/// The lazily built [`map::MapShared`] of a world. A clone starts empty, so that a
/// world cloned and then given other parameters never uses a field built for the old.
#[derive(Default)]
struct MapCache(std::sync::OnceLock<std::sync::Arc<map::MapShared>>);

impl Clone for MapCache {
    fn clone(&self) -> Self {
        MapCache::default()
    }
}

impl std::fmt::Debug for MapCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.get().is_some() {
            "MapCache(built)"
        } else {
            "MapCache(empty)"
        })
    }
}

impl World {
    /// Builds a world. Errors: mask sizes that do not match the grid, more than
    /// [`MAX_CLASSES`] obstacle classes, an empty goal or free space, a goal that lies
    /// entirely inside obstacles.
    pub fn new(
        scn: &Scenario,
        fields: DistanceFields,
        free: Vec<bool>,
        goal: Vec<bool>,
    ) -> Result<World> {
        scn.validate()?;
        let grid = fields.grid.clone();
        grid.validate()?;
        let n = grid.len();
        if free.len() != n || goal.len() != n || fields.fields.iter().any(|f| f.len() != n) {
            return Err(Error::Input(
                "free mask, goal mask and distance fields must match the grid".into(),
            ));
        }
        if fields.classes() == 0 || fields.classes() > MAX_CLASSES {
            return Err(Error::Input(format!(
                "the planner supports 1 to {MAX_CLASSES} obstacle classes, got {}",
                fields.classes()
            )));
        }
        if n > u32::MAX as usize {
            return Err(Error::Input("volume too large for the planner".into()));
        }
        let finish = finish::Finish::of(scn)?;
        let mut goal_voxels: Vec<u32> = (0..n).filter(|&i| goal[i]).map(|i| i as u32).collect();
        sort_by_world(&grid, &mut goal_voxels);
        if goal_voxels.is_empty() {
            return Err(Error::Input("the goal region is empty".into()));
        }
        let clear = |i: usize| fields.fields.iter().all(|f| f[i] > 0.0);
        if !goal_voxels.iter().any(|&i| clear(i as usize)) {
            return Err(Error::Input(
                "the goal region lies entirely inside obstacles".into(),
            ));
        }
        let free_count = free.iter().filter(|&&f| f).count();
        if free_count == 0 {
            return Err(Error::Input(
                "there is no free space inside the brain".into(),
            ));
        }
        let mut sum = DVec3::ZERO;
        for &i in &goal_voxels {
            sum += grid.world(grid.ijk(i as usize));
        }
        let goal_centroid = sum / goal_voxels.len() as f64;
        let sp = grid.spacing();
        let voxel_volume = grid.world_from_voxel.determinant().abs();
        let gamma = match scn.planner.gamma {
            Some(g) => g,
            None => {
                // Footnote a: γ > 2 (1 + 1/d)^{1/d} (μ(X_free)/ζ_d)^{1/d}, d = 3.
                let mu = free_count as f64 * voxel_volume;
                let zeta = 4.0 / 3.0 * std::f64::consts::PI;
                2.0 * (4.0f64 / 3.0).cbrt() * (mu / zeta).cbrt()
            }
        };
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        let d = grid.dims;
        for c in 0..8 {
            let v = DVec3::new(
                if c & 1 == 0 { -0.5 } else { d[0] as f64 - 0.5 },
                if c & 2 == 0 { -0.5 } else { d[1] as f64 - 0.5 },
                if c & 4 == 0 { -0.5 } else { d[2] as f64 - 0.5 },
            );
            let p = grid.world_from_voxel.transform_point3(v);
            lo = lo.min(p);
            hi = hi.max(p);
        }
        let mut w = World {
            finish,
            region: None,
            goal_seed: Vec::new(),
            map_shared: MapCache::default(),
            recount: RecountCache::default(),
            jitter_axes: jitter_axes(&grid.world_from_voxel),
            bounds: (lo, hi),
            goal_point: goal_centroid,
            goal_centroid,
            needle: scn.needle.clone(),
            cost: scn.cost.clone(),
            planner: scn.planner.clone(),
            gamma,
            diagonal: grid.diagonal_mm().max(sp.max_element()),
            element_spacing: scn.cost.element_spacing_vox * sp.min_element(),
            free_voxels: std::sync::OnceLock::new(),
            free_count,
            goal_voxels,
            class_fields: Vec::new(),
            voxel_from_world: grid.voxel_from_world(),
            fields,
            free,
            goal,
        };
        if let Some(t) = w.finish.point {
            // The point is the goal: the label only measures `in_target_mm`.
            w.finish.check_point(&w)?;
            let seeds = finish::point_goal_seeds(&w, t, &w.finish)?;
            let mut mask = vec![false; n];
            for &(i, _) in &seeds {
                mask[i as usize] = true;
            }
            let mut voxels: Vec<u32> = seeds.iter().map(|s| s.0).collect();
            sort_by_world(&w.fields.grid, &mut voxels);
            let value: std::collections::HashMap<u32, f32> = seeds.into_iter().collect();
            w.goal_seed = voxels.iter().map(|i| value[i]).collect();
            w.goal_voxels = voxels;
            w.region = Some(std::mem::replace(&mut w.goal, mask));
            w.goal_point = t;
            w.goal_centroid = t;
        } else if !w.in_goal(goal_centroid) {
            let mut best = (f64::INFINITY, goal_centroid);
            for &i in &w.goal_voxels {
                let p = grid.world(grid.ijk(i as usize));
                let d = (p - goal_centroid).length_squared();
                if d < best.0 {
                    best = (d, p);
                }
            }
            w.goal_point = best.1;
        }
        Ok(w)
    }
}

/// Builds the world of a scenario: free = not outside and not an obstacle; goal =
/// `goal` when given (e.g. a precomputed shell), else [`target_goal_mask`].
pub fn build_world(
    scn: &Scenario,
    vol: &LabelVolume,
    fields: DistanceFields,
    goal: Option<Vec<bool>>,
) -> Result<World> {
    if vol.grid != fields.grid {
        return Err(Error::Input(
            "the distance fields are not on the volume's grid".into(),
        ));
    }
    let obstacles = scn.obstacle_labels();
    let free: Vec<bool> = vol
        .data
        .iter()
        .map(|l| !scn.labels.outside.contains(l) && !obstacles.contains(l))
        .collect();
    let goal = match goal {
        Some(g) => g,
        None => target_goal_mask(scn, vol, None)?,
    };
    World::new(scn, fields, free, goal)
}

/// The goal mask of a scenario: the target label (or `target.mask`) on the scenario's side, or, with
/// `target.shell`, the free voxels (not outside, not obstacle) on that side whose
/// distance to the target label lies in `[min_mm, max_mm]` (exact EDT, CPU or GPU).
pub fn target_goal_mask(
    scn: &Scenario,
    vol: &LabelVolume,
    gpu: Option<&GpuContext>,
) -> Result<Vec<bool>> {
    let side = scn.target.side;
    let g = &vol.grid;
    let on_side: Vec<bool> = (0..g.len())
        .map(|i| side.contains_x(g.world(g.ijk(i)).x))
        .collect();
    let target: Vec<bool> = match &scn.target.mask {
        // A target file on any grid, read at the voxel centres by nearest neighbour.
        Some(spec) => {
            let m = crate::volume::resample::load_onto(
                &scn.resolve(&spec.path),
                spec,
                g,
                "target.mask",
            )?;
            m.iter().zip(&on_side).map(|(&t, &s)| t && s).collect()
        }
        None => (0..g.len())
            .map(|i| vol.data[i] == scn.target.label && on_side[i])
            .collect(),
    };
    match scn.target.shell {
        None => Ok(target),
        Some(sh) => {
            let obstacles = scn.obstacle_labels();
            let free: Vec<bool> = (0..g.len())
                .map(|i| {
                    let l = vol.data[i];
                    on_side[i] && !scn.labels.outside.contains(&l) && !obstacles.contains(&l)
                })
                .collect();
            crate::field::shell_mask(&target, &free, g, sh.min_mm, sh.max_mm, gpu)
        }
    }
}

/// Plans entries by the world's method (`planner.method`): the default policy (D17,
/// [`policy::plan_default_lockstep`]) or the paper's Alg. 1 ([`plan_lockstep`]), with
/// the clearance of every path measured.
pub fn plan_by_method(
    world: &World,
    eval: &dyn EdgeEvaluator,
    entries: &[(DVec3, DVec3, u64)],
    group: usize,
) -> Result<Vec<PlanOutcome>> {
    plan_by_method_with(world, eval, entries, group, Clearances::Every)
}

/// [`plan_by_method`], measuring the clearances of `which` paths.
pub fn plan_by_method_with(
    world: &World,
    eval: &dyn EdgeEvaluator,
    entries: &[(DVec3, DVec3, u64)],
    group: usize,
    which: Clearances,
) -> Result<Vec<PlanOutcome>> {
    match world.planner.method {
        crate::scenario::PlanMethod::Map => {
            policy::plan_default_lockstep(world, world.map_shared(), eval, entries, group, which)
        }
        crate::scenario::PlanMethod::Paper => {
            plan_lockstep_with(world, eval, entries, group, which)
        }
    }
}

/// Plans one entry (Alg. 1), evaluating each round's edges with `eval`.
pub fn plan_one(
    world: &World,
    eval: &dyn EdgeEvaluator,
    entry: DVec3,
    heading: DVec3,
    seed: u64,
) -> Result<PlanOutcome> {
    let mut v = plan_lockstep(world, eval, &[(entry, heading, seed)], 1)?;
    Ok(v.pop().expect("one outcome per entry"))
}

/// The exact clearance evaluators of a world (D2), or `None` for the bound-only model.
pub(crate) fn exact_evaluators(
    world: &World,
) -> Result<Option<Vec<crate::cost::CpuEvaluator<'_>>>> {
    Ok(match world.cost.clearance {
        crate::scenario::Clearance::Exact => Some(multigrid::clearance_evaluators(world)?),
        crate::scenario::Clearance::Bound => None,
    })
}

/// A feasible single-edge path (LinearPath, CurvePath) from its evaluation; `None`
/// when the edge collides.
pub(crate) fn single_path(
    world: &World,
    method: Method,
    arc: Arc,
    r: &EdgeEval,
) -> Option<PathResult> {
    if world.finish.active() && world.finish.violation(&[arc]).is_some() {
        return None;
    }
    (!r.collides).then(|| PathResult {
        method,
        arcs: vec![arc],
        cost: r.cost,
        length: arc.length,
        min_dist: r.min_dist[..world.fields.classes()]
            .iter()
            .map(|&d| d as f64)
            .collect(),
    })
}

/// Finishing connections evaluated per RRT* tree ([`EntryPlanner::finishing_candidates`]).
const RRT_FINISHING: usize = 32;

/// With a finish to reach: the finishing connections of every planner's tree, in one
/// batch, each planner taking its cheapest clear one.
fn finish_rrt(
    world: &World,
    eval: &dyn EdgeEvaluator,
    planners: &mut [EntryPlanner],
) -> Result<()> {
    let cands: Vec<Vec<(tree::VertexId, Vec<Arc>)>> = planners
        .iter()
        .map(|p| p.finishing_candidates(world, RRT_FINISHING))
        .collect();
    let mut queries = Vec::new();
    for (p, cs) in planners.iter().zip(&cands) {
        for (v, ch) in cs {
            queries.extend(p.finishing_queries(*v, ch));
        }
    }
    let mut evals = Vec::new();
    eval.evaluate(&queries, &mut evals)?;
    let mut k = 0;
    for (p, cs) in planners.iter_mut().zip(&cands) {
        let n: usize = cs.iter().map(|c| c.1.len()).sum();
        p.take_finishing(world, cs, &evals[k..k + n]);
        k += n;
    }
    Ok(())
}

/// A feasible path of several edges (CurvePath with a final straight, a finishing
/// connection) from the evaluations of its arcs, each evaluated at its own arc length
/// from the entry: the costs add, the clearances take the least; `None` when an edge
/// collides or the path misses the world's finish ([`finish::Finish::violation`]).
pub(crate) fn chain_path(
    world: &World,
    method: Method,
    arcs: Vec<Arc>,
    evals: &[EdgeEval],
) -> Option<PathResult> {
    if arcs.is_empty() || evals.len() != arcs.len() || evals.iter().any(|r| r.collides) {
        return None;
    }
    if world.finish.violation(&arcs).is_some() {
        return None;
    }
    let n_o = world.fields.classes();
    let mut min_dist = vec![f64::INFINITY; n_o];
    for r in evals {
        for (m, &d) in min_dist.iter_mut().zip(&r.min_dist[..n_o]) {
            *m = m.min(d as f64);
        }
    }
    Some(PathResult {
        method,
        length: arcs.iter().map(|a| a.length).sum(),
        arcs,
        cost: evals.iter().map(|r| r.cost).sum(),
        min_dist,
    })
}

/// Plans many entries, `group` at a time in lockstep: per round the edges of every
/// active planner of the group go to `eval` in one batch. Results equal [`plan_one`]'s
/// for every entry.
pub fn plan_lockstep(
    world: &World,
    eval: &dyn EdgeEvaluator,
    entries: &[(DVec3, DVec3, u64)],
    group: usize,
) -> Result<Vec<PlanOutcome>> {
    plan_lockstep_with(world, eval, entries, group, Clearances::Every)
}

/// [`plan_lockstep`], measuring the clearances of `which` paths.
pub fn plan_lockstep_with(
    world: &World,
    eval: &dyn EdgeEvaluator,
    entries: &[(DVec3, DVec3, u64)],
    group: usize,
    which: Clearances,
) -> Result<Vec<PlanOutcome>> {
    let group = group.max(1);
    // Reported clearances are exact (D2): re-measured over each returned path.
    // (Per class on its own grid when the world has such classes, see `multigrid`.)
    let exact = exact_evaluators(world)?;
    let mut outcomes = Vec::with_capacity(entries.len());
    let mut batch = Batch::default();
    for chunk in entries.chunks(group) {
        let mut planners: Vec<EntryPlanner> = chunk
            .iter()
            .map(|&(e, h, s)| EntryPlanner::new(world, e, h, s))
            .collect();
        batch.run(
            &mut planners,
            eval,
            |p, q| p.propose(world, q),
            |p, r| p.accept(world, r),
        )?;
        if world.finish.active() {
            finish_rrt(world, eval, &mut planners)?;
        }
        for p in planners {
            let mut o = p.finish(world);
            recount::measure(world, exact.as_deref(), &mut o, which, true)?;
            outcomes.push(o);
        }
    }
    Ok(outcomes)
}
