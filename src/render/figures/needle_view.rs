//! `needle_view.png`: the needle's-eye view, cross-sections perpendicular to the path
//! at fixed depths and at the closest approach to each obstacle class, in the path's
//! own frame ([`super::sections`]: rotation-minimising, `u` right, `v` up, the tangent
//! into the page), over the T1 when the scenario has one (else the brain mask), with
//! obstacle outlines per class, the target, the needle, its r_c circle and a scale bar.

use image::{Rgba, RgbaImage};

use super::sections::{
    dashed_circle, paint_section, scale_bar, FramedPath, Sampler, NEEDLE_COLOR, RC_COLOR,
    TARGET_COLOR,
};
use crate::error::{Error, Result};
use crate::render::annotate::{draw_line, fill_disc, legend, legend_width, INK};
use crate::render::text::{draw_text, Align};

/// One cross-section to draw.
#[derive(Clone, Debug, PartialEq)]
pub struct SectionAt {
    /// Arc length (mm) from the entry.
    pub depth: f64,
    /// The panel's title.
    pub label: String,
    /// A point to mark with a cross in the class colour (world mm): the nearest
    /// obstacle voxel centre at a closest approach (there it lies in the section plane).
    pub mark: Option<(glam::DVec3, [u8; 3])>,
}

/// The input of [`needle_view`].
pub struct NeedleViewData<'a> {
    pub path: &'a FramedPath,
    pub sampler: &'a Sampler<'a>,
    pub sections: Vec<SectionAt>,
    /// Clearance radius r_c (mm).
    pub r_c: f64,
    /// Half the side of each section (mm).
    pub half_width_mm: f64,
    /// Side of each section (px).
    pub panel_px: u32,
    /// Panels per row.
    pub columns: usize,
    pub title: String,
}

/// Where one section sits in the figure.
#[derive(Clone, Debug, PartialEq)]
pub struct SectionPanel {
    pub depth: f64,
    /// Top-left corner and side (px) of the section.
    pub x: u32,
    pub y: u32,
    pub size: u32,
    pub mm_per_px: f64,
    /// The obstacle class shown at each pixel (row-major), `None` for free space.
    pub classes: Vec<Option<u8>>,
}

impl SectionPanel {
    /// The pixel (relative to the section) of the needle: the section's centre.
    pub fn needle_px(&self) -> (u32, u32) {
        (self.size / 2, self.size / 2)
    }
}

/// The figure and where its sections are.
pub struct NeedleView {
    pub image: RgbaImage,
    pub panels: Vec<SectionPanel>,
}

/// Draws the needle's-eye view (module docs).
pub fn needle_view(d: &NeedleViewData) -> Result<NeedleView> {
    if d.sections.is_empty() || d.panel_px < 64 || !(d.half_width_mm > 0.0) {
        return Err(Error::Input(
            "needle view: no sections, or a panel below 64 px".into(),
        ));
    }
    let n = d.sections.len();
    let cols = d.columns.clamp(1, n);
    let rows = n.div_ceil(cols);
    let s = d.panel_px;
    let fpx = (s as f32 * 0.055).clamp(12.0, 28.0);
    let title_px = fpx * 1.3;
    let head = (title_px * 2.4) as u32;
    let cap = (fpx * 2.0) as u32;
    let gap = (fpx * 0.8) as u32;
    let mut entries: Vec<(String, [u8; 3])> = d.sampler.classes();
    entries.push(("target".into(), TARGET_COLOR));
    entries.push((format!("r_c = {} mm around the needle", d.r_c), RC_COLOR));
    let legend_h = (fpx * 1.5 * 2.0) as u32 + gap;
    let w = cols as u32 * (s + gap) + gap;
    let h = head + rows as u32 * (s + cap + gap) + legend_h + gap;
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
    let sub = format!(
        "cross-sections perpendicular to the path, {} by {} mm, tangent into the page; frame rotation-minimising, up = superior at the entry; {}",
        2.0 * d.half_width_mm,
        2.0 * d.half_width_mm,
        if d.sampler.has_background() { "T1 background" } else { "brain mask background" }
    );
    draw_text(
        &mut img,
        &sub,
        w as f32 / 2.0,
        title_px * 1.35,
        fpx,
        INK,
        Align::Center,
    );
    let mm_per_px = 2.0 * d.half_width_mm / s as f64;
    let mut panels = Vec::with_capacity(n);
    for (k, sec) in d.sections.iter().enumerate() {
        let (r, c) = (k / cols, k % cols);
        let x0 = gap + c as u32 * (s + gap);
        let y0 = head + r as u32 * (s + cap + gap) + cap;
        let f = d.path.at(sec.depth);
        let half = s as f64 / 2.0;
        let classes = paint_section(&mut img, x0, y0, s, s, d.sampler, |x, y| {
            let a = (x as f64 + 0.5 - half) * mm_per_px;
            let b = (half - (y as f64 + 0.5)) * mm_per_px;
            f.point + f.u * a + f.v * b
        });
        draw_text(
            &mut img,
            &sec.label,
            x0 as f32 + s as f32 / 2.0,
            y0 as f32 - fpx * 1.45,
            fpx,
            INK,
            Align::Center,
        );
        let (cx, cy) = (x0 as f32 + s as f32 / 2.0, y0 as f32 + s as f32 / 2.0);
        if let Some((q, col)) = sec.mark {
            let a = ((q - f.point).dot(f.u) / mm_per_px) as f32;
            let b = ((q - f.point).dot(f.v) / mm_per_px) as f32;
            let (mx, my) = (cx + a, cy - b);
            if (mx - cx).abs() < half as f32 && (my - cy).abs() < half as f32 {
                draw_line(&mut img, [cx, cy], [mx, my], 1.5, col);
                for (dx, dy) in [(-7.0, -7.0), (-7.0, 7.0)] {
                    draw_line(
                        &mut img,
                        [mx + dx, my + dy],
                        [mx - dx, my - dy],
                        4.0,
                        [0, 0, 0],
                    );
                    draw_line(&mut img, [mx + dx, my + dy], [mx - dx, my - dy], 2.0, col);
                }
            }
        }
        let rc_px = (d.r_c / mm_per_px) as f32;
        dashed_circle(&mut img, cx, cy, rc_px, 2.5, RC_COLOR);
        fill_disc(&mut img, cx, cy, 4.5, [0, 0, 0]);
        fill_disc(&mut img, cx, cy, 3.0, NEEDLE_COLOR);
        // Lateral axes: u to the right, v up.
        let tick = s as f32 * 0.06;
        draw_line(
            &mut img,
            [x0 as f32 + 8.0, y0 as f32 + 8.0 + tick],
            [x0 as f32 + 8.0 + tick, y0 as f32 + 8.0 + tick],
            2.0,
            [255, 255, 255],
        );
        draw_line(
            &mut img,
            [x0 as f32 + 8.0, y0 as f32 + 8.0 + tick],
            [x0 as f32 + 8.0, y0 as f32 + 8.0],
            2.0,
            [255, 255, 255],
        );
        draw_text(
            &mut img,
            "u",
            x0 as f32 + 12.0 + tick,
            y0 as f32 + tick - fpx * 0.2,
            fpx * 0.8,
            [255, 255, 255],
            Align::Left,
        );
        draw_text(
            &mut img,
            "v",
            x0 as f32 + 12.0,
            y0 as f32 + 2.0,
            fpx * 0.8,
            [255, 255, 255],
            Align::Left,
        );
        let bar_mm = if d.half_width_mm >= 10.0 { 5.0 } else { 2.0 };
        scale_bar(
            &mut img,
            x0 as f32 + 12.0,
            (y0 + s) as f32 - 14.0,
            bar_mm,
            1.0 / mm_per_px,
            fpx * 0.8,
        );
        panels.push(SectionPanel {
            depth: sec.depth,
            x: x0,
            y: y0,
            size: s,
            mm_per_px,
            classes,
        });
    }
    let lw = legend_width(&entries, fpx);
    let per_row = ((w as f32 - 2.0 * gap as f32) / (lw + 3.0 * fpx))
        .floor()
        .max(1.0) as usize;
    let ly = h - legend_h;
    for (i, chunk) in entries.chunks(per_row.max(1)).enumerate() {
        for (j, e) in chunk.iter().enumerate() {
            legend(
                &mut img,
                gap as i64 + (j as f32 * (lw + 3.0 * fpx)) as i64,
                ly as i64 + (i as f32 * fpx * 1.5) as i64,
                std::slice::from_ref(e),
                fpx,
            );
        }
    }
    Ok(NeedleView { image: img, panels })
}
