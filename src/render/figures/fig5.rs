//! Fig. 5: obstacles, target and the paths of one entry in 3D, with frontal and lateral
//! projections over the background, laid out to fill the canvas.
#[allow(unused_imports)]
use super::*;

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
                crate::render::text::blend(img, ox as i64 + xx, oy as i64 + yy, ob.color, a);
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
    let brain = crate::render::smooth::smooth_surface(data.brain, grid, 1, 6)?;
    scene.add(brain.with_color(rgba_f32([180, 180, 190], 1.0)), 0.12);
    for ob in &data.obstacles {
        let m = crate::render::smooth::smooth_surface(ob.mask, grid, 1, 2)?;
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
