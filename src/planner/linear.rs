//! LinearPath (Alg. 1): the rigid straight needle `Line(q_init, goal point)`.

use glam::DVec3;

use super::World;
use crate::cost::EdgeQuery;
use crate::geometry::Arc;

/// The single edge of LinearPath from `entry` to the world's goal point.
pub fn query(world: &World, entry: DVec3) -> EdgeQuery {
    EdgeQuery {
        arc: Arc::line(entry, world.goal_point),
        s0: 0.0,
        l_min: world.l_min(entry),
    }
}
