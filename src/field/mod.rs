//! Distance fields (D2): per obstacle class, the Euclidean distance in mm from every
//! voxel centre to the nearest voxel centre of that class, and trilinear sampling.

pub mod cpu;
pub mod derived;
pub mod exact;
pub mod gpu;
pub mod ties;

use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::scenario::Scenario;
use crate::volume::{Grid, LabelVolume};

pub use derived::{shell_mask, sulcal_depth};
pub use gpu::EdtPipeline;
pub use ties::TieOrder;
pub mod naive;

/// Distance value meaning "no obstacle of this class anywhere" (and "outside the grid").
pub const FAR: f32 = 1.0e6;

/// One distance field per obstacle class on a common grid.
#[derive(Clone, Debug, PartialEq)]
pub struct DistanceFields {
    pub grid: Grid,
    /// Obstacle class names, in scenario order.
    pub names: Vec<String>,
    /// Distances in mm at voxel centres, one vector per class (layout of [`Grid::index`]).
    pub fields: Vec<Vec<f32>>,
    /// Feature transform: per class and voxel, the linear index of a nearest obstacle
    /// voxel centre ([`cpu::NO_FEATURE`] when the class has none). Empty when the fields
    /// were built without it (exact clearance then refuses them).
    pub features: Vec<Vec<u32>>,
}

impl DistanceFields {
    /// Number of obstacle classes N_o.
    pub fn classes(&self) -> usize {
        self.fields.len()
    }

    /// Fields and feature transforms of one mask per class, on the CPU.
    pub fn from_masks(grid: &Grid, names: &[&str], masks: &[Vec<bool>]) -> Result<Self> {
        let mut fields = Vec::with_capacity(masks.len());
        let mut features = Vec::with_capacity(masks.len());
        for m in masks {
            let (d, f) = cpu::edt_ft(m, grid)?;
            fields.push(d);
            features.push(f);
        }
        Ok(DistanceFields {
            grid: grid.clone(),
            names: names.iter().map(|s| s.to_string()).collect(),
            fields,
            features,
        })
    }

    /// Trilinear distance of class `c` at continuous voxel coordinates `v`.
    #[inline]
    pub fn sample_voxel(&self, c: usize, v: [f64; 3]) -> f32 {
        trilinear(&self.grid.dims, &self.fields[c], v)
    }
}

/// Trilinear interpolation of `data` at continuous voxel coordinates `v`.
///
/// Inside the half-voxel border around the voxel-centre box the coordinate is clamped
/// to the box; farther out the value is [`FAR`] (outside counts as far from obstacles;
/// whether a point is allowed at all is decided by the brain mask, not here).
#[inline]
pub fn trilinear(dims: &[usize; 3], data: &[f32], v: [f64; 3]) -> f32 {
    let mut i0 = [0usize; 3];
    let mut t = [0f32; 3];
    // Step to the upper neighbour along each axis; 0 on the last voxel centre (its
    // weight is 0 there), so values at voxel centres come back exactly.
    let mut step = [0usize; 3];
    let strides = [1, dims[0], dims[0] * dims[1]];
    for a in 0..3 {
        let n = dims[a];
        let x = v[a];
        if !(x >= -0.5 && x <= n as f64 - 0.5) {
            return FAR;
        }
        let x = x.clamp(0.0, (n - 1) as f64);
        let f = x.floor();
        let i = f as usize;
        if i + 1 < n {
            t[a] = (x - f) as f32;
            step[a] = strides[a];
        }
        i0[a] = i;
    }
    let [sx, sy, sz] = step;
    let base = i0[0] + strides[1] * i0[1] + strides[2] * i0[2];
    let c000 = data[base];
    let c100 = data[base + sx];
    let c010 = data[base + sy];
    let c110 = data[base + sx + sy];
    let c001 = data[base + sz];
    let c101 = data[base + sx + sz];
    let c011 = data[base + sy + sz];
    let c111 = data[base + sx + sy + sz];
    let c00 = c000 + (c100 - c000) * t[0];
    let c10 = c010 + (c110 - c010) * t[0];
    let c01 = c001 + (c101 - c001) * t[0];
    let c11 = c011 + (c111 - c011) * t[0];
    let c0 = c00 + (c10 - c00) * t[1];
    let c1 = c01 + (c11 - c01) * t[1];
    c0 + (c1 - c0) * t[2]
}

/// Distance (mm) from every voxel centre of `grid` to the nearest voxel centre where
/// `mask` is true ([`FAR`] where there is none), on the GPU when `gpu` is given (one
/// pipeline built for this call), else on the CPU ([`cpu::edt`]). Both give the same
/// numbers (exactly for isotropic grids).
pub fn edt(mask: &[bool], grid: &Grid, gpu: Option<&GpuContext>) -> Result<Vec<f32>> {
    match gpu {
        Some(ctx) => EdtPipeline::new(ctx)?.run(ctx, mask, grid),
        None => cpu::edt(mask, grid),
    }
}

/// One distance field and feature transform per obstacle class of `scn`
/// (`scn.labels.obstacles`, in order): the distance (mm) from each voxel centre of `vol`
/// to the nearest voxel centre with one of the class's labels, and that voxel centre.
/// GPU when `gpu` is given, else CPU (the same numbers).
pub fn compute_fields(
    scn: &Scenario,
    vol: &LabelVolume,
    gpu: Option<&GpuContext>,
) -> Result<DistanceFields> {
    vol.grid.validate()?;
    if vol.data.len() != vol.grid.len() {
        return Err(Error::Input(format!(
            "label volume holds {} voxels but its grid {:?} has {}",
            vol.data.len(),
            vol.grid.dims,
            vol.grid.len()
        )));
    }
    let pipeline = gpu.map(EdtPipeline::new).transpose()?;
    let mut names = Vec::with_capacity(scn.labels.obstacles.len());
    let mut fields = Vec::with_capacity(scn.labels.obstacles.len());
    let mut features = Vec::with_capacity(scn.labels.obstacles.len());
    for class in &scn.labels.obstacles {
        let mask = vol.mask_of(&class.labels);
        let (d, f) = match (gpu, &pipeline) {
            (Some(ctx), Some(p)) => p.run_ft(ctx, &mask, &vol.grid)?,
            _ => cpu::edt_ft(&mask, &vol.grid)?,
        };
        log::debug!(
            "distance field {:?} (labels {:?}) done",
            class.name,
            class.labels
        );
        names.push(class.name.clone());
        fields.push(d);
        features.push(f);
    }
    Ok(DistanceFields {
        grid: vol.grid.clone(),
        names,
        fields,
        features,
    })
}
