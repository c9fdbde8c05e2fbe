//! The map search's poses and queue items ([`super::MapPlanner`]): a node per queued
//! pose, the order of the two queues, the (cell, heading bin) table.

use std::cmp::Ordering;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use glam::DVec3;

use crate::cost::MAX_CLASSES;
use crate::geometry::Arc;

/// A fast, deterministic hasher for the packed (cell, heading bin) keys.
#[derive(Default)]
pub(super) struct MulHasher(u64);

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

pub(super) type KeyMap = HashMap<u128, f64, BuildHasherDefault<MulHasher>>;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum State {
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
pub(super) struct Node {
    pub(super) parent: u32,
    /// The edge from the parent (the root holds a zero-length arc).
    pub(super) arc: Arc,
    pub(super) pos: DVec3,
    pub(super) head: DVec3,
    /// Arc length from the entry (mm).
    pub(super) s: f64,
    /// Cost from the entry (exact once evaluated; the parent's before).
    pub(super) g: f64,
    pub(super) key: u128,
    pub(super) goal: bool,
    pub(super) state: State,
    /// Times the node was queued; its live queue items carry this count.
    pub(super) gen: u32,
    /// In the queue (pushed and not popped since).
    pub(super) queued: bool,
    pub(super) min_dist: [f32; MAX_CLASSES],
    /// A link of a finishing connection ([`crate::planner::finish`]): its chain in
    /// `MapPlanner::chains` and the arc's place in it (`u32::MAX`: a primitive).
    pub(super) chain: u32,
    pub(super) link: u8,
}

/// A queue item: smaller `f` first, then the earlier node. The order compares `f`
/// rounded to 1e-9 (`rank`), so that values equal but for the last bits of floating
/// point (an anatomy stored flipped interpolates with other rounding) tie, and the tie
/// goes to the earlier child, whose order does not depend on the storage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Item {
    pub(super) f: f64,
    pub(super) rank: u64,
    pub(super) id: u32,
    /// The node's push count when queued: an item of an older push is stale.
    pub(super) gen: u32,
}

impl Item {
    pub(super) fn new(f: f64, id: u32, gen: u32) -> Item {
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
