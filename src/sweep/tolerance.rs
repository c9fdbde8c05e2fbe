//! Placement tolerance (issue 23): for each entry with a path, how far along the cortex
//! the nearest entry candidate *without* a path lies. A surgeon prefers an entry in the
//! middle of a feasible patch over one on its edge, where a small placement error loses
//! the path.
//!
//! **Definition (exact for what it says, not an estimate).** The graph is the brain
//! surface as D7 defines it: brain voxels with a 6-neighbour outside the brain
//! ([`super::entries::surface_voxels`]), the set entry candidates are drawn from. Two
//! surface voxels are neighbours when their indices differ by at most one in each axis
//! (26-connectivity); the edge between them is the straight distance (mm) between their
//! voxel centres. The placement tolerance of a feasible entry is the shortest distance
//! through this graph to any entry candidate without a path (blocked entries included).
//! The walk stays on the brain's surface but may cross surface voxels that are not
//! candidates (a sulcus, a thinned-out voxel under `entry.stride`). Being a voxel-graph
//! distance it is at least the straight distance between the two voxel centres and,
//! on a smooth surface, up to about 8 % longer than the true surface geodesic (the
//! metrication of 26-neighbour steps). A feasible entry whose connected piece of surface
//! holds no candidate without a path has no tolerance (`None`).
//!
//! It depends on every row of the sweep, so it is computed when the final files are
//! written from all rows (a single run or a merge of shards), never per shard.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

use glam::DVec3;

use super::entries::{brain_mask, surface_voxels};
use crate::scenario::Scenario;
use crate::volume::{Grid, LabelVolume};

#[derive(PartialEq)]
struct Item(f64, usize);

impl Eq for Item {}

impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on distance, then on node index for a deterministic order.
        o.0.total_cmp(&self.0).then_with(|| o.1.cmp(&self.1))
    }
}

impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// What the placement tolerance reads of an entry: where it lies and whether it has a
/// path. The sweep's rows implement it (`sweep/mod.rs`), as does plain data: a
/// position (world mm) and a flag.
pub trait Placed {
    /// The entry's position (world mm).
    fn placed_at(&self) -> [f64; 3];
    /// True when the entry has a path.
    fn has_path(&self) -> bool;
}

impl Placed for ([f64; 3], bool) {
    fn placed_at(&self) -> [f64; 3] {
        self.0
    }
    fn has_path(&self) -> bool {
        self.1
    }
}

/// The brain surface as a graph of voxels (see the module comment).
#[derive(Clone, Debug)]
pub struct SurfaceGraph {
    grid: Grid,
    voxels: Vec<[usize; 3]>,
}

impl SurfaceGraph {
    /// The surface of `vol`'s brain under `scn`'s labels (the scenario the pipeline runs
    /// with, as [`Scenario::load_model`] returns it).
    pub fn new(scn: &Scenario, vol: &LabelVolume) -> SurfaceGraph {
        let brain = brain_mask(scn, vol);
        SurfaceGraph::from_voxels(vol.grid.clone(), surface_voxels(&vol.grid, &brain))
    }

    /// A graph of the given voxels of `grid`.
    pub fn from_voxels(grid: Grid, voxels: Vec<[usize; 3]>) -> SurfaceGraph {
        SurfaceGraph { grid, voxels }
    }

    /// The placement tolerance (mm) of each row, in the rows' order: `Some` for a
    /// feasible entry whose piece of surface holds a candidate without a path, `None`
    /// otherwise. A row off the grid is left out; one off the surface joins the graph
    /// as a node of its own voxel.
    pub fn placement_tolerance<R: Placed>(&self, rows: &[R]) -> Vec<Option<f64>> {
        let grid = &self.grid;
        let mut voxels = self.voxels.clone();
        let mut node: HashMap<[usize; 3], usize> =
            voxels.iter().enumerate().map(|(i, v)| (*v, i)).collect();
        let row_node: Vec<Option<usize>> = rows
            .iter()
            .map(|r| {
                let v = grid.nearest_voxel(DVec3::from_array(r.placed_at()))?;
                Some(*node.entry(v).or_insert_with(|| {
                    voxels.push(v);
                    voxels.len() - 1
                }))
            })
            .collect();
        let centre: Vec<DVec3> = voxels.iter().map(|v| grid.world(*v)).collect();
        let mut dist = vec![f64::INFINITY; voxels.len()];
        let mut heap = BinaryHeap::new();
        for (r, n) in rows.iter().zip(&row_node) {
            if let (false, Some(n)) = (r.has_path(), *n) {
                dist[n] = 0.0;
                heap.push(Item(0.0, n));
            }
        }
        while let Some(Item(d, i)) = heap.pop() {
            if d > dist[i] {
                continue;
            }
            let v = voxels[i];
            for dk in -1i64..=1 {
                for dj in -1i64..=1 {
                    for di in -1i64..=1 {
                        if (di, dj, dk) == (0, 0, 0) {
                            continue;
                        }
                        let n = [v[0] as i64 + di, v[1] as i64 + dj, v[2] as i64 + dk];
                        if n.iter().any(|&x| x < 0) {
                            continue;
                        }
                        let n = [n[0] as usize, n[1] as usize, n[2] as usize];
                        let Some(&j) = node.get(&n) else { continue };
                        let nd = d + centre[i].distance(centre[j]);
                        if nd < dist[j] {
                            dist[j] = nd;
                            heap.push(Item(nd, j));
                        }
                    }
                }
            }
        }
        rows.iter()
            .zip(&row_node)
            .map(|(r, n)| {
                let d = dist[(*n)?];
                (r.has_path() && d.is_finite()).then_some(d)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(_id: usize, pos: [f64; 3], feasible: bool) -> ([f64; 3], bool) {
        (pos, feasible)
    }

    #[test]
    fn a_row_of_voxels_counts_steps_to_the_nearest_infeasible_one() {
        // 2 mm voxels along x: infeasible at i = 0 and i = 9, feasible between; a
        // disconnected feasible voxel at i = 20 has no tolerance.
        let grid = Grid::axis_aligned([30, 3, 3], DVec3::splat(2.0), DVec3::ZERO);
        let mut rows: Vec<([f64; 3], bool)> = (0..10)
            .map(|i| row(i, [2.0 * i as f64, 2.0, 2.0], i != 0 && i != 9))
            .collect();
        rows.push(row(10, [40.0, 2.0, 2.0], true));
        let t = SurfaceGraph::from_voxels(grid, vec![]).placement_tolerance(&rows);
        assert_eq!(t[0], None);
        assert_eq!(t[9], None);
        for i in 1..9 {
            let want = 2.0 * (i.min(9 - i)) as f64;
            assert_eq!(t[i], Some(want), "entry {i}");
        }
        assert_eq!(t[10], None);
    }

    #[test]
    fn the_walk_crosses_surface_voxels_that_are_not_entries() {
        // Entries at i = 0 (no path) and i = 4 (a path); the voxels between are surface
        // but not entries, so the walk goes through them: 4 steps of 1 mm.
        let grid = Grid::axis_aligned([8, 1, 1], DVec3::ONE, DVec3::ZERO);
        let rows = vec![
            row(0, [0.0, 0.0, 0.0], false),
            row(1, [4.0, 0.0, 0.0], true),
        ];
        let none = SurfaceGraph::from_voxels(grid.clone(), vec![]).placement_tolerance(&rows);
        assert_eq!(none[1], None, "no surface between them: no tolerance");
        let surface = (0..8).map(|i| [i, 0, 0]).collect();
        let t = SurfaceGraph::from_voxels(grid, surface).placement_tolerance(&rows);
        assert_eq!(t[1], Some(4.0));
    }

    #[test]
    fn diagonal_steps_cost_their_length() {
        let grid = Grid::axis_aligned([5, 5, 5], DVec3::ONE, DVec3::ZERO);
        let rows = vec![
            row(0, [0.0, 0.0, 0.0], false),
            row(1, [1.0, 1.0, 1.0], true),
            row(2, [2.0, 2.0, 1.0], true),
        ];
        let t = SurfaceGraph::from_voxels(grid, vec![]).placement_tolerance(&rows);
        let s3 = 3f64.sqrt();
        assert_eq!(t[1], Some(s3));
        assert_eq!(t[2], Some(s3 + 2f64.sqrt()));
    }
}
