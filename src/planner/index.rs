//! A uniform-grid spatial index over the RRT* tree's vertices for NearestReachable
//! (eq. 5) and Near (radius) queries, with answers identical to a linear scan (D14).
//!
//! Vertex positions never move (rewiring changes headings, costs and parents only), so
//! each vertex is filed once in the cell that holds its position. Cells are cubes of
//! side `cell` (mm) over a box covering the volume and the root; the outermost cells
//! extend to infinity, so every point has a cell and the lower bounds below hold for
//! points outside the box too.
//!
//! * **Near** visits the cells that overlap the query ball (with a margin against
//!   rounding), tests each vertex with the scan's own predicate and sorts the hits by
//!   id: the scan's order.
//! * **NearestReachable** visits Chebyshev rings of cells around the query's cell.
//!   Eq. (5) is ρ = w_d·d²/D² + w_θ(1 − cos θ)² ≥ w_d·d²/D², so a cell (and a ring)
//!   whose smallest distance to the query gives a bound above the best ρ found so far
//!   cannot hold the answer; the search ends when a whole ring is beyond the bound or
//!   outside the occupied cells. Candidates are compared by (ρ, id), so ties go to the
//!   lowest id, as in the scan; ρ is computed by the same function as the scan.

use glam::DVec3;

/// The terms of eq. (5) for one world, shared by the scan and the index so that both
/// compute ρ with the same floating-point operations.
#[derive(Clone, Copy, Debug)]
pub struct Eq5 {
    /// 1 / D² (D: the normalising diagonal, mm).
    pub inv_diag2: f64,
    pub w_d: f64,
    pub w_t: f64,
    /// κ_max².
    pub k2: f64,
}

impl Eq5 {
    /// ρ of the vertex `(p, h)` for the sample `q` when its Curve to `q` is ahead with
    /// κ ≤ κ_max and its position term does not exceed `bound`; `None` otherwise.
    #[inline]
    pub fn rho(&self, q: DVec3, p: DVec3, h: DVec3, bound: f64) -> Option<f64> {
        let c = q - p;
        let along = c.dot(h);
        if along <= 0.0 {
            return None;
        }
        let d2 = c.length_squared();
        let rho_d = self.w_d * d2 * self.inv_diag2;
        if rho_d > bound {
            return None;
        }
        // κ ≤ κ_max  ⇔  4‖c × h‖² ≤ κ_max² ‖c‖⁴, with ‖c × h‖² = ‖c‖² − (c·h)².
        let perp2 = (d2 - along * along).max(0.0);
        if 4.0 * perp2 > self.k2 * d2 * d2 {
            return None;
        }
        let one_minus_cos = 1.0 - along / d2.sqrt();
        Some(rho_d + self.w_t * one_minus_cos * one_minus_cos)
    }
}

/// Sentinel for "no vertex" / "no cell".
const NONE: u32 = u32::MAX;

/// An occupied cell: the ball that holds its vertices and their heading buckets.
#[derive(Clone, Debug)]
struct Cell {
    /// The first vertex's position; every vertex of the cell lies within `radius` of it.
    centre: DVec3,
    radius: f64,
    buckets: Vec<Bucket>,
}

/// The vertices of a cell whose headings fall in one bin of the cube map.
#[derive(Clone, Debug)]
struct Bucket {
    bin: u8,
    /// Every heading a member had (or has) lies within `alpha` (rad) of `axis`.
    axis: DVec3,
    alpha: f64,
    members: Vec<u32>,
}

/// Bins per cube face side: 6·B² heading bins.
const B: usize = 3;

/// Heading bin of a unit vector on the cube map (face of the largest component, then a
/// B × B subdivision of the face).
#[inline]
fn bin_of(h: DVec3) -> u8 {
    let a = h.abs();
    let (face, u, v, m) = if a.x >= a.y && a.x >= a.z {
        (usize::from(h.x < 0.0), h.y, h.z, a.x)
    } else if a.y >= a.z {
        (2 + usize::from(h.y < 0.0), h.x, h.z, a.y)
    } else {
        (4 + usize::from(h.z < 0.0), h.x, h.y, a.z)
    };
    let m = if m > 0.0 { m } else { 1.0 };
    let q = |t: f64| (((t / m + 1.0) * 0.5 * B as f64) as usize).min(B - 1);
    (face * B * B + q(u) * B + q(v)) as u8
}

/// Angle (rad) between two vectors.
#[inline]
fn angle(a: DVec3, b: DVec3) -> f64 {
    a.cross(b).length().atan2(a.dot(b))
}

/// The grid (see the module docs).
#[derive(Clone, Debug)]
pub struct GridIndex {
    origin: DVec3,
    cell: f64,
    dims: [i64; 3],
    /// Slot in `cells` of each grid cell (`NONE` when empty).
    slot: Vec<u32>,
    cells: Vec<Cell>,
    /// Per vertex: (cell slot, bucket in the cell, position among the members).
    home: Vec<(u32, u32, u32)>,
    /// Occupied cell range (inclusive), per axis; empty when lo > hi.
    occ_lo: [i64; 3],
    occ_hi: [i64; 3],
}

impl GridIndex {
    /// An empty index with cubic cells of side `cell` (mm) over the box `lo..hi`.
    pub fn new(lo: DVec3, hi: DVec3, cell: f64) -> GridIndex {
        let cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            1.0
        };
        let ext = (hi - lo).max(DVec3::ZERO);
        let dims = [
            ((ext.x / cell).ceil() as i64).clamp(1, 1024),
            ((ext.y / cell).ceil() as i64).clamp(1, 1024),
            ((ext.z / cell).ceil() as i64).clamp(1, 1024),
        ];
        let n = (dims[0] * dims[1] * dims[2]) as usize;
        GridIndex {
            origin: lo,
            cell,
            dims,
            slot: vec![NONE; n],
            cells: Vec::new(),
            home: Vec::new(),
            occ_lo: [i64::MAX; 3],
            occ_hi: [i64::MIN; 3],
        }
    }

    /// Number of vertices filed.
    pub fn len(&self) -> usize {
        self.home.len()
    }

    /// True when no vertex is filed.
    pub fn is_empty(&self) -> bool {
        self.home.is_empty()
    }

    /// Cell coordinates of a point (clamped to the grid: outer cells are unbounded).
    #[inline]
    fn cell_of(&self, p: DVec3) -> [i64; 3] {
        let r = (p - self.origin) / self.cell;
        let f = |x: f64, n: i64| -> i64 {
            if x.is_nan() {
                0
            } else {
                (x.floor().clamp(-1.0, n as f64) as i64).clamp(0, n - 1)
            }
        };
        [
            f(r.x, self.dims[0]),
            f(r.y, self.dims[1]),
            f(r.z, self.dims[2]),
        ]
    }

    #[inline]
    fn flat(&self, c: [i64; 3]) -> usize {
        (c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])) as usize
    }

    /// Puts `id` with heading `h` into the right bucket of cell `k`; returns its home.
    fn file(&mut self, k: u32, id: u32, h: DVec3) -> (u32, u32, u32) {
        let bin = bin_of(h);
        let cell = &mut self.cells[k as usize];
        let bi = match cell.buckets.iter().position(|b| b.bin == bin) {
            Some(i) => i,
            None => {
                cell.buckets.push(Bucket {
                    bin,
                    axis: h,
                    alpha: 0.0,
                    members: Vec::new(),
                });
                cell.buckets.len() - 1
            }
        };
        let b = &mut cell.buckets[bi];
        b.alpha = b.alpha.max(angle(h, b.axis));
        b.members.push(id);
        (k, bi as u32, (b.members.len() - 1) as u32)
    }

    /// Files vertex `id` (ids must be added in order 0, 1, 2, …) at `p` with heading `h`.
    pub fn insert(&mut self, id: u32, p: DVec3, h: DVec3) {
        debug_assert_eq!(id as usize, self.home.len());
        let c = self.cell_of(p);
        let f = self.flat(c);
        if self.slot[f] == NONE {
            self.slot[f] = self.cells.len() as u32;
            self.cells.push(Cell {
                centre: p,
                radius: 0.0,
                buckets: Vec::new(),
            });
        }
        let k = self.slot[f];
        let cell = &mut self.cells[k as usize];
        cell.radius = cell.radius.max((p - cell.centre).length());
        let home = self.file(k, id, h);
        self.home.push(home);
        for a in 0..3 {
            self.occ_lo[a] = self.occ_lo[a].min(c[a]);
            self.occ_hi[a] = self.occ_hi[a].max(c[a]);
        }
    }

    /// Records that vertex `id` now has heading `h` (after a rewire).
    pub fn set_heading(&mut self, id: u32, h: DVec3) {
        let (k, bi, pi) = self.home[id as usize];
        let b = &mut self.cells[k as usize].buckets[bi as usize];
        if b.bin == bin_of(h) {
            b.alpha = b.alpha.max(angle(h, b.axis));
            return;
        }
        b.members.swap_remove(pi as usize);
        if let Some(&moved) = b.members.get(pi as usize) {
            self.home[moved as usize].2 = pi;
        }
        self.home[id as usize] = self.file(k, id, h);
    }

    /// Squared distance from `q` to cell `c` (its box, unbounded at the grid's outer
    /// faces), shrunk slightly so that it never exceeds the squared distance computed
    /// in floating point from `q` to a vertex filed in that cell.
    #[inline]
    fn cell_dist2(&self, q: DVec3, c: [i64; 3]) -> f64 {
        let qa = q.to_array();
        let oa = self.origin.to_array();
        let mut s = 0.0;
        for a in 0..3 {
            let lo = if c[a] == 0 {
                f64::NEG_INFINITY
            } else {
                oa[a] + c[a] as f64 * self.cell
            };
            let hi = if c[a] == self.dims[a] - 1 {
                f64::INFINITY
            } else {
                oa[a] + (c[a] + 1) as f64 * self.cell
            };
            let g = if qa[a] < lo {
                lo - qa[a]
            } else if qa[a] > hi {
                qa[a] - hi
            } else {
                0.0
            };
            let g = (g - 1e-6 * (1.0 + self.cell)).max(0.0);
            s += g * g;
        }
        s * (1.0 - 1e-12)
    }

    /// Near: the ids `v` with `(pos[v] − q)² ≤ r2` (the scan's test), ascending.
    pub fn near(&self, pos: &[DVec3], q: DVec3, r2: f64, out: &mut Vec<u32>) {
        out.clear();
        if self.is_empty() {
            return;
        }
        let r = r2.max(0.0).sqrt();
        let m = 1e-6 * (1.0 + r) + 1e-9 * q.abs().max_element();
        let lo = self.cell_of(q - DVec3::splat(r + m));
        let hi = self.cell_of(q + DVec3::splat(r + m));
        let lo = [0, 1, 2].map(|a| lo[a].max(self.occ_lo[a]));
        let hi = [0, 1, 2].map(|a| hi[a].min(self.occ_hi[a]));
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let k = self.slot[self.flat([x, y, z])];
                    if k == NONE {
                        continue;
                    }
                    for b in &self.cells[k as usize].buckets {
                        for &v in &b.members {
                            if (pos[v as usize] - q).length_squared() <= r2 {
                                out.push(v);
                            }
                        }
                    }
                }
            }
        }
        out.sort_unstable();
    }

    /// NearestReachable: the id minimising eq. (5) among the vertices `(pos[v],
    /// head[v])` whose Curve to `q` is ahead with κ ≤ κ_max (ties: the lowest id).
    pub fn nearest_reachable(
        &self,
        eq: &Eq5,
        pos: &[DVec3],
        head: &[DVec3],
        q: DVec3,
    ) -> Option<usize> {
        if self.is_empty() {
            return None;
        }
        let c0 = self.cell_of(q);
        let mut best = f64::INFINITY;
        let mut arg = u32::MAX;
        let ksq = eq.k2.sqrt();
        let visit = |c: [i64; 3], best: &mut f64, arg: &mut u32| {
            const EPS: f64 = 1e-7;
            let k = self.slot[self.flat(c)];
            if k == NONE {
                return;
            }
            let cell = &self.cells[k as usize];
            // Position term: ρ ≥ w_d·d²/D² with d at least the distance to the cell's box
            // and to its ball.
            let qc = q - cell.centre;
            let dc = qc.length();
            let ball = (dc - cell.radius - EPS).max(0.0);
            let d2 = self.cell_dist2(q, c).max(ball * ball * (1.0 - 1e-12));
            let pos_lb = eq.w_d * d2 * eq.inv_diag2;
            if pos_lb > *best {
                return;
            }
            // Every direction from a vertex of the cell to q lies within β of q − centre;
            // every heading of a bucket within α of its axis: the angle θ between them
            // is at least φ − α − β. Reachable needs θ < π/2 and sin θ ≤ κ_max·d/2.
            let r = cell.radius + EPS;
            let far = dc > r * (1.0 + 1e-9);
            let beta = if far { (r / dc).min(1.0).asin() } else { 0.0 };
            let s = ksq * (dc + r) * 0.5 * (1.0 + 1e-9);
            let theta_max = if s < 1.0 {
                s.asin() + EPS
            } else {
                std::f64::consts::FRAC_PI_2
            };
            for b in &cell.buckets {
                if far {
                    let theta = angle(qc, b.axis) - b.alpha - beta - EPS;
                    if theta > 0.0 {
                        if theta >= theta_max {
                            continue;
                        }
                        let omc = 1.0 - theta.cos();
                        if (pos_lb + eq.w_t * omc * omc) * (1.0 - 1e-9) > *best {
                            continue;
                        }
                    }
                }
                for &v in &b.members {
                    let vu = v as usize;
                    if let Some(rho) = eq.rho(q, pos[vu], head[vu], *best) {
                        if rho < *best || (rho == *best && v < *arg) {
                            *best = rho;
                            *arg = v;
                        }
                    }
                }
            }
        };
        // Rings: every cell at Chebyshev offset k from c0 lies (k − 1) full interior
        // cells away from q's cell along some axis.
        let kmax = (0..3)
            .map(|a| (c0[a] - self.occ_lo[a]).max(self.occ_hi[a] - c0[a]))
            .max()
            .unwrap_or(0)
            .max(0);
        for k in 0..=kmax {
            if k >= 2 {
                let g = ((k - 1) as f64 * self.cell) * (1.0 - 1e-9) - 1e-6 * (1.0 + self.cell);
                let g = g.max(0.0);
                if eq.w_d * (g * g) * (1.0 - 1e-12) * eq.inv_diag2 > best {
                    break;
                }
            }
            let lo = [0, 1, 2].map(|a| (c0[a] - k).max(self.occ_lo[a]));
            let hi = [0, 1, 2].map(|a| (c0[a] + k).min(self.occ_hi[a]));
            if (0..3).any(|a| lo[a] > hi[a]) {
                continue;
            }
            for z in lo[2]..=hi[2] {
                let zf = (z - c0[2]).abs() == k;
                for y in lo[1]..=hi[1] {
                    let yf = zf || (y - c0[1]).abs() == k;
                    if yf {
                        for x in lo[0]..=hi[0] {
                            visit([x, y, z], &mut best, &mut arg);
                        }
                    } else {
                        // Off the y and z faces (then k > 0): only the two x faces.
                        for x in [c0[0] - k, c0[0] + k] {
                            if x >= lo[0] && x <= hi[0] {
                                visit([x, y, z], &mut best, &mut arg);
                            }
                        }
                    }
                }
            }
        }
        (arg != u32::MAX).then_some(arg as usize)
    }
}

/// NearestReachable as a linear scan over `(pos, head)` (the reference the index is
/// tested against): the lowest index minimising eq. (5) among the reachable vertices.
pub fn scan(eq: &Eq5, pos: &[DVec3], head: &[DVec3], q: DVec3) -> Option<usize> {
    let mut best = f64::INFINITY;
    let mut arg = None;
    for (v, (&p, &h)) in pos.iter().zip(head).enumerate() {
        if let Some(rho) = eq.rho(q, p, h, best) {
            if rho < best {
                best = rho;
                arg = Some(v);
            }
        }
    }
    arg
}

/// Near as a linear scan: the indices `v` with `(pos[v] − q)² ≤ r2`, ascending.
pub fn near_scan(pos: &[DVec3], q: DVec3, r2: f64, out: &mut Vec<u32>) {
    out.clear();
    for (v, p) in pos.iter().enumerate() {
        if (*p - q).length_squared() <= r2 {
            out.push(v as u32);
        }
    }
}
