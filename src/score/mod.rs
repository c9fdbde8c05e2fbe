//! `needleplan score`: trajectories planned elsewhere (3D Slicer markups, CSV) scored
//! with needleplan's model, each beside needleplan's best path from the same entry.
//!
//! Per path (the given one and ours):
//! * length (mm);
//! * per obstacle class, the exact minimum distance to the class's voxel centres over
//!   the continuous path, the arc length and point where it occurs and the voxel
//!   centre it is closest to ([`clearance::path_clearance`]; closed form per site, so
//!   exact up to f64 rounding, not sampled);
//! * the cost of eq. 1–3 (D5) with the exact distance at every element point, the
//!   elements and L_min of the planner (so a given path and ours are costed alike);
//! * the largest curvature against κ_max: for a polyline the discrete (Menger)
//!   curvature of each three consecutive points, i.e. the circle through them; for our
//!   arcs their κ;
//! * whether its tip lies in the target region (nearest voxel a goal voxel), and
//!   whether it is clear (every class farther than r_c).
//!
//! Ours is Alg. 1 (line, arc, RRT*, MinimumCost) from the given path's first point,
//! with the given path's initial direction as the initial heading.

pub mod clearance;
pub mod input;
pub mod output;

use glam::DVec3;

use crate::cost::cpu::elements;
use crate::cost::EdgeQuery;
use crate::error::{Error, Result};
use crate::field::DistanceFields;
use crate::geometry::Arc;
use crate::planner::{self, Method, World};
use crate::scenario::Scenario;
use crate::volume::LabelVolume;

pub use clearance::{Closest, ExactClass, SitePart};
pub use input::{CoordinateSystem, Kind, Trajectory};

/// Largest g(d), for elements at or within r_c (the cap of the edge evaluators).
const G_MAX: f64 = 1.0e3;

/// The exact obstacle model of a single-label-volume scenario: one part per class, on
/// the volume's grid, with the class's EDT from `fields`.
pub fn classes_from_labels(
    scn: &Scenario,
    vol: &LabelVolume,
    fields: &DistanceFields,
) -> Result<Vec<ExactClass>> {
    if fields.grid != vol.grid || fields.classes() != scn.labels.obstacles.len() {
        return Err(Error::Input(
            "the distance fields do not belong to the label volume".into(),
        ));
    }
    Ok(scn
        .labels
        .obstacles
        .iter()
        .zip(&fields.fields)
        .map(|(c, d)| ExactClass {
            name: c.name.clone(),
            parts: vec![SitePart::new(
                vol.grid.clone(),
                vol.mask_of(&c.labels),
                d.clone(),
            )],
        })
        .collect())
}

/// The exact obstacle model of a world: per class one part, on the class's own grid
/// when `own` gives one (with the world's own-grid EDT), else on the working grid.
pub fn classes_of(
    scn: &Scenario,
    vol: &LabelVolume,
    world: &World,
    own: &[Option<crate::volume::compose::ClassGrid>],
) -> Result<Vec<ExactClass>> {
    if !world.has_own_grids() {
        return classes_from_labels(scn, vol, &world.fields);
    }
    Ok(scn
        .labels
        .obstacles
        .iter()
        .enumerate()
        .map(|(c, o)| {
            let part = match own.get(c).and_then(Option::as_ref) {
                Some(cg) => SitePart::new(
                    cg.grid.clone(),
                    cg.mask.clone(),
                    world.class_fields[c].fields[0].clone(),
                ),
                None => SitePart::new(
                    vol.grid.clone(),
                    vol.mask_of(&o.labels),
                    world.fields.fields[c].clone(),
                ),
            };
            ExactClass {
                name: o.name.clone(),
                parts: vec![part],
            }
        })
        .collect())
}

/// The scores of one path.
#[derive(Clone, Debug, PartialEq)]
pub struct PathScore {
    pub length_mm: f64,
    /// Per class (scenario order): where the path comes closest; `None` when the class
    /// has no voxels.
    pub clearance: Vec<Option<Closest>>,
    /// c = a1·f_L + a2·f_D (eq. 1–3) with exact element distances.
    pub cost: f64,
    pub f_l: f64,
    pub f_d: f64,
    /// Largest (discrete) curvature (1/mm).
    pub max_curvature: f64,
    pub within_kappa_max: bool,
    pub ends_in_target: bool,
    /// Every class farther than r_c along the whole path.
    pub clear: bool,
}

/// needleplan's best path from a trajectory's entry.
#[derive(Clone, Debug, PartialEq)]
pub struct OurPath {
    pub method: Method,
    pub arcs: Vec<Arc>,
    /// The planner's own cost of the path.
    pub planner_cost: f64,
    pub score: PathScore,
}

/// A scored trajectory and ours beside it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryScore {
    pub trajectory: Trajectory,
    pub given: PathScore,
    /// `None` when needleplan finds no feasible path from that entry.
    pub ours: Option<OurPath>,
    /// The initial heading our planner used (the given path's first direction).
    pub heading: DVec3,
}

/// Largest discrete curvature of a polyline: the curvature 2‖(b−a)×(c−a)‖ /
/// (‖b−a‖‖c−b‖‖c−a‖) of the circle through every three consecutive points.
pub fn polyline_curvature(points: &[DVec3]) -> f64 {
    points
        .windows(3)
        .map(|w| {
            let (a, b, c) = (w[0], w[1], w[2]);
            let den = (b - a).length() * (c - b).length() * (c - a).length();
            if den > 0.0 {
                2.0 * (b - a).cross(c - a).length() / den
            } else {
                f64::INFINITY
            }
        })
        .fold(0.0, f64::max)
}

/// Checks that every point of every trajectory lies in the working grid.
pub fn check_inside(world: &World, trajectories: &[Trajectory]) -> Result<()> {
    let g = &world.fields.grid;
    for t in trajectories {
        for (i, p) in t.points.iter().enumerate() {
            if world.voxel_index(*p).is_none() {
                return Err(Error::Input(format!(
                    "trajectory {:?}: point {} ({:.2}, {:.2}, {:.2}) mm RAS lies outside the volume ({}×{}×{} voxels)",
                    t.name, i + 1, p.x, p.y, p.z, g.dims[0], g.dims[1], g.dims[2]
                )));
            }
        }
    }
    Ok(())
}

/// Scores a path given as arcs (entry first) with curvature `max_curvature`.
pub fn score_arcs(
    world: &World,
    classes: &[ExactClass],
    arcs: &[Arc],
    max_curvature: f64,
) -> PathScore {
    let entry = arcs[0].start;
    let tip = arcs.last().expect("a path has arcs").end();
    let l_min = world.l_min(entry);
    let h = world.element_spacing;
    let (eps, r_c) = (world.cost.epsilon_d, world.cost.r_c);
    let n_o = classes.len() as f64;
    let mut s0 = 0.0;
    let mut sum_wg = 0.0;
    for a in arcs {
        let q = EdgeQuery { arc: *a, s0, l_min };
        for (s_local, w) in elements(&q, h) {
            let p = a.point_at(s_local);
            let mut gsum = 0.0;
            for c in classes {
                let d = c.distance_capped(p, eps);
                let den = d.min(eps) - r_c;
                gsum += if den > 0.0 {
                    ((eps - r_c) / den).min(G_MAX)
                } else {
                    G_MAX
                };
            }
            sum_wg += w * gsum / n_o;
        }
        s0 += a.length;
    }
    let clearance: Vec<Option<Closest>> = classes
        .iter()
        .map(|c| clearance::path_clearance(c, arcs))
        .collect();
    let f_l = s0 / l_min;
    let f_d = sum_wg / l_min;
    PathScore {
        length_mm: s0,
        clear: clearance.iter().all(|c| c.is_none_or(|c| c.distance > r_c)),
        clearance,
        cost: world.cost.a1 * f_l + world.cost.a2 * f_d,
        f_l,
        f_d,
        max_curvature,
        within_kappa_max: max_curvature <= world.needle.kappa_max,
        ends_in_target: world.in_goal(tip),
    }
}

/// Options of [`score`].
#[derive(Clone, Debug)]
pub struct ScoreOptions {
    /// Seed of our RRT* runs (trajectory i uses `sweep::entry_seed(seed, i, 0)`).
    pub seed: u64,
}

/// Scores every trajectory and plans ours from each entry (CPU evaluator).
pub fn score(
    world: &World,
    classes: &[ExactClass],
    trajectories: &[Trajectory],
    opts: &ScoreOptions,
) -> Result<Vec<TrajectoryScore>> {
    if classes.len() != world.fields.classes() {
        return Err(Error::Input(
            "the exact obstacle classes do not match the distance fields".into(),
        ));
    }
    check_inside(world, trajectories)?;
    let eval = planner::multigrid::evaluator(world)?;
    let mut out = Vec::with_capacity(trajectories.len());
    for t in trajectories {
        let arcs: Vec<Arc> = t.points.windows(2).map(|w| Arc::line(w[0], w[1])).collect();
        let given = score_arcs(world, classes, &arcs, polyline_curvature(&t.points));
        let entry = t.points[0];
        let heading = arcs[0].head;
        let seed = crate::sweep::entry_seed(opts.seed, entry, 0);
        // The sweep's own method from this pose (the map search by default, D17).
        let outcome = planner::plan_by_method(world, &*eval, &[(entry, heading, seed)], 1)?
            .pop()
            .expect("one outcome per entry");
        let ours = outcome.best_path().map(|p| {
            let kmax = p.arcs.iter().map(|a| a.kappa).fold(0.0, f64::max);
            OurPath {
                method: p.method,
                arcs: p.arcs.clone(),
                planner_cost: p.cost,
                score: score_arcs(world, classes, &p.arcs, kmax),
            }
        });
        out.push(TrajectoryScore {
            trajectory: t.clone(),
            given,
            ours,
            heading,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn menger_curvature_of_points_on_a_circle() {
        let r = 40.0;
        let pts: Vec<DVec3> = (0..10)
            .map(|i| {
                let a = i as f64 * 0.1;
                DVec3::new(r * a.cos(), r * a.sin(), 3.0)
            })
            .collect();
        assert!((polyline_curvature(&pts) - 1.0 / r).abs() < 1e-12);
        let line = [DVec3::ZERO, DVec3::X, DVec3::X * 2.5];
        assert_eq!(polyline_curvature(&line), 0.0);
        assert_eq!(polyline_curvature(&line[..2]), 0.0);
    }
}
