//! Distance fields (D2): per obstacle class, the Euclidean distance in mm from every
//! voxel centre to the nearest voxel centre of that class, and trilinear sampling.

pub mod naive;

use crate::volume::Grid;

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
}

impl DistanceFields {
    /// Number of obstacle classes N_o.
    pub fn classes(&self) -> usize {
        self.fields.len()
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
    for a in 0..3 {
        let n = dims[a];
        let x = v[a];
        if !(x >= -0.5 && x <= n as f64 - 0.5) {
            return FAR;
        }
        let x = x.clamp(0.0, (n - 1) as f64);
        let f = x.floor();
        let mut i = f as usize;
        let mut frac = (x - f) as f32;
        if i + 1 >= n {
            if n == 1 {
                frac = 0.0;
            } else {
                i = n - 2;
                frac = 1.0;
            }
        }
        i0[a] = i;
        t[a] = frac;
    }
    let nx = dims[0];
    let nxy = dims[0] * dims[1];
    let sx = usize::from(dims[0] > 1);
    let sy = if dims[1] > 1 { nx } else { 0 };
    let sz = if dims[2] > 1 { nxy } else { 0 };
    let base = i0[0] + nx * i0[1] + nxy * i0[2];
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
