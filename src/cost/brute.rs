//! Brute-force, literal evaluator of eq. (3): the reference baseline of `needleplan
//! bench`. No distance field: each element's distance to a class is the minimum over
//! that class's obstacle voxel centres of the exact Euclidean distance (world mm).
//!
//! Elements, weights and the arc are those of [`super::cpu`] (same cells of global
//! arc length, same midpoints), so the two evaluators differ only in how d is found.
//! Only voxels inside a box that surely holds every voxel centre within ε_d are
//! visited (a cheap bound: g(d) does not change beyond ε_d, and r_c < ε_d); the
//! distance of a class with no voxel centre in the box is reported as ε_d.
//! Collision: some element has d ≤ r_c (exactly at the element point; the fast
//! evaluator is deliberately conservative by the cell's half length, see `cpu.rs`).

use glam::{DMat4, DVec3};

use super::cpu::{cells, elements};
use super::{EdgeEval, EdgeEvaluator, EdgeQuery, MAX_CLASSES};
use crate::error::{Error, Result};
use crate::field::FAR;
use crate::scenario::{CostParams, Scenario};
use crate::volume::{Grid, LabelVolume};

/// Largest g(d) (the same cap as the CPU evaluator).
const G_MAX: f64 = 1.0e3;

/// The literal evaluator over the obstacle masks of a label volume.
#[derive(Debug)]
pub struct BruteEvaluator {
    grid: Grid,
    masks: Vec<Vec<bool>>,
    voxel_from_world: DMat4,
    /// Half-widths (voxels) of the index box that holds every point within ε_d.
    reach: [f64; 3],
    h: f64,
    a1: f64,
    a2: f64,
    eps: f64,
    r_c: f64,
}

/// One element's exact distances and its smallest margin |d − r_c|.
#[derive(Clone, Copy, Debug)]
pub struct BruteEdge {
    /// The evaluation in the same form as the fast evaluators'.
    pub eval: EdgeEval,
    /// min over elements and classes of |d − r_c| (mm): how close the collision
    /// decision is to flipping.
    pub margin: f64,
}

impl BruteEvaluator {
    /// Builds the evaluator from the scenario's obstacle classes. Errors as
    /// [`super::CpuEvaluator::new`] on the class count.
    pub fn new(scn: &Scenario, vol: &LabelVolume, cost: &CostParams) -> Result<Self> {
        let n_o = scn.labels.obstacles.len();
        if n_o == 0 || n_o > MAX_CLASSES {
            return Err(Error::Input(format!(
                "edge evaluation supports 1 to {MAX_CLASSES} obstacle classes, got {n_o}"
            )));
        }
        vol.grid.validate()?;
        let masks = scn
            .labels
            .obstacles
            .iter()
            .map(|c| vol.mask_of(&c.labels))
            .collect();
        let vfw = vol.grid.voxel_from_world();
        // |Δi| ≤ ‖row i of the linear part‖ · ‖Δx‖.
        let rows = glam::DMat3::from_mat4(vfw).transpose();
        let eps = cost.epsilon_d;
        let reach = [
            rows.x_axis.length() * eps,
            rows.y_axis.length() * eps,
            rows.z_axis.length() * eps,
        ];
        Ok(BruteEvaluator {
            voxel_from_world: vfw,
            grid: vol.grid.clone(),
            masks,
            reach,
            h: cost.element_spacing_vox * vol.grid.spacing().min_element(),
            a1: cost.a1,
            a2: cost.a2,
            eps,
            r_c: cost.r_c,
        })
    }

    /// Exact distance (mm) from `p` to the nearest voxel centre of class `c`, or ε_d
    /// when none lies within ε_d.
    pub fn distance(&self, c: usize, p: DVec3) -> f64 {
        self.distance_within(c, p, self.eps)
    }

    /// Exact distance (mm) from `p` to the nearest voxel centre of class `c` when it is
    /// at most `reach` mm, else `reach`: every voxel of the mask in a box holding the
    /// ball of `reach` is visited.
    pub fn distance_within(&self, c: usize, p: DVec3, reach: f64) -> f64 {
        let v = self.voxel_from_world.transform_point3(p).to_array();
        let d = self.grid.dims;
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        let scale = reach / self.eps;
        for a in 0..3 {
            let r = self.reach[a] * scale;
            let l = (v[a] - r).ceil().max(0.0);
            let u = (v[a] + r).floor().min((d[a] - 1) as f64);
            if l.is_nan() || u.is_nan() || l > u {
                return reach;
            }
            lo[a] = l as usize;
            hi[a] = u as usize;
        }
        let mask = &self.masks[c];
        let eps2 = reach * reach;
        let mut best = eps2;
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                let row = d[0] * (j + d[1] * k);
                for i in lo[0]..=hi[0] {
                    if mask[row + i] {
                        let q = self.grid.world([i, j, k]);
                        best = best.min(q.distance_squared(p));
                    }
                }
            }
        }
        best.sqrt()
    }

    /// The smallest distance (mm) to class `c` over samples every `step` mm (and the
    /// ends) of the path `arcs`, exact at each sample when at most `reach`, else
    /// `reach`: the independent check of the exact continuous clearance.
    pub fn sampled_min(
        &self,
        c: usize,
        arcs: &[crate::geometry::Arc],
        step: f64,
        reach: f64,
    ) -> f64 {
        let mut best = reach;
        for a in arcs {
            let n = (a.length / step).ceil().max(1.0) as usize;
            for i in 0..=n {
                let p = a.point_at(a.length * i as f64 / n as f64);
                best = best.min(self.distance_within(c, p, best));
            }
        }
        best
    }

    /// Number of obstacle classes.
    pub fn classes(&self) -> usize {
        self.masks.len()
    }

    /// Evaluates one edge literally.
    pub fn evaluate_one(&self, q: &EdgeQuery) -> BruteEdge {
        let n_o = self.masks.len();
        let h = self.h;
        let mut min_dist = [FAR; MAX_CLASSES];
        let mut collides = false;
        let mut margin = f64::INFINITY;
        let mut sum_wg = 0.0;
        let l = q.arc.length;
        let (k0, k1) = cells(q.s0, l, h);
        for (s_local, w) in elements(q, h) {
            let p = q.arc.point_at(s_local);
            let mut gsum = 0.0;
            for (c, md) in min_dist.iter_mut().enumerate().take(n_o) {
                let d = self.distance(c, p);
                if d <= self.r_c {
                    collides = true;
                }
                margin = margin.min((d - self.r_c).abs());
                *md = md.min(d as f32);
                let den = d.min(self.eps) - self.r_c;
                gsum += if den > 0.0 {
                    ((self.eps - self.r_c) / den).min(G_MAX)
                } else {
                    G_MAX
                };
            }
            sum_wg += w * gsum / n_o as f64;
        }
        let f_d = sum_wg / q.l_min;
        BruteEdge {
            eval: EdgeEval {
                cost: self.a1 * l / q.l_min + self.a2 * f_d,
                f_d,
                min_dist,
                collides,
                elements: (k1 - k0) as u32,
            },
            margin,
        }
    }
}

impl EdgeEvaluator for BruteEvaluator {
    fn evaluate(&self, edges: &[EdgeQuery], out: &mut Vec<EdgeEval>) -> Result<()> {
        out.clear();
        out.extend(edges.iter().map(|q| self.evaluate_one(q).eval));
        Ok(())
    }
}
