//! How a path must end: at a target point (within a tolerance), with its last
//! millimetres one straight segment, with its final heading inside an approach cone
//! (`[target]` of the scenario: `point`, `point_acpc`, `final_straight_mm`,
//! `approach`; [`crate::scenario::clinical`]).
//!
//! Without these keys a path ends where it first enters the goal region (today's rule,
//! [`Finish::terminal`]). With any of them, entering the region ends nothing: every
//! method ends its path by a *finishing connection* ([`Finish::connections`]) from a
//! pose to an aim point t (the target point, or for a region one of its points): the
//! arc-then-straight of length L whose straight ends exactly at t (closed form below),
//! and, when its final heading leaves the cone, G1 biarcs to the poses
//! (t − L·u, u) for u on the cone's axis and on its rim nearest the heading, each
//! followed by the straight. The final straight is always the path's last arc, of
//! length L exactly (when L > 0).
//!
//! *Arc then straight.* In the plane of the heading h and the chord c = t − p, with
//! a = c·h and b = ‖c − a·h‖: a circle of radius r tangent to h at p, whose tangent
//! from its point at angle φ reaches t after exactly L, satisfies
//! a² + (b − r)² = r² + L², so r = (a² + b² − L²)/(2b), and
//! (sin φ, cos φ) = (r·a + L(b − r), L·a − r(b − r)) / (r² + L²).

use glam::DVec3;

use crate::error::{Error, Result};
use crate::geometry::{biarc, Arc};
use crate::scenario::clinical::DEFAULT_TOLERANCE_MM;
use crate::scenario::Scenario;

/// The cone of allowed final headings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cone {
    /// Unit axis (from the entry side toward the target).
    pub axis: DVec3,
    pub max_angle_deg: f64,
    cos_max: f64,
}

impl Cone {
    pub fn new(axis: DVec3, max_angle_deg: f64) -> Cone {
        Cone {
            axis: axis.normalize(),
            max_angle_deg,
            // A hair of slack for rounding: the rim's own directions are inside.
            cos_max: max_angle_deg.to_radians().cos() - 1e-12,
        }
    }

    /// True when unit `u` lies inside the cone.
    pub fn contains(&self, u: DVec3) -> bool {
        u.dot(self.axis) >= self.cos_max
    }

    /// The angle (degrees) between unit `u` and the axis.
    pub fn angle_deg(&self, u: DVec3) -> f64 {
        u.dot(self.axis).clamp(-1.0, 1.0).acos().to_degrees()
    }

    /// The direction of the cone nearest unit `u`: `u` itself inside, else on the rim
    /// in the plane of the axis and `u` (the axis when `u` is parallel to it).
    pub fn nearest(&self, u: DVec3) -> DVec3 {
        if self.contains(u) {
            return u;
        }
        let perp = u - u.dot(self.axis) * self.axis;
        match perp.try_normalize() {
            Some(n) => {
                let a = self.max_angle_deg.to_radians();
                (a.cos() * self.axis + a.sin() * n).normalize()
            }
            None => self.axis,
        }
    }
}

/// A free approach also tries the biarc along the chord when the direct connection's
/// final heading is more than this cosine (≈ 2°) off the chord.
const CHORD_COS: f64 = 0.999_390_827;

/// How a world's paths must end (module docs).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Finish {
    /// The target point (world mm); `None`: the goal region.
    pub point: Option<DVec3>,
    /// How far the tip may end from the point (mm).
    pub tolerance: f64,
    /// Length L of the final straight segment (mm; 0: none).
    pub straight: f64,
    pub cone: Option<Cone>,
}

impl Finish {
    /// The finish of a scenario's `[target]`.
    pub fn of(scn: &Scenario) -> Result<Finish> {
        let t = &scn.target;
        Ok(Finish {
            point: scn.target_point()?,
            tolerance: t.tolerance_mm.unwrap_or(DEFAULT_TOLERANCE_MM),
            straight: t.final_straight_mm,
            cone: t
                .approach
                .map(|a| Cone::new(DVec3::from_array(a.direction), a.max_angle_deg)),
        })
    }

    /// True when a path ends where it first enters the goal region (no key of this
    /// module set).
    pub fn terminal(&self) -> bool {
        self.point.is_none() && self.straight == 0.0 && self.cone.is_none()
    }

    /// True when some key of this module is set.
    pub fn active(&self) -> bool {
        !self.terminal()
    }

    /// The finishing connections from pose (`p`, unit `h`) to aim point `t` with
    /// curvature at most `kmax` (module docs), into `out` (cleared first): each a chain
    /// of arcs that starts at `p` along `h` and ends at `t` (its last arc the final
    /// straight when L > 0), its final heading in the cone. At most three.
    pub fn connections(&self, p: DVec3, h: DVec3, t: DVec3, kmax: f64, out: &mut Vec<Vec<Arc>>) {
        out.clear();
        let l = self.straight;
        let direct = arc_then_straight(p, h, t, l, kmax);
        let mut heading = None;
        let chord = (t - p).try_normalize();
        if let Some(chain) = direct {
            let u = chain.last().expect("a chain has an arc").end_heading();
            if self.cone.is_none_or(|c| c.contains(u)) {
                // With a free approach, also the biarc that arrives along the chord
                // (a gentler final heading), unless the direct one nearly does.
                let along = chord.filter(|c| self.cone.is_none() && c.dot(u) < CHORD_COS);
                out.push(chain);
                if let Some(c) = along {
                    self.push_biarc(p, h, t, c, kmax, out);
                }
                return;
            }
            heading = Some(u);
        }
        let Some(cone) = self.cone else {
            // Too tight for one arc: the biarc that arrives along the chord.
            if let Some(c) = chord {
                self.push_biarc(p, h, t, c, kmax, out);
            }
            return;
        };
        // Biarcs to the cone's poses: the rim nearest the direct heading (or the chord's
        // direction when there is no direct connection), then the axis.
        let u0 = heading
            .or_else(|| (t - p).try_normalize())
            .unwrap_or(cone.axis);
        let mut targets = vec![cone.nearest(u0)];
        if (targets[0] - cone.axis).length() > 1e-9 {
            targets.push(cone.axis);
        }
        for u in targets {
            self.push_biarc(p, h, t, u, kmax, out);
        }
    }

    /// The biarc from (`p`, `h`) to the pose (t − L·u, u), then the final straight,
    /// into `out` when it exists within `kmax`.
    fn push_biarc(
        &self,
        p: DVec3,
        h: DVec3,
        t: DVec3,
        u: DVec3,
        kmax: f64,
        out: &mut Vec<Vec<Arc>>,
    ) {
        out.extend(self.biarc_to(p, h, t, u, kmax));
    }

    /// The biarc from (`p`, `h`) to the pose (t − L·u, u), then the final straight
    /// (with L = 0, the biarc to (t, u)); `None` when no biarc within `kmax` exists.
    pub fn biarc_to(&self, p: DVec3, h: DVec3, t: DVec3, u: DVec3, kmax: f64) -> Option<Vec<Arc>> {
        let l = self.straight;
        let q = t - l * u;
        if (q - p).length() < 1e-6 {
            // Already at the pose: the straight alone, if the heading fits.
            return (l > 0.0 && h.dot(u) > 1.0 - 1e-12).then(|| vec![Arc::line(p, t)]);
        }
        let (a1, a2) = biarc(p, h, q, u, kmax)?;
        let mut chain: Vec<Arc> = [a1, a2].into_iter().filter(|a| a.length > 0.0).collect();
        if l > 0.0 {
            chain.push(Arc::line(a2.end(), t));
        }
        Some(chain)
    }

    /// Checks a path's end against the finish: the tip within the tolerance of the
    /// point, the last L mm one straight arc, the final heading in the cone. `None`
    /// when it holds, else what fails.
    pub fn violation(&self, arcs: &[Arc]) -> Option<String> {
        let last = arcs.last()?;
        let tip = last.end();
        if let Some(t) = self.point {
            let e = (tip - t).length();
            if e > self.tolerance + 1e-9 {
                return Some(format!("the tip ends {e:.3} mm from the target point"));
            }
        }
        if self.straight > 0.0 && !(last.is_straight() && last.length >= self.straight - 1e-6) {
            return Some(format!(
                "the last {} mm are not one straight segment",
                self.straight
            ));
        }
        if let Some(c) = self.cone {
            let u = last.end_heading();
            if !c.contains(u) {
                return Some(format!(
                    "the final heading is {:.3}° off the approach direction",
                    c.angle_deg(u)
                ));
            }
        }
        None
    }

    /// An error when the target point cannot be reached by any needle: outside the
    /// volume, or within r_c of an obstacle voxel centre, or outside free space.
    pub fn check_point(&self, world: &super::World) -> Result<()> {
        let Some(t) = self.point else { return Ok(()) };
        let at = format!("({:.2}, {:.2}, {:.2}) mm", t.x, t.y, t.z);
        if world.voxel_index(t).is_none() {
            return Err(Error::Input(format!(
                "the target point {at} lies outside the volume"
            )));
        }
        if !world.is_free(t) {
            return Err(Error::Input(format!(
                "the target point {at} lies outside the brain or inside an obstacle"
            )));
        }
        if let Some(d) = world.obstacle_within(t, world.cost.r_c) {
            return Err(Error::Input(format!(
                "the target point {at} lies {d:.2} mm from an obstacle voxel centre, within r_c = {} mm",
                world.cost.r_c
            )));
        }
        Ok(())
    }
}

/// How a path ends, measured for the results table (`planner::finish` module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndMeasure {
    /// Distance (mm) from the tip to the target point (`None` for a region goal).
    pub tip_error_mm: Option<f64>,
    /// The final heading (unit).
    pub final_heading: DVec3,
    /// Angle (degrees) of the final heading to the approach direction, or without a cone
    /// to the straight line from the entry to the goal point.
    pub approach_angle_deg: f64,
    /// Length (mm) of the path's trailing straight run (collinear straight arcs).
    pub final_straight_mm: f64,
    /// Length (mm) of the final L mm that lies in the target label (nearest voxel,
    /// every 0.05 mm); `None` without a final straight.
    pub in_target_mm: Option<f64>,
}

/// Spacing (mm) of the `in_target_mm` samples.
const IN_TARGET_STEP_MM: f64 = 0.05;

impl Finish {
    /// The end of the path `arcs` from `entry` in `world` ([`EndMeasure`]).
    pub fn measure(&self, world: &super::World, entry: DVec3, arcs: &[Arc]) -> Option<EndMeasure> {
        let last = arcs.last()?;
        let tip = last.end();
        let u = last.end_heading();
        let approach_angle_deg = match self.cone {
            Some(c) => c.angle_deg(u),
            None => {
                let d = (world.goal_point - entry).try_normalize().unwrap_or(u);
                u.dot(d).clamp(-1.0, 1.0).acos().to_degrees()
            }
        };
        let mut run = 0.0;
        for a in arcs.iter().rev() {
            if !a.is_straight() || a.head.dot(u) < 1.0 - 1e-12 {
                break;
            }
            run += a.length;
        }
        let in_target_mm = (self.straight > 0.0).then(|| {
            let region = world.target_region();
            let l = self.straight.min(run);
            let n = (l / IN_TARGET_STEP_MM).ceil().max(1.0) as usize;
            let ds = l / n as f64;
            (0..n)
                .filter(|&k| {
                    let p = tip - u * ((k as f64 + 0.5) * ds);
                    world.voxel_index(p).is_some_and(|i| region[i])
                })
                .count() as f64
                * ds
        });
        Some(EndMeasure {
            tip_error_mm: self.point.map(|t| (tip - t).length()),
            final_heading: u,
            approach_angle_deg,
            final_straight_mm: run,
            in_target_mm,
        })
    }
}

/// The goal voxels of a point target, for the cost-to-go field and RRT*'s goal bias:
/// the free voxel centres c from which a straight segment to the target point could be
/// the final straight (‖t − c‖ within half a voxel diagonal of L, the direction within
/// the cone plus the angle half a voxel subtends, every element point of the segment
/// farther than r_c from every obstacle voxel centre), each with that segment's estimated cost
/// (mm, the cost-to-go's units). With L = 0: the free centres within the tolerance (or
/// half a voxel diagonal) of the point, at their distance's cost. Sorted by voxel index.
pub(crate) fn point_goal_seeds(
    world: &super::World,
    t: DVec3,
    f: &Finish,
) -> Result<Vec<(u32, f32)>> {
    let g = &world.fields.grid;
    let sp = g.spacing();
    let half = 0.5 * sp.length();
    let c = &world.cost;
    let n_o = world.fields.classes() as f64;
    // Density a1 + a2·ḡ at the voxel nearest `p` (None: closed, as in the field).
    let density = |p: DVec3| -> Option<f64> {
        let i = world.voxel_index(p)?;
        if !world.free[i] {
            return None;
        }
        let mut sum = 0.0;
        for fl in &world.fields.fields {
            let d = fl[i] as f64;
            if d <= c.r_c - half {
                return None;
            }
            let den = d.max(c.r_c + 0.1).min(c.epsilon_d) - c.r_c;
            sum += (c.epsilon_d - c.r_c) / den;
        }
        Some(c.a1 + c.a2 * sum / n_o)
    };
    let segment = |from: DVec3| -> Option<f64> {
        let len = (t - from).length();
        let n = (len / world.element_spacing.max(1e-3)).ceil().max(1.0) as usize;
        let ds = len / n as f64;
        let mut sum = 0.0;
        for k in 0..=n {
            let w = if k == 0 || k == n { 0.5 } else { 1.0 };
            let p = from + (t - from) * (k as f64 / n as f64);
            // The straight must clear every obstacle voxel centre by r_c (exactly, at
            // its element points): a seed whose straight cannot would lure the search.
            if world.obstacle_within(p, c.r_c).is_some() {
                return None;
            }
            sum += w * density(p)? * ds;
        }
        Some(sum)
    };
    let l = f.straight;
    let reach = if l > 0.0 {
        l + half
    } else {
        f.tolerance.max(half)
    };
    let v = g.voxel_from_world().transform_point3(t);
    let mut lo = [0usize; 3];
    let mut hi = [0usize; 3];
    for a in 0..3 {
        let r = reach / sp[a] + 1.0;
        lo[a] = (v[a] - r).floor().max(0.0) as usize;
        hi[a] = ((v[a] + r).ceil().max(0.0) as usize).min(g.dims[a] - 1);
    }
    let slack = if l > 0.0 {
        (half / l).min(1.0).asin().to_degrees()
    } else {
        0.0
    };
    let mut out = Vec::new();
    for k in lo[2]..=hi[2] {
        for j in lo[1]..=hi[1] {
            for i in lo[0]..=hi[0] {
                let idx = g.index(i, j, k);
                if !world.free[idx] {
                    continue;
                }
                let p = g.world([i, j, k]);
                let d = (t - p).length();
                let ok = if l > 0.0 {
                    (d - l).abs() <= half
                        && f.cone.is_none_or(|cn| {
                            d > 0.0 && cn.angle_deg((t - p) / d) <= cn.max_angle_deg + slack
                        })
                } else {
                    d <= reach
                };
                if !ok {
                    continue;
                }
                let v = if l > 0.0 {
                    segment(p)
                } else {
                    density(p).map(|r| r * d)
                };
                if let Some(v) = v {
                    out.push((idx as u32, v as f32));
                }
            }
        }
    }
    // The voxel of the pose on the cone's axis (L > 0) or of the point itself (L = 0),
    // when the rules above left it out.
    let anchor = match (l > 0.0, f.cone) {
        (true, Some(cn)) => Some(t - l * cn.axis),
        (false, _) => Some(t),
        _ => None,
    };
    if let Some(a) = anchor {
        if let Some(idx) = world.voxel_index(a) {
            if world.free[idx] && !out.iter().any(|&(i, _)| i as usize == idx) {
                let p = g.world(g.ijk(idx));
                let v = if l > 0.0 {
                    segment(p)
                } else {
                    density(p).map(|r| r * (t - p).length())
                };
                if let Some(v) = v {
                    out.push((idx as u32, v as f32));
                }
            }
        }
    }
    out.sort_by_key(|s| s.0);
    if out.is_empty() {
        return Err(Error::Input(if l > 0.0 {
            format!(
                "no clear straight segment of {l} mm ends at the target point{}",
                if f.cone.is_some() {
                    " within the approach cone"
                } else {
                    ""
                }
            )
        } else {
            "the target point has no open voxel around it".into()
        }));
    }
    Ok(out)
}

/// The arc-then-straight from pose (`p`, unit `h`) whose straight of length `l` ends
/// exactly at `t` (module docs), its curvature at most `kmax`: the arc (left out when
/// of zero length) and the straight (left out when `l` = 0). `None` when none exists
/// (t within `l` of p, behind a full turn, or the circle too tight).
pub fn arc_then_straight(p: DVec3, h: DVec3, t: DVec3, l: f64, kmax: f64) -> Option<Vec<Arc>> {
    if l <= 0.0 {
        return Arc::curve(p, h, t)
            .filter(|a| a.kappa <= kmax)
            .map(|a| vec![a]);
    }
    let c = t - p;
    let a = c.dot(h);
    let w = c - a * h;
    let b = w.length();
    let c2 = c.length_squared();
    if c2 <= l * l * (1.0 + 1e-12) {
        return None;
    }
    if b <= 1e-9 * c2.sqrt() {
        // On the heading line: straight, if ahead.
        if a <= l {
            return None;
        }
        let q = p + (a - l) * h;
        return Some(vec![Arc::line(p, q), Arc::line(q, t)]);
    }
    let r = (c2 - l * l) / (2.0 * b);
    if 1.0 / r > kmax {
        return None;
    }
    let n = w / b;
    let den = r * r + l * l;
    let sin = (r * a + l * (b - r)) / den;
    let cos = (l * a - r * (b - r)) / den;
    let phi = sin.atan2(cos);
    if !(phi > 0.0) || phi >= std::f64::consts::PI {
        // Turning back (φ ≤ 0 would be the circle's far side; more than π is no use).
        return None;
    }
    let arc = Arc {
        start: p,
        head: h,
        kappa: 1.0 / r,
        length: r * phi,
        normal: n,
    };
    let q = arc.end();
    let line = Arc::line(q, t);
    if line.head.dot(arc.end_heading()) < 1.0 - 1e-9 {
        return None;
    }
    Some(vec![arc, line])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn arc_then_straight_ends_at_the_point_along_its_straight() {
        let mut s = 7u64;
        let mut found = 0;
        for _ in 0..4000 {
            let p = DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 20.0;
            let h = DVec3::new(lcg(&mut s) - 0.5, lcg(&mut s) - 0.5, lcg(&mut s) - 0.5).normalize();
            let t = p + DVec3::new(lcg(&mut s) - 0.5, lcg(&mut s) - 0.5, lcg(&mut s) - 0.2) * 120.0;
            let l = 10.0 * lcg(&mut s);
            let kmax = 0.016;
            let Some(ch) = arc_then_straight(p, h, t, l, kmax) else {
                continue;
            };
            found += 1;
            assert!((ch[0].start - p).length() < 1e-12);
            assert!(ch[0].head.dot(h) > 1.0 - 1e-12);
            let last = ch.last().unwrap();
            assert!(
                (last.end() - t).length() < 1e-9,
                "{}",
                (last.end() - t).length()
            );
            if l > 0.0 {
                assert!(last.is_straight());
                assert!((last.length - l).abs() < 1e-9, "{} {l}", last.length);
            }
            for w in ch.windows(2) {
                assert!((w[0].end() - w[1].start).length() < 1e-9);
                assert!(w[0].end_heading().dot(w[1].head) > 1.0 - 1e-9);
            }
            assert!(ch.iter().all(|a| a.kappa <= kmax));
        }
        assert!(found > 200, "{found}");
    }

    #[test]
    fn connections_respect_the_cone() {
        let mut s = 11u64;
        let cone = Cone::new(DVec3::new(0.226, -0.487, -0.843), 20.0);
        let f = Finish {
            point: Some(DVec3::ZERO),
            tolerance: 1.0,
            straight: 10.0,
            cone: Some(cone),
        };
        let mut out = Vec::new();
        let mut n = 0;
        for _ in 0..3000 {
            let p = -cone.axis * 70.0
                + DVec3::new(lcg(&mut s) - 0.5, lcg(&mut s) - 0.5, lcg(&mut s) - 0.5) * 60.0;
            let h = (-p
                + DVec3::new(lcg(&mut s) - 0.5, lcg(&mut s) - 0.5, lcg(&mut s) - 0.5) * 40.0)
                .normalize();
            f.connections(p, h, DVec3::ZERO, 0.016, &mut out);
            for ch in &out {
                n += 1;
                assert_eq!(f.violation(ch), None);
                assert!(ch.iter().all(|a| a.kappa <= 0.016 + 1e-12));
                assert!((ch[0].start - p).length() < 1e-12 && ch[0].head.dot(h) > 1.0 - 1e-9);
                for w in ch.windows(2) {
                    assert!((w[0].end() - w[1].start).length() < 1e-7);
                    assert!(w[0].end_heading().dot(w[1].head) > 1.0 - 1e-7);
                }
            }
        }
        assert!(n > 300, "{n}");
    }
}
