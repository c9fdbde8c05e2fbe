//! Voxel lookups and the world order of voxels, the same for any storage of a volume
//! (D6): rounding to an index without the library call, sorting voxel lists by world
//! position, and the jitter frame of SampleFree.

use glam::{DMat4, DVec3};

/// `x.round()` as an index when it is not negative (`x > −½`; NaN and values from 1e15
/// on give `None`): the same value as `f64::round` (halves away from zero), without the
/// library call that `round` is on the baseline x86-64 target.
#[inline]
pub(crate) fn round_index(x: f64) -> Option<usize> {
    if !(x > -0.5 && x < 1e15) {
        return None;
    }
    // x > −½: truncation toward zero is floor for x ≥ 0, and 0 for −½ < x < 0 (whose
    // round is −0); the fraction is exact below 2^52.
    let t = x as u64;
    let up = x - t as f64 >= 0.5;
    Some((t + u64::from(up)) as usize)
}

/// Sorts voxel indices by their centres' world position (µm, lexicographic x, y, z).
pub(super) fn sort_by_world(grid: &crate::volume::Grid, v: &mut [u32]) {
    let key = |i: u32| {
        let p = grid.world(grid.ijk(i as usize)) * 1000.0;
        [p.x.round() as i64, p.y.round() as i64, p.z.round() as i64]
    };
    v.sort_by_cached_key(|&i| key(i));
}

/// See [`World::jitter_axes`].
pub(super) fn jitter_axes(m: &DMat4) -> [DVec3; 3] {
    let mut cols: Vec<(usize, DVec3)> = [m.x_axis, m.y_axis, m.z_axis]
        .iter()
        .map(|c| {
            let c = c.truncate();
            let a = c.abs();
            let k = if a.x >= a.y && a.x >= a.z {
                0
            } else if a.y >= a.z {
                1
            } else {
                2
            };
            (k, if c[k] < 0.0 { -c } else { c })
        })
        .collect();
    cols.sort_by_key(|c| c.0);
    [cols[0].1, cols[1].1, cols[2].1]
}

#[cfg(test)]
mod tests {
    use super::round_index;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn round_index_is_round_for_every_index() {
        // The old rule: round, then an index when not negative.
        let old = |x: f64| {
            let r = x.round();
            (0.0..1e15).contains(&r).then_some(r as usize)
        };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(666);
        for i in 0..400_000u64 {
            let s: u64 = rng.random();
            let u: f64 = rng.random();
            let x = match i % 4 {
                0 => (u - 0.1) * 600.0,
                // Halves and their neighbours, where rounding rules differ.
                1 => ((s % 1000) as f64 - 2.0) + 0.5,
                2 => f64::from_bits((((s % 1000) as f64) + 0.5).to_bits() ^ (s >> 60)),
                _ => (u - 0.5) * 2.0,
            };
            assert_eq!(round_index(x), old(x), "{x}");
        }
        for x in [
            -0.5,
            -0.49999999999999994,
            -0.0,
            0.0,
            0.49999999999999994,
            0.5,
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            1e300,
        ] {
            assert_eq!(round_index(x), old(x), "{x}");
        }
    }
}
