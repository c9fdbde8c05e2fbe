//! CPU edge evaluator: the reference numbers for D5 (cost) and D2 (safe collision).
//!
//! Per element (keep the GPU twin in step with this list):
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
use crate::field::{DistanceFields, FAR};
use crate::scenario::CostParams;
use glam::{DMat3, DMat4, DVec3};

/// Batches at least this large are spread over rayon's threads.
const PARALLEL_MIN_EDGES: usize = 64;

/// Largest g(d): distances at or below r_c (colliding elements) are capped here.
const G_MAX: f64 = 1.0e3;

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
        Ok(CpuEvaluator {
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
        })
    }

    /// Element spacing h (mm).
    pub fn element_spacing(&self) -> f64 {
        self.h
    }

    /// Evaluates one edge (the per-edge body of [`EdgeEvaluator::evaluate`]).
    pub fn evaluate_one(&self, q: &EdgeQuery) -> EdgeEval {
        let n_o = self.fields.classes();
        let h = self.h;
        let mut min_dist = [FAR; MAX_CLASSES];
        let mut collides = false;
        let mut sum_wg = 0.0f64;
        let l = q.arc.length;
        let (k0, k1) = cells(q.s0, l, h);
        for (s_local, w) in elements(q, h) {
            let p = q.arc.point_at(s_local);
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

    fn sample(&self, p: DVec3) -> Sample {
        let v = self.voxel_from_world.transform_point3(p);
        let va = v.to_array();
        let mut vc = [0.0f64; 3];
        let mut i0 = [0usize; 3];
        let mut t = [0.0f64; 3];
        for a in 0..3 {
            let n = self.dims[a];
            let x = if va[a].is_finite() {
                va[a].clamp(0.0, (n - 1) as f64)
            } else {
                0.0
            };
            vc[a] = x;
            if n == 1 {
                i0[a] = 0;
                t[a] = 0.0;
            } else {
                let f = x.floor();
                let mut i = f as usize;
                let mut fr = x - f;
                if i + 1 >= n {
                    i = n - 2;
                    fr = 1.0;
                }
                i0[a] = i;
                t[a] = fr;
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
}
