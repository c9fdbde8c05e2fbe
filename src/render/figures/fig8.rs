//! Fig. 8: entries feasible with a curved path beside those feasible with a straight one.
#[allow(unused_imports)]
use super::*;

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
    let (mut img, bounds, (w, h), (fpx, title_px)) = cortex_canvas(data.cortex, &data.title, opts)?;
    let top = (title_px * 1.6 + fpx * 1.6) as u32;
    let bottom = (fpx * 2.6) as u32;
    let half = w / 2;
    let view_h = (h.saturating_sub(top + bottom) / 2).max(10);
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
        // Shrink the subtitle to its half of the figure on small canvases.
        let wide = text_size(&sub, fpx).0.max(1.0);
        let spx = fpx * (0.95 * cw as f32 / wide).min(1.0);
        draw_text(
            &mut img,
            &sub,
            (x0 + cw / 2) as f32,
            title_px * 1.6 + (fpx - spx) * 0.5,
            spx,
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
