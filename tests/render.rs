//! Renderer and figure tests: golden images on small fixed scenes (compared with a
//! tolerance), the shading CPU twin, silhouettes, the GL backend, and the figure
//! painters on synthetic data.

use std::path::PathBuf;

use glam::Vec3;
use image::{Rgba, RgbaImage};
use needleplan::gpu::{test_context, GpuContext};
use needleplan::render::mesh::{cuboid, sphere, tube};
use needleplan::render::renderer::shade_cpu;
use needleplan::render::{Camera, Projection, Renderer, Scene, View};

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// Compares `img` with `tests/golden/<name>.png`: the mean absolute channel difference
/// must stay below 1.5 (of 255) and the 99th percentile of per-pixel maximum channel
/// difference below 48. `NEEDLEPLAN_UPDATE_GOLDEN=1` rewrites the reference. On
/// failure writes `<name>-actual.png` and `<name>-diff.png` into
/// `$TMPDIR/needleplan-test-failures/` (tests never write into the project's `output/`).
fn check_golden(name: &str, img: &RgbaImage) {
    let path = golden_dir().join(format!("{name}.png"));
    if std::env::var("NEEDLEPLAN_UPDATE_GOLDEN").is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(golden_dir()).unwrap();
        img.save(&path).unwrap();
        eprintln!("updated {}", path.display());
        return;
    }
    let reference = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e}; run with NEEDLEPLAN_UPDATE_GOLDEN=1",
                path.display()
            )
        })
        .to_rgba8();
    let fail_dir = std::env::temp_dir().join("needleplan-test-failures");
    let write_failure = |diff: &RgbaImage| {
        std::fs::create_dir_all(&fail_dir).unwrap();
        img.save(fail_dir.join(format!("{name}-actual.png")))
            .unwrap();
        diff.save(fail_dir.join(format!("{name}-diff.png")))
            .unwrap();
        eprintln!("{name}: actual and diff images in {}", fail_dir.display());
    };
    if reference.dimensions() != img.dimensions() {
        write_failure(img);
        panic!(
            "{name}: size {:?} vs reference {:?}",
            img.dimensions(),
            reference.dimensions()
        );
    }
    let mut diff = RgbaImage::new(img.width(), img.height());
    let mut per_pixel = Vec::with_capacity(img.len() / 4);
    let mut sum = 0.0;
    for ((a, b), d) in img.pixels().zip(reference.pixels()).zip(diff.pixels_mut()) {
        let ch: [u8; 3] = std::array::from_fn(|c| a[c].abs_diff(b[c]));
        sum += ch.iter().map(|&v| v as f64).sum::<f64>();
        let m = *ch.iter().max().unwrap();
        per_pixel.push(m);
        *d = Rgba([
            m.saturating_mul(4),
            m.saturating_mul(4),
            m.saturating_mul(4),
            255,
        ]);
    }
    let mean = sum / (3 * per_pixel.len()) as f64;
    per_pixel.sort_unstable();
    let p99 = per_pixel[(per_pixel.len() * 99) / 100];
    eprintln!("{name}: mean abs diff {mean:.3}, p99 {p99}");
    if mean >= 1.5 || p99 >= 48 {
        write_failure(&diff);
        panic!("{name}: mean abs diff {mean:.3} (limit 1.5), p99 {p99} (limit 48)");
    }
}

fn sphere_scene() -> (Scene, Camera) {
    let mut scene = Scene::default();
    scene.add(
        sphere(Vec3::ZERO, 10.0, 48).with_color([0.9, 0.45, 0.1, 1.0]),
        1.0,
    );
    let cam = Camera::framing(
        View::Orbit {
            azimuth_deg: 30.0,
            elevation_deg: 20.0,
        },
        Projection::Orthographic,
        Vec3::splat(-10.0),
        Vec3::splat(10.0),
        1.0,
        0.05,
    );
    (scene, cam)
}

fn cube_tube_scene() -> (Scene, Camera) {
    let mut scene = Scene {
        background: [0.95, 0.95, 0.97],
        ..Default::default()
    };
    let pts: Vec<Vec3> = (0..=60)
        .map(|i| {
            let t = i as f32 / 60.0;
            let a = t * std::f32::consts::TAU * 1.5;
            Vec3::new(6.0 * a.cos(), 6.0 * a.sin(), -12.0 + 24.0 * t)
        })
        .collect();
    scene.add(tube(&pts, 1.2, 12).with_color([0.85, 0.1, 0.1, 1.0]), 1.0);
    scene.add(
        sphere(Vec3::new(6.0, 0.0, -12.0), 2.0, 16).with_color([0.1, 0.6, 0.2, 1.0]),
        1.0,
    );
    scene.add(
        cuboid(Vec3::splat(-9.0), Vec3::splat(9.0)).with_color([0.2, 0.4, 0.9, 1.0]),
        0.35,
    );
    let cam = Camera::framing(
        View::Orbit {
            azimuth_deg: 35.0,
            elevation_deg: 25.0,
        },
        Projection::Perspective { fov_y_deg: 35.0 },
        Vec3::splat(-12.0),
        Vec3::splat(12.0),
        1.0,
        0.02,
    );
    (scene, cam)
}

fn expect_backend(ctx: &GpuContext) {
    if let Ok(want) = std::env::var("NEEDLEPLAN_EXPECT_BACKEND") {
        assert_eq!(
            format!("{:?}", ctx.info.backend).to_lowercase(),
            want,
            "adapter {}",
            ctx.describe()
        );
    }
}

#[test]
fn golden_sphere() {
    let Some(ctx) = test_context() else { return };
    expect_backend(&ctx);
    let r = Renderer::new(&ctx).unwrap();
    let (scene, cam) = sphere_scene();
    let img = r.render(&ctx, &scene, &cam, 128, 128).unwrap();
    check_golden("sphere", &img);
}

#[test]
fn golden_cube_tube() {
    let Some(ctx) = test_context() else { return };
    expect_backend(&ctx);
    let r = Renderer::new(&ctx).unwrap();
    let (scene, cam) = cube_tube_scene();
    let img = r.render(&ctx, &scene, &cam, 128, 128).unwrap();
    check_golden("cube_tube", &img);
}

/// The GPU shading of a flat face matches the CPU twin `shade_cpu`.
#[test]
fn shading_matches_cpu_twin() {
    let Some(ctx) = test_context() else { return };
    let r = Renderer::new(&ctx).unwrap();
    for (seed, color) in [
        [0.9f32, 0.2, 0.1],
        [0.3, 0.7, 0.5],
        [0.1, 0.1, 0.8],
        [1.0, 1.0, 1.0],
    ]
    .iter()
    .enumerate()
    {
        for view in [
            View::Frontal,
            View::Orbit {
                azimuth_deg: 25.0 + 10.0 * seed as f32,
                elevation_deg: 30.0,
            },
        ] {
            let mut scene = Scene::default();
            scene.add(
                cuboid(Vec3::splat(-5.0), Vec3::splat(5.0))
                    .with_color([color[0], color[1], color[2], 1.0]),
                1.0,
            );
            let cam = Camera::framing(
                view,
                Projection::Orthographic,
                Vec3::splat(-5.0),
                Vec3::splat(5.0),
                1.0,
                0.05,
            );
            let img = r.render(&ctx, &scene, &cam, 64, 64).unwrap();
            // The +y face is nearest to a frontal or front-orbit camera at mid-left.
            let p = Vec3::new(0.0, 5.0, 0.0);
            let px = cam.project(p, 64, 64).unwrap();
            let got = img.get_pixel(px.x as u32, px.y as u32);
            let want = shade_cpu([color[0], color[1], color[2], 1.0], Vec3::Y, cam.toward_eye);
            for c in 0..3 {
                let w = (want[c] * 255.0).round();
                assert!(
                    (got[c] as f32 - w).abs() <= 2.0,
                    "{view:?} colour {color:?}: got {got:?}, want {want:?}"
                );
            }
        }
    }
}

/// An orthographic sphere covers π r² of the image, as the framing predicts.
#[test]
fn sphere_silhouette_area() {
    let Some(ctx) = test_context() else { return };
    let r = Renderer::new(&ctx).unwrap();
    for (w, h, margin) in [(200u32, 200u32, 0.0f32), (300, 150, 0.1), (120, 240, 0.2)] {
        let (scene, _) = sphere_scene();
        let cam = Camera::framing(
            View::Superior,
            Projection::Orthographic,
            Vec3::splat(-10.0),
            Vec3::splat(10.0),
            w as f32 / h as f32,
            margin,
        );
        let img = r.render(&ctx, &scene, &cam, w, h).unwrap();
        let covered = img
            .pixels()
            .filter(|p| p[0] < 250 || p[1] < 250 || p[2] < 250)
            .count() as f64;
        // Pixel radius from projecting a point on the silhouette.
        let c = cam.project(Vec3::ZERO, w, h).unwrap();
        let e = cam.project(Vec3::new(10.0, 0.0, 0.0), w, h).unwrap();
        let rad = (e.x - c.x).abs() as f64;
        let expect = std::f64::consts::PI * rad * rad;
        assert!(
            (covered / expect - 1.0).abs() < 0.04,
            "{w}×{h}: covered {covered}, expected {expect:.0}"
        );
        assert!((c.x - w as f32 / 2.0).abs() < 0.5 && (c.y - h as f32 / 2.0).abs() < 0.5);
    }
}

/// Rendering also works on the GL backend (llvmpipe): reruns the golden tests in a
/// child process restricted to GL. The child inherits `NEEDLEPLAN_REQUIRE_GPU`, so a
/// missing GL driver fails under it and skips otherwise.
#[test]
fn golden_on_gl_backend() {
    if std::env::var("NEEDLEPLAN_EXPECT_BACKEND").is_ok() {
        return; // already the child
    }
    let Some(_) = test_context() else { return };
    let exe = std::env::current_exe().unwrap();
    for name in ["golden_sphere", "golden_cube_tube"] {
        let out = std::process::Command::new(&exe)
            .args(["--exact", name, "--nocapture", "--test-threads=1"])
            .env("NEEDLEPLAN_GPU_BACKEND", "gl")
            .env("NEEDLEPLAN_EXPECT_BACKEND", "gl")
            .output()
            .unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            out.status.success() && text.contains("1 passed"),
            "GL run of {name} failed:\n{text}"
        );
    }
}

#[test]
fn render_rejects_bad_sizes() {
    let Some(ctx) = test_context() else { return };
    let r = Renderer::new(&ctx).unwrap();
    let (scene, cam) = sphere_scene();
    assert!(r.render(&ctx, &scene, &cam, 0, 10).is_err());
    assert!(r.render(&ctx, &scene, &cam, 10, 1 << 20).is_err());
}

// ---------------------------------------------------------------- figure painters

use glam::DVec3;
use needleplan::render::figures::{
    self, Band, ConvergenceSeries, CortexFigureOptions, EntryMap, FeasibilityComparison, Fig5Data,
    Fig5Obstacle, Fig5Path, FEASIBLE_COLOR,
};
use needleplan::render::mesh::{smooth_taubin, surface_nets, Mesh};
use needleplan::volume::Grid;

/// Variance of the pixel luminance: a blank image has none.
fn luma_variance(img: &RgbaImage) -> f64 {
    let l: Vec<f64> = img
        .pixels()
        .map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64)
        .collect();
    let m = l.iter().sum::<f64>() / l.len() as f64;
    l.iter().map(|v| (v - m).powi(2)).sum::<f64>() / l.len() as f64
}

fn is_grey(p: &Rgba<u8>) -> bool {
    let (lo, hi) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
    hi - lo <= 6 && hi < 200 && hi > 30
}

/// A ball "brain" of radius 30 mm on a 2 mm grid, and entries on its upper half.
fn synthetic_brain() -> (Grid, Vec<bool>, Mesh, Vec<DVec3>) {
    let grid = Grid::axis_aligned([40, 40, 40], DVec3::splat(2.0), DVec3::splat(-39.0));
    let brain: Vec<bool> = (0..grid.len())
        .map(|i| grid.world(grid.ijk(i)).length() <= 30.0)
        .collect();
    let mut cortex = surface_nets(&brain, &grid, 1).unwrap();
    smooth_taubin(&mut cortex, 6);
    // Rings of entries about 9 mm apart, so that patches of radius 4 mm never touch.
    let mut entries = vec![DVec3::new(0.0, 0.0, 29.5)];
    for e in 1..6 {
        let el = std::f64::consts::FRAC_PI_2 - e as f64 * 9.0 / 29.5;
        let n = ((std::f64::consts::TAU * 29.5 * el.cos()) / 9.0).floor() as usize;
        for a in 0..n {
            let az = a as f64 * std::f64::consts::TAU / n as f64 + e as f64 * 0.3;
            entries.push(DVec3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin()) * 29.5);
        }
    }
    (grid, brain, cortex, entries)
}

fn small_opts() -> CortexFigureOptions {
    CortexFigureOptions {
        width: 640,
        height: 480,
        patch_radius_mm: 4.0,
        ..Default::default()
    }
}

/// Fig. 7's colour bar spans the 2nd–98th percentile of the plotted values (one far
/// outlier does not wash the map out), with arrow caps where values lie beyond it.
#[test]
fn fig7_colour_bar_takes_a_robust_range_golden() {
    let Some(ctx) = test_context() else { return };
    let r = Renderer::new(&ctx).unwrap();
    let (_, _, cortex, entries) = synthetic_brain();
    let mut values: Vec<Option<f64>> = entries.iter().map(|p| Some(p.z)).collect();
    values[0] = Some(1e4);
    values[1] = Some(-1e4);
    let data = EntryMap {
        cortex: &cortex,
        entries: &entries,
        values: &values,
        title: "Total cost".into(),
        label: "cost (dimensionless)".into(),
        range: None,
    };
    let map = needleplan::render::colormap::ScalarMap::robust(&values);
    assert!(
        map.hi < 1e3 && map.lo > -1e3,
        "the outliers set the range: {} {}",
        map.lo,
        map.hi
    );
    assert_eq!(map.beyond(&values), (true, true));
    let img = figures::entry_map_panel(&ctx, &r, &data, &small_opts()).unwrap();
    check_golden("fig7_panel", &img);
}

#[test]
fn fig7_panel_size_content_and_grey_entries() {
    let Some(ctx) = test_context() else { return };
    let r = Renderer::new(&ctx).unwrap();
    let (_, _, cortex, entries) = synthetic_brain();
    // Every third entry has no feasible path; the rest carry their height.
    let values: Vec<Option<f64>> = entries
        .iter()
        .enumerate()
        .map(|(i, p)| (i % 3 != 0).then_some(p.z))
        .collect();
    let data = EntryMap {
        cortex: &cortex,
        entries: &entries,
        values: &values,
        title: "Total cost".into(),
        label: "cost (dimensionless)".into(),
        range: None,
    };
    let (img, views) = figures::entry_map_panel_views(&ctx, &r, &data, &small_opts()).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("test-fig7-panel.png");
    figures::save_png(&png, &img).unwrap();
    assert_eq!(image::open(&png).unwrap().to_rgba8(), img);
    assert_eq!(img.dimensions(), (640, 480));
    assert!(luma_variance(&img) > 200.0, "panel looks blank");
    let superior = &views[1];
    let (mut grey_checked, mut colour_checked) = (0, 0);
    for (p, v) in entries.iter().zip(&values) {
        if p.z < 20.0 {
            continue; // seen obliquely from above; patches are foreshortened
        }
        let (x, y) = superior
            .pixel_of(*p)
            .expect("entry inside the superior view");
        let px = img.get_pixel(x, y);
        if v.is_none() {
            assert!(is_grey(px), "entry {p} without a path is {px:?}, not grey");
            grey_checked += 1;
        } else {
            assert!(!is_grey(px), "entry {p} with a path is grey {px:?}");
            colour_checked += 1;
        }
    }
    assert!(
        grey_checked >= 5 && colour_checked >= 5,
        "{grey_checked} {colour_checked}"
    );
    // A mismatched value list is an error, not a panic.
    let bad = EntryMap {
        values: &values[1..],
        ..data.clone()
    };
    assert!(figures::entry_map_panel(&ctx, &r, &bad, &small_opts()).is_err());
    // The composite puts four panels in a 2 × 2 grid.
    let panels = vec![data.clone(), data.clone(), data.clone(), data];
    let comp = figures::fig7(&ctx, &r, &panels, &small_opts()).unwrap();
    let gap = 480 / 60; // fig7 uses height / 60, at least 4
    assert_eq!(comp.dimensions(), (2 * 640 + 3 * gap, 2 * 480 + 3 * gap));
    assert!(luma_variance(&comp) > 200.0);
}

#[test]
fn fig8_counts_and_colours() {
    let Some(ctx) = test_context() else { return };
    let r = Renderer::new(&ctx).unwrap();
    let (_, _, cortex, entries) = synthetic_brain();
    let curved: Vec<bool> = (0..entries.len()).map(|i| i % 5 != 0).collect();
    let straight: Vec<bool> = (0..entries.len()).map(|i| i % 2 == 0).collect();
    let data = FeasibilityComparison {
        cortex: &cortex,
        entries: &entries,
        curved: &curved,
        straight: &straight,
        title: "Feasible entries".into(),
    };
    let (img, views) = figures::fig8_views(&ctx, &r, &data, &small_opts()).unwrap();
    assert_eq!(img.dimensions(), (640, 480));
    assert!(luma_variance(&img) > 200.0);
    assert_eq!(views.len(), 4);
    let mut checked = 0;
    for (view, flags) in [(&views[1], &curved), (&views[3], &straight)] {
        for (p, &ok) in entries.iter().zip(flags.iter()) {
            if p.z < 20.0 {
                continue;
            }
            let (x, y) = view.pixel_of(*p).unwrap();
            let px = img.get_pixel(x, y);
            if ok {
                // Shading scales FEASIBLE_COLOR (plus a little white), so the
                // channel order and most of the green-red gap survive.
                let [r0, g0, b0] = FEASIBLE_COLOR.map(|c| c as i32);
                let [r1, g1, b1] = [px[0], px[1], px[2]].map(|c| c as i32);
                assert!(
                    g1 - r1 > (g0 - r0) / 2 && g1 - b1 > (g0 - b0) / 2,
                    "feasible {p}: {px:?}"
                );
            } else {
                assert!(is_grey(px), "infeasible {p}: {px:?}");
            }
            checked += 1;
        }
    }
    assert!(checked > 10);
    let bad = FeasibilityComparison {
        curved: &curved[1..],
        ..data
    };
    assert!(figures::fig8(&ctx, &r, &bad, &small_opts()).is_err());
}

#[test]
fn fig5_draws_obstacles_paths_and_projections() {
    let Some(ctx) = test_context() else { return };
    let r = Renderer::new(&ctx).unwrap();
    let (grid, brain, _, _) = synthetic_brain();
    let vent: Vec<bool> = (0..grid.len())
        .map(|i| (grid.world(grid.ijk(i)) - DVec3::new(8.0, 0.0, 5.0)).length() < 6.0)
        .collect();
    let target = DVec3::new(-5.0, -3.0, -8.0);
    let entry = DVec3::new(-12.0, 10.0, 27.0);
    let line: Vec<DVec3> = (0..=10)
        .map(|i| entry.lerp(target, i as f64 / 10.0))
        .collect();
    let arc: Vec<DVec3> = (0..=20)
        .map(|i| {
            let s = i as f64 / 20.0;
            entry.lerp(target, s) + DVec3::new(-8.0, 6.0, 0.0) * (4.0 * s * (1.0 - s))
        })
        .collect();
    let path_color = [250, 140, 0];
    let data = Fig5Data {
        grid: &grid,
        brain: &brain,
        obstacles: vec![Fig5Obstacle {
            name: "ventricles".into(),
            mask: &vent,
            color: [60, 120, 230],
            opacity: 0.5,
        }],
        target,
        paths: vec![
            Fig5Path {
                name: "line".into(),
                points: line,
                color: path_color,
            },
            Fig5Path {
                name: "arc".into(),
                points: arc,
                color: [30, 170, 90],
            },
        ],
        background: None,
        title: "Paths".into(),
        width: 900,
        height: 400,
    };
    let img = figures::fig5(&ctx, &r, &data).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    figures::save_png(&tmp.path().join("test-fig5.png"), &img).unwrap();
    assert_eq!(img.dimensions(), (900, 400));
    assert!(luma_variance(&img) > 200.0);
    // The orange path shows up in the 3D view and in both projections.
    for (x0, x1) in [(0u32, 342u32), (342, 621), (621, 900)] {
        let n = (x0..x1)
            .flat_map(|x| (60..360).map(move |y| (x, y)))
            .filter(|&(x, y)| {
                let p = img.get_pixel(x, y);
                p[0].abs_diff(path_color[0]) < 40 && p[1].abs_diff(path_color[1]) < 40 && p[2] < 60
            })
            .count();
        assert!(
            n > 15,
            "path hardly visible in columns {x0}..{x1}: {n} pixels"
        );
    }
    let bad = Fig5Data {
        brain: &brain[1..],
        ..data
    };
    assert!(figures::fig5(&ctx, &r, &bad).is_err());
}

#[test]
fn fig6_plots_without_gpu() {
    let its: Vec<f64> = (1..=20).map(|i| i as f64 * 50.0).collect();
    let trials: Vec<Vec<Option<f64>>> = (0..30)
        .map(|t| {
            its.iter()
                .map(|&n| (n > (t * 13 % 300) as f64).then(|| 10.0 + 500.0 / n + (t % 7) as f64))
                .collect()
        })
        .collect();
    let s = ConvergenceSeries::from_trials("RRT*", [30, 100, 200], &its, &trials, Band::StdDev)
        .unwrap();
    let img = figures::fig6(&[s], "Convergence", "best cost", 800, 600).unwrap();
    assert_eq!(img.dimensions(), (800, 600));
    assert!(luma_variance(&img) > 50.0);
    // The series colour is drawn.
    let blue = img.pixels().filter(|p| p[2] > 150 && p[0] < 80).count();
    assert!(blue > 500, "{blue} series pixels");
    assert!(figures::fig6(&[], "x", "y", 800, 600).is_err());
}

/// The shared real-anatomy folder, tried beside a worktree and beside a clone.
fn mni_dbs() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let found = ["../../shared/data/mni-dbs", "../shared/data/mni-dbs"]
        .iter()
        .map(|p| root.join(p))
        .find(|p| p.join("dbs_labels_1mm.nii.gz").exists());
    if found.is_none() {
        eprintln!("skipping: shared data folder mni-dbs not found");
    }
    found
}

#[test]
fn real_brain_1mm_meshes_fast_and_to_size() {
    let Some(dir) = mni_dbs() else { return };
    let labels =
        needleplan::volume::nifti_io::read_labels(&dir.join("dbs_labels_1mm.nii.gz")).unwrap();
    let brain: Vec<bool> = labels.data.iter().map(|&l| l != 0).collect();
    let t = std::time::Instant::now();
    let mut m = surface_nets(&brain, &labels.grid, 1).unwrap();
    smooth_taubin(&mut m, 6);
    let secs = t.elapsed().as_secs_f64();
    eprintln!(
        "1 mm brain: {} vertices, {} triangles in {secs:.3} s",
        m.positions.len(),
        m.triangle_count()
    );
    assert!(secs < 3.0, "meshing took {secs:.2} s");
    let (lo, hi) = m.bounds().unwrap();
    let size = hi - lo;
    // MNI brain: about 135 mm wide, 170 mm long, 110-130 mm tall (brainstem included).
    assert!(size.x > 120.0 && size.x < 160.0, "{size}");
    assert!(size.y > 150.0 && size.y < 190.0, "{size}");
    assert!(size.z > 100.0 && size.z < 160.0, "{size}");
}

/// Validates the WGSL shaders with naga (no GPU needed).
#[test]
fn shaders_validate() {
    let module = naga::front::wgsl::parse_str(needleplan::render::renderer::MESH_WGSL).unwrap();
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap();
}
