//! `profile.png`: the clearance profile of one path (`planner::profile`): the exact
//! distance to each obstacle class against depth, with the r_c line and each class's
//! closest approach marked (top), and the curvature against depth with κ_max (bottom).

use image::RgbaImage;

use crate::error::{Error, Result};
use crate::render::plot::{
    chart_on, draw_axes, draw_legend, finish, line_mark, plot_err, register_font,
};

/// One obstacle class of the chart.
#[derive(Clone, Debug, PartialEq)]
pub struct ProfileSeries {
    pub name: String,
    pub color: [u8; 3],
    /// Distance (mm) at each depth of [`ProfileChart::depth_mm`].
    pub dist_mm: Vec<f64>,
    /// (depth mm, distance mm) of the closest approach.
    pub closest: Option<(f64, f64)>,
}

/// The input of [`profile_chart`].
#[derive(Clone, Debug, PartialEq)]
pub struct ProfileChart {
    pub depth_mm: Vec<f64>,
    pub curvature_per_mm: Vec<f64>,
    pub classes: Vec<ProfileSeries>,
    pub r_c: f64,
    pub kappa_max: f64,
    pub title: String,
    pub width: u32,
    pub height: u32,
}

/// Draws the profile chart (module docs).
pub fn profile_chart(d: &ProfileChart) -> Result<RgbaImage> {
    use plotters::prelude::*;
    let n = d.depth_mm.len();
    if n < 2 || d.curvature_per_mm.len() != n || d.classes.iter().any(|c| c.dist_mm.len() != n) {
        return Err(Error::Input(
            "profile chart: fewer than 2 samples or ragged columns".into(),
        ));
    }
    let (w, h) = (d.width.max(400), d.height.max(300));
    register_font();
    let fpx = (h as f32 * 0.026).clamp(12.0, 40.0) as u32;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let err = |e: &dyn std::fmt::Display| plot_err("profile", e);
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let title_h = (fpx as f32 * 2.6) as u32;
        let (_, body) = root.split_vertically(title_h);
        let body = body.margin(0, 0, 0, fpx * 2);
        let (upper, lower) = body.split_vertically(((h - title_h) as f32 * 0.62) as u32);
        let x_max = d.depth_mm[n - 1].max(1e-6);
        let y_max = d
            .classes
            .iter()
            .flat_map(|c| c.dist_mm.iter().copied())
            .filter(|v| v.is_finite())
            .fold(d.r_c, f64::max)
            * 1.08;
        let rgb = |c: [u8; 3]| RGBColor(c[0], c[1], c[2]);
        let mut top = chart_on(&upper, fpx)
            .build_cartesian_2d(0.0..x_max, 0.0..y_max)
            .map_err(|e| err(&e))?;
        draw_axes(
            &mut top,
            "depth along the path from the entry (mm)",
            "distance to the nearest voxel centre (mm)",
            fpx,
            "profile",
        )?;
        let red = RGBColor(210, 30, 30);
        top.draw_series(DashedLineSeries::new(
            vec![(0.0, d.r_c), (x_max, d.r_c)],
            12,
            8,
            red.stroke_width(2),
        ))
        .map_err(|e| err(&e))?
        .label(format!("r_c = {} mm", d.r_c))
        .legend(line_mark(red));
        for c in &d.classes {
            let col = rgb(c.color);
            let pts: Vec<(f64, f64)> = d
                .depth_mm
                .iter()
                .zip(&c.dist_mm)
                .filter(|(_, y)| y.is_finite())
                .map(|(x, y)| (*x, *y))
                .collect();
            let label = match c.closest {
                Some((s, m)) => format!("{}: closest {m:.2} mm at {s:.1} mm", c.name),
                None => c.name.clone(),
            };
            top.draw_series(LineSeries::new(pts, col.stroke_width(3)))
                .map_err(|e| err(&e))?
                .label(label)
                .legend(line_mark(col));
            if let Some((s, m)) = c.closest {
                let r = (fpx / 2).max(5) as i32;
                top.draw_series(std::iter::once(Circle::new((s, m), r, col.filled())))
                    .map_err(|e| err(&e))?;
                top.draw_series(std::iter::once(Circle::new(
                    (s, m),
                    r,
                    BLACK.stroke_width(2),
                )))
                .map_err(|e| err(&e))?;
                // The value above the marker, kept inside the plot near its right end.
                let dx = if s > 0.8 * x_max {
                    -(fpx as i32) * 5
                } else {
                    fpx as i32 / 2
                };
                let label = EmptyElement::at((s, m))
                    + Text::new(
                        format!("{m:.2} mm"),
                        (dx, -(fpx as i32) * 2),
                        ("sans-serif", fpx).into_font().color(&col),
                    );
                top.draw_series(std::iter::once(label))
                    .map_err(|e| err(&e))?;
            }
        }
        draw_legend(&mut top, SeriesLabelPosition::UpperRight, fpx, "profile")?;
        let k_max = d
            .curvature_per_mm
            .iter()
            .copied()
            .fold(d.kappa_max, f64::max)
            * 1.15;
        let mut bottom = chart_on(&lower, fpx)
            .build_cartesian_2d(0.0..x_max, 0.0..k_max.max(1e-6))
            .map_err(|e| err(&e))?;
        draw_axes(
            &mut bottom,
            "depth along the path from the entry (mm)",
            "curvature (1/mm)",
            fpx,
            "profile",
        )?;
        bottom
            .draw_series(DashedLineSeries::new(
                vec![(0.0, d.kappa_max), (x_max, d.kappa_max)],
                12,
                8,
                red.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label(format!("κ_max = {} /mm", d.kappa_max))
            .legend(line_mark(red));
        // Curvature is constant per arc: a step line.
        let mut steps = Vec::with_capacity(2 * n);
        for i in 0..n {
            if i > 0 {
                steps.push((d.depth_mm[i], d.curvature_per_mm[i - 1]));
            }
            steps.push((d.depth_mm[i], d.curvature_per_mm[i]));
        }
        let ink = RGBColor(40, 40, 40);
        bottom
            .draw_series(LineSeries::new(steps, ink.stroke_width(3)))
            .map_err(|e| err(&e))?
            .label("curvature κ")
            .legend(line_mark(ink));
        draw_legend(&mut bottom, SeriesLabelPosition::LowerRight, fpx, "profile")?;
        root.present().map_err(|e| err(&e))?;
    }
    finish(buf, w, h, &d.title, fpx as f32 * 1.35, "profile")
}
