//! Fig. 6: RRT* best cost (mean and spread band) and success rate against iterations.
#[allow(unused_imports)]
use super::*;
use crate::render::plot::{
    chart_on, draw_axes, draw_legend, finish, line_mark, plot_err, register_font,
};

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
    register_font();
    let fpx = font_px(h) as u32;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let plot_err = |e: &dyn std::fmt::Display| plot_err("fig6", e);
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
        let mut cost = chart_on(&upper, fpx)
            .build_cartesian_2d(x_min..x_max, (y_lo - pad)..(y_hi + pad))
            .map_err(|e| plot_err(&e))?;
        draw_axes(&mut cost, "iterations", cost_label, fpx, "fig6")?;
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
                .legend(line_mark(c));
        }
        draw_legend(&mut cost, SeriesLabelPosition::UpperRight, fpx, "fig6")?;
        let mut rate = chart_on(&lower, fpx)
            .build_cartesian_2d(x_min..x_max, 0.0..105.0)
            .map_err(|e| plot_err(&e))?;
        draw_axes(&mut rate, "iterations", "success rate (%)", fpx, "fig6")?;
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
                .legend(line_mark(c));
        }
        draw_legend(&mut rate, SeriesLabelPosition::LowerRight, fpx, "fig6")?;
        root.present().map_err(|e| plot_err(&e))?;
    }
    finish(buf, w, h, title, fpx as f32 * 1.35, "fig6")
}
