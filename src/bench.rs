//! `needleplan bench`: every speed figure of the project from one process, as a table
//! and as JSON, with the agreement checks of the fast evaluators against a literal
//! brute-force baseline (issue 7).
//!
//! Stages: machine, prepare, EDT, edge evaluation, planning, sweep, figures, scaling.
//! Each stage records its wall time and its peak resident set (VmHWM, reset before the
//! stage through `/proc/self/clear_refs` where the kernel allows it).

use std::sync::Mutex;
use std::time::Instant;

use glam::DVec3;
use rand::{RngExt, SeedableRng};
use serde_json::{json, Map, Value};

use crate::cost::brute::BruteEvaluator;
use crate::cost::{CpuEvaluator, EdgeEval, EdgeEvaluator, EdgeQuery, GpuEvaluator};
use crate::error::{Error, Result};
use crate::field::{self, cpu, EdtPipeline};
use crate::gpu::GpuContext;
use crate::planner::{self, World};
use crate::scenario::Scenario;
use crate::sweep::{self, Entry};
use crate::volume::Grid;

/// The paper's time per entry for LinearPath + CurvePath (s); hardware unknown.
pub const PAPER_LINE_CURVE_S: f64 = 7e-3;
/// The paper's time per entry for RRT* with N = 1000 (s); hardware unknown.
pub const PAPER_RRT_S: f64 = 1.4;

/// What to run.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Small sizes: every stage runs and is checked, timings mean little.
    pub quick: bool,
    /// Threads of the CPU sweep (the machine has 2).
    pub sweep_threads: usize,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            quick: false,
            sweep_threads: 2,
        }
    }
}

/// The result: JSON document and table rows `(stage, quantity, value)`.
#[derive(Debug, Default)]
pub struct BenchReport {
    pub json: Map<String, Value>,
    pub rows: Vec<[String; 3]>,
    /// Names of the agreement checks that failed (empty: all passed).
    pub failed_checks: Vec<String>,
}

impl BenchReport {
    fn row(&mut self, stage: &str, what: impl Into<String>, value: impl Into<String>) {
        self.rows
            .push([stage.to_string(), what.into(), value.into()]);
    }

    /// The table as text.
    pub fn table(&self) -> String {
        let w0 = self
            .rows
            .iter()
            .map(|r| r[0].chars().count())
            .max()
            .unwrap_or(0);
        let w1 = self
            .rows
            .iter()
            .map(|r| r[1].chars().count())
            .max()
            .unwrap_or(0);
        let mut s = String::new();
        let mut last = "";
        for r in &self.rows {
            let stage = if r[0] == last { "" } else { r[0].as_str() };
            last = r[0].as_str();
            s.push_str(&format!(
                "{stage:<w0$}  {:<w1$}  {}\n",
                r[1],
                r[2],
                w0 = w0,
                w1 = w1
            ));
        }
        s
    }
}

fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// VmHWM in MiB, when /proc tells it.
fn peak_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn secs<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let t = Instant::now();
    let v = f()?;
    Ok((v, t.elapsed().as_secs_f64()))
}

fn si(x: f64) -> String {
    let a = x.abs();
    if a >= 1e9 {
        format!("{:.2} G", x / 1e9)
    } else if a >= 1e6 {
        format!("{:.2} M", x / 1e6)
    } else if a >= 1e3 {
        format!("{:.2} k", x / 1e3)
    } else {
        format!("{x:.2} ")
    }
}

fn ms(s: f64) -> String {
    format!("{:.3} ms", s * 1e3)
}

fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Input(format!("cannot build a thread pool: {e}")))
}

/// Every `len / n`-th entry, at most `n` of them (a fixed, spread subset).
fn subset(entries: &[Entry], n: usize) -> Vec<Entry> {
    let step = (entries.len() / n.max(1)).max(1);
    entries.iter().step_by(step).take(n).cloned().collect()
}

/// An evaluator that keeps every query it sees.
struct Recorder<'a> {
    inner: &'a (dyn EdgeEvaluator + Sync),
    log: Mutex<Vec<EdgeQuery>>,
}

impl EdgeEvaluator for Recorder<'_> {
    fn evaluate(&self, edges: &[EdgeQuery], out: &mut Vec<EdgeEval>) -> Result<()> {
        self.log
            .lock()
            .map_err(|_| Error::Input("edge recorder poisoned".into()))?
            .extend_from_slice(edges);
        self.inner.evaluate(edges, out)
    }
}

/// Runs the benchmark of `scn` (checked scenario). `gpu`: the context to measure, or
/// `None` when there is no adapter.
pub fn run(scn: &Scenario, gpu: Option<&GpuContext>, opts: &BenchOptions) -> Result<BenchReport> {
    let mut rep = BenchReport::default();
    let q = opts.quick;
    rep.json.insert("scenario".into(), json!(scn.name));
    rep.json.insert("quick".into(), json!(q));

    // ---------------- machine
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let adapter = gpu.map(|c| {
        json!({
            "name": c.info.name,
            "backend": format!("{:?}", c.info.backend),
            "device_type": format!("{:?}", c.info.device_type),
            "software": c.is_software(),
        })
    });
    rep.row("machine", "CPU", format!("{cpu_model}, {threads} threads"));
    rep.row(
        "machine",
        "GPU adapter",
        gpu.map_or("none (GPU stages skipped)".into(), |c| c.describe()),
    );
    rep.json.insert(
        "machine".into(),
        json!({"cpu": cpu_model, "threads": threads, "adapter": adapter}),
    );

    // ---------------- prepare (fields, world, entries)
    reset_peak();
    let (prep, t_prep) = secs(|| sweep::prepare(scn, None))?;
    let grid = prep.vol.grid.clone();
    rep.row(
        "prepare",
        format!(
            "load + fields + sulcal depth + world + entries ({}×{}×{})",
            grid.dims[0], grid.dims[1], grid.dims[2]
        ),
        format!("{:.3} s, {} entries", t_prep, prep.entries.len()),
    );
    rep.json.insert(
        "prepare".into(),
        json!({"seconds": t_prep, "entries": prep.entries.len(), "dims": grid.dims,
               "peak_rss_mib": peak_mib()}),
    );
    if prep.entries.is_empty() {
        return Err(Error::Input("the scenario has no entry candidates".into()));
    }

    let s = stage_edt(&mut rep, scn, &prep.vol, gpu, q)?;
    rep.json.insert("edt".into(), s);
    let s = stage_edges(&mut rep, scn, &prep, gpu, q)?;
    rep.json.insert("edges".into(), s);
    let s = stage_planning(&mut rep, &prep.world, &prep.entries, q)?;
    rep.json.insert("planning".into(), s);
    let (s, costs) = stage_sweep(&mut rep, scn, &prep, gpu, opts)?;
    rep.json.insert("sweep".into(), s);
    let s = stage_figures(&mut rep, scn, &prep, gpu, &costs)?;
    rep.json.insert("figures".into(), s);
    let s = stage_scaling(&mut rep, scn, &prep, opts)?;
    rep.json.insert("scaling".into(), s);
    for st in [
        "prepare", "edt", "edges", "planning", "sweep", "figures", "scaling",
    ] {
        let peak = |v: &Value| v.get("peak_rss_mib").and_then(Value::as_f64);
        let v = rep.json.get(st).cloned().unwrap_or(Value::Null);
        let p = peak(&v)
            .or_else(|| v.get("cpu").and_then(peak))
            .or_else(|| v.get("iterations_peak_rss_mib").and_then(Value::as_f64));
        let text = p.map_or("unknown".to_string(), |m| format!("{m:.0} MiB"));
        rep.row("peak memory", format!("{st} (VmHWM)"), text);
    }
    rep.json
        .insert("failed_checks".into(), json!(rep.failed_checks.clone()));
    rep.json
        .insert("checks_passed".into(), json!(rep.failed_checks.is_empty()));
    Ok(rep)
}

fn stage_edt(
    rep: &mut BenchReport,
    scn: &Scenario,
    vol: &crate::LabelVolume,
    gpu: Option<&GpuContext>,
    quick: bool,
) -> Result<Value> {
    reset_peak();
    let pipe = gpu.map(EdtPipeline::new).transpose()?;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let n = if quick { 96 } else { 256 };
    let rgrid = Grid::axis_aligned([n; 3], DVec3::ONE, DVec3::ZERO);
    let rmask: Vec<bool> = (0..rgrid.len())
        .map(|_| rng.random::<f64>() < 1e-3)
        .collect();
    let mut cases: Vec<(String, &Grid, Vec<bool>)> = scn
        .labels
        .obstacles
        .iter()
        .map(|c| {
            (
                format!("scenario/{}", c.name),
                &vol.grid,
                vol.mask_of(&c.labels),
            )
        })
        .collect();
    cases.push((format!("random {n}³ (0.1 % features)"), &rgrid, rmask));
    let mut out = Vec::new();
    let mut gpu_max_diff = 0.0f64;
    let reps = if quick { 1 } else { 3 };
    for (name, g, mask) in &cases {
        let mut t_cpu = f64::INFINITY;
        let mut d_cpu = Vec::new();
        for _ in 0..reps {
            let (d, t) = secs(|| cpu::edt(mask, g))?;
            t_cpu = t_cpu.min(t);
            d_cpu = d;
        }
        let mut t_gpu = None;
        if let (Some(ctx), Some(p)) = (gpu, &pipe) {
            let mut best = f64::INFINITY;
            for _ in 0..reps {
                let (d, t) = secs(|| p.run(ctx, mask, g))?;
                best = best.min(t);
                for (a, b) in d.iter().zip(&d_cpu) {
                    gpu_max_diff = gpu_max_diff.max((*a as f64 - *b as f64).abs());
                }
            }
            t_gpu = Some(best);
        }
        let vox = g.len() as f64;
        rep.row(
            "edt",
            format!("{name} CPU"),
            format!("{} ({}voxels/s)", ms(t_cpu), si(vox / t_cpu)),
        );
        if let Some(t) = t_gpu {
            rep.row(
                "edt",
                format!("{name} GPU"),
                format!("{} ({}voxels/s)", ms(t), si(vox / t)),
            );
        }
        out.push(json!({"case": name, "voxels": g.len(), "cpu_s": t_cpu,
            "cpu_voxels_per_s": vox / t_cpu, "gpu_s": t_gpu,
            "gpu_voxels_per_s": t_gpu.map(|t| vox / t)}));
    }
    let (_, t_all_cpu) = secs(|| field::compute_fields(scn, vol, None))?;
    let t_all_gpu = match gpu {
        Some(ctx) => Some(secs(|| field::compute_fields(scn, vol, Some(ctx)))?.1),
        None => None,
    };
    let nvox = (vol.grid.len() * scn.labels.obstacles.len()) as f64;
    rep.row(
        "edt",
        "all classes CPU (compute_fields)",
        format!("{} ({}voxels/s)", ms(t_all_cpu), si(nvox / t_all_cpu)),
    );
    if let Some(t) = t_all_gpu {
        rep.row(
            "edt",
            "all classes GPU (compute_fields)",
            format!("{} ({}voxels/s)", ms(t), si(nvox / t)),
        );
        let ok = gpu_max_diff <= 1e-3;
        rep.row(
            "edt",
            "check GPU = CPU",
            format!(
                "max |Δd| {gpu_max_diff:.2e} mm: {}",
                if ok { "ok" } else { "FAIL" }
            ),
        );
        if !ok {
            rep.failed_checks.push("edt_gpu_cpu".into());
        }
    }
    Ok(
        json!({"cases": out, "all_classes_cpu_s": t_all_cpu, "all_classes_gpu_s": t_all_gpu,
        "gpu_max_abs_diff_mm": gpu.map(|_| gpu_max_diff), "peak_rss_mib": peak_mib()}),
    )
}

fn stage_edges(
    rep: &mut BenchReport,
    scn: &Scenario,
    prep: &sweep::Prepared,
    gpu: Option<&GpuContext>,
    quick: bool,
) -> Result<Value> {
    reset_peak();
    let world = &prep.world;
    let cpu_eval = CpuEvaluator::new(&world.fields, &world.cost)?;
    let rec = Recorder {
        inner: &cpu_eval,
        log: Mutex::new(Vec::new()),
    };
    let n_entries = if quick { 4 } else { 36 };
    let tasks: Vec<(DVec3, DVec3, u64)> = subset(&prep.entries, n_entries)
        .iter()
        .map(|e| {
            (
                e.pos,
                e.headings[0],
                sweep::entry_seed(world.planner.seed, e.id, 0),
            )
        })
        .collect();
    planner::plan_lockstep(world, &rec, &tasks, 32)?;
    let edges = rec
        .log
        .into_inner()
        .map_err(|_| Error::Input("edge recorder poisoned".into()))?;
    if edges.is_empty() {
        return Err(Error::Input("the sweep proposed no edges".into()));
    }
    // CPU, one thread (edge by edge), and CPU batch on all threads.
    let (cpu_out, t_cpu1) = secs(|| {
        Ok(edges
            .iter()
            .map(|e| cpu_eval.evaluate_one(e))
            .collect::<Vec<_>>())
    })?;
    let mut tmp = Vec::new();
    let (_, t_cpu_batch) = secs(|| cpu_eval.evaluate(&edges, &mut tmp))?;
    let elements: u64 = cpu_out.iter().map(|e| e.elements as u64).sum();
    let ne = edges.len() as f64;
    rep.row(
        "edges",
        format!("recorded from plan_lockstep on {} entries", tasks.len()),
        format!("{} edges, {} elements", edges.len(), elements),
    );
    rep.row(
        "edges",
        "CPU evaluator, 1 thread",
        format!(
            "{}edges/s, {}elements/s",
            si(ne / t_cpu1),
            si(elements as f64 / t_cpu1)
        ),
    );
    rep.row(
        "edges",
        format!(
            "CPU evaluator, batch on {} threads",
            rayon::current_num_threads()
        ),
        format!("{}edges/s", si(ne / t_cpu_batch)),
    );
    // Brute force on a seeded sample, one thread.
    let brute = BruteEvaluator::new(scn, &prep.vol, &scn.cost)?;
    let n_brute = if quick { 150 } else { 1500 }.min(edges.len());
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let idx: Vec<usize> = (0..n_brute)
        .map(|_| rng.random_range(0..edges.len()))
        .collect();
    let (bout, t_brute) = secs(|| {
        Ok(idx
            .iter()
            .map(|&i| brute.evaluate_one(&edges[i]))
            .collect::<Vec<_>>())
    })?;
    let b_el: u64 = bout.iter().map(|b| b.eval.elements as u64).sum();
    let brute_eps = n_brute as f64 / t_brute;
    let cpu_eps = ne / t_cpu1;
    rep.row(
        "edges",
        format!("brute-force literal eq. (3), 1 thread ({n_brute} edges)"),
        format!(
            "{}edges/s, {}elements/s",
            si(brute_eps),
            si(b_el as f64 / t_brute)
        ),
    );
    rep.row(
        "edges",
        "speed-up CPU / brute force (target ≥ 100×)",
        format!("{:.0}×", cpu_eps / brute_eps),
    );
    // Agreement with brute force.
    let half_voxel = 0.5 * prep.vol.grid.spacing().min_element();
    let mut rels = Vec::with_capacity(bout.len());
    let mut rels_free = Vec::with_capacity(bout.len());
    let (mut agree, mut fast_only, mut brute_only) = (0usize, 0usize, 0usize);
    let (mut fast_only_viol, mut brute_only_viol) = (0usize, 0usize);
    for (b, &i) in bout.iter().zip(&idx) {
        let f = &cpu_out[i];
        let r = (f.f_d - b.eval.f_d).abs() / b.eval.f_d.abs().max(1e-12);
        rels.push(r);
        if !f.collides && !b.eval.collides {
            rels_free.push(r);
        }
        match (f.collides, b.eval.collides) {
            (x, y) if x == y => agree += 1,
            (true, false) => {
                fast_only += 1;
                if b.margin >= half_voxel {
                    fast_only_viol += 1;
                }
            }
            _ => {
                brute_only += 1;
                if b.margin >= half_voxel {
                    brute_only_viol += 1;
                }
            }
        }
    }
    let st = RelStats::of(rels);
    let st_free = RelStats::of(rels_free);
    let frac = st.within(1e-3);
    rep.row(
        "edges",
        "check f_D vs brute (issue: 1e-3 rel)",
        format!(
            "{:.1} % within 1e-3, {:.1} % within 1e-2, median {:.1e}, p95 {:.1e}, max {:.2e}",
            frac * 100.0,
            st.within(1e-2) * 100.0,
            st.quantile(0.5),
            st.quantile(0.95),
            st.max()
        ),
    );
    rep.row(
        "edges",
        "  same, on the edges both find free",
        format!(
            "{} edges: {:.1} % within 1e-3, median {:.1e}, max {:.2e} (trilinear field vs exact distance)",
            st_free.0.len(),
            st_free.within(1e-3) * 100.0,
            st_free.quantile(0.5),
            st_free.max()
        ),
    );
    let max_rel = st.max();
    rep.row(
        "edges",
        "check collisions vs brute",
        format!(
            "{agree} agree; fast-only (conservative) {fast_only} ({fast_only_viol} beyond ½ voxel); \
             brute-only (unsafe) {brute_only} ({brute_only_viol} beyond ½ voxel)"
        ),
    );
    // The fast evaluator must never miss a collision the literal one sees clearly.
    if brute_only_viol > 0 {
        rep.failed_checks.push("edges_collision_unsafe".into());
    }
    // GPU evaluator.
    let mut gpu_json = Value::Null;
    if let Some(ctx) = gpu {
        let g = GpuEvaluator::new(ctx, &world.fields, &world.cost)?;
        let mut gout = Vec::new();
        g.evaluate(&edges[..edges.len().min(64)], &mut gout)?; // warm-up
        let (_, t_gpu) = secs(|| g.evaluate(&edges, &mut gout))?;
        // f_D is compared on the edges the CPU finds free: on colliding edges (never
        // used by a planner) g(d) is steep near r_c and amplifies the shader's f32
        // rounding; there the collision flags must agree.
        let mut rels = Vec::with_capacity(gout.len());
        let mut rels_all = Vec::with_capacity(gout.len());
        let mut coll_diff = 0usize;
        for (a, b) in gout.iter().zip(&cpu_out) {
            let r = (a.f_d - b.f_d).abs() / b.f_d.abs().max(1e-12);
            rels_all.push(r);
            if !b.collides {
                rels.push(r);
            }
            coll_diff += usize::from(a.collides != b.collides);
        }
        let gs = RelStats::of(rels);
        let gs_all = RelStats::of(rels_all);
        let max_rel_g = gs.max();
        let ok = max_rel_g <= 1e-5 && coll_diff == 0 && gout.len() == cpu_out.len();
        rep.row(
            "edges",
            "GPU evaluator, one batch",
            format!(
                "{}edges/s, {}elements/s",
                si(ne / t_gpu),
                si(elements as f64 / t_gpu)
            ),
        );
        rep.row(
            "edges",
            "check GPU vs CPU (f_D 1e-5 rel)",
            format!(
                "free edges: max rel {max_rel_g:.2e}; {coll_diff} collision flags differ: {} \
                 (all edges: {:.2} % within 1e-5, max rel {:.2e})",
                if ok { "ok" } else { "FAIL" },
                gs_all.within(1e-5) * 100.0,
                gs_all.max()
            ),
        );
        if !ok {
            rep.failed_checks.push("edges_gpu_cpu".into());
        }
        gpu_json = json!({"seconds": t_gpu, "edges_per_s": ne / t_gpu,
            "elements_per_s": elements as f64 / t_gpu, "free_edges_max_rel_fd_vs_cpu": max_rel_g,
            "all_edges_fraction_within_1e-5": gs_all.within(1e-5), "all_edges_max_rel": gs_all.max(),
            "collision_flags_differ": coll_diff, "passed": ok});
    }
    Ok(json!({
        "entries": tasks.len(), "edges": edges.len(), "elements": elements,
        "cpu_1thread": {"seconds": t_cpu1, "edges_per_s": cpu_eps, "elements_per_s": elements as f64 / t_cpu1},
        "cpu_batch": {"threads": rayon::current_num_threads(), "seconds": t_cpu_batch, "edges_per_s": ne / t_cpu_batch},
        "brute_1thread": {"edges": n_brute, "seconds": t_brute, "edges_per_s": brute_eps,
            "elements_per_s": b_el as f64 / t_brute},
        "speedup_cpu_over_brute": cpu_eps / brute_eps,
        "target_speedup": 100.0,
        "check_brute": {"fd_fraction_within_1e-3": frac, "fd_max_rel": max_rel,
            "fd_fraction_within_1e-2": st.within(1e-2), "fd_median_rel": st.quantile(0.5),
            "fd_p95_rel": st.quantile(0.95),
            "free_edges": st_free.0.len(), "free_fd_fraction_within_1e-3": st_free.within(1e-3),
            "free_fd_median_rel": st_free.quantile(0.5), "free_fd_max_rel": st_free.max(),
            "collisions_agree": agree, "fast_only": fast_only, "fast_only_beyond_half_voxel": fast_only_viol,
            "brute_only": brute_only, "brute_only_beyond_half_voxel": brute_only_viol,
            "passed": brute_only_viol == 0},
        "gpu": gpu_json,
        "peak_rss_mib": peak_mib(),
    }))
}

/// Sorted relative errors.
struct RelStats(Vec<f64>);

impl RelStats {
    fn of(mut v: Vec<f64>) -> Self {
        v.sort_by(f64::total_cmp);
        RelStats(v)
    }
    fn within(&self, tol: f64) -> f64 {
        self.0.iter().filter(|&&x| x <= tol).count() as f64 / self.0.len().max(1) as f64
    }
    fn quantile(&self, q: f64) -> f64 {
        if self.0.is_empty() {
            return 0.0;
        }
        self.0[((self.0.len() - 1) as f64 * q).round() as usize]
    }
    fn max(&self) -> f64 {
        self.0.last().copied().unwrap_or(0.0)
    }
}

fn stage_planning(
    rep: &mut BenchReport,
    world: &World,
    entries: &[Entry],
    quick: bool,
) -> Result<Value> {
    reset_peak();
    let n = if quick { 3 } else { 50 };
    let iters = if quick { 200 } else { 1000 };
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
        format!(
            "{} ({:.0}× the paper's 1.4 s; target > 100×); {feasible} feasible",
            ms(t_rrt),
            PAPER_RRT_S / t_rrt
        ),
    );
    rep.row("planning", "note", "the paper's hardware is unknown");
    Ok(
        json!({"entries": sel.len(), "iterations": iters, "line_curve_s_per_entry": t_lc,
        "rrt_s_per_entry": t_rrt, "rrt_feasible": feasible,
        "ratio_vs_paper_line_curve": PAPER_LINE_CURVE_S / t_lc, "ratio_vs_paper_rrt": PAPER_RRT_S / t_rrt,
        "paper_hardware": "unknown", "peak_rss_mib": peak_mib()}),
    )
}

/// Sweep timing; also returns the best cost per entry (for the figure stage).
fn stage_sweep(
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
    let eval = CpuEvaluator::new(&world.fields, &world.cost)?;
    let p = pool(opts.sweep_threads)?;
    let (lines, t_cpu) = p.install(|| {
        secs(|| sweep::plan_entries(world, &eval, &entries, scn.planner.seed, 32, true))
    })?;
    let per = t_cpu / entries.len() as f64;
    let feasible = lines.iter().filter(|l| l.row.cost.is_some()).count();
    rep.row(
        "sweep",
        format!(
            "CPU, {} threads, {} entries, N = {}",
            opts.sweep_threads,
            entries.len(),
            world.planner.iterations
        ),
        format!(
            "{:.3} s: {:.1} entries/s, {} per entry (target < 10 ms on the real 2 mm STN); {feasible} feasible",
            t_cpu,
            1.0 / per,
            ms(per)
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
        "cpu": {"threads": opts.sweep_threads, "entries": entries.len(), "iterations": world.planner.iterations,
            "seconds": t_cpu, "entries_per_s": 1.0 / per, "ms_per_entry": per * 1e3, "feasible": feasible,
            "peak_rss_mib": peak_cpu},
        "gpu": gpu_json,
    });
    Ok((json, costs))
}

fn stage_figures(
    rep: &mut BenchReport,
    scn: &Scenario,
    prep: &sweep::Prepared,
    gpu: Option<&GpuContext>,
    costs: &[Option<f64>],
) -> Result<Value> {
    use crate::render::{figures, mesh, renderer::Renderer};
    reset_peak();
    let Some(ctx) = gpu else {
        rep.row("figures", "Fig. 7 panel", "skipped: no GPU adapter");
        return Ok(json!({"skipped": "no GPU adapter"}));
    };
    let brain: Vec<bool> = prep
        .vol
        .data
        .iter()
        .map(|l| !scn.labels.outside.contains(l))
        .collect();
    let (cortex, t_mesh) = secs(|| {
        let mut m = mesh::surface_nets(&brain, &prep.vol.grid, 1)?;
        mesh::smooth_taubin(&mut m, 10);
        Ok(m)
    })?;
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

/// The scenario on the other grid: phantom at 1/2 mm, or file names `_2mm` → `_1mm`.
fn at_resolution(scn: &Scenario, mm: u32) -> Result<Scenario> {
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

fn stage_scaling(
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
        let eval = CpuEvaluator::new(&w.fields, &w.cost)?;
        let (_, t) = p.install(|| {
            secs(|| sweep::plan_entries(&w, &eval, &sub, scn.planner.seed, 32, true))
        })?;
        rep.row(
            "scaling",
            format!(
                "N = {n}, {} entries (fixed subset), {} threads",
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
        }
        let eval = CpuEvaluator::new(&w.fields, &w.cost)?;
        let (_, t) =
            p.install(|| secs(|| sweep::plan_entries(&w, &eval, &sub, s.planner.seed, 32, true)))?;
        let per = t / sub.len().max(1) as f64;
        rep.row(
            "scaling",
            format!(
                "{mm} mm grid ({}×{}×{}), {} of {} entries, N = {}",
                pr.vol.grid.dims[0],
                pr.vol.grid.dims[1],
                pr.vol.grid.dims[2],
                sub.len(),
                pr.entries.len(),
                w.planner.iterations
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
