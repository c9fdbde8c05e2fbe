//! Fig. 7: one quantity per entry point, coloured on the cortex from two views, and the
//! composite of several panels.
#[allow(unused_imports)]
use super::*;

/// One Fig. 7 panel: a scalar per entry point shown on the cortex surface.
#[derive(Clone, Debug)]
pub struct EntryMap<'a> {
    /// Cortex surface (e.g. [`mesh::surface_nets`] of the brain mask, smoothed);
    /// its own colours are ignored.
    pub cortex: &'a Mesh,
    /// Entry positions in mm.
    pub entries: &'a [DVec3],
    /// One value per entry; `None` means no feasible path (drawn grey).
    pub values: &'a [Option<f64>],
    /// Panel title, e.g. "Minimum distance to vessels".
    pub title: String,
    /// Colour-bar label: quantity and unit, e.g. "distance (mm)".
    pub label: String,
    /// Colour range; `None`: the 2nd–98th percentile of the finite values
    /// ([`ScalarMap::robust`]), values beyond it marked on the colour bar.
    pub range: Option<(f64, f64)>,
}

/// A Fig. 7 panel with the placement of its views (for tests and overlays).
pub fn entry_map_panel_views(
    ctx: &GpuContext,
    renderer: &Renderer,
    data: &EntryMap,
    opts: &CortexFigureOptions,
) -> Result<(RgbaImage, Vec<PlacedView>)> {
    if data.entries.len() != data.values.len() {
        return Err(Error::Input(format!(
            "{}: {} entries but {} values",
            data.title,
            data.entries.len(),
            data.values.len()
        )));
    }
    let (mut img, bounds, (w, h), (fpx, title_px)) = cortex_canvas(data.cortex, &data.title, opts)?;
    let map = match data.range {
        Some((lo, hi)) => ScalarMap::new(lo, hi),
        None => ScalarMap::robust(data.values),
    };
    let beyond = map.beyond(data.values);
    let colors: Vec<[u8; 3]> = data.values.iter().map(|v| map.color(*v)).collect();
    let colored = color_cortex(data.cortex, data.entries, &colors, opts.patch_radius_mm)?;
    let mut scene = Scene::default();
    scene.add(colored, 1.0);

    let top = (title_px * 1.6 + fpx * 1.4) as u32;
    let bottom = (fpx * 7.3) as u32;
    let view_h = h.saturating_sub(top + bottom).max(10);
    let view_w = w / 2;
    let views = [
        (opts.views[0], [0, top, view_w, view_h]),
        (opts.views[1], [view_w, top, w - view_w, view_h]),
    ];
    let placed = render_views(ctx, renderer, &mut img, &scene, bounds, &views)?;
    let feasible = data
        .values
        .iter()
        .filter(|v| v.is_some_and(f64::is_finite))
        .count();
    for (i, pv) in placed.iter().enumerate() {
        draw_text(
            &mut img,
            view_name(opts.views[i]),
            (pv.x + pv.width / 2) as f32,
            title_px * 1.6,
            fpx,
            [70, 70, 70],
            Align::Center,
        );
    }
    let note = format!(
        "{} entries, {} with a feasible path ({:.1} %)",
        data.entries.len(),
        feasible,
        100.0 * feasible as f64 / data.entries.len().max(1) as f64
    );
    let bar_w = (w as f32 * 0.45) as i64;
    let bar_x = (w as i64 - bar_w) / 2 - (fpx * 4.0) as i64;
    let bar_y = (h - bottom) as i64 + (fpx * 0.6) as i64;
    colorbar(
        &mut img,
        bar_x,
        bar_y,
        bar_w,
        (fpx * 1.1) as i64,
        &map,
        &data.label,
        fpx,
        true,
        beyond,
    );
    draw_text(
        &mut img,
        &note,
        w as f32 / 2.0,
        h as f32 - fpx * 1.25,
        fpx * 0.85,
        [70, 70, 70],
        Align::Center,
    );
    Ok((img, placed))
}

/// One Fig. 7 panel: the cortex from two views, coloured at the entries by value,
/// with title and colour bar.
pub fn entry_map_panel(
    ctx: &GpuContext,
    renderer: &Renderer,
    data: &EntryMap,
    opts: &CortexFigureOptions,
) -> Result<RgbaImage> {
    entry_map_panel_views(ctx, renderer, data, opts).map(|(img, _)| img)
}

/// Fig. 7: the panels (usually four: feasibility / sulcal depth, distance to vessels,
/// distance to ventricles, total cost) in a 2 × 2 grid with letters a–d.
pub fn fig7(
    ctx: &GpuContext,
    renderer: &Renderer,
    panels: &[EntryMap],
    opts: &CortexFigureOptions,
) -> Result<RgbaImage> {
    let imgs = panels
        .iter()
        .map(|p| entry_map_panel(ctx, renderer, p, opts))
        .collect::<Result<Vec<_>>>()?;
    Ok(compose_grid(&imgs, 2, (opts.height / 60).max(4), true))
}
