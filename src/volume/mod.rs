//! Voxel grids and volumes: dimensions, the `world_from_voxel` affine (D1), voxel data.
//!
//! Layout: voxel (i, j, k) lives at `i + nx * (j + ny * k)` (x fastest, as in NIfTI).
//! World coordinates are millimetres, RAS+.

pub mod compose;
pub mod nifti_io;
pub mod phantom;
pub mod resample;

use glam::{DMat4, DVec3};

use crate::error::{Error, Result};

/// The geometry of a voxel grid: its size and where it sits in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Number of voxels along i, j, k.
    pub dims: [usize; 3],
    /// Maps voxel indices (i, j, k, 1) to world millimetres (RAS+).
    pub world_from_voxel: DMat4,
}

impl Grid {
    /// A grid with axis-aligned voxels of `spacing` mm whose voxel (0,0,0) centre is at `origin`.
    pub fn axis_aligned(dims: [usize; 3], spacing: DVec3, origin: DVec3) -> Self {
        let m = DMat4::from_cols(
            glam::DVec4::new(spacing.x, 0.0, 0.0, 0.0),
            glam::DVec4::new(0.0, spacing.y, 0.0, 0.0),
            glam::DVec4::new(0.0, 0.0, spacing.z, 0.0),
            origin.extend(1.0),
        );
        Grid {
            dims,
            world_from_voxel: m,
        }
    }

    /// Checks that the grid is usable: non-empty, finite, invertible affine.
    pub fn validate(&self) -> Result<()> {
        if self.dims.contains(&0) {
            return Err(Error::Input(format!(
                "volume has a zero dimension: {:?}",
                self.dims
            )));
        }
        let a = self.world_from_voxel.to_cols_array();
        if a.iter().any(|v| !v.is_finite()) {
            return Err(Error::Input("volume affine has non-finite entries".into()));
        }
        let sp = self.spacing();
        if sp.min_element() <= 0.0 || !sp.is_finite() {
            return Err(Error::Input(format!(
                "voxel spacing must be positive and finite, got [{}, {}, {}] mm",
                sp.x, sp.y, sp.z
            )));
        }
        let det = self.world_from_voxel.determinant();
        if det.abs() < 1e-12 * sp.x * sp.y * sp.z || !det.is_finite() {
            return Err(Error::Input("volume affine is singular".into()));
        }
        Ok(())
    }

    /// Total number of voxels.
    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// True when the grid has no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Linear index of voxel (i, j, k).
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Linear index of voxel `v` given with signed indices (a voxel plus an offset),
    /// `None` when it lies outside the grid.
    #[inline]
    pub fn index_signed(&self, v: [i64; 3]) -> Option<usize> {
        let inside = (0..3).all(|a| v[a] >= 0 && (v[a] as u64) < self.dims[a] as u64);
        inside.then(|| self.index(v[0] as usize, v[1] as usize, v[2] as usize))
    }

    /// Voxel (i, j, k) of a linear index.
    #[inline]
    pub fn ijk(&self, idx: usize) -> [usize; 3] {
        let nx = self.dims[0];
        let ny = self.dims[1];
        [idx % nx, (idx / nx) % ny, idx / (nx * ny)]
    }

    /// Voxel spacing in mm along i, j, k (lengths of the affine's columns).
    pub fn spacing(&self) -> DVec3 {
        DVec3::new(
            self.world_from_voxel.x_axis.truncate().length(),
            self.world_from_voxel.y_axis.truncate().length(),
            self.world_from_voxel.z_axis.truncate().length(),
        )
    }

    /// Maps world millimetres to continuous voxel coordinates.
    pub fn voxel_from_world(&self) -> DMat4 {
        self.world_from_voxel.inverse()
    }

    /// World position (mm) of the centre of voxel (i, j, k).
    #[inline]
    pub fn world(&self, ijk: [usize; 3]) -> DVec3 {
        self.world_from_voxel.transform_point3(DVec3::new(
            ijk[0] as f64,
            ijk[1] as f64,
            ijk[2] as f64,
        ))
    }

    /// True when the continuous voxel coordinate lies within the voxel-centre box.
    #[inline]
    pub fn contains_voxel_point(&self, v: DVec3) -> bool {
        v.x >= 0.0
            && v.y >= 0.0
            && v.z >= 0.0
            && v.x <= (self.dims[0] - 1) as f64
            && v.y <= (self.dims[1] - 1) as f64
            && v.z <= (self.dims[2] - 1) as f64
    }

    /// Nearest voxel to a world point, or `None` outside the grid.
    pub fn nearest_voxel(&self, p_world: DVec3) -> Option<[usize; 3]> {
        let v = self.voxel_from_world().transform_point3(p_world).round();
        if v.x < 0.0 || v.y < 0.0 || v.z < 0.0 {
            return None;
        }
        let ijk = [v.x as usize, v.y as usize, v.z as usize];
        (ijk[0] < self.dims[0] && ijk[1] < self.dims[1] && ijk[2] < self.dims[2]).then_some(ijk)
    }

    /// The largest distance (mm) between two voxel centres of the grid (its diagonal).
    pub fn diagonal_mm(&self) -> f64 {
        let far = self.world([self.dims[0] - 1, self.dims[1] - 1, self.dims[2] - 1]);
        (far - self.world([0, 0, 0])).length()
    }
}

/// A grid with one value per voxel.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume<T> {
    pub grid: Grid,
    pub data: Vec<T>,
}

/// Integer labels (any NIfTI integer type widens into `u32`).
pub type LabelVolume = Volume<u32>;
/// Float maps such as distance fields (mm).
pub type FloatVolume = Volume<f32>;

impl<T: Copy> Volume<T> {
    /// A volume filled with `value`.
    pub fn filled(grid: Grid, value: T) -> Self {
        let n = grid.len();
        Volume {
            grid,
            data: vec![value; n],
        }
    }

    /// Value at voxel (i, j, k).
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> T {
        self.data[self.grid.index(i, j, k)]
    }

    /// A new volume on the same grid with `f` applied to each voxel.
    pub fn map<U>(&self, f: impl Fn(T) -> U) -> Volume<U> {
        Volume {
            grid: self.grid.clone(),
            data: self.data.iter().map(|&v| f(v)).collect(),
        }
    }
}

impl LabelVolume {
    /// Number of voxels carrying `label`.
    pub fn count(&self, label: u32) -> usize {
        self.data.iter().filter(|&&v| v == label).count()
    }

    /// Volume of `label` in millilitres.
    pub fn volume_ml(&self, label: u32) -> f64 {
        let s = self.grid.spacing();
        self.count(label) as f64 * s.x * s.y * s.z / 1000.0
    }

    /// A mask of voxels whose label is in `labels`.
    pub fn mask_of(&self, labels: &[u32]) -> Vec<bool> {
        self.data.iter().map(|v| labels.contains(v)).collect()
    }

    /// Mean world position (mm) of voxels satisfying `keep`, or `None` if none do.
    pub fn centroid_where(&self, keep: impl Fn(u32, DVec3) -> bool) -> Option<DVec3> {
        let mut sum = DVec3::ZERO;
        let mut n = 0usize;
        for (idx, &v) in self.data.iter().enumerate() {
            let p = self.grid.world(self.grid.ijk(idx));
            if keep(v, p) {
                sum += p;
                n += 1;
            }
        }
        (n > 0).then(|| sum / n as f64)
    }
}
