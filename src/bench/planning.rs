//! Planning stage: line, arc and RRT* per entry, against the paper's per-entry times.

#[allow(unused_imports)]
use super::*;

/// The paper's RRT* timing (1.4 s per entry) is for N = 1000 iterations.
const PAPER_RRT_ITERATIONS: usize = 1000;

pub(super) fn stage_planning(
    rep: &mut BenchReport,
    world: &World,
    entries: &[Entry],
    quick: bool,
) -> Result<Value> {
    reset_peak();
    let n = if quick { 3 } else { 50 };
    let iters = if quick { 200 } else { PAPER_RRT_ITERATIONS };
    let sel = subset(entries, n);
    let mut w = world.clone();
    w.planner.iterations = iters;
    let one = pool(1)?;
    let eval = CpuEvaluator::new(&w.fields, &w.cost)?;
    let (t_lc, t_rrt, feasible) = one.install(|| -> Result<(f64, f64, usize)> {
        let mut t_lc = 0.0;
        let mut t_rrt = 0.0;
        let mut feasible = 0;
        let mut tmp = Vec::new();
        for e in &sel {
            let t = Instant::now();
            let mut qs = vec![planner::linear::query(&w, e.pos)];
            qs.extend(planner::curve::query(&w, e.pos, e.headings[0]));
            eval.evaluate(&qs, &mut tmp)?;
            t_lc += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let o = planner::plan_one(
                &w,
                &eval,
                e.pos,
                e.headings[0],
                sweep::entry_seed(w.planner.seed, e.id, 0),
            )?;
            t_rrt += t.elapsed().as_secs_f64();
            feasible += usize::from(o.rrt.is_some());
        }
        Ok((t_lc / sel.len() as f64, t_rrt / sel.len() as f64, feasible))
    })?;
    rep.row(
        "planning",
        format!("LinearPath + CurvePath per entry ({} entries)", sel.len()),
        format!(
            "{} ({:.0}× the paper's 7 ms)",
            ms(t_lc),
            PAPER_LINE_CURVE_S / t_lc
        ),
    );
    rep.row(
        "planning",
        format!("Alg. 1 with RRT* N = {iters}, 1 thread, per entry"),
        if iters == PAPER_RRT_ITERATIONS {
            format!(
                "{} ({:.0}× the paper's 1.4 s at the same N; target > 100×); {feasible} feasible",
                ms(t_rrt),
                PAPER_RRT_S / t_rrt
            )
        } else {
            format!(
                "{}; {feasible} feasible (no ratio: the paper's 1.4 s is for N = {PAPER_RRT_ITERATIONS})",
                ms(t_rrt)
            )
        },
    );
    rep.row("planning", "note", "the paper's hardware is unknown");
    Ok(
        json!({"entries": sel.len(), "iterations": iters, "line_curve_s_per_entry": t_lc,
        "rrt_s_per_entry": t_rrt, "rrt_feasible": feasible,
        "ratio_vs_paper_line_curve": PAPER_LINE_CURVE_S / t_lc,
        "ratio_vs_paper_rrt": (iters == PAPER_RRT_ITERATIONS).then(|| PAPER_RRT_S / t_rrt),
        "paper_hardware": "unknown", "peak_rss_mib": peak_mib()}),
    )
}
