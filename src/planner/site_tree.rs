//! The obstacle voxel centres of one class in a static k-d tree, for the exact nearest
//! obstacle voxel centre at the samples of a clearance profile (`planner::profile`):
//! a tree of the class's boundary voxels, and of all its voxels for points in an
//! obstacle voxel's cell ([`ClassSites`]).

use glam::DVec3;

use crate::field::TieOrder;
use crate::volume::Grid;

/// The obstacle voxel centres of one class in a static k-d tree with buckets of at most
/// [`SiteTree::LEAF`] sites (exact nearest neighbour: the same Euclidean distance
/// between world points as a brute-force scan).
#[derive(Clone, Debug)]
pub(crate) struct SiteTree {
    /// Sites in tree order: each leaf's sites are contiguous.
    pub(crate) pts: Vec<DVec3>,
    pub(crate) ijk: Vec<[u32; 3]>,
    /// The sites' keys in the grid's [`TieOrder`]: of equidistant sites, the smallest
    /// key is the nearest.
    keys: Vec<[u32; 3]>,
    /// Nodes, the root first.
    nodes: Vec<SiteNode>,
}

/// A node of [`SiteTree`]: an inner node splits on `axis` at `split` (the sites of its
/// left child have that coordinate ≤ `split`, of its right child ≥); a leaf holds the
/// sites `lo..hi`.
#[derive(Clone, Copy, Debug)]
enum SiteNode {
    Inner {
        axis: u8,
        split: f64,
        left: u32,
        right: u32,
    },
    Leaf {
        lo: u32,
        hi: u32,
    },
}

impl SiteTree {
    /// Most sites in a leaf: 32 profiled the 883 best paths of the real 2 mm case in
    /// 0.22 s on one thread, against 0.25 s with 8 or 64 and 0.29 s with 4 or 128.
    const LEAF: usize = 32;

    /// The tree of `sites` (world point, voxel) of a grid whose voxel order is `order`.
    pub(crate) fn new(sites: Vec<(DVec3, [u32; 3])>, order: &TieOrder) -> SiteTree {
        // Splits on the axis of the widest extent at the median (ties broken by the
        // voxels' keys, so the tree depends only on the sites' world positions).
        type Site = (DVec3, [u32; 3], [u32; 3]);
        fn build(v: &mut [Site], offset: usize, nodes: &mut Vec<SiteNode>) -> u32 {
            let id = nodes.len() as u32;
            if v.len() <= SiteTree::LEAF {
                nodes.push(SiteNode::Leaf {
                    lo: offset as u32,
                    hi: (offset + v.len()) as u32,
                });
                return id;
            }
            let (lo, hi) = v.iter().fold(
                (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                |(lo, hi), p| (lo.min(p.0), hi.max(p.0)),
            );
            let ext = hi - lo;
            let a = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = v.len() / 2;
            v.select_nth_unstable_by(mid, |p, q| p.0[a].total_cmp(&q.0[a]).then(p.2.cmp(&q.2)));
            let split = v[mid].0[a];
            nodes.push(SiteNode::Leaf { lo: 0, hi: 0 });
            let (l, r) = v.split_at_mut(mid);
            let left = build(l, offset, nodes);
            let right = build(r, offset + mid, nodes);
            nodes[id as usize] = SiteNode::Inner {
                axis: a as u8,
                split,
                left,
                right,
            };
            id
        }
        let mut sites: Vec<Site> = sites
            .into_iter()
            .map(|(p, ijk)| (p, ijk, order.key(ijk)))
            .collect();
        let mut nodes = Vec::new();
        if !sites.is_empty() {
            build(&mut sites, 0, &mut nodes);
        }
        SiteTree {
            pts: sites.iter().map(|s| s.0).collect(),
            ijk: sites.iter().map(|s| s.1).collect(),
            keys: sites.iter().map(|s| s.2).collect(),
            nodes,
        }
    }

    /// The nearest site to `q`: (squared distance mm², its index); of equal ones, the
    /// first in the grid's [`TieOrder`] (by world position). `hint` (a site near `q`, e.g. the previous sample's nearest) only
    /// starts the search with a tight bound, just above the hint's distance, so every
    /// site at the nearest distance is still met.
    pub(crate) fn nearest(&self, q: DVec3, hint: Option<usize>) -> Option<(f64, usize)> {
        // Near side first; a far side is visited only when the squared distance from `q`
        // to its cell (`rd`, kept per axis in `off`: Arya and Mount's incremental
        // distance, a lower bound on every site in the cell) is within the best so far.
        fn go(
            t: &SiteTree,
            q: DVec3,
            id: u32,
            rd: f64,
            mut off: [f64; 3],
            best: &mut (f64, usize),
        ) {
            match t.nodes[id as usize] {
                SiteNode::Leaf { lo, hi } => {
                    for i in lo as usize..hi as usize {
                        let d2 = t.pts[i].distance_squared(q);
                        let first = || best.1 == usize::MAX || t.keys[i] < t.keys[best.1];
                        if d2 < best.0 || (d2 == best.0 && first()) {
                            *best = (d2, i);
                        }
                    }
                }
                SiteNode::Inner {
                    axis,
                    split,
                    left,
                    right,
                } => {
                    let a = axis as usize;
                    let diff = q[a] - split;
                    let (near, far) = if diff <= 0.0 {
                        (left, right)
                    } else {
                        (right, left)
                    };
                    go(t, q, near, rd, off, best);
                    let rd_far = rd - off[a] * off[a] + diff * diff;
                    if rd_far <= best.0 {
                        off[a] = diff;
                        go(t, q, far, rd_far, off, best);
                    }
                }
            }
        }
        if self.pts.is_empty() {
            return None;
        }
        let bound = hint
            .and_then(|h| self.pts.get(h))
            .map_or(f64::INFINITY, |p| {
                let d2 = p.distance_squared(q);
                d2 + d2 * 1e-9 + 1e-12
            });
        let mut best = (bound, usize::MAX);
        go(self, q, 0, 0.0, [0.0; 3], &mut best);
        debug_assert!(best.1 != usize::MAX);
        Some(best)
    }
}

/// The obstacle voxel centres of class field `f` (0 at its voxels) on `g`: all of them,
/// or (`boundary`) those with a face neighbour outside the class or the grid.
fn class_sites(f: &[f32], g: &Grid, boundary: bool) -> Vec<(DVec3, [u32; 3])> {
    let d = g.dims;
    let inside = |ijk: [usize; 3], a: usize, up: bool| -> bool {
        let mut q = ijk;
        if up {
            if q[a] + 1 >= d[a] {
                return false;
            }
            q[a] += 1;
        } else {
            if q[a] == 0 {
                return false;
            }
            q[a] -= 1;
        }
        f[g.index(q[0], q[1], q[2])] == 0.0
    };
    (0..g.len())
        .filter(|&i| f[i] == 0.0)
        .filter(|&i| {
            let ijk = g.ijk(i);
            !boundary || !(0..3).all(|a| inside(ijk, a, false) && inside(ijk, a, true))
        })
        .map(|i| {
            let ijk = g.ijk(i);
            (g.world(ijk), ijk.map(|v| v as u32))
        })
        .collect()
}

/// True when the voxel axes of `g` are mutually orthogonal in world space.
fn orthogonal_axes(g: &Grid) -> bool {
    let m = glam::DMat3::from_mat4(g.world_from_voxel);
    let cols = [m.x_axis, m.y_axis, m.z_axis];
    (0..3).all(|a| {
        (a + 1..3).all(|b| cols[a].dot(cols[b]).abs() <= 1e-9 * cols[a].length() * cols[b].length())
    })
}

/// The obstacle voxel centres of one class for exact nearest-centre queries: a tree of
/// its boundary voxels (every voxel on a grid whose axes are not orthogonal) and, built
/// on first use, a tree of all its voxels for points in or on a class voxel's cell
/// (see `ProfileIndex`). The grid's inverse affine and the cell-diagonal reach are kept
/// so a query does not recompute them.
#[derive(Clone, Debug)]
pub(crate) struct ClassSites {
    tree: SiteTree,
    order: TieOrder,
    /// `tree` holds only the boundary voxels.
    boundary: bool,
    full: std::sync::OnceLock<SiteTree>,
    voxel_from_world: glam::DMat4,
    /// A distance field value above which no class voxel's cell holds a point whose
    /// nearest voxel centre has that value: the cell diagonal, with slack.
    reach_mm: f64,
}

/// A nearest site: (squared distance mm², the tree that holds it, its index there,
/// whether that tree is the boundary one, whose indices serve as hints).
pub(crate) type Found<'t> = (f64, &'t SiteTree, usize, bool);

impl ClassSites {
    /// The sites of class field `f` (0 at its voxels) on `g`.
    pub(crate) fn new(f: &[f32], g: &Grid) -> ClassSites {
        let boundary = orthogonal_axes(g);
        let order = TieOrder::of(g);
        ClassSites {
            tree: SiteTree::new(class_sites(f, g, boundary), &order),
            order,
            boundary,
            full: std::sync::OnceLock::new(),
            voxel_from_world: g.voxel_from_world(),
            reach_mm: g.spacing().length() * (1.0 + 1e-6) + 1e-6,
        }
    }

    /// The nearest voxel centre of the class to `p` (`f` and `g` as given to
    /// [`ClassSites::new`]): from the boundary tree, or from the tree of all voxels when
    /// `p` lies in or on a class voxel's cell. `hint`: a site of the boundary tree near
    /// `p`.
    pub(crate) fn nearest(
        &self,
        f: &[f32],
        g: &Grid,
        p: DVec3,
        hint: Option<usize>,
    ) -> Option<Found<'_>> {
        if self.boundary && self.in_class_cell(f, g, p) {
            let full = self
                .full
                .get_or_init(|| SiteTree::new(class_sites(f, g, false), &self.order));
            return full.nearest(p, None).map(|(d2, i)| (d2, full, i, false));
        }
        self.tree
            .nearest(p, hint)
            .map(|(d2, i)| (d2, &self.tree, i, true))
    }

    /// True when `p` lies in (or on) the cell of a class voxel (with a little slack for
    /// rounding).
    fn in_class_cell(&self, f: &[f32], g: &Grid, p: DVec3) -> bool {
        let u = self.voxel_from_world.transform_point3(p);
        // A voxel whose cell holds p is within a cell diagonal of p's nearest centre v0:
        // a distance field above that at v0 rules every one out.
        let v0: [i64; 3] = std::array::from_fn(|a| u[a].round() as i64);
        if (0..3).all(|a| v0[a] >= 0 && (v0[a] as usize) < g.dims[a])
            && f64::from(f[g.index(v0[0] as usize, v0[1] as usize, v0[2] as usize)]) > self.reach_mm
        {
            return false;
        }
        let mut lo = [0i64; 3];
        let mut hi = [0i64; 3];
        for a in 0..3 {
            lo[a] = ((u[a] - 0.5 - 1e-9).ceil() as i64).max(0);
            hi[a] = ((u[a] + 0.5 + 1e-9).floor() as i64).min(g.dims[a] as i64 - 1);
            if lo[a] > hi[a] {
                return false;
            }
        }
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                for i in lo[0]..=hi[0] {
                    if f[g.index(i as usize, j as usize, k as usize)] == 0.0 {
                        return true;
                    }
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// The tree's nearest site is at the brute-force minimum distance (bit for bit), with
    /// or without a hint, for clustered and scattered sites over many seeds.
    #[test]
    fn the_site_tree_finds_the_brute_force_nearest_site() {
        for seed in 1..=60u64 {
            let mut rng = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
            let mut next = move || {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                (rng >> 11) as f64 / (1u64 << 53) as f64
            };
            // Voxel centres of a 2 mm grid (ties are common), in a slab or scattered.
            let n = 1 + (next() * 400.0) as usize;
            let sites: Vec<(DVec3, [u32; 3])> = (0..n)
                .map(|_| {
                    let ijk = [
                        (next() * 30.0) as u32,
                        (next() * 30.0) as u32,
                        if seed % 2 == 0 {
                            3
                        } else {
                            (next() * 30.0) as u32
                        },
                    ];
                    (
                        DVec3::new(ijk[0] as f64, ijk[1] as f64, ijk[2] as f64) * 2.0,
                        ijk,
                    )
                })
                .collect();
            let order = TieOrder::of(&Grid::axis_aligned([30; 3], DVec3::splat(2.0), DVec3::ZERO));
            let tree = SiteTree::new(sites.clone(), &order);
            let mut hint = None;
            for t in 0..200 {
                let q = DVec3::new(next(), next(), next()) * 80.0 - DVec3::splat(10.0);
                // Every other query on the 1 mm lattice: equidistant sites are common.
                let q = if t % 2 == 0 { q.round() } else { q };
                let brute = sites
                    .iter()
                    .map(|s| s.0.distance_squared(q))
                    .fold(f64::INFINITY, f64::min);
                // Of the nearest sites, the first in the order.
                let first = sites
                    .iter()
                    .filter(|s| s.0.distance_squared(q) == brute)
                    .map(|s| order.key(s.1))
                    .min();
                for h in [None, hint] {
                    let (d2, i) = tree.nearest(q, h).expect("sites");
                    assert_eq!(d2, brute, "seed {seed}");
                    assert_eq!(tree.pts[i].distance_squared(q), brute);
                    assert_eq!(Some(order.key(tree.ijk[i])), first, "seed {seed}");
                    hint = Some(i);
                }
            }
        }
    }

    /// The boundary tree (with the full tree for points in a class cell) finds the
    /// brute-force nearest distance over all class voxels, on axis-aligned, anisotropic
    /// and rotated grids, for points anywhere (inside obstacles too), over many seeds.
    #[test]
    fn boundary_sites_give_the_nearest_distance_of_all_sites() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(23);
        for seed in 0..40u32 {
            let dims = [
                rng.random_range(3..12usize),
                rng.random_range(3..12usize),
                rng.random_range(3..12usize),
            ];
            let sp = glam::DVec3::new(
                rng.random_range(0.5..2.5),
                rng.random_range(0.5..2.5),
                rng.random_range(0.5..2.5),
            );
            let rot = glam::DMat4::from_rotation_z(if seed % 3 == 0 {
                0.0
            } else {
                rng.random_range(0.0..6.0)
            }) * glam::DMat4::from_rotation_x(if seed % 2 == 0 { 0.0 } else { 0.7 });
            let world_from_voxel = glam::DMat4::from_translation(glam::DVec3::new(-3.0, 4.0, 1.0))
                * rot
                * glam::DMat4::from_scale(sp);
            let g = Grid {
                dims,
                world_from_voxel,
            };
            // Blobs (mostly interior voxels) or scattered voxels; 0 marks the class.
            let blob = seed % 2 == 0;
            let c = glam::DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) * 0.5;
            let f: Vec<f32> = (0..g.len())
                .map(|i| {
                    let v = g.ijk(i);
                    let u = glam::DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
                    let hit = if blob {
                        u.distance(c) < 0.35 * dims.iter().min().copied().unwrap_or(3) as f64 + 0.6
                    } else {
                        rng.random::<f64>() < 0.15
                    };
                    if hit {
                        0.0
                    } else {
                        1.0
                    }
                })
                .collect();
            let all = class_sites(&f, &g, false);
            if all.is_empty() {
                continue;
            }
            let sites = ClassSites::new(&f, &g);
            assert!(sites.boundary, "the test's grids have orthogonal axes");
            let mut hint = None;
            for k in 0..300 {
                // Inside the grid's box and beyond it; every 7th on a voxel centre or a
                // cell corner, where ties sit.
                let mut u = glam::DVec3::new(
                    rng.random_range(-2.0..dims[0] as f64 + 1.0),
                    rng.random_range(-2.0..dims[1] as f64 + 1.0),
                    rng.random_range(-2.0..dims[2] as f64 + 1.0),
                );
                if k % 7 == 0 {
                    u = (u * 2.0).round() * 0.5;
                }
                let p = g.world_from_voxel.transform_point3(u);
                let brute = all
                    .iter()
                    .map(|s| s.0.distance_squared(p))
                    .fold(f64::INFINITY, f64::min);
                let (d2, t, i, own) = sites.nearest(&f, &g, p, hint).expect("sites");
                assert_eq!(d2, brute, "seed {seed} query {k}");
                assert_eq!(t.pts[i].distance_squared(p), brute);
                if own {
                    hint = Some(i);
                }
            }
        }
    }
}
