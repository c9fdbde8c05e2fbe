//! Sweep stage: the exhaustive entry search on the CPU and the GPU.

#[allow(unused_imports)]
use super::*;

/// Sweep timing; also returns the best cost per entry (for the figure stage).
pub(super) fn stage_sweep(
    rep: &mut BenchReport,
    scn: &Scenario,
    prep: &sweep::Prepared,
    gpu: Option<&GpuContext>,
    opts: &BenchOptions,
) -> Result<(Value, Vec<Option<f64>>)> {
    reset_peak();
    let world = &prep.world;
    let entries: Vec<Entry> = if opts.quick {
        subset(&prep.entries, 24)
    } else {
        prep.entries.clone()
    };
    // The scenario's model and the other one, interleaved twice in this one run (the
    // faster of each pair is kept: the machine may be shared).
    let mut other = world.clone();
    other.cost.clearance = match world.cost.clearance {
        Clearance::Exact => Clearance::Bound,
        Clearance::Bound => Clearance::Exact,
    };
    let p = pool(opts.sweep_threads)?;
    let run = |w: &World| -> Result<(Vec<sweep::JournalLine>, f64)> {
        let eval = CpuEvaluator::new(&w.fields, &w.cost)?;
        p.install(|| secs(|| sweep::plan_entries(w, &eval, &entries, scn.planner.seed, 32, true)))
    };
    let mut t_main = f64::INFINITY;
    let mut t_other = f64::INFINITY;
    let mut lines = Vec::new();
    let mut other_lines = Vec::new();
    for _ in 0..2 {
        let (l, t) = run(world)?;
        t_main = t_main.min(t);
        lines = l;
        let (l, t) = run(&other)?;
        t_other = t_other.min(t);
        other_lines = l;
    }
    let t_cpu = t_main;
    let per = t_cpu / entries.len() as f64;
    let feasible = lines.iter().filter(|l| l.row.cost.is_some()).count();
    let (exact_lines, bound_lines, t_exact, t_bound) = match world.cost.clearance {
        Clearance::Exact => (&lines, &other_lines, t_main, t_other),
        Clearance::Bound => (&other_lines, &lines, t_other, t_main),
    };
    let count = |ls: &[sweep::JournalLine], f: &dyn Fn(&sweep::EntryRow) -> bool| {
        ls.iter().filter(|l| f(&l.row)).count()
    };
    let n = entries.len() as f64;
    for (name, ls, t) in [
        ("exact", exact_lines, t_exact),
        ("bound only", bound_lines, t_bound),
    ] {
        rep.row(
            "sweep",
            format!(
                "clearance {name}, CPU, {} threads, {} entries",
                opts.sweep_threads,
                entries.len()
            ),
            format!(
                "{:.3} s, {} per entry (best of 2); straight {} ({:.1} %), any path {} ({:.1} %)",
                t,
                ms(t / n),
                count(ls, &|r| r.line_feasible),
                100.0 * count(ls, &|r| r.line_feasible) as f64 / n,
                count(ls, &|r| r.feasible()),
                100.0 * count(ls, &|r| r.feasible()) as f64 / n,
            ),
        );
    }
    let ratio = t_exact / t_bound;
    rep.row(
        "sweep",
        format!(
            "exact / bound-only wall time per entry{}",
            target(opts.quick, "≤ 1.5")
        ),
        format!("{ratio:.2}"),
    );
    // Reported clearances: every path of the exact sweep clears r_c, and on a subset
    // the reported minimum equals brute force at 0.1 mm samples (to 0.01 mm).
    let r_c = world.cost.r_c;
    let worst = exact_lines
        .iter()
        .flat_map(|l| l.row.min_dist_mm.iter().flatten().copied())
        .fold(f64::INFINITY, f64::min);
    let mut ex_world = world.clone();
    ex_world.cost.clearance = Clearance::Exact;
    let ex_eval = CpuEvaluator::new(&ex_world.fields, &ex_world.cost)?;
    let brute = crate::cost::brute::BruteEvaluator::new(scn, &prep.vol, &scn.cost)?;
    let sub = subset(&entries, if opts.quick { 6 } else { 120 });
    let tasks: Vec<(DVec3, DVec3, u64)> = sub
        .iter()
        .map(|e| {
            (
                e.pos,
                e.headings[0],
                sweep::entry_seed(scn.planner.seed, e.pos, 0),
            )
        })
        .collect();
    let outs = planner::plan_lockstep(&ex_world, &ex_eval, &tasks, 32)?;
    let (mut checked, mut max_err) = (0usize, 0f64);
    for o in &outs {
        for p in [&o.line, &o.curve, &o.rrt].into_iter().flatten() {
            for (c, &m) in p.min_dist.iter().enumerate() {
                let b = brute.sampled_min(c, &p.arcs, 0.1, m + 0.5);
                max_err = max_err.max((m - b).abs());
                checked += 1;
            }
        }
    }
    rep.row(
        "sweep",
        "check reported clearances (exact)",
        format!(
            "smallest over all feasible entries {worst:.4} mm (r_c = {r_c}); {checked} path minima of {} entries vs brute force every 0.1 mm: max |Δ| {max_err:.4} mm: {}",
            sub.len(),
            if worst > r_c && max_err <= 0.01 { "ok" } else { "FAIL" }
        ),
    );
    if !(worst > r_c && max_err <= 0.01) {
        rep.failed_checks.push("sweep_exact_clearance".into());
    }
    let clearance_json = json!({
        "smallest_reported_mm": worst, "paths_checked": checked, "max_abs_error_vs_brute_mm": max_err,
        "exact": {"seconds": t_exact, "ms_per_entry": t_exact / n * 1e3,
            "straight": count(exact_lines, &|r| r.line_feasible), "any": count(exact_lines, &|r| r.feasible())},
        "bound": {"seconds": t_bound, "ms_per_entry": t_bound / n * 1e3,
            "straight": count(bound_lines, &|r| r.line_feasible), "any": count(bound_lines, &|r| r.feasible())},
        "ratio_exact_over_bound": ratio, "target_ratio": (!opts.quick).then_some(1.5),
    });
    rep.row(
        "sweep",
        format!(
            "CPU ({}), {} threads, {} entries, {}",
            world.cost.clearance.name(),
            opts.sweep_threads,
            entries.len(),
            budget(&world.planner)
        ),
        format!(
            "{:.3} s: {:.1} entries/s, {} per entry{}; {feasible} feasible",
            t_cpu,
            1.0 / per,
            ms(per),
            // The target is the whole real 2 mm STN case's.
            if scn.name == "mni-stn-left-2mm" {
                target(opts.quick, "< 10 ms")
            } else {
                String::new()
            }
        ),
    );
    let peak_cpu = peak_mib();
    let mut gpu_json = Value::Null;
    if let Some(ctx) = gpu {
        reset_peak();
        let n = if opts.quick {
            6
        } else if ctx.is_software() {
            32
        } else {
            entries.len()
        };
        let sub = subset(&entries, n);
        let g = GpuEvaluator::new(ctx, &world.fields, &world.cost)?;
        let (glines, t) =
            secs(|| sweep::plan_entries(world, &g, &sub, scn.planner.seed, 256, false))?;
        // Same seeds and (to 1e-5) the same numbers: feasibility should match the CPU's.
        let cpu_of: std::collections::HashMap<usize, bool> = lines
            .iter()
            .map(|l| (l.row.id, l.row.cost.is_some()))
            .collect();
        let same = glines
            .iter()
            .filter(|l| cpu_of.get(&l.row.id) == Some(&l.row.cost.is_some()))
            .count();
        rep.row(
            "sweep",
            format!(
                "GPU evaluator ({}), {} entries{}",
                ctx.info.name,
                sub.len(),
                if sub.len() < entries.len() {
                    " (subset)"
                } else {
                    ""
                }
            ),
            format!(
                "{:.3} s: {:.1} entries/s, {} per entry; feasibility equal to CPU on {same}/{}",
                t,
                sub.len() as f64 / t,
                ms(t / sub.len() as f64),
                sub.len()
            ),
        );
        gpu_json = json!({"entries": sub.len(), "seconds": t, "entries_per_s": sub.len() as f64 / t,
            "feasibility_equal_to_cpu": same, "peak_rss_mib": peak_mib()});
    }
    let mut costs = vec![None; prep.entries.len()];
    let pos_of: std::collections::HashMap<usize, usize> = prep
        .entries
        .iter()
        .enumerate()
        .map(|(i, e)| (e.id, i))
        .collect();
    for l in &lines {
        if let Some(&i) = pos_of.get(&l.row.id) {
            costs[i] = l.row.cost;
        }
    }
    let json = json!({
        "clearance": clearance_json,
        "cpu": {"threads": opts.sweep_threads, "entries": entries.len(), "iterations": world.planner.iterations,
            "seconds": t_cpu, "entries_per_s": 1.0 / per, "ms_per_entry": per * 1e3, "feasible": feasible,
            "peak_rss_mib": peak_cpu},
        "gpu": gpu_json,
    });
    Ok((json, costs))
}
