//! Text drawing onto RGBA images with the shipped DejaVu Sans font (`assets/`).

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use image::{Rgba, RgbaImage};

/// DejaVu Sans (Bitstream Vera licence, see `assets/DejaVuSans-LICENSE.txt`).
pub const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The parsed shipped font.
pub fn font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    FONT.get_or_init(|| {
        // The font is compiled in and known to parse; a failure is a build defect.
        FontRef::try_from_slice(FONT_BYTES).expect("shipped font parses")
    })
}

/// Horizontal placement of text relative to the given x.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Align {
    Left,
    Center,
    Right,
}

/// Width and height (ascent + descent) in pixels of `text` at `px` pixels per em.
pub fn text_size(text: &str, px: f32) -> (f32, f32) {
    let f = font().as_scaled(PxScale::from(px));
    let mut w = 0.0;
    let mut prev = None;
    for ch in text.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            w += f.kern(p, id);
        }
        w += f.h_advance(id);
        prev = Some(id);
    }
    (w, f.ascent() - f.descent())
}

/// Draws `text` with its top edge at `y` (the line's ascent) and x placed by `align`,
/// blending `color` by glyph coverage. Pixels outside the image are skipped.
pub fn draw_text(
    img: &mut RgbaImage,
    text: &str,
    x: f32,
    y: f32,
    px: f32,
    color: [u8; 3],
    align: Align,
) {
    let f = font().as_scaled(PxScale::from(px));
    let (w, _) = text_size(text, px);
    let mut pen = match align {
        Align::Left => x,
        Align::Center => x - w / 2.0,
        Align::Right => x - w,
    };
    let baseline = y + f.ascent();
    let mut prev = None;
    for ch in text.chars() {
        let id = f.glyph_id(ch);
        if let Some(p) = prev {
            pen += f.kern(p, id);
        }
        let glyph = id.with_scale_and_position(PxScale::from(px), ab_glyph::point(pen, baseline));
        pen += f.h_advance(id);
        prev = Some(id);
        if let Some(out) = font().outline_glyph(glyph) {
            let b = out.px_bounds();
            out.draw(|gx, gy, cov| {
                let (px_x, px_y) = (b.min.x as i64 + gx as i64, b.min.y as i64 + gy as i64);
                blend(img, px_x, px_y, color, cov);
            });
        }
    }
}

/// Alpha-blends `color` with coverage `a` in [0, 1] onto pixel (x, y) if inside.
pub fn blend(img: &mut RgbaImage, x: i64, y: i64, color: [u8; 3], a: f32) {
    if x < 0 || y < 0 || x >= img.width() as i64 || y >= img.height() as i64 || a <= 0.0 {
        return;
    }
    let a = a.min(1.0);
    let p = img.get_pixel_mut(x as u32, y as u32);
    let Rgba([r, g, b, al]) = *p;
    let mix = |d: u8, s: u8| (d as f32 + (s as f32 - d as f32) * a).round() as u8;
    *p = Rgba([
        mix(r, color[0]),
        mix(g, color[1]),
        mix(b, color[2]),
        al.max((a * 255.0) as u8),
    ]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_marks_pixels_within_its_measured_box() {
        let mut img = RgbaImage::from_pixel(300, 60, Rgba([255, 255, 255, 255]));
        let (w, h) = text_size("Cost (mm) 12.5", 24.0);
        assert!(w > 100.0 && w < 250.0 && h > 20.0 && h < 35.0, "{w} {h}");
        draw_text(
            &mut img,
            "Cost (mm) 12.5",
            150.0,
            10.0,
            24.0,
            [0, 0, 0],
            Align::Center,
        );
        let mut dark = 0;
        for (x, y, p) in img.enumerate_pixels() {
            if p[0] < 128 {
                dark += 1;
                assert!((x as f32) >= 150.0 - w / 2.0 - 2.0 && (x as f32) <= 150.0 + w / 2.0 + 2.0);
                assert!((y as f32) >= 9.0 && (y as f32) <= 10.0 + h + 1.0);
            }
        }
        assert!(dark > 200, "only {dark} dark pixels");
        // Drawing off the image must not panic.
        draw_text(&mut img, "edge", -20.0, -10.0, 24.0, [0, 0, 0], Align::Left);
    }
}
