//! The chart parts that Fig. 6 ([`super::figures::fig6`]) and the study figure
//! (`study::figure`) share, drawn with plotters on an RGB buffer: the font, a chart
//! with room for its tick labels, axes with trimmed numbers and a light grid, a boxed
//! legend and its line mark, and the finished image with its title drawn by the
//! shared text code ([`super::text`]). Errors name the figure (`what`).

use image::RgbaImage;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::annotate::INK;
use super::text::{draw_text, Align, FONT_BYTES};
use crate::error::{Error, Result};

/// A chart of plain numbers on both axes, drawn into an RGB buffer.
pub type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Grey of the grid lines.
const GRID_LINE: RGBColor = RGBColor(235, 235, 235);

/// Registers the shipped font as plotters' `sans-serif` (once per process).
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // Fails only for a malformed font, which the text tests would catch.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_BYTES);
    });
}

/// The error of a failed plotters call in figure `what`.
pub fn plot_err(what: &str, e: &dyn std::fmt::Display) -> Error {
    Error::Input(format!("{what}: plotting failed: {e}"))
}

/// A number without trailing zeros (at most three decimals); `∞` when not finite.
pub fn trim_number(v: f64) -> String {
    if !v.is_finite() {
        return "∞".into();
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// A chart builder on `area` with a margin and room for the tick labels of font size
/// `fpx` (px).
pub fn chart_on<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    fpx: u32,
) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut b = ChartBuilder::on(area);
    b.margin(fpx)
        .x_label_area_size(fpx * 3)
        .y_label_area_size(fpx * 5);
    b
}

/// Draws the axes of `chart`: their descriptions, tick labels as trimmed numbers in
/// font size `fpx`, and a light grid.
pub fn draw_axes(
    chart: &mut Chart<'_, '_>,
    x_desc: &str,
    y_desc: &str,
    fpx: u32,
    what: &str,
) -> Result<()> {
    let font = ("sans-serif", fpx);
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| trim_number(*v))
        .y_label_formatter(&|v| trim_number(*v))
        .label_style(font)
        .axis_desc_style(font)
        .light_line_style(GRID_LINE)
        .draw()
        .map_err(|e| plot_err(what, &e))
}

/// Draws the legend of `chart`'s labelled series in a framed, nearly opaque box at
/// `position`.
pub fn draw_legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
    fpx: u32,
    what: &str,
) -> Result<()> {
    chart
        .configure_series_labels()
        .label_font(("sans-serif", fpx))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(|e| plot_err(what, &e))
}

/// The legend mark of a line series in colour `c`: a short thick line.
pub fn line_mark(c: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3))
}

/// The finished figure: the `w`×`h` RGB buffer `buf` as an image, `title` centred on
/// top in size `title_px` (the band plotters left free for it).
pub fn finish(
    buf: Vec<u8>,
    w: u32,
    h: u32,
    title: &str,
    title_px: f32,
    what: &str,
) -> Result<RgbaImage> {
    let rgb = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| Error::Input(format!("{what}: buffer size")))?;
    let mut img = image::DynamicImage::ImageRgb8(rgb).to_rgba8();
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
