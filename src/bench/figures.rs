//! Figures stage: offscreen rendering of Fig. 5–8.

#[allow(unused_imports)]
use super::*;

pub(super) fn stage_figures(
    rep: &mut BenchReport,
    scn: &Scenario,
    prep: &sweep::Prepared,
    gpu: Option<&GpuContext>,
    costs: &[Option<f64>],
) -> Result<Value> {
    use crate::render::{figures, renderer::Renderer};
    reset_peak();
    let Some(ctx) = gpu else {
        rep.row("figures", "Fig. 7 panel", "skipped: no GPU adapter");
        return Ok(json!({"skipped": "no GPU adapter"}));
    };
    // The cortex exactly as `figures` builds it.
    let (cortex, t_mesh) =
        secs(|| crate::render::figures::from_sweep::cortex_mesh(scn, &prep.vol))?;
    let (renderer, t_init) = secs(|| Renderer::new(ctx))?;
    let pos: Vec<DVec3> = prep.entries.iter().map(|e| e.pos).collect();
    let data = figures::EntryMap {
        cortex: &cortex,
        entries: &pos,
        values: costs,
        title: "Total cost".into(),
        label: "cost".into(),
        range: None,
    };
    let o = figures::CortexFigureOptions::default();
    let (img, t_first) = secs(|| figures::entry_map_panel(ctx, &renderer, &data, &o))?;
    let (_, t_panel) = secs(|| figures::entry_map_panel(ctx, &renderer, &data, &o))?;
    if img.width() != o.width || img.height() != o.height {
        rep.failed_checks.push("figure_size".into());
    }
    rep.row(
        "figures",
        format!("cortex mesh ({} triangles)", cortex.triangle_count()),
        ms(t_mesh),
    );
    rep.row(
        "figures",
        format!("Fig. 7 panel {}×{} (first / next)", o.width, o.height),
        format!(
            "{} / {} (renderer init {})",
            ms(t_first),
            ms(t_panel),
            ms(t_init)
        ),
    );
    Ok(
        json!({"mesh_s": t_mesh, "triangles": cortex.triangle_count(), "renderer_init_s": t_init,
        "first_panel_s": t_first, "panel_s": t_panel, "width": o.width, "height": o.height,
        "peak_rss_mib": peak_mib()}),
    )
}
