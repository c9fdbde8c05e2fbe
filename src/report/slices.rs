//! The data of the report's needle's-eye viewer: a compact copy of the label volume
//! (and of the T1, when the scenario has one), cropped to the box the best paths run
//! through plus a margin, so the page can cut cross-sections perpendicular to any path.
//!
//! - **Labels** become one code per voxel: 0 outside the brain, 1 brain, 2 target (the
//!   planner's goal mask), 3 + c obstacle class c (obstacles win over the target). The
//!   codes are run-length encoded along i (byte pairs: code, run of 1–255), so a
//!   segmented volume shrinks by an order of magnitude without any decompressor in the
//!   page.
//! - **T1** intensities are mapped to 0–255 between the 1st and 99th percentile of the
//!   cropped box and stored raw; when the box holds more than [`T1_MAX_VOXELS`] voxels
//!   it is averaged over 2×2×2 blocks first (its own affine says so).
//! - Affines are the cropped grids' voxel-to-world maps (RAS mm, D1), column-major
//!   4×4, so the page maps a world point to a voxel exactly as the library does
//!   (nearest voxel centre).

use glam::{DMat4, DVec3};

use crate::error::Result;
use crate::scenario::Scenario;
use crate::sweep::results::PathRecord;
use crate::volume::{FloatVolume, Grid, LabelVolume};

/// Margin (mm) around the paths' bounding box kept in the copy: the corner of the
/// viewer's square (half-width 15 mm) lies 15·√2 ≈ 21.2 mm from the needle.
pub const MARGIN_MM: f64 = 22.0;
/// The T1 copy is halved in resolution above this many voxels.
pub const T1_MAX_VOXELS: usize = 400_000;

/// One cropped, compact volume.
#[derive(Clone, Debug, PartialEq)]
pub struct Compact {
    pub dims: [usize; 3],
    /// Column-major voxel-to-world matrix of the cropped grid.
    pub world_from_voxel: [f64; 16],
    /// Labels: run-length pairs; T1: one byte per voxel.
    pub bytes: Vec<u8>,
}

/// The viewer's volumes.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceVolume {
    pub labels: Compact,
    pub t1: Option<Compact>,
    /// Obstacle class names, in code order (code 3 + c).
    pub classes: Vec<String>,
    /// Clearance radius r_c (mm), drawn around the needle.
    pub r_c: f64,
}

/// Run-length pairs (code, run 1–255) of `codes`.
pub fn run_length(codes: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < codes.len() {
        let c = codes[i];
        let mut n = 1;
        while i + n < codes.len() && codes[i + n] == c && n < 255 {
            n += 1;
        }
        out.push(c);
        out.push(n as u8);
        i += n;
    }
    out
}

/// The inclusive voxel box of `grid` holding the world points `pts` grown by `margin`
/// mm, clamped to the grid; `None` without points inside.
fn voxel_box(grid: &Grid, pts: &[DVec3], margin: f64) -> Option<([usize; 3], [usize; 3])> {
    let inv = grid.voxel_from_world();
    let sp = grid.spacing();
    let grow = DVec3::new(margin / sp.x, margin / sp.y, margin / sp.z);
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in pts {
        let v = inv.transform_point3(*p);
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return None;
    }
    // An oblique grid: grow by the margin in every index direction (a superset).
    let m = grow.max_element();
    let d = grid.dims;
    let clamp = |x: f64, n: usize| x.max(0.0).min((n - 1) as f64);
    let lo = [0, 1, 2].map(|a| clamp((lo[a] - m).floor(), d[a]) as usize);
    let hi = [0, 1, 2].map(|a| clamp((hi[a] + m).ceil(), d[a]) as usize);
    (lo[0] <= hi[0] && lo[1] <= hi[1] && lo[2] <= hi[2]).then_some((lo, hi))
}

fn cropped_affine(grid: &Grid, lo: [usize; 3], step: f64) -> [f64; 16] {
    // Voxel (i, j, k) of the copy is voxel lo + step·(i, j, k) + (step − 1)/2 of the
    // original (the centre of its block).
    let off = (step - 1.0) / 2.0;
    let m = grid.world_from_voxel
        * DMat4::from_translation(DVec3::new(
            lo[0] as f64 + off,
            lo[1] as f64 + off,
            lo[2] as f64 + off,
        ))
        * DMat4::from_scale(DVec3::splat(step));
    m.to_cols_array()
}

/// The viewer's volumes for the best paths `paths` of a sweep on `vol` (under `scn`,
/// the scenario the pipeline ran with), with `t1` when the scenario has one; `None`
/// when there is no path.
pub fn slice_volume(
    scn: &Scenario,
    vol: &LabelVolume,
    t1: Option<&FloatVolume>,
    paths: &[(usize, PathRecord)],
) -> Result<Option<SliceVolume>> {
    let pts: Vec<DVec3> = paths
        .iter()
        .flat_map(|(_, p)| p.polyline.iter().map(|q| DVec3::from_array(*q)))
        .collect();
    let grid = &vol.grid;
    let Some((lo, hi)) = voxel_box(grid, &pts, MARGIN_MM) else {
        return Ok(None);
    };
    let goal = crate::planner::target_goal_mask(scn, vol, None)?;
    let classes: Vec<&crate::scenario::ObstacleClass> = scn.labels.obstacles.iter().collect();
    let dims = [0, 1, 2].map(|a| hi[a] - lo[a] + 1);
    let mut codes = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in lo[2]..=hi[2] {
        for j in lo[1]..=hi[1] {
            for i in lo[0]..=hi[0] {
                let idx = grid.index(i, j, k);
                let l = vol.data[idx];
                let code = if let Some(c) = classes.iter().position(|o| o.labels.contains(&l)) {
                    3 + c as u8
                } else if goal[idx] {
                    2
                } else if scn.labels.outside.contains(&l) {
                    0
                } else {
                    1
                };
                codes.push(code);
            }
        }
    }
    let labels = Compact {
        dims,
        world_from_voxel: cropped_affine(grid, lo, 1.0),
        bytes: run_length(&codes),
    };
    let t1 = match t1 {
        Some(t) => {
            let corners: Vec<DVec3> = (0..8)
                .map(|c| {
                    grid.world([
                        if c & 1 == 0 { lo[0] } else { hi[0] },
                        if c & 2 == 0 { lo[1] } else { hi[1] },
                        if c & 4 == 0 { lo[2] } else { hi[2] },
                    ])
                })
                .collect();
            voxel_box(&t.grid, &corners, 0.0).map(|(a, b)| t1_copy(t, a, b))
        }
        None => None,
    };
    Ok(Some(SliceVolume {
        labels,
        t1,
        classes: classes.iter().map(|o| o.name.clone()).collect(),
        r_c: scn.cost.r_c,
    }))
}

/// The T1 box `lo..=hi` as bytes (percentile window), halved above [`T1_MAX_VOXELS`].
fn t1_copy(t: &FloatVolume, lo: [usize; 3], hi: [usize; 3]) -> Compact {
    let n = [0, 1, 2].map(|a| hi[a] - lo[a] + 1);
    let step = if n[0] * n[1] * n[2] > T1_MAX_VOXELS {
        2
    } else {
        1
    };
    let dims = n.map(|x| x.div_ceil(step));
    let mut vals = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let (mut s, mut c) = (0.0f64, 0usize);
                for dk in 0..step {
                    for dj in 0..step {
                        for di in 0..step {
                            let v = [
                                lo[0] + step * i + di,
                                lo[1] + step * j + dj,
                                lo[2] + step * k + dk,
                            ];
                            if v[0] <= hi[0] && v[1] <= hi[1] && v[2] <= hi[2] {
                                let x = t.data[t.grid.index(v[0], v[1], v[2])];
                                if x.is_finite() {
                                    s += f64::from(x);
                                    c += 1;
                                }
                            }
                        }
                    }
                }
                vals.push(if c > 0 { s / c as f64 } else { 0.0 });
            }
        }
    }
    let mut sorted = vals.clone();
    sorted.sort_by(f64::total_cmp);
    let q = |f: f64| sorted[((sorted.len() - 1) as f64 * f).round() as usize];
    let (a, b) = (q(0.01), q(0.99));
    let span = if b > a { b - a } else { 1.0 };
    let bytes = vals
        .iter()
        .map(|v| (((v - a) / span).clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    Compact {
        dims,
        world_from_voxel: cropped_affine(&t.grid, lo, step as f64),
        bytes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(rle: &[u8]) -> Vec<u8> {
        rle.chunks(2)
            .flat_map(|p| std::iter::repeat_n(p[0], p[1] as usize))
            .collect()
    }

    #[test]
    fn run_length_round_trips_long_and_short_runs() {
        let mut v = vec![7u8; 600];
        v.extend([1, 2, 2, 3]);
        v.extend(vec![0u8; 255]);
        let r = run_length(&v);
        assert_eq!(decode(&r), v);
        assert_eq!(
            r.len(),
            2 * (3 + 3 + 1),
            "600 = 255 + 255 + 90, then 1, 2×2, 3, 255×0"
        );
        assert!(run_length(&[]).is_empty());
    }

    #[test]
    fn the_cropped_affine_maps_copy_voxels_onto_original_centres() {
        let grid = Grid::axis_aligned(
            [10, 10, 10],
            DVec3::new(2.0, 2.0, 2.0),
            DVec3::new(-9.0, 1.0, 3.0),
        );
        let m = DMat4::from_cols_array(&cropped_affine(&grid, [2, 3, 4], 1.0));
        assert_eq!(m.transform_point3(DVec3::ZERO), grid.world([2, 3, 4]));
        assert_eq!(
            m.transform_point3(DVec3::new(1.0, 2.0, 3.0)),
            grid.world([3, 5, 7])
        );
        // Halved: copy voxel 0 is the centre of the 2×2×2 block from lo.
        let h = DMat4::from_cols_array(&cropped_affine(&grid, [2, 3, 4], 2.0));
        let want = (grid.world([2, 3, 4]) + grid.world([3, 4, 5])) / 2.0;
        assert!((h.transform_point3(DVec3::ZERO) - want).length() < 1e-12);
        assert!(
            (h.transform_point3(DVec3::X) - (want + DVec3::new(4.0, 0.0, 0.0))).length() < 1e-12
        );
    }
}
