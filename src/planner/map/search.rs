//! The per-entry primitive search of the map search (D17, [`super`]'s module docs,
//! items 2 and 3): the planner's state, its start and restart, the loop that proposes
//! a batch of edges and takes their evaluations, the ending rules and the outcome. How
//! a pose's children are made and queued is in `expand.rs` beside it.

use std::collections::BinaryHeap;

use glam::DVec3;

use super::node::{Item, KeyMap, Node, State};
use super::{MapOutcome, MapShared, SearchEnd};
use crate::cost::{EdgeEval, EdgeQuery, MAX_CLASSES};
use crate::field::FAR;
use crate::geometry::Arc;
use crate::planner::{FailureEvidence, Method, PathResult, World};

/// The per-entry primitive search (module docs), steppable so that many entries run in
/// lockstep: [`MapPlanner::propose`] gathers a batch of edges, [`MapPlanner::accept`]
/// takes their evaluations.
#[derive(Debug)]
pub struct MapPlanner {
    pub(super) entry: DVec3,
    pub(super) heading: DVec3,
    pub(super) l_min: f64,
    pub(super) level: u32,
    pub(super) nodes: Vec<Node>,
    /// The open poses, ordered by the pose estimate (cost so far + edge bound + the
    /// field with its turning term).
    pub(super) heap: BinaryHeap<Item>,
    /// The same poses ordered by the position-only value (cost so far + edge bound +
    /// the field): the floor that *settled* and pruning compare the best cost with
    /// (items of popped or re-queued poses are skipped).
    pub(super) floor: BinaryHeap<Item>,
    /// Cheapest evaluated cost per (cell, heading bin).
    pub(super) best_key: KeyMap,
    /// The cheapest solution node and its cost.
    pub(super) best: Option<(u32, f64)>,
    pub(super) pending: Vec<u32>,
    pub(super) edges: u64,
    pub(super) expansions: u64,
    pub(super) end: Option<SearchEnd>,
    /// The estimate at the root (cost units).
    pub(super) h_root: f64,
    /// Edges evaluated when the current level started.
    pub(super) level_start: u64,
    /// Edges evaluated when the best cost last fell by more than the tolerance.
    pub(super) settled_from: u64,
    /// Scratch: goal connection candidates (length, point index).
    pub(super) conn: Vec<(f64, usize)>,
    /// The finishing connections queued so far (their links are nodes).
    pub(super) chains: Vec<Vec<Arc>>,
    /// The fallback pass: ordered by the position-only field (no turning term).
    pub(super) plain: bool,
    /// The edge budget and the finest level of this search (the fallback pass: a
    /// third of the budget, at the first level only).
    pub(super) max_edges: u64,
    pub(super) max_level: u32,
    /// [`MapParams::floor_turning`](super::MapParams::floor_turning).
    pub(super) floor_turning: f64,
    /// Weight of the turning term in the queue's order (1; one of [`SECOND_LOOKS`](super::SECOND_LOOKS)'s
    /// in a second look). Settling and pruning never see it.
    pub(super) turn: f64,
    /// Factor on the primitive length ℓ of every level (1; one of [`SECOND_LOOKS`](super::SECOND_LOOKS)'s
    /// in a second look).
    pub(super) step_scale: f64,
    /// A cost already reached from this pose by another search (a second look's
    /// incumbent; infinite otherwise): it prunes, caps and settles like a best path (the
    /// no-gain window, counted from the start, is then the widest:
    /// `settle_edges × settle_growth`), and a path is kept only below it.
    pub(super) bound: f64,
}

/// Which search a planner runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Pass {
    /// The pose estimate's order, every level, the whole budget.
    First,
    /// The position-only field's order (the fallback pass of [`search_lockstep`](super::search_lockstep)).
    Fallback,
    /// [`search_second_look`](super::search_second_look) below cost `bound`, with the turning term weighted `turn`
    /// and primitives of `step` × ℓ.
    SecondLook { bound: f64, turn: f64, step: f64 },
}

impl MapPlanner {
    /// A planner for `entry` with start `heading` (a zero heading points at the goal).
    pub fn new(world: &World, shared: &MapShared, entry: DVec3, heading: DVec3) -> MapPlanner {
        MapPlanner::new_with(world, shared, entry, heading, false)
    }

    /// [`MapPlanner::new`], ordered by the position-only field when `plain` (the
    /// fallback pass of [`search_lockstep`](super::search_lockstep)).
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

    /// A planner for one of the passes of [`search_lockstep`](super::search_lockstep) and
    /// [`search_second_look`](super::search_second_look).
    pub(super) fn for_pass(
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

    /// The cost a new path must beat: the best path's, or the bound when lower.
    pub(super) fn incumbent(&self) -> Option<f64> {
        let b = self.best.map_or(self.bound, |(_, b)| b.min(self.bound));
        b.is_finite().then_some(b)
    }

    pub(super) fn step(&self, shared: &MapShared) -> f64 {
        self.step_scale * shared.params.step_mm / f64::from(1u32 << self.level)
    }

    /// Starts (or restarts, one level finer) from the root.
    pub(super) fn restart(&mut self, world: &World, shared: &MapShared) {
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

    /// Queues node `id` on `f` (order) and `f0` (floor).
    pub(super) fn enqueue(&mut self, id: u32, f: f64, f0: f64) {
        // `f − f0` is the turning term times `turn`; the floor counts it unweighted.
        let floor = f0 + self.floor_turning * (f - f0) / self.turn;
        let n = &mut self.nodes[id as usize];
        n.gen += 1;
        n.queued = true;
        self.heap.push(Item::new(f, id, n.gen));
        self.floor.push(Item::new(floor, id, n.gen));
    }

    /// The smallest floor value still queued (stale items dropped).
    pub(super) fn floor_min(&mut self) -> Option<f64> {
        while let Some(t) = self.floor.peek() {
            let n = &self.nodes[t.id as usize];
            if n.gen == t.gen && n.queued {
                return Some(t.f);
            }
            self.floor.pop();
        }
        None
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
    pub(super) fn failure_evidence(&self, world: &World) -> FailureEvidence {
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
        let (closest_goal_mm, tree_extent_mm) = crate::planner::approach(world, self.entry, &clear);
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
