//! The paper's figures (D11) painted from plain data, one file per figure: Fig. 5
//! obstacles and paths in 3D with projections ([`fig5`]), Fig. 6 convergence curves
//! ([`fig6`]), Fig. 7 entry maps on the cortex ([`fig7`]), Fig. 8 curved-vs-straight
//! feasibility ([`fig8`]); here the parts they share and [`save_png`] (atomic write).
//!
//! Inputs are plain structs so that sweep results can be wired in by the caller; all
//! positions are world millimetres (RAS+). Every painter returns an [`RgbaImage`].
use std::path::Path;

use glam::{DVec3, Vec3};
use image::{imageops, Rgba, RgbaImage};

use super::annotate::{
    self, colorbar, compose_grid, fill_disc, fill_rect, legend, legend_width, INK,
};
use super::colormap::{rgba_f32, ScalarMap, CORTEX_NEUTRAL, NO_PATH_GREY};
use super::mesh::{self, Mesh};
use super::renderer::{Camera, Projection, Renderer, Scene, View};
use super::text::{draw_text, text_size, Align};
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::volume::{FloatVolume, Grid};

const WHITE: Rgba<u8> = Rgba([255, 255, 255, 255]);

pub mod curved_planar;
pub mod from_sweep;
pub mod needle_view;
pub mod path_figures;
pub mod profile_chart;
pub mod sections;

mod fig5;
mod fig6;
mod fig7;
mod fig8;

pub use fig5::{fig5, Fig5Data, Fig5Obstacle, Fig5Path};
pub use fig6::{fig6, Band, ConvergenceSeries};
pub use fig7::{entry_map_panel, entry_map_panel_views, fig7, EntryMap};
pub use fig8::{fig8, fig8_views, FeasibilityComparison, FEASIBLE_COLOR};

/// A written figure: its name, file and the seconds it took.
#[derive(Clone, Debug)]
pub struct Written {
    pub name: String,
    pub path: std::path::PathBuf,
    pub seconds: f64,
    /// What the figure found, in one line (e.g. Fig. 6's success rate).
    pub note: Option<String>,
}

/// Writes `img` as PNG to `path` atomically (a temporary file beside it, then rename),
/// creating the parent folder if needed.
pub fn save_png(path: &Path, img: &RgbaImage) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let name = path
        .file_name()
        .ok_or_else(|| Error::Input(format!("{}: not a file path", path.display())))?;
    let tmp = path.with_file_name(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let write = || -> std::io::Result<()> {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        img.write_to(&mut w, image::ImageFormat::Png)
            .map_err(std::io::Error::other)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Where one rendered view sits inside a figure, with the camera that drew it, so
/// callers (and tests) can map world points to figure pixels.
#[derive(Clone, Debug)]
pub struct PlacedView {
    /// Top-left corner and size of the view in figure pixels.
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
}

impl PlacedView {
    /// Figure pixel of world point `p` (mm), or `None` outside this view.
    pub fn pixel_of(&self, p: DVec3) -> Option<(u32, u32)> {
        let q = self.camera.project(p.as_vec3(), self.width, self.height)?;
        (q.x >= 0.0 && q.y >= 0.0 && q.x < self.width as f32 && q.y < self.height as f32)
            .then(|| (self.x + q.x as u32, self.y + q.y as u32))
    }
}

/// Layout options of the cortex figures (Fig. 7, Fig. 8).
#[derive(Clone, Debug, PartialEq)]
pub struct CortexFigureOptions {
    /// Size of one panel in pixels (default 1600 × 1200).
    pub width: u32,
    pub height: u32,
    /// Mesh vertices within this distance (mm) of an entry take its colour (default 4).
    pub patch_radius_mm: f32,
    /// The two views side by side (default: lateral from the left, superior).
    pub views: [View; 2],
}

impl Default for CortexFigureOptions {
    fn default() -> Self {
        CortexFigureOptions {
            width: 1600,
            height: 1200,
            patch_radius_mm: 4.0,
            views: [View::LateralLeft, View::Superior],
        }
    }
}

/// Colours the cortex: each vertex within `radius_mm` of an entry takes the colour of
/// the nearest such entry; the rest are [`CORTEX_NEUTRAL`]. `colors` has one sRGB
/// colour per entry.
pub fn color_cortex(
    cortex: &Mesh,
    entries: &[DVec3],
    colors: &[[u8; 3]],
    radius_mm: f32,
) -> Result<Mesh> {
    if entries.len() != colors.len() {
        return Err(Error::Input(format!(
            "{} entries but {} colours",
            entries.len(),
            colors.len()
        )));
    }
    let mut out = cortex.clone().with_color(rgba_f32(CORTEX_NEUTRAL, 1.0));
    if entries.is_empty() || radius_mm.is_nan() || radius_mm <= 0.0 {
        return Ok(out);
    }
    let pts: Vec<Vec3> = entries.iter().map(|p| p.as_vec3()).collect();
    let near = nearest_entries(&out.positions, &pts, radius_mm)?;
    for (color, n) in out.colors.iter_mut().zip(near) {
        if let Some(e) = n {
            *color = rgba_f32(colors[e], 1.0);
        }
    }
    Ok(out)
}

/// For each point of `verts`, the index of the nearest of `entries` within `radius`
/// (ties: the later entry), or None: the patch rule of Fig. 7 and of the cortex map
/// export. Entries are bucketed in uniform cells of side `radius`.
pub fn nearest_entries(
    verts: &[Vec3],
    entries: &[Vec3],
    radius: f32,
) -> Result<Vec<Option<usize>>> {
    if entries.is_empty() {
        return Ok(vec![None; verts.len()]);
    }
    let lo = entries
        .iter()
        .fold(Vec3::splat(f32::INFINITY), |a, p| a.min(*p));
    let hi = entries
        .iter()
        .fold(Vec3::splat(f32::NEG_INFINITY), |a, p| a.max(*p));
    let dims = ((hi - lo) / radius).floor().as_ivec3() + 1;
    if !(lo.is_finite() && hi.is_finite())
        || dims.min_element() <= 0
        || (dims.x as i64 * dims.y as i64 * dims.z as i64) > 50_000_000
    {
        return Err(Error::Input(
            "entry positions are not finite or too spread out".into(),
        ));
    }
    let cell_of = |p: Vec3| ((p - lo) / radius).floor().as_ivec3();
    let key = |c: glam::IVec3| (c.x + dims.x * (c.y + dims.y * c.z)) as usize;
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); (dims.x * dims.y * dims.z) as usize];
    for (i, p) in entries.iter().enumerate() {
        buckets[key(cell_of(*p))].push(i as u32);
    }
    let r2 = radius * radius;
    Ok(verts
        .iter()
        .map(|v| {
            let c = cell_of(*v);
            let mut best: (f32, Option<usize>) = (r2, None);
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let n = c + glam::IVec3::new(dx, dy, dz);
                        if n.min_element() < 0 || n.x >= dims.x || n.y >= dims.y || n.z >= dims.z {
                            continue;
                        }
                        for &e in &buckets[key(n)] {
                            let d2 = entries[e as usize].distance_squared(*v);
                            if d2 <= best.0 {
                                best = (d2, Some(e as usize));
                            }
                        }
                    }
                }
            }
            best.1
        })
        .collect())
}

fn font_px(height: u32) -> f32 {
    (height as f32 * 0.028).clamp(12.0, 48.0)
}

/// The canvas a cortex figure (a Fig. 7 panel, Fig. 8) starts from.
type CortexCanvas = (RgbaImage, (Vec3, Vec3), (u32, u32), (f32, f32));

/// Sets up a cortex figure: a white canvas of the options' size (at least 200 × 150)
/// with `title` centred in its top band, the bounding box of `cortex` (world mm, which
/// every view frames; an error naming `title` when the mesh has no vertices), the
/// canvas size `(w, h)` and the font and title sizes `(fpx, title_px)` in px.
fn cortex_canvas(cortex: &Mesh, title: &str, opts: &CortexFigureOptions) -> Result<CortexCanvas> {
    let bounds = cortex
        .bounds()
        .ok_or_else(|| Error::Input(format!("{title}: empty cortex mesh")))?;
    let (w, h) = (opts.width.max(200), opts.height.max(150));
    let fpx = font_px(h);
    let title_px = fpx * 1.35;
    let mut img = RgbaImage::from_pixel(w, h, WHITE);
    draw_text(
        &mut img,
        title,
        w as f32 / 2.0,
        title_px * 0.35,
        title_px,
        INK,
        Align::Center,
    );
    Ok((img, bounds, (w, h), (fpx, title_px)))
}

/// Renders `scene` from each view into the given rectangles of `img`, framing `bounds`.
fn render_views(
    ctx: &GpuContext,
    renderer: &Renderer,
    img: &mut RgbaImage,
    scene: &Scene,
    bounds: (Vec3, Vec3),
    views: &[(View, [u32; 4])],
) -> Result<Vec<PlacedView>> {
    let mut placed = Vec::new();
    for (view, [x, y, w, h]) in views {
        let (w, h) = ((*w).max(1), (*h).max(1));
        let cam = Camera::framing(
            *view,
            Projection::Orthographic,
            bounds.0,
            bounds.1,
            w as f32 / h as f32,
            0.04,
        );
        let part = renderer.render(ctx, scene, &cam, w, h)?;
        annotate::blit(img, &part, *x as i64, *y as i64);
        placed.push(PlacedView {
            x: *x,
            y: *y,
            width: w,
            height: h,
            camera: cam,
        });
    }
    Ok(placed)
}

fn view_name(v: View) -> &'static str {
    match v {
        View::LateralLeft => "left lateral view",
        View::LateralRight => "right lateral view",
        View::Superior => "superior view",
        View::Frontal => "frontal view",
        View::Orbit { .. } => "oblique view",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convergence_stats() {
        let its = [10.0, 20.0, 30.0];
        let trials = vec![
            vec![None, Some(10.0), Some(8.0)],
            vec![None, None, Some(6.0)],
            vec![Some(12.0), Some(12.0), Some(10.0)],
        ];
        let s =
            ConvergenceSeries::from_trials("rrt", [0, 0, 0], &its, &trials, Band::StdDev).unwrap();
        assert_eq!(s.success, vec![1.0 / 3.0, 2.0 / 3.0, 1.0]);
        assert_eq!(s.mean[0], 12.0);
        assert_eq!(s.mean[1], 11.0);
        assert!((s.hi[2] - s.mean[2] - (8.0f64 / 3.0).sqrt()).abs() < 1e-12);
        let p =
            ConvergenceSeries::from_trials("rrt", [0, 0, 0], &its, &trials, Band::Percentile10To90)
                .unwrap();
        assert!((p.lo[2] - 6.4).abs() < 1e-12 && (p.hi[2] - 9.6).abs() < 1e-12);
        assert!(
            ConvergenceSeries::from_trials("x", [0; 3], &its, &[vec![None]], Band::StdDev).is_err()
        );
        assert!(ConvergenceSeries::from_trials("x", [0; 3], &its, &[], Band::StdDev).is_err());
    }

    #[test]
    fn cortex_colouring_takes_nearest_entry_within_radius() {
        let m = mesh::sphere(Vec3::ZERO, 10.0, 32);
        let entries = [DVec3::new(0.0, 0.0, 10.0), DVec3::new(10.0, 0.0, 0.0)];
        let out = color_cortex(&m, &entries, &[[255, 0, 0], [0, 0, 255]], 3.0).unwrap();
        for (p, c) in out.positions.iter().zip(&out.colors) {
            let d0 = p.distance(entries[0].as_vec3());
            let d1 = p.distance(entries[1].as_vec3());
            let want = if d0.min(d1) > 3.0 {
                rgba_f32(CORTEX_NEUTRAL, 1.0)
            } else if d0 < d1 {
                rgba_f32([255, 0, 0], 1.0)
            } else {
                rgba_f32([0, 0, 255], 1.0)
            };
            assert_eq!(*c, want, "vertex {p}");
        }
        assert!(color_cortex(&m, &entries, &[[0; 3]], 3.0).is_err());
    }

    #[test]
    fn save_png_is_atomic_and_readable() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/fig.png");
        let img = RgbaImage::from_pixel(7, 5, Rgba([1, 2, 3, 255]));
        save_png(&path, &img).unwrap();
        let back = image::open(&path).unwrap().to_rgba8();
        assert_eq!(back, img);
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap()).unwrap().collect();
        assert_eq!(names.len(), 1, "temporary file left behind");
    }
}
