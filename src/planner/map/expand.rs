//! The children of a pose in the map search ([`super::MapPlanner`]): the primitives
//! (straight and κ_max arcs in n directions), goal connections and finishing
//! connections, their estimates and (cell, heading bin) keys, queued lazily.

use glam::DVec3;

use super::node::{Node, State};
use super::{walk_arc, walk_arc_split, MapPlanner, MapShared};
use crate::cost::MAX_CLASSES;
use crate::field::FAR;
use crate::geometry::Arc;
use crate::planner::World;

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

impl MapPlanner {
    /// The floor and the estimate that orders the queue at a pose, divided by L_min:
    /// the field, and the field plus the turning term of [`CostToGo::at_pose`](super::CostToGo::at_pose) at radius
    /// 1/κ_max and the smallest density a1 + a2 (in the fallback pass,
    /// [`MapPlanner::plain`], the field alone).
    pub(super) fn estimates(
        &self,
        world: &World,
        shared: &MapShared,
        p: DVec3,
        head: DVec3,
    ) -> (f64, f64) {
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

    /// The (cell, heading bin) key of a pose at the current level.
    pub(super) fn key(&self, shared: &MapShared, p: DVec3, h: DVec3) -> u128 {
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
    pub(super) fn goal_gap(world: &World, shared: &MapShared, arc: &Arc) -> f64 {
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
    pub(super) fn push_child(&mut self, world: &World, shared: &MapShared, parent: u32, arc: Arc) {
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
    pub(super) fn push_link(
        &mut self,
        world: &World,
        shared: &MapShared,
        parent: u32,
        chain: u32,
        link: u8,
    ) {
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

    /// Expands a ready pose: its primitives and goal connections.
    pub(super) fn expand(&mut self, world: &World, shared: &MapShared, id: u32) {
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
    pub(super) fn expand_finishing(&mut self, world: &World, shared: &MapShared, id: u32) {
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
            world
                .finish
                .connections(q.pos, q.head, t, kmax, &mut chains);
            for ch in chains.drain(..) {
                let k = self.chains.len() as u32;
                self.chains.push(ch);
                self.push_link(world, shared, id, k, 0);
            }
        }
    }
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
