//! `curved_planar.png`: the path straightened. Two orthogonal longitudinal sections
//! that follow the arc: pixel (w, t) shows the point `p(t) + w·u(t)` (left) or
//! `p(t) + w·v(t)` (right), with `t` the depth along the path (down) and `w` the
//! lateral offset (across), in the path's rotation-minimising frame
//! ([`super::sections`]). The needle is the straight centre line, the r_c band the two
//! dashed lines beside it; the closest approach to each class is marked on the left.

use image::{Rgba, RgbaImage};

use super::sections::{
    paint_section, scale_bar, FramedPath, Sampler, NEEDLE_COLOR, RC_COLOR, TARGET_COLOR,
};
use crate::error::{Error, Result};
use crate::render::annotate::{draw_line, legend, legend_width, nice_ticks, INK};
use crate::render::text::{draw_text, text_size, Align};

/// The input of [`curved_planar`].
pub struct CurvedPlanarData<'a> {
    pub path: &'a FramedPath,
    pub sampler: &'a Sampler<'a>,
    /// Clearance radius r_c (mm).
    pub r_c: f64,
    /// Half the lateral width of each section (mm).
    pub half_width_mm: f64,
    /// Height of the sections (px).
    pub height_px: u32,
    /// Per class, (depth mm, distance mm) of the closest approach.
    pub closest: Vec<Option<(f64, f64)>>,
    pub title: String,
}

/// Draws the straightened view (module docs). Returns the image and, per section,
/// its top-left corner, size and mm per pixel.
pub fn curved_planar(d: &CurvedPlanarData) -> Result<(RgbaImage, Vec<[u32; 4]>, f64)> {
    if d.path.length <= 0.0 || d.height_px < 100 || !(d.half_width_mm > 0.0) {
        return Err(Error::Input(
            "curved planar view: empty path or too small".into(),
        ));
    }
    // The view runs on past the tip by a tenth of the path (at least 5 mm).
    let shown = d.path.length + (0.1 * d.path.length).max(5.0);
    let mm_per_px = shown / d.height_px as f64;
    let sw = (2.0 * d.half_width_mm / mm_per_px).round() as u32;
    let sh = d.height_px;
    let fpx = (sh as f32 * 0.022).clamp(13.0, 26.0);
    let title_px = fpx * 1.3;
    let head = (title_px * 2.5 + fpx * 1.6) as u32;
    let left = (fpx * 4.5) as u32;
    let gap = (fpx * 7.0) as u32;
    let legend_h = (fpx * 5.8) as u32;
    let w = left + 2 * sw + gap + (fpx * 7.0) as u32;
    let h = head + sh + legend_h + (fpx * 2.0) as u32;
    let mut img = RgbaImage::from_pixel(w, h, Rgba([255, 255, 255, 255]));
    draw_text(
        &mut img,
        &d.title,
        w as f32 / 2.0,
        title_px * 0.3,
        title_px,
        INK,
        Align::Center,
    );
    draw_text(
        &mut img,
        "depth down, lateral offset across (mm); needle = centre line; right ticks: closest approach",
        w as f32 / 2.0,
        title_px * 1.4,
        fpx,
        INK,
        Align::Center,
    );
    let mut rects = Vec::new();
    for (k, axis) in ["u", "v"].iter().enumerate() {
        let x0 = left + k as u32 * (sw + gap);
        let y0 = head;
        let half = sw as f64 / 2.0;
        paint_section(&mut img, x0, y0, sw, sh, d.sampler, |x, y| {
            let f = d.path.at((y as f64 + 0.5) * mm_per_px);
            let o = (x as f64 + 0.5 - half) * mm_per_px;
            f.point + if k == 0 { f.u } else { f.v } * o
        });
        draw_text(
            &mut img,
            &format!("section along {axis}"),
            x0 as f32 + sw as f32 / 2.0,
            y0 as f32 - fpx * 1.5,
            fpx,
            INK,
            Align::Center,
        );
        let cx = x0 as f32 + sw as f32 / 2.0;
        let rc = (d.r_c / mm_per_px) as f32;
        let tip = y0 as f32 + (d.path.length / mm_per_px) as f32;
        draw_line(&mut img, [cx, y0 as f32], [cx, tip], 3.0, [0, 0, 0]);
        draw_line(&mut img, [cx, y0 as f32], [cx, tip], 1.5, NEEDLE_COLOR);
        draw_line(
            &mut img,
            [x0 as f32, tip],
            [(x0 + sw) as f32, tip],
            1.0,
            [0, 0, 0],
        );
        draw_text(
            &mut img,
            "tip",
            x0 as f32 + 4.0,
            tip + 2.0,
            fpx * 0.8,
            [255, 255, 255],
            Align::Left,
        );
        // Lateral ticks below the section.
        for o in nice_ticks(-d.half_width_mm, d.half_width_mm, 6) {
            let x = cx + (o / mm_per_px) as f32;
            let yb = (y0 + sh) as f32;
            draw_line(&mut img, [x, yb], [x, yb + 8.0], 2.0, INK);
            let label = crate::render::plot::trim_number(o);
            let (tw, _) = text_size(&label, fpx * 0.8);
            draw_text(
                &mut img,
                &label,
                x - tw / 2.0,
                yb + 10.0,
                fpx * 0.8,
                INK,
                Align::Left,
            );
        }
        let dash = (fpx * 0.6) as u32;
        for side in [-1.0f32, 1.0] {
            let x = cx + side * rc;
            let mut y = y0;
            while (y as f32) < tip {
                let y1 = ((y + dash) as f32).min(tip) as u32;
                draw_line(&mut img, [x, y as f32], [x, y1 as f32], 2.0, RC_COLOR);
                y += 2 * dash;
            }
        }
        // Depth ticks on the left of each section.
        for t in nice_ticks(0.0, shown, 8)
            .into_iter()
            .filter(|t| *t <= shown)
        {
            let y = y0 as f32 + (t / mm_per_px) as f32;
            draw_line(&mut img, [x0 as f32 - 8.0, y], [x0 as f32, y], 2.0, INK);
            let label = crate::render::plot::trim_number(t);
            let (tw, _) = text_size(&label, fpx * 0.85);
            draw_text(
                &mut img,
                &label,
                x0 as f32 - 11.0 - tw,
                y - fpx * 0.5,
                fpx * 0.85,
                INK,
                Align::Left,
            );
        }
        // Closest approaches: a tick and label to the right of the section.
        let classes = d.sampler.classes();
        for (c, cl) in d.closest.iter().enumerate() {
            if let Some((depth, dist)) = cl {
                let y = y0 as f32 + (*depth / mm_per_px) as f32;
                let col = classes.get(c).map_or(INK, |e| e.1);
                let xr = (x0 + sw) as f32;
                draw_line(&mut img, [xr, y], [xr + 12.0, y], 3.0, col);
                draw_text(
                    &mut img,
                    &format!("{dist:.2} mm"),
                    xr + 15.0,
                    y - fpx * 0.55,
                    fpx * 0.85,
                    col,
                    Align::Left,
                );
            }
        }
        let bar = if d.half_width_mm >= 10.0 { 5.0 } else { 2.0 };
        scale_bar(
            &mut img,
            x0 as f32 + 10.0,
            (y0 + sh) as f32 - 12.0,
            bar,
            1.0 / mm_per_px,
            fpx * 0.8,
        );
        rects.push([x0, y0, sw, sh]);
    }
    draw_text(
        &mut img,
        "depth (mm)",
        4.0,
        head as f32 - fpx * 1.5,
        fpx * 0.9,
        INK,
        Align::Left,
    );
    let mut entries = d.sampler.classes();
    entries.push(("target".into(), TARGET_COLOR));
    entries.push((format!("r_c = {} mm band", d.r_c), RC_COLOR));
    let lw = legend_width(&entries, fpx * 0.9);
    let per_row = ((w as f32 - 20.0) / (lw + 2.0 * fpx)).floor().max(1.0) as usize;
    let ly = head + sh + (fpx * 2.4) as u32;
    for (i, e) in entries.iter().enumerate() {
        let (r, c) = (i / per_row, i % per_row);
        legend(
            &mut img,
            10 + (c as f32 * (lw + 2.0 * fpx)) as i64,
            ly as i64 + (r as f32 * fpx * 1.4) as i64,
            std::slice::from_ref(e),
            fpx * 0.9,
        );
    }
    Ok((img, rects, mm_per_px))
}
