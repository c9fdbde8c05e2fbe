//! Edge cost (D5, eq. 1–3) and clearance behind one batch interface (D9).
//!
//! A planner gathers candidate edges as [`EdgeQuery`]s; an [`EdgeEvaluator`] (CPU
//! here, GPU later with the same numbers) returns one [`EdgeEval`] per edge.
//!
//! Elements sit on a grid of *global* arc length: the path's arc length is cut into
//! cells `[k·h, (k+1)·h)` (h = `element_spacing_vox` × smallest voxel spacing). An edge
//! covering `[s0, s0 + L)` owns, for every cell it touches, the weight
//! `w_k = |cell ∩ [s0, s0+L)|` and evaluates that cell's element at the cell midpoint
//! `(k + ½)h` on its own (extended) arc. Then, with L_min the straight entry→target
//! distance,
//!
//! * f_L = L / L_min,
//! * f_D = (1 / L_min) · Σ_k w_k · (1/N_o) Σ_i g(d_ik), g(d) = (ε_d − r_c)/(min(d, ε_d) − r_c),
//!
//! so f_D = (L/L_min) · mean g as in D5, a straight path far from everything costs
//! exactly a1 + a2, and a split edge sums to the same cost (both halves evaluate the
//! shared cell at the same point of the same circle).
//!
//! Collision (D2) is decided for the exact distance to obstacle voxel centres, see
//! [`cpu`] for the bound.

pub mod brute;
pub mod cpu;
pub mod gpu;

pub use cpu::CpuEvaluator;
pub use gpu::GpuEvaluator;

use crate::error::Result;
use crate::geometry::Arc;

/// Largest number of obstacle classes an evaluator supports (N_o ≤ 4).
pub const MAX_CLASSES: usize = 4;

/// One candidate edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeQuery {
    /// The edge's geometry (world mm).
    pub arc: Arc,
    /// Arc length (mm) of the path from the entry to this edge's start.
    pub s0: f64,
    /// L_min (mm): straight distance from this path's entry to its target point.
    pub l_min: f64,
}

/// The evaluation of one edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeEval {
    /// c(E) = a1·f_L + a2·f_D of this edge.
    pub cost: f64,
    /// f_D of this edge (D5 normalisation).
    pub f_d: f64,
    /// Smallest interpolated distance (mm) over the edge's elements, per class
    /// (classes beyond N_o hold [`crate::field::FAR`]).
    pub min_dist: [f32; MAX_CLASSES],
    /// True when some element may lie within r_c of some obstacle voxel centre.
    pub collides: bool,
    /// Number of elements evaluated.
    pub elements: u32,
}

/// Evaluates batches of edges.
pub trait EdgeEvaluator {
    /// Clears `out` and fills it with one [`EdgeEval`] per query, in order.
    fn evaluate(&self, edges: &[EdgeQuery], out: &mut Vec<EdgeEval>) -> Result<()>;

    /// [`EdgeEvaluator::evaluate`] with a cost cap per edge (`caps[i]`, cost units; `∞`
    /// for none): an evaluator may stop an edge once its cost is certain to exceed its
    /// cap, and then returns it *capped*: not colliding, with `cost = f_d = ∞`. A caller
    /// gives a cap only where any cost above it means the same to it as no edge (the map
    /// search: a goal edge that cannot beat the best path), so the answers do not depend
    /// on whether the evaluator stops early. The default evaluates every edge in full
    /// (the GPU evaluator; the CPU evaluator stops early).
    fn evaluate_capped(
        &self,
        edges: &[EdgeQuery],
        caps: &[f64],
        out: &mut Vec<EdgeEval>,
    ) -> Result<()> {
        debug_assert_eq!(edges.len(), caps.len());
        self.evaluate(edges, out)
    }
}

/// What a reported cost is, as `summary.json`, `results.json` and `report.html` say it.
/// The edge evaluators take d at each element point from the feature-transform
/// candidate (with exact clearance: the nearest of the features of the 8 voxels around
/// the point, an upper bound on the exact distance), so an edge's cost is at most eq. 3
/// with exact distances; the searches rank and prune with it. Every reported cost is
/// then recounted with the exact distance at every element point
/// (`planner::recount`), the number a brute-force recount gives. The RRT* convergence
/// curves stay in the search's own numbers.
pub const COST_MODEL_NOTE: &str = "cost = eq. 1-3 on the D5 element grid with the exact distance to the nearest obstacle voxel centre at every element point: every reported cost is recounted so (a brute-force recount gives the same number to rounding). The searches rank with a faster estimate (the nearest feature of the 8 voxels around each point, an upper bound on the distance, so a cost at most the exact one); RRT* convergence curves show that estimate. Clearances min_dist_* are exact. With cost.clearance = bound, costs and clearances are the trilinear bound's.";

/// The result of an edge whose evaluation stopped at its cap
/// ([`EdgeEvaluator::evaluate_capped`]) after `elements` elements.
pub fn capped_eval(elements: u32) -> EdgeEval {
    EdgeEval {
        cost: f64::INFINITY,
        f_d: f64::INFINITY,
        min_dist: [crate::field::FAR; MAX_CLASSES],
        collides: false,
        elements,
    }
}
