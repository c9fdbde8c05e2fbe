//! The [`World`]'s lookups: the voxel of a point and the tests on it (free, goal), the
//! exact search for an obstacle near a point, the caches built on first use (free
//! voxels, the exact recount, the map search's field) and L_min.

use glam::DVec3;

use super::voxel_order::sort_by_world;
use super::{map, recount, round_index, World, TIE_NUDGE_MM};
use crate::error::{Error, Result};

impl World {
    /// Linear index of the voxel nearest to `p`, or `None` outside the grid.
    #[inline]
    pub fn voxel_index(&self, p: DVec3) -> Option<usize> {
        // A point halfway between two centres goes to the one on the world's +x/+y/+z
        // side, whatever the voxel order (rounding in voxel space would not).
        let v = self
            .voxel_from_world
            .transform_point3(p + DVec3::splat(TIE_NUDGE_MM));
        let d = self.fields.grid.dims;
        let (i, j, k) = (round_index(v.x)?, round_index(v.y)?, round_index(v.z)?);
        (i < d[0] && j < d[1] && k < d[2]).then(|| i + d[0] * (j + d[1] * k))
    }

    /// Linear indices of the free voxels, sorted by world position (SampleFree draws
    /// from these; built on the first call).
    pub fn free_voxels(&self) -> &[u32] {
        self.free_voxels.get_or_init(|| {
            let mut v: Vec<u32> = (0..self.free.len())
                .filter(|&i| self.free[i])
                .map(|i| i as u32)
                .collect();
            sort_by_world(&self.fields.grid, &mut v);
            v
        })
    }

    /// Goal test: the nearest voxel is a goal voxel.
    #[inline]
    pub fn in_goal(&self, p: DVec3) -> bool {
        self.voxel_index(p).is_some_and(|i| self.goal[i])
    }

    /// True when a path ends where it first enters the goal (no target point, final
    /// straight or approach cone: [`finish::Finish::terminal`](super::finish::Finish::terminal)).
    #[inline]
    pub fn terminal_goal(&self) -> bool {
        self.finish.terminal()
    }

    /// The target label's voxels (the goal itself without a target point).
    pub fn target_region(&self) -> &[bool] {
        self.region.as_deref().unwrap_or(&self.goal)
    }

    /// True when the nearest voxel is free (inside the brain, not an obstacle).
    #[inline]
    pub fn is_free(&self, p: DVec3) -> bool {
        self.voxel_index(p).is_some_and(|i| self.free[i])
    }

    /// The exact distance (mm) from `p` to the nearest obstacle voxel centre of any
    /// class when it is at most `r`, else `None` (a search of the voxels within `r`).
    pub fn obstacle_within(&self, p: DVec3, r: f64) -> Option<f64> {
        let g = &self.fields.grid;
        let v = self.voxel_from_world.transform_point3(p);
        let sp = g.spacing();
        let mut best: Option<f64> = None;
        let (mut lo, mut hi) = ([0usize; 3], [0usize; 3]);
        for a in 0..3 {
            let reach = r / sp[a] + 1.0;
            let l = (v[a] - reach).floor().max(0.0);
            let h = (v[a] + reach).ceil().min(g.dims[a] as f64 - 1.0);
            if !(l <= h) {
                return None;
            }
            lo[a] = l as usize;
            hi[a] = h as usize;
        }
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                for i in lo[0]..=hi[0] {
                    let idx = g.index(i, j, k);
                    if self.fields.fields.iter().all(|f| f[idx] != 0.0) {
                        continue;
                    }
                    let d = (g.world([i, j, k]) - p).length();
                    if d <= r && best.is_none_or(|b| d < b) {
                        best = Some(d);
                    }
                }
            }
        }
        best
    }

    /// The exact recount of reported costs ([`recount::Recount`]), built once per world
    /// on first use (after [`multigrid::attach_own_grids`](super::multigrid::attach_own_grids), which a sweep's preparation
    /// runs before any planning).
    pub fn recount(&self) -> Result<&recount::Recount> {
        self.recount
            .0
            .get_or_init(|| recount::Recount::new(self).map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|e| Error::Input(format!("the exact recount of costs: {e}")))
    }

    /// The cost-to-go field and goal points of the map search (D17), built once per
    /// world on first use (deterministic, so any thread may build it; a clone of the
    /// world builds its own).
    pub fn map_shared(&self) -> &map::MapShared {
        self.map_shared.0.get_or_init(|| {
            let t = std::time::Instant::now();
            let shared = map::MapShared::new(self, map::MapParams::for_world(self));
            log::info!(
                "map search: cost-to-go field over {} voxels in {:.3} s",
                self.fields.grid.len(),
                t.elapsed().as_secs_f64()
            );
            std::sync::Arc::new(shared)
        })
    }

    /// True when some obstacle class lies on its own grid (see `class_fields`).
    pub fn has_own_grids(&self) -> bool {
        !self.class_fields.is_empty()
    }

    /// L_min for an entry: the straight distance to the goal point (at least 1 µm).
    #[inline]
    pub fn l_min(&self, entry: DVec3) -> f64 {
        (self.goal_point - entry).length().max(1e-3)
    }
}
