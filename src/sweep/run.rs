//! One sweep run as named stages, in the order they run:
//!
//! 1. **open**: check the options, lock the output folder, start its manifest and, with
//!    `--resume`, refuse a folder of another run ([`open`]);
//! 2. prepare the world (or take the caller's) and keep this shard's entries;
//! 3. **journal**: record the entry counts, open `journal.jsonl` and find what is left
//!    ([`open_journal`]);
//! 4. **evaluators**: edges on the GPU when one was handed over and takes the fields,
//!    else on the CPU ([`gpu_evaluator`]);
//! 5. **plan**: the entries left, in lockstep groups; on the CPU every group goes to the
//!    thread pool at once and finished groups are appended to the journal as they come
//!    ([`plan_streamed`]), on the GPU chunk by chunk ([`plan`]);
//! 6. **write** and **maps**, once every entry of the run is done: `results.*`,
//!    `paths.json`, `summary.json` ([`results::write_final`]) and the NIfTI maps
//!    ([`write_maps_from`]);
//! 7. **finish**: the manifest's end time and `run_info.json` ([`finish`]).
//!
//! The figures that follow a finished sweep are drawn above this layer (the CLI's
//! `sweep`, from [`crate::render::figures::from_sweep`]); the library's sweep renders
//! nothing.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Instant;

use super::maps::write_maps_from;
use super::{
    manifest, plan_entries_profiled, prepare_fields_from, results, Entry, JournalLine, Manifest,
    Model, Prepared, Profiles, Scenario, SweepOptions, SweepReport,
};
use crate::cost::{EdgeEvaluator, GpuEvaluator};
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::planner;
use crate::planner::profile::ProfileIndex;

/// Entries per lockstep group when edges are evaluated on the GPU (one large batch per
/// round keeps the device busy).
const GPU_GROUP: usize = 512;

/// Runs a sweep into `opts.out`.
pub fn run_sweep(scn: &Scenario, opts: &SweepOptions) -> Result<SweepReport> {
    check_shard(opts.shard)?;
    let t0 = Instant::now();
    // The adapter probe (it loads the drivers: tens of ms) and the reading of the model
    // are independent.
    let (gpu, model) = std::thread::scope(|sc| {
        let probe = sc.spawn(|| crate::gpu::select_compute(opts.backend));
        let model = scn.load_model_grids();
        (probe.join(), model)
    });
    let gpu = gpu.map_err(|_| Error::Gpu("the adapter probe panicked".into()))??;
    log::info!(
        "stage compute selection and model: {:.3} s",
        t0.elapsed().as_secs_f64()
    );
    run_sweep_from(
        scn,
        opts,
        gpu.as_ref(),
        Source::Loaded(Box::new(model?)),
        t0,
    )
}

/// The field file of a map sweep: `--cost-to-go`, else `cost_to_go.bin` in the sweep
/// folder.
fn field_file(opts: &SweepOptions) -> PathBuf {
    opts.cost_to_go
        .clone()
        .unwrap_or_else(|| opts.out.join(crate::planner::cost_to_go::FILE_NAME))
}

/// True when [`map_field`] will read the field from a file (given with
/// `--cost-to-go`, or the sweep folder's on `--resume`) rather than build it.
fn field_is_read(opts: &SweepOptions) -> bool {
    (opts.cost_to_go.is_some() || opts.resume) && field_file(opts).exists()
}

/// Stage **map field** (D17): the map search's cost-to-go field from
/// `opts.cost_to_go` when that file exists, else from `cost_to_go.bin` in the sweep
/// folder when `--resume` finds one there (a field built for another world is refused).
/// Otherwise returns the file the field is to be written to: the caller builds and
/// writes it beside the planning (a fresh run first removes an old one from its folder).
fn map_field(prep: &Prepared, opts: &SweepOptions) -> Result<Option<PathBuf>> {
    if prep.world.planner.method != crate::scenario::PlanMethod::Map {
        return Ok(None);
    }
    let file = field_file(opts);
    if opts.cost_to_go.is_none() && !opts.resume && file.exists() {
        std::fs::remove_file(&file).map_err(|e| Error::io(&file, e))?;
    }
    if file.exists() {
        prep.world.cost_to_go_file(&file)?;
        return Ok(None);
    }
    Ok(Some(file))
}

fn check_shard(shard: Option<(usize, usize)>) -> Result<()> {
    match shard {
        Some((k, n)) if n == 0 || k >= n => Err(Error::Param {
            name: "--shard",
            msg: format!("{k}/{n}: need 0 ≤ K < N"),
        }),
        _ => Ok(()),
    }
}

/// Runs a sweep into `opts.out` on compute `gpu` (as [`crate::gpu::select_compute`]
/// chose it for `opts.backend`), with the volume, fields, world and entries of `prep`
/// when given (prepared for exactly `scn`: see [`Prepared::matches`]), else prepared
/// here. The files written are the same either way; a caller that plans many
/// scenarios on one volume (a study, several targets) prepares once and reuses.
pub fn run_sweep_prepared(
    scn: &Scenario,
    opts: &SweepOptions,
    gpu: Option<&GpuContext>,
    prep: Option<&Prepared>,
) -> Result<SweepReport> {
    let source = match prep {
        Some(p) => Source::Prepared(p),
        None => Source::Scenario,
    };
    run_sweep_from(scn, opts, gpu, source, Instant::now())
}

/// Where a sweep's prepared world comes from.
enum Source<'p> {
    /// Prepared by the caller, for exactly this scenario.
    Prepared(&'p Prepared),
    /// Prepared here from the scenario's model, already read.
    Loaded(Box<Model>),
    /// Prepared here from the scenario.
    Scenario,
}

/// [`run_sweep_prepared`] from `source`, its wall time counted from `t0`.
fn run_sweep_from(
    scn: &Scenario,
    opts: &SweepOptions,
    gpu: Option<&GpuContext>,
    source: Source<'_>,
    t0: Instant,
) -> Result<SweepReport> {
    let mut stages = Stages::default();
    let given = match &source {
        Source::Prepared(p) => Some(*p),
        _ => None,
    };
    let mut run = open(scn, opts, gpu, given)?;
    let owned;
    let prep = match source {
        Source::Prepared(p) => p,
        other => {
            let t = Instant::now();
            let model = match other {
                Source::Loaded(m) => *m,
                _ => scn.load_model_grids()?,
            };
            owned = prepare_fields_from(scn, model, gpu, &opts.control, !field_is_read(opts))?;
            stages.done("prepare", t);
            &owned
        }
    };
    opts.control.check()?;
    let mine = shard_entries(&prep.entries, opts.shard);
    let (mut journal, mut done_lines, todo) =
        open_journal(&mut run.manifest, opts, prep.entries.len(), &mine)?;
    let resumed = mine.len() - todo.len();
    let field_to_write = map_field(prep, opts)?;
    // The field, when it was not read, is built and then written on a thread of its own
    // while the evaluators are set up and the entries planned (planners that need it
    // first wait for the build; the build is serial, so it never waits for them).
    let (lines, edges, tp, exchange) = std::thread::scope(|sc| -> Result<_> {
        let builder = field_to_write
            .as_ref()
            .map(|f| sc.spawn(|| prep.world.cost_to_go_file(f)));
        let planned = (|| {
            let cpu_eval = planner::multigrid::evaluator(&prep.world)?;
            let gpu_eval = gpu_evaluator(gpu, prep, scn, &mut run.manifest, opts)?;
            let eval: &(dyn EdgeEvaluator + Sync) = match &gpu_eval {
                Some(g) => g,
                None => &*cpu_eval,
            };
            let tp = Instant::now();
            let step = Step {
                prep,
                eval,
                gpu,
                on_gpu: gpu_eval.is_some(),
                seed: scn.planner.seed,
            };
            let (lines, mut edges) = plan(&step, opts, &todo, mine.len(), resumed, &mut journal)?;
            stages.done("plan", tp);
            let mut all = std::mem::take(&mut done_lines);
            all.extend(lines);
            // The neighbour exchange needs every entry: a whole map run only (a shard
            // leaves it to the merge).
            let mut exchange = None;
            if all.len() == mine.len() {
                if opts.shard.is_none() {
                    let t = Instant::now();
                    exchange = super::exchange::apply(&prep.world, eval, &mut all)?;
                    if exchange.is_some() {
                        stages.done("exchange", t);
                    }
                    edges += exchange.as_ref().map_or(0, |x| x.edges + x.look_edges);
                }
                // Profiles from the stored paths, so a run, a resumed run and a merge
                // of shards compute them from the same arcs.
                let t = Instant::now();
                if super::exchange::fill_profiles(&prep.world, &mut all)? {
                    stages.done("profiles", t);
                }
            }
            Ok((all, edges, tp, exchange))
        })();
        if let Some(b) = builder {
            b.join()
                .map_err(|_| Error::Input("the cost-to-go builder panicked".into()))??;
        }
        planned
    })?;
    let planning_seconds = tp.elapsed().as_secs_f64();
    let planned_now = lines.len() - resumed;
    let all_lines = lines;
    let mut written = None;
    let summary = if all_lines.len() == mine.len() {
        // A shard holds only some entries, so its placement tolerances wait for the merge.
        let surface = opts
            .shard
            .is_none()
            .then(|| super::tolerance::SurfaceGraph::new(&prep.scn, &prep.vol));
        let t = Instant::now();
        let (summary, w) =
            results::write_final(&opts.out, all_lines, &prep.classes, surface.as_ref())?;
        stages.done("write", t);
        let t = Instant::now();
        write_maps_from(&opts.out, &prep.vol, &w.results)?;
        stages.done("maps", t);
        finish(&mut run.manifest, opts, prep, t0, stages.0)?;
        written = Some(w);
        Some(summary)
    } else {
        None
    };
    Ok(SweepReport {
        summary,
        planned_now,
        resumed,
        entries_in_run: mine.len(),
        wall_seconds: t0.elapsed().as_secs_f64(),
        planning_seconds,
        edges_evaluated: edges,
        compute_device: run.compute_device,
        filters: prep.filters.clone(),
        fields_seconds: prep.fields_seconds,
        exchange,
        written,
    })
}

/// Wall times of a run's stages, in order (logged at info level, `-v`, and kept in
/// `run_info.json`).
#[derive(Default)]
struct Stages(Vec<(String, f64)>);

impl Stages {
    /// Records stage `name`, started at `t`.
    fn done(&mut self, name: &str, t: Instant) {
        let s = t.elapsed().as_secs_f64();
        log::info!("stage {name}: {s:.3} s");
        self.0.push((name.to_string(), s));
    }
}

/// An open run: its folder locked (until this is dropped) and its manifest started.
struct Run {
    _lock: manifest::DirLock,
    manifest: Manifest,
    compute_device: String,
}

/// Stage **open**: checks the options and `prep`, locks `opts.out`, starts the manifest
/// and, with `--resume`, refuses a folder that holds another run.
fn open(
    scn: &Scenario,
    opts: &SweepOptions,
    gpu: Option<&GpuContext>,
    prep: Option<&Prepared>,
) -> Result<Run> {
    let started = manifest::now_utc();
    check_shard(opts.shard)?;
    if let Some(p) = prep {
        if !p.matches(scn) {
            return Err(Error::Input(format!(
                "internal: the prepared world is not that of scenario {:?}",
                scn.name
            )));
        }
    }
    std::fs::create_dir_all(&opts.out).map_err(|e| Error::io(&opts.out, e))?;
    let lock = manifest::DirLock::acquire(&opts.out)?;
    let compute_device = gpu
        .as_ref()
        .map(|g| g.describe())
        .unwrap_or_else(|| format!("CPU ({} threads)", rayon::current_num_threads()));
    let mut manifest = Manifest::start(
        "sweep",
        scn,
        opts.backend,
        &compute_device,
        opts.command_line.clone(),
    )?;
    manifest.started_utc = started;
    if opts.resume {
        if let Ok(old) = Manifest::read(&opts.out) {
            if old.fingerprint != manifest.fingerprint
                || old.shard != opts.shard.map(|(k, n)| [k, n])
            {
                return Err(Error::Input(format!(
                    "--resume: {} holds a run of another scenario, input, version or shard (fingerprint {} vs {}); use another --out",
                    opts.out.display(),
                    old.fingerprint,
                    manifest.fingerprint
                )));
            }
        }
    }
    Ok(Run {
        _lock: lock,
        manifest,
        compute_device,
    })
}

/// The entries of shard `(k, n)` (ids ≡ k mod n), or all of them.
fn shard_entries(entries: &[Entry], shard: Option<(usize, usize)>) -> Vec<Entry> {
    match shard {
        Some((k, n)) => entries.iter().filter(|e| e.id % n == k).cloned().collect(),
        None => entries.to_vec(),
    }
}

/// Stage **journal**: writes the run's entry counts into the manifest, opens the
/// journal (keeping its lines with `--resume`) and returns it, its lines and the
/// entries of `mine` still to plan.
fn open_journal(
    manifest: &mut Manifest,
    opts: &SweepOptions,
    total: usize,
    mine: &[Entry],
) -> Result<(results::Journal, Vec<JournalLine>, Vec<Entry>)> {
    manifest.shard = opts.shard.map(|(k, n)| [k, n]);
    manifest.entries_total = total;
    manifest.entries_planned = mine.len();
    manifest.write(&opts.out)?;
    let (journal, done_lines) = results::Journal::open(&opts.out, opts.resume)?;
    let done: BTreeSet<usize> = done_lines.iter().map(|l| l.row.id).collect();
    let todo = mine
        .iter()
        .filter(|e| !done.contains(&e.id))
        .cloned()
        .collect();
    Ok((journal, done_lines, todo))
}

/// Stage **evaluators**: the GPU edge evaluator when `gpu` was handed over (`auto`
/// hands one over only for a real GPU, D8; `gpu` always does) and its storage binding
/// takes the fields; `None` (edges on the CPU) otherwise. Obstacle classes on their own
/// grids are evaluated on the CPU only. When the fields ran on the GPU but the edges
/// fall back to the CPU, the manifest says so.
fn gpu_evaluator<'a>(
    gpu: Option<&'a GpuContext>,
    prep: &'a Prepared,
    scn: &Scenario,
    manifest: &mut Manifest,
    opts: &SweepOptions,
) -> Result<Option<GpuEvaluator<'a>>> {
    let eval = match gpu {
        Some(_) if prep.world.has_own_grids() => {
            eprintln!("warning: obstacle classes on their own grids: evaluating edges on the CPU");
            None
        }
        Some(ctx) => match GpuEvaluator::new(ctx, &prep.world.fields, &scn.cost) {
            Ok(e) => Some(e),
            Err(e) => {
                eprintln!("warning: {e}; evaluating edges on the CPU");
                None
            }
        },
        None => None,
    };
    if let (Some(ctx), None) = (gpu, eval.as_ref()) {
        manifest.compute_device = format!(
            "{} (distance fields); CPU, {} threads (edge evaluation)",
            ctx.describe(),
            rayon::current_num_threads()
        );
        manifest.write(&opts.out)?;
    }
    Ok(eval)
}

/// What planning needs: the world, the evaluator chosen and where it runs.
struct Step<'a> {
    prep: &'a Prepared,
    eval: &'a (dyn EdgeEvaluator + Sync),
    gpu: Option<&'a GpuContext>,
    /// True when edges are evaluated on the GPU.
    on_gpu: bool,
    seed: u64,
}

/// Stage **plan**: plans `todo` chunk by chunk (stopping early for `--stop-after`),
/// appending each chunk to the journal; returns the lines planned and the edges
/// evaluated. `of` and `resumed` set the progress bar.
fn plan(
    step: &Step,
    opts: &SweepOptions,
    todo: &[Entry],
    of: usize,
    resumed: usize,
    journal: &mut results::Journal,
) -> Result<(Vec<JournalLine>, u64)> {
    let bar = progress_bar(opts.progress, of, resumed);
    opts.control.set_progress(resumed, of);
    let mut planned = Vec::new();
    let mut edges = 0u64;
    // One GPU dispatch and readback per lockstep round costs far more than a CPU batch,
    // so GPU rounds gather more entries (results do not depend on either size).
    let (group, chunk) = if step.on_gpu {
        let g = opts.group.max(GPU_GROUP);
        (g, opts.chunk.max(2 * g))
    } else {
        // Several groups per thread in each chunk, so that one slow entry does not leave
        // the other threads idle until the chunk's journal append.
        let g = opts.group.max(1);
        (g, opts.chunk.max(4 * g * rayon::current_num_threads()))
    };
    // The clearance profiles of the chosen paths (issue 23) share one index. A map run
    // with the neighbour exchange leaves them until every entry is planned (and, in a
    // whole run, exchanged): the lines without one get theirs then, from the stored
    // paths (`exchange::fill_profiles`), and with it their paths' exact clearance.
    let later = super::exchange::enabled(&step.prep.world.planner);
    let index = if later {
        None
    } else {
        Some(ProfileIndex::new(&step.prep.world)?)
    };
    let profiles = match &index {
        Some(ix) => Profiles::Now(ix),
        None => Profiles::Later,
    };
    if !step.on_gpu {
        let (planned, edges) =
            plan_streamed(step, opts, todo, group, chunk, profiles, journal, &bar)?;
        bar.finish_and_clear();
        return Ok((planned, edges));
    }
    for c in todo.chunks(chunk) {
        let c = match opts.stop_after {
            Some(s) if planned.len() >= s => break,
            Some(s) => &c[..c.len().min(s - planned.len())],
            None => c,
        };
        let lines = plan_entries_profiled(
            &step.prep.world,
            profiles,
            step.eval,
            c,
            step.seed,
            group,
            &opts.control,
        )?;
        if let Some(ctx) = step.gpu {
            // A device lost or faulted mid-run is an error, never silently bad results;
            // the journal keeps what was done, so `--resume` continues.
            ctx.check_errors()?;
        }
        edges += lines.iter().map(|l| l.row.edges_evaluated).sum::<u64>();
        journal.append(&lines)?;
        bar.inc(lines.len() as u64);
        opts.control.add_done(lines.len());
        planned.extend(lines);
    }
    bar.finish_and_clear();
    Ok((planned, edges))
}

/// Stage **plan** on the CPU, without a wait at the end of each chunk: every lockstep
/// group of `todo` (its first `--stop-after` entries) goes to the thread pool at once, a
/// thread taking the next group as it finishes one, and this thread appends finished
/// groups to the journal as they come, `chunk` entries or more at a time. The lines
/// return in `todo`'s order (the journal's order, which only `--resume` reads, follows
/// the finishing order).
#[allow(clippy::too_many_arguments)]
fn plan_streamed(
    step: &Step,
    opts: &SweepOptions,
    todo: &[Entry],
    group: usize,
    chunk: usize,
    profiles: Profiles<'_>,
    journal: &mut results::Journal,
    bar: &indicatif::ProgressBar,
) -> Result<(Vec<JournalLine>, u64)> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicBool, Ordering};
    let todo = match opts.stop_after {
        Some(s) => &todo[..s.min(todo.len())],
        None => todo,
    };
    let groups: Vec<&[Entry]> = todo.chunks(group.max(1)).collect();
    let mut done: Vec<Option<Vec<JournalLine>>> = (0..groups.len()).map(|_| None).collect();
    // Set when this thread fails (a journal write): the groups not yet started stop.
    let stop = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<(usize, Result<Vec<JournalLine>>)>();
    let mut failed: Option<Error> = None;
    let real_failure =
        |f: &Option<Error>| f.as_ref().is_some_and(|e| !matches!(e, Error::Cancelled));
    std::thread::scope(|sc| {
        let (groups, stop) = (&groups, &stop);
        sc.spawn(move || {
            groups
                .par_iter()
                .enumerate()
                .for_each_with(tx, |tx, (gi, c)| {
                    let r = if stop.load(Ordering::SeqCst) {
                        Err(Error::Cancelled)
                    } else {
                        opts.control.check().and_then(|()| {
                            plan_entries_profiled(
                                &step.prep.world,
                                profiles,
                                step.eval,
                                c,
                                step.seed,
                                group,
                                &opts.control,
                            )
                        })
                    };
                    // The receiver lives until every group has reported.
                    let _ = tx.send((gi, r));
                });
        });
        let mut unsaved: Vec<usize> = Vec::new();
        let mut unsaved_entries = 0;
        let mut save = |unsaved: &mut Vec<usize>, done: &[Option<Vec<JournalLine>>]| {
            let parts: Vec<&[JournalLine]> =
                unsaved.iter().filter_map(|&g| done[g].as_deref()).collect();
            let r = journal.append_groups(&parts);
            unsaved.clear();
            r
        };
        for (gi, r) in rx {
            match r {
                Ok(lines) if !real_failure(&failed) => {
                    bar.inc(lines.len() as u64);
                    opts.control.add_done(lines.len());
                    unsaved_entries += lines.len();
                    done[gi] = Some(lines);
                    unsaved.push(gi);
                    if unsaved_entries >= chunk {
                        unsaved_entries = 0;
                        if let Err(e) = save(&mut unsaved, &done) {
                            stop.store(true, Ordering::SeqCst);
                            failed = Some(e);
                        }
                    }
                }
                Ok(_) => {}
                Err(e) => {
                    stop.store(true, Ordering::SeqCst);
                    // A real failure wins over a cancellation.
                    if failed.is_none() || matches!(failed, Some(Error::Cancelled)) {
                        failed = Some(e);
                    }
                }
            }
        }
        // Groups finished before a cancellation are kept for `--resume` too.
        if !real_failure(&failed) && !unsaved.is_empty() {
            if let Err(e) = save(&mut unsaved, &done) {
                failed = Some(e);
            }
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    if let Some(ctx) = step.gpu {
        ctx.check_errors()?;
    }
    let planned: Vec<JournalLine> = done.into_iter().flatten().flatten().collect();
    let edges = planned.iter().map(|l| l.row.edges_evaluated).sum();
    Ok((planned, edges))
}

/// The planning progress bar over `len` entries, `done` of them already finished
/// (hidden without `progress`).
fn progress_bar(progress: bool, len: usize, done: usize) -> indicatif::ProgressBar {
    let bar = if progress {
        indicatif::ProgressBar::new(len as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} planning [{bar:40}] {pos}/{len} entries, {per_sec}, eta {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_position(done as u64);
    bar
}

/// Stage **finish**: the manifest's end time and wall time, and `run_info.json` (with the
/// wall time of each stage before it).
fn finish(
    manifest: &mut Manifest,
    opts: &SweepOptions,
    prep: &Prepared,
    t0: Instant,
    stage_seconds: Vec<(String, f64)>,
) -> Result<()> {
    manifest.finished_utc = Some(manifest::now_utc());
    manifest.wall_seconds = Some(t0.elapsed().as_secs_f64());
    manifest.write(&opts.out)?;
    manifest::write_run_info(
        &opts.out,
        &manifest::RunInfo {
            machine: manifest::machine(),
            filters: Some(prep.filters.clone()),
            wall_seconds: manifest.wall_seconds,
            shards: Vec::new(),
            stage_seconds,
        },
    )
}
