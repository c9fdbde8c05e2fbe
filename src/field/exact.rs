//! Exact distance from any point to the nearest obstacle voxel centre of a class (D2),
//! from the feature transform: a cheap candidate value, and a certified exact value.
//!
//! * [`ExactDistance::candidate`]: the smallest distance from x to the features of the
//!   8 voxels around x (the trilinear cell's corners). Each feature is a
//!   real obstacle voxel centre, so the value is an *upper bound* on the exact distance,
//!   and equal to it for nearly every point (measured in `needleplan bench`).
//! * [`ExactDistance::exact`]: certified. Every obstacle voxel centre within the
//!   candidate's distance of x is a voxel centre inside that ball; the query visits the
//!   grid rows crossing the ball and, along each row, skips ahead with the distance
//!   field: at voxel v no obstacle voxel centre lies within D(v) of v, so none lies
//!   within D(v) / ‖column i‖ steps along the row. What it finds is the exact minimum.
//!
//! Distances are Euclidean in world mm between x and the world positions of voxel
//! centres (through the grid's affine, any orientation).

use glam::{DMat3, DMat4, DVec3};

use crate::geometry::Arc;

use super::cpu::NO_FEATURE;
use super::{DistanceFields, TieOrder, FAR};

/// Exact point queries on one set of fields (cheap to build; borrows the fields).
#[derive(Clone, Debug)]
pub struct ExactDistance<'a> {
    fields: &'a DistanceFields,
    dims: [i64; 3],
    voxel_from_world: DMat4,
    m3: DMat3,
    /// Column lengths (mm per voxel step) of the affine.
    col: [f64; 3],
    /// Voxel steps per mm along each axis (norms of the rows of the inverse).
    reach: [f64; 3],
    inv_nx: f64,
    inv_nxy: f64,
    /// The affine's linear part when it is diagonal (axis-aligned or flipped grids):
    /// then ‖M Δ‖² = Σ (m_aa Δ_a)², a fast path giving the same distances.
    diag: Option<DVec3>,
    /// The order among equidistant voxels and the axes' directions in the world
    /// ([`TieOrder`]): which of two cells a point on a voxel plane takes, which of two
    /// equidistant obstacle voxels is the nearest.
    order: TieOrder,
}

impl<'a> ExactDistance<'a> {
    /// Queries on `fields`; `None` when the fields carry no feature transform.
    pub fn new(fields: &'a DistanceFields) -> Option<Self> {
        if fields.features.len() != fields.fields.len()
            || fields.features.iter().any(|f| f.len() != fields.grid.len())
        {
            return None;
        }
        let g = &fields.grid;
        let vfw = g.voxel_from_world();
        let rows = DMat3::from_mat4(vfw).transpose();
        let sp = g.spacing();
        let d = g.dims;
        Some(ExactDistance {
            fields,
            dims: [d[0] as i64, d[1] as i64, d[2] as i64],
            voxel_from_world: vfw,
            m3: DMat3::from_mat4(g.world_from_voxel),
            col: [sp.x, sp.y, sp.z],
            reach: [
                rows.x_axis.length(),
                rows.y_axis.length(),
                rows.z_axis.length(),
            ],
            inv_nx: 1.0 / d[0] as f64,
            inv_nxy: 1.0 / (d[0] * d[1]) as f64,
            diag: {
                let m = DMat3::from_mat4(g.world_from_voxel);
                let off = [
                    m.x_axis.y, m.x_axis.z, m.y_axis.x, m.y_axis.z, m.z_axis.x, m.z_axis.y,
                ];
                off.iter()
                    .all(|&x| x == 0.0)
                    .then_some(DVec3::new(m.x_axis.x, m.y_axis.y, m.z_axis.z))
            },
            order: TieOrder::of(g),
        })
    }

    /// Continuous voxel coordinates of a world point.
    #[inline]
    pub fn voxel(&self, p: DVec3) -> DVec3 {
        self.voxel_from_world.transform_point3(p)
    }

    /// Voxel (i, j, k) of a linear index (exact: `(f + ½)/n` is at least ½/n from an
    /// integer and f64 carries far more digits than a u32 index needs).
    #[inline]
    fn ijk(&self, f: u32) -> DVec3 {
        let fl = f as f64;
        // Truncation is floor here: the values are positive.
        let k = ((fl + 0.5) * self.inv_nxy) as u64 as f64;
        let r = fl - k * (self.dims[0] * self.dims[1]) as f64;
        let j = ((r + 0.5) * self.inv_nx) as u64 as f64;
        let i = r - j * self.dims[0] as f64;
        DVec3::new(i, j, k)
    }

    /// Squared world distance (mm²) from voxel point `v` to the centre of voxel `f`.
    #[inline]
    pub fn dist2_to(&self, v: DVec3, f: u32) -> f64 {
        self.len2(self.ijk(f) - v)
    }

    /// ‖M Δ‖² for a voxel-coordinate difference Δ.
    #[inline(always)]
    fn len2(&self, dv: DVec3) -> f64 {
        match self.diag {
            Some(s) => (s * dv).length_squared(),
            None => (self.m3 * dv).length_squared(),
        }
    }

    /// Candidate distance (mm) of class `c` at voxel point `v` (an upper bound on the
    /// exact distance, see the module docs): the nearest of the features of the 8
    /// corners of the trilinear cell of `v` (per axis `i0 = min(floor(v_c), n − 2)` and
    /// `i0 + 1`, v_c = v clamped to the voxel-centre box; on a plane of voxel centres
    /// the cell on the world's + side, [`TieOrder::flipped`], so that the candidate does
    /// not depend on the storage order); [`FAR`] when the class has no voxel.
    #[inline]
    pub fn candidate(&self, c: usize, v: DVec3) -> f64 {
        let (base, st, _) = self.cell_of(v);
        self.candidate_cell(c, v, base, st)
    }

    /// The trilinear cell of voxel point `v` ([`Self::candidate`]): the linear index of
    /// its lowest corner, the steps to its upper neighbours (0 along an axis of one
    /// voxel), and whether `v` lies in the voxel-centre box (unclamped).
    #[inline]
    fn cell_of(&self, v: DVec3) -> (usize, [usize; 3], bool) {
        let d = self.dims;
        let va = v.to_array();
        let mut i0 = [0usize; 3];
        let mut st = [0usize; 3];
        let mut inside = true;
        let strides = [1usize, d[0] as usize, (d[0] * d[1]) as usize];
        for a in 0..3 {
            let n = d[a];
            inside &= va[a] >= 0.0 && va[a] <= (n - 1) as f64;
            if n > 1 {
                let x = if va[a].is_finite() {
                    va[a].clamp(0.0, (n - 1) as f64)
                } else {
                    0.0
                };
                i0[a] = cell_index(x, n as usize, self.order.flipped(a));
                st[a] = strides[a];
            }
        }
        (i0[0] + strides[1] * i0[1] + strides[2] * i0[2], st, inside)
    }

    /// [`Self::candidate`], and whether it is certainly the exact distance: `v` lies in
    /// the voxel-centre box and all 8 corners of its cell have one and the same
    /// feature. That feature is then a nearest obstacle voxel centre of every point of
    /// the cell (the closed Voronoi region of a site is convex and holds the corners, so
    /// it holds the cell).
    pub fn candidate_certified(&self, c: usize, v: DVec3) -> (f64, bool) {
        let (base, st, inside) = self.cell_of(v);
        let one = inside && self.shared_feature(c, base, st).is_some();
        (self.candidate_cell(c, v, base, st), one)
    }

    /// The voxel (i, j, k) of the feature that [`Self::candidate_certified`] certifies at
    /// `v` (a nearest obstacle voxel centre of class `c` to `v`), or `None` where it
    /// certifies nothing.
    #[inline]
    pub fn certified_feature(&self, c: usize, v: DVec3) -> Option<[u32; 3]> {
        let (base, st, inside) = self.cell_of(v);
        let f = self.shared_feature(c, base, st).filter(|_| inside)?;
        Some(self.ijk(f).to_array().map(|x| x as u32))
    }

    /// The feature of class `c` that all 8 corners of the cell (`base`, `st` as
    /// [`Self::candidate_cell`] takes them) share, if they share one.
    #[inline]
    fn shared_feature(&self, c: usize, base: usize, st: [usize; 3]) -> Option<u32> {
        let feat = &self.fields.features[c];
        let [sx, sy, sz] = st;
        let first = feat[base];
        (first != NO_FEATURE
            && [sx, sy, sx + sy, sz, sx + sz, sy + sz, sx + sy + sz]
                .iter()
                .all(|&o| feat[base + o] == first))
        .then_some(first)
    }

    /// [`Self::candidate`] for the cell whose lowest corner has linear index `base` and
    /// whose steps to the upper neighbours are `st` (0 along an axis of one voxel).
    #[inline]
    pub fn candidate_cell(&self, c: usize, v: DVec3, base: usize, st: [usize; 3]) -> f64 {
        let feat = &self.fields.features[c];
        let [sx, sy, sz] = st;
        let offs = [0, sx, sy, sx + sy, sz, sx + sz, sy + sz, sx + sy + sz];
        let mut best = f64::INFINITY;
        let mut seen = [NO_FEATURE; 8];
        for (n, o) in offs.iter().enumerate() {
            let f = feat[base + o];
            if f == NO_FEATURE || seen[..n].contains(&f) {
                continue;
            }
            seen[n] = f;
            best = best.min(self.dist2_to(v, f));
        }
        if best.is_finite() {
            best.sqrt()
        } else {
            FAR as f64
        }
    }

    /// Calls `visit(ijk, d²)` for every obstacle voxel centre of class `c` within
    /// `r(d²_best)` mm of voxel point `v`, where `r` is re-read after each call (so a
    /// visitor can shrink the ball as it learns more; it must never grow). Rows of the
    /// grid are visited by their chord through the ball, skipping ahead along each row
    /// with the distance field (module docs).
    fn scan(&self, c: usize, v: DVec3, mut r: f64, mut visit: impl FnMut(DVec3, f64) -> f64) {
        let field = &self.fields.fields[c];
        let d = self.dims;
        let nx = d[0];
        let nxy = d[0] * d[1];
        // A little slack so that a voxel centre at exactly `r` is not lost to rounding
        // of the box and chords; distances themselves are compared exactly by `visit`.
        let slack = |r: f64| r * (1.0 + 1e-9) + 1e-9;
        let va = v.to_array();
        let mut lo = [0i64; 3];
        let mut hi = [0i64; 3];
        let rs = slack(r);
        for a in 0..3 {
            let l = (va[a] - self.reach[a] * rs).ceil().max(0.0);
            let u = (va[a] + self.reach[a] * rs).floor().min((d[a] - 1) as f64);
            if !(l <= u) {
                return;
            }
            lo[a] = l as i64;
            hi[a] = u as i64;
        }
        let cx = self.m3.x_axis;
        let qa = cx.length_squared();
        let step_mm = self.col[0];
        // Rows nearest to v first, so that a shrinking ball prunes the rest early.
        let (jc, kc) = (
            va[1].round().clamp(lo[1] as f64, hi[1] as f64) as i64,
            va[2].round().clamp(lo[2] as f64, hi[2] as f64) as i64,
        );
        // c, c+1, c−1, c+2, c−2, … restricted to [lo, hi].
        let order = |c: i64, lo: i64, hi: i64| {
            (0..=2 * (hi - lo))
                .map(move |t| {
                    if t % 2 == 1 {
                        c + (t + 1) / 2
                    } else {
                        c - t / 2
                    }
                })
                .filter(move |x| (lo..=hi).contains(x))
        };
        for k in order(kc, lo[2], hi[2]) {
            for j in order(jc, lo[1], hi[1]) {
                let rs = slack(r);
                let off = self.m3 * DVec3::new(-va[0], j as f64 - va[1], k as f64 - va[2]);
                // Row voxels i with ‖i·cx + off‖² ≤ rs².
                let qb = 2.0 * cx.dot(off);
                let qc = off.length_squared() - rs * rs;
                let disc = qb * qb - 4.0 * qa * qc;
                if disc < 0.0 {
                    continue;
                }
                let sq = disc.sqrt();
                let i0 = ((-qb - sq) / (2.0 * qa)).ceil().max(lo[0] as f64) as i64;
                let i1 = ((-qb + sq) / (2.0 * qa)).floor().min(hi[0] as f64) as i64;
                let row = (nx * j + nxy * k) as usize;
                let mut i = i0;
                while i <= i1 {
                    let dv = field[row + i as usize];
                    if dv == 0.0 {
                        let d2 = (cx * i as f64 + off).length_squared();
                        r = visit(DVec3::new(i as f64, j as f64, k as f64), d2);
                        i += 1;
                    } else {
                        // No obstacle voxel centre within D(v) of this voxel centre.
                        let skip = ((dv as f64) * (1.0 - 1e-6) / step_mm).floor() as i64;
                        i += skip.max(1);
                    }
                }
            }
        }
    }

    /// The exact distance (mm) of class `c` at voxel point `v` when it is at most `cap`;
    /// otherwise `ub` (then the exact distance is above `cap`). `ub` is an upper bound on
    /// the exact distance that is itself the distance to an obstacle voxel centre (e.g.
    /// [`Self::candidate`]).
    pub fn exact(&self, c: usize, v: DVec3, ub: f64, cap: f64) -> f64 {
        if ub >= FAR as f64 {
            return ub;
        }
        let mut best2 = f64::INFINITY;
        self.scan(c, v, ub.min(cap), |_, d2| {
            best2 = best2.min(d2);
            best2.sqrt()
        });
        // Every voxel centre within min(ub, cap) was visited: the smallest is exact.
        // None: the exact distance exceeds cap, or (cap ≥ ub, up to rounding) is ub.
        best2.sqrt().min(ub)
    }

    /// The exact minimum over the arc-length interval `[a, b]` of `arc` of the distance
    /// (mm) to the obstacle voxel centres of class `c`, when it is at most `cap`;
    /// otherwise a value above `cap`. Exact up to float rounding: every voxel centre
    /// that could be nearest to some point of the piece is visited, and its distance to
    /// the piece is found in closed form ([`site_piece_dist2`]).
    pub fn piece_min(&self, c: usize, arc: &Arc, a: f64, b: f64, cap: f64) -> f64 {
        let m = 0.5 * (a + b);
        let v = self.voxel(arc.point_at(m));
        let ub = self.candidate(c, v);
        self.piece_min_at(c, arc, a, b, cap, v, ub)
    }

    /// [`Self::piece_min`] with the piece midpoint's voxel coordinates `v` and its
    /// candidate distance `ub` already known.
    #[allow(clippy::too_many_arguments)]
    pub fn piece_min_at(
        &self,
        c: usize,
        arc: &Arc,
        a: f64,
        b: f64,
        cap: f64,
        v: DVec3,
        ub: f64,
    ) -> f64 {
        if ub >= FAR as f64 {
            return ub;
        }
        self.piece_scan(c, arc, a, b, cap, v, ub)
            .map_or(f64::INFINITY, |(d2, _, _)| d2.sqrt())
    }

    /// The scan behind [`Self::piece_min_at`] and [`Self::piece_closest`]: the nearest
    /// visited obstacle voxel centre of class `c` to the piece `[a, b]` of `arc`, as
    /// `(squared distance mm², local arc length of the nearest point, voxel)`; `None`
    /// when no voxel centre passed the filter. `ub < FAR` is the candidate distance at
    /// the piece midpoint's voxel coordinates `v`.
    #[allow(clippy::too_many_arguments)]
    fn piece_scan(
        &self,
        c: usize,
        arc: &Arc,
        a: f64,
        b: f64,
        cap: f64,
        v: DVec3,
        ub: f64,
    ) -> Option<(f64, f64, DVec3)> {
        let rho = 0.5 * (b - a);
        // Every point of the piece is within ρ of p(m) (arc length ≥ distance). The
        // minimum μ over the piece, when μ ≤ cap, is at most ub (the candidate's voxel
        // centre is ub from p(m)), and its voxel centre lies within μ + ρ of p(m); `best`
        // never drops below μ, so a ball of best + ρ keeps it.
        let mut best = ub.min(cap);
        let mut found: Option<(f64, f64, DVec3)> = None;
        let wfv = self.fields.grid.world_from_voxel;
        self.scan(c, v, best + rho, |site, d2_mid| {
            if d2_mid.sqrt() - rho <= best {
                let (s, d2) = site_piece_closest(arc, a, b, wfv.transform_point3(site));
                // Of equidistant voxels the first by world position (the scan's order
                // follows the storage).
                let first = |s2: DVec3| self.order.key(ijk32(site)) < self.order.key(ijk32(s2));
                if found.is_none_or(|(f2, _, s2)| d2 < f2 || (d2 == f2 && first(s2))) {
                    found = Some((d2, s, site));
                    best = best.min(d2.sqrt());
                }
            }
            best + rho
        });
        found
    }

    /// Exact distance of class `c` at world point `p` (no cap).
    pub fn distance(&self, c: usize, p: DVec3) -> f64 {
        let v = self.voxel(p);
        let ub = self.candidate(c, v);
        self.exact(c, v, ub, f64::INFINITY)
    }

    /// The fields these queries read.
    pub fn fields(&self) -> &'a DistanceFields {
        self.fields
    }

    /// Where the piece `[a, b]` (local arc lengths) of `arc` comes closest to class `c`,
    /// when that is below `cap`: `(distance mm, local arc length, voxel (i, j, k) of
    /// the obstacle voxel centre)`; `None` when no point of the piece is within `cap`.
    /// The distance is the one [`Self::piece_min`] finds (the same scan and closed
    /// form), with its place.
    pub fn piece_closest(
        &self,
        c: usize,
        arc: &Arc,
        a: f64,
        b: f64,
        cap: f64,
    ) -> Option<(f64, f64, [u32; 3])> {
        let v = self.voxel(arc.point_at(0.5 * (a + b)));
        let ub = self.candidate(c, v);
        if ub >= FAR as f64 {
            return None;
        }
        let (d2, s, site) = self.piece_scan(c, arc, a, b, cap, v, ub)?;
        let d = d2.sqrt();
        (d < cap).then_some((d, s, [site.x as u32, site.y as u32, site.z as u32]))
    }
}

/// The lower corner along one axis of the trilinear cell of voxel coordinate `x`
/// (clamped to `[0, n − 1]`, n ≥ 2): `min(floor(x), n − 2)`, except that on a voxel
/// plane (x integral, inside) of an axis that runs against its world axis (`flipped`)
/// it is `x − 1`, the cell on the world's + side either way. Keep in sync with
/// `cell_index` in `shaders/edge_cost.wgsl`.
#[inline(always)]
pub fn cell_index(x: f64, n: usize, flipped: bool) -> usize {
    let i = x as usize; // x ≥ 0: truncation is floor
    if flipped && i > 0 && i as f64 == x {
        i - 1
    } else {
        i.min(n - 2)
    }
}

/// Voxel coordinates (integral) as indices.
#[inline]
fn ijk32(v: DVec3) -> [u32; 3] {
    [v.x as u32, v.y as u32, v.z as u32]
}

/// Squared distance (mm²) from `q` to the nearest point of `arc` on arc lengths
/// `[a, b]` (0 ≤ a ≤ b, with a turn below π over `[0, b]` as every needleplan arc has):
/// the smaller of the two ends and the one interior stationary point of the distance
/// on the circle, `s* = atan2(κ w·h, 1 − κ w·n) / κ` with w = q − start (the projection
/// `w·h` on a straight arc), clamped into `[a, b]`; each candidate is measured directly.
pub fn site_piece_dist2(arc: &Arc, a: f64, b: f64, q: DVec3) -> f64 {
    site_piece_closest(arc, a, b, q).1
}

/// [`site_piece_dist2`] with its place: `(arc length in [a, b], squared distance mm²)`
/// of the nearest of the three candidates (ties: a, then b, then the stationary point).
pub fn site_piece_closest(arc: &Arc, a: f64, b: f64, q: DVec3) -> (f64, f64) {
    let w = q - arc.start;
    let wh = w.dot(arc.head);
    let k = arc.kappa;
    let s_star = if k == 0.0 {
        wh
    } else {
        let wn = w.dot(arc.normal);
        (k * wh).atan2(1.0 - k * wn) / k
    };
    let d2 = |s: f64| arc.point_at(s).distance_squared(q);
    let s_c = s_star.clamp(a, b);
    let mut best = (a, d2(a));
    for s in [b, s_c] {
        let d = d2(s);
        if d < best.1 {
            best = (s, d);
        }
    }
    best
}
