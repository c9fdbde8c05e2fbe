//! Smooth-shaded surfaces of voxel masks: surface nets for the topology, Taubin
//! smoothing kept within half a voxel of the mask's boundary, and vertex normals from
//! the gradient of a smoothed signed distance field (so the shading follows the
//! anatomy instead of the voxel staircase: no rings or terraces).

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::mesh::{check_mask, smooth_taubin, surface_nets, Mesh};
use crate::error::Result;
use crate::field::cpu;
use crate::volume::Grid;

/// Largest allowed distance (in voxels) of a vertex from the mask's boundary: the
/// surface of the union of the mask's voxel cubes.
pub const MAX_OFFSET_VOX: f64 = 0.5;

/// Passes of the binomial blur on the signed distance before its gradient is taken
/// (σ = √passes voxels): enough to remove the terraces of gently curved surfaces.
const BLUR_PASSES: usize = 2;

/// A closed, smooth-shaded surface of `mask` on `grid` in world mm. `stride` ≥ 1 samples
/// every `stride`-th voxel along each axis first (for fine grids); `iterations` Taubin
/// passes smooth the positions, each vertex then kept within [`MAX_OFFSET_VOX`] of the
/// (sampled) mask's boundary; normals come from the gradient of the signed distance
/// to that boundary, blurred with a binomial kernel (σ = √2 voxels).
pub fn smooth_surface(
    mask: &[bool],
    grid: &Grid,
    stride: usize,
    iterations: usize,
) -> Result<Mesh> {
    check_mask(mask, grid, stride, "smooth_surface")?;
    let (m, g) = subsample(mask, grid, stride);
    let mut mesh = surface_nets(&m, &g, 1)?;
    if mesh.positions.is_empty() {
        return Ok(mesh);
    }
    let vfw = g.voxel_from_world();
    let wfv = g.world_from_voxel;
    let dims = g.dims;
    // The smoothing and the blurred signed distance (for the normals) are independent.
    let (_, sdf) = rayon::join(
        || {
            let raw = mesh.positions.clone();
            smooth_taubin(&mut mesh, iterations);
            mesh.positions.par_iter_mut().zip(&raw).for_each(|(p, r)| {
                let pv = vfw.transform_point3(p.as_dvec3());
                if boundary_distance_vox(&m, dims, pv) <= MAX_OFFSET_VOX {
                    return;
                }
                // Back along the smoothing move towards the raw surface-nets vertex
                // (which lies on the boundary's cells) until the bound holds.
                let rv = vfw.transform_point3(r.as_dvec3());
                let (mut lo, mut hi) = (0.0f64, 1.0f64);
                for _ in 0..12 {
                    let t = 0.5 * (lo + hi);
                    if boundary_distance_vox(&m, dims, rv + (pv - rv) * t) <= MAX_OFFSET_VOX {
                        lo = t;
                    } else {
                        hi = t;
                    }
                }
                *p = wfv.transform_point3(rv + (pv - rv) * lo).as_vec3();
            });
        },
        || -> Result<Vec<f32>> {
            // Normals: outward = −∇(signed distance, positive inside), in world
            // coordinates.
            let mut sdf = signed_distance(&m, &g)?;
            for _ in 0..BLUR_PASSES {
                sdf = blur(&sdf, dims);
            }
            Ok(sdf)
        },
    );
    let sdf = sdf?;
    let a = DMat3::from_mat4(wfv);
    let inv_t = a.inverse().transpose();
    let positions = &mesh.positions;
    mesh.normals
        .par_iter_mut()
        .zip(positions)
        .for_each(|(n, p)| {
            let v = vfw.transform_point3(p.as_dvec3());
            let mut gv = DVec3::ZERO;
            for ax in 0..3 {
                let mut e = DVec3::ZERO;
                e[ax] = 1.0;
                gv[ax] = (sample(&sdf, dims, v + e) - sample(&sdf, dims, v - e)) / 2.0;
            }
            let gw = -(inv_t * gv);
            // Where the gradient vanishes, the surface-nets normal stays.
            if let Some(u) = gw.try_normalize() {
                *n = u.as_vec3();
            }
        });
    Ok(mesh)
}

/// The mask sampled at every `stride`-th voxel and the grid of the samples.
fn subsample(mask: &[bool], grid: &Grid, stride: usize) -> (Vec<bool>, Grid) {
    if stride == 1 {
        return (mask.to_vec(), grid.clone());
    }
    let d = grid.dims;
    let m = [
        d[0].div_ceil(stride),
        d[1].div_ceil(stride),
        d[2].div_ceil(stride),
    ];
    let mut out = Vec::with_capacity(m[0] * m[1] * m[2]);
    for k in 0..m[2] {
        for j in 0..m[1] {
            for i in 0..m[0] {
                out.push(mask[grid.index(i * stride, j * stride, k * stride)]);
            }
        }
    }
    let s = stride as f64;
    let scale = glam::DMat4::from_scale(DVec3::splat(s));
    (
        out,
        Grid {
            dims: m,
            world_from_voxel: grid.world_from_voxel * scale,
        },
    )
}

/// Distance (voxels) from voxel-space point `v` to the boundary of the union of the
/// mask's voxel cubes (voxel centres at integers, cubes of side 1; outside the grid
/// counts as outside the mask). Exact up to [`MAX_OFFSET_VOX`]; larger values are
/// reported as anything above it.
pub fn boundary_distance_vox(mask: &[bool], dims: [usize; 3], v: DVec3) -> f64 {
    let at = |c: [i64; 3]| -> bool {
        (0..3).all(|a| c[a] >= 0 && (c[a] as usize) < dims[a])
            && mask[c[0] as usize + dims[0] * (c[1] as usize + dims[1] * c[2] as usize)]
    };
    let c = [v.x.round() as i64, v.y.round() as i64, v.z.round() as i64];
    let inside = at(c);
    let mut best = f64::INFINITY;
    for dk in -1..=1 {
        for dj in -1..=1 {
            for di in -1..=1 {
                let q = [c[0] + di, c[1] + dj, c[2] + dk];
                if at(q) == inside {
                    continue;
                }
                // Distance from v to the cube of voxel q.
                let mut s = 0.0;
                for a in 0..3 {
                    let lo = q[a] as f64 - 0.5;
                    let hi = q[a] as f64 + 0.5;
                    let d = (lo - v[a]).max(v[a] - hi).max(0.0);
                    s += d * d;
                }
                best = best.min(s.sqrt());
            }
        }
    }
    best
}

/// Signed distance (mm) to the mask's boundary at every voxel centre, positive inside:
/// half the difference of the distances to the nearest outside and inside voxel centre,
/// so it changes sign halfway between neighbouring inside and outside voxels.
fn signed_distance(mask: &[bool], grid: &Grid) -> Result<Vec<f32>> {
    const CAP: f32 = 1e3;
    let outside: Vec<bool> = mask.iter().map(|b| !b).collect();
    let d_out = cpu::edt(&outside, grid)?;
    let d_in = cpu::edt(mask, grid)?;
    Ok(d_out
        .iter()
        .zip(&d_in)
        .map(|(o, i)| 0.5 * (o.min(CAP) - i.min(CAP)))
        .collect())
}

/// Separable binomial blur [1 4 6 4 1]/16 along each axis (σ = 1 voxel), borders
/// replicated; the planes of each pass in parallel.
fn blur(f: &[f32], dims: [usize; 3]) -> Vec<f32> {
    const K: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];
    let [nx, ny, _] = dims;
    let plane = nx * ny;
    let mut cur = f.to_vec();
    let mut next = vec![0f32; cur.len()];
    let strides = [1, nx, plane];
    for ax in 0..3 {
        let n = dims[ax] as i64;
        let st = strides[ax];
        let src = &cur;
        next.par_chunks_mut(plane).enumerate().for_each(|(k, out)| {
            for j in 0..ny {
                for i in 0..nx {
                    let pos = [i, j, k][ax] as i64;
                    let base = i + nx * (j + ny * k) - pos as usize * st;
                    let mut s = 0.0;
                    for (t, w) in K.iter().enumerate() {
                        let q = (pos + t as i64 - 2).clamp(0, n - 1) as usize;
                        s += w * src[base + q * st];
                    }
                    out[i + nx * j] = s;
                }
            }
        });
        std::mem::swap(&mut cur, &mut next);
    }
    cur
}

/// Trilinear sample of `f` at voxel-space point `v`, clamped to the grid.
fn sample(f: &[f32], dims: [usize; 3], v: DVec3) -> f64 {
    let mut i0 = [0usize; 3];
    let mut i1 = [0usize; 3];
    let mut t = [0f64; 3];
    for a in 0..3 {
        let hi = (dims[a] - 1) as f64;
        let x = v[a].clamp(0.0, hi);
        let fl = x.floor();
        i0[a] = fl as usize;
        i1[a] = (i0[a] + 1).min(dims[a] - 1);
        t[a] = x - fl;
    }
    let at = |i: usize, j: usize, k: usize| f64::from(f[i + dims[0] * (j + dims[1] * k)]);
    let mut s = 0.0;
    for c in 0..8 {
        let (bi, bj, bk) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
        let w = (if bi == 1 { t[0] } else { 1.0 - t[0] })
            * (if bj == 1 { t[1] } else { 1.0 - t[1] })
            * (if bk == 1 { t[2] } else { 1.0 - t[2] });
        if w == 0.0 {
            continue;
        }
        s += w * at(
            if bi == 1 { i1[0] } else { i0[0] },
            if bj == 1 { i1[1] } else { i0[1] },
            if bk == 1 { i1[2] } else { i0[2] },
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ball(n: usize, r: f64) -> (Vec<bool>, Grid) {
        let g = Grid::axis_aligned([n; 3], DVec3::splat(2.0), DVec3::splat(-(n as f64)));
        let c = (n as f64 - 1.0) / 2.0;
        let mut m = vec![false; g.len()];
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let d = DVec3::new(i as f64 - c, j as f64 - c, k as f64 - c).length();
                    m[g.index(i, j, k)] = d <= r;
                }
            }
        }
        (m, g)
    }

    #[test]
    fn ball_normals_are_radial_and_vertices_near_the_boundary() {
        let (m, g) = ball(40, 14.3);
        let s = smooth_surface(&m, &g, 1, 10).unwrap();
        let center = g.world([0; 3]).lerp(g.world([39; 3]), 0.5).as_vec3();
        let worst = |mesh: &Mesh| {
            mesh.positions
                .iter()
                .zip(&mesh.normals)
                .map(|(p, n)| n.angle_between((*p - center).normalize()).to_degrees())
                .fold(0.0f32, f32::max)
        };
        let mut old = surface_nets(&m, &g, 1).unwrap();
        smooth_taubin(&mut old, 10);
        let (w_new, w_old) = (worst(&s), worst(&old));
        eprintln!("worst normal error: smooth {w_new}°, mesh {w_old}°");
        assert!(w_new < 8.0, "smooth normals off radial by up to {w_new}°");
        assert!(w_new < 0.5 * w_old, "new {w_new}° vs mesh normals {w_old}°");
        let vfw = g.voxel_from_world();
        for p in &s.positions {
            let d = boundary_distance_vox(&m, g.dims, vfw.transform_point3(p.as_dvec3()));
            assert!(d <= MAX_OFFSET_VOX + 1e-6, "vertex {p} is {d} voxels off");
        }
    }

    #[test]
    fn boundary_distance_of_a_single_voxel() {
        let mut m = vec![false; 27];
        m[13] = true;
        let d = |x: f64, y: f64, z: f64| boundary_distance_vox(&m, [3; 3], DVec3::new(x, y, z));
        assert!((d(1.0, 1.0, 1.0) - 0.5).abs() < 1e-12);
        assert!((d(1.5, 1.0, 1.0)).abs() < 1e-12);
        assert!((d(1.8, 1.0, 1.0) - 0.3).abs() < 1e-12);
        assert!((d(1.8, 1.8, 1.0) - (0.09f64 + 0.09).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn strided_surface_stays_on_its_samples_boundary() {
        let (m, g) = ball(41, 15.0);
        let s = smooth_surface(&m, &g, 2, 10).unwrap();
        assert!(s.triangle_count() > 100);
        s.validate().unwrap();
        let (ms, gs) = subsample(&m, &g, 2);
        let vfw = gs.voxel_from_world();
        for p in &s.positions {
            let d = boundary_distance_vox(&ms, gs.dims, vfw.transform_point3(p.as_dvec3()));
            assert!(d <= MAX_OFFSET_VOX + 1e-6);
        }
    }
}
