//! RRTStarPath (Alg. 1, D6) with the G1 rewiring rule (D4), as a steppable planner.
//!
//! [`EntryPlanner`] runs Alg. 1 for one entry as a sequence of rounds; each round
//! proposes a batch of edges and then accepts their evaluations:
//!
//! 1. LinearPath and CurvePath edges (once);
//! 2. per iteration: `Curve(q_nearest, q_new)` (Steer + line 6);
//! 3. choose-parent candidates `Curve(q_near, q_new)` (lines 8–13);
//! 4. rewire candidates `Curve(q_new, q_near)` together with every re-derived edge of
//!    the subtree below each q_near (lines 15–20 + D4).
//!
//! Rounds with no edge are skipped. Candidates that cannot win are dropped before
//! evaluation by a lower bound: every edge costs at least (a1 + a2)·L / L_min (g ≥ 1).
//! Rewiring q_near through q_new gives q_near the end heading of `Curve(q_new, q_near)`,
//! which re-shapes every edge below it; a rewire is accepted only when every re-derived
//! edge is ahead, has κ ≤ κ_max and is collision-free, q_near's cost drops and no
//! descendant's cost rises. Rewires of one round are applied in order; a candidate whose
//! subtree an earlier rewire of the same round touched is skipped (its evaluation is
//! stale).

use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::index::{self, Eq5, TreeIndex};
use super::tree::{Tree, VertexId};
use super::{curve, linear, FailureEvidence, Method, PathResult, PlanOutcome, World};
use crate::cost::{EdgeEval, EdgeQuery, MAX_CLASSES};
use crate::geometry::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    AwaitStart,
    Idle,
    AwaitExtend,
    AwaitParent,
    AwaitRewire,
    /// With a finish to reach: the finishing connections of the tree's best vertices
    /// are being evaluated, to learn whether a solution exists (D14's first solution).
    AwaitFinish,
    Done,
}

/// One re-derived vertex of a rewire candidate.
#[derive(Clone, Copy, Debug)]
struct RewireItem {
    v: VertexId,
    /// Index of the parent's item in the same candidate; `u32::MAX` for q_near (whose
    /// new parent is q_new).
    parent_item: u32,
    arc: Arc,
    head: DVec3,
    s: f64,
}

/// The planner of one entry (see the module docs for the rounds).
#[derive(Debug)]
pub struct EntryPlanner {
    entry: DVec3,
    l_min: f64,
    rng: Pcg64Mcg,
    tree: Tree,
    phase: Phase,
    iteration: usize,
    pending: Vec<EdgeQuery>,
    line: Option<(Arc, EdgeEval)>,
    curve: Option<PathResult>,
    /// Edges of CurvePath in the first round (two with a final straight).
    curve_queries: usize,
    /// With a finish to reach: the tree's best path with its finishing connection
    /// ([`EntryPlanner::finishing_candidates`]).
    finished: Option<PathResult>,
    /// The finishing connections of the check in flight (`Phase::AwaitFinish`).
    checking: Vec<(VertexId, Vec<Arc>)>,
    first_iteration: Option<usize>,
    best_cost_per_iteration: Vec<f64>,
    edges_evaluated: u64,
    goal_vertices: Vec<VertexId>,
    /// The goal vertex of least cost, the first in `goal_vertices` among equals (kept
    /// up to date as vertices are added and rewired).
    best_goal: Option<VertexId>,
    /// Per vertex: its place in `goal_vertices` (`u32::MAX` when not a goal vertex).
    goal_rank: Vec<u32>,
    // Scratch of the current iteration.
    nearest: VertexId,
    new_arc: Arc,
    new_id: VertexId,
    q_min: VertexId,
    c_min: f64,
    min_dist: [f32; MAX_CLASSES],
    near: Vec<VertexId>,
    parent_cands: Vec<(VertexId, Arc)>,
    rw_items: Vec<RewireItem>,
    rw_ranges: Vec<(usize, usize)>,
    rw_cost: Vec<f64>,
    stamp: Vec<u32>,
    slot: Vec<u32>,
    /// `iteration + 1` on q_min and its ancestors during the current rewire round.
    ancestor: Vec<u32>,
    /// Lower bounds of the re-derived costs of the current rewire candidate.
    lbs: Vec<f64>,
    stack: Vec<VertexId>,
    index: TreeIndex,
    eq5: Eq5,
}

impl EntryPlanner {
    /// A planner for `entry` (world mm) with initial `heading` (normalised here; a zero
    /// heading points at the goal), seeded by `seed`.
    pub fn new(world: &World, entry: DVec3, heading: DVec3, seed: u64) -> EntryPlanner {
        let heading = heading
            .try_normalize()
            .or_else(|| (world.goal_point - entry).try_normalize())
            .unwrap_or(DVec3::Z);
        let cap = world.planner.iterations + 1;
        let (lo, hi) = world.bounds;
        let mut index = TreeIndex::new(
            lo.min(entry) - DVec3::ONE,
            hi.max(entry) + DVec3::ONE,
            index_cell(world),
        );
        index.insert(0, entry, heading);
        let mut p = EntryPlanner {
            entry,
            l_min: world.l_min(entry),
            rng: Pcg64Mcg::seed_from_u64(seed),
            tree: Tree::with_root(entry, heading, false, cap),
            phase: Phase::AwaitStart,
            iteration: 0,
            pending: Vec::new(),
            line: None,
            curve: None,
            curve_queries: 0,
            finished: None,
            checking: Vec::new(),
            first_iteration: None,
            best_cost_per_iteration: Vec::with_capacity(world.planner.iterations),
            edges_evaluated: 0,
            goal_vertices: Vec::new(),
            best_goal: None,
            goal_rank: Vec::with_capacity(cap),
            nearest: 0,
            new_arc: Arc::line(entry, entry),
            new_id: 0,
            q_min: 0,
            c_min: 0.0,
            min_dist: [0.0; MAX_CLASSES],
            near: Vec::new(),
            parent_cands: Vec::new(),
            rw_items: Vec::new(),
            rw_ranges: Vec::new(),
            rw_cost: Vec::new(),
            stamp: Vec::with_capacity(cap),
            slot: Vec::with_capacity(cap),
            ancestor: Vec::with_capacity(cap),
            lbs: Vec::new(),
            stack: Vec::new(),
            index,
            eq5: eq5(world),
        };
        p.stamp.push(0);
        p.slot.push(u32::MAX);
        p.goal_rank.push(u32::MAX);
        p.ancestor.push(0);
        p.pending.push(linear::query(world, entry));
        let cq = curve::queries(world, entry, heading);
        p.curve_queries = cq.len();
        p.pending.extend(cq);
        p
    }

    /// The tree as it stands (for inspection and tests).
    pub fn tree(&self) -> &Tree {
        &self.tree
    }

    /// Number of RRT* iterations completed.
    pub fn iterations_done(&self) -> usize {
        self.iteration
    }

    /// Appends this round's candidate edges to `out`; `false` when the planner has
    /// finished (then nothing is appended and [`EntryPlanner::accept`] must not be called).
    pub fn propose(&mut self, world: &World, out: &mut Vec<EdgeQuery>) -> bool {
        loop {
            if !self.pending.is_empty() {
                out.extend_from_slice(&self.pending);
                self.pending.clear();
                return true;
            }
            match self.phase {
                Phase::Done => return false,
                Phase::Idle => self.start_iteration(world),
                // A round is in flight (propose twice without accept): nothing to add.
                _ => return true,
            }
        }
    }

    /// Takes the evaluations of exactly the edges of the last [`EntryPlanner::propose`].
    pub fn accept(&mut self, world: &World, results: &[EdgeEval]) {
        self.edges_evaluated += results.len() as u64;
        match self.phase {
            Phase::AwaitStart => {
                let line = linear::query(world, self.entry);
                if let Some(r) = results.first().filter(|r| !r.collides) {
                    self.line = Some((line.arc, *r));
                }
                let n = self.curve_queries;
                if n > 0 && results.len() > n {
                    let qs = curve::queries(world, self.entry, self.tree.head[0]);
                    debug_assert_eq!(qs.len(), n);
                    let arcs: Vec<Arc> = qs.iter().map(|q| q.arc).collect();
                    self.curve = if n == 1 {
                        super::single_path(world, Method::Curve, arcs[0], &results[1])
                    } else {
                        super::chain_path(world, Method::Curve, arcs, &results[1..=n])
                    };
                }
                self.phase = Phase::Idle;
                self.check_done(world);
            }
            Phase::AwaitExtend => self.after_extend(world, results),
            Phase::AwaitParent => self.after_parent(world, results),
            Phase::AwaitRewire => self.after_rewire(world, results),
            Phase::AwaitFinish => self.after_finish_check(world, results),
            Phase::Idle | Phase::Done => {}
        }
    }

    /// The results: line, curve, the best RRT* path, MinimumCost and the convergence record.
    pub fn finish(self, world: &World) -> PlanOutcome {
        let n_o = world.fields.classes();
        let single = |m: Method, e: &Option<(Arc, EdgeEval)>| {
            e.as_ref()
                .and_then(|(a, r)| super::single_path(world, m, *a, r))
        };
        let line = single(Method::Line, &self.line);
        let curve = self.curve.clone();
        let finishing = world.finish.active();
        let rrt = if finishing {
            self.finished.clone()
        } else {
            None
        };
        let rrt = rrt.or_else(|| {
            self.best_goal_vertex().filter(|_| !finishing).map(|v| {
                let mut md = vec![f64::INFINITY; n_o];
                let mut u = v;
                while u != 0 {
                    for (c, m) in md.iter_mut().enumerate() {
                        *m = m.min(self.tree.edge_min_dist[u as usize][c] as f64);
                    }
                    u = self.tree.parent[u as usize];
                }
                PathResult {
                    method: Method::RrtStar,
                    arcs: self.tree.path_to(v),
                    cost: self.tree.cost[v as usize],
                    length: self.tree.s[v as usize],
                    min_dist: md,
                }
            })
        });
        let mut best: Option<(Method, f64)> = None;
        for p in [&line, &curve, &rrt].into_iter().flatten() {
            if best.is_none_or(|(_, c)| p.cost < c) {
                best = Some((p.method, p.cost));
            }
        }
        let failure = rrt.is_none().then(|| self.failure_evidence(world));
        PlanOutcome {
            line,
            curve,
            rrt,
            map: None,
            map_end: None,
            best: best.map(|b| b.0),
            rrt_first_iteration: self.first_iteration,
            iterations: self.iteration,
            best_cost_per_iteration: self.best_cost_per_iteration,
            edges_evaluated: self.edges_evaluated,
            failure,
        }
    }

    /// Why RRT* found no path (see [`FailureEvidence`]).
    fn failure_evidence(&self, world: &World) -> FailureEvidence {
        let t = &self.tree;
        let (closest_goal_mm, tree_extent_mm) = super::approach(world, self.entry, &t.pos);
        FailureEvidence {
            closest_goal_mm,
            tree_extent_mm,
            tree_vertices: t.len(),
            start_blocked: world.obstacle_within(self.entry, world.cost.r_c).is_some(),
            heading_blocked: t.len() == 1,
        }
    }

    fn best_goal_vertex(&self) -> Option<VertexId> {
        self.best_goal
    }

    /// The search budget (D14): N iterations as in the paper; then an entry with a
    /// solution refines it for `refine_fraction`·N more iterations (counted from N or
    /// from its first solution, whichever is later), one without continues up to
    /// `max_iterations` unless its tree never grew beyond the entry. With
    /// `max_iterations ≤ iterations` exactly N iterations run (the paper's fixed budget).
    fn budget_spent(&self, world: &World) -> bool {
        let n = world.planner.iterations;
        let m = world.planner.max_iterations.max(n);
        let done = self.iteration;
        if done >= m {
            return true;
        }
        if done < n {
            return false;
        }
        match self.first_iteration {
            Some(f) => done >= f.max(n) + refine_len(world),
            None => self.tree.len() == 1,
        }
    }

    /// True in the refinement phase: a solution exists and N iterations have run.
    fn refining(&self, world: &World) -> bool {
        self.first_iteration.is_some() && self.iteration >= world.planner.iterations
    }

    /// With a finish to reach ([`super::finish`]): the finishing connections from the
    /// tree's vertices to the goal point, the `k` with the least bound (the vertex's
    /// cost plus the connection's length at the least density, over L_min; ties by
    /// vertex), each walked free at the voxel spacing; with each, its vertex.
    pub fn finishing_candidates(&self, world: &World, k: usize) -> Vec<(VertexId, Vec<Arc>)> {
        let kmax = world.needle.kappa_max;
        let c = &world.cost;
        let spacing = world.fields.grid.spacing().min_element();
        let mut all: Vec<(f64, VertexId, Vec<Arc>)> = Vec::new();
        let mut chains = Vec::new();
        for v in 0..self.tree.pos.len() {
            let (p, h) = (self.tree.pos[v], self.tree.head[v]);
            world
                .finish
                .connections(p, h, world.goal_point, kmax, &mut chains);
            for ch in chains.drain(..) {
                let len: f64 = ch.iter().map(|a| a.length).sum();
                let lb = self.tree.cost[v] + (c.a1 + c.a2) * len / self.l_min;
                all.push((lb, v as VertexId, ch));
            }
        }
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        all.into_iter()
            .filter(|(_, _, ch)| {
                ch.iter()
                    .all(|a| super::map::walk_arc(world, a, spacing).is_some())
            })
            .take(k)
            .map(|(_, v, ch)| (v, ch))
            .collect()
    }

    /// The queries of a finishing connection from vertex `v`: each arc at its own arc
    /// length from the entry.
    pub fn finishing_queries(&self, v: VertexId, arcs: &[Arc]) -> Vec<EdgeQuery> {
        let mut s0 = self.tree.s[v as usize];
        arcs.iter()
            .map(|&arc| {
                let q = EdgeQuery {
                    arc,
                    s0,
                    l_min: self.l_min,
                };
                s0 += arc.length;
                q
            })
            .collect()
    }

    /// Takes the evaluated finishing connections (`evals` in the order of
    /// [`EntryPlanner::finishing_queries`] of each candidate): the cheapest clear one,
    /// joined to the tree's path to its vertex, becomes the RRT* path.
    pub fn take_finishing(
        &mut self,
        world: &World,
        cands: &[(VertexId, Vec<Arc>)],
        evals: &[EdgeEval],
    ) {
        let n_o = world.fields.classes();
        self.edges_evaluated += evals.len() as u64;
        let mut k = 0;
        let mut best: Option<PathResult> = None;
        for (v, ch) in cands {
            let rs = &evals[k..k + ch.len()];
            k += ch.len();
            if rs.iter().any(|r| r.collides || !r.cost.is_finite()) {
                continue;
            }
            let cost = self.tree.cost[*v as usize] + rs.iter().map(|r| r.cost).sum::<f64>();
            if best.as_ref().is_some_and(|b| b.cost <= cost) {
                continue;
            }
            let mut md = vec![f64::INFINITY; n_o];
            for r in rs {
                for (m, &d) in md.iter_mut().zip(&r.min_dist[..n_o]) {
                    *m = m.min(d as f64);
                }
            }
            let mut u = *v;
            while u != 0 {
                for (c, m) in md.iter_mut().enumerate() {
                    *m = m.min(self.tree.edge_min_dist[u as usize][c] as f64);
                }
                u = self.tree.parent[u as usize];
            }
            let mut arcs = self.tree.path_to(*v);
            arcs.extend_from_slice(ch);
            if world.finish.violation(&arcs).is_some() {
                continue;
            }
            best = Some(PathResult {
                method: Method::RrtStar,
                length: arcs.iter().map(|a| a.length).sum(),
                arcs,
                cost,
                min_dist: md,
            });
        }
        self.finished = best;
    }

    fn check_done(&mut self, world: &World) {
        if self.budget_spent(world) {
            self.phase = Phase::Done;
        }
    }

    /// A sample around the best path (refinement phase, D14): a uniform point of a
    /// uniformly chosen edge of the path, moved uniformly within a ball of radius
    /// `refine_tube_mm`; `None` (the iteration adds nothing) when that point is not free.
    fn sample_tube(&mut self, world: &World) -> Option<DVec3> {
        let g = self.best_goal_vertex()?;
        let mut chain = 0usize;
        let mut u = g;
        while u != 0 {
            chain += 1;
            u = self.tree.parent[u as usize];
        }
        let mut k = self.rng.random_range(0..chain.max(1));
        let mut v = g;
        while k > 0 {
            v = self.tree.parent[v as usize];
            k -= 1;
        }
        let e = self.tree.edge[v as usize];
        let p = e.point_at(self.rng.random::<f64>() * e.length);
        let r = world.planner.refine_tube_mm;
        loop {
            let d = DVec3::new(
                self.rng.random::<f64>() * 2.0 - 1.0,
                self.rng.random::<f64>() * 2.0 - 1.0,
                self.rng.random::<f64>() * 2.0 - 1.0,
            );
            if d.length_squared() <= 1.0 {
                let q = p + d * r;
                return world.is_free(q).then_some(q);
            }
        }
    }

    fn end_iteration(&mut self, world: &World) {
        self.iteration += 1;
        let best = self
            .best_goal_vertex()
            .map_or(f64::INFINITY, |v| self.tree.cost[v as usize]);
        if best.is_finite() && self.first_iteration.is_none() {
            self.first_iteration = Some(self.iteration);
        }
        self.best_cost_per_iteration.push(best);
        self.phase = Phase::Idle;
        // With a finish to reach, no vertex ends a path by itself: every FINISH_CHECK
        // iterations (and at N), until a first solution, the best finishing connections
        // are evaluated; a clear one makes its vertex a goal vertex (D14's first
        // solution, to within FINISH_CHECK iterations).
        let n = world.planner.iterations;
        if world.finish.active()
            && self.first_iteration.is_none()
            && (self.iteration % FINISH_CHECK == 0 || self.iteration == n)
            && self.tree.len() > 1
        {
            let cands = self.finishing_candidates(world, FINISH_CHECK_CANDIDATES);
            if !cands.is_empty() {
                for (v, ch) in &cands {
                    let qs = self.finishing_queries(*v, ch);
                    self.pending.extend(qs);
                }
                self.checking = cands;
                self.phase = Phase::AwaitFinish;
                return;
            }
        }
        self.check_done(world);
    }

    /// Takes the evaluations of the finishing check of [`EntryPlanner::end_iteration`].
    fn after_finish_check(&mut self, world: &World, results: &[EdgeEval]) {
        let cands = std::mem::take(&mut self.checking);
        let mut k = 0;
        for (v, ch) in &cands {
            let rs = &results[k..k + ch.len()];
            k += ch.len();
            if rs.iter().all(|r| !r.collides && r.cost.is_finite())
                && self.goal_rank[*v as usize] == u32::MAX
            {
                self.goal_rank[*v as usize] = self.goal_vertices.len() as u32;
                self.goal_vertices.push(*v);
                offer_goal(&mut self.best_goal, &self.tree.cost, &self.goal_rank, *v);
            }
        }
        if self.best_goal.is_some() && self.first_iteration.is_none() {
            self.first_iteration = Some(self.iteration);
        }
        self.phase = Phase::Idle;
        self.check_done(world);
    }

    /// SampleFree: a free voxel (or, with probability goal_bias, a goal voxel),
    /// jittered uniformly within the voxel. The voxel lists are in world order and the
    /// jitter runs along [`World::jitter_axes`], so the samples do not depend on how
    /// the volume is stored (D6).
    fn sample_free(&mut self, world: &World) -> DVec3 {
        let use_goal =
            world.planner.goal_bias > 0.0 && self.rng.random::<f64>() < world.planner.goal_bias;
        let list = if use_goal {
            &world.goal_voxels
        } else {
            world.free_voxels()
        };
        let idx = list[self.rng.random_range(0..list.len())] as usize;
        let g = &world.fields.grid;
        let centre = g.world(g.ijk(idx));
        let j = [
            self.rng.random::<f64>() - 0.5,
            self.rng.random::<f64>() - 0.5,
            self.rng.random::<f64>() - 0.5,
        ];
        let a = &world.jitter_axes;
        centre + a[0] * j[0] + a[1] * j[1] + a[2] * j[2]
    }

    /// NearestReachable: the vertex minimising eq. (5) among those whose Curve to `q`
    /// is ahead with κ ≤ κ_max (ties: the lowest index).
    fn nearest_reachable(&self, q: DVec3) -> Option<VertexId> {
        self.index
            .nearest_reachable(&self.eq5, q)
            .map(|v| v as VertexId)
    }

    fn start_iteration(&mut self, world: &World) {
        let bias = world.planner.refine_path_bias;
        let tube = self.refining(world) && bias > 0.0 && self.rng.random::<f64>() < bias;
        let q_rand = if tube {
            match self.sample_tube(world) {
                Some(q) => q,
                None => return self.end_iteration(world),
            }
        } else {
            self.sample_free(world)
        };
        let Some(nearest) = self.nearest_reachable(q_rand) else {
            return self.end_iteration(world);
        };
        let n = nearest as usize;
        let Some(full) = Arc::curve(self.tree.pos[n], self.tree.head[n], q_rand) else {
            return self.end_iteration(world);
        };
        // Steer: arc length η along Curve(q_nearest, q_rand), or q_rand if closer.
        let new_pos = if full.length > world.planner.eta {
            full.point_at(world.planner.eta)
        } else {
            q_rand
        };
        if !world.is_free(new_pos) {
            return self.end_iteration(world);
        }
        let Some(arc) = Arc::curve(self.tree.pos[n], self.tree.head[n], new_pos) else {
            return self.end_iteration(world);
        };
        if arc.kappa > world.needle.kappa_max || arc.length <= 0.0 {
            return self.end_iteration(world);
        }
        self.nearest = nearest;
        self.new_arc = arc;
        self.pending.push(EdgeQuery {
            arc,
            s0: self.tree.s[n],
            l_min: self.l_min,
        });
        self.phase = Phase::AwaitExtend;
    }

    /// Lower bound of an edge's cost: g ≥ 1, so c(E) ≥ (a1 + a2)·L / L_min.
    #[inline]
    fn cost_lb(&self, world: &World, length: f64) -> f64 {
        (world.cost.a1 + world.cost.a2) * length / self.l_min
    }

    fn after_extend(&mut self, world: &World, results: &[EdgeEval]) {
        let r = results[0];
        if r.collides {
            return self.end_iteration(world);
        }
        let nearest = self.nearest as usize;
        self.q_min = self.nearest;
        self.c_min = self.tree.cost[nearest] + r.cost;
        self.min_dist = r.min_dist;
        let new_pos = self.new_arc.end();
        // Near: r = min(γ (log n / n)^{1/3}, η), n = card(V) before q_new is added.
        let n = self.tree.len() as f64;
        let radius = (world.gamma * (n.ln() / n).cbrt()).min(world.planner.eta);
        let r2 = radius * radius;
        self.index.near(new_pos, r2, &mut self.near);
        self.parent_cands.clear();
        for i in 0..self.near.len() {
            let v = self.near[i];
            if v == self.nearest {
                continue;
            }
            let vu = v as usize;
            let Some(arc) = Arc::curve(self.tree.pos[vu], self.tree.head[vu], new_pos) else {
                continue;
            };
            if arc.kappa > world.needle.kappa_max {
                continue;
            }
            if self.tree.cost[vu] + self.cost_lb(world, arc.length) >= self.c_min {
                continue;
            }
            self.parent_cands.push((v, arc));
            self.pending.push(EdgeQuery {
                arc,
                s0: self.tree.s[vu],
                l_min: self.l_min,
            });
        }
        if self.pending.is_empty() {
            self.insert_new(world);
        } else {
            self.phase = Phase::AwaitParent;
        }
    }

    fn after_parent(&mut self, world: &World, results: &[EdgeEval]) {
        for (i, r) in results.iter().enumerate() {
            let (v, arc) = self.parent_cands[i];
            if r.collides {
                continue;
            }
            let c = self.tree.cost[v as usize] + r.cost;
            if c < self.c_min {
                self.q_min = v;
                self.c_min = c;
                self.new_arc = arc;
                self.min_dist = r.min_dist;
            }
        }
        self.insert_new(world);
    }

    fn insert_new(&mut self, world: &World) {
        // With a finish to reach, no vertex ends a path: the finishing connections do,
        // after the run ([`EntryPlanner::finishing_candidates`]).
        let in_goal = world.terminal_goal() && world.in_goal(self.new_arc.end());
        let id = self
            .tree
            .push(self.q_min, self.new_arc, self.c_min, self.min_dist, in_goal);
        self.stamp.push(0);
        self.slot.push(u32::MAX);
        self.goal_rank.push(u32::MAX);
        self.ancestor.push(0);
        self.index
            .insert(id, self.tree.pos[id as usize], self.tree.head[id as usize]);
        if in_goal {
            self.goal_rank[id as usize] = self.goal_vertices.len() as u32;
            self.goal_vertices.push(id);
            offer_goal(&mut self.best_goal, &self.tree.cost, &self.goal_rank, id);
        }
        self.new_id = id;
        let new_pos = self.tree.pos[id as usize];
        let new_head = self.tree.head[id as usize];
        let new_s = self.tree.s[id as usize];
        let new_cost = self.c_min;
        let kmax = world.needle.kappa_max;
        self.rw_items.clear();
        self.rw_ranges.clear();
        let near = std::mem::take(&mut self.near);
        // q_min and its ancestors would form a cycle.
        let mark = self.iteration as u32 + 1;
        let mut u = self.q_min;
        loop {
            self.ancestor[u as usize] = mark;
            if u == 0 {
                break;
            }
            u = self.tree.parent[u as usize];
        }
        for &v in &near {
            if self.ancestor[v as usize] == mark {
                continue;
            }
            let vu = v as usize;
            let Some(arc) = Arc::curve(new_pos, new_head, self.tree.pos[vu]) else {
                continue;
            };
            if arc.kappa > kmax {
                continue;
            }
            let lb_v = new_cost + self.cost_lb(world, arc.length);
            if lb_v >= self.tree.cost[vu] {
                continue;
            }
            let start = self.rw_items.len();
            self.rw_items.push(RewireItem {
                v,
                parent_item: u32::MAX,
                arc,
                head: arc.end_heading(),
                s: new_s + arc.length,
            });
            self.lbs.clear();
            self.lbs.push(lb_v);
            self.slot[vu] = start as u32;
            // The subtree below v in depth-first pre-order (every vertex after its
            // parent), walked only as far as the candidate stays admissible.
            self.stack.clear();
            self.stack.extend(self.tree.children[vu].iter().rev());
            let mut ok = true;
            while let Some(u) = self.stack.pop() {
                let uu = u as usize;
                let pu = self.tree.parent[uu] as usize;
                let pi = self.slot[pu] as usize;
                let pitem = self.rw_items[pi];
                let Some(a) = Arc::curve(self.tree.pos[pu], pitem.head, self.tree.pos[uu]) else {
                    ok = false;
                    break;
                };
                if a.kappa > kmax {
                    ok = false;
                    break;
                }
                let lb = self.lbs[pi - start] + self.cost_lb(world, a.length);
                if lb > self.tree.cost[uu] {
                    ok = false;
                    break;
                }
                self.slot[uu] = self.rw_items.len() as u32;
                self.lbs.push(lb);
                self.rw_items.push(RewireItem {
                    v: u,
                    parent_item: pi as u32,
                    arc: a,
                    head: a.end_heading(),
                    s: pitem.s + a.length,
                });
                self.stack.extend(self.tree.children[uu].iter().rev());
            }
            if ok {
                for it in &self.rw_items[start..] {
                    let parent_s = if it.parent_item == u32::MAX {
                        new_s
                    } else {
                        self.rw_items[it.parent_item as usize].s
                    };
                    self.pending.push(EdgeQuery {
                        arc: it.arc,
                        s0: parent_s,
                        l_min: self.l_min,
                    });
                }
                self.rw_ranges.push((start, self.rw_items.len()));
            } else {
                self.rw_items.truncate(start);
            }
        }
        self.near = near;
        if self.pending.is_empty() {
            self.end_iteration(world);
        } else {
            self.phase = Phase::AwaitRewire;
        }
    }

    fn after_rewire(&mut self, world: &World, results: &[EdgeEval]) {
        let stamp = self.iteration as u32 + 1;
        let new_cost = self.tree.cost[self.new_id as usize];
        for ci in 0..self.rw_ranges.len() {
            let (a, b) = self.rw_ranges[ci];
            let items = &self.rw_items[a..b];
            let res = &results[a..b];
            if items.iter().any(|it| self.stamp[it.v as usize] == stamp) {
                continue;
            }
            if res.iter().any(|r| r.collides) {
                continue;
            }
            self.rw_cost.clear();
            let mut ok = true;
            for (k, (it, r)) in items.iter().zip(res).enumerate() {
                let parent_cost = if it.parent_item == u32::MAX {
                    new_cost
                } else {
                    self.rw_cost[it.parent_item as usize - a]
                };
                let c = parent_cost + r.cost;
                let old = self.tree.cost[it.v as usize];
                if (k == 0 && c >= old) || c > old {
                    ok = false;
                    break;
                }
                self.rw_cost.push(c);
            }
            if !ok {
                continue;
            }
            let v0 = items[0].v;
            self.tree.reparent(v0, self.new_id);
            for (k, it) in items.iter().enumerate() {
                let u = it.v as usize;
                self.tree.head[u] = it.head;
                self.index.set_heading(it.v, it.head);
                self.tree.s[u] = it.s;
                self.tree.edge[u] = it.arc;
                self.tree.cost[u] = self.rw_cost[k];
                self.tree.edge_min_dist[u] = res[k].min_dist;
                self.stamp[u] = stamp;
                if self.goal_rank[u] != u32::MAX {
                    offer_goal(&mut self.best_goal, &self.tree.cost, &self.goal_rank, it.v);
                }
            }
        }
        self.end_iteration(world);
    }
}

/// Updates `best` after goal vertex `v` was added or got cheaper (costs only fall): the
/// cheapest goal vertex wins, the first in the goal list (`rank`) among equals.
fn offer_goal(best: &mut Option<VertexId>, cost: &[f64], rank: &[u32], v: VertexId) {
    let better = match *best {
        None => true,
        Some(b) => {
            let (cv, cb) = (cost[v as usize], cost[b as usize]);
            cv < cb || (cv == cb && rank[v as usize] < rank[b as usize])
        }
    };
    if better {
        *best = Some(v);
    }
}

/// With a finish to reach: iterations between two checks for a first solution.
const FINISH_CHECK: usize = 250;

/// Finishing connections evaluated per check.
const FINISH_CHECK_CANDIDATES: usize = 8;

/// Iterations of the refinement phase (D14): `refine_fraction · N`, rounded.
fn refine_len(world: &World) -> usize {
    (world.planner.refine_fraction * world.planner.iterations as f64).round() as usize
}

/// The eq. (5) terms of a world.
pub fn eq5(world: &World) -> Eq5 {
    Eq5 {
        inv_diag2: 1.0 / (world.diagonal * world.diagonal),
        w_d: world.planner.w_d,
        w_t: world.planner.w_theta,
        k2: world.needle.kappa_max * world.needle.kappa_max,
    }
}

/// Cell side (mm) of the planner's spatial index: twice the steering step η (the near
/// radius never exceeds η), at least one voxel. Measured on the real 2 mm STN case
/// (N = 10000): 2η ran about twice as fast as η and 4η no faster than 2η.
pub fn index_cell(world: &World) -> f64 {
    (2.0 * world.planner.eta).max(world.fields.grid.spacing().max_element())
}

/// NearestReachable as a linear scan (the reference of the planner's spatial index,
/// public for tests and benchmarks): the index `v` minimising eq. (5) among the
/// vertices `(pos[v], head[v])` whose Curve to `q` is ahead with κ ≤ κ_max (ties: the
/// lowest index). `head` holds unit tangents; the two slices have the same length.
pub fn nearest_reachable_scan(
    world: &World,
    pos: &[DVec3],
    head: &[DVec3],
    q: DVec3,
) -> Option<usize> {
    index::scan(&eq5(world), pos, head, q)
}
