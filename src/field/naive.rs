//! A simple exact EDT (correctness first): the test oracle and, until the fast EDT
//! lands, the CLI's distance fields.
//!
//! Three separable passes; each pass computes, per grid line, the exact lower envelope
//! `D_out(x) = min_y D_in(y) + (s·(x − y))²` by brute force over the line (O(n²) per
//! line). Assumes orthogonal voxel axes (true for axis-aligned and flipped grids).

use crate::field::cpu::NO_FEATURE;
use crate::field::{DistanceFields, TieOrder, FAR};
use crate::scenario::Scenario;
use crate::volume::{Grid, LabelVolume};

/// Exact distance (mm) from every voxel centre to the nearest voxel centre with
/// `mask == true`; [`FAR`] everywhere when the mask is empty.
pub fn exact_edt_mm(mask: &[bool], grid: &Grid) -> Vec<f32> {
    exact_edt_ft(mask, grid).0
}

/// [`exact_edt_mm`] and a feature transform: the linear index of a nearest voxel centre
/// with `mask == true` (of equidistant ones the first in [`TieOrder`], as
/// [`crate::field::cpu::edt_ft`]), [`NO_FEATURE`] when none.
pub fn exact_edt_ft(mask: &[bool], grid: &Grid) -> (Vec<f32>, Vec<u32>) {
    assert_eq!(mask.len(), grid.len(), "mask does not match the grid");
    if !mask.iter().any(|&m| m) {
        return (vec![FAR; grid.len()], vec![NO_FEATURE; grid.len()]);
    }
    let inf = f64::INFINITY;
    let mut d2: Vec<f64> = mask.iter().map(|&m| if m { 0.0 } else { inf }).collect();
    let mut feat: Vec<u32> = (0..mask.len())
        .map(|i| if mask[i] { i as u32 } else { NO_FEATURE })
        .collect();
    let dims = grid.dims;
    let sp = grid.spacing();
    let order = TieOrder::of(grid);
    let strides = [1, dims[0], dims[0] * dims[1]];
    let mut line = Vec::new();
    let mut outl = Vec::new();
    for a in 0..3 {
        let n = dims[a];
        let s2 = sp[a] * sp[a];
        let (b, c) = match a {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        for j in 0..dims[c] {
            for i in 0..dims[b] {
                let base = i * strides[b] + j * strides[c];
                line.clear();
                line.extend(
                    (0..n).map(|x| (d2[base + x * strides[a]], feat[base + x * strides[a]])),
                );
                outl.clear();
                outl.extend((0..n).map(|x| {
                    let mut best = (inf, NO_FEATURE);
                    for (y, &(v, f)) in line.iter().enumerate() {
                        if v < inf {
                            let dx = x as f64 - y as f64;
                            let c = v + s2 * dx * dx;
                            if c < best.0 || (c == best.0 && order.before(f, best.1)) {
                                best = (c, f);
                            }
                        }
                    }
                    best
                }));
                for (x, &(v, f)) in outl.iter().enumerate() {
                    d2[base + x * strides[a]] = v;
                    feat[base + x * strides[a]] = f;
                }
            }
        }
    }
    (d2.iter().map(|&v| v.sqrt() as f32).collect(), feat)
}

/// Distance fields of every obstacle class of `scn` by [`exact_edt_mm`].
pub fn naive_fields(scn: &Scenario, vol: &LabelVolume) -> DistanceFields {
    let fields = scn
        .labels
        .obstacles
        .iter()
        .map(|o| exact_edt_ft(&vol.mask_of(&o.labels), &vol.grid))
        .collect::<Vec<_>>();
    let (fields, features) = fields.into_iter().unzip();
    DistanceFields {
        grid: vol.grid.clone(),
        names: scn
            .labels
            .obstacles
            .iter()
            .map(|o| o.name.clone())
            .collect(),
        fields,
        features,
    }
}
