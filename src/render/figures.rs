//! The paper's figures (D11) painted from plain data: Fig. 7 entry maps on the cortex,
//! Fig. 8 curved-vs-straight feasibility, Fig. 5 obstacles and paths in 3D with
//! projections, Fig. 6 convergence curves; and [`save_png`] (atomic write).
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
use super::text::{draw_text, text_size, Align, FONT_BYTES};
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::volume::{FloatVolume, Grid};

const WHITE: Rgba<u8> = Rgba([255, 255, 255, 255]);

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

/// One Fig. 7 panel: a scalar per entry point shown on the cortex surface.
#[derive(Clone, Debug)]
pub struct EntryMap<'a> {
    /// Cortex surface (e.g. [`mesh::surface_nets`] of the brain mask, smoothed);
    /// its own colours are ignored.
    pub cortex: &'a Mesh,
    /// Entry positions in mm.
    pub entries: &'a [DVec3],
    /// One value per entry; `None` means no feasible path (drawn grey).
    pub values: &'a [Option<f64>],
    /// Panel title, e.g. "Minimum distance to vessels".
    pub title: String,
    /// Colour-bar label: quantity and unit, e.g. "distance (mm)".
    pub label: String,
    /// Colour range; `None` fits the finite values.
    pub range: Option<(f64, f64)>,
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
    // Uniform buckets of side `radius_mm` over the entries.
    let pts: Vec<Vec3> = entries.iter().map(|p| p.as_vec3()).collect();
    let lo = pts
        .iter()
        .fold(Vec3::splat(f32::INFINITY), |a, p| a.min(*p));
    let hi = pts
        .iter()
        .fold(Vec3::splat(f32::NEG_INFINITY), |a, p| a.max(*p));
    let cell = radius_mm;
    let dims = ((hi - lo) / cell).floor().as_ivec3() + 1;
    if dims.min_element() <= 0 || (dims.x as i64 * dims.y as i64 * dims.z as i64) > 50_000_000 {
        return Err(Error::Input(
            "entry positions are not finite or too spread out".into(),
        ));
    }
    let key = |c: glam::IVec3| (c.x + dims.x * (c.y + dims.y * c.z)) as usize;
    let mut start = vec![0u32; (dims.x * dims.y * dims.z) as usize + 1];
    let cell_of = |p: Vec3| ((p - lo) / cell).floor().as_ivec3();
    for p in &pts {
        start[key(cell_of(*p)) + 1] += 1;
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    let mut fill = start.clone();
    let mut items = vec![0u32; pts.len()];
    for (i, p) in pts.iter().enumerate() {
        let k = key(cell_of(*p));
        items[fill[k] as usize] = i as u32;
        fill[k] += 1;
    }
    let r2 = radius_mm * radius_mm;
    for (v, color) in out.positions.iter().zip(out.colors.iter_mut()) {
        let c = cell_of(*v);
        let mut best = (r2, usize::MAX);
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let n = c + glam::IVec3::new(dx, dy, dz);
                    if n.min_element() < 0 || n.x >= dims.x || n.y >= dims.y || n.z >= dims.z {
                        continue;
                    }
                    let k = key(n);
                    for &e in &items[start[k] as usize..start[k + 1] as usize] {
                        let d2 = pts[e as usize].distance_squared(*v);
                        if d2 <= best.0 {
                            best = (d2, e as usize);
                        }
                    }
                }
            }
        }
        if best.1 != usize::MAX {
            *color = rgba_f32(colors[best.1], 1.0);
        }
    }
    Ok(out)
}

fn font_px(height: u32) -> f32 {
    (height as f32 * 0.028).clamp(12.0, 48.0)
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

/// A Fig. 7 panel with the placement of its views (for tests and overlays).
pub fn entry_map_panel_views(
    ctx: &GpuContext,
    renderer: &Renderer,
    data: &EntryMap,
    opts: &CortexFigureOptions,
) -> Result<(RgbaImage, Vec<PlacedView>)> {
    if data.entries.len() != data.values.len() {
        return Err(Error::Input(format!(
            "{}: {} entries but {} values",
            data.title,
            data.entries.len(),
            data.values.len()
        )));
    }
    let bounds = data
        .cortex
        .bounds()
        .ok_or_else(|| Error::Input(format!("{}: empty cortex mesh", data.title)))?;
    let map = match data.range {
        Some((lo, hi)) => ScalarMap::new(lo, hi),
        None => ScalarMap::fit(data.values),
    };
    let colors: Vec<[u8; 3]> = data.values.iter().map(|v| map.color(*v)).collect();
    let colored = color_cortex(data.cortex, data.entries, &colors, opts.patch_radius_mm)?;
    let mut scene = Scene::default();
    scene.add(colored, 1.0);

    let (w, h) = (opts.width.max(200), opts.height.max(150));
    let fpx = font_px(h);
    let mut img = RgbaImage::from_pixel(w, h, WHITE);
    let title_px = fpx * 1.35;
    let top = (title_px * 1.6 + fpx * 1.4) as u32;
    let bottom = (fpx * 6.6) as u32;
    let view_h = h.saturating_sub(top + bottom).max(10);
    let view_w = w / 2;
    let views = [
        (opts.views[0], [0, top, view_w, view_h]),
        (opts.views[1], [view_w, top, w - view_w, view_h]),
    ];
    let placed = render_views(ctx, renderer, &mut img, &scene, bounds, &views)?;
    let feasible = data
        .values
        .iter()
        .filter(|v| v.is_some_and(f64::is_finite))
        .count();
    draw_text(
        &mut img,
        &data.title,
        w as f32 / 2.0,
        title_px * 0.35,
        title_px,
        INK,
        Align::Center,
    );
    for (i, pv) in placed.iter().enumerate() {
        draw_text(
            &mut img,
            view_name(opts.views[i]),
            (pv.x + pv.width / 2) as f32,
            title_px * 1.6,
            fpx,
            [70, 70, 70],
            Align::Center,
        );
    }
    let note = format!(
        "{} entries, {} with a feasible path ({:.1} %)",
        data.entries.len(),
        feasible,
        100.0 * feasible as f64 / data.entries.len().max(1) as f64
    );
    let bar_w = (w as f32 * 0.45) as i64;
    let bar_x = (w as i64 - bar_w) / 2 - (fpx * 4.0) as i64;
    let bar_y = (h - bottom) as i64 + (fpx * 0.6) as i64;
    colorbar(
        &mut img,
        bar_x,
        bar_y,
        bar_w,
        (fpx * 1.1) as i64,
        &map,
        &data.label,
        fpx,
        true,
    );
    draw_text(
        &mut img,
        &note,
        w as f32 / 2.0,
        h as f32 - fpx * 1.25,
        fpx * 0.85,
        [70, 70, 70],
        Align::Center,
    );
    Ok((img, placed))
}

/// One Fig. 7 panel: the cortex from two views, coloured at the entries by value,
/// with title and colour bar.
pub fn entry_map_panel(
    ctx: &GpuContext,
    renderer: &Renderer,
    data: &EntryMap,
    opts: &CortexFigureOptions,
) -> Result<RgbaImage> {
    entry_map_panel_views(ctx, renderer, data, opts).map(|(img, _)| img)
}

/// Fig. 7: the panels (usually four: feasibility / sulcal depth, distance to vessels,
/// distance to ventricles, total cost) in a 2 × 2 grid with letters a–d.
pub fn fig7(
    ctx: &GpuContext,
    renderer: &Renderer,
    panels: &[EntryMap],
    opts: &CortexFigureOptions,
) -> Result<RgbaImage> {
    let imgs = panels
        .iter()
        .map(|p| entry_map_panel(ctx, renderer, p, opts))
        .collect::<Result<Vec<_>>>()?;
    Ok(compose_grid(&imgs, 2, (opts.height / 60).max(4), true))
}

/// Fig. 8 data: which entries have a feasible curved path and which a straight one.
#[derive(Clone, Debug)]
pub struct FeasibilityComparison<'a> {
    pub cortex: &'a Mesh,
    pub entries: &'a [DVec3],
    pub curved: &'a [bool],
    pub straight: &'a [bool],
    /// Overall title, e.g. "Feasible entry points, left STN".
    pub title: String,
}

/// Colour of feasible entries in Fig. 8.
pub const FEASIBLE_COLOR: [u8; 3] = [0x35, 0xb7, 0x79];

/// Fig. 8 with the placement of its views: curved (left half) vs straight (right
/// half), each from two views stacked, with counts and percentages in the titles.
pub fn fig8_views(
    ctx: &GpuContext,
    renderer: &Renderer,
    data: &FeasibilityComparison,
    opts: &CortexFigureOptions,
) -> Result<(RgbaImage, Vec<PlacedView>)> {
    let n = data.entries.len();
    if data.curved.len() != n || data.straight.len() != n {
        return Err(Error::Input(format!(
            "{}: {n} entries but {} curved and {} straight flags",
            data.title,
            data.curved.len(),
            data.straight.len()
        )));
    }
    let bounds = data
        .cortex
        .bounds()
        .ok_or_else(|| Error::Input(format!("{}: empty cortex mesh", data.title)))?;
    let (w, h) = (opts.width.max(200), opts.height.max(150));
    let fpx = font_px(h);
    let title_px = fpx * 1.35;
    let mut img = RgbaImage::from_pixel(w, h, WHITE);
    let top = (title_px * 1.6 + fpx * 1.6) as u32;
    let bottom = (fpx * 2.6) as u32;
    let half = w / 2;
    let view_h = (h.saturating_sub(top + bottom) / 2).max(10);
    draw_text(
        &mut img,
        &data.title,
        w as f32 / 2.0,
        title_px * 0.35,
        title_px,
        INK,
        Align::Center,
    );
    let mut placed = Vec::new();
    for (col, (flags, what)) in [
        (data.curved, "Curved paths"),
        (data.straight, "Straight paths"),
    ]
    .into_iter()
    .enumerate()
    {
        let colors: Vec<[u8; 3]> = flags
            .iter()
            .map(|&f| if f { FEASIBLE_COLOR } else { NO_PATH_GREY })
            .collect();
        let mut scene = Scene::default();
        scene.add(
            color_cortex(data.cortex, data.entries, &colors, opts.patch_radius_mm)?,
            1.0,
        );
        let x0 = col as u32 * half;
        let cw = if col == 0 { half } else { w - half };
        let views = [
            (opts.views[0], [x0, top, cw, view_h]),
            (opts.views[1], [x0, top + view_h, cw, view_h]),
        ];
        placed.extend(render_views(
            ctx, renderer, &mut img, &scene, bounds, &views,
        )?);
        let k = flags.iter().filter(|&&f| f).count();
        let sub = format!(
            "{what}: {k} of {n} entries feasible ({:.1} %)",
            100.0 * k as f64 / n.max(1) as f64
        );
        draw_text(
            &mut img,
            &sub,
            (x0 + cw / 2) as f32,
            title_px * 1.6,
            fpx,
            INK,
            Align::Center,
        );
    }
    fill_rect(
        &mut img,
        half as i64,
        top as i64,
        1,
        (2 * view_h) as i64,
        [200, 200, 200],
    );
    // Legend: two swatches centred under the views.
    let items = [
        ("feasible entry", FEASIBLE_COLOR),
        ("no feasible path", NO_PATH_GREY),
    ];
    let total: f32 = items
        .iter()
        .map(|(t, _)| text_size(t, fpx).0 + fpx * 3.0)
        .sum();
    let mut x = (w as f32 - total) / 2.0;
    let y = h as f32 - bottom as f32 + fpx * 0.6;
    for (t, c) in items {
        fill_rect(&mut img, x as i64, y as i64, fpx as i64, fpx as i64, c);
        annotate::stroke_rect(
            &mut img,
            x as i64 - 1,
            y as i64 - 1,
            fpx as i64 + 2,
            fpx as i64 + 2,
            INK,
        );
        draw_text(
            &mut img,
            t,
            x + fpx * 1.4,
            y - fpx * 0.1,
            fpx,
            INK,
            Align::Left,
        );
        x += text_size(t, fpx).0 + fpx * 3.0;
    }
    Ok((img, placed))
}

/// Fig. 8: entries feasible with curved paths vs with straight paths.
pub fn fig8(
    ctx: &GpuContext,
    renderer: &Renderer,
    data: &FeasibilityComparison,
    opts: &CortexFigureOptions,
) -> Result<RgbaImage> {
    fig8_views(ctx, renderer, data, opts).map(|(img, _)| img)
}

/// An obstacle for Fig. 5: a mask on the figure's grid, drawn semi-transparent.
#[derive(Clone, Debug)]
pub struct Fig5Obstacle<'a> {
    pub name: String,
    /// One flag per voxel of [`Fig5Data::grid`].
    pub mask: &'a [bool],
    pub color: [u8; 3],
    /// Opacity in the 3D view (e.g. 0.45).
    pub opacity: f32,
}

/// A path for Fig. 5: a polyline in mm from entry to target.
#[derive(Clone, Debug)]
pub struct Fig5Path {
    pub name: String,
    pub points: Vec<DVec3>,
    pub color: [u8; 3],
}

/// Fig. 5 data.
#[derive(Clone, Debug)]
pub struct Fig5Data<'a> {
    pub grid: &'a Grid,
    /// Brain mask (label ≠ 0) on `grid`: a very transparent outline in 3D and the
    /// background of the projections when `background` is `None`.
    pub brain: &'a [bool],
    pub obstacles: Vec<Fig5Obstacle<'a>>,
    pub target: DVec3,
    pub paths: Vec<Fig5Path>,
    /// Background for the projections (e.g. the T1), mean-intensity projected.
    pub background: Option<&'a FloatVolume>,
    pub title: String,
    /// Figure size (default 1800 × 800 via [`Fig5Data::DEFAULT_SIZE`]).
    pub width: u32,
    pub height: u32,
}

impl Fig5Data<'_> {
    pub const DEFAULT_SIZE: (u32, u32) = (1800, 800);
}

/// An orthographic projection of the grid along one world axis onto (u, v) bins.
struct Projector {
    u: DVec3,
    v: DVec3,
    lo: [f64; 2],
    bin: f64,
    dims: [usize; 2],
}

impl Projector {
    fn new(grid: &Grid, u: DVec3, v: DVec3) -> Self {
        let [nx, ny, nz] = grid.dims;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for c in 0..8 {
            let ijk = [
                if c & 1 == 0 { 0 } else { nx - 1 },
                if c & 2 == 0 { 0 } else { ny - 1 },
                if c & 4 == 0 { 0 } else { nz - 1 },
            ];
            let p = grid.world(ijk);
            for (a, axis) in [u, v].iter().enumerate() {
                lo[a] = lo[a].min(p.dot(*axis));
                hi[a] = hi[a].max(p.dot(*axis));
            }
        }
        let s = grid.spacing();
        let bin = s.x.min(s.y).min(s.z).max(1e-6);
        let dims = [
            ((hi[0] - lo[0]) / bin) as usize + 1,
            ((hi[1] - lo[1]) / bin) as usize + 1,
        ];
        Projector {
            u,
            v,
            lo,
            bin,
            dims,
        }
    }

    /// Bin (column, row from the top) of world point p, as floats.
    fn bin_of(&self, p: DVec3) -> [f64; 2] {
        let du = (p.dot(self.u) - self.lo[0]) / self.bin;
        let dv = (p.dot(self.v) - self.lo[1]) / self.bin;
        [du, self.dims[1] as f64 - 1.0 - dv]
    }

    /// Mean along the rays of `value(voxel)` over voxels where `keep` holds, and the
    /// fraction of rays covered by `keep` (both per bin, row-major from the top).
    fn project(
        &self,
        grid: &Grid,
        value: impl Fn(usize) -> f32,
        keep: impl Fn(usize) -> bool,
    ) -> (Vec<f32>, Vec<f32>) {
        let n = self.dims[0] * self.dims[1];
        let (mut sum, mut hit, mut all) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
        for idx in 0..grid.len() {
            let b = self.bin_of(grid.world(grid.ijk(idx)));
            let (c, r) = (b[0].round() as isize, b[1].round() as isize);
            if c < 0 || r < 0 || c as usize >= self.dims[0] || r as usize >= self.dims[1] {
                continue;
            }
            let k = r as usize * self.dims[0] + c as usize;
            all[k] += 1.0;
            if keep(idx) {
                sum[k] += value(idx);
                hit[k] += 1.0;
            }
        }
        let mean = sum
            .iter()
            .zip(&all)
            .map(|(s, a)| if *a > 0.0 { s / a } else { 0.0 })
            .collect();
        let any = hit
            .iter()
            .map(|h| if *h > 0.0 { 1.0 } else { 0.0 })
            .collect();
        (mean, any)
    }
}

/// Resizes a single-channel float map (row-major `dims`, values in [0, 1], which the
/// resampler clamps to) to `w` × `h` bilinearly.
fn resize_map(map: &[f32], dims: [usize; 2], w: u32, h: u32) -> Vec<f32> {
    let img = image::ImageBuffer::<image::Luma<f32>, Vec<f32>>::from_raw(
        dims[0] as u32,
        dims[1] as u32,
        map.to_vec(),
    )
    .unwrap_or_else(|| image::ImageBuffer::new(1, 1));
    imageops::resize(&img, w, h, imageops::FilterType::Triangle).into_raw()
}

/// Draws one projection panel of Fig. 5 into `img` at the rectangle.
fn projection_panel(
    img: &mut RgbaImage,
    data: &Fig5Data,
    u: DVec3,
    v: DVec3,
    rect: [u32; 4],
    labels: [&str; 4],
    fpx: f32,
) {
    let [x0, y0, rw, rh] = rect;
    let proj = Projector::new(data.grid, u, v);
    let (bg, _) = match data.background {
        Some(vol) if vol.grid.dims == data.grid.dims => {
            proj.project(data.grid, |i| vol.data[i], |_| true)
        }
        _ => proj.project(data.grid, |i| f32::from(u8::from(data.brain[i])), |_| true),
    };
    let max = bg.iter().cloned().fold(0.0f32, f32::max).max(1e-12);
    let bg: Vec<f32> = bg.iter().map(|v| v / max).collect();
    // Fit the bins into the rectangle with equal scale on both axes.
    let scale = (rw as f64 / proj.dims[0] as f64).min(rh as f64 / proj.dims[1] as f64);
    let (pw, ph) = (
        (proj.dims[0] as f64 * scale) as u32,
        (proj.dims[1] as f64 * scale) as u32,
    );
    let (ox, oy) = (x0 + (rw - pw) / 2, y0 + (rh - ph) / 2);
    let big = resize_map(&bg, proj.dims, pw, ph);
    for yy in 0..ph {
        for xx in 0..pw {
            let g = big[(yy * pw + xx) as usize].clamp(0.0, 1.0);
            let c = (20.0 + 215.0 * g) as u8;
            img.put_pixel(ox + xx, oy + yy, Rgba([c, c, c, 255]));
        }
    }
    // Obstacle regions: tinted and outlined.
    for ob in &data.obstacles {
        if ob.mask.len() != data.grid.len() {
            continue;
        }
        let (_, any) = proj.project(data.grid, |_| 0.0, |i| ob.mask[i]);
        let cover = resize_map(&any, proj.dims, pw, ph);
        let inside = |xx: i64, yy: i64| {
            xx >= 0
                && yy >= 0
                && xx < pw as i64
                && yy < ph as i64
                && cover[(yy as u32 * pw + xx as u32) as usize] >= 0.5
        };
        for yy in 0..ph as i64 {
            for xx in 0..pw as i64 {
                if !inside(xx, yy) {
                    continue;
                }
                let edge = !inside(xx - 1, yy)
                    || !inside(xx + 1, yy)
                    || !inside(xx, yy - 1)
                    || !inside(xx, yy + 1);
                let a = if edge { 1.0 } else { 0.12 };
                super::text::blend(img, ox as i64 + xx, oy as i64 + yy, ob.color, a);
            }
        }
    }
    let to_px = |p: DVec3| {
        let b = proj.bin_of(p);
        [
            ox as f32 + ((b[0] + 0.5) * scale) as f32,
            oy as f32 + ((b[1] + 0.5) * scale) as f32,
        ]
    };
    for path in &data.paths {
        let pts: Vec<[f32; 2]> = path.points.iter().map(|p| to_px(*p)).collect();
        annotate::draw_polyline(img, &pts, (fpx * 0.22).max(2.0), path.color);
        if let Some(first) = pts.first() {
            fill_disc(img, first[0], first[1], fpx * 0.25, path.color);
        }
    }
    let t = to_px(data.target);
    fill_disc(img, t[0], t[1], fpx * 0.4, [255, 255, 255]);
    fill_disc(img, t[0], t[1], fpx * 0.28, [230, 30, 30]);
    // Orientation letters: left, right, top, bottom.
    let lc = [250, 250, 250];
    draw_text(
        img,
        labels[0],
        ox as f32 + fpx * 0.3,
        (oy + ph / 2) as f32 - fpx * 0.6,
        fpx,
        lc,
        Align::Left,
    );
    draw_text(
        img,
        labels[1],
        (ox + pw) as f32 - fpx * 0.3,
        (oy + ph / 2) as f32 - fpx * 0.6,
        fpx,
        lc,
        Align::Right,
    );
    draw_text(
        img,
        labels[2],
        (ox + pw / 2) as f32,
        oy as f32 + fpx * 0.2,
        fpx,
        lc,
        Align::Center,
    );
    draw_text(
        img,
        labels[3],
        (ox + pw / 2) as f32,
        (oy + ph) as f32 - fpx * 1.3,
        fpx,
        lc,
        Align::Center,
    );
    // A 20 mm scale bar in the bottom-left corner.
    let bar = (20.0 / proj.bin * scale) as f32;
    let (bx, by) = (ox as f32 + fpx * 0.6, (oy + ph) as f32 - fpx * 0.8);
    annotate::draw_line(img, [bx, by], [bx + bar, by], 3.0, lc);
    draw_text(
        img,
        "20 mm",
        bx + bar + fpx * 0.3,
        by - fpx * 0.6,
        fpx * 0.9,
        lc,
        Align::Left,
    );
}

/// Fig. 5: obstacles (semi-transparent), target, brain outline and paths in 3D, plus
/// frontal and lateral projections over the background with the obstacles' outlines
/// and the paths on top, with a legend.
pub fn fig5(ctx: &GpuContext, renderer: &Renderer, data: &Fig5Data) -> Result<RgbaImage> {
    let grid = data.grid;
    if data.brain.len() != grid.len() {
        return Err(Error::Input(
            "fig5: brain mask does not match the grid".into(),
        ));
    }
    for ob in &data.obstacles {
        if ob.mask.len() != grid.len() {
            return Err(Error::Input(format!(
                "fig5: mask of {} does not match the grid",
                ob.name
            )));
        }
    }
    let (w, h) = (data.width.max(400), data.height.max(200));
    let fpx = font_px(h) * 0.9;
    let title_px = fpx * 1.4;
    let mut img = RgbaImage::from_pixel(w, h, WHITE);
    draw_text(
        &mut img,
        &data.title,
        w as f32 / 2.0,
        title_px * 0.3,
        title_px,
        INK,
        Align::Center,
    );

    let mut scene = Scene::default();
    let brain = super::smooth::smooth_surface(data.brain, grid, 1, 6)?;
    scene.add(brain.with_color(rgba_f32([180, 180, 190], 1.0)), 0.12);
    for ob in &data.obstacles {
        let m = super::smooth::smooth_surface(ob.mask, grid, 1, 2)?;
        scene.add(
            m.with_color(rgba_f32(ob.color, 1.0)),
            ob.opacity.clamp(0.05, 1.0),
        );
    }
    let tube_r = (grid.spacing().min_element() as f32 * 0.45).max(0.5);
    for p in &data.paths {
        let pts: Vec<Vec3> = p.points.iter().map(|q| q.as_vec3()).collect();
        scene.add(
            mesh::tube(&pts, tube_r, 10).with_color(rgba_f32(p.color, 1.0)),
            1.0,
        );
        if let Some(first) = pts.first() {
            scene.add(
                mesh::sphere(*first, tube_r * 2.0, 16).with_color(rgba_f32(p.color, 1.0)),
                1.0,
            );
        }
    }
    scene.add(
        mesh::sphere(data.target.as_vec3(), tube_r * 3.0, 20)
            .with_color(rgba_f32([230, 30, 30], 1.0)),
        1.0,
    );
    let bounds = scene
        .bounds()
        .ok_or_else(|| Error::Input("fig5: nothing to draw".into()))?;

    let view = View::Orbit {
        azimuth_deg: -50.0,
        elevation_deg: 25.0,
    };
    // Aspect (width / height) of each panel's content: the framed scene box as the
    // camera sees it, and the two projections' bin grids.
    let aspect3 = {
        let cam = Camera::framing(view, Projection::Orthographic, bounds.0, bounds.1, 1.0, 0.0);
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for c in 0..8 {
            let p = Vec3::new(
                if c & 1 == 0 { bounds.0.x } else { bounds.1.x },
                if c & 2 == 0 { bounds.0.y } else { bounds.1.y },
                if c & 4 == 0 { bounds.0.z } else { bounds.1.z },
            );
            if let Some(q) = cam.project(p, 1000, 1000) {
                lo = lo.min(q);
                hi = hi.max(q);
            }
        }
        ((hi.x - lo.x) / (hi.y - lo.y).max(1.0)).clamp(0.2, 5.0)
    };
    let frontal_axes = (-DVec3::X, DVec3::Z);
    let lateral_axes = (-DVec3::Y, DVec3::Z);
    let aspect_of = |(u, v): (DVec3, DVec3)| {
        let d = Projector::new(grid, u, v).dims;
        d[0] as f32 / d[1].max(1) as f32
    };
    let aspects = [aspect3, aspect_of(frontal_axes), aspect_of(lateral_axes)];
    let top = (title_px * 1.5) as u32;
    // Legend across the bottom: paths, obstacles, target.
    let mut items: Vec<(String, [u8; 3])> = data
        .paths
        .iter()
        .map(|p| (p.name.clone(), p.color))
        .collect();
    items.extend(data.obstacles.iter().map(|o| (o.name.clone(), o.color)));
    items.push(("target".into(), [230, 30, 30]));
    let widths: Vec<f32> = items
        .iter()
        .map(|it| legend_width(std::slice::from_ref(it), fpx) + fpx * 1.5)
        .collect();
    // Greedy rows no wider than the figure, each centred; as many rows as needed.
    let max_w = w as f32 - 2.0 * fpx;
    let mut rows: Vec<Vec<usize>> = vec![Vec::new()];
    let mut row_w = 0.0;
    for (i, wd) in widths.iter().enumerate() {
        if row_w + wd > max_w && !rows.last().is_some_and(Vec::is_empty) {
            rows.push(Vec::new());
            row_w = 0.0;
        }
        rows.last_mut().expect("a row").push(i);
        row_w += wd;
    }
    let line_h = (fpx * 1.5) as i64;
    let bottom = (fpx * 0.9) as u32 + rows.len() as u32 * line_h as u32;
    let area = [0, top, w, h.saturating_sub(top + bottom).max(30)];
    let sub_h = (fpx * 1.5) as u32;
    let rects = fig5_layout(area, aspects, sub_h, (fpx * 0.5) as u32);
    let [r3, rf, rl] = rects;
    render_views(ctx, renderer, &mut img, &scene, bounds, &[(view, r3)])?;
    projection_panel(
        &mut img,
        data,
        frontal_axes.0,
        frontal_axes.1,
        rf,
        ["R", "L", "S", "I"],
        fpx,
    );
    projection_panel(
        &mut img,
        data,
        lateral_axes.0,
        lateral_axes.1,
        rl,
        ["A", "P", "S", "I"],
        fpx,
    );
    for (r, label) in rects.iter().zip([
        "3D view (front left, above)",
        "Frontal projection",
        "Lateral projection (from the left)",
    ]) {
        draw_text(
            &mut img,
            label,
            (r[0] + r[2] / 2) as f32,
            r[1] as f32 - sub_h as f32 + fpx * 0.15,
            fpx,
            [70, 70, 70],
            Align::Center,
        );
    }

    let y0 = (h - bottom) as i64 + (fpx * 0.4) as i64;
    for (r, row) in rows.iter().enumerate() {
        let total: f32 = row.iter().map(|&i| widths[i]).sum();
        let mut x = ((w as f32 - total) / 2.0).max(0.0);
        for &i in row {
            legend(
                &mut img,
                x as i64,
                y0 + r as i64 * line_h,
                std::slice::from_ref(&items[i]),
                fpx,
            );
            x += widths[i];
        }
    }
    Ok(img)
}

/// Places Fig. 5's three panels (3D view, frontal and lateral projection, with content
/// aspects `aspects`, width / height) in `area` = [x, y, w, h]: as a row, the 3D view
/// above the two projections, or the 3D view left of them stacked, with the split
/// that covers the most of the canvas with content (the 3D view counting 1.5×). Each
/// rectangle leaves `sub_h` pixels above it for its subtitle and `gap` between panels.
fn fig5_layout(area: [u32; 4], aspects: [f32; 3], sub_h: u32, gap: u32) -> [[u32; 4]; 3] {
    let [x0, y0, w, h] = area.map(|v| v as f32);
    let (s, g) = (sub_h as f32, gap as f32);
    // Content area of aspect `a` fitted into a panel whose rectangle is w × h (subtitle
    // included).
    let fit = |rw: f32, rh: f32, a: f32| {
        let rh = (rh - s).max(1.0);
        let cw = rw.min(rh * a);
        cw * (cw / a)
    };
    let mut best = (f32::NEG_INFINITY, [[0.0f32; 4]; 3]);
    let mut consider = |r: [[f32; 4]; 3]| {
        let score = 1.5 * fit(r[0][2], r[0][3], aspects[0])
            + fit(r[1][2], r[1][3], aspects[1])
            + fit(r[2][2], r[2][3], aspects[2]);
        if score > best.0 {
            best = (score, r);
        }
    };
    for step in 0..=16 {
        let f = 0.25 + 0.03 * step as f32;
        // Row: 3D | frontal | lateral.
        let w3 = w * f;
        let wp = (w - w3 - 2.0 * g) / 2.0;
        consider([
            [x0, y0, w3, h],
            [x0 + w3 + g, y0, wp, h],
            [x0 + w3 + wp + 2.0 * g, y0, wp, h],
        ]);
        // 3D above, the projections side by side below.
        let h3 = h * f;
        let hp = h - h3 - g;
        let wp = (w - g) / 2.0;
        consider([
            [x0, y0, w, h3],
            [x0, y0 + h3 + g, wp, hp],
            [x0 + wp + g, y0 + h3 + g, wp, hp],
        ]);
        // 3D left, the projections stacked on the right.
        let wr = w - w3 - g;
        let hp = (h - g) / 2.0;
        consider([
            [x0, y0, w3, h],
            [x0 + w3 + g, y0, wr, hp],
            [x0 + w3 + g, y0 + hp + g, wr, hp],
        ]);
    }
    best.1.map(|[x, y, rw, rh]| {
        [
            x.max(0.0) as u32,
            (y + s) as u32,
            rw.max(1.0) as u32,
            (rh - s).max(1.0) as u32,
        ]
    })
}

/// How the spread band of Fig. 6 is computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Band {
    /// Mean ± one standard deviation.
    StdDev,
    /// 10th to 90th percentile.
    Percentile10To90,
}

/// One planner's convergence over many trials (Fig. 6).
#[derive(Clone, Debug, PartialEq)]
pub struct ConvergenceSeries {
    pub name: String,
    pub color: [u8; 3],
    /// Iteration counts (x axis).
    pub iterations: Vec<f64>,
    /// Mean best cost over the trials that have a path (NaN where none has).
    pub mean: Vec<f64>,
    /// Lower and upper edge of the spread band.
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// Fraction of trials with a path, in [0, 1].
    pub success: Vec<f64>,
    /// What `lo` and `hi` are (named in the legend).
    pub band: Band,
}

impl ConvergenceSeries {
    /// Statistics from `trials[t][i]`: the best cost of trial `t` after
    /// `iterations[i]`, `None` while it has no path.
    pub fn from_trials(
        name: &str,
        color: [u8; 3],
        iterations: &[f64],
        trials: &[Vec<Option<f64>>],
        band: Band,
    ) -> Result<Self> {
        if trials.is_empty() {
            return Err(Error::Input(format!("{name}: no trials")));
        }
        if let Some(t) = trials.iter().find(|t| t.len() != iterations.len()) {
            return Err(Error::Input(format!(
                "{name}: a trial has {} values for {} iterations",
                t.len(),
                iterations.len()
            )));
        }
        let mut s = ConvergenceSeries {
            name: name.to_string(),
            color,
            iterations: iterations.to_vec(),
            mean: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            success: Vec::new(),
            band,
        };
        for i in 0..iterations.len() {
            let mut v: Vec<f64> = trials
                .iter()
                .filter_map(|t| t[i])
                .filter(|c| c.is_finite())
                .collect();
            s.success.push(v.len() as f64 / trials.len() as f64);
            if v.is_empty() {
                s.mean.push(f64::NAN);
                s.lo.push(f64::NAN);
                s.hi.push(f64::NAN);
                continue;
            }
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            s.mean.push(mean);
            match band {
                Band::StdDev => {
                    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
                    s.lo.push(mean - sd);
                    s.hi.push(mean + sd);
                }
                Band::Percentile10To90 => {
                    v.sort_by(f64::total_cmp);
                    let q = |f: f64| {
                        let x = f * (v.len() - 1) as f64;
                        let (a, b) = (x.floor() as usize, x.ceil() as usize);
                        v[a] + (v[b] - v[a]) * (x - a as f64)
                    };
                    s.lo.push(q(0.1));
                    s.hi.push(q(0.9));
                }
            }
        }
        Ok(s)
    }
}

fn register_plot_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // Fails only for a malformed font, which the text tests would catch.
        let _ = plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            FONT_BYTES,
        );
    });
}

/// Fig. 6: mean best cost with its spread band (top) and success rate (bottom)
/// against iterations, one curve per series; `cost_label` names the cost and unit.
pub fn fig6(
    series: &[ConvergenceSeries],
    title: &str,
    cost_label: &str,
    width: u32,
    height: u32,
) -> Result<RgbaImage> {
    use plotters::prelude::*;
    if series.is_empty() {
        return Err(Error::Input("fig6: no series".into()));
    }
    let (w, h) = (width.max(300), height.max(300));
    register_plot_font();
    let fpx = font_px(h) as u32;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let plot_err = |e: &dyn std::fmt::Display| Error::Input(format!("fig6: plotting failed: {e}"));
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(&e))?;
        // The title is drawn afterwards with the shared text code; keep its band free.
        let title_h = (fpx as f32 * 2.6) as u32;
        let (_, body) = root.split_vertically(title_h);
        let body = body.margin(0, 0, 0, fpx * 2);
        let (upper, lower) = body.split_vertically(((h - title_h) as f32 * 0.56) as u32);
        let finite = |v: &f64| v.is_finite();
        let x_max = series
            .iter()
            .flat_map(|s| s.iterations.iter().copied())
            .filter(finite)
            .fold(1.0f64, f64::max);
        let x_min = series
            .iter()
            .flat_map(|s| s.iterations.iter().copied())
            .filter(finite)
            .fold(x_max, f64::min)
            .min(0.0);
        let (mut y_lo, mut y_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for s in series {
            for v in
                s.lo.iter()
                    .chain(&s.hi)
                    .chain(&s.mean)
                    .filter(|v| v.is_finite())
            {
                y_lo = y_lo.min(*v);
                y_hi = y_hi.max(*v);
            }
        }
        if !y_lo.is_finite() {
            (y_lo, y_hi) = (0.0, 1.0);
        }
        let pad = ((y_hi - y_lo) * 0.08).max(1e-6);
        let rgb = |c: [u8; 3]| RGBColor(c[0], c[1], c[2]);
        let label_font = ("sans-serif", fpx);
        let mut cost = ChartBuilder::on(&upper)
            .margin(fpx)
            .x_label_area_size(fpx * 3)
            .y_label_area_size(fpx * 5)
            .build_cartesian_2d(x_min..x_max, (y_lo - pad)..(y_hi + pad))
            .map_err(|e| plot_err(&e))?;
        cost.configure_mesh()
            .x_desc("iterations")
            .y_desc(cost_label)
            .x_label_formatter(&|v| trim_number(*v))
            .y_label_formatter(&|v| trim_number(*v))
            .label_style(label_font)
            .axis_desc_style(label_font)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| plot_err(&e))?;
        for s in series {
            let c = rgb(s.color);
            let pts = |v: &[f64]| -> Vec<(f64, f64)> {
                s.iterations
                    .iter()
                    .zip(v)
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .map(|(x, y)| (*x, *y))
                    .collect()
            };
            let mut band = pts(&s.hi);
            band.extend(pts(&s.lo).into_iter().rev());
            if band.len() >= 3 {
                cost.draw_series(std::iter::once(Polygon::new(band, c.mix(0.18))))
                    .map_err(|e| plot_err(&e))?;
            }
            cost.draw_series(LineSeries::new(pts(&s.mean), c.stroke_width(3)))
                .map_err(|e| plot_err(&e))?
                .label(format!(
                    "{}: mean, band {}",
                    s.name,
                    match s.band {
                        Band::StdDev => "±1 sd",
                        Band::Percentile10To90 => "10–90 %",
                    }
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3))
                });
        }
        cost.configure_series_labels()
            .label_font(label_font)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| plot_err(&e))?;
        let mut rate = ChartBuilder::on(&lower)
            .margin(fpx)
            .x_label_area_size(fpx * 3)
            .y_label_area_size(fpx * 5)
            .build_cartesian_2d(x_min..x_max, 0.0..105.0)
            .map_err(|e| plot_err(&e))?;
        rate.configure_mesh()
            .x_desc("iterations")
            .y_desc("success rate (%)")
            .x_label_formatter(&|v| trim_number(*v))
            .y_label_formatter(&|v| trim_number(*v))
            .label_style(label_font)
            .axis_desc_style(label_font)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| plot_err(&e))?;
        for s in series {
            let c = rgb(s.color);
            let pts: Vec<(f64, f64)> = s
                .iterations
                .iter()
                .zip(&s.success)
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|(x, y)| (*x, 100.0 * y))
                .collect();
            rate.draw_series(LineSeries::new(pts, c.stroke_width(3)))
                .map_err(|e| plot_err(&e))?
                .label(s.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3))
                });
        }
        rate.configure_series_labels()
            .label_font(label_font)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| plot_err(&e))?;
        root.present().map_err(|e| plot_err(&e))?;
    }
    let rgb = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| Error::Input("fig6: buffer size".into()))?;
    let mut img = image::DynamicImage::ImageRgb8(rgb).to_rgba8();
    let title_px = fpx as f32 * 1.35;
    draw_text(
        &mut img,
        title,
        w as f32 / 2.0,
        title_px * 0.45,
        title_px,
        INK,
        Align::Center,
    );
    Ok(img)
}

/// An axis number without trailing zeros (at most three decimals).
fn trim_number(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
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
