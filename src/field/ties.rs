//! The order among equidistant obstacle voxels (D2): where several obstacle voxel
//! centres lie at the same distance from a point, the feature transform, the exact
//! clearance's nearest voxel and the profile's site tree all take the first in
//! [`TieOrder`], which depends on the voxels' world positions only, so that the same
//! anatomy stored in another voxel order (an axis flipped or the axes permuted, with
//! the affine to match) gives the same features and so the same numbers.

use glam::DMat3;

use crate::volume::Grid;

/// A total order on the voxels of a grid by world position: the lower world x first,
/// then the lower y, then the lower z, each read along the voxel axis that runs nearest
/// to that world axis. On a grid whose axes are the world's (any of them flipped or
/// permuted) that is the lexicographic order of the world coordinates; on an oblique
/// grid it is the same rule on the nearest axes, still independent of the storage
/// order unless two voxel axes are equally near to one world axis (45° exactly).
///
/// Keep in sync with `key` in `shaders/edt_axis.wgsl` ([`TieOrder::packed`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TieOrder {
    dims: [u32; 3],
    /// The voxel axis read for world x, y and z (in that order).
    axis: [u8; 3],
    /// Per voxel axis: its index runs against the world axis it is read for.
    flip: [bool; 3],
}

impl TieOrder {
    /// The order of `grid`'s voxels.
    pub fn of(grid: &Grid) -> TieOrder {
        let m = DMat3::from_mat4(grid.world_from_voxel);
        let cols = [m.x_axis, m.y_axis, m.z_axis];
        // p[a]: the world axis voxel axis a is read for; the assignment whose axes run
        // nearest to their world axes (largest sum of |cos|; the first of equal ones).
        const PERMS: [[usize; 3]; 6] = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        let score = |p: &[usize; 3]| -> f64 {
            (0..3)
                .map(|a| {
                    let l = cols[a].length();
                    if l > 0.0 {
                        (cols[a][p[a]] / l).abs()
                    } else {
                        0.0
                    }
                })
                .sum()
        };
        let mut best = PERMS[0];
        for p in &PERMS[1..] {
            if score(p) > score(&best) + 1e-12 {
                best = *p;
            }
        }
        let mut axis = [0u8; 3];
        let mut flip = [false; 3];
        for a in 0..3 {
            axis[best[a]] = a as u8;
            flip[a] = cols[a][best[a]] < 0.0;
        }
        let d = grid.dims;
        TieOrder {
            dims: [d[0] as u32, d[1] as u32, d[2] as u32],
            axis,
            flip,
        }
    }

    /// The sort key of voxel (i, j, k): the smaller key comes first.
    #[inline]
    pub fn key(&self, ijk: [u32; 3]) -> [u32; 3] {
        std::array::from_fn(|r| {
            let a = self.axis[r] as usize;
            if self.flip[a] {
                self.dims[a] - 1 - ijk[a]
            } else {
                ijk[a]
            }
        })
    }

    /// The sort key of the voxel of linear index `f` ([`Grid::index`]).
    #[inline]
    pub fn key_of_index(&self, f: u32) -> [u32; 3] {
        let [nx, ny, _] = self.dims;
        self.key([f % nx, (f / nx) % ny, f / (nx * ny)])
    }

    /// True when the voxel of linear index `a` comes before that of `b`.
    #[inline]
    pub fn before(&self, a: u32, b: u32) -> bool {
        self.key_of_index(a) < self.key_of_index(b)
    }

    /// The order for `shaders/edt_axis.wgsl`: bits 0–5 the voxel axis read for world x,
    /// y, z (two bits each), bits 6–8 the flips of voxel axes 0, 1, 2.
    pub fn packed(&self) -> u32 {
        let mut p = 0u32;
        for r in 0..3 {
            p |= u32::from(self.axis[r]) << (2 * r);
        }
        for a in 0..3 {
            p |= u32::from(self.flip[a]) << (6 + a);
        }
        p
    }

    /// True when voxel axis `a`'s index runs against the world axis it is read for. A
    /// point on a plane of voxel centres lies in two trilinear cells; the one on the
    /// world's + side is the upper along an axis that is not flipped, the lower along
    /// one that is (`ExactDistance::candidate`, the edge evaluators).
    #[inline]
    pub fn flipped(&self, a: usize) -> bool {
        self.flip[a]
    }

    /// The grid's dimensions (the range of the keys).
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat4, DVec3, DVec4};

    /// The order of the voxels of a grid as world positions, for a grid and the same
    /// voxels stored with axis 0 flipped and axes 1 and 2 swapped.
    #[test]
    fn the_order_follows_world_positions_not_storage() {
        let g = Grid::axis_aligned([4, 3, 5], DVec3::new(2.0, 1.0, 1.5), DVec3::ZERO);
        let d = g.dims;
        // Stored as (i', j', k') = (n0 − 1 − i, k, j): world = A·(n0 − 1 − i', k', j').
        let m = DMat4::from_cols(
            DVec4::new(-1.0, 0.0, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 1.0, 0.0),
            DVec4::new(0.0, 1.0, 0.0, 0.0),
            DVec4::new((d[0] - 1) as f64, 0.0, 0.0, 1.0),
        );
        let h = Grid {
            dims: [d[0], d[2], d[1]],
            world_from_voxel: g.world_from_voxel * m,
        };
        let (og, oh) = (TieOrder::of(&g), TieOrder::of(&h));
        let mut seen = 0;
        for k in 0..d[2] {
            for j in 0..d[1] {
                for i in 0..d[0] {
                    let s = [d[0] - 1 - i, k, j];
                    assert_eq!(g.world([i, j, k]), h.world(s));
                    let kg = og.key([i as u32, j as u32, k as u32]);
                    let kh = oh.key(s.map(|x| x as u32));
                    assert_eq!(kg, kh, "voxel {i} {j} {k}");
                    let w = g.world([i, j, k]);
                    assert_eq!(kg, [w.x / 2.0, w.y, w.z / 1.5].map(|x| x.round() as u32));
                    seen += 1;
                }
            }
        }
        assert_eq!(seen, g.len());
        assert!(og.before(g.index(0, 2, 2) as u32, g.index(1, 0, 0) as u32));
        // World x from voxel axis 0 (flipped), y from axis 2, z from axis 1.
        assert_eq!(oh.packed(), 2 << 2 | 1 << 4 | 1 << 6);
    }
}
