//! CurvePath (Alg. 1): one constant-curvature arc `Curve(q_init, goal point)`, kept
//! only when κ < κ_max (strict, as in Alg. 1) and the goal point is ahead.

use glam::DVec3;

use super::World;
use crate::cost::EdgeQuery;
use crate::geometry::Arc;

/// The single edge of CurvePath, or `None` when the goal point is behind the heading
/// or the arc would bend too much.
pub fn query(world: &World, entry: DVec3, heading: DVec3) -> Option<EdgeQuery> {
    let arc = Arc::curve(entry, heading, world.goal_point)?;
    (arc.kappa < world.needle.kappa_max).then(|| EdgeQuery {
        arc,
        s0: 0.0,
        l_min: world.l_min(entry),
    })
}
