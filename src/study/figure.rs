//! The study figure (`study.png`): the fraction of entries with a feasible path against
//! the first varied key (straight, single arc, any path), the paper's operating point
//! marked, a bend-radius axis for κ_max; below, the median clearance of the chosen
//! paths per obstacle class. Drawn with plotters like Fig. 6.

use image::RgbaImage;
use plotters::prelude::*;

use super::{StudyRow, Vary};
use crate::error::{Error, Result};
use crate::render::plot::{self, chart_on, draw_axes, register_font, trim_number as trim, Chart};
use crate::scenario::keys::as_table;
use crate::scenario::Scenario;

/// The figure's name in errors.
const WHAT: &str = "study figure";

/// One line of the figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    pub name: String,
    pub color: [u8; 3],
    /// Dashed (straight paths) or solid.
    pub dashed: bool,
    /// `(x, y)`, sorted by x; NaN y values are gaps.
    pub points: Vec<(f64, f64)>,
}

/// Everything the study figure shows, as plain data.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyPlot {
    pub title: String,
    pub x_label: String,
    /// Fractions feasible in percent.
    pub feasibility: Vec<Line>,
    /// Median clearance (mm).
    pub clearance: Vec<Line>,
    /// The paper's value of the varied key and its label.
    pub operating_point: Option<(f64, String)>,
    /// Draw a top axis of bend radius 1/x (mm) (for κ_max).
    pub bend_radius_axis: bool,
    pub width: u32,
    pub height: u32,
}

/// How a key reads on an axis.
fn axis_name(key: &str) -> String {
    match key {
        "needle.kappa_max" => "maximum curvature κ_max (1/mm)".into(),
        "cost.r_c" => "minimum clearance r_c (mm)".into(),
        "cost.a1" => "length weight a1 (a2 = 1 − a1)".into(),
        "cost.epsilon_d" => "distance horizon ε_d (mm)".into(),
        "planner.iterations" => "RRT* iterations N".into(),
        "planner.eta" => "RRT* step η (mm)".into(),
        other => other.into(),
    }
}

/// A key's symbol in titles.
fn short_name(key: &str) -> &str {
    match key {
        "needle.kappa_max" => "κ_max",
        "cost.r_c" => "r_c",
        "cost.a1" => "a1",
        "cost.epsilon_d" => "ε_d",
        "planner.iterations" => "N",
        "planner.eta" => "η",
        other => other,
    }
}

/// The value of dotted `key` in `scn`, when it is a number.
fn key_value(scn: &Scenario, key: &str) -> Option<f64> {
    let doc = as_table(scn);
    let mut parts = key.split('.').peekable();
    let mut t = &doc;
    while let Some(p) = parts.next() {
        let v = t.get(p)?;
        if parts.peek().is_none() {
            return match v {
                toml::Value::Integer(i) => Some(*i as f64),
                toml::Value::Float(f) => Some(*f),
                _ => None,
            };
        }
        t = v.as_table()?;
    }
    None
}

const STRAIGHT: [u8; 3] = [230, 150, 20];
const ARC: [u8; 3] = [30, 170, 90];
const RRT: [u8; 3] = [130, 80, 190];
const ANY: [u8; 3] = [200, 30, 30];
const PALETTE: [[u8; 3]; 6] = [
    [200, 30, 30],
    [40, 90, 200],
    [30, 150, 80],
    [150, 60, 180],
    [230, 150, 20],
    [90, 90, 90],
];
const CLASS_COLORS: [[u8; 3]; 4] = [
    [60, 120, 230],
    [200, 40, 160],
    [200, 160, 20],
    [40, 170, 170],
];

impl StudyPlot {
    /// The figure of a finished study: x = the first varied key; one group of lines
    /// per value of the other keys (and per target with `[[targets]]`).
    pub fn new(base: &Scenario, varies: &[Vary], rows: &[StudyRow]) -> Result<StudyPlot> {
        let x_vary = varies
            .first()
            .ok_or_else(|| Error::Input("study figure: no varied key".into()))?;
        let key = &x_vary.key;
        // Groups: the other keys' values and the target, in first-seen order.
        let mut groups: Vec<(String, Vec<&StudyRow>)> = Vec::new();
        for r in rows {
            let mut parts: Vec<String> = r
                .values
                .iter()
                .zip(varies)
                .skip(1)
                .map(|((k, v), vary)| format!("{k} = {}", vary.label(*v)))
                .collect();
            if let Some(t) = &r.target {
                parts.insert(0, t.clone());
            }
            let g = parts.join(", ");
            match groups.iter_mut().find(|(n, _)| *n == g) {
                Some((_, v)) => v.push(r),
                None => groups.push((g, vec![r])),
            }
        }
        let pct = |n: usize, d: usize| {
            if d == 0 {
                f64::NAN
            } else {
                100.0 * n as f64 / d as f64
            }
        };
        let single = groups.len() == 1;
        let mut feasibility = Vec::new();
        let mut clearance = Vec::new();
        for (gi, (g, rs)) in groups.iter().enumerate() {
            let mut rs = rs.clone();
            rs.sort_by(|a, b| a.values[0].1.total_cmp(&b.values[0].1));
            let series = |f: &dyn Fn(&StudyRow) -> f64| -> Vec<(f64, f64)> {
                rs.iter().map(|r| (r.values[0].1, f(r))).collect()
            };
            let name = |what: &str| {
                if single {
                    what.to_string()
                } else {
                    format!("{g}: {what}")
                }
            };
            let gc = PALETTE[gi % PALETTE.len()];
            feasibility.push(Line {
                name: name("straight path"),
                color: if single { STRAIGHT } else { gc },
                dashed: true,
                points: series(&|r| pct(r.summary.feasible_straight, r.summary.entries)),
            });
            if single {
                feasibility.push(Line {
                    name: name("single arc"),
                    color: ARC,
                    dashed: false,
                    points: series(&|r| pct(r.summary.feasible_curve, r.summary.entries)),
                });
                feasibility.push(Line {
                    name: name("RRT*"),
                    color: RRT,
                    dashed: false,
                    points: series(&|r| pct(r.summary.feasible_rrt, r.summary.entries)),
                });
            }
            feasibility.push(Line {
                name: name("any path (curved or straight)"),
                color: if single { ANY } else { gc },
                dashed: false,
                points: series(&|r| pct(r.summary.feasible_any, r.summary.entries)),
            });
            let classes = super::clearance_classes(rs.first().copied());
            for (ci, c) in classes.iter().enumerate() {
                clearance.push(Line {
                    name: name(&format!("{c}, best paths")),
                    color: if single {
                        CLASS_COLORS[ci % CLASS_COLORS.len()]
                    } else {
                        gc
                    },
                    dashed: !single && ci % 2 == 1,
                    points: series(&|r| {
                        r.median_clearance_mm
                            .iter()
                            .find(|(n, _)| n == c)
                            .and_then(|(_, v)| *v)
                            .unwrap_or(f64::NAN)
                    }),
                });
            }
        }
        let paper = key_value(&Scenario::default(), key).map(|v| {
            let text = if key == "needle.kappa_max" {
                format!("paper: κ_max = {v}/mm (r = {} mm)", trim(1.0 / v))
            } else {
                format!("paper: {key} = {v}")
            };
            (v, text)
        });
        Ok(StudyPlot {
            title: format!(
                "Feasible entries against {} — {}",
                short_name(key),
                base.name
            ),
            x_label: axis_name(key),
            feasibility,
            clearance,
            operating_point: paper,
            bend_radius_axis: key == "needle.kappa_max",
            width: 1600,
            height: 1200,
        })
    }
}

fn font_px(height: u32) -> u32 {
    (height as f32 * 0.026).clamp(12.0, 44.0) as u32
}

/// A legend in its own area: a line sample (dashed or solid) and the name per line.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    lines: &[Line],
    fpx: u32,
) -> Result<()> {
    let f = fpx as i32;
    let (x0, mut y) = (f / 2, f * 2);
    for l in lines {
        let c = RGBColor(l.color[0], l.color[1], l.color[2]);
        let segs: &[(i32, i32)] = if l.dashed {
            &[(0, 10), (18, 28), (36, 46)]
        } else {
            &[(0, 46)]
        };
        for &(a, b) in segs {
            area.draw(&PathElement::new(
                vec![(x0 + a, y), (x0 + b, y)],
                c.stroke_width(3),
            ))
            .map_err(|e| plot_err(&e))?;
        }
        area.draw(&Text::new(
            l.name.clone(),
            (x0 + 56, y - f * 2 / 5),
            ("sans-serif", fpx * 4 / 5).into_font(),
        ))
        .map_err(|e| plot_err(&e))?;
        y += f * 3 / 2;
    }
    Ok(())
}

fn plot_err(e: &dyn std::fmt::Display) -> Error {
    plot::plot_err(WHAT, e)
}

/// Draws lines (split at NaN gaps, so a missing value is not bridged) with markers.
fn draw_lines(chart: &mut Chart<'_, '_>, lines: &[Line]) -> Result<()> {
    for l in lines {
        let c = RGBColor(l.color[0], l.color[1], l.color[2]);
        let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for &q in &l.points {
            if q.1.is_finite() {
                runs.last_mut().expect("one run").push(q);
            } else if !runs.last().expect("one run").is_empty() {
                runs.push(Vec::new());
            }
        }
        for run in runs.into_iter().filter(|r| !r.is_empty()) {
            let marks = run.clone();
            if l.dashed {
                chart
                    .draw_series(DashedLineSeries::new(run, 14, 9, c.stroke_width(3)))
                    .map_err(|e| plot_err(&e))?;
            } else {
                chart
                    .draw_series(LineSeries::new(run, c.stroke_width(3)))
                    .map_err(|e| plot_err(&e))?;
            }
            chart
                .draw_series(marks.into_iter().map(|q| Circle::new(q, 5, c.filled())))
                .map_err(|e| plot_err(&e))?;
        }
    }
    Ok(())
}

/// The paper's operating point as a dashed vertical line, labelled when `label`.
fn draw_mark(
    chart: &mut Chart<'_, '_>,
    p: &StudyPlot,
    y_hi: f64,
    fpx: u32,
    label: bool,
) -> Result<()> {
    let Some((v, text)) = &p.operating_point else {
        return Ok(());
    };
    let (x_lo, x_hi) = (chart.x_range().start, chart.x_range().end);
    if *v < x_lo || *v > x_hi {
        return Ok(());
    }
    let c = RGBColor(70, 70, 70);
    chart
        .draw_series(DashedLineSeries::new(
            vec![(*v, 0.0), (*v, y_hi)],
            10,
            8,
            c.stroke_width(2),
        ))
        .map_err(|e| plot_err(&e))?;
    if label {
        let (px, py) = chart.backend_coord(&(*v, y_hi));
        let area = chart.plotting_area().strip_coord_spec();
        let (ox, oy) = area.get_base_pixel();
        area.draw(&Text::new(
            text.clone(),
            (px - ox + fpx as i32 / 3, py - oy + fpx as i32 / 4),
            ("sans-serif", fpx * 4 / 5).into_font().color(&c),
        ))
        .map_err(|e| plot_err(&e))?;
    }
    Ok(())
}

/// Renders the study figure.
pub fn study_figure(p: &StudyPlot) -> Result<RgbaImage> {
    let (w, h) = (p.width.max(400), p.height.max(400));
    register_font();
    let fpx = font_px(h);
    let f = fpx as i32;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let xs = || {
        p.feasibility
            .iter()
            .chain(&p.clearance)
            .flat_map(|l| l.points.iter().map(|q| q.0))
            .filter(|x| x.is_finite())
    };
    let (mut x_lo, mut x_hi) = (
        xs().fold(f64::INFINITY, f64::min),
        xs().fold(f64::NEG_INFINITY, f64::max),
    );
    if !x_lo.is_finite() {
        return Err(Error::Input("study figure: no points".into()));
    }
    if let Some((v, _)) = &p.operating_point {
        // Show the paper's point when it is near the studied range.
        let span = (x_hi - x_lo).max(x_hi.abs() * 0.1).max(1e-9);
        if *v >= x_lo - 0.25 * span && *v <= x_hi + 0.25 * span {
            x_lo = x_lo.min(*v);
            x_hi = x_hi.max(*v);
        }
    }
    let pad = ((x_hi - x_lo) * 0.04).max(x_hi.abs().max(1.0) * 1e-3);
    let (x_lo, x_hi) = (x_lo - pad, x_hi + pad);
    let c_max = p
        .clearance
        .iter()
        .flat_map(|l| l.points.iter().map(|q| q.1))
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let c_hi = if c_max > 0.0 { c_max * 1.15 } else { 1.0 };
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(&e))?;
        let title_h = (fpx as f32 * 2.4) as u32;
        let (_, body) = root.split_vertically(title_h);
        let body = body.margin(0, 0, 0, fpx * 2);
        let (upper, lower) = body.split_vertically(((h - title_h) as f32 * 0.6) as u32);
        // The legends go in a column right of the plots.
        let legend_w = (w as f32 * 0.27) as u32;
        let (upper, upper_legend) = upper.split_horizontally(w - legend_w);
        let (lower, lower_legend) = lower.split_horizontally(w - legend_w);
        let font = ("sans-serif", fpx);
        let mut top = chart_on(&upper, fpx);
        if p.bend_radius_axis {
            // Room for the bend-radius axis, drawn by hand below (a label area on
            // top would repeat the κ labels there).
            top.margin_top(fpx * 4);
        }
        let mut chart = top
            .build_cartesian_2d(x_lo..x_hi, 0.0..105.0)
            .map_err(|e| plot_err(&e))?;
        draw_axes(
            &mut chart,
            &p.x_label,
            "entries with a feasible path (%)",
            fpx,
            WHAT,
        )?;
        if p.bend_radius_axis {
            // Ticks at round radii r, at x = 1/r (the radius axis is not linear).
            let (x0, top_y) = chart.backend_coord(&(x_lo, 105.0));
            let (x1, _) = chart.backend_coord(&(x_hi, 105.0));
            let tick = f / 3;
            let radii = [
                10.0, 12.5, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 80.0, 100.0, 150.0, 200.0,
                300.0, 500.0, 1000.0,
            ];
            let mut last_px: Option<i32> = None;
            for r in radii.iter().rev() {
                let k = 1.0 / r;
                if k < x_lo || k > x_hi {
                    continue;
                }
                let (px, _) = chart.backend_coord(&(k, 105.0));
                if last_px.is_some_and(|l| px - l < f * 3) {
                    continue;
                }
                last_px = Some(px);
                root.draw(&PathElement::new(
                    vec![(px, top_y), (px, top_y - tick)],
                    BLACK.stroke_width(1),
                ))
                .map_err(|e| plot_err(&e))?;
                let label = trim(*r);
                let tw = crate::render::text::text_size(&label, fpx as f32).0 as i32;
                root.draw(&Text::new(
                    label,
                    (px - tw / 2, top_y - tick - f * 5 / 4),
                    font,
                ))
                .map_err(|e| plot_err(&e))?;
            }
            root.draw(&PathElement::new(
                vec![(x0, top_y), (x1, top_y)],
                BLACK.stroke_width(1),
            ))
            .map_err(|e| plot_err(&e))?;
            let desc = "bend radius 1/κ_max (mm)";
            let dw = crate::render::text::text_size(desc, fpx as f32).0 as i32;
            root.draw(&Text::new(
                desc,
                ((x0 + x1) / 2 - dw / 2, top_y - tick - f * 5 / 2),
                font,
            ))
            .map_err(|e| plot_err(&e))?;
        }
        draw_lines(&mut chart, &p.feasibility)?;
        draw_mark(&mut chart, p, 105.0, fpx, true)?;
        legend(&upper_legend, &p.feasibility, fpx)?;
        let mut low = chart_on(&lower, fpx)
            .build_cartesian_2d(x_lo..x_hi, 0.0..c_hi)
            .map_err(|e| plot_err(&e))?;
        draw_axes(&mut low, &p.x_label, "median clearance (mm)", fpx, WHAT)?;
        draw_lines(&mut low, &p.clearance)?;
        draw_mark(&mut low, p, c_hi, fpx, false)?;
        legend(&lower_legend, &p.clearance, fpx)?;
        root.present().map_err(|e| plot_err(&e))?;
    }
    plot::finish(buf, w, h, &p.title, fpx as f32 * 1.3, WHAT)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::Summary;

    fn row(point: usize, k: f64, straight: usize, any: usize) -> StudyRow {
        StudyRow {
            point,
            values: vec![("needle.kappa_max".into(), k)],
            target: None,
            summary: Summary {
                entries: 100,
                feasible_straight: straight,
                feasible_curve: any / 2,
                feasible_rrt: any,
                feasible_map: 0,
                feasible_any: any,
                best_cost: Some(1.0),
                median_cost: Some(1.2),
                min_clearance_mm: vec![],
                chosen: vec![],
                cost_model: String::new(),
            },
            median_clearance_mm: vec![("vessels".into(), Some(4.0)), ("ventricles".into(), None)],
            wall_seconds: 1.0,
            dir: "x".into(),
        }
    }

    #[test]
    fn plot_data_are_the_rows_fractions_and_the_figure_draws() {
        let base = Scenario::default();
        let v = Vary::parse("needle.kappa_max=0.01,0.04", &base).unwrap();
        let rows = vec![row(1, 0.04, 30, 80), row(0, 0.01, 30, 50)];
        let p = StudyPlot::new(&base, &[v], &rows).unwrap();
        assert_eq!(p.feasibility.len(), 4);
        assert_eq!(p.feasibility[0].points, vec![(0.01, 30.0), (0.04, 30.0)]);
        assert_eq!(p.feasibility[1].points, vec![(0.01, 25.0), (0.04, 40.0)]);
        assert_eq!(p.feasibility[3].points, vec![(0.01, 50.0), (0.04, 80.0)]);
        assert!(p.clearance[1].points.iter().all(|q| q.1.is_nan()));
        assert_eq!(p.operating_point.as_ref().map(|o| o.0), Some(0.025));
        assert!(p.bend_radius_axis);
        let img = study_figure(&p).unwrap();
        assert_eq!(img.dimensions(), (1600, 1200));
        // Something besides white was drawn in both panels.
        let dark =
            |y0: u32, y1: u32| (y0..y1).any(|y| (0..1600).any(|x| img.get_pixel(x, y).0[0] < 100));
        assert!(dark(100, 650) && dark(700, 1150));
    }
}
