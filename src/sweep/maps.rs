//! The sweep's NIfTI maps (`map_*.nii.gz`): per-entry metrics on the input's grid.

use std::path::Path;

use glam::DVec3;

use super::results;
use crate::error::Result;
use crate::volume::LabelVolume;

/// Writes the per-entry metrics of `res` as NIfTI maps on `vol`'s grid into `dir`
/// (value at each entry voxel, 0 elsewhere; infeasible entries −1, and −1 in
/// `map_placement_tolerance` also where an entry has no tolerance), for overlay in
/// 3D Slicer.
pub fn write_maps_from(dir: &Path, vol: &LabelVolume, res: &results::ResultsFile) -> Result<()> {
    let grid = &vol.grid;
    let mut cost = crate::volume::Volume::filled(grid.clone(), 0.0f32);
    let mut status = crate::volume::Volume::filled(grid.clone(), 0u32);
    let mut tolerance = crate::volume::Volume::filled(grid.clone(), 0.0f32);
    let mut dist: Vec<_> = res
        .obstacle_classes
        .iter()
        .map(|_| crate::volume::Volume::filled(grid.clone(), 0.0f32))
        .collect();
    for r in &res.entries {
        let Some(v) = grid.nearest_voxel(DVec3::from_array(r.position)) else {
            continue;
        };
        let idx = grid.index(v[0], v[1], v[2]);
        cost.data[idx] = r.cost.map(|c| c as f32).unwrap_or(-1.0);
        status.data[idx] = if r.line_feasible {
            3
        } else if r.feasible() {
            2
        } else {
            1
        };
        tolerance.data[idx] = r.placement_tolerance_mm.map(|x| x as f32).unwrap_or(-1.0);
        for (c, d) in dist.iter_mut().enumerate() {
            d.data[idx] = r.min_dist_mm[c].map(|x| x as f32).unwrap_or(-1.0);
        }
    }
    use crate::volume::nifti_io;
    use rayon::prelude::*;
    // One NIfTI per map, compressed and written in parallel.
    let mut floats: Vec<(String, &crate::volume::Volume<f32>, &str)> = vec![
        ("map_cost.nii.gz".into(), &cost, "needleplan best path cost"),
        (
            "map_placement_tolerance.nii.gz".into(),
            &tolerance,
            "needleplan placement tolerance mm",
        ),
    ];
    for (c, d) in dist.iter().enumerate() {
        let name = &res.obstacle_classes[c];
        floats.push((
            format!("map_min_dist_{name}.nii.gz"),
            d,
            "needleplan min distance mm",
        ));
    }
    let (labels, floats) = rayon::join(
        || nifti_io::write_labels(&dir.join("map_feasible.nii.gz"), &status),
        || {
            floats
                .par_iter()
                .map(|(file, v, desc)| nifti_io::write_float(&dir.join(file), v, desc))
                .collect::<Result<Vec<()>>>()
        },
    );
    labels?;
    floats?;
    Ok(())
}
