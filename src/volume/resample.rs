//! Masks from files on their own grids (D1): reading a mask (labels, any non-zero
//! value, or a probabilistic map with a threshold), reading it onto a working grid by
//! nearest neighbour at each working voxel centre (world mm), and whether two grids
//! overlap at all.
//!
//! Nearest neighbour: a working voxel centre `x` takes the value of the mask's voxel
//! whose index is `round(voxel_from_world(x))`, false when that lies outside the mask's
//! grid. On a grid that coincides with the working grid (same dimensions, affines
//! within 1e-6 mm) this is the identity, so a mask on the working grid is used as is.

use std::path::Path;

use glam::DVec3;

use super::{nifti_io, Grid};
use crate::error::{Error, Result};
use crate::scenario::MaskSpec;

/// Which values of a file count as "in the mask".
#[derive(Clone, Debug, PartialEq)]
pub enum Select {
    /// Integer labels in this list.
    Labels(Vec<u32>),
    /// Any non-zero value.
    NonZero,
    /// Values ≥ the threshold (probabilistic maps).
    AtLeast(f64),
}

impl Select {
    /// The selection a [`MaskSpec`] asks for.
    pub fn of(spec: &MaskSpec) -> Select {
        match (&spec.threshold, spec.labels.is_empty()) {
            (Some(t), _) => Select::AtLeast(*t),
            (None, false) => Select::Labels(spec.labels.clone()),
            (None, true) => Select::NonZero,
        }
    }
}

/// Reads a mask file on its own grid.
pub fn read_mask(path: &Path, select: &Select) -> Result<(Grid, Vec<bool>)> {
    match select {
        Select::Labels(l) => {
            let v = nifti_io::read_labels(path)?;
            let m = v.mask_of(l);
            Ok((v.grid, m))
        }
        Select::NonZero => {
            let v = nifti_io::read_float(path)?;
            let m = v.data.iter().map(|&x| x != 0.0).collect();
            Ok((v.grid, m))
        }
        Select::AtLeast(t) => {
            let v = nifti_io::read_float(path)?;
            let m = v.data.iter().map(|&x| x as f64 >= *t).collect();
            Ok((v.grid, m))
        }
    }
}

/// True when `a` and `b` are the same grid (dimensions equal, affines within 1e-6 mm).
pub fn coincide(a: &Grid, b: &Grid) -> bool {
    a.dims == b.dims
        && a.world_from_voxel
            .to_cols_array()
            .iter()
            .zip(b.world_from_voxel.to_cols_array().iter())
            .all(|(x, y)| (x - y).abs() <= 1e-6)
}

/// The world-space corners of a grid's voxel box (voxel centres ± half a voxel).
fn corners(g: &Grid) -> [DVec3; 8] {
    let d = g.dims;
    std::array::from_fn(|n| {
        let c = DVec3::new(
            if n & 1 == 0 { -0.5 } else { d[0] as f64 - 0.5 },
            if n & 2 == 0 { -0.5 } else { d[1] as f64 - 0.5 },
            if n & 4 == 0 { -0.5 } else { d[2] as f64 - 0.5 },
        );
        g.world_from_voxel.transform_point3(c)
    })
}

/// True when the voxel boxes of the two grids intersect (separating-axis test on the
/// two oriented boxes: their face normals and the cross products of their edges).
pub fn overlap(a: &Grid, b: &Grid) -> bool {
    let ca = corners(a);
    let cb = corners(b);
    let axes_of = |g: &Grid| {
        let m = g.world_from_voxel;
        [
            m.x_axis.truncate(),
            m.y_axis.truncate(),
            m.z_axis.truncate(),
        ]
    };
    let ea = axes_of(a);
    let eb = axes_of(b);
    let mut axes: Vec<DVec3> = Vec::with_capacity(15);
    // Face normals of a parallelepiped: cross products of its edge pairs.
    for e in [ea, eb] {
        axes.push(e[1].cross(e[2]));
        axes.push(e[2].cross(e[0]));
        axes.push(e[0].cross(e[1]));
    }
    for x in ea {
        for y in eb {
            axes.push(x.cross(y));
        }
    }
    for ax in axes {
        if ax.length_squared() < 1e-18 {
            continue;
        }
        let span = |c: &[DVec3; 8]| {
            c.iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    let t = p.dot(ax);
                    (lo.min(t), hi.max(t))
                })
        };
        let (alo, ahi) = span(&ca);
        let (blo, bhi) = span(&cb);
        if ahi < blo || bhi < alo {
            return false;
        }
    }
    true
}

/// The mask read onto `working` by nearest neighbour (see the module docs).
pub fn nearest_onto(src_grid: &Grid, src: &[bool], working: &Grid) -> Vec<bool> {
    if coincide(src_grid, working) {
        return src.to_vec();
    }
    let m = src_grid.voxel_from_world() * working.world_from_voxel;
    let d = src_grid.dims;
    (0..working.len())
        .map(|i| {
            let [x, y, z] = working.ijk(i);
            let v = m
                .transform_point3(DVec3::new(x as f64, y as f64, z as f64))
                .round();
            if !(v.x >= 0.0 && v.y >= 0.0 && v.z >= 0.0) {
                return false;
            }
            let (a, b, c) = (v.x as usize, v.y as usize, v.z as usize);
            a < d[0] && b < d[1] && c < d[2] && src[a + d[0] * (b + d[1] * c)]
        })
        .collect()
}

/// Reads the mask of `spec` (path resolved by the caller) onto `working`; warns on
/// stderr, naming `what`, when its grid does not overlap the working grid at all.
pub fn load_onto(path: &Path, spec: &MaskSpec, working: &Grid, what: &str) -> Result<Vec<bool>> {
    let (g, m) = read_mask(path, &Select::of(spec))?;
    g.validate()
        .map_err(|e| Error::Input(format!("{what} {}: {e}", path.display())))?;
    warn_if_apart(&g, working, what, path);
    Ok(nearest_onto(&g, &m, working))
}

/// Prints a warning when `g` does not overlap the working grid.
pub fn warn_if_apart(g: &Grid, working: &Grid, what: &str, path: &Path) {
    if !overlap(g, working) {
        eprintln!(
            "warning: {what} {}: its grid does not overlap the working grid; it selects nothing",
            path.display()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat3, DMat4, DQuat};

    fn oblique(dims: [usize; 3], sp: f64, angle: f64, origin: DVec3) -> Grid {
        let lin = DMat3::from_quat(DQuat::from_axis_angle(
            DVec3::new(1.0, 2.0, 3.0).normalize(),
            angle,
        )) * sp;
        Grid {
            dims,
            world_from_voxel: DMat4::from_cols(
                lin.x_axis.extend(0.0),
                lin.y_axis.extend(0.0),
                lin.z_axis.extend(0.0),
                origin.extend(1.0),
            ),
        }
    }

    #[test]
    fn nearest_neighbour_is_the_identity_on_the_same_grid_and_exact_on_a_finer_one() {
        let g = Grid::axis_aligned([6, 5, 4], DVec3::splat(2.0), DVec3::new(-5.0, -4.0, -3.0));
        let m: Vec<bool> = (0..g.len()).map(|i| i % 3 == 0).collect();
        assert_eq!(nearest_onto(&g, &m, &g), m);
        // A grid at half the spacing sharing every second centre: those centres read
        // the coarse voxel they sit on.
        let fine = Grid::axis_aligned([11, 9, 7], DVec3::splat(1.0), DVec3::new(-5.0, -4.0, -3.0));
        let r = nearest_onto(&g, &m, &fine);
        for k in (0..7).step_by(2) {
            for j in (0..9).step_by(2) {
                for i in (0..11).step_by(2) {
                    assert_eq!(r[fine.index(i, j, k)], m[g.index(i / 2, j / 2, k / 2)]);
                }
            }
        }
    }

    #[test]
    fn overlap_of_oblique_boxes() {
        let a = Grid::axis_aligned([10, 10, 10], DVec3::ONE, DVec3::ZERO);
        assert!(overlap(&a, &a));
        assert!(overlap(
            &a,
            &oblique([8, 8, 8], 0.5, 0.7, DVec3::splat(5.0))
        ));
        assert!(!overlap(
            &a,
            &oblique([8, 8, 8], 0.5, 0.7, DVec3::splat(30.0))
        ));
        // Touching boxes overlap; a gap of 0.1 mm does not.
        let b = Grid::axis_aligned([10, 10, 10], DVec3::ONE, DVec3::new(10.0, 0.0, 0.0));
        assert!(overlap(&a, &b));
        let c = Grid::axis_aligned([10, 10, 10], DVec3::ONE, DVec3::new(10.1, 0.0, 0.0));
        assert!(!overlap(&a, &c));
    }
}
