//! Entry-point candidates (D7): brain-surface voxels filtered by hemisphere, the
//! hairline and other coronal/axial limits, sulci and optional masks, each with an
//! initial heading (inward surface normal by default).

use glam::DVec3;

use crate::error::{Error, Result};
use crate::field::derived::{ClosedHull, HULL_CLOSING_RADIUS_MM};
use crate::scenario::{HeadingMode, Hemisphere, MaskSpec, Scenario, Side};
use crate::volume::{Grid, LabelVolume};

/// One entry candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Index in the full, unsharded candidate list (stable across runs and shards).
    pub id: usize,
    /// The surface voxel.
    pub voxel: [usize; 3],
    /// World position of the voxel centre (mm).
    pub pos: DVec3,
    /// Inward unit surface normal (world).
    pub normal: DVec3,
    /// Candidate initial headings (unit, world); one unless `heading = "cone"`.
    pub headings: Vec<DVec3>,
    /// Sulcal depth (mm) of the entry's surface point (where the outward normal from
    /// the voxel centre leaves the brain): its distance to the closed hull, sub-voxel.
    pub sulcal_depth: f32,
}

/// How many candidates each filter removed, in the order the filters run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FilterReport {
    pub surface_voxels: usize,
    pub removed: Vec<(String, usize)>,
    pub kept: usize,
}

impl std::fmt::Display for FilterReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} surface voxels", self.surface_voxels)?;
        for (name, n) in &self.removed {
            write!(f, ", −{n} {name}")?;
        }
        write!(f, " → {} entry candidates", self.kept)
    }
}

/// The side of the midline entries must lie on.
fn entry_side(scn: &Scenario) -> Side {
    match scn.entry.hemisphere {
        Hemisphere::Target => scn.target.side,
        Hemisphere::Left => Side::Left,
        Hemisphere::Right => Side::Right,
        Hemisphere::Both => Side::Any,
    }
}

/// Loads a mask file onto the volume's grid by nearest neighbour (D1; the identity for
/// a file on the same grid), warning when the grids do not overlap.
fn load_mask(scn: &Scenario, spec: &MaskSpec, grid: &Grid, what: &str) -> Result<Vec<bool>> {
    crate::volume::resample::load_onto(&scn.resolve(&spec.path), spec, grid, what)
}

/// The inward normal at a surface voxel: the direction to the centre of mass of the
/// brain voxels within a small ball around it.
fn inward_normal(grid: &Grid, brain: &[bool], v: [usize; 3], radius: i64) -> DVec3 {
    let lin = glam::DMat3::from_mat4(grid.world_from_voxel);
    let mut acc = DVec3::ZERO;
    for dz in -radius..=radius {
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                if dx * dx + dy * dy + dz * dz > radius * radius {
                    continue;
                }
                let q = [v[0] as i64 + dx, v[1] as i64 + dy, v[2] as i64 + dz];
                if grid.index_signed(q).is_some_and(|i| brain[i]) {
                    acc += lin * DVec3::new(dx as f64, dy as f64, dz as f64);
                }
            }
        }
    }
    acc.normalize_or_zero()
}

/// Where the ray from voxel `v`'s centre along the outward normal (−`inward`, world)
/// first leaves the brain's voxel cubes, in voxel coordinates (an exact voxel
/// traversal); the exit of `v`'s own cube when the ray stays inside for 16 voxels.
fn surface_point(grid: &Grid, brain: &[bool], v: [usize; 3], inward: DVec3) -> DVec3 {
    let lin = glam::DMat3::from_mat4(grid.world_from_voxel);
    let u = (lin.inverse() * -inward).normalize_or_zero();
    let p0 = DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
    if u == DVec3::ZERO {
        return p0;
    }
    let mut q = [v[0] as i64, v[1] as i64, v[2] as i64];
    let mut t_max = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    let mut step = [0i64; 3];
    for a in 0..3 {
        if u[a] > 0.0 {
            step[a] = 1;
            t_max[a] = 0.5 / u[a];
            t_delta[a] = 1.0 / u[a];
        } else if u[a] < 0.0 {
            step[a] = -1;
            t_max[a] = 0.5 / -u[a];
            t_delta[a] = 1.0 / -u[a];
        }
    }
    let first_exit = t_max.iter().copied().fold(f64::INFINITY, f64::min);
    for _ in 0..16 {
        let a = (0..3)
            .min_by(|&x, &y| t_max[x].total_cmp(&t_max[y]))
            .unwrap_or(0);
        let t = t_max[a];
        q[a] += step[a];
        if !grid.index_signed(q).is_some_and(|i| brain[i]) {
            return p0 + u * t;
        }
        t_max[a] += t_delta[a];
    }
    p0 + u * first_exit
}

/// Unit vectors on a cone of half-angle `alpha` (rad) around `axis`: the axis first,
/// then `n` directions equally spaced in azimuth.
pub fn cone(axis: DVec3, alpha: f64, n: usize) -> Vec<DVec3> {
    let axis = axis.normalize();
    let mut out = vec![axis];
    if alpha <= 0.0 {
        return out;
    }
    let (u, w) = axis.any_orthonormal_pair();
    for k in 0..n {
        let phi = std::f64::consts::TAU * k as f64 / n as f64;
        let d = axis * alpha.cos() + (u * phi.cos() + w * phi.sin()) * alpha.sin();
        out.push(d.normalize());
    }
    out
}

/// The brain mask: every voxel whose label is not one of `labels.outside`.
pub fn brain_mask(scn: &Scenario, vol: &LabelVolume) -> Vec<bool> {
    vol.data
        .iter()
        .map(|l| !scn.labels.outside.contains(l))
        .collect()
}

/// The brain-surface voxels, in scan order (i fastest): brain voxels with a 6-neighbour
/// outside the brain or on the grid's edge. Entry candidates are drawn from these (D7).
pub fn surface_voxels(grid: &Grid, brain: &[bool]) -> Vec<[usize; 3]> {
    let d = grid.dims;
    let mut surface = Vec::new();
    for k in 0..d[2] {
        for j in 0..d[1] {
            for i in 0..d[0] {
                let idx = grid.index(i, j, k);
                if !brain[idx] {
                    continue;
                }
                let on_edge =
                    i == 0 || j == 0 || k == 0 || i + 1 == d[0] || j + 1 == d[1] || k + 1 == d[2];
                let touches_outside = on_edge
                    || !brain[idx - 1]
                    || !brain[idx + 1]
                    || !brain[idx - d[0]]
                    || !brain[idx + d[0]]
                    || !brain[idx - d[0] * d[1]]
                    || !brain[idx + d[0] * d[1]];
                if touches_outside {
                    surface.push([i, j, k]);
                }
            }
        }
    }
    surface
}

/// Finds the entry candidates of a scenario.
///
/// `sulcal_depth` is the field of `field::sulcal_depth` on the volume's grid;
/// `target_point` is the goal centroid (for `heading = "target"`).
pub fn find_entries(
    scn: &Scenario,
    vol: &LabelVolume,
    sulcal_depth: &[f32],
    target_point: DVec3,
) -> Result<(Vec<Entry>, FilterReport)> {
    find_entries_with(scn, vol, sulcal_depth, None, target_point)
}

/// [`find_entries`] with the brain's closed hull of radius
/// [`HULL_CLOSING_RADIUS_MM`] when the caller has it (from
/// [`crate::field::derived::sulcal_depth_with_hull`]); `None` builds it here.
pub fn find_entries_with(
    scn: &Scenario,
    vol: &LabelVolume,
    sulcal_depth: &[f32],
    hull: Option<&ClosedHull>,
    target_point: DVec3,
) -> Result<(Vec<Entry>, FilterReport)> {
    let grid = &vol.grid;
    let brain = brain_mask(scn, vol);
    let obstacle = vol.mask_of(&scn.obstacle_labels());
    let mut no_entry = vol.mask_of(&scn.labels.no_entry);
    if let Some(spec) = &scn.entry.no_entry_mask {
        let m = load_mask(scn, spec, grid, "entry.no_entry_mask")?;
        for (a, b) in no_entry.iter_mut().zip(m) {
            *a |= b;
        }
    }
    let surface = surface_voxels(grid, &brain);
    let mut report = FilterReport {
        surface_voxels: surface.len(),
        ..Default::default()
    };
    let mut cands = surface;
    let mut filter =
        |name: &str, cands: &mut Vec<[usize; 3]>, keep: &dyn Fn([usize; 3]) -> bool| {
            let before = cands.len();
            cands.retain(|&v| keep(v));
            report
                .removed
                .push((name.to_string(), before - cands.len()));
        };
    let side = entry_side(scn);
    filter("other hemisphere", &mut cands, &|v| {
        side.contains_x(grid.world(v).x)
    });
    if let Some(y) = scn.entry.hairline_y_mm {
        filter("anterior to the hairline", &mut cands, &|v| {
            grid.world(v).y <= y
        });
    }
    if let Some(y) = scn.entry.posterior_y_mm {
        filter("posterior limit", &mut cands, &|v| grid.world(v).y >= y);
    }
    if let Some(z) = scn.entry.min_z_mm {
        filter("below the axial limit", &mut cands, &|v| {
            grid.world(v).z >= z
        });
    }
    filter("obstacle or no-entry label", &mut cands, &|v| {
        let idx = grid.index(v[0], v[1], v[2]);
        !obstacle[idx] && !no_entry[idx]
    });
    let max_depth = scn.entry.max_sulcal_depth_mm as f32;
    let built;
    let hull = match hull {
        Some(h) => h,
        None => {
            built = ClosedHull::new(&brain, grid, HULL_CLOSING_RADIUS_MM)?;
            &built
        }
    };
    let radius = (4.0 / grid.spacing().min_element()).ceil().max(2.0) as i64;
    let normal_of = |v: [usize; 3]| {
        let n = inward_normal(grid, &brain, v, radius);
        if n == DVec3::ZERO {
            (target_point - grid.world(v)).normalize_or_zero()
        } else {
            n
        }
    };
    let depth_of = |v: [usize; 3]| -> f32 {
        let p = surface_point(grid, &brain, v, normal_of(v));
        let c = DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64);
        let sp = grid.spacing();
        let off = ((p - c) * sp).length();
        let search = f64::from(sulcal_depth[grid.index(v[0], v[1], v[2])]) + off + sp.max_element();
        hull.depth_mm(p, search) as f32
    };
    filter("in a sulcus (depth)", &mut cands, &|v| {
        depth_of(v) <= max_depth
    });
    if let Some(spec) = &scn.entry.sulcus_mask {
        let m = load_mask(scn, spec, grid, "entry.sulcus_mask")?;
        filter("on the sulcus mask", &mut cands, &|v| {
            !m[grid.index(v[0], v[1], v[2])]
        });
    }
    if let Some(spec) = &scn.entry.region_mask {
        let m = load_mask(scn, spec, grid, "entry.region_mask")?;
        filter("outside the region mask", &mut cands, &|v| {
            m[grid.index(v[0], v[1], v[2])]
        });
    }
    if scn.entry.stride > 1 {
        let before = cands.len();
        cands = cands.into_iter().step_by(scn.entry.stride).collect();
        report
            .removed
            .push(("thinned by stride".into(), before - cands.len()));
    }
    report.kept = cands.len();
    if cands.is_empty() {
        return Err(Error::Input(format!(
            "no entry candidates left after filtering ({report}); relax the [entry] limits"
        )));
    }
    let alpha = scn.entry.cone_half_angle_deg.to_radians();
    let entries = cands
        .into_iter()
        .enumerate()
        .map(|(id, v)| {
            let pos = grid.world(v);
            let normal = normal_of(v);
            let headings = match scn.entry.heading {
                HeadingMode::Normal => vec![normal],
                HeadingMode::Target => vec![(target_point - pos).normalize()],
                HeadingMode::Cone => cone(normal, alpha, scn.entry.cone_samples),
            };
            Entry {
                id,
                voxel: v,
                pos,
                normal,
                headings,
                sulcal_depth: depth_of(v),
            }
        })
        .collect();
    Ok((entries, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cone_directions_have_the_half_angle() {
        let axis = DVec3::new(0.3, -0.2, 0.9).normalize();
        let dirs = cone(axis, 0.2, 6);
        assert_eq!(dirs.len(), 7);
        assert!((dirs[0] - axis).length() < 1e-12);
        for d in &dirs[1..] {
            assert!((d.length() - 1.0).abs() < 1e-12);
            assert!((d.dot(axis).acos() - 0.2).abs() < 1e-9);
        }
    }
}
