//! CPU edge evaluator: the reference numbers for D5 (cost) and D2 (clearance).
//!
//! Two clearance models (`cost.clearance`):
//!
//! * `exact` (default): an edge collides exactly when some point of the continuous arc
//!   is within r_c of an obstacle voxel centre. Per element, the trilinear bound below
//!   is a pre-filter: where it proves clearance of the element's cell nothing more is
//!   done; elsewhere the exact minimum over the edge's part of that cell is found
//!   ([`ExactDistance::piece_min`]) and compared with r_c. f_D uses, at each element
//!   point, the feature-transform candidate distance ([`ExactDistance::candidate`]:
//!   the distance to a real obstacle voxel centre, an upper bound on the exact one and
//!   equal to it for most points; its measured error is in `needleplan bench`); where
//!   the bound proves d ≥ ε_d, g = 1 and no candidate is needed. So an edge's cost is
//!   at most eq. 3 with exact distances: the searches' estimate, which the planner
//!   replaces by the exact recount for every path it reports (`planner::recount`).
//!   `min_dist` holds the smallest candidate distance at the element points, capped at
//!   ε_d; the planner replaces it by the exact minimum over the continuous path for
//!   every path it reports ([`CpuEvaluator::path_min_dist`]).
//!   A colliding edge has no cost: `cost = f_d = ∞` (evaluation stops at the first
//!   colliding element).
//! * `bound`: the trilinear bound alone decides (conservative: it never accepts a
//!   colliding edge but rejects some clear ones), and f_D and `min_dist` use the
//!   interpolated distance. Kept as the fast baseline.
//!
//! Per element, the bound (keep the GPU twin in step with this list):
//! 1. `p` = point of the edge's arc at local arc length `(k+½)h − s0`;
//!    `v` = voxel coordinates of `p`; `v_c` = `v` clamped to the voxel-centre box,
//!    `c` = ‖world(v − v_c)‖ (mm, 0 inside the box).
//! 2. Per axis `i0 = floor(v_c)` (the last cell uses `t = 1`), `t = v_c − i0`.
//! 3. Per class, the 8 corner distances `d_n` (f32 in the field, f64 arithmetic here):
//!    `dI` = trilinear(d_n) (used for f_D and `min_dist`),
//!    `qI` = trilinear(d_n²), `var = Σ_a s_a² t_a (1 − t_a)` (s_a = length of the affine's
//!    column a in mm).
//! 4. Safe clearance `lb = sqrt(max(0, qI − var)) − c − h/2`; the element collides when
//!    `lb ≤ r_c`.
//!
//! Why this is safe: d²_true(x) − ‖x‖² is concave (a minimum of affine functions), and
//! trilinear weights reproduce affine functions, so `interp(d²_true) ≤ d²_true(p) +
//! (interp(‖x‖²) − ‖p‖²)` and the last bracket is exactly `var` (cross terms of ‖A v‖²
//! are bilinear and interpolated exactly). Hence `d_true(p) ≥ sqrt(qI − var)` when the
//! corner values are exact. Clamping moves the sample by `c` mm, and every point of the
//! edge inside the element's cell is within arc length h/2 of the element point, hence
//! within h/2 mm (distance is 1-Lipschitz). So `lb > r_c` proves every point of the
//! edge in that cell is farther than r_c from every obstacle voxel centre.

use rayon::prelude::*;

use super::{EdgeEval, EdgeEvaluator, EdgeQuery, MAX_CLASSES};
use crate::error::{Error, Result};
use crate::field::exact::{cell_index, ExactDistance};
use crate::field::{DistanceFields, TieOrder, FAR};
use crate::geometry::Arc;
use crate::scenario::{Clearance, CostParams};
use glam::{DMat3, DMat4, DVec3};

/// Batches at least this large are spread over rayon's threads.
const PARALLEL_MIN_EDGES: usize = 64;

/// Elements of a capped edge whose points and g floors are kept between the two passes.
const FLOOR_ELEMENTS: usize = 256;

/// Largest g(d): distances at or below r_c (colliding elements) are capped here.
const G_MAX: f64 = 1.0e3;

/// g(d) = (ε_d − r_c)/(min(d, ε_d) − r_c) of eq. (3), capped at [`G_MAX`] (also for
/// d ≤ r_c). The one definition of the fast evaluator and the exact recount
/// (`planner::recount`); the brute-force oracle keeps its own.
#[inline]
pub(crate) fn g_of(d: f64, eps: f64, r_c: f64) -> f64 {
    let den = d.min(eps) - r_c;
    if den > 0.0 {
        ((eps - r_c) / den).min(G_MAX)
    } else {
        G_MAX
    }
}

/// Evaluates edges on the CPU against a set of distance fields.
#[derive(Debug)]
pub struct CpuEvaluator<'a> {
    fields: &'a DistanceFields,
    voxel_from_world: DMat4,
    world_from_voxel3: DMat3,
    spacing2: [f64; 3],
    dims: [usize; 3],
    h: f64,
    a1: f64,
    a2: f64,
    eps: f64,
    r_c: f64,
    /// Exact queries (`cost.clearance = "exact"`); `None` for the bound-only model.
    exact: Option<ExactDistance<'a>>,
    /// [`CpuEvaluator::tightened`]: infinite (off) unless set.
    tight: f64,
    /// Per axis: its index runs against its world axis ([`TieOrder::flipped`]): on a
    /// voxel plane the element's cell is then the lower one (the world's + side).
    flipped: [bool; 3],
}

impl<'a> CpuEvaluator<'a> {
    /// Builds an evaluator. Errors when N_o is 0 or above [`MAX_CLASSES`], or when the
    /// fields do not match the grid.
    pub fn new(fields: &'a DistanceFields, cost: &CostParams) -> Result<Self> {
        let n_o = fields.classes();
        if n_o == 0 || n_o > MAX_CLASSES {
            return Err(Error::Input(format!(
                "edge evaluation supports 1 to {MAX_CLASSES} obstacle classes, got {n_o}"
            )));
        }
        fields.grid.validate()?;
        if fields.fields.iter().any(|f| f.len() != fields.grid.len()) {
            return Err(Error::Input(
                "a distance field does not match its grid".into(),
            ));
        }
        let sp = fields.grid.spacing();
        let exact = match cost.clearance {
            Clearance::Bound => None,
            Clearance::Exact => Some(ExactDistance::new(fields).ok_or_else(|| {
                Error::Input(
                    "exact clearance needs the distance fields' feature transform \
                     (build them with compute_fields or DistanceFields::from_masks)"
                        .into(),
                )
            })?),
        };
        Ok(CpuEvaluator {
            exact,
            fields,
            voxel_from_world: fields.grid.voxel_from_world(),
            world_from_voxel3: DMat3::from_mat4(fields.grid.world_from_voxel),
            spacing2: [sp.x * sp.x, sp.y * sp.y, sp.z * sp.z],
            dims: fields.grid.dims,
            h: element_spacing(fields, cost),
            a1: cost.a1,
            a2: cost.a2,
            eps: cost.epsilon_d,
            r_c: cost.r_c,
            tight: f64::INFINITY,
            flipped: {
                let o = TieOrder::of(&fields.grid);
                [o.flipped(0), o.flipped(1), o.flipped(2)]
            },
        })
    }

    /// This evaluator, with the exact distance taken at every element point where g could
    /// differ by more than `tau` (relative) between the exact distance's bounds, the
    /// trilinear lower bound and the candidate (exact clearance only). Its costs are then
    /// within `tau` of eq. 3 per element, and still at most it. On the real 2 mm STN case
    /// `tau` = 0.05 planned 1.5× slower than the plain estimate, so only the second look
    /// of an entry whose search the estimate fooled uses it (`sweep::exchange`).
    pub fn tightened(mut self, tau: f64) -> Self {
        self.tight = tau;
        self
    }

    /// Element spacing h (mm).
    pub fn element_spacing(&self) -> f64 {
        self.h
    }

    /// The clearance model in use.
    pub fn clearance(&self) -> Clearance {
        if self.exact.is_some() {
            Clearance::Exact
        } else {
            Clearance::Bound
        }
    }

    /// Evaluates one edge (the per-edge body of [`EdgeEvaluator::evaluate`]).
    pub fn evaluate_one(&self, q: &EdgeQuery) -> EdgeEval {
        self.evaluate_one_capped(q, f64::INFINITY)
    }

    /// [`Self::evaluate_one`] that stops once the edge's cost is certain to exceed
    /// `cap` ([`EdgeEvaluator::evaluate_capped`]; the exact model only: the bound model
    /// evaluates in full). Before the first element and after each one, the cost so far
    /// plus the rest of the edge at its g floors ([`Self::g_floor`]; g = 1 past
    /// [`FLOOR_ELEMENTS`] elements) bounds the edge's cost from below; the evaluation
    /// stops when that bound exceeds `cap` by more than 1e-12 relative (rounding). An
    /// edge not stopped is evaluated exactly as without a cap.
    pub fn evaluate_one_capped(&self, q: &EdgeQuery, cap: f64) -> EdgeEval {
        match &self.exact {
            Some(x) => self.evaluate_exact(x, q, cap),
            None => self.evaluate_bound(q),
        }
    }

    /// g(d) of eq. (3), capped at [`G_MAX`].
    #[inline]
    fn g(&self, d: f64) -> f64 {
        g_of(d, self.eps, self.r_c)
    }

    /// A lower bound on the mean over classes of g at point `p`, as the exact model
    /// evaluates g there: the candidate distance it uses is at most the distance from `p`
    /// to the obstacle voxel centre nearest to `p`'s nearest voxel centre `v` (a corner of
    /// the candidate's cell), so at most `D(v) + ‖p − v‖` (inflated by 1e-5 relative and
    /// 1e-6 mm for the field's f32 rounding), and g falls with the distance.
    fn g_floor(&self, p: DVec3) -> f64 {
        let va = self.voxel_from_world.transform_point3(p).to_array();
        let mut ijk = [0usize; 3];
        let mut c = [0.0f64; 3];
        for a in 0..3 {
            let n = self.dims[a];
            let x = self.clamp_axis(va[a], a);
            // The nearer of floor(x) and floor(x) + 1 (x ≥ 0: truncation is floor), on
            // the world's + side halfway: a corner of the candidate's cell either way.
            let r = x + 0.5;
            let mut i = (r as usize).min(n - 1);
            if self.flipped[a] && i > 0 && i as f64 == r {
                i -= 1;
            }
            ijk[a] = i;
            c[a] = i as f64;
        }
        let off =
            (self.world_from_voxel3 * (DVec3::from_array(va) - DVec3::from_array(c))).length();
        let i = ijk[0] + self.dims[0] * (ijk[1] + self.dims[1] * ijk[2]);
        let n_o = self.fields.classes();
        let mut gsum = 0.0;
        for c in 0..n_o {
            let d = self.fields.fields[c][i] as f64;
            let ub = d * (1.0 + 1e-5) + 1e-6 + off;
            gsum += if ub.is_finite() { self.g(ub) } else { 1.0 };
        }
        gsum / n_o as f64
    }

    /// The exact model (module docs).
    fn evaluate_exact(&self, x: &ExactDistance, q: &EdgeQuery, cap: f64) -> EdgeEval {
        let n_o = self.fields.classes();
        let h = self.h;
        let mut min_dist = [FAR; MAX_CLASSES];
        let mut sum_wg = 0.0f64;
        let l = q.arc.length;
        let (k0, k1) = cells(q.s0, l, h);
        let elements = (k1 - k0) as u32;
        // The cap on Σ w·ḡ (before the division by L_min): cost = (a1·l + a2·Σ w·ḡ)/L_min.
        let capped = cap.is_finite() && self.a2 > 0.0;
        let sum_cap = if capped {
            ((cap * (1.0 + 1e-12)) * q.l_min - self.a1 * l) / self.a2
        } else {
            f64::INFINITY
        };
        // With a cap: Σ w·ḡ_floor over the elements not yet evaluated, where ḡ_floor ≤ ḡ
        // at each element ([`Self::g_floor`]); the edge stops as soon as the sum so far
        // plus this rest exceeds the cap (before any element when the floors alone do).
        // The points and floors of the first [`FLOOR_ELEMENTS`] elements are kept for
        // the loop below; past them (a rare, very long edge) the floor is g = 1.
        let mut rest = 0.0f64;
        let mut kept: Vec<(DVec3, f64)> = Vec::new();
        if capped {
            let n_kept = (elements as usize).min(FLOOR_ELEMENTS);
            kept.reserve_exact(n_kept);
            for (k, (_, p, w)) in element_points(q, h).enumerate() {
                if k < n_kept {
                    let wg = w * self.g_floor(p);
                    kept.push((p, wg));
                    rest += wg;
                } else {
                    rest += w;
                }
                // The floors are positive, so a partial sum above the cap is the
                // whole sum's verdict already.
                if rest > sum_cap {
                    return crate::cost::capped_eval(0);
                }
            }
        }
        let mut seen = 0usize;
        for (s_local, pt, w) in element_points(q, h) {
            let (p, floor_wg) = if seen < kept.len() {
                kept[seen]
            } else {
                (pt, w)
            };
            seen += 1;
            let s = self.sample(p);
            let v = x.voxel(p);
            let (base, st) = s.cell(self.dims);
            let mut gsum = 0.0;
            for c in 0..n_o {
                let (_, lb) = s.class(self.fields, c, &self.spacing2, self.dims);
                let mut cand = None;
                if lb - s.clamp_mm - 0.5 * h <= self.r_c {
                    // Not proven clear. The candidate is the distance from p to a real
                    // obstacle voxel centre: at most r_c with p on the edge is a
                    // collision already; otherwise the exact minimum over the edge's
                    // part of the cell decides.
                    let d = x.candidate_cell(c, v, base, st);
                    cand = Some(d);
                    let on_edge = (0.0..=l).contains(&s_local);
                    let a = (s_local - 0.5 * h).max(0.0);
                    let b = (s_local + 0.5 * h).min(l);
                    let full = a == s_local - 0.5 * h && b == s_local + 0.5 * h;
                    let hit = (on_edge && d <= self.r_c)
                        || if full {
                            x.piece_min_at(c, &q.arc, a, b, self.r_c, v, d) <= self.r_c
                        } else {
                            x.piece_min(c, &q.arc, a, b, self.r_c) <= self.r_c
                        };
                    if hit {
                        return EdgeEval {
                            cost: f64::INFINITY,
                            f_d: f64::INFINITY,
                            min_dist: [FAR; MAX_CLASSES],
                            collides: true,
                            elements,
                        };
                    }
                }
                // g = 1 wherever the bound proves d ≥ ε_d; the candidate is needed only nearer.
                let d = if lb - s.clamp_mm >= self.eps {
                    self.eps
                } else {
                    let d = cand.unwrap_or_else(|| x.candidate_cell(c, v, base, st));
                    // Tightened: the exact distance lies in [lb − clamp, d].
                    if self.tight.is_finite()
                        && self.g((lb - s.clamp_mm).max(0.0)) > self.g(d) * (1.0 + self.tight)
                    {
                        x.exact(c, v, d, d)
                    } else {
                        d
                    }
                };
                min_dist[c] = min_dist[c].min(d.min(self.eps) as f32);
                gsum += self.g(d);
            }
            sum_wg += w * gsum / n_o as f64;
            if capped {
                rest -= floor_wg;
                if sum_wg + rest.max(0.0) > sum_cap {
                    return crate::cost::capped_eval(seen as u32);
                }
            }
        }
        let f_d = sum_wg / q.l_min;
        EdgeEval {
            cost: self.a1 * l / q.l_min + self.a2 * f_d,
            f_d,
            min_dist,
            collides: false,
            elements,
        }
    }

    /// The exact minimum distance (mm) per obstacle class over the continuous path
    /// `arcs` (exact up to float rounding; [`FAR`] for a class without voxels). Pieces
    /// of at most h are visited in order of a lower bound (trilinear bound − half the
    /// piece) and skipped once that bound reaches the best exact piece minimum so far.
    /// Errors when the evaluator uses the bound-only model.
    pub fn path_min_dist(&self, arcs: &[Arc]) -> Result<Vec<f64>> {
        let Some(x) = &self.exact else {
            return Err(Error::Input(
                "path_min_dist needs cost.clearance = \"exact\"".into(),
            ));
        };
        let n_o = self.fields.classes();
        let h = self.h;
        let mut out = vec![FAR as f64; n_o];
        // (lower bound, arc, a, b) per piece; lower bounds per class.
        let mut pieces: Vec<(f64, usize, f64, f64)> = Vec::new();
        for (c, o) in out.iter_mut().enumerate() {
            pieces.clear();
            let mut best = f64::INFINITY;
            for (ai, arc) in arcs.iter().enumerate() {
                let n = (arc.length / h).ceil().max(1.0) as usize;
                let step = arc.length / n as f64;
                for i in 0..n {
                    let a = i as f64 * step;
                    let b = if i + 1 == n { arc.length } else { a + step };
                    let m = 0.5 * (a + b);
                    let p = arc.point_at(m);
                    let s = self.sample(p);
                    let (_, lb) = s.class(self.fields, c, &self.spacing2, self.dims);
                    best = best.min(x.candidate(c, x.voxel(p)));
                    pieces.push((lb - s.clamp_mm - 0.5 * (b - a), ai, a, b));
                }
            }
            pieces.sort_by(|p, q| p.0.total_cmp(&q.0));
            if best >= FAR as f64 {
                continue;
            }
            let mut exact_best = f64::INFINITY;
            for &(lb, ai, a, b) in &pieces {
                if lb >= best.min(exact_best) {
                    break;
                }
                let m = x.piece_min(c, &arcs[ai], a, b, best.min(exact_best));
                exact_best = exact_best.min(m);
            }
            // Pieces skipped have no point nearer than `best`; `best` is the distance
            // to a real voxel centre from a point of the path, so the minimum is the
            // smaller of it and the exact piece minima.
            *o = exact_best.min(best);
        }
        Ok(out)
    }

    /// The bound-only model (module docs).
    fn evaluate_bound(&self, q: &EdgeQuery) -> EdgeEval {
        let n_o = self.fields.classes();
        let h = self.h;
        let mut min_dist = [FAR; MAX_CLASSES];
        let mut collides = false;
        let mut sum_wg = 0.0f64;
        let l = q.arc.length;
        let (k0, k1) = cells(q.s0, l, h);
        for (_, p, w) in element_points(q, h) {
            let s = self.sample(p);
            let mut gsum = 0.0;
            for c in 0..n_o {
                let (d, lb) = s.class(self.fields, c, &self.spacing2, self.dims);
                let lb = lb - s.clamp_mm - 0.5 * h;
                if lb <= self.r_c {
                    collides = true;
                }
                min_dist[c] = min_dist[c].min(d as f32);
                let den = d.min(self.eps) - self.r_c;
                let g = if den > 0.0 {
                    ((self.eps - self.r_c) / den).min(G_MAX)
                } else {
                    G_MAX
                };
                gsum += g;
            }
            sum_wg += w * gsum / n_o as f64;
        }
        let f_l = l / q.l_min;
        let f_d = sum_wg / q.l_min;
        EdgeEval {
            cost: self.a1 * f_l + self.a2 * f_d,
            f_d,
            min_dist,
            collides,
            elements: (k1 - k0) as u32,
        }
    }

    /// Voxel coordinate `x` along axis `a` clamped to the voxel-centre box (0 when not
    /// finite).
    #[inline]
    fn clamp_axis(&self, x: f64, a: usize) -> f64 {
        if x.is_finite() {
            x.clamp(0.0, (self.dims[a] - 1) as f64)
        } else {
            0.0
        }
    }

    fn sample(&self, p: DVec3) -> Sample {
        let v = self.voxel_from_world.transform_point3(p);
        let va = v.to_array();
        let mut vc = [0.0f64; 3];
        let mut i0 = [0usize; 3];
        let mut t = [0.0f64; 3];
        for a in 0..3 {
            let n = self.dims[a];
            let x = self.clamp_axis(va[a], a);
            vc[a] = x;
            if n == 1 {
                i0[a] = 0;
                t[a] = 0.0;
            } else {
                // The candidate's cell ([`cell_index`]: on a voxel plane, the world's +
                // side), and the weight of its upper corner.
                let i = cell_index(x, n, self.flipped[a]);
                i0[a] = i;
                t[a] = x - i as f64;
            }
        }
        let dv = v - DVec3::from_array(vc);
        let clamp_mm = if dv == DVec3::ZERO {
            0.0
        } else {
            (self.world_from_voxel3 * dv).length()
        };
        let clamp_mm = if clamp_mm.is_finite() {
            clamp_mm
        } else {
            f64::INFINITY
        };
        Sample { i0, t, clamp_mm }
    }
}

/// Element spacing h (mm) for a field grid: `element_spacing_vox` × smallest spacing.
pub fn element_spacing(fields: &DistanceFields, cost: &CostParams) -> f64 {
    cost.element_spacing_vox * fields.grid.spacing().min_element()
}

/// Cells `k0..k1` of global arc length touched by `[s0, s0 + l)`.
#[inline]
pub fn cells(s0: f64, l: f64, h: f64) -> (i64, i64) {
    if !(l > 0.0) {
        return (0, 0);
    }
    let k0 = (s0 / h).floor() as i64;
    let k1 = ((s0 + l) / h).ceil() as i64;
    (k0, k1.max(k0 + 1))
}

/// Weight of global arc-length cell `k` inside the edge: the length of
/// `[k·h, (k+1)·h) ∩ [s0, s0 + L)` (D5).
#[inline]
pub fn cell_weight(q: &EdgeQuery, h: f64, k: i64) -> f64 {
    ((k + 1) as f64 * h).min(q.s0 + q.arc.length) - (k as f64 * h).max(q.s0)
}

/// The elements of an edge as `(local arc length of the element, weight)`: one per
/// global cell it touches, at the cell midpoint, cells of zero weight skipped. Every
/// evaluator (CPU, GPU packing, brute force) visits exactly these.
pub fn elements(q: &EdgeQuery, h: f64) -> impl Iterator<Item = (f64, f64)> + '_ {
    elements_of(q, h)
}

/// The elements of [`elements`] as `(local arc length, point, weight)`, the points from
/// one walk along the arc ([`Arc::walk`]: no sine or cosine per element).
#[inline]
fn element_points(q: &EdgeQuery, h: f64) -> impl Iterator<Item = (f64, DVec3, f64)> + '_ {
    let (k0, k1) = cells(q.s0, q.arc.length, h);
    let mut walk = q.arc.walk((k0 as f64 + 0.5) * h - q.s0, h);
    (k0..k1).filter_map(move |k| {
        let p = walk.next().expect("a walk has no end");
        let w = cell_weight(q, h, k);
        (w > 0.0).then_some(((k as f64 + 0.5) * h - q.s0, p, w))
    })
}

#[inline]
fn elements_of(q: &EdgeQuery, h: f64) -> impl Iterator<Item = (f64, f64)> + '_ {
    let (k0, k1) = cells(q.s0, q.arc.length, h);
    (k0..k1).filter_map(move |k| {
        let w = cell_weight(q, h, k);
        (w > 0.0).then_some(((k as f64 + 0.5) * h - q.s0, w))
    })
}

struct Sample {
    i0: [usize; 3],
    t: [f64; 3],
    clamp_mm: f64,
}

impl Sample {
    /// The cell's lowest corner (linear index) and steps to its upper neighbours, as
    /// [`ExactDistance::candidate_cell`] takes them.
    #[inline]
    fn cell(&self, dims: [usize; 3]) -> (usize, [usize; 3]) {
        let nx = dims[0];
        let nxy = dims[0] * dims[1];
        let st = [
            usize::from(dims[0] > 1),
            if dims[1] > 1 { nx } else { 0 },
            if dims[2] > 1 { nxy } else { 0 },
        ];
        (self.i0[0] + nx * self.i0[1] + nxy * self.i0[2], st)
    }

    /// (interpolated distance, sqrt(max(0, interp(d²) − var))) of class `c`.
    #[inline]
    fn class(
        &self,
        fields: &DistanceFields,
        c: usize,
        spacing2: &[f64; 3],
        dims: [usize; 3],
    ) -> (f64, f64) {
        let data = &fields.fields[c];
        let nx = dims[0];
        let nxy = dims[0] * dims[1];
        let sx = usize::from(dims[0] > 1);
        let sy = if dims[1] > 1 { nx } else { 0 };
        let sz = if dims[2] > 1 { nxy } else { 0 };
        let base = self.i0[0] + nx * self.i0[1] + nxy * self.i0[2];
        let [tx, ty, tz] = self.t;
        let offs = [0, sx, sy, sx + sy, sz, sx + sz, sy + sz, sx + sy + sz];
        let mut d = 0.0;
        let mut q = 0.0;
        for (n, o) in offs.iter().enumerate() {
            let wx = if n & 1 == 1 { tx } else { 1.0 - tx };
            let wy = if n & 2 == 2 { ty } else { 1.0 - ty };
            let wz = if n & 4 == 4 { tz } else { 1.0 - tz };
            let w = wx * wy * wz;
            let v = data[base + o] as f64;
            d += w * v;
            q += w * v * v;
        }
        let var = spacing2[0] * tx * (1.0 - tx)
            + spacing2[1] * ty * (1.0 - ty)
            + spacing2[2] * tz * (1.0 - tz);
        (d, (q - var).max(0.0).sqrt())
    }
}

impl EdgeEvaluator for CpuEvaluator<'_> {
    fn evaluate(&self, edges: &[EdgeQuery], out: &mut Vec<EdgeEval>) -> Result<()> {
        out.clear();
        if edges.len() >= PARALLEL_MIN_EDGES {
            edges
                .par_iter()
                .map(|q| self.evaluate_one(q))
                .collect_into_vec(out);
        } else {
            out.extend(edges.iter().map(|q| self.evaluate_one(q)));
        }
        Ok(())
    }

    fn evaluate_capped(
        &self,
        edges: &[EdgeQuery],
        caps: &[f64],
        out: &mut Vec<EdgeEval>,
    ) -> Result<()> {
        if caps.len() != edges.len() {
            return Err(Error::Input(format!(
                "{} caps for {} edges",
                caps.len(),
                edges.len()
            )));
        }
        out.clear();
        if edges.len() >= PARALLEL_MIN_EDGES {
            edges
                .par_iter()
                .zip(caps)
                .map(|(q, &c)| self.evaluate_one_capped(q, c))
                .collect_into_vec(out);
        } else {
            out.extend(
                edges
                    .iter()
                    .zip(caps)
                    .map(|(q, &c)| self.evaluate_one_capped(q, c)),
            );
        }
        Ok(())
    }
}
