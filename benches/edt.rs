//! Benchmark of the exact EDT (D2): the real 1 mm obstacle classes and a 256³ random
//! grid, on the CPU and (where an adapter exists) the GPU. Results are checked before
//! they are timed: CPU against brute force at sampled voxels, GPU against CPU.
//!
//! `cargo bench --bench edt`; `NEEDLEPLAN_BENCH_GPU=0` skips the GPU.

use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::DVec3;
use needleplan::field::{cpu, EdtPipeline};
use needleplan::gpu::GpuContext;
use needleplan::volume::{nifti_io, Grid};
use rand::{RngExt, SeedableRng};

fn data_dir() -> Option<PathBuf> {
    ["../../shared/data/mni-dbs", "../shared/data/mni-dbs"]
        .iter()
        .map(|r| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(r))
        .find(|p| p.join("dbs_labels_1mm.nii.gz").exists())
}

/// Spot check against brute force at 20 random voxels.
fn check(mask: &[bool], grid: &Grid, d: &[f32]) {
    let sp = grid.spacing();
    let feats: Vec<DVec3> = (0..mask.len())
        .filter(|&i| mask[i])
        .map(|i| {
            let [x, y, z] = grid.ijk(i);
            DVec3::new(x as f64, y as f64, z as f64) * sp
        })
        .collect();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    for _ in 0..20 {
        let i = rng.random_range(0..mask.len());
        let [x, y, z] = grid.ijk(i);
        let p = DVec3::new(x as f64, y as f64, z as f64) * sp;
        let want = feats
            .iter()
            .map(|f| f.distance_squared(p))
            .fold(f64::INFINITY, f64::min)
            .sqrt();
        assert!(
            (d[i] as f64 - want).abs() < 1e-3,
            "voxel {i}: {} vs {want}",
            d[i]
        );
    }
}

fn cases() -> Vec<(String, Grid, Vec<bool>)> {
    let mut out = Vec::new();
    if let Some(dir) = data_dir() {
        let vol = nifti_io::read_labels(&dir.join("dbs_labels_1mm.nii.gz")).expect("readable");
        for (name, label) in [("mni1mm_ventricles", 2), ("mni1mm_vessels", 3)] {
            out.push((name.to_string(), vol.grid.clone(), vol.mask_of(&[label])));
        }
    } else {
        eprintln!("shared/data/mni-dbs not found: only the random grid is benchmarked");
    }
    let grid = Grid::axis_aligned([256; 3], DVec3::ONE, DVec3::ZERO);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let mask = (0..grid.len())
        .map(|_| rng.random::<f64>() < 0.001)
        .collect();
    out.push(("random256_0.1pct".into(), grid, mask));
    out
}

fn bench(c: &mut Criterion) {
    let gpu = if std::env::var("NEEDLEPLAN_BENCH_GPU").is_ok_and(|v| v == "0") {
        None
    } else {
        GpuContext::new(false)
            .map_err(|e| eprintln!("no GPU benchmark: {e}"))
            .ok()
    };
    let pipe = gpu
        .as_ref()
        .map(|ctx| EdtPipeline::new(ctx).expect("pipeline"));
    let mut g = c.benchmark_group("edt");
    g.sample_size(10);
    for (name, grid, mask) in cases() {
        let reference = cpu::edt(&mask, &grid).expect("cpu edt");
        check(&mask, &grid, &reference);
        g.throughput(Throughput::Elements(grid.len() as u64));
        g.bench_function(format!("cpu/{name}"), |b| {
            b.iter(|| cpu::edt(&mask, &grid).expect("cpu edt"))
        });
        if let (Some(ctx), Some(p)) = (&gpu, &pipe) {
            let sp = grid.spacing();
            let dims = grid.dims;
            let a = cpu::edt_squared(&mask, dims, [sp.x, sp.y, sp.z]).expect("cpu");
            let b = p
                .run_squared(ctx, &mask, dims, [sp.x, sp.y, sp.z])
                .expect("gpu");
            assert_eq!(a, b, "{name}: GPU differs from CPU");
            g.bench_function(format!("gpu/{name} ({})", ctx.info.name), |b| {
                b.iter(|| p.run(ctx, &mask, &grid).expect("gpu edt"))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
