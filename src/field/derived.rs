//! Fields derived through the same exact EDT (D2): sulcal depth (distance into the brain
//! from its closed outer hull, for entry selection, D7) and target shells.

use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::volume::Grid;

use super::{cpu, EdtPipeline};

/// Slack (mm) on threshold comparisons of distances, so that values such as √100 = 10
/// compare the same on CPU and GPU.
const TOL_MM: f32 = 1e-4;

/// EDT (mm) on a bare `dims`/`spacing` grid, on the GPU when a pipeline is given.
fn edt_mm(
    mask: &[bool],
    dims: [usize; 3],
    spacing: [f64; 3],
    gpu: Option<(&GpuContext, &EdtPipeline)>,
) -> Result<Vec<f32>> {
    let mut d = match gpu {
        Some((ctx, p)) => p.run_raw(ctx, mask, dims, spacing)?,
        None => cpu::edt_squared_raw(mask, dims, spacing)?,
    };
    cpu::sqrt_in_place(&mut d);
    Ok(d)
}

fn check_len(what: &str, len: usize, grid: &Grid) -> Result<()> {
    if len == grid.len() {
        Ok(())
    } else {
        Err(Error::Input(format!(
            "{what} has {len} voxels but the grid {:?} has {}",
            grid.dims,
            grid.len()
        )))
    }
}

/// Sulcal depth (mm) of every brain voxel: the distance from its centre to the nearest
/// voxel centre outside the brain's closed outer hull; 0 outside the brain.
///
/// The hull is the morphological closing of `brain` with a ball of
/// `closing_radius_mm` (≈ 10 mm bridges sulci but not the brain's overall shape),
/// computed with EDTs: dilate (distance to the brain ≤ r), then erode (distance to the
/// outside of the dilation > r). The grid is padded by more than r on every side first,
/// so the brain touching the grid's border is handled as if the outside continued. A
/// voxel on a gyral crown gets about one voxel spacing; one at the bottom of a sulcus
/// several mm. `closing_radius_mm` must be finite and ≥ 0 (0 gives the distance to the
/// nearest non-brain voxel).
pub fn sulcal_depth(
    brain: &[bool],
    grid: &Grid,
    closing_radius_mm: f64,
    gpu: Option<&GpuContext>,
) -> Result<Vec<f32>> {
    check_len("brain mask", brain.len(), grid)?;
    grid.validate()?;
    if !(closing_radius_mm.is_finite() && (0.0..=1e3).contains(&closing_radius_mm)) {
        return Err(Error::Param {
            name: "closing_radius_mm",
            msg: format!("{closing_radius_mm} is outside [0, 1000]"),
        });
    }
    let pipeline = gpu.map(EdtPipeline::new).transpose()?;
    let gpu = gpu.zip(pipeline.as_ref());
    let sp = grid.spacing();
    let spacing = [sp.x, sp.y, sp.z];
    let r = closing_radius_mm as f32;
    // Padding in voxels per side: beyond r of any brain voxel, so never dilated.
    let pad: [usize; 3] =
        std::array::from_fn(|a| (closing_radius_mm / spacing[a]).ceil() as usize + 1);
    let [nx, ny, nz] = grid.dims;
    let pd = [nx + 2 * pad[0], ny + 2 * pad[1], nz + 2 * pad[2]];
    let pidx =
        |i: usize, j: usize, k: usize| (i + pad[0]) + pd[0] * ((j + pad[1]) + pd[1] * (k + pad[2]));
    let padded_len = pd[0]
        .checked_mul(pd[1])
        .and_then(|v| v.checked_mul(pd[2]))
        .filter(|&n| n <= 1 << 31)
        .ok_or_else(|| Error::Param {
            name: "closing_radius_mm",
            msg: format!(
                "{closing_radius_mm} mm pads the {:?} grid to {pd:?} voxels, too many",
                grid.dims
            ),
        })?;
    let mut padded = vec![false; padded_len];
    for k in 0..nz {
        for j in 0..ny {
            let src = nx * (j + ny * k);
            let dst = pidx(0, j, k);
            padded[dst..dst + nx].copy_from_slice(&brain[src..src + nx]);
        }
    }
    // Dilation: within r of the brain. Its complement is the seed of the erosion.
    let to_brain = edt_mm(&padded, pd, spacing, gpu)?;
    let not_dilated: Vec<bool> = to_brain.iter().map(|&d| d > r + TOL_MM).collect();
    drop(to_brain);
    // Erosion of the dilation: farther than r from its outside = the closed hull.
    let to_outside = edt_mm(&not_dilated, pd, spacing, gpu)?;
    drop(not_dilated);
    let outside_hull: Vec<bool> = to_outside.iter().map(|&d| d <= r + TOL_MM).collect();
    drop(to_outside);
    let depth = edt_mm(&outside_hull, pd, spacing, gpu)?;
    let mut out = vec![0f32; grid.len()];
    for k in 0..nz {
        for j in 0..ny {
            let dst = nx * (j + ny * k);
            let src = pidx(0, j, k);
            for i in 0..nx {
                if brain[dst + i] {
                    out[dst + i] = depth[src + i];
                }
            }
        }
    }
    Ok(out)
}

/// The voxels of `free` whose centre lies within `min_mm..=max_mm` (distance from the
/// nearest voxel centre of `label_mask`), e.g. a target shell "within 1–4 mm of the
/// fornix". Needs `0 ≤ min_mm ≤ max_mm`, finite.
pub fn shell_mask(
    label_mask: &[bool],
    free: &[bool],
    grid: &Grid,
    min_mm: f64,
    max_mm: f64,
    gpu: Option<&GpuContext>,
) -> Result<Vec<bool>> {
    check_len("label mask", label_mask.len(), grid)?;
    check_len("free mask", free.len(), grid)?;
    if !(min_mm.is_finite() && max_mm.is_finite() && min_mm >= 0.0 && min_mm <= max_mm) {
        return Err(Error::Param {
            name: "shell",
            msg: format!("need 0 ≤ min_mm ≤ max_mm, got {min_mm}..{max_mm}"),
        });
    }
    let d = super::edt(label_mask, grid, gpu)?;
    let (lo, hi) = (min_mm as f32 - TOL_MM, max_mm as f32 + TOL_MM);
    Ok(d.iter()
        .zip(free)
        .map(|(&d, &f)| f && d >= lo && d <= hi)
        .collect())
}
