//! Scaling stage: the same work at 1 and 2 mm.

#[allow(unused_imports)]
use super::*;

/// The scenario on the other grid: phantom at 1/2 mm, or file names `_2mm` → `_1mm`.
pub(super) fn at_resolution(scn: &Scenario, mm: u32) -> Result<Scenario> {
    let mut s = if scn.uses_phantom() {
        let mut s = scn.clone();
        s.volume.phantom_resolution_mm = mm as f64;
        s
    } else {
        let text = scn.to_toml();
        let (from, to) = if mm == 1 {
            ("_2mm", "_1mm")
        } else {
            ("_1mm", "_2mm")
        };
        Scenario::from_toml(&text.replace(from, to), &scn.base_dir)?
    };
    s.name = format!("{} ({mm} mm)", scn.name);
    s.validate()?;
    Ok(s)
}

pub(super) fn stage_scaling(
    rep: &mut BenchReport,
    scn: &Scenario,
    prep: &sweep::Prepared,
    opts: &BenchOptions,
) -> Result<Value> {
    let p = pool(opts.sweep_threads)?;
    let n_sub = if opts.quick { 8 } else { 200 };
    let ns: &[usize] = if opts.quick {
        &[100, 200]
    } else {
        &[250, 500, 1000, 2000]
    };
    let sub = subset(&prep.entries, n_sub);
    let mut by_n = Vec::new();
    reset_peak();
    for &n in ns {
        let mut w = prep.world.clone();
        w.planner.iterations = n;
        w.planner.max_iterations = n;
        let eval = CpuEvaluator::new(&w.fields, &w.cost)?;
        let (_, t) = p.install(|| {
            secs(|| sweep::plan_entries(&w, &eval, &sub, scn.planner.seed, 32, true))
        })?;
        rep.row(
            "scaling",
            format!(
                "{}, {} entries (fixed subset), {} threads",
                budget(&w.planner),
                sub.len(),
                opts.sweep_threads
            ),
            format!("{:.3} s ({} per entry)", t, ms(t / sub.len() as f64)),
        );
        by_n.push(json!({"iterations": n, "entries": sub.len(), "seconds": t,
            "ms_per_entry": t / sub.len() as f64 * 1e3}));
    }
    let peak_n = peak_mib();
    let mut by_grid = Vec::new();
    for mm in [2u32, 1] {
        reset_peak();
        let s = at_resolution(scn, mm)?;
        let (pr, t_prep) = secs(|| sweep::prepare(&s, None))?;
        let n = if opts.quick { 4 } else { n_sub };
        let sub = subset(&pr.entries, n);
        let mut w = pr.world.clone();
        if opts.quick {
            w.planner.iterations = 100;
            w.planner.max_iterations = 100;
        }
        let eval = CpuEvaluator::new(&w.fields, &w.cost)?;
        let (_, t) =
            p.install(|| secs(|| sweep::plan_entries(&w, &eval, &sub, s.planner.seed, 32, true)))?;
        let per = t / sub.len().max(1) as f64;
        rep.row(
            "scaling",
            format!(
                "{mm} mm grid ({}×{}×{}), {} of {} entries, {}",
                pr.vol.grid.dims[0],
                pr.vol.grid.dims[1],
                pr.vol.grid.dims[2],
                sub.len(),
                pr.entries.len(),
                budget(&w.planner)
            ),
            format!(
                "prepare {t_prep:.2} s; sweep {t:.3} s ({} per entry)",
                ms(per)
            ),
        );
        by_grid.push(json!({"mm": mm, "dims": pr.vol.grid.dims, "prepare_s": t_prep, "entries_total": pr.entries.len(),
            "entries": sub.len(), "iterations": w.planner.iterations, "seconds": t, "ms_per_entry": per * 1e3,
            "peak_rss_mib": peak_mib()}));
    }
    Ok(json!({"iterations": by_n, "iterations_peak_rss_mib": peak_n, "grids": by_grid}))
}
