//! Exact clearance (D2) of points and whole paths: the distance from a point, a straight
//! segment or a circular arc to the nearest obstacle voxel centre of a class, and where
//! the minimum of a path occurs.
//!
//! A class is a set of [`SitePart`]s: the obstacle voxel centres of one mask on its own
//! grid, with that grid's exact EDT. The EDT only bounds the search (distance is
//! 1-Lipschitz, so `d(x) ≤ d(v) + ‖x − v‖` for the voxel centre `v` nearest to `x`);
//! every returned distance is a minimum over the actual voxel centres inside a box that
//! surely holds the nearest one, so it is the exact distance for the voxel-centre model
//! (up to f64 rounding).
//!
//! Paths: the distance from a site to a segment or an arc has a closed form (the
//! nearest point of a circle to a point lies in the direction of the point's projection
//! onto the circle's plane, and on an arc that misses that direction it is an end). A
//! path's minimum is found by branch and bound over short pieces of the path: each
//! piece gets a lower bound from the EDT at its midpoint, pieces are visited by
//! increasing bound, and a piece is scanned (every site within the current best of it,
//! exactly) only while its bound is below the best found so far. So the reported
//! minimum and its place (the point on the path and the obstacle voxel centre) are
//! exact, not sampled.

use glam::{DMat3, DMat4, DVec3};

use crate::field::FAR;
use crate::geometry::Arc;
use crate::volume::Grid;

/// Relative and absolute slack (mm) on EDT values used as bounds (they are f32).
const EDT_REL: f64 = 1e-5;
const EDT_ABS: f64 = 1e-4;

/// The obstacle voxel centres of one mask on its own grid, with that grid's EDT.
#[derive(Clone, Debug)]
pub struct SitePart {
    grid: Grid,
    mask: Vec<bool>,
    /// Exact distance (mm) from each voxel centre to the nearest site ([`FAR`]: none).
    dist: Vec<f32>,
    voxel_from_world: DMat4,
    /// Voxel steps per mm of world displacement, per index axis (norms of the rows of
    /// the linear part of `voxel_from_world`): a ball of radius r lies within ±r·reach.
    reach: [f64; 3],
    has_sites: bool,
}

impl SitePart {
    /// A part from a mask on `grid` and the mask's EDT on the same grid (e.g. from
    /// [`crate::field::edt`]). Panics when the lengths do not match the grid.
    pub fn new(grid: Grid, mask: Vec<bool>, dist: Vec<f32>) -> Self {
        assert_eq!(mask.len(), grid.len(), "mask does not match its grid");
        assert_eq!(dist.len(), grid.len(), "EDT does not match its grid");
        let voxel_from_world = grid.voxel_from_world();
        let rows = DMat3::from_mat4(voxel_from_world).transpose();
        let reach = [
            rows.x_axis.length(),
            rows.y_axis.length(),
            rows.z_axis.length(),
        ];
        let has_sites = mask.iter().any(|&m| m);
        SitePart {
            grid,
            mask,
            dist,
            voxel_from_world,
            reach,
            has_sites,
        }
    }

    /// The part's grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// True when the part holds at least one obstacle voxel centre.
    pub fn has_sites(&self) -> bool {
        self.has_sites
    }

    /// Lower and upper bounds (mm) on the exact distance at `p`, from the EDT at the
    /// voxel centre nearest in index space (inside the grid). `None` without sites.
    pub fn bounds(&self, p: DVec3) -> Option<(f64, f64)> {
        if !self.has_sites {
            return None;
        }
        let v = self.voxel_from_world.transform_point3(p);
        let d = self.grid.dims;
        let mut ijk = [0usize; 3];
        for a in 0..3 {
            let x = v[a];
            let x = if x.is_finite() {
                x.round().clamp(0.0, (d[a] - 1) as f64)
            } else {
                0.0
            };
            ijk[a] = x as usize;
        }
        let dv = self.dist[self.grid.index(ijk[0], ijk[1], ijk[2])] as f64;
        if dv >= FAR as f64 {
            return None;
        }
        let e = (p - self.grid.world(ijk)).length();
        let lo = dv * (1.0 - EDT_REL) - EDT_ABS - e;
        let hi = dv * (1.0 + EDT_REL) + EDT_ABS + e;
        Some((lo.max(0.0), hi))
    }

    /// Index box of the voxels whose centre may lie within `r` mm of `c`; `None` when
    /// it misses the grid.
    fn index_box(&self, c: DVec3, r: f64) -> Option<([usize; 3], [usize; 3])> {
        let v = self.voxel_from_world.transform_point3(c);
        let d = self.grid.dims;
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for a in 0..3 {
            let l = (v[a] - r * self.reach[a]).ceil().max(0.0);
            let u = (v[a] + r * self.reach[a]).floor().min((d[a] - 1) as f64);
            if !(l <= u) {
                return None;
            }
            lo[a] = l as usize;
            hi[a] = u as usize;
        }
        Some((lo, hi))
    }

    /// Calls `f(site_world, [i, j, k])` for every site whose index lies in the box.
    #[inline]
    fn for_sites_in(&self, lo: [usize; 3], hi: [usize; 3], mut f: impl FnMut(DVec3, [usize; 3])) {
        let d = self.grid.dims;
        let m = self.grid.world_from_voxel;
        let (cx, cy, cz, o) = (
            m.x_axis.truncate(),
            m.y_axis.truncate(),
            m.z_axis.truncate(),
            m.w_axis.truncate(),
        );
        for k in lo[2]..=hi[2] {
            let pk = o + cz * k as f64;
            for j in lo[1]..=hi[1] {
                let pj = pk + cy * j as f64;
                let row = d[0] * (j + d[1] * k);
                for i in lo[0]..=hi[0] {
                    if self.mask[row + i] {
                        f(pj + cx * i as f64, [i, j, k]);
                    }
                }
            }
        }
    }

    /// World position of the site at voxel `ijk`.
    pub fn site_world(&self, ijk: [usize; 3]) -> DVec3 {
        self.grid.world(ijk)
    }

    /// Exact distance (mm) from `p` to the nearest site when it is at most `cap`, with
    /// that site's voxel; `None` when no site lies within `cap`.
    pub fn distance_within(&self, p: DVec3, cap: f64) -> Option<(f64, [usize; 3])> {
        let (lo_b, hi_b) = self.bounds(p)?;
        if lo_b > cap {
            return None;
        }
        let r = hi_b.min(cap);
        let (lo, hi) = self.index_box(p, r)?;
        let mut best = r * r;
        let mut arg = None;
        self.for_sites_in(lo, hi, |q, ijk| {
            let d2 = q.distance_squared(p);
            if d2 < best || (arg.is_none() && d2 <= best) {
                best = d2;
                arg = Some(ijk);
            }
        });
        arg.map(|a| (best.sqrt(), a))
    }

    /// Exact distance over every site (the brute-force reference; slow).
    pub fn distance_brute(&self, p: DVec3) -> Option<(f64, [usize; 3])> {
        let d = self.grid.dims;
        let mut best: Option<(f64, [usize; 3])> = None;
        self.for_sites_in([0; 3], [d[0] - 1, d[1] - 1, d[2] - 1], |q, ijk| {
            let d2 = q.distance_squared(p);
            if best.is_none_or(|b| d2 < b.0) {
                best = Some((d2, ijk));
            }
        });
        best.map(|(d2, a)| (d2.sqrt(), a))
    }
}

/// An obstacle class for exact queries: its name and its parts (the union of their
/// voxel centres is the class's obstacle model).
#[derive(Clone, Debug)]
pub struct ExactClass {
    pub name: String,
    pub parts: Vec<SitePart>,
}

impl ExactClass {
    /// Exact distance (mm) from `p` to the class, capped at `cap` (returned when no
    /// site lies within `cap`).
    pub fn distance_capped(&self, p: DVec3, cap: f64) -> f64 {
        let mut best = cap;
        for part in &self.parts {
            if let Some((d, _)) = part.distance_within(p, best) {
                best = best.min(d);
            }
        }
        best
    }

    /// Exact distance (mm) from `p` to the class; `None` when it has no sites.
    pub fn distance(&self, p: DVec3) -> Option<f64> {
        let cap = self
            .parts
            .iter()
            .filter_map(|part| part.bounds(p).map(|b| b.1))
            .fold(f64::INFINITY, f64::min);
        cap.is_finite().then(|| self.distance_capped(p, cap))
    }
}

/// Where a path comes closest to a class.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// The exact minimum distance (mm).
    pub distance: f64,
    /// Arc length (mm) from the path's start to the closest point.
    pub s: f64,
    /// The closest point of the path (world mm).
    pub point: DVec3,
    /// The obstacle voxel centre it is closest to (world mm).
    pub site: DVec3,
}

/// The point of `arc` closest to `p`: `(local arc length, distance)`. Exact (closed
/// form) for straight segments and for arcs of any curvature and length.
pub fn closest_on_arc(arc: &Arc, p: DVec3) -> (f64, f64) {
    let l = arc.length;
    if arc.kappa == 0.0 || l == 0.0 {
        let t = (p - arc.start).dot(arc.head).clamp(0.0, l);
        return (t, (p - (arc.start + arc.head * t)).length());
    }
    let r = 1.0 / arc.kappa;
    let c = arc.start + arc.normal * r;
    // In the plane: point_at(s) − c = r (head sin κs − normal cos κs).
    let u0 = -arc.normal;
    let u1 = arc.head;
    let q = p - c;
    let (x, y) = (q.dot(u0), q.dot(u1));
    let total = arc.kappa * l;
    let mut cands = [0.0, l, f64::NAN];
    if x * x + y * y > 0.0 {
        let mut phi = y.atan2(x);
        if phi < 0.0 {
            phi += std::f64::consts::TAU;
        }
        if phi <= total {
            cands[2] = phi / arc.kappa;
        }
    } else {
        // On the axis: every point of the circle is equally far.
        cands[2] = 0.0;
    }
    let mut best = (0.0, f64::INFINITY);
    for s in cands {
        if s.is_nan() {
            continue;
        }
        let d = (p - arc.point_at(s)).length();
        if d < best.1 {
            best = (s, d);
        }
    }
    best
}

/// A short piece of a path: a sub-arc and the arc length at its start.
#[derive(Clone, Copy, Debug)]
struct Piece {
    arc: Arc,
    s0: f64,
    mid: DVec3,
}

/// Cuts a path into pieces no longer than `max_len` mm.
fn pieces(arcs: &[Arc], max_len: f64) -> Vec<Piece> {
    let mut out = Vec::new();
    let mut s0 = 0.0;
    for a in arcs {
        let n = ((a.length / max_len).ceil() as usize).max(1);
        let step = a.length / n as f64;
        let mut rest = *a;
        for i in 0..n {
            let (piece, tail) = if i + 1 < n {
                rest.split_at(step)
            } else {
                (rest, rest)
            };
            out.push(Piece {
                arc: piece,
                s0: s0 + step * i as f64,
                mid: piece.point_at(0.5 * piece.length),
            });
            rest = tail;
        }
        s0 += a.length;
    }
    out
}

/// The exact minimum distance of a path (its arcs, in order) to a class, and where it
/// occurs; `None` when the class has no sites.
pub fn path_clearance(class: &ExactClass, arcs: &[Arc]) -> Option<Closest> {
    let parts: Vec<&SitePart> = class.parts.iter().filter(|p| p.has_sites()).collect();
    if parts.is_empty() || arcs.is_empty() {
        return None;
    }
    let min_sp = parts
        .iter()
        .map(|p| p.grid.spacing().min_element())
        .fold(f64::INFINITY, f64::min);
    let ps = pieces(arcs, min_sp.clamp(0.25, 2.0));
    // (lower bound of the piece, part, piece).
    let mut cands: Vec<(f64, usize, usize)> = Vec::with_capacity(ps.len() * parts.len());
    let mut best = f64::INFINITY;
    for (pi, part) in parts.iter().enumerate() {
        for (k, piece) in ps.iter().enumerate() {
            if let Some((lo, hi)) = part.bounds(piece.mid) {
                cands.push(((lo - 0.5 * piece.arc.length).max(0.0), pi, k));
                best = best.min(hi);
            }
        }
    }
    cands.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut found: Option<Closest> = None;
    for &(lb, pi, k) in &cands {
        if lb > best {
            break;
        }
        let part = parts[pi];
        let piece = &ps[k];
        let Some((lo, hi)) = part.index_box(piece.mid, 0.5 * piece.arc.length + best) else {
            continue;
        };
        part.for_sites_in(lo, hi, |q, _| {
            let (s, d) = closest_on_arc(&piece.arc, q);
            if d < best || (found.is_none() && d <= best) {
                best = d;
                found = Some(Closest {
                    distance: d,
                    s: piece.s0 + s,
                    point: piece.arc.point_at(s),
                    site: q,
                });
            }
        });
    }
    found
}

/// [`path_clearance`] by brute force over every site and every arc (the reference).
pub fn path_clearance_brute(class: &ExactClass, arcs: &[Arc]) -> Option<Closest> {
    let mut found: Option<Closest> = None;
    for part in &class.parts {
        let d = part.grid.dims;
        part.for_sites_in([0; 3], [d[0] - 1, d[1] - 1, d[2] - 1], |q, _| {
            let mut s0 = 0.0;
            for a in arcs {
                let (s, dist) = closest_on_arc(a, q);
                if found.is_none_or(|f| dist < f.distance) {
                    found = Some(Closest {
                        distance: dist,
                        s: s0 + s,
                        point: a.point_at(s),
                        site: q,
                    });
                }
                s0 += a.length;
            }
        });
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn rng(seed: u64) -> rand_pcg::Pcg64Mcg {
        rand_pcg::Pcg64Mcg::seed_from_u64(seed)
    }

    fn unit(r: &mut rand_pcg::Pcg64Mcg) -> DVec3 {
        loop {
            let v = DVec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            );
            if v.length_squared() > 0.01 && v.length_squared() < 1.0 {
                return v.normalize();
            }
        }
    }

    /// A random part on an oblique, anisotropic grid with sparse random sites.
    fn random_part(r: &mut rand_pcg::Pcg64Mcg) -> SitePart {
        let dims = [14, 11, 9];
        let rot = glam::DQuat::from_axis_angle(unit(r), r.random_range(0.0..3.0));
        let sp = DVec3::new(
            r.random_range(0.4..2.0),
            r.random_range(0.4..2.0),
            r.random_range(0.4..2.0),
        );
        let lin = DMat3::from_quat(rot) * DMat3::from_diagonal(sp);
        let m = DMat4::from_cols(
            lin.x_axis.extend(0.0),
            lin.y_axis.extend(0.0),
            lin.z_axis.extend(0.0),
            DVec3::new(-5.0, -4.0, -3.0).extend(1.0),
        );
        let grid = Grid {
            dims,
            world_from_voxel: m,
        };
        let mask: Vec<bool> = (0..grid.len()).map(|_| r.random_bool(0.02)).collect();
        let dist = crate::field::cpu::edt(&mask, &grid).unwrap();
        SitePart::new(grid, mask, dist)
    }

    fn random_arc(r: &mut rand_pcg::Pcg64Mcg) -> Arc {
        let start = DVec3::new(
            r.random_range(-6.0..8.0),
            r.random_range(-6.0..8.0),
            r.random_range(-6.0..8.0),
        );
        let p = start + unit(r) * r.random_range(0.5..14.0);
        if r.random_bool(0.3) {
            Arc::line(start, p)
        } else {
            Arc::curve(start, unit(r), p).unwrap_or_else(|| Arc::line(start, p))
        }
    }

    #[test]
    fn point_distance_equals_brute_force_on_oblique_grids() {
        let mut r = rng(17);
        for _ in 0..40 {
            let part = random_part(&mut r);
            if !part.has_sites() {
                continue;
            }
            for _ in 0..50 {
                let p = DVec3::new(
                    r.random_range(-12.0..20.0),
                    r.random_range(-12.0..20.0),
                    r.random_range(-12.0..20.0),
                );
                let b = part.distance_brute(p).unwrap();
                let e = part.distance_within(p, f64::INFINITY).unwrap();
                assert_eq!(e.0, b.0, "at {p:?}");
                // A cap below the distance finds nothing; at or above it, the same.
                assert!(part.distance_within(p, b.0 * 0.999 - 1e-9).is_none());
                assert_eq!(part.distance_within(p, b.0 + 0.5).unwrap().0, b.0);
            }
        }
    }

    #[test]
    fn closest_on_arc_matches_dense_sampling() {
        let mut r = rng(3);
        for _ in 0..500 {
            let a = random_arc(&mut r);
            let p = a.point_at(r.random_range(-3.0..a.length + 3.0)) + unit(&mut r) * 4.0;
            let (s, d) = closest_on_arc(&a, p);
            assert!((0.0..=a.length).contains(&s));
            assert!(((p - a.point_at(s)).length() - d).abs() < 1e-9);
            let n = 20_000;
            let sampled = (0..=n)
                .map(|i| (p - a.point_at(a.length * i as f64 / n as f64)).length())
                .fold(f64::INFINITY, f64::min);
            // The closed form is never above a sample, and a sample is within half a
            // step (1-Lipschitz) of it.
            assert!(d <= sampled + 1e-9, "{d} > {sampled}");
            assert!(sampled - d <= 0.5 * a.length / n as f64 + 1e-9);
        }
    }

    #[test]
    fn path_clearance_equals_brute_force() {
        let mut r = rng(11);
        for _ in 0..60 {
            let parts = vec![random_part(&mut r), random_part(&mut r)];
            let class = ExactClass {
                name: "c".into(),
                parts,
            };
            // A connected path of 1–3 arcs (each starts where the last ended).
            let n = r.random_range(1..4);
            let mut arcs: Vec<Arc> = vec![random_arc(&mut r)];
            for _ in 1..n {
                let end = arcs.last().unwrap().end();
                let mut a = random_arc(&mut r);
                a.start = end;
                arcs.push(a);
            }
            let (Some(e), Some(b)) = (
                path_clearance(&class, &arcs),
                path_clearance_brute(&class, &arcs),
            ) else {
                continue;
            };
            // Pieces are sub-arcs of the same circles: equal up to f64 rounding.
            assert!((e.distance - b.distance).abs() < 1e-9, "{e:?} vs {b:?}");
            assert!(((e.point - e.site).length() - e.distance).abs() < 1e-9);
            // The place: on the path at arc length s, on a site of the class.
            let mut s = e.s;
            let mut on = None;
            for a in &arcs {
                if s <= a.length + 1e-9 {
                    on = Some(a.point_at(s));
                    break;
                }
                s -= a.length;
            }
            assert!((on.unwrap() - e.point).length() < 1e-6);
            assert!(class
                .parts
                .iter()
                .any(|p| p.distance_brute(e.site).unwrap().0 < 1e-9));
        }
    }
}
