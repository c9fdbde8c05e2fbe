//! 2D annotation on RGBA images: filled rectangles, thick anti-aliased lines, discs,
//! colour bars with ticks and units, legends, panel letters, and composition of
//! several panels into one image.

use image::{Rgba, RgbaImage};

use super::colormap::{ScalarMap, NO_PATH_GREY};
use super::text::{blend, draw_text, text_size, Align};

/// Black text colour used throughout the figures.
pub const INK: [u8; 3] = [20, 20, 20];

/// Fills the rectangle [x0, x0+w) × [y0, y0+h), clipped to the image.
pub fn fill_rect(img: &mut RgbaImage, x0: i64, y0: i64, w: i64, h: i64, color: [u8; 3]) {
    for y in y0.max(0)..(y0 + h).min(img.height() as i64) {
        for x in x0.max(0)..(x0 + w).min(img.width() as i64) {
            img.put_pixel(
                x as u32,
                y as u32,
                Rgba([color[0], color[1], color[2], 255]),
            );
        }
    }
}

/// Outlines a rectangle with a 1-pixel border.
pub fn stroke_rect(img: &mut RgbaImage, x0: i64, y0: i64, w: i64, h: i64, color: [u8; 3]) {
    fill_rect(img, x0, y0, w, 1, color);
    fill_rect(img, x0, y0 + h - 1, w, 1, color);
    fill_rect(img, x0, y0, 1, h, color);
    fill_rect(img, x0 + w - 1, y0, 1, h, color);
}

/// A filled anti-aliased disc of radius `r` pixels at (cx, cy).
pub fn fill_disc(img: &mut RgbaImage, cx: f32, cy: f32, r: f32, color: [u8; 3]) {
    let (x0, x1) = ((cx - r - 1.0).floor() as i64, (cx + r + 1.0).ceil() as i64);
    let (y0, y1) = ((cy - r - 1.0).floor() as i64, (cy + r + 1.0).ceil() as i64);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let d = ((x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cy).powi(2)).sqrt();
            blend(img, x, y, color, (r + 0.5 - d).clamp(0.0, 1.0));
        }
    }
}

/// A thick anti-aliased segment of `width` pixels from `a` to `b` (pixel coordinates).
pub fn draw_line(img: &mut RgbaImage, a: [f32; 2], b: [f32; 2], width: f32, color: [u8; 3]) {
    let r = width / 2.0;
    let (lo_x, hi_x) = (a[0].min(b[0]) - r - 1.0, a[0].max(b[0]) + r + 1.0);
    let (lo_y, hi_y) = (a[1].min(b[1]) - r - 1.0, a[1].max(b[1]) + r + 1.0);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let (x0, x1) = (
        lo_x.floor().max(0.0) as i64,
        hi_x.ceil().min(img.width() as f32) as i64,
    );
    let (y0, y1) = (
        lo_y.floor().max(0.0) as i64,
        hi_y.ceil().min(img.height() as f32) as i64,
    );
    for y in y0..y1 {
        for x in x0..x1 {
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            let t = if len2 > 0.0 {
                (((px - a[0]) * dx + (py - a[1]) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let d = ((px - a[0] - t * dx).powi(2) + (py - a[1] - t * dy).powi(2)).sqrt();
            blend(img, x, y, color, (r + 0.5 - d).clamp(0.0, 1.0));
        }
    }
}

/// A polyline through pixel points.
pub fn draw_polyline(img: &mut RgbaImage, pts: &[[f32; 2]], width: f32, color: [u8; 3]) {
    for w in pts.windows(2) {
        draw_line(img, w[0], w[1], width, color);
    }
}

/// Copies `src` onto `dst` with its top-left corner at (x, y), clipped.
pub fn blit(dst: &mut RgbaImage, src: &RgbaImage, x: i64, y: i64) {
    for (sx, sy, p) in src.enumerate_pixels() {
        let (dx, dy) = (x + sx as i64, y + sy as i64);
        if dx >= 0 && dy >= 0 && dx < dst.width() as i64 && dy < dst.height() as i64 {
            dst.put_pixel(dx as u32, dy as u32, *p);
        }
    }
}

/// Tick values for a range: about `n` round numbers (1, 2, 2.5 or 5 × 10^k apart)
/// inside [lo, hi], always including values near both ends when the range is narrow.
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater)
        || !lo.is_finite()
        || !hi.is_finite()
    {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step - 1e-9).ceil() * step;
    let mut out = Vec::new();
    let mut t = first;
    while t <= hi + step * 1e-9 {
        out.push(if t.abs() < step * 1e-9 { 0.0 } else { t });
        t += step;
    }
    out
}

/// Formats a tick value with as many decimals as the tick step needs.
pub fn format_tick(v: f64, step: f64) -> String {
    let step = step.abs();
    let decimals = (0..6usize)
        .find(|d| {
            let s = step * 10f64.powi(*d as i32);
            (s - s.round()).abs() < 1e-6 * s.max(1.0)
        })
        .unwrap_or(6);
    format!("{v:.decimals$}")
}

/// A horizontal colour bar at (x, y) of `w` × `h` pixels for `map`, with tick labels
/// below it, `label` (quantity and unit) under the ticks, and a grey swatch labelled
/// "no feasible path" to the right when `show_no_path`. `beyond` (below, above): values
/// lie outside the range; that end gets an arrow cap in its colour, and the label says
/// so. Returns the total height used.
#[allow(clippy::too_many_arguments)]
pub fn colorbar(
    img: &mut RgbaImage,
    x: i64,
    y: i64,
    w: i64,
    h: i64,
    map: &ScalarMap,
    label: &str,
    font_px: f32,
    show_no_path: bool,
    beyond: (bool, bool),
) -> i64 {
    for dx in 0..w {
        let t = dx as f64 / (w - 1).max(1) as f64;
        let c = super::colormap::viridis(t);
        fill_rect(img, x + dx, y, 1, h, c);
    }
    stroke_rect(img, x - 1, y - 1, w + 2, h + 2, INK);
    // Arrow caps: a triangle h wide beyond each end whose values run past the range.
    let cap = |img: &mut RgbaImage, tip: i64, dir: i64, c: [u8; 3]| {
        for k in 0..h {
            // Column k from the bar's edge: half-height shrinking to the tip.
            let half = ((h - k) as f64 * 0.5).round() as i64;
            let cx = tip - dir * (h - k);
            fill_rect(img, cx, y + h / 2 - half, 1, (2 * half).max(1), c);
        }
    };
    if beyond.0 {
        cap(img, x - 2 - h, -1, super::colormap::viridis(0.0));
    }
    if beyond.1 {
        cap(img, x + w + 1 + h, 1, super::colormap::viridis(1.0));
    }
    let ticks = nice_ticks(map.lo, map.hi, 5);
    let step = if ticks.len() > 1 {
        ticks[1] - ticks[0]
    } else {
        1.0
    };
    for t in &ticks {
        let tx = x as f32 + map.normalise(*t) as f32 * (w - 1) as f32;
        fill_rect(
            img,
            tx.round() as i64,
            y + h,
            1,
            (font_px * 0.3) as i64,
            INK,
        );
        draw_text(
            img,
            &format_tick(*t, step),
            tx,
            (y + h) as f32 + font_px * 0.35,
            font_px,
            INK,
            Align::Center,
        );
    }
    let label_y = (y + h) as f32 + font_px * 1.6;
    if beyond.0 || beyond.1 {
        draw_text(
            img,
            "arrows: values beyond the 2nd–98th percentile, in the end colours",
            (x + w / 2) as f32,
            label_y + font_px * 1.2,
            font_px * 0.8,
            [70, 70, 70],
            Align::Center,
        );
    }
    draw_text(
        img,
        label,
        (x + w / 2) as f32,
        label_y,
        font_px,
        INK,
        Align::Center,
    );
    if show_no_path {
        let sx = x + w + (font_px * 1.5) as i64 + if beyond.1 { h } else { 0 };
        fill_rect(img, sx, y, h, h, NO_PATH_GREY);
        stroke_rect(img, sx - 1, y - 1, h + 2, h + 2, INK);
        draw_text(
            img,
            "no feasible path",
            (sx + h) as f32 + font_px * 0.4,
            y as f32 + (h as f32 - font_px * 1.15) / 2.0,
            font_px,
            INK,
            Align::Left,
        );
    }
    (label_y + font_px * 1.3) as i64 - y
}

/// A legend: one colour swatch (a short thick line) and label per entry, stacked at
/// (x, y). Returns the height used.
pub fn legend(
    img: &mut RgbaImage,
    x: i64,
    y: i64,
    entries: &[(String, [u8; 3])],
    font_px: f32,
) -> i64 {
    let line_h = font_px * 1.5;
    for (i, (name, color)) in entries.iter().enumerate() {
        let cy = y as f32 + i as f32 * line_h + line_h / 2.0;
        draw_line(
            img,
            [x as f32, cy],
            [x as f32 + font_px * 2.0, cy],
            font_px * 0.35,
            *color,
        );
        draw_text(
            img,
            name,
            x as f32 + font_px * 2.6,
            cy - font_px * 0.58,
            font_px,
            INK,
            Align::Left,
        );
    }
    (entries.len() as f32 * line_h).ceil() as i64
}

/// Width in pixels of the widest legend label plus its swatch.
pub fn legend_width(entries: &[(String, [u8; 3])], font_px: f32) -> f32 {
    entries
        .iter()
        .map(|(n, _)| text_size(n, font_px).0)
        .fold(0.0, f32::max)
        + font_px * 2.6
}

/// Arranges same-purpose panels in a grid of `cols` columns on white, each scaled to
/// the largest panel's cell, with a bold-ish letter (a, b, …) in each top-left corner
/// when `letters`.
pub fn compose_grid(panels: &[RgbaImage], cols: usize, gap: u32, letters: bool) -> RgbaImage {
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let cw = panels.iter().map(|p| p.width()).max().unwrap_or(1);
    let ch = panels.iter().map(|p| p.height()).max().unwrap_or(1);
    let mut out = RgbaImage::from_pixel(
        cols as u32 * cw + (cols as u32 + 1) * gap,
        rows as u32 * ch + (rows as u32 + 1) * gap,
        Rgba([255, 255, 255, 255]),
    );
    for (i, p) in panels.iter().enumerate() {
        let (c, r) = ((i % cols) as u32, (i / cols) as u32);
        let (x, y) = (gap + c * (cw + gap), gap + r * (ch + gap));
        blit(&mut out, p, x as i64, y as i64);
        if letters {
            let letter = ((b'a' + (i % 26) as u8) as char).to_string();
            let px = (ch as f32 * 0.045).clamp(18.0, 64.0);
            // Drawn twice, one pixel apart, for a heavier stroke.
            for off in [0.0, 1.0] {
                draw_text(
                    &mut out,
                    &letter,
                    x as f32 + px * 0.4 + off,
                    y as f32 + px * 0.3,
                    px,
                    INK,
                    Align::Left,
                );
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        for (lo, hi) in [
            (0.0, 1.0),
            (3.2, 47.9),
            (-5.0, 5.0),
            (0.013, 0.021),
            (100.0, 4000.0),
        ] {
            let t = nice_ticks(lo, hi, 5);
            assert!(t.len() >= 2 && t.len() <= 11, "{lo}..{hi}: {t:?}");
            assert!(t.iter().all(|v| *v >= lo - 1e-12 && *v <= hi + 1e-12));
            let step = t[1] - t[0];
            let m = step / 10f64.powf(step.log10().floor());
            assert!(
                [1.0, 2.0, 2.5, 5.0, 10.0]
                    .iter()
                    .any(|x| (x - m).abs() < 1e-6),
                "step {step}"
            );
        }
        assert_eq!(format_tick(2.5, 2.5), "2.5");
        assert_eq!(format_tick(10.0, 5.0), "10");
        assert_eq!(format_tick(0.25, 0.25), "0.25");
    }

    #[test]
    fn line_and_disc_cover_expected_pixels() {
        let mut img = RgbaImage::from_pixel(50, 50, Rgba([255, 255, 255, 255]));
        draw_line(&mut img, [5.0, 25.0], [45.0, 25.0], 4.0, [0, 0, 0]);
        assert_eq!(img.get_pixel(25, 24)[0], 0);
        assert_eq!(img.get_pixel(25, 10)[0], 255);
        fill_disc(&mut img, 25.0, 10.0, 3.0, [0, 0, 0]);
        assert_eq!(img.get_pixel(25, 10)[0], 0);
        assert_eq!(img.get_pixel(25, 3)[0], 255);
    }

    #[test]
    fn grid_places_panels() {
        let a = RgbaImage::from_pixel(10, 8, Rgba([255, 0, 0, 255]));
        let out = compose_grid(&[a.clone(), a.clone(), a], 2, 2, false);
        assert_eq!(out.dimensions(), (2 * 10 + 3 * 2, 2 * 8 + 3 * 2));
        let third = out.get_pixel(2 + 5, 2 + 8 + 2 + 4);
        assert_eq!((third[0], third[1]), (255, 0)); // third panel, row 2
        assert_eq!(out.get_pixel(2 + 10 + 2 + 5, 2 + 8 + 2 + 4)[1], 255); // empty cell
    }
}
