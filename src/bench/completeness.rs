//! Completeness stage (D14, D17): on a fixed subset of the real 2 mm STN case, the
//! feasible count, median best cost and wall time of the paper's method (Alg. 1) at
//! fixed budgets N = 1000, 3000, 10000 and with the D14 budget policy, and of the
//! default map search (D17) with its stages (cost-to-go field, per-entry search, line
//! and arc, RRT* where the search ran out of budget), in one run; and how the default
//! compares with the fixed N = 10000 search (feasible set contained, cost ratio, time
//! against fixed N = 1000).

#[allow(unused_imports)]
use super::*;
use rayon::prelude::*;

/// Every `STRIDE`-th entry of the real case (the `entry.stride = 4` subset the targets
/// are set on).
const STRIDE: usize = 4;

/// Runs of fixed N = 1000 and of the default policy, alternated; the fastest is kept.
const REPEATS: usize = 3;

/// The scenario of the real 2 mm STN case: `scn` itself when it is that case, else the
/// shipped file of the source tree.
fn real_case(scn: &Scenario) -> Result<Scenario> {
    if scn.name == "mni-stn-left-2mm" {
        return Ok(scn.clone());
    }
    let p =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/mni-stn-left-2mm.toml");
    Scenario::load(&p)
}

/// One budget's run over the subset.
struct Run {
    label: String,
    method: PlanMethod,
    n: usize,
    m: usize,
    seconds: f64,
    cost: Vec<Option<f64>>,
    iterations: Vec<usize>,
}

impl Run {
    fn feasible(&self) -> usize {
        self.cost.iter().filter(|c| c.is_some()).count()
    }
    fn median_cost(&self) -> Option<f64> {
        let mut c: Vec<f64> = self.cost.iter().flatten().copied().collect();
        c.sort_by(f64::total_cmp);
        median(&c)
    }
}

fn median(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        None
    } else if n % 2 == 1 {
        Some(sorted[n / 2])
    } else {
        Some(0.5 * (sorted[n / 2 - 1] + sorted[n / 2]))
    }
}

pub(super) fn stage_completeness(
    rep: &mut BenchReport,
    scn: &Scenario,
    opts: &BenchOptions,
) -> Result<Value> {
    reset_peak();
    let real = match real_case(scn) {
        Ok(s) => s,
        Err(e) => {
            rep.row("completeness", "skipped", format!("{e}"));
            return Ok(json!({"skipped": e.to_string()}));
        }
    };
    let prep = match sweep::prepare(&real, None) {
        Ok(p) => p,
        Err(e) => {
            rep.row("completeness", "skipped", format!("{e}"));
            return Ok(json!({"skipped": e.to_string()}));
        }
    };
    let entries: Vec<Entry> = if opts.quick {
        subset(&prep.entries, 6)
    } else {
        prep.entries.iter().step_by(STRIDE).cloned().collect()
    };
    let scale = if opts.quick { 10 } else { 1 };
    let default_m = real.planner.max_iterations / scale;
    let paper = PlanMethod::Paper;
    let budgets: Vec<(String, PlanMethod, usize, usize)> = vec![
        ("paper, fixed".into(), paper, 1000 / scale, 1000 / scale),
        ("paper, fixed".into(), paper, 3000 / scale, 3000 / scale),
        ("paper, fixed".into(), paper, 10000 / scale, 10000 / scale),
        ("paper, D14 budget".into(), paper, 1000 / scale, default_m),
        (
            "default (map search and exchange)".into(),
            PlanMethod::Map,
            1000 / scale,
            default_m,
        ),
    ];
    let p = pool(opts.sweep_threads)?;
    let eval = CpuEvaluator::new(&prep.world.fields, &prep.world.cost)?;
    // The two budgets whose times are compared (fixed N = 1000 and the default policy)
    // run alternately `REPEATS` times and keep their fastest time, as their sweeps are
    // short against the machine's noise; the longer budgets run once. Every repeat
    // gives the same results (the runs are deterministic); the first is kept.
    let repeats = if opts.quick { 1 } else { REPEATS };
    let mut runs: Vec<Run> = Vec::new();
    for round in 0..repeats {
        for (i, (label, method, n, m)) in budgets.iter().enumerate() {
            let timed = i == 0 || i == 4;
            if round > 0 && !timed {
                continue;
            }
            let mut w = prep.world.clone();
            w.planner.iterations = *n;
            w.planner.max_iterations = *m;
            w.planner.method = *method;
            // The default includes its neighbour exchange over the subset (D17).
            let (lines, t) = p.install(|| {
                secs(|| -> Result<_> {
                    let mut l =
                        sweep::plan_entries(&w, &eval, &entries, real.planner.seed, 32, true)?;
                    sweep::exchange::apply(&w, &eval, &mut l)?;
                    Ok(l)
                })
            })?;
            if round > 0 {
                let r = &mut runs[i];
                r.seconds = r.seconds.min(t);
                continue;
            }
            let label = if timed && repeats > 1 {
                format!("{label} (fastest of {repeats})")
            } else {
                label.clone()
            };
            runs.push(Run {
                label,
                method: *method,
                n: *n,
                m: *m,
                seconds: t,
                cost: lines.iter().map(|l| l.row.cost).collect(),
                iterations: lines.iter().map(|l| l.row.iterations_used).collect(),
            });
        }
    }
    let k = entries.len();
    let mut by_run = Vec::new();
    for r in &runs {
        let per = r.seconds / k as f64;
        let mean_it = r.iterations.iter().sum::<usize>() as f64 / k as f64;
        rep.row(
            "completeness",
            format!(
                "{}{} ({} entries, {} threads)",
                r.label,
                if r.method == PlanMethod::Paper {
                    format!(", N = {}, max = {}", r.n, r.m)
                } else {
                    String::new()
                },
                k,
                opts.sweep_threads
            ),
            format!(
                "{} feasible, median best cost {}, {:.2} s ({} per entry), {:.0} iterations per entry",
                r.feasible(),
                r.median_cost().map_or("-".into(), |c| format!("{c:.4}")),
                r.seconds,
                ms(per),
                mean_it
            ),
        );
        by_run.push(
            json!({"policy": r.label, "method": r.method.name(), "iterations": r.n, "max_iterations": r.m,
            "entries": k, "feasible": r.feasible(), "median_best_cost": r.median_cost(),
            "seconds": r.seconds, "seconds_per_entry": per, "mean_iterations": mean_it}),
        );
    }
    let (f1, f10, def) = (&runs[0], &runs[2], &runs[4]);
    let stages = map_stages(rep, &prep.world, &eval, &entries, real.planner.seed, &p)?;
    // The default against the fixed N = 10000 search.
    let reach: Vec<usize> = (0..k).filter(|&i| f10.cost[i].is_some()).collect();
    let kept = reach.iter().filter(|&&i| def.cost[i].is_some()).count();
    let contained = if reach.is_empty() {
        1.0
    } else {
        kept as f64 / reach.len() as f64
    };
    let mut ratios: Vec<f64> = (0..k)
        .filter_map(|i| Some(def.cost[i]? / f10.cost[i]?))
        .collect();
    ratios.sort_by(f64::total_cmp);
    let med = median(&ratios);
    let p90 = (!ratios.is_empty()).then(|| ratios[(ratios.len() * 9 / 10).min(ratios.len() - 1)]);
    let time_ratio = def.seconds / f1.seconds;
    let t10 = f10.seconds / f1.seconds;
    // The targets are the full run's (every fourth entry, N up to 10000); `--quick`'s six
    // entries at a tenth of the budgets are compared with none.
    let q = opts.quick;
    rep.row(
        "completeness",
        format!(
            "default vs paper, fixed N = {}: feasible set contained",
            f10.n
        ),
        format!(
            "{:.1} % ({kept} of {}){}",
            100.0 * contained,
            reach.len(),
            target(q, "≥ 99.5 %")
        ),
    );
    rep.row(
        "completeness",
        format!("default / paper, fixed N = {}: best-cost ratio", f10.n),
        format!(
            "median {}, p90 {} over {} entries feasible in both{}",
            med.map_or("-".into(), |x| format!("{x:.4}")),
            p90.map_or("-".into(), |x| format!("{x:.4}")),
            ratios.len(),
            target(q, "median ≤ 1.00, p90 ≤ 1.02")
        ),
    );
    rep.row(
        "completeness",
        format!("wall time, default / paper, fixed N = {}", f1.n),
        format!("{time_ratio:.2}×{}", target(q, "≤ 0.5×")),
    );
    rep.row(
        "completeness",
        format!(
            "wall time per entry, paper, fixed N = {} / N = {}",
            f10.n, f1.n
        ),
        format!("{t10:.1}×{}", target(q, "≤ 12×")),
    );
    Ok(
        json!({"scenario": real.name, "stride": if opts.quick { Value::Null } else { json!(STRIDE) },
        "entries": k, "runs": by_run,
        "default_vs_fixed_max": {"fixed_feasible": reach.len(), "default_feasible_of_those": kept,
            "contained": contained, "median_cost_ratio": med, "p90_cost_ratio": p90,
            "entries_compared": ratios.len()},
        "time_ratio_default_vs_fixed_1000": time_ratio,
        "time_ratio_fixed_10000_vs_1000": t10,
        "map_stages": stages,
        "peak_rss_mib": peak_mib()}),
    )
}

/// The map search's stages on the subset, each timed alone: the cost-to-go field and
/// goal points (once per target), the per-entry search, line and arc, and RRT* where
/// the search ran out of budget without a path.
fn map_stages(
    rep: &mut BenchReport,
    world: &World,
    eval: &CpuEvaluator,
    entries: &[Entry],
    seed: u64,
    pool: &rayon::ThreadPool,
) -> Result<Value> {
    use crate::planner::map::{search_lockstep, MapParams, MapShared, SearchEnd};
    let mut w = world.clone();
    w.planner.method = PlanMethod::Map;
    let (shared, t_prep) = secs(|| Ok(MapShared::new(&w, MapParams::for_world(&w))))?;
    let poses: Vec<(DVec3, DVec3)> = entries.iter().map(|e| (e.pos, e.headings[0])).collect();
    let (outs, t_search) = pool.install(|| {
        secs(|| {
            let parts: Vec<Result<Vec<_>>> = poses
                .par_chunks(32)
                .map(|c| search_lockstep(&w, &shared, eval, c, 32))
                .collect();
            let mut v = Vec::new();
            for p in parts {
                v.extend(p?);
            }
            Ok(v)
        })
    })?;
    let (_, t_lc) = secs(|| {
        let mut qs = Vec::new();
        for &(e, h) in &poses {
            qs.push(crate::planner::linear::query(&w, e));
            qs.extend(crate::planner::curve::query(&w, e, h));
        }
        let mut r = Vec::new();
        eval.evaluate(&qs, &mut r)?;
        Ok(r.len())
    })?;
    let rerun: Vec<(DVec3, DVec3, u64)> = entries
        .iter()
        .zip(&outs)
        .filter(|(_, o)| o.path.is_none() && o.end == SearchEnd::Budget)
        .map(|(e, _)| {
            (
                e.pos,
                e.headings[0],
                crate::sweep::entry_seed(seed, e.pos, 0),
            )
        })
        .collect();
    let mut wp = w.clone();
    wp.planner.method = PlanMethod::Paper;
    let (_, t_rrt) = pool.install(|| {
        secs(|| crate::planner::plan_lockstep(&wp, eval, &rerun, 32).map(|v| v.len()))
    })?;
    let edges: u64 = outs.iter().map(|o| o.edges_evaluated).sum();
    let k = entries.len().max(1);
    rep.row(
        "completeness",
        "map search stages".to_string(),
        format!(
            "cost-to-go field {:.3} s (once), search {:.2} s ({} per entry, {:.0} edges per entry), line + arc {:.3} s, RRT* on {} entries out of budget {:.2} s",
            t_prep,
            t_search,
            ms(t_search / k as f64),
            edges as f64 / k as f64,
            t_lc,
            rerun.len(),
            t_rrt
        ),
    );
    Ok(
        json!({"cost_to_go_seconds": t_prep, "search_seconds": t_search,
        "edges_per_entry": edges as f64 / k as f64, "line_arc_seconds": t_lc,
        "rrt_entries": rerun.len(), "rrt_seconds": t_rrt}),
    )
}
