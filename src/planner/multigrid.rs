//! Obstacle classes on their own grids (D1, D2): each class keeps the grid its voxel
//! centres lie on, with its own EDT there, and edges are evaluated per class on that
//! grid, so no resampling moves an obstacle.
//!
//! [`MultiGridEvaluator`] runs one [`CpuEvaluator`] per class, each on its class's
//! single-class field, all with the same element spacing h (the world's) and so the
//! same elements, and combines them exactly as eq. 3 does across classes:
//! f_D = (1/N_o) Σ_i f_D,i (f_D,i the one-class sum over the same elements), collision
//! when any class collides (then, as for one grid, cost = f_D = ∞ and no distances),
//! the minimum distance of each class from its own evaluator.
//! The safety argument of `cost::cpu` holds per class on its own grid (the corner
//! values are exact distances to that class's voxel centres). The GPU evaluator is not
//! used for such worlds.

use crate::cost::{CpuEvaluator, EdgeEval, EdgeEvaluator, EdgeQuery, MAX_CLASSES};
use crate::error::{Error, Result};
use crate::field::{self, DistanceFields, FAR};
use crate::gpu::GpuContext;
use crate::scenario::CostParams;
use crate::volume::compose::ClassGrid;

use super::World;

/// Gives `world` the own-grid fields of the classes in `own` (index = class; `None`:
/// on the working grid). Nothing changes when every class is on the working grid.
pub fn attach_own_grids(
    world: &mut World,
    own: &[Option<ClassGrid>],
    gpu: Option<&GpuContext>,
) -> Result<()> {
    if own.iter().all(Option::is_none) {
        return Ok(());
    }
    let mut out = Vec::with_capacity(world.fields.classes());
    for c in 0..world.fields.classes() {
        let name = world.fields.names[c].clone();
        let f = match own.get(c).and_then(Option::as_ref) {
            Some(cg) => {
                let (d, ft) = match gpu {
                    Some(ctx) => field::EdtPipeline::new(ctx)?.run_ft(ctx, &cg.mask, &cg.grid)?,
                    None => field::cpu::edt_ft(&cg.mask, &cg.grid)?,
                };
                DistanceFields {
                    grid: cg.grid.clone(),
                    names: vec![name],
                    fields: vec![d],
                    features: vec![ft],
                }
            }
            None => DistanceFields {
                grid: world.fields.grid.clone(),
                names: vec![name],
                fields: vec![world.fields.fields[c].clone()],
                features: world.fields.features.get(c).cloned().into_iter().collect(),
            },
        };
        out.push(f);
    }
    world.class_fields = out;
    Ok(())
}

/// The CPU evaluator of a world: the plain [`CpuEvaluator`] when every class lies on
/// the working grid, else a [`MultiGridEvaluator`].
pub fn evaluator(world: &World) -> Result<Box<dyn EdgeEvaluator + Sync + '_>> {
    evaluator_tightened(world, f64::INFINITY)
}

/// [`evaluator`] with every CPU evaluator [`CpuEvaluator::tightened`] by `tau`
/// (infinite: not tightened).
pub fn evaluator_tightened(world: &World, tau: f64) -> Result<Box<dyn EdgeEvaluator + Sync + '_>> {
    if world.has_own_grids() {
        let mut m = MultiGridEvaluator::new(world)?;
        m.evals = m.evals.into_iter().map(|e| e.tightened(tau)).collect();
        Ok(Box::new(m))
    } else {
        Ok(Box::new(
            CpuEvaluator::new(&world.fields, &world.cost)?.tightened(tau),
        ))
    }
}

/// The cost parameters of a class field: the world's, with the element spacing h of
/// the world reproduced on the class's grid.
fn class_cost(world: &World, f: &DistanceFields) -> CostParams {
    CostParams {
        element_spacing_vox: spacing_vox_for(world.element_spacing, f.grid.spacing().min_element()),
        ..world.cost.clone()
    }
}

/// Evaluators that re-measure the exact clearance of returned paths: one for the
/// world's fields, or one per class on its own grid.
pub fn clearance_evaluators(world: &World) -> Result<Vec<CpuEvaluator<'_>>> {
    if world.has_own_grids() {
        world
            .class_fields
            .iter()
            .map(|f| CpuEvaluator::new(f, &class_cost(world, f)))
            .collect()
    } else {
        Ok(vec![CpuEvaluator::new(&world.fields, &world.cost)?])
    }
}

/// The exact minimum distance per class over a path, from [`clearance_evaluators`].
pub fn path_min_dist(evs: &[CpuEvaluator<'_>], arcs: &[crate::geometry::Arc]) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for e in evs {
        out.extend(e.path_min_dist(arcs)?);
    }
    Ok(out)
}

/// An `element_spacing_vox` for a grid of smallest spacing `m` that gives exactly h.
fn spacing_vox_for(h: f64, m: f64) -> f64 {
    let v = h / m;
    let mut best = v;
    for d in [0i64, 1, -1, 2, -2, 3, -3] {
        let c = f64::from_bits((v.to_bits() as i64 + d) as u64);
        if c * m == h {
            return c;
        }
        if (c * m - h).abs() < (best * m - h).abs() {
            best = c;
        }
    }
    best
}

/// Per-class CPU evaluation on each class's own grid (see the module docs).
#[derive(Debug)]
pub struct MultiGridEvaluator<'a> {
    evals: Vec<CpuEvaluator<'a>>,
    a1: f64,
    a2: f64,
}

impl<'a> MultiGridEvaluator<'a> {
    /// Builds the evaluator of a world with own-grid classes.
    pub fn new(world: &'a World) -> Result<Self> {
        let n_o = world.class_fields.len();
        if n_o == 0 || n_o > MAX_CLASSES {
            return Err(Error::Input(format!(
                "edge evaluation supports 1 to {MAX_CLASSES} obstacle classes, got {n_o}"
            )));
        }
        let h = world.element_spacing;
        let evals = world
            .class_fields
            .iter()
            .map(|f| CpuEvaluator::new(f, &class_cost(world, f)))
            .collect::<Result<Vec<_>>>()?;
        if let Some(e) = evals.iter().find(|e| e.element_spacing() != h) {
            return Err(Error::Input(format!(
                "element spacing {} mm cannot be reproduced on a class grid ({} mm)",
                h,
                e.element_spacing()
            )));
        }
        Ok(MultiGridEvaluator {
            evals,
            a1: world.cost.a1,
            a2: world.cost.a2,
        })
    }
}

impl EdgeEvaluator for MultiGridEvaluator<'_> {
    fn evaluate(&self, edges: &[EdgeQuery], out: &mut Vec<EdgeEval>) -> Result<()> {
        let n_o = self.evals.len() as f64;
        let mut per: Vec<Vec<EdgeEval>> = Vec::with_capacity(self.evals.len());
        for e in &self.evals {
            let mut r = Vec::new();
            e.evaluate(edges, &mut r)?;
            per.push(r);
        }
        out.clear();
        out.extend(edges.iter().enumerate().map(|(k, q)| {
            let mut min_dist = [FAR; MAX_CLASSES];
            let mut f_d = 0.0;
            let mut collides = false;
            for (c, r) in per.iter().enumerate() {
                min_dist[c] = r[k].min_dist[0];
                f_d += r[k].f_d;
                collides |= r[k].collides;
            }
            let f_d = f_d / n_o;
            if collides {
                // As the single-grid evaluator reports a colliding edge.
                return EdgeEval {
                    cost: f64::INFINITY,
                    f_d: f64::INFINITY,
                    min_dist: [FAR; MAX_CLASSES],
                    collides,
                    elements: per[0][k].elements,
                };
            }
            EdgeEval {
                cost: self.a1 * q.arc.length / q.l_min + self.a2 * f_d,
                f_d,
                min_dist,
                collides,
                elements: per[0][k].elements,
            }
        }));
        Ok(())
    }
}
