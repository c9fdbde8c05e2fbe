//! Fields derived through the same exact EDT (D2): sulcal depth (distance into the brain
//! from its closed outer hull, for entry selection, D7) and target shells.

use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use glam::DVec3;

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
    Ok(sulcal_depth_with_hull(brain, grid, closing_radius_mm, gpu)?.0)
}

/// [`sulcal_depth`] and the [`ClosedHull`] it measured from (the same closing; entry
/// selection needs both, and the closing is most of the work).
pub fn sulcal_depth_with_hull(
    brain: &[bool],
    grid: &Grid,
    closing_radius_mm: f64,
    gpu: Option<&GpuContext>,
) -> Result<(Vec<f32>, ClosedHull)> {
    check_closing(brain, grid, closing_radius_mm)?;
    let pipeline = gpu.map(EdtPipeline::new).transpose()?;
    let gpu = gpu.zip(pipeline.as_ref());
    let sp = grid.spacing();
    let spacing = [sp.x, sp.y, sp.z];
    let r = closing_radius_mm as f32;
    // Padding in voxels per side: beyond r of any brain voxel, so never dilated.
    let (pad, pd, padded_len) = padding(grid, closing_radius_mm)?;
    let [nx, ny, nz] = grid.dims;
    let pidx =
        |i: usize, j: usize, k: usize| (i + pad[0]) + pd[0] * ((j + pad[1]) + pd[1] * (k + pad[2]));
    let outside_hull = outside_hull_padded(brain, grid, pad, pd, padded_len, spacing, r, gpu)?;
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
    let hull = ClosedHull {
        outside: outside_hull,
        pad,
        dims: pd,
        spacing,
    };
    Ok((out, hull))
}

/// The voxels of the grid padded by `pad` (dims `pd`) outside the brain's closed hull.
#[allow(clippy::too_many_arguments)]
fn outside_hull_padded(
    brain: &[bool],
    grid: &Grid,
    pad: [usize; 3],
    pd: [usize; 3],
    padded_len: usize,
    spacing: [f64; 3],
    r: f32,
    gpu: Option<(&GpuContext, &EdtPipeline)>,
) -> Result<Vec<bool>> {
    let [nx, ny, nz] = grid.dims;
    let pidx =
        |i: usize, j: usize, k: usize| (i + pad[0]) + pd[0] * ((j + pad[1]) + pd[1] * (k + pad[2]));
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
    Ok(outside_hull)
}

/// The inputs of a closing: a brain mask of the grid's size, a valid grid and a ball
/// radius in [0, 1000] mm.
fn check_closing(brain: &[bool], grid: &Grid, closing_radius_mm: f64) -> Result<()> {
    check_len("brain mask", brain.len(), grid)?;
    grid.validate()?;
    if !(closing_radius_mm.is_finite() && (0.0..=1e3).contains(&closing_radius_mm)) {
        return Err(Error::Param {
            name: "closing_radius_mm",
            msg: format!("{closing_radius_mm} is outside [0, 1000]"),
        });
    }
    Ok(())
}

/// Padding (voxels per side) and padded dims for a closing of radius `closing_radius_mm`,
/// checked against the size limit.
fn padding(grid: &Grid, closing_radius_mm: f64) -> Result<([usize; 3], [usize; 3], usize)> {
    let sp = grid.spacing();
    let spacing = [sp.x, sp.y, sp.z];
    let pad: [usize; 3] =
        std::array::from_fn(|a| (closing_radius_mm / spacing[a]).ceil() as usize + 1);
    let [nx, ny, nz] = grid.dims;
    let pd = [nx + 2 * pad[0], ny + 2 * pad[1], nz + 2 * pad[2]];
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
    Ok((pad, pd, padded_len))
}

/// Closing radius (mm) of the brain's outer hull for the sulcal depth of entries (D7).
pub const HULL_CLOSING_RADIUS_MM: f64 = 10.0;

/// The brain's closed hull (the closing of the brain mask with a ball, as in
/// [`sulcal_depth`]) on the grid padded by more than the radius on every side, for
/// sub-voxel depths ([`ClosedHull::depth_mm`]).
#[derive(Clone, Debug)]
pub struct ClosedHull {
    /// Per padded voxel: outside the hull.
    outside: Vec<bool>,
    pad: [usize; 3],
    dims: [usize; 3],
    spacing: [f64; 3],
}

impl ClosedHull {
    /// The closed hull of `brain` on `grid` with a ball of `closing_radius_mm`; on the CPU.
    pub fn new(brain: &[bool], grid: &Grid, closing_radius_mm: f64) -> Result<ClosedHull> {
        check_closing(brain, grid, closing_radius_mm)?;
        let (pad, pd, padded_len) = padding(grid, closing_radius_mm)?;
        let sp = grid.spacing();
        let spacing = [sp.x, sp.y, sp.z];
        let outside = outside_hull_padded(
            brain,
            grid,
            pad,
            pd,
            padded_len,
            spacing,
            closing_radius_mm as f32,
            None,
        )?;
        Ok(ClosedHull {
            outside,
            pad,
            dims: pd,
            spacing,
        })
    }

    /// Sub-voxel sulcal depth (mm) of the point `v`, in voxel coordinates of the
    /// unpadded grid: the distance from it to the nearest point outside the hull, the
    /// outside being the union of the cubes (one voxel, centred on the voxel centres)
    /// of the voxels outside the hull; per-axis spacing. `search_mm` bounds the search
    /// (pass the voxel-centre depth plus the distance from `v` to that centre); the
    /// result is `search_mm` when nothing outside is nearer. 0 for a point outside.
    pub fn depth_mm(&self, v: DVec3, search_mm: f64) -> f64 {
        let (s, d) = (self.spacing, self.dims);
        let v = v + DVec3::new(self.pad[0] as f64, self.pad[1] as f64, self.pad[2] as f64);
        let mut best = search_mm.max(0.0);
        let r: [i64; 3] = std::array::from_fn(|a| (best / s[a]).ceil() as i64 + 1);
        let c: [i64; 3] = std::array::from_fn(|a| v[a].round() as i64);
        for k in (c[2] - r[2]).max(0)..=(c[2] + r[2]).min(d[2] as i64 - 1) {
            for j in (c[1] - r[1]).max(0)..=(c[1] + r[1]).min(d[1] as i64 - 1) {
                for i in (c[0] - r[0]).max(0)..=(c[0] + r[0]).min(d[0] as i64 - 1) {
                    let q = [i, j, k];
                    let idx = i as usize + d[0] * (j as usize + d[1] * k as usize);
                    if !self.outside[idx] {
                        continue;
                    }
                    let mut s2 = 0.0;
                    for a in 0..3 {
                        let lo = q[a] as f64 - 0.5;
                        let hi = q[a] as f64 + 0.5;
                        let g = (lo - v[a]).max(v[a] - hi).max(0.0) * s[a];
                        s2 += g * g;
                    }
                    best = best.min(s2.sqrt());
                }
            }
        }
        best
    }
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

#[cfg(test)]
mod hull_tests {
    use super::*;

    /// A slab brain (k ≤ 29) with a slot one voxel wide and five deep at i = 20.
    #[test]
    fn sub_voxel_depth_in_a_slot_and_on_a_crown() {
        let g = Grid::axis_aligned([40, 40, 40], DVec3::ONE, DVec3::ZERO);
        let mut brain = vec![false; g.len()];
        for k in 0..40 {
            for j in 0..40 {
                for i in 0..40 {
                    let slot = i == 20 && (25..=29).contains(&k);
                    brain[g.index(i, j, k)] =
                        k <= 29 && (2..38).contains(&i) && (2..38).contains(&j) && k >= 2 && !slot;
                }
            }
        }
        let h = ClosedHull::new(&brain, &g, 4.0).unwrap();
        let d = |x: f64, y: f64, z: f64| h.depth_mm(DVec3::new(x, y, z), 20.0);
        // The discrete closing leaves the slot's top voxel (k = 29) outside the hull
        // (it is within r of a voxel more than r from the brain), so the hull's face
        // over the slot is at 28.5 and the floor's surface point at 24.5 is 4 mm deep.
        assert!(
            (d(20.0, 20.0, 24.5) - 4.0).abs() < 1e-12,
            "{}",
            d(20.0, 20.0, 24.5)
        );
        // On a crown the surface point lies on the hull: depth 0; half a voxel in, 0.5.
        assert!(d(10.0, 20.0, 29.5).abs() < 1e-12);
        assert!((d(10.0, 20.0, 29.0) - 0.5).abs() < 1e-12);
        // Continuous: a point moving up the slot's wall loses depth linearly.
        assert!((d(20.0, 20.0, 26.25) - 2.25).abs() < 1e-12);
        // Agrees with the voxel-centre field up to the half-voxel offset of the cubes.
        let field = sulcal_depth(&brain, &g, 4.0, None).unwrap();
        let c = field[g.index(20, 20, 24)] as f64;
        assert!((c - 5.0).abs() < 1e-4, "{c}");
        assert!((d(20.0, 20.0, 24.0) - (c - 0.5)).abs() < 1e-4);
    }
}
