//! EDT stage: CPU and GPU distance transforms against the best CPU packages.

#[allow(unused_imports)]
use super::*;

pub(super) fn stage_edt(
    rep: &mut BenchReport,
    scn: &Scenario,
    vol: &crate::LabelVolume,
    gpu: Option<&GpuContext>,
    quick: bool,
) -> Result<Value> {
    reset_peak();
    let pipe = gpu.map(EdtPipeline::new).transpose()?;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let n = if quick { 96 } else { 256 };
    let rgrid = Grid::axis_aligned([n; 3], DVec3::ONE, DVec3::ZERO);
    let rmask: Vec<bool> = (0..rgrid.len())
        .map(|_| rng.random::<f64>() < 1e-3)
        .collect();
    let mut cases: Vec<(String, &Grid, Vec<bool>)> = scn
        .labels
        .obstacles
        .iter()
        .map(|c| {
            (
                format!("scenario/{}", c.name),
                &vol.grid,
                vol.mask_of(&c.labels),
            )
        })
        .collect();
    cases.push((format!("random {n}³ (0.1 % features)"), &rgrid, rmask));
    let mut out = Vec::new();
    let mut gpu_max_diff = 0.0f64;
    let reps = if quick { 1 } else { 3 };
    for (name, g, mask) in &cases {
        let mut t_cpu = f64::INFINITY;
        let mut d_cpu = Vec::new();
        for _ in 0..reps {
            let (d, t) = secs(|| cpu::edt(mask, g))?;
            t_cpu = t_cpu.min(t);
            d_cpu = d;
        }
        let mut t_gpu = None;
        if let (Some(ctx), Some(p)) = (gpu, &pipe) {
            let mut best = f64::INFINITY;
            for _ in 0..reps {
                let (d, t) = secs(|| p.run(ctx, mask, g))?;
                best = best.min(t);
                for (a, b) in d.iter().zip(&d_cpu) {
                    gpu_max_diff = gpu_max_diff.max((*a as f64 - *b as f64).abs());
                }
            }
            t_gpu = Some(best);
        }
        let vox = g.len() as f64;
        rep.row(
            "edt",
            format!("{name} CPU"),
            format!("{} ({}voxels/s)", ms(t_cpu), si(vox / t_cpu)),
        );
        if let Some(t) = t_gpu {
            rep.row(
                "edt",
                format!("{name} GPU"),
                format!("{} ({}voxels/s)", ms(t), si(vox / t)),
            );
        }
        out.push(json!({"case": name, "voxels": g.len(), "cpu_s": t_cpu,
            "cpu_voxels_per_s": vox / t_cpu, "gpu_s": t_gpu,
            "gpu_voxels_per_s": t_gpu.map(|t| vox / t)}));
    }
    let (_, t_all_cpu) = secs(|| field::compute_fields(scn, vol, None))?;
    let t_all_gpu = match gpu {
        Some(ctx) => Some(secs(|| field::compute_fields(scn, vol, Some(ctx)))?.1),
        None => None,
    };
    let nvox = (vol.grid.len() * scn.labels.obstacles.len()) as f64;
    rep.row(
        "edt",
        "all classes CPU (compute_fields)",
        format!("{} ({}voxels/s)", ms(t_all_cpu), si(nvox / t_all_cpu)),
    );
    if let Some(t) = t_all_gpu {
        rep.row(
            "edt",
            "all classes GPU (compute_fields)",
            format!("{} ({}voxels/s)", ms(t), si(nvox / t)),
        );
        let ok = gpu_max_diff <= 1e-3;
        rep.row(
            "edt",
            "check GPU = CPU",
            format!(
                "max |Δd| {gpu_max_diff:.2e} mm: {}",
                if ok { "ok" } else { "FAIL" }
            ),
        );
        if !ok {
            rep.failed_checks.push("edt_gpu_cpu".into());
        }
    }
    Ok(
        json!({"cases": out, "all_classes_cpu_s": t_all_cpu, "all_classes_gpu_s": t_all_gpu,
        "gpu_max_abs_diff_mm": gpu.map(|_| gpu_max_diff), "peak_rss_mib": peak_mib()}),
    )
}
