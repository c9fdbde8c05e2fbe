//! `needleplan fields`: the distance maps and the sulcal depth as NIfTI.

use anyhow::{bail, Context, Result};

use super::common::{finish_output, load_scenario, out_or_default, start_output};
use super::FieldsArgs;
use needleplan::volume::nifti_io;

pub fn run(a: FieldsArgs) -> Result<()> {
    use needleplan::field;
    use needleplan::FloatVolume;

    if !(a.closing_radius_mm.is_finite() && (0.0..=100.0).contains(&a.closing_radius_mm)) {
        bail!(
            "--closing-radius-mm must be between 0 and 100, got {}",
            a.closing_radius_mm
        );
    }
    let given = load_scenario(&a.scenario)?;
    let out = out_or_default(a.out, &given, "fields")?;
    let (scn, vol, own) = given
        .load_model_grids()
        .context("loading the label volume")?;
    let gpu = needleplan::gpu::select_compute(a.backend)?;
    let device = match &gpu {
        Some(ctx) => ctx.describe(),
        None => format!("CPU ({} threads)", rayon::current_num_threads()),
    };
    log::info!("distance fields on {device}");
    let t_run = std::time::Instant::now();
    let (_lock, manifest) = start_output(&out, "fields", &given, a.backend, &device)?;
    let t0 = std::time::Instant::now();
    let fields = field::compute_fields(&scn, &vol, gpu.as_ref())?;
    log::info!(
        "{} distance fields in {:.3} s",
        fields.classes(),
        t0.elapsed().as_secs_f64()
    );
    // The map search's cost-to-go field (D17) of this scenario's target, for the
    // shards of a sweep to read (`sweep --cost-to-go`).
    let ctg_fields = (!a.no_cost_to_go
        && scn.planner.method == needleplan::scenario::PlanMethod::Map)
        .then(|| fields.clone());
    for (c, (name, data)) in fields.names.iter().zip(fields.fields).enumerate() {
        let path = out.join(format!("dist_{name}.nii.gz"));
        // A class on its own grid: its distance map on that grid (D2).
        let fv = match own.get(c).and_then(Option::as_ref) {
            Some(cg) => FloatVolume {
                grid: cg.grid.clone(),
                data: field::edt(&cg.mask, &cg.grid, gpu.as_ref())?,
            },
            None => FloatVolume {
                grid: vol.grid.clone(),
                data,
            },
        };
        nifti_io::write_float(&path, &fv, &format!("distance to {name} (mm)"))?;
        eprintln!("wrote {}", path.display());
    }
    let mut outside = scn.labels.outside.clone();
    outside.sort_unstable();
    let brain: Vec<bool> = vol
        .data
        .iter()
        .map(|v| outside.binary_search(v).is_err())
        .collect();
    let t0 = std::time::Instant::now();
    let depth = field::sulcal_depth(&brain, &vol.grid, a.closing_radius_mm, gpu.as_ref())?;
    log::info!("sulcal depth in {:.3} s", t0.elapsed().as_secs_f64());
    let path = out.join("sulcal_depth.nii.gz");
    let fv = FloatVolume {
        grid: vol.grid.clone(),
        data: depth,
    };
    nifti_io::write_float(&path, &fv, "sulcal depth (mm)")?;
    if let Some(f) = ctg_fields {
        let world = needleplan::planner::build_world(&scn, &vol, f, None)?;
        let path = out.join(needleplan::planner::cost_to_go::FILE_NAME);
        if path.exists() {
            std::fs::remove_file(&path)?;
        }
        world.cost_to_go_file(&path)?;
        eprintln!("wrote {}", path.display());
    }
    eprintln!("wrote {}", path.display());
    finish_output(&out, manifest, t_run)
}
