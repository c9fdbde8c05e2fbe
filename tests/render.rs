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
/// failure writes `output/<name>-actual.png` and `output/<name>-diff.png`.
fn check_golden(name: &str, img: &RgbaImage) {
    let path = golden_dir().join(format!("{name}.png"));
    if std::env::var("NEEDLEPLAN_UPDATE_GOLDEN").is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(golden_dir()).unwrap();
        img.save(&path).unwrap();
        eprintln!("updated {}", path.display());
        return;
    }
    let reference = image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e}; run with NEEDLEPLAN_UPDATE_GOLDEN=1", path.display()))
        .to_rgba8();
    let fail_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("output");
    let write_failure = |diff: &RgbaImage| {
        std::fs::create_dir_all(&fail_dir).unwrap();
        img.save(fail_dir.join(format!("{name}-actual.png"))).unwrap();
        diff.save(fail_dir.join(format!("{name}-diff.png"))).unwrap();
    };
    if reference.dimensions() != img.dimensions() {
        write_failure(img);
        panic!("{name}: size {:?} vs reference {:?}", img.dimensions(), reference.dimensions());
    }
    let mut diff = RgbaImage::new(img.width(), img.height());
    let mut per_pixel = Vec::with_capacity(img.len() / 4);
    let mut sum = 0.0;
    for ((a, b), d) in img.pixels().zip(reference.pixels()).zip(diff.pixels_mut()) {
        let ch: [u8; 3] = std::array::from_fn(|c| a[c].abs_diff(b[c]));
        sum += ch.iter().map(|&v| v as f64).sum::<f64>();
        let m = *ch.iter().max().unwrap();
        per_pixel.push(m);
        *d = Rgba([m.saturating_mul(4), m.saturating_mul(4), m.saturating_mul(4), 255]);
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
    scene.add(sphere(Vec3::ZERO, 10.0, 48).with_color([0.9, 0.45, 0.1, 1.0]), 1.0);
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
    let mut scene = Scene::default();
    scene.background = [0.95, 0.95, 0.97];
    let pts: Vec<Vec3> = (0..=60)
        .map(|i| {
            let t = i as f32 / 60.0;
            let a = t * std::f32::consts::TAU * 1.5;
            Vec3::new(6.0 * a.cos(), 6.0 * a.sin(), -12.0 + 24.0 * t)
        })
        .collect();
    scene.add(tube(&pts, 1.2, 12).with_color([0.85, 0.1, 0.1, 1.0]), 1.0);
    scene.add(sphere(Vec3::new(6.0, 0.0, -12.0), 2.0, 16).with_color([0.1, 0.6, 0.2, 1.0]), 1.0);
    scene.add(cuboid(Vec3::splat(-9.0), Vec3::splat(9.0)).with_color([0.2, 0.4, 0.9, 1.0]), 0.35);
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
        assert_eq!(format!("{:?}", ctx.info.backend).to_lowercase(), want, "adapter {}", ctx.describe());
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
    for (seed, color) in [[0.9f32, 0.2, 0.1], [0.3, 0.7, 0.5], [0.1, 0.1, 0.8], [1.0, 1.0, 1.0]].iter().enumerate() {
        for view in [View::Frontal, View::Orbit { azimuth_deg: 25.0 + 10.0 * seed as f32, elevation_deg: 30.0 }] {
            let mut scene = Scene::default();
            scene.add(cuboid(Vec3::splat(-5.0), Vec3::splat(5.0)).with_color([color[0], color[1], color[2], 1.0]), 1.0);
            let cam = Camera::framing(view, Projection::Orthographic, Vec3::splat(-5.0), Vec3::splat(5.0), 1.0, 0.05);
            let img = r.render(&ctx, &scene, &cam, 64, 64).unwrap();
            // The +y face is nearest to a frontal or front-orbit camera at mid-left.
            let p = Vec3::new(0.0, 5.0, 0.0);
            let px = cam.project(p, 64, 64).unwrap();
            let got = img.get_pixel(px.x as u32, px.y as u32);
            let want = shade_cpu([color[0], color[1], color[2], 1.0], Vec3::Y, cam.toward_eye);
            for c in 0..3 {
                let w = (want[c] * 255.0).round();
                assert!((got[c] as f32 - w).abs() <= 2.0, "{view:?} colour {color:?}: got {got:?}, want {want:?}");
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
        let cam = Camera::framing(View::Superior, Projection::Orthographic, Vec3::splat(-10.0), Vec3::splat(10.0), w as f32 / h as f32, margin);
        let img = r.render(&ctx, &scene, &cam, w, h).unwrap();
        let covered = img.pixels().filter(|p| p[0] < 250 || p[1] < 250 || p[2] < 250).count() as f64;
        // Pixel radius from projecting a point on the silhouette.
        let c = cam.project(Vec3::ZERO, w, h).unwrap();
        let e = cam.project(Vec3::new(10.0, 0.0, 0.0), w, h).unwrap();
        let rad = (e.x - c.x).abs() as f64;
        let expect = std::f64::consts::PI * rad * rad;
        assert!((covered / expect - 1.0).abs() < 0.04, "{w}×{h}: covered {covered}, expected {expect:.0}");
        assert!((c.x - w as f32 / 2.0).abs() < 0.5 && (c.y - h as f32 / 2.0).abs() < 0.5);
    }
}

/// Rendering also works on the GL backend (llvmpipe): reruns the golden tests in a
/// child process restricted to GL.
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
            .env("NEEDLEPLAN_REQUIRE_GPU", "1")
            .output()
            .unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success() && text.contains("1 passed"), "GL run of {name} failed:\n{text}");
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
