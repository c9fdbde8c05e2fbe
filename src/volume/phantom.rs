//! The built-in procedural brain phantom (D13). Placeholder geometry until the phantom
//! lands; see issue 2.

use glam::DVec3;

use super::{Grid, LabelVolume, Volume};

/// Generates the phantom at `resolution_mm` (1 or 2) in an MNI-like frame.
pub fn generate(resolution_mm: f64) -> LabelVolume {
    let n = (180.0 / resolution_mm) as usize + 1;
    let grid = Grid::axis_aligned([n, n, n], DVec3::splat(resolution_mm), DVec3::splat(-90.0));
    let mut data = vec![0u32; grid.len()];
    for (idx, d) in data.iter_mut().enumerate() {
        let p = grid.world(grid.ijk(idx));
        if (p / DVec3::new(70.0, 85.0, 65.0)).length() < 1.0 {
            *d = 1;
        }
        if (p - DVec3::new(-11.0, -13.0, -7.0)).length() < 4.0 {
            *d = 4;
        }
        if (p - DVec3::new(-20.0, 0.0, 15.0)).length() < 8.0 {
            *d = 2;
        }
        if (p - DVec3::new(-25.0, 20.0, 35.0)).length() < 3.0 {
            *d = 3;
        }
    }
    Volume { grid, data }
}
