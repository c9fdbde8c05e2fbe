//! The obstacle voxel centres of one class in a static k-d tree, for the exact nearest
//! obstacle voxel centre at the samples of a clearance profile (`planner::profile`).

use glam::DVec3;

/// The obstacle voxel centres of one class in a static k-d tree with buckets of at most
/// [`SiteTree::LEAF`] sites (exact nearest neighbour: the same Euclidean distance
/// between world points as a brute-force scan).
#[derive(Clone, Debug)]
pub(crate) struct SiteTree {
    /// Sites in tree order: each leaf's sites are contiguous.
    pub(crate) pts: Vec<DVec3>,
    pub(crate) ijk: Vec<[u32; 3]>,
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

    pub(crate) fn new(mut sites: Vec<(DVec3, [u32; 3])>) -> SiteTree {
        // Splits on the axis of the widest extent at the median (ties broken by voxel
        // index, so the tree depends only on the set of sites).
        fn build(v: &mut [(DVec3, [u32; 3])], offset: usize, nodes: &mut Vec<SiteNode>) -> u32 {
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
            v.select_nth_unstable_by(mid, |p, q| p.0[a].total_cmp(&q.0[a]).then(p.1.cmp(&q.1)));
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
        let mut nodes = Vec::new();
        if !sites.is_empty() {
            build(&mut sites, 0, &mut nodes);
        }
        SiteTree {
            pts: sites.iter().map(|s| s.0).collect(),
            ijk: sites.iter().map(|s| s.1).collect(),
            nodes,
        }
    }

    /// The nearest site to `q`: (squared distance mm², its index); of equal ones, the
    /// first met. `hint` (a site near `q`, e.g. the previous sample's nearest) only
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
                        if d2 < best.0 {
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

#[cfg(test)]
mod tests {
    use super::SiteTree;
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
            let tree = SiteTree::new(sites.clone());
            let mut hint = None;
            for _ in 0..200 {
                let q = DVec3::new(next(), next(), next()) * 80.0 - DVec3::splat(10.0);
                let brute = sites
                    .iter()
                    .map(|s| s.0.distance_squared(q))
                    .fold(f64::INFINITY, f64::min);
                for h in [None, hint] {
                    let (d2, i) = tree.nearest(q, h).expect("sites");
                    assert_eq!(d2, brute, "seed {seed}");
                    assert_eq!(tree.pts[i].distance_squared(q), brute);
                    hint = Some(i);
                }
            }
        }
    }
}
