//! The cost-to-go field of the map search (D17, step 1 of `planner::map`): one per
//! target, shared by every entry.

use glam::{DMat3, DMat4, DVec3};

use super::World;

/// The cost-to-go estimate of a target (module docs, step 1): per working-grid voxel,
/// ∫(a1 + a2·ḡ) ds (mm, before the division by L_min) along the cheapest 26-neighbour
/// chain of free voxel centres to the goal, with ḡ taken at the voxel centres.
#[derive(Clone, Debug)]
pub struct CostToGo {
    dims: [usize; 3],
    voxel_from_world: DMat4,
    /// Per voxel; `f32::INFINITY` where the goal cannot be reached.
    pub values: Vec<f32>,
    /// The goal voxels' cells' bounding box (world mm): no point outside it is in the goal.
    pub goal_box: (DVec3, DVec3),
    /// Per voxel, the voxel [`LOOKAHEAD_MM`] further along its cheapest chain to the
    /// goal (`u32::MAX` in the goal and where the goal cannot be reached).
    pub ahead: Vec<u32>,
    world_from_voxel: DMat4,
}

/// How far along the cheapest chain the direction of [`CostToGo::dirs`] looks (mm).
pub const LOOKAHEAD_MM: f64 = 6.0;

/// The 26 neighbour offsets.
fn offsets() -> Vec<[i64; 3]> {
    let mut v = Vec::with_capacity(26);
    for k in -1..=1i64 {
        for j in -1..=1i64 {
            for i in -1..=1i64 {
                if (i, j, k) != (0, 0, 0) {
                    v.push([i, j, k]);
                }
            }
        }
    }
    v
}

impl CostToGo {
    /// Builds the estimate of `world`'s goal. Deterministic (Dijkstra with ties by
    /// voxel index). Serial on purpose: it runs inside the world's `OnceLock` on the
    /// first call of `World::map_shared`, possibly from a rayon worker, and a parallel
    /// build there could steal a job that asks for the field again (re-entering it).
    pub fn build(world: &World) -> CostToGo {
        let g = &world.fields.grid;
        let dims = g.dims;
        let n = g.len();
        let r_cell = 0.5 * g.spacing().length();
        let c = &world.cost;
        let n_o = world.fields.classes();
        let w3 = DMat3::from_mat4(g.world_from_voxel);
        // Density a1 + a2·ḡ at each free voxel centre. A centre within r_c − r_cell of an
        // obstacle has no clear point in its cell: closed. Centres nearer than r_c but
        // open take g at r_c + 0.1 mm (finite, large).
        // With a target point and a final straight, no path's curved part enters the
        // ball of radius L − r_cell around the point (its straight starts on the sphere
        // of radius L): closed, so the field goes around it to the far side's seeds.
        let ball = match world.finish.point {
            Some(t) if world.finish.straight > r_cell => Some((t, world.finish.straight - r_cell)),
            _ => None,
        };
        let density: Vec<f32> = (0..n)
            .map(|i| {
                if !world.free[i] {
                    return f32::INFINITY;
                }
                if let Some((t, r)) = ball {
                    if (g.world(g.ijk(i)) - t).length() < r {
                        return f32::INFINITY;
                    }
                }
                let mut sum = 0.0;
                for f in &world.fields.fields {
                    let d = f[i] as f64;
                    if d <= c.r_c - r_cell {
                        return f32::INFINITY;
                    }
                    let den = d.max(c.r_c + 0.1).min(c.epsilon_d) - c.r_c;
                    sum += (c.epsilon_d - c.r_c) / den;
                }
                (c.a1 + c.a2 * sum / n_o as f64) as f32
            })
            .collect();
        let offs = offsets();
        let steps: Vec<(i64, f32)> = offs
            .iter()
            .map(|o| {
                let di = o[0] + dims[0] as i64 * (o[1] + dims[1] as i64 * o[2]);
                let l = (w3 * DVec3::new(o[0] as f64, o[1] as f64, o[2] as f64)).length();
                (di, l as f32)
            })
            .collect();
        // (value, density) side by side: a step reads both of its neighbour, one cache
        // line instead of two (the search is bound by memory latency on fine grids).
        let mut vd: Vec<[f32; 2]> = density.iter().map(|&d| [f32::INFINITY, d]).collect();
        drop(density);
        let mut parent = vec![u32::MAX; n];
        // Queue items pack (value bits, voxel) into one u64: an f32 ≥ 0 orders as its
        // bits, and ties go to the lower voxel index.
        let pack = |v: f32, i: u32| (u64::from(v.to_bits()) << 32) | u64::from(i);
        let mut heap = RadixHeap::default();
        // Goal voxels start at their seed (the final straight's cost with a target
        // point; zero for a region).
        for (k, &gv) in world.goal_voxels.iter().enumerate() {
            let seed = world.goal_seed.get(k).copied().unwrap_or(0.0);
            if vd[gv as usize][1].is_finite() && seed.is_finite() {
                vd[gv as usize][0] = seed;
                heap.push(pack(seed, gv));
            }
        }
        while let Some(item) = heap.pop() {
            let (vi, i) = (f32::from_bits((item >> 32) as u32), item as u32);
            let i = i as usize;
            if vi > vd[i][0] {
                continue;
            }
            let [x, y, z] = g.ijk(i);
            let rho_i = vd[i][1];
            // Away from the grid's faces every neighbour exists: no per-step test.
            let interior =
                x > 0 && y > 0 && z > 0 && x + 1 < dims[0] && y + 1 < dims[1] && z + 1 < dims[2];
            for (k, o) in offs.iter().enumerate() {
                if !interior
                    && g.index_signed([x as i64 + o[0], y as i64 + o[1], z as i64 + o[2]])
                        .is_none()
                {
                    continue;
                }
                let j = (i as i64 + steps[k].0) as usize;
                let [vj, rho_j] = vd[j];
                if !rho_j.is_finite() {
                    continue;
                }
                // The step costs its length times the smaller of its ends' densities.
                let nv = vi + steps[k].1 * rho_j.min(rho_i);
                if nv < vj {
                    vd[j][0] = nv;
                    parent[j] = i as u32;
                    heap.push(pack(nv, j as u32));
                }
            }
        }
        let values: Vec<f32> = vd.iter().map(|v| v[0]).collect();
        drop(vd);
        let half = DVec3::new(
            0.5 * (w3.x_axis.x.abs() + w3.y_axis.x.abs() + w3.z_axis.x.abs()),
            0.5 * (w3.x_axis.y.abs() + w3.y_axis.y.abs() + w3.z_axis.y.abs()),
            0.5 * (w3.x_axis.z.abs() + w3.y_axis.z.abs() + w3.z_axis.z.abs()),
        );
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for &gv in &world.goal_voxels {
            let p = g.world(g.ijk(gv as usize));
            lo = lo.min(p - half);
            hi = hi.max(p + half);
        }
        // Ancestors LOOKAHEAD_MM ahead, by repeated parent steps (goal voxels are their
        // own parent).
        let hops = (LOOKAHEAD_MM / g.spacing().min_element()).round().max(1.0) as usize;
        let mut anc: Vec<u32> = (0..n)
            .map(|i| {
                if parent[i] == u32::MAX {
                    i as u32
                } else {
                    parent[i]
                }
            })
            .collect();
        for _ in 1..hops {
            anc = anc
                .iter()
                .map(|&a| {
                    let p = parent[a as usize];
                    if p == u32::MAX {
                        a
                    } else {
                        p
                    }
                })
                .collect();
        }
        let ahead = (0..n)
            .map(|i| {
                if !values[i].is_finite() || anc[i] as usize == i {
                    u32::MAX
                } else {
                    anc[i]
                }
            })
            .collect();
        CostToGo {
            dims,
            voxel_from_world: g.voxel_from_world(),
            values,
            goal_box: (lo, hi),
            ahead,
            world_from_voxel: g.world_from_voxel,
        }
    }

    /// The voxel index nearest `p`, if inside the grid.
    #[inline]
    fn index(&self, p: DVec3) -> Option<usize> {
        let v = self
            .voxel_from_world
            .transform_point3(p + DVec3::splat(super::TIE_NUDGE_MM));
        let d = self.dims;
        let r = super::round_index;
        let (i, j, k) = (r(v.x)?, r(v.y)?, r(v.z)?);
        if i >= d[0] || j >= d[1] || k >= d[2] {
            return None;
        }
        Some(i + d[0] * (j + d[1] * k))
    }

    /// The estimate at a pose: [`CostToGo::at`] plus the length a needle of turning
    /// radius `radius` needs beyond a straight line to turn from `head` to the field's
    /// direction (angle θ: radius·(θ − sin θ), the far-target Dubins excess), times
    /// `density` (the smallest density, a1 + a2).
    #[inline]
    pub fn at_pose(&self, p: DVec3, head: DVec3, radius: f64, density: f64) -> f64 {
        self.at_and_pose(p, head, radius, density).1
    }

    /// [`CostToGo::at`] and [`CostToGo::at_pose`] from one voxel lookup.
    #[inline]
    pub fn at_and_pose(&self, p: DVec3, head: DVec3, radius: f64, density: f64) -> (f64, f64) {
        let Some(i) = self.index(p) else {
            return (f64::INFINITY, f64::INFINITY);
        };
        let v = self.values[i] as f64;
        let d = self.direction(i);
        if d == DVec3::ZERO || !v.is_finite() {
            return (v, v);
        }
        let th = head.dot(d).clamp(-1.0, 1.0).acos();
        (v, v + density * radius * (th - th.sin()))
    }

    /// The unit direction (world) from voxel `i` toward the voxel [`LOOKAHEAD_MM`] ahead
    /// on its cheapest chain; zero in the goal and where the goal cannot be reached.
    pub fn direction(&self, i: usize) -> DVec3 {
        let a = self.ahead[i];
        if a == u32::MAX {
            return DVec3::ZERO;
        }
        let d = self.dims;
        let ijk = |k: usize| {
            DVec3::new(
                (k % d[0]) as f64,
                ((k / d[0]) % d[1]) as f64,
                (k / (d[0] * d[1])) as f64,
            )
        };
        let w = self.world_from_voxel;
        (w.transform_point3(ijk(a as usize)) - w.transform_point3(ijk(i))).normalize_or_zero()
    }

    /// The estimate (mm, before the division by L_min) at a point: the value at its
    /// nearest voxel; infinite outside the grid or where the goal cannot be reached.
    #[inline]
    pub fn at(&self, p: DVec3) -> f64 {
        self.index(p)
            .map_or(f64::INFINITY, |i| self.values[i] as f64)
    }
}

/// A monotone min-queue of u64 keys (a radix heap): every key pushed is at least the
/// last one popped, as in Dijkstra, where a step adds a positive cost (a key below it
/// would be a bug: it panics). It pops the same keys in the same order as a binary heap,
/// at a fraction of the cost: a key sits in the bucket of the highest bit in which it
/// differs from the last key popped, and only the lowest non-empty bucket is ever
/// redistributed.
struct RadixHeap {
    last: u64,
    len: usize,
    buckets: [Vec<u64>; 65],
}

impl Default for RadixHeap {
    fn default() -> RadixHeap {
        RadixHeap {
            last: 0,
            len: 0,
            buckets: std::array::from_fn(|_| Vec::new()),
        }
    }
}

impl RadixHeap {
    fn bucket(&self, k: u64) -> usize {
        (64 - (k ^ self.last).leading_zeros()) as usize
    }

    fn push(&mut self, k: u64) {
        assert!(
            k >= self.last,
            "radix heap: key {k} below the last popped {}",
            self.last
        );
        let b = self.bucket(k);
        self.buckets[b].push(k);
        self.len += 1;
    }

    fn pop(&mut self) -> Option<u64> {
        if self.len == 0 {
            return None;
        }
        if self.buckets[0].is_empty() {
            let b = (1..65).find(|&b| !self.buckets[b].is_empty())?;
            let mut items = std::mem::take(&mut self.buckets[b]);
            self.last = *items.iter().min().expect("a non-empty bucket");
            // Each key now differs from the new last one below bit b: it moves to a lower
            // bucket, and bucket b gets its emptied allocation back.
            for k in items.drain(..) {
                let nb = self.bucket(k);
                self.buckets[nb].push(k);
            }
            self.buckets[b] = items;
        }
        self.len -= 1;
        self.buckets[0].pop()
    }
}

/// The first bytes of a written field ([`CostToGo::write`]); the digits are the format.
const MAGIC: &[u8; 8] = b"NPCTG002";

/// The magic of format 1 (every voxel stored), an older format that is refused.
const MAGIC_1: &[u8; 8] = b"NPCTG001";

/// The name of the written field in a sweep folder.
pub const FILE_NAME: &str = "cost_to_go.bin";

/// A 64-bit word hash (multiply and fold): the fingerprint of what a field depends on.
struct WordHash(u64);

impl WordHash {
    fn word(&mut self, w: u64) {
        let z = (self.0 ^ w).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = z ^ (z >> 31);
    }
    fn f64(&mut self, x: f64) {
        self.word(x.to_bits());
    }
    fn bytes(&mut self, b: &[u8]) {
        self.word(b.len() as u64);
        let mut chunks = b.chunks_exact(8);
        for c in &mut chunks {
            self.word(u64::from_le_bytes(c.try_into().expect("8 bytes")));
        }
        let mut last = [0u8; 8];
        last[..chunks.remainder().len()].copy_from_slice(chunks.remainder());
        self.word(u64::from_le_bytes(last));
    }
}

impl CostToGo {
    /// The fingerprint of everything the field of `world` is built from: the format and
    /// lookahead, the working grid and its affine, the free and goal voxels, every
    /// obstacle class's distances and the cost parameters (a1, a2, r_c, ε_d). Two worlds
    /// with the same fingerprint build the same field; a study point that changes none
    /// of these (entries, seed, budgets) keeps it.
    pub fn fingerprint(world: &World) -> u64 {
        let g = &world.fields.grid;
        let mut h = WordHash(0x6E70_6374_6731);
        h.bytes(MAGIC);
        h.f64(LOOKAHEAD_MM);
        for d in g.dims {
            h.word(d as u64);
        }
        for x in g.world_from_voxel.to_cols_array() {
            h.f64(x);
        }
        let free: Vec<u8> = world.free.iter().map(|&b| b as u8).collect();
        h.bytes(&free);
        h.bytes(bytemuck::cast_slice(&world.goal_voxels));
        if !world.goal_seed.is_empty() {
            h.bytes(bytemuck::cast_slice(&world.goal_seed));
        }
        for f in &world.fields.fields {
            h.bytes(bytemuck::cast_slice(f));
        }
        let c = &world.cost;
        for x in [c.a1, c.a2, c.r_c, c.epsilon_d] {
            h.f64(x);
        }
        h.0
    }

    /// Writes the field with `fingerprint` ([`CostToGo::fingerprint`] of its world) to
    /// `path`, through a temporary file and a rename. Little-endian: the magic, the
    /// fingerprint, dims (3 × u64), goal box (6 × f64), world-from-voxel affine (16 ×
    /// f64, columns); then one bit per voxel in voxel order (bit i % 8 of byte i / 8), set
    /// where the value is finite; then the value (f32) of each such voxel, then its voxel
    /// ahead (u32), in voxel order. The goal is unreachable from about 80 % of a brain
    /// volume's voxels (outside the brain, obstacles), so this is a fifth of storing
    /// every voxel: 1.9 MB against 8.7 MB at 2 mm, 15.5 against 68 MB at 1 mm.
    pub fn write(&self, path: &std::path::Path, fingerprint: u64) -> crate::error::Result<()> {
        let n = self.values.len();
        let finite: Vec<usize> = (0..n).filter(|&i| self.values[i].is_finite()).collect();
        let mut b = Vec::with_capacity(8 + 8 + 24 + 48 + 128 + n.div_ceil(8) + 8 * finite.len());
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&fingerprint.to_le_bytes());
        for d in self.dims {
            b.extend_from_slice(&(d as u64).to_le_bytes());
        }
        for x in self
            .goal_box
            .0
            .to_array()
            .into_iter()
            .chain(self.goal_box.1.to_array())
        {
            b.extend_from_slice(&x.to_le_bytes());
        }
        for x in self.world_from_voxel.to_cols_array() {
            b.extend_from_slice(&x.to_le_bytes());
        }
        let mut mask = vec![0u8; n.div_ceil(8)];
        for &i in &finite {
            mask[i / 8] |= 1 << (i % 8);
        }
        b.extend_from_slice(&mask);
        for &i in &finite {
            b.extend_from_slice(&self.values[i].to_le_bytes());
        }
        for &i in &finite {
            b.extend_from_slice(&self.ahead[i].to_le_bytes());
        }
        crate::atomic::write_atomic(path, &b)
    }

    /// Reads a field written by [`CostToGo::write`], refusing (one-line errors naming
    /// the file) a file that is not one, is truncated, or was built for another world
    /// (its fingerprint differs from `fingerprint`).
    pub fn read(path: &std::path::Path, fingerprint: u64) -> crate::error::Result<CostToGo> {
        use crate::error::Error;
        let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let bad = |msg: String| Error::Input(format!("{}: {msg}", path.display()));
        const HEAD: usize = 8 + 8 + 24 + 48 + 128;
        if b.len() >= 8 && &b[..8] == MAGIC_1 {
            return Err(bad(
                "a cost-to-go field of an older needleplan (format NPCTG001); remove it and it is built again".into(),
            ));
        }
        if b.len() < HEAD || &b[..8] != MAGIC {
            return Err(bad("not a needleplan cost-to-go field (NPCTG002)".into()));
        }
        let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().expect("8 bytes"));
        let f64_at = |o: usize| f64::from_le_bytes(b[o..o + 8].try_into().expect("8 bytes"));
        let fp = u64_at(8);
        if fp != fingerprint {
            return Err(bad(format!(
                "built for another world (fingerprint {fp:016x}, this scenario's \
                 {fingerprint:016x}: another volume, target, obstacles or cost); remove it \
                 or point to the right one"
            )));
        }
        let dims = [
            u64_at(16) as usize,
            u64_at(24) as usize,
            u64_at(32) as usize,
        ];
        let n = dims[0]
            .checked_mul(dims[1])
            .and_then(|v| v.checked_mul(dims[2]));
        let Some(n) = n.filter(|&n| n.div_ceil(8) <= b.len() - HEAD) else {
            return Err(bad(
                "truncated or malformed (voxel mask shorter than its dims)".into(),
            ));
        };
        let mask = &b[HEAD..HEAD + n.div_ceil(8)];
        let finite: Vec<usize> = (0..n)
            .filter(|&i| mask[i / 8] >> (i % 8) & 1 == 1)
            .collect();
        let data = HEAD + n.div_ceil(8);
        if b.len() != data + 8 * finite.len() {
            return Err(bad(format!(
                "truncated or malformed ({} bytes, a {}×{}×{} field with {} reachable voxels takes {})",
                b.len(),
                dims[0],
                dims[1],
                dims[2],
                finite.len(),
                data + 8 * finite.len()
            )));
        }
        let lo = DVec3::new(f64_at(40), f64_at(48), f64_at(56));
        let hi = DVec3::new(f64_at(64), f64_at(72), f64_at(80));
        let mut cols = [0.0; 16];
        for (k, c) in cols.iter_mut().enumerate() {
            *c = f64_at(88 + 8 * k);
        }
        let world_from_voxel = DMat4::from_cols_array(&cols);
        let m = finite.len();
        let word = |k: usize| -> [u8; 4] {
            b[data + 4 * k..data + 4 * k + 4]
                .try_into()
                .expect("4 bytes")
        };
        let mut values = vec![f32::INFINITY; n];
        let mut ahead = vec![u32::MAX; n];
        for (k, &i) in finite.iter().enumerate() {
            values[i] = f32::from_le_bytes(word(k));
            ahead[i] = u32::from_le_bytes(word(m + k));
        }
        if let Some(i) = finite
            .iter()
            .find(|&&i| !values[i].is_finite() || (ahead[i] != u32::MAX && ahead[i] as usize >= n))
        {
            return Err(bad(format!(
                "malformed (voxel {i}: a reachable voxel needs a finite value and a voxel ahead inside the grid)"
            )));
        }
        Ok(CostToGo {
            dims,
            voxel_from_world: world_from_voxel.inverse(),
            values,
            goal_box: (lo, hi),
            ahead,
            world_from_voxel,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::RadixHeap;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    /// Dijkstra-like use (every push at least the last pop, distinct keys): the radix heap
    /// pops exactly what a binary heap pops, over many seeds.
    #[test]
    fn the_radix_heap_pops_as_a_binary_heap_does() {
        for seed in 0..200u64 {
            let mut rng = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
            let mut next = move || {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                rng
            };
            let (mut radix, mut binary) = (RadixHeap::default(), BinaryHeap::new());
            let mut seen = std::collections::HashSet::new();
            let mut last = 0u64;
            let mut push = |k: u64, r: &mut RadixHeap, b: &mut BinaryHeap<Reverse<u64>>| {
                if seen.insert(k) {
                    r.push(k);
                    b.push(Reverse(k));
                }
            };
            for _ in 0..5 {
                let k = next() >> (next() % 40);
                push(k, &mut radix, &mut binary);
            }
            for _ in 0..2000 {
                match (radix.pop(), binary.pop()) {
                    (Some(a), Some(Reverse(b))) => {
                        assert_eq!(a, b, "seed {seed}");
                        assert!(a >= last);
                        last = a;
                    }
                    (None, None) => break,
                    (a, b) => panic!("seed {seed}: {a:?} against {b:?}"),
                }
                for _ in 0..(next() % 4) {
                    let k = last.saturating_add(next() >> (next() % 60 + 4));
                    push(k, &mut radix, &mut binary);
                }
            }
        }
    }
}
