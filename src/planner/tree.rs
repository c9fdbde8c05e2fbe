//! The RRT* tree as flat arrays (struct of arrays): positions, headings, parents,
//! costs, path arc lengths, the edge from each parent and the children lists.

use glam::DVec3;

use crate::cost::MAX_CLASSES;
use crate::geometry::Arc;

/// Index of a vertex; the root (entry) is 0 and is its own parent.
pub type VertexId = u32;

/// The RRT* tree. Vertex 0 is `q_init`.
#[derive(Clone, Debug, Default)]
pub struct Tree {
    /// Position (world mm).
    pub pos: Vec<DVec3>,
    /// Unit heading (the tangent of the incoming edge at this vertex).
    pub head: Vec<DVec3>,
    /// Parent vertex (the root's parent is itself).
    pub parent: Vec<VertexId>,
    /// Accumulated cost from the root.
    pub cost: Vec<f64>,
    /// Arc length of the path from the root (mm).
    pub s: Vec<f64>,
    /// Edge from the parent (the root holds a zero-length arc).
    pub edge: Vec<Arc>,
    /// Minimum interpolated distance per class along the edge from the parent.
    pub edge_min_dist: Vec<[f32; MAX_CLASSES]>,
    /// True when the vertex lies in the goal region.
    pub in_goal: Vec<bool>,
    /// Children, in insertion order.
    pub children: Vec<Vec<VertexId>>,
}

impl Tree {
    /// A tree holding only the root.
    pub fn with_root(pos: DVec3, head: DVec3, in_goal: bool, capacity: usize) -> Tree {
        let mut t = Tree {
            pos: Vec::with_capacity(capacity),
            head: Vec::with_capacity(capacity),
            parent: Vec::with_capacity(capacity),
            cost: Vec::with_capacity(capacity),
            s: Vec::with_capacity(capacity),
            edge: Vec::with_capacity(capacity),
            edge_min_dist: Vec::with_capacity(capacity),
            in_goal: Vec::with_capacity(capacity),
            children: Vec::with_capacity(capacity),
        };
        t.pos.push(pos);
        t.head.push(head);
        t.parent.push(0);
        t.cost.push(0.0);
        t.s.push(0.0);
        t.edge.push(Arc {
            start: pos,
            head,
            kappa: 0.0,
            length: 0.0,
            normal: DVec3::ZERO,
        });
        t.edge_min_dist.push([crate::field::FAR; MAX_CLASSES]);
        t.in_goal.push(in_goal);
        t.children.push(Vec::new());
        t
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when the tree is empty (never, after [`Tree::with_root`]).
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Appends a vertex below `parent` reached by `edge`; returns its id.
    pub fn push(
        &mut self,
        parent: VertexId,
        edge: Arc,
        cost: f64,
        min_dist: [f32; MAX_CLASSES],
        in_goal: bool,
    ) -> VertexId {
        let id = self.pos.len() as VertexId;
        self.pos.push(edge.end());
        self.head.push(edge.end_heading());
        self.parent.push(parent);
        self.cost.push(cost);
        self.s.push(self.s[parent as usize] + edge.length);
        self.edge.push(edge);
        self.edge_min_dist.push(min_dist);
        self.in_goal.push(in_goal);
        self.children.push(Vec::new());
        self.children[parent as usize].push(id);
        id
    }

    /// Moves `v` below `new_parent` (does not touch geometry or costs).
    pub fn reparent(&mut self, v: VertexId, new_parent: VertexId) {
        let old = self.parent[v as usize] as usize;
        self.children[old].retain(|&c| c != v);
        self.children[new_parent as usize].push(v);
        self.parent[v as usize] = new_parent;
    }

    /// The edges from the root to `v`, in path order.
    pub fn path_to(&self, mut v: VertexId) -> Vec<Arc> {
        let mut arcs = Vec::new();
        while v != 0 {
            arcs.push(self.edge[v as usize]);
            v = self.parent[v as usize];
        }
        arcs.reverse();
        arcs
    }
}
