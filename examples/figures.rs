//! Renders every figure on the real 2 mm MNI brain (shared test data) with synthetic
//! per-entry values, and reports the time per figure. Usage:
//! `cargo run --release --example figures [-- OUT_DIR]` (default `output/figures`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DVec3;
use needleplan::gpu::GpuContext;
use needleplan::render::figures::{
    self, Band, ConvergenceSeries, CortexFigureOptions, EntryMap, FeasibilityComparison, Fig5Data,
    Fig5Obstacle, Fig5Path,
};
use needleplan::render::{mesh, save_png, Renderer};
use needleplan::volume::nifti_io;

fn data_dir() -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    ["../../shared/data/mni-dbs", "../shared/data/mni-dbs"]
        .iter()
        .map(|p| root.join(p))
        .find(|p| p.join("dbs_labels_2mm.nii.gz").exists())
}

fn main() -> anyhow::Result<()> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "output/figures".into()),
    );
    let Some(dir) = data_dir() else {
        eprintln!("shared data folder mni-dbs not found; nothing to do");
        return Ok(());
    };
    let labels = nifti_io::read_labels(&dir.join("dbs_labels_2mm.nii.gz"))?;
    let t1 = nifti_io::read_float(&dir.join("t1_2mm.nii.gz"))?;
    let grid = &labels.grid;
    let brain: Vec<bool> = labels.data.iter().map(|&l| l != 0).collect();

    let t = Instant::now();
    let mut cortex = mesh::surface_nets(&brain, grid, 1)?;
    mesh::smooth_taubin(&mut cortex, 10);
    println!(
        "mesh 2 mm: {} vertices, {} triangles in {:.3} s",
        cortex.positions.len(),
        cortex.triangle_count(),
        t.elapsed().as_secs_f64()
    );
    let labels1 = nifti_io::read_labels(&dir.join("dbs_labels_1mm.nii.gz"))?;
    let brain1: Vec<bool> = labels1.data.iter().map(|&l| l != 0).collect();
    for stride in [1, 2] {
        let t = Instant::now();
        let mut m = mesh::surface_nets(&brain1, &labels1.grid, stride)?;
        mesh::smooth_taubin(&mut m, 6);
        println!(
            "mesh 1 mm stride {stride}: {} vertices in {:.3} s",
            m.positions.len(),
            t.elapsed().as_secs_f64()
        );
    }

    // Entries: brain-surface voxels above the STN level, thinned to about 1000.
    let [nx, ny, nz] = grid.dims;
    let mut surface = Vec::new();
    for k in 1..nz - 1 {
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                if !brain[grid.index(i, j, k)] {
                    continue;
                }
                let out = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1)]
                    .iter()
                    .any(|&(a, b, c): &(i64, i64, i64)| {
                        !brain[grid.index(
                            (i as i64 + a) as usize,
                            (j as i64 + b) as usize,
                            (k as i64 + c) as usize,
                        )]
                    });
                let p = grid.world([i, j, k]);
                if out && p.z > 10.0 {
                    surface.push(p);
                }
            }
        }
    }
    let step = surface.len().div_ceil(1000).max(1);
    let entries: Vec<DVec3> = surface.into_iter().step_by(step).take(1000).collect();
    let target = DVec3::new(-11.1, -12.7, -7.6);
    let value = |p: &DVec3, salt: f64| -> Option<f64> {
        let d = p.distance(target);
        let h = ((p.x * 12.9898 + p.y * 78.233 + p.z * 37.719 + salt).sin() * 43758.5453)
            .fract()
            .abs();
        (h > 0.15).then_some(d * (0.5 + 0.5 * h))
    };
    let names = [
        ("Entry feasibility (sulcal depth)", "sulcal depth (mm)"),
        ("Minimum distance to vessels", "distance (mm)"),
        ("Minimum distance to ventricles", "distance (mm)"),
        ("Total cost", "cost (dimensionless)"),
    ];
    let vals: Vec<Vec<Option<f64>>> = (0..4)
        .map(|s| entries.iter().map(|p| value(p, s as f64)).collect())
        .collect();
    let panels: Vec<EntryMap> = names
        .iter()
        .zip(&vals)
        .map(|((title, label), v)| EntryMap {
            cortex: &cortex,
            entries: &entries,
            values: v,
            title: title.to_string(),
            label: label.to_string(),
            range: None,
        })
        .collect();

    let t = Instant::now();
    let ctx = GpuContext::new(false)?;
    let renderer = Renderer::new(&ctx)?;
    println!(
        "GPU {} + pipelines: {:.3} s",
        ctx.describe(),
        t.elapsed().as_secs_f64()
    );
    let opts = CortexFigureOptions::default();
    let t_all = Instant::now();
    let mut imgs = Vec::new();
    for (i, p) in panels.iter().enumerate() {
        let t = Instant::now();
        imgs.push(figures::entry_map_panel(&ctx, &renderer, p, &opts)?);
        println!(
            "fig7 panel {} ({}×{}, {} entries): {:.3} s",
            i,
            opts.width,
            opts.height,
            entries.len(),
            t.elapsed().as_secs_f64()
        );
    }
    println!(
        "fig7 four panels total: {:.3} s",
        t_all.elapsed().as_secs_f64()
    );
    for (i, img) in imgs.iter().enumerate() {
        save_png(
            &out.join(format!("fig7{}.png", (b'a' + i as u8) as char)),
            img,
        )?;
    }
    let t = Instant::now();
    let comp = figures::fig7(
        &ctx,
        &renderer,
        &panels,
        &CortexFigureOptions {
            width: 1000,
            height: 750,
            ..opts.clone()
        },
    )?;
    println!(
        "fig7 composite ({}×{}): {:.3} s",
        comp.width(),
        comp.height(),
        t.elapsed().as_secs_f64()
    );
    save_png(&out.join("fig7.png"), &comp)?;

    let curved: Vec<bool> = vals[0].iter().map(|v| v.is_some()).collect();
    let straight: Vec<bool> = vals[0]
        .iter()
        .zip(&vals[1])
        .map(|(a, b)| a.is_some() && b.is_some_and(|x| x > 40.0))
        .collect();
    let t = Instant::now();
    let f8 = figures::fig8(
        &ctx,
        &renderer,
        &FeasibilityComparison {
            cortex: &cortex,
            entries: &entries,
            curved: &curved,
            straight: &straight,
            title: "Feasible entry points for the left STN".into(),
        },
        &opts,
    )?;
    println!("fig8: {:.3} s", t.elapsed().as_secs_f64());
    save_png(&out.join("fig8.png"), &f8)?;

    let vent: Vec<bool> = labels.data.iter().map(|&l| l == 2).collect();
    let vess: Vec<bool> = labels.data.iter().map(|&l| l == 3).collect();
    let entry = DVec3::new(-35.0, 20.0, 62.0);
    let line: Vec<DVec3> = (0..=20)
        .map(|i| entry.lerp(target, i as f64 / 20.0))
        .collect();
    let bow = DVec3::new(-12.0, 0.0, 0.0);
    let arc: Vec<DVec3> = (0..=40)
        .map(|i| {
            let s = i as f64 / 40.0;
            entry.lerp(target, s) + bow * (4.0 * s * (1.0 - s))
        })
        .collect();
    let rrt: Vec<DVec3> = (0..=12)
        .map(|i| {
            let s = i as f64 / 12.0;
            entry.lerp(target, s) + DVec3::new(0.0, 8.0 * (s * 9.0).sin() * (1.0 - s), 0.0)
        })
        .collect();
    let t = Instant::now();
    let f5 = figures::fig5(
        &ctx,
        &renderer,
        &Fig5Data {
            grid,
            brain: &brain,
            obstacles: vec![
                Fig5Obstacle {
                    name: "ventricles".into(),
                    mask: &vent,
                    color: [60, 120, 230],
                    opacity: 0.45,
                },
                Fig5Obstacle {
                    name: "vessels".into(),
                    mask: &vess,
                    color: [200, 40, 160],
                    opacity: 0.6,
                },
            ],
            target,
            paths: vec![
                Fig5Path {
                    name: "line".into(),
                    points: line,
                    color: [240, 160, 20],
                },
                Fig5Path {
                    name: "arc".into(),
                    points: arc,
                    color: [30, 170, 90],
                },
                Fig5Path {
                    name: "RRT*".into(),
                    points: rrt,
                    color: [20, 20, 20],
                },
            ],
            background: Some(&t1),
            title: "Obstacles, target and best paths (left STN)".into(),
            width: Fig5Data::DEFAULT_SIZE.0,
            height: Fig5Data::DEFAULT_SIZE.1,
        },
    )?;
    println!("fig5: {:.3} s", t.elapsed().as_secs_f64());
    save_png(&out.join("fig5.png"), &f5)?;

    let its: Vec<f64> = (1..=50).map(|i| i as f64 * 20.0).collect();
    let trials = |base: f64, seed: u64| -> Vec<Vec<Option<f64>>> {
        (0..100u64)
            .map(|t| {
                let start = ((t * 7919 + seed) % 200) as f64;
                its.iter()
                    .map(|&n| {
                        (n > start).then(|| {
                            base + 30.0 / (1.0 + n / 100.0) + ((t * 31 + seed) % 10) as f64 * 0.5
                        })
                    })
                    .collect()
            })
            .collect()
    };
    let series = vec![
        ConvergenceSeries::from_trials(
            "RRT*",
            [30, 100, 200],
            &its,
            &trials(20.0, 1),
            Band::StdDev,
        )?,
        ConvergenceSeries::from_trials(
            "RRT* (goal bias)",
            [220, 90, 30],
            &its,
            &trials(15.0, 5),
            Band::Percentile10To90,
        )?,
    ];
    let t = Instant::now();
    let f6 = figures::fig6(
        &series,
        "RRT* convergence over 100 trials",
        "best cost (dimensionless)",
        1600,
        1200,
    )?;
    println!("fig6: {:.3} s", t.elapsed().as_secs_f64());
    save_png(&out.join("fig6.png"), &f6)?;
    println!("figures written to {}", out.display());
    Ok(())
}
