//! The spatial index over the RRT* tree's vertices for NearestReachable (eq. 5) and Near
//! (radius) queries, with answers identical to a linear scan, ties included (D14).
//!
//! Vertex positions never move (rewiring changes headings, costs and parents only).
//!
//! * **NearestReachable** goes through a k-d tree over the positions. New vertices
//!   descend to a leaf, which splits at its median when it holds more than
//!   [`LEAF_MAX`]; the whole tree is rebuilt balanced whenever the vertex count has
//!   doubled. Every node keeps the box and a bounding ball of its members' positions
//!   and a cone that holds their headings. A node is skipped when either bound proves
//!   that none of its members can beat the best answer found so far:
//!   - eq. (5) is ρ = w_d·d²/D² + w_θ(1 − cos θ)² ≥ w_d·d²/D², with d at least the
//!     distance from the query to the box;
//!   - a member is reachable only if the angle θ between its heading and the direction
//!     to the query is below π/2 with sin θ ≤ κ_max·d/2. Seen from the query, the ball
//!     (centre c, radius r) lies within β = asin(r/|q − c|) of the direction to c, and
//!     the headings within α of the cone's axis, so θ ≥ φ − α − β (φ: the angle between
//!     q − c and the axis) while d ≤ |q − c| + r bounds the angle allowed.
//!
//!   Both tests compare cosines (no trigonometric calls) and carry margins far above
//!   the rounding of the per-vertex test, which is the scan's own function. Candidates
//!   compare by (ρ, id), so ties go to the lowest id, as in the scan. A new vertex or a
//!   rewire that turns a heading refits its leaf's bounds to the leaf's members and
//!   widens the ancestors' bounds to hold it.
//! * **Near** visits the cells of a uniform grid that overlap the query ball (with a
//!   margin against rounding), tests each vertex with the scan's own predicate and sorts
//!   the hits by id: the scan's order.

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

/// Sentinel for "no vertex" / "no node" / "no cell".
const NONE: u32 = u32::MAX;

/// Most vertices of a leaf before it splits; a balanced rebuild makes leaves of at
/// most half as many. Measured on real trees (criterion `tree_queries`, quiet machine):
/// 24 answered 1.3× faster than 8 at 6851 vertices and about as fast as 32 at 624.
pub const LEAF_MAX: usize = 24;

/// One node of the k-d tree.
#[derive(Clone, Debug)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    centre: DVec3,
    /// Every member lies within `radius` of `centre` (a little more, against rounding).
    radius: f64,
    axis: DVec3,
    /// Every member's heading h has h·axis ≥ cos_a: (cos_a, sin_a) = (cos α, sin α).
    cos_a: f64,
    sin_a: f64,
    /// Children (both `NONE` for a leaf).
    left: u32,
    right: u32,
}

/// The rest of a node, kept apart so that the search reads compact nodes.
#[derive(Clone, Debug, Default)]
struct Info {
    parent: u32,
    /// The split: the left child holds the positions with `p[dim] < value`.
    dim: u8,
    value: f64,
    /// A leaf's vertices, and their positions and headings (copies kept next to each
    /// other for the search).
    members: Vec<u32>,
    points: Vec<(DVec3, DVec3)>,
}

impl Node {
    /// A node holding `ids` (bounds computed from them; no children yet).
    fn over(ids: &[u32], pos: &[DVec3], head: &[DVec3]) -> Node {
        let points: Vec<(DVec3, DVec3)> = ids
            .iter()
            .map(|&v| (pos[v as usize], head[v as usize]))
            .collect();
        Node::fit(&points)
    }

    /// A node whose bounds fit the members `(position, heading)` (no children yet).
    fn fit(points: &[(DVec3, DVec3)]) -> Node {
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        let mut sum = DVec3::ZERO;
        for &(p, h) in points {
            lo = lo.min(p);
            hi = hi.max(p);
            sum += h;
        }
        let centre = (lo + hi) * 0.5;
        let axis = sum.try_normalize().unwrap_or(points[0].1);
        let mut node = Node {
            lo,
            hi,
            centre,
            radius: 0.0,
            axis,
            cos_a: 1.0,
            sin_a: 0.0,
            left: NONE,
            right: NONE,
        };
        for &(p, h) in points {
            node.hold(p, h);
        }
        node
    }

    /// Refits a leaf's bounds to its members (tighter than widening them one by one).
    fn refit(&mut self, points: &[(DVec3, DVec3)]) {
        let (left, right) = (self.left, self.right);
        *self = Node::fit(points);
        (self.left, self.right) = (left, right);
    }

    /// Widens the ball and the cone to hold a member at `p` with heading `h` (the box
    /// is widened by the caller where `p` is new).
    #[inline]
    fn hold(&mut self, p: DVec3, h: DVec3) {
        let d = (p - self.centre).length();
        let r = d * (1.0 + 1e-12) + 1e-9 * (1.0 + self.centre.abs().max_element());
        if r > self.radius {
            self.radius = r;
        }
        self.turn(h);
    }

    /// Widens the cone to hold the heading `h`.
    #[inline]
    fn turn(&mut self, h: DVec3) {
        let c = h.dot(self.axis) - 1e-12;
        if c < self.cos_a {
            self.cos_a = c.clamp(-1.0, 1.0);
            self.sin_a = (1.0 - self.cos_a * self.cos_a).max(0.0).sqrt();
        }
    }

    #[inline]
    fn is_leaf(&self) -> bool {
        self.left == NONE
    }
}

/// The k-d tree of NearestReachable (see the module docs).
#[derive(Clone, Debug, Default)]
struct KdTree {
    nodes: Vec<Node>,
    info: Vec<Info>,
    /// Per vertex: the leaf that holds it.
    leaf: Vec<u32>,
    /// Vertex count at the last balanced rebuild.
    built: usize,
}

impl KdTree {
    /// Rebuilds the tree balanced over all vertices.
    fn rebuild(&mut self, pos: &[DVec3], head: &[DVec3]) {
        self.nodes.clear();
        self.info.clear();
        self.leaf.resize(pos.len(), NONE);
        let mut ids: Vec<u32> = (0..pos.len() as u32).collect();
        self.built = pos.len();
        if !ids.is_empty() {
            self.build(&mut ids, NONE, pos, head);
        }
    }

    /// Builds the node over `ids` (reordering them) and its subtree, with leaves of at
    /// most `LEAF_MAX / 2` vertices; returns its index.
    fn build(&mut self, ids: &mut [u32], parent: u32, pos: &[DVec3], head: &[DVec3]) -> u32 {
        if ids.len() <= LEAF_MAX / 2 {
            return self.push_leaf(ids, parent, pos, head);
        }
        let me = self.nodes.len() as u32;
        self.nodes.push(Node::over(ids, pos, head));
        self.info.push(Info {
            parent,
            ..Info::default()
        });
        let (dim, value, mid) = median_split(ids, &self.nodes[me as usize], pos);
        let (a, b) = ids.split_at_mut(mid);
        let l = self.build(a, me, pos, head);
        let r = self.build(b, me, pos, head);
        let n = &mut self.nodes[me as usize];
        (n.left, n.right) = (l, r);
        let i = &mut self.info[me as usize];
        (i.dim, i.value) = (dim, value);
        me
    }

    /// Appends a leaf holding `ids` below `parent`; returns its index.
    fn push_leaf(&mut self, ids: &[u32], parent: u32, pos: &[DVec3], head: &[DVec3]) -> u32 {
        let me = self.nodes.len() as u32;
        let points: Vec<(DVec3, DVec3)> = ids
            .iter()
            .map(|&v| (pos[v as usize], head[v as usize]))
            .collect();
        self.nodes.push(Node::fit(&points));
        self.info.push(Info {
            parent,
            members: ids.to_vec(),
            points,
            ..Info::default()
        });
        for &v in ids {
            self.leaf[v as usize] = me;
        }
        me
    }

    /// Files the newest vertex `v` (`pos` and `head` already hold it).
    fn insert(&mut self, v: u32, pos: &[DVec3], head: &[DVec3]) {
        self.leaf.push(NONE);
        if pos.len() >= 2 * self.built.max(LEAF_MAX) || self.nodes.is_empty() {
            return self.rebuild(pos, head);
        }
        let (p, h) = (pos[v as usize], head[v as usize]);
        let mut k = 0u32;
        // Internal nodes on the way widen to hold the vertex; its leaf is refit.
        loop {
            let n = &mut self.nodes[k as usize];
            if n.is_leaf() {
                break;
            }
            n.lo = n.lo.min(p);
            n.hi = n.hi.max(p);
            n.hold(p, h);
            let i = &self.info[k as usize];
            k = if p[i.dim as usize] < i.value {
                n.left
            } else {
                n.right
            };
        }
        self.leaf[v as usize] = k;
        let leaf = &mut self.info[k as usize];
        leaf.members.push(v);
        leaf.points.push((p, h));
        self.nodes[k as usize].refit(&leaf.points);
        if leaf.members.len() > LEAF_MAX {
            leaf.points = Vec::new();
            let mut ids = std::mem::take(&mut leaf.members);
            let (dim, value, mid) = median_split(&mut ids, &self.nodes[k as usize], pos);
            let l = self.push_leaf(&ids[..mid], k, pos, head);
            let r = self.push_leaf(&ids[mid..], k, pos, head);
            let n = &mut self.nodes[k as usize];
            (n.left, n.right) = (l, r);
            let i = &mut self.info[k as usize];
            (i.dim, i.value) = (dim, value);
        }
    }

    /// Widens the cones from `v`'s leaf up to the root to hold its new heading `h`.
    fn turn(&mut self, v: u32, h: DVec3) {
        let k = self.leaf[v as usize];
        let leaf = &mut self.info[k as usize];
        if let Some(i) = leaf.members.iter().position(|&u| u == v) {
            leaf.points[i].1 = h;
        }
        self.nodes[k as usize].refit(&leaf.points);
        let mut k = leaf.parent;
        while k != NONE {
            self.nodes[k as usize].turn(h);
            k = self.info[k as usize].parent;
        }
    }
}

/// Splits `ids` at the median of the node's widest box axis: (axis, value, count left),
/// with every left position below `value` along the axis and none of the right ones.
fn median_split(ids: &mut [u32], n: &Node, pos: &[DVec3]) -> (u8, f64, usize) {
    let e = n.hi - n.lo;
    let dim = if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    };
    let key = |v: u32| pos[v as usize][dim];
    let mid = ids.len() / 2;
    ids.select_nth_unstable_by(mid, |&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
    let value = key(ids[mid]);
    // Positions equal to the median go right, so that routing by `< value` agrees.
    let mut left = 0;
    for i in 0..ids.len() {
        if key(ids[i]) < value {
            ids.swap(i, left);
            left += 1;
        }
    }
    // All equal along the axis: split by count (new equal positions then go right).
    if left == 0 {
        left = mid.max(1);
    }
    (dim as u8, value, left)
}

/// The index (see the module docs).
#[derive(Clone, Debug)]
pub struct TreeIndex {
    // Near: a uniform grid.
    origin: DVec3,
    cell: f64,
    dims: [i64; 3],
    /// Slot in `cells` of each grid cell (`NONE` when empty).
    slot: Vec<u32>,
    cells: Vec<Vec<u32>>,
    /// Occupied cell range (inclusive), per axis; empty when lo > hi.
    occ_lo: [i64; 3],
    occ_hi: [i64; 3],
    // NearestReachable.
    pos: Vec<DVec3>,
    head: Vec<DVec3>,
    kd: KdTree,
}

impl TreeIndex {
    /// An empty index whose Near grid has cubic cells of side `cell` (mm) over the box
    /// `lo..hi` (points outside fall into the outermost cells).
    pub fn new(lo: DVec3, hi: DVec3, cell: f64) -> TreeIndex {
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
        TreeIndex {
            origin: lo,
            cell,
            dims,
            slot: vec![NONE; n],
            cells: Vec::new(),
            occ_lo: [i64::MAX; 3],
            occ_hi: [i64::MIN; 3],
            pos: Vec::new(),
            head: Vec::new(),
            kd: KdTree::default(),
        }
    }

    /// Number of vertices filed.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when no vertex is filed.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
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

    /// Files vertex `id` (ids must be added in order 0, 1, 2, …) at `p` with heading `h`.
    pub fn insert(&mut self, id: u32, p: DVec3, h: DVec3) {
        assert_eq!(
            id as usize,
            self.pos.len(),
            "vertices are filed in id order"
        );
        let c = self.cell_of(p);
        let f = self.flat(c);
        if self.slot[f] == NONE {
            self.slot[f] = self.cells.len() as u32;
            self.cells.push(Vec::new());
        }
        self.cells[self.slot[f] as usize].push(id);
        for a in 0..3 {
            self.occ_lo[a] = self.occ_lo[a].min(c[a]);
            self.occ_hi[a] = self.occ_hi[a].max(c[a]);
        }
        self.pos.push(p);
        self.head.push(h);
        self.kd.insert(id, &self.pos, &self.head);
    }

    /// Records that vertex `id` now has heading `h` (after a rewire).
    pub fn set_heading(&mut self, id: u32, h: DVec3) {
        self.head[id as usize] = h;
        self.kd.turn(id, h);
    }

    /// Near: the ids `v` of the vertices filed with `(pos[v] − q)² ≤ r2` (the scan's
    /// test), ascending.
    pub fn near(&self, q: DVec3, r2: f64, out: &mut Vec<u32>) {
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
                    for &v in &self.cells[k as usize] {
                        if (self.pos[v as usize] - q).length_squared() <= r2 {
                            out.push(v);
                        }
                    }
                }
            }
        }
        out.sort_unstable();
    }

    /// NearestReachable: the id minimising eq. (5) among the vertices filed (with
    /// their current headings) whose Curve to `q` is ahead with κ ≤ κ_max (ties: the
    /// lowest id).
    pub fn nearest_reachable(&self, eq: &Eq5, q: DVec3) -> Option<usize> {
        let nodes = &self.kd.nodes;
        let info = &self.kd.info;
        if nodes.is_empty() {
            return None;
        }
        let ksq = eq.k2.sqrt();
        let mut best = f64::INFINITY;
        let mut arg = NONE;
        // Nodes to visit with their position bounds; the cone test runs when a node is
        // taken, after the best answer may have tightened enough to skip it outright.
        let mut stack = STACK.take();
        stack.clear();
        stack.push((0, box_bound(&nodes[0], eq, q)));
        while let Some((k, lb)) = stack.pop() {
            if lb > best {
                continue;
            }
            let n = &nodes[k as usize];
            if cone_excludes(n, ksq, q) {
                continue;
            }
            if n.is_leaf() {
                let leaf = &info[k as usize];
                for (&v, &(p, h)) in leaf.members.iter().zip(&leaf.points) {
                    if let Some(rho) = eq.rho(q, p, h, best) {
                        if rho < best || (rho == best && v < arg) {
                            best = rho;
                            arg = v;
                        }
                    }
                }
                continue;
            }
            let a = box_bound(&nodes[n.left as usize], eq, q);
            let b = box_bound(&nodes[n.right as usize], eq, q);
            // The nearer child is searched first (pushed last).
            if a <= b {
                stack.push((n.right, b));
                stack.push((n.left, a));
            } else {
                stack.push((n.left, a));
                stack.push((n.right, b));
            }
        }
        STACK.set(stack);
        (arg != NONE).then_some(arg as usize)
    }
}

thread_local! {
    /// The search stack of NearestReachable, kept between queries.
    static STACK: std::cell::Cell<Vec<(u32, f64)>> = const { std::cell::Cell::new(Vec::new()) };
}

/// A lower bound of ρ over a node's members for the query `q` from their positions:
/// w_d·d²/D² with d the distance from q to the node's box, shrunk against rounding.
#[inline]
fn box_bound(n: &Node, eq: &Eq5, q: DVec3) -> f64 {
    let g = (n.lo - q).max(q - n.hi).max(DVec3::ZERO);
    eq.w_d * g.length_squared() * eq.inv_diag2 * (1.0 - 1e-10)
}

/// True when no member of the node can reach `q` (the cone test of the module docs):
/// θ ≥ φ − α − β exceeds the largest angle allowed at distance |q − c| + r.
#[inline]
fn cone_excludes(n: &Node, ksq: f64, q: DVec3) -> bool {
    let qc = q - n.centre;
    let dc2 = qc.length_squared();
    let r = n.radius;
    if dc2 <= r * r * (1.0 + 1e-9) {
        return false;
    }
    let dc = dc2.sqrt();
    // dc·(cos β, sin β) = (√(dc² − r²), r).
    let cb = (dc2 - r * r).max(0.0).sqrt();
    let sb = r;
    let s = ksq * (dc + r) * 0.5 * (1.0 + 1e-9);
    let (st, ct) = if s < 1.0 {
        (s, (1.0 - s * s).sqrt())
    } else {
        (1.0, 0.0)
    };
    // γ1 = β + θ_max (both in [0, π/2]), then γ = α + γ1; all scaled by dc.
    let c1 = cb * ct - sb * st;
    let s1 = sb * ct + cb * st;
    let cg = n.cos_a * c1 - n.sin_a * s1;
    let sg = n.sin_a * c1 + n.cos_a * s1;
    // sin γ > 0 ⇔ γ < π; then φ > γ ⇔ cos φ < cos γ.
    sg > 1e-9 * dc && qc.dot(n.axis) < cg - 1e-9 * dc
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
