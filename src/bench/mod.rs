//! `needleplan bench`: every speed figure of the project from one process, as a table
//! and as JSON, with the agreement checks of the fast evaluators against a literal
//! brute-force baseline (issue 7).
//!
//! Stages: machine, prepare, EDT, edge evaluation, planning, sweep, figures, scaling,
//! completeness.
//! Each stage records its wall time and its peak resident set (VmHWM, reset before the
//! stage through `/proc/self/clear_refs` where the kernel allows it).

mod completeness;
mod edges;
mod edt;
mod figures;
mod planning;
mod scaling;
mod sweep_stage;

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
#[allow(unused_imports)] // the stage files glob-import these
use crate::planner::{self, World};
use crate::scenario::{Clearance, PlanMethod, Scenario};
use crate::sweep::{self, Entry};
use crate::volume::Grid;

/// The paper's time per entry for LinearPath + CurvePath (s); hardware unknown.
pub const PAPER_LINE_CURVE_S: f64 = 7e-3;
/// The paper's time per entry for RRT* with N = 1000 (s); hardware unknown.
pub const PAPER_RRT_S: f64 = 1.4;

/// What to run.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Small sizes: every stage runs and is checked, timings mean little (no targets).
    pub quick: bool,
    /// Threads of the CPU sweep (the project's machine has 2).
    pub sweep_threads: usize,
    /// Run only this stage (`completeness`); all stages when `None`.
    pub only: Option<String>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            quick: false,
            sweep_threads: 2,
            only: None,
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

/// A target's note for a quantity, `" (target …)"`, or nothing where it does not apply:
/// `--quick` measures small subsets at reduced budgets, against no target.
fn target(quick: bool, what: &str) -> String {
    if quick {
        String::new()
    } else {
        format!(" (target {what})")
    }
}

/// What a run's N is: the paper's RRT* budget, or under the map search (D17) the budget
/// of its RRT* fallback only.
fn budget(p: &crate::scenario::PlannerParams) -> String {
    match p.method {
        PlanMethod::Map => format!("map search, RRT* fallback N = {}", p.iterations),
        PlanMethod::Paper => format!("paper, RRT* N = {}", p.iterations),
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

    fn evaluate_capped(
        &self,
        edges: &[EdgeQuery],
        caps: &[f64],
        out: &mut Vec<EdgeEval>,
    ) -> Result<()> {
        self.log
            .lock()
            .map_err(|_| Error::Input("edge recorder poisoned".into()))?
            .extend_from_slice(edges);
        self.inner.evaluate_capped(edges, caps, out)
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
    if q {
        rep.row(
            "machine",
            "--quick",
            "small subsets at reduced budgets: every stage runs and is checked; the timings are a smoke test, compared with nothing",
        );
    }
    rep.json.insert(
        "machine".into(),
        json!({"cpu": cpu_model, "threads": threads, "adapter": adapter}),
    );

    match opts.only.as_deref() {
        None => {}
        Some("completeness") => {
            let s = completeness::stage_completeness(&mut rep, scn, opts)?;
            rep.json.insert("completeness".into(), s);
            return Ok(rep);
        }
        Some(other) => {
            return Err(Error::Param {
                name: "--only",
                msg: format!("{other:?} is not a stage that runs alone (completeness)"),
            })
        }
    }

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

    let s = edt::stage_edt(&mut rep, scn, &prep.vol, gpu, q)?;
    rep.json.insert("edt".into(), s);
    let s = edges::stage_edges(&mut rep, scn, &prep, gpu, q)?;
    rep.json.insert("edges".into(), s);
    let s = planning::stage_planning(&mut rep, &prep.world, &prep.entries, q)?;
    rep.json.insert("planning".into(), s);
    let (s, costs) = sweep_stage::stage_sweep(&mut rep, scn, &prep, gpu, opts)?;
    rep.json.insert("sweep".into(), s);
    let s = figures::stage_figures(&mut rep, scn, &prep, gpu, &costs)?;
    rep.json.insert("figures".into(), s);
    let s = scaling::stage_scaling(&mut rep, scn, &prep, opts)?;
    rep.json.insert("scaling".into(), s);
    let s = completeness::stage_completeness(&mut rep, scn, opts)?;
    rep.json.insert("completeness".into(), s);
    for st in [
        "prepare",
        "edt",
        "edges",
        "planning",
        "sweep",
        "figures",
        "scaling",
        "completeness",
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
