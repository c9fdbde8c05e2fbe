//! Triangle meshes for the renderer: surface extraction from a voxel mask (surface
//! nets, in world millimetres), Taubin smoothing, normals, and generated primitives
//! (spheres, tubes along polylines, boxes).

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::volume::Grid;

/// An indexed triangle mesh in world millimetres with per-vertex normals and colours
/// (sRGB RGBA in [0, 1]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub colors: Vec<[f32; 4]>,
    /// Three indices per triangle.
    pub indices: Vec<u32>,
}

impl Mesh {
    /// A mesh from positions and triangles, white, with normals computed.
    pub fn new(positions: Vec<Vec3>, indices: Vec<u32>) -> Self {
        let n = positions.len();
        let mut m = Mesh {
            positions,
            normals: vec![Vec3::ZERO; n],
            colors: vec![[1.0; 4]; n],
            indices,
        };
        m.compute_normals();
        m
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// Recomputes area-weighted vertex normals from the triangles.
    pub fn compute_normals(&mut self) {
        let mut acc = vec![Vec3::ZERO; self.positions.len()];
        for t in self.indices.chunks_exact(3) {
            let (a, b, c) = (t[0] as usize, t[1] as usize, t[2] as usize);
            let n = (self.positions[b] - self.positions[a])
                .cross(self.positions[c] - self.positions[a]);
            acc[a] += n;
            acc[b] += n;
            acc[c] += n;
        }
        self.normals = acc.into_iter().map(|n| n.normalize_or_zero()).collect();
    }

    /// Sets every vertex to `rgba`.
    pub fn with_color(mut self, rgba: [f32; 4]) -> Self {
        self.colors = vec![rgba; self.positions.len()];
        self
    }

    /// Appends `other`'s vertices and triangles.
    pub fn append(&mut self, other: &Mesh) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.normals.extend_from_slice(&other.normals);
        self.colors.extend_from_slice(&other.colors);
        self.indices.extend(other.indices.iter().map(|i| i + base));
    }

    /// Axis-aligned bounds (min, max), or `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))),
        )
    }

    /// Checks that indices are in range and the attribute arrays have equal lengths.
    pub fn validate(&self) -> Result<()> {
        let n = self.positions.len();
        if self.normals.len() != n || self.colors.len() != n {
            return Err(Error::Input(
                "mesh: attribute arrays differ in length".into(),
            ));
        }
        if self.indices.len() % 3 != 0 {
            return Err(Error::Input(
                "mesh: index count is not a multiple of 3".into(),
            ));
        }
        if self.indices.iter().any(|&i| i as usize >= n) {
            return Err(Error::Input("mesh: index out of range".into()));
        }
        Ok(())
    }
}

/// Checks the arguments of a mesh extraction: one mask flag per voxel of `grid`, and a
/// stride of at least 1. `who` names the caller in the error.
pub(crate) fn check_mask(mask: &[bool], grid: &Grid, stride: usize, who: &str) -> Result<()> {
    if mask.len() != grid.len() {
        return Err(Error::Input(format!(
            "{who}: mask has {} voxels, grid {}",
            mask.len(),
            grid.len()
        )));
    }
    if stride == 0 {
        return Err(Error::Param {
            name: "stride",
            msg: "must be at least 1".into(),
        });
    }
    Ok(())
}

/// Extracts the boundary of `mask` (one flag per voxel of `grid`, x fastest) as a
/// closed surface-nets mesh in world mm. `stride` ≥ 1 samples every `stride`-th voxel
/// along each axis (a cheap decimation for 1 mm volumes). Voxels outside the grid
/// count as outside the mask, so the surface is closed at the grid border.
pub fn surface_nets(mask: &[bool], grid: &Grid, stride: usize) -> Result<Mesh> {
    check_mask(mask, grid, stride, "surface_nets")?;
    let [nx, ny, nz] = grid.dims;
    let m = [
        nx.div_ceil(stride),
        ny.div_ceil(stride),
        nz.div_ceil(stride),
    ];
    // Padded samples: p = sample + 1, with a false border of one sample.
    let p = [m[0] + 2, m[1] + 2, m[2] + 2];
    let pidx = |i: usize, j: usize, k: usize| i + p[0] * (j + p[1] * k);
    let mut s = vec![false; p[0] * p[1] * p[2]];
    for k in 0..m[2] {
        for j in 0..m[1] {
            for i in 0..m[0] {
                s[pidx(i + 1, j + 1, k + 1)] = mask[grid.index(i * stride, j * stride, k * stride)];
            }
        }
    }
    // Cells c in 0..p-1 span padded samples c..c+1.
    let c = [p[0] - 1, p[1] - 1, p[2] - 1];
    let cidx = |i: usize, j: usize, k: usize| i + c[0] * (j + c[1] * k);
    let mut vert_of = vec![u32::MAX; c[0] * c[1] * c[2]];
    let mut positions = Vec::new();
    const EDGES: [([usize; 3], [usize; 3]); 12] = [
        ([0, 0, 0], [1, 0, 0]),
        ([0, 1, 0], [1, 1, 0]),
        ([0, 0, 1], [1, 0, 1]),
        ([0, 1, 1], [1, 1, 1]),
        ([0, 0, 0], [0, 1, 0]),
        ([1, 0, 0], [1, 1, 0]),
        ([0, 0, 1], [0, 1, 1]),
        ([1, 0, 1], [1, 1, 1]),
        ([0, 0, 0], [0, 0, 1]),
        ([1, 0, 0], [1, 0, 1]),
        ([0, 1, 0], [0, 1, 1]),
        ([1, 1, 0], [1, 1, 1]),
    ];
    let w = grid.world_from_voxel;
    let st = stride as f64;
    for k in 0..c[2] {
        for j in 0..c[1] {
            for i in 0..c[0] {
                let corner = |d: [usize; 3]| s[pidx(i + d[0], j + d[1], k + d[2])];
                let first = corner([0, 0, 0]);
                let mut mixed = false;
                for d in 1..8 {
                    if corner([d & 1, (d >> 1) & 1, (d >> 2) & 1]) != first {
                        mixed = true;
                        break;
                    }
                }
                if !mixed {
                    continue;
                }
                let mut sum = DVec3::ZERO;
                let mut n = 0.0;
                for (a, b) in EDGES {
                    if corner(a) != corner(b) {
                        sum += DVec3::new(
                            (a[0] + b[0]) as f64,
                            (a[1] + b[1]) as f64,
                            (a[2] + b[2]) as f64,
                        ) * 0.5;
                        n += 1.0;
                    }
                }
                // Padded sample q sits at voxel (q − 1)·stride.
                let q = DVec3::new(i as f64, j as f64, k as f64) + sum / n - DVec3::ONE;
                let world = w.transform_point3(q * st);
                vert_of[cidx(i, j, k)] = positions.len() as u32;
                positions.push(world.as_vec3());
            }
        }
    }
    let mut indices = Vec::new();
    // Each sign change along a sample edge gives one quad of the four cells around it.
    // Border samples are all false, so an edge with a border sample in its cross
    // section never changes sign and the four cells below always exist.
    for k in 0..p[2] {
        for j in 0..p[1] {
            for i in 0..p[0] {
                let here = s[pidx(i, j, k)];
                let q = [i, j, k];
                for axis in 0..3 {
                    let mut n = q;
                    n[axis] += 1;
                    if n[axis] >= p[axis] {
                        continue;
                    }
                    let there = s[pidx(n[0], n[1], n[2])];
                    if here == there {
                        continue;
                    }
                    let (b, cc) = ((axis + 1) % 3, (axis + 2) % 3);
                    let cell = |db: usize, dc: usize| {
                        let mut x = q;
                        x[b] = x[b] + db - 1;
                        x[cc] = x[cc] + dc - 1;
                        vert_of[cidx(x[0], x[1], x[2])]
                    };
                    let quad = [cell(0, 0), cell(1, 0), cell(1, 1), cell(0, 1)];
                    let tris = if here {
                        [quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]]
                    } else {
                        [quad[0], quad[2], quad[1], quad[0], quad[3], quad[2]]
                    };
                    indices.extend_from_slice(&tris);
                }
            }
        }
    }
    let mut mesh = Mesh::new(positions, indices);
    // A left-handed affine (negative determinant) mirrors the winding.
    if w.determinant() < 0.0 {
        for t in mesh.indices.chunks_exact_mut(3) {
            t.swap(1, 2);
        }
        mesh.compute_normals();
    }
    Ok(mesh)
}

/// Taubin λ|μ smoothing (`iterations` pairs of passes, λ = 0.5, μ = −0.53), which
/// removes the voxel staircase without shrinking the surface much; recomputes normals.
pub fn smooth_taubin(mesh: &mut Mesh, iterations: usize) {
    let n = mesh.positions.len();
    if n == 0 || iterations == 0 {
        return;
    }
    // Neighbour lists in CSR form from the triangle edges (duplicates are harmless).
    let mut degree = vec![0u32; n + 1];
    for t in mesh.indices.chunks_exact(3) {
        for &v in t {
            degree[v as usize] += 2;
        }
    }
    let mut start = vec![0usize; n + 1];
    for v in 0..n {
        start[v + 1] = start[v] + degree[v] as usize;
    }
    let mut fill = start.clone();
    let mut nbr = vec![0u32; start[n]];
    for t in mesh.indices.chunks_exact(3) {
        for e in 0..3 {
            let (a, b, c) = (t[e] as usize, t[(e + 1) % 3], t[(e + 2) % 3]);
            nbr[fill[a]] = b;
            nbr[fill[a] + 1] = c;
            fill[a] += 2;
        }
    }
    let mut next = mesh.positions.clone();
    for _ in 0..iterations {
        for factor in [0.5f32, -0.53] {
            let pos = &mesh.positions;
            next.par_iter_mut().enumerate().for_each(|(v, out)| {
                let ns = &nbr[start[v]..start[v + 1]];
                *out = if ns.is_empty() {
                    pos[v]
                } else {
                    let mean = ns.iter().fold(Vec3::ZERO, |acc, &u| acc + pos[u as usize])
                        / ns.len() as f32;
                    pos[v] + factor * (mean - pos[v])
                };
            });
            std::mem::swap(&mut mesh.positions, &mut next);
        }
    }
    mesh.compute_normals();
}

/// A UV sphere of `radius` mm around `center` with `segments` (≥ 3) around the axis.
pub fn sphere(center: Vec3, radius: f32, segments: usize) -> Mesh {
    let seg = segments.max(3);
    let rings = (seg / 2).max(2);
    let mut pos = Vec::new();
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=seg {
            let phi = std::f32::consts::TAU * s as f32 / seg as f32;
            pos.push(
                center
                    + radius
                        * Vec3::new(
                            theta.sin() * phi.cos(),
                            theta.sin() * phi.sin(),
                            theta.cos(),
                        ),
            );
        }
    }
    let row = (seg + 1) as u32;
    let mut idx = Vec::new();
    for r in 0..rings as u32 {
        for s in 0..seg as u32 {
            let a = r * row + s;
            let b = a + row;
            idx.extend_from_slice(&[a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    let mut m = Mesh::new(pos, idx);
    // Exact normals (the poles' degenerate triangles would otherwise bias them).
    m.normals = m
        .positions
        .iter()
        .map(|p| (*p - center).normalize_or_zero())
        .collect();
    m
}

/// A tube of `radius` mm along `points` (a polyline, ≥ 2 points) with `sides` (≥ 3)
/// facets, with flat caps. Frames are carried along the curve (parallel transport),
/// so the tube does not twist. Repeated points are skipped.
pub fn tube(points: &[Vec3], radius: f32, sides: usize) -> Mesh {
    let mut pts: Vec<Vec3> = Vec::with_capacity(points.len());
    for p in points {
        if pts.last().is_none_or(|q: &Vec3| q.distance(*p) > 1e-6) {
            pts.push(*p);
        }
    }
    if pts.len() < 2 {
        return Mesh::default();
    }
    let sides = sides.max(3);
    let tangent = |i: usize| -> Vec3 {
        let a = pts[i.saturating_sub(1)];
        let b = pts[(i + 1).min(pts.len() - 1)];
        (b - a).normalize_or(Vec3::Z)
    };
    let t0 = tangent(0);
    let helper = if t0.x.abs() < 0.9 { Vec3::X } else { Vec3::Y };
    let mut u = t0.cross(helper).normalize();
    let mut pos = Vec::new();
    let mut nor = Vec::new();
    for (i, centre) in pts.iter().enumerate() {
        let t = tangent(i);
        // Parallel transport: remove the component of u along the new tangent.
        let w = u - t * u.dot(t);
        u = if w.length_squared() > 1e-8 {
            w.normalize()
        } else {
            // u along the tangent (a U-turn): any perpendicular will do.
            t.any_orthonormal_vector()
        };
        let v = t.cross(u);
        for s in 0..sides {
            let a = std::f32::consts::TAU * s as f32 / sides as f32;
            let d = u * a.cos() + v * a.sin();
            pos.push(*centre + radius * d);
            nor.push(d);
        }
    }
    let mut idx = Vec::new();
    let sd = sides as u32;
    for i in 0..pts.len() as u32 - 1 {
        for s in 0..sd {
            let a = i * sd + s;
            let b = i * sd + (s + 1) % sd;
            idx.extend_from_slice(&[a, b, a + sd, b, b + sd, a + sd]);
        }
    }
    let mut mesh = Mesh {
        colors: vec![[1.0; 4]; pos.len()],
        positions: pos,
        normals: nor,
        indices: idx,
    };
    for (end, dir) in [
        (0usize, -tangent(0)),
        (pts.len() - 1, tangent(pts.len() - 1)),
    ] {
        let base = mesh.positions.len() as u32;
        mesh.positions.push(pts[end]);
        mesh.normals.push(dir);
        for s in 0..sides {
            let p = mesh.positions[end * sides + s];
            mesh.positions.push(p);
            mesh.normals.push(dir);
        }
        for s in 0..sd {
            let (a, b) = (base + 1 + s, base + 1 + (s + 1) % sd);
            // Counter-clockwise seen from outside: the start cap faces −t.
            let tri = if end == 0 { [base, b, a] } else { [base, a, b] };
            mesh.indices.extend_from_slice(&tri);
        }
    }
    mesh.colors = vec![[1.0; 4]; mesh.positions.len()];
    mesh
}

/// An axis-aligned box from `lo` to `hi` (mm) with flat-shaded faces.
pub fn cuboid(lo: Vec3, hi: Vec3) -> Mesh {
    let mut m = Mesh::default();
    for axis in 0..3 {
        for side in [0.0f32, 1.0] {
            let mut n = Vec3::ZERO;
            n[axis] = if side > 0.5 { 1.0 } else { -1.0 };
            let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
            let base = m.positions.len() as u32;
            for (db, dc) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                let mut p = Vec3::ZERO;
                p[axis] = lo[axis] + side * (hi[axis] - lo[axis]);
                p[b] = lo[b] + db * (hi[b] - lo[b]);
                p[c] = lo[c] + dc * (hi[c] - lo[c]);
                m.positions.push(p);
                m.normals.push(n);
                m.colors.push([1.0; 4]);
            }
            let quad = if side > 0.5 {
                [base, base + 1, base + 2, base, base + 2, base + 3]
            } else {
                [base, base + 2, base + 1, base, base + 3, base + 2]
            };
            m.indices.extend_from_slice(&quad);
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ball_mask(n: usize, r: f64) -> (Vec<bool>, Grid) {
        let g = Grid::axis_aligned(
            [n, n, n],
            DVec3::splat(1.0),
            DVec3::splat(-(n as f64 - 1.0) / 2.0),
        );
        let mut m = vec![false; g.len()];
        for (idx, v) in m.iter_mut().enumerate() {
            *v = g.world(g.ijk(idx)).length() <= r;
        }
        (m, g)
    }

    /// Signed volume by the divergence theorem; positive for outward winding.
    fn signed_volume(m: &Mesh) -> f64 {
        m.indices
            .chunks_exact(3)
            .map(|t| {
                let [a, b, c] = [0, 1, 2].map(|e| m.positions[t[e] as usize].as_dvec3());
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn surface_nets_ball_is_closed_outward_and_near_radius() {
        for (n, r) in [(24usize, 8.0f64), (31, 11.5)] {
            let (mask, g) = ball_mask(n, r);
            let mut mesh = surface_nets(&mask, &g, 1).unwrap();
            mesh.validate().unwrap();
            // Closed: every undirected edge is shared by exactly two triangles.
            let mut edges = std::collections::HashMap::new();
            for t in mesh.indices.chunks_exact(3) {
                for e in 0..3 {
                    let (a, b) = (t[e].min(t[(e + 1) % 3]), t[e].max(t[(e + 1) % 3]));
                    *edges.entry((a, b)).or_insert(0) += 1;
                }
            }
            assert!(edges.values().all(|&c| c == 2), "surface not closed");
            let vol = signed_volume(&mesh);
            let expect = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
            assert!(
                (vol / expect - 1.0).abs() < 0.15,
                "volume {vol} vs {expect}"
            );
            smooth_taubin(&mut mesh, 5);
            let radii: Vec<f64> = mesh.positions.iter().map(|p| p.length() as f64).collect();
            let mean = radii.iter().sum::<f64>() / radii.len() as f64;
            assert!((mean - r).abs() < 1.0, "mean radius {mean} vs {r}");
            // Normals point outward after smoothing too.
            let out = mesh
                .positions
                .iter()
                .zip(&mesh.normals)
                .filter(|(p, n)| p.dot(**n) > 0.0)
                .count();
            assert!(out as f64 > 0.98 * mesh.positions.len() as f64);
        }
    }

    #[test]
    fn stride_reduces_vertices_and_keeps_size() {
        let (mask, g) = ball_mask(40, 15.0);
        let full = surface_nets(&mask, &g, 1).unwrap();
        let half = surface_nets(&mask, &g, 2).unwrap();
        assert!(half.positions.len() * 3 < full.positions.len());
        let (lo, hi) = half.bounds().unwrap();
        assert!(((hi.x - lo.x) - 30.0).abs() < 4.0, "extent {}", hi.x - lo.x);
        assert!(surface_nets(&mask, &g, 0).is_err());
        assert!(surface_nets(&mask[1..], &g, 1).is_err());
    }

    #[test]
    fn primitives_are_valid_and_sized() {
        let s = sphere(Vec3::new(1.0, 2.0, 3.0), 2.0, 16);
        s.validate().unwrap();
        for p in &s.positions {
            assert!((p.distance(Vec3::new(1.0, 2.0, 3.0)) - 2.0).abs() < 1e-4);
        }
        let pts: Vec<Vec3> = (0..20)
            .map(|i| {
                let a = i as f32 * 0.2;
                Vec3::new(10.0 * a.cos(), 10.0 * a.sin(), i as f32)
            })
            .collect();
        let t = tube(&pts, 0.5, 8);
        t.validate().unwrap();
        assert_eq!(t.positions.len(), 20 * 8 + 2 * 9);
        // Every ring vertex lies at the tube radius from its centre point.
        for (i, centre) in pts.iter().enumerate() {
            for s in 0..8 {
                let d = t.positions[i * 8 + s].distance(*centre);
                assert!((d - 0.5).abs() < 1e-4, "ring {i} side {s}: {d}");
            }
        }
        assert!(tube(&pts[..1], 0.5, 8).positions.is_empty());
        let c = cuboid(Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0));
        c.validate().unwrap();
        assert!((signed_volume(&c) - 6.0).abs() < 1e-5);
    }
}
