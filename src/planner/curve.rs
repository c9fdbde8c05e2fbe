//! CurvePath (Alg. 1): one constant-curvature arc `Curve(q_init, goal point)`, kept
//! only when κ < κ_max (strict, as in Alg. 1) and the goal point is ahead. With a
//! finish to reach ([`super::finish`]) it is the arc followed by the final straight that
//! ends at the goal point ([`super::finish::arc_then_straight`]), or, when its heading
//! leaves the approach cone, the finishing connection that keeps the cone.

use glam::DVec3;

use super::World;
use crate::cost::EdgeQuery;
use crate::geometry::Arc;

/// The single edge of CurvePath, or `None` when the goal point is behind the heading
/// or the arc would bend too much.
pub fn query(world: &World, entry: DVec3, heading: DVec3) -> Option<EdgeQuery> {
    if world.finish.active() {
        return None;
    }
    let arc = Arc::curve(entry, heading, world.goal_point)?;
    (arc.kappa < world.needle.kappa_max).then(|| EdgeQuery {
        arc,
        s0: 0.0,
        l_min: world.l_min(entry),
    })
}

/// The edges of CurvePath, each at its arc length from the entry: [`query`]'s one edge,
/// or with a finish to reach the arc and the final straight that ends at the goal
/// point, the curvature below κ_max and the final heading in the approach cone; empty
/// when there is none.
pub fn queries(world: &World, entry: DVec3, heading: DVec3) -> Vec<EdgeQuery> {
    if !world.finish.active() {
        return query(world, entry, heading).into_iter().collect();
    }
    let Some(h) = heading.try_normalize() else {
        return Vec::new();
    };
    let kmax = world.needle.kappa_max;
    let f = &world.finish;
    let Some(arcs) = super::finish::arc_then_straight(entry, h, world.goal_point, f.straight, kmax)
        .filter(|c| c.iter().all(|a| a.kappa < kmax))
        .filter(|c| f.violation(c).is_none())
    else {
        return Vec::new();
    };
    let l_min = world.l_min(entry);
    let mut s0 = 0.0;
    arcs.into_iter()
        .map(|arc| {
            let q = EdgeQuery { arc, s0, l_min };
            s0 += arc.length;
            q
        })
        .collect()
}
