//! The exhaustive entry-point search (D7, D9, D10): every entry planned with line,
//! arc and RRT*, in lockstep groups whose candidate edges are evaluated in one batch,
//! with resumable, shardable, mergeable results.

pub mod entries;
pub mod manifest;
pub mod results;

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DVec3;
use rayon::prelude::*;

use crate::cost::{EdgeEvaluator, GpuEvaluator};
use crate::error::{Error, Result};
use crate::field::{self, DistanceFields};
use crate::gpu::{Backend, GpuContext};
use crate::planner::{self, Method, PathResult, PlanOutcome, World};
use crate::scenario::Scenario;
use crate::volume::LabelVolume;

pub use entries::{Entry, FilterReport};
pub use manifest::Manifest;
pub use results::{EntryRow, JournalLine, PathRecord, Summary};

/// Entries per lockstep group when edges are evaluated on the GPU (one large batch per
/// round keeps the device busy).
const GPU_GROUP: usize = 512;

/// Everything a sweep needs before planning: volume, fields, world and entries.
pub struct Prepared {
    /// The scenario the pipeline runs with ([`Scenario::load_model`]: the given one, or
    /// with separate inputs its roles rewritten onto `vol`'s flags).
    pub scn: Scenario,
    pub vol: LabelVolume,
    pub sulcal_depth: Vec<f32>,
    pub world: World,
    pub entries: Vec<Entry>,
    pub filters: FilterReport,
    /// Obstacle class names (scenario order).
    pub classes: Vec<String>,
    /// Seconds spent on the distance fields (EDT).
    pub fields_seconds: f64,
    /// The scenario this was prepared for.
    pub scenario: Scenario,
}

impl Prepared {
    /// True when this was prepared for `scn`: every key equal but the name.
    pub fn matches(&self, scn: &Scenario) -> bool {
        let mut a = self.scenario.clone();
        a.name.clone_from(&scn.name);
        a == *scn
            && self.world.needle == scn.needle
            && self.world.cost == scn.cost
            && self.world.planner == scn.planner
    }
}

/// Loads the volume, computes the fields, builds the world and finds the entries.
pub fn prepare(scn: &Scenario, gpu: Option<&GpuContext>) -> Result<Prepared> {
    let given = scn.clone();
    let (eff, vol, own) = scn.load_model_grids()?;
    let scn = &eff;
    let t = Instant::now();
    let fields: DistanceFields = field::compute_fields(scn, &vol, gpu)?;
    let brain: Vec<bool> = vol
        .data
        .iter()
        .map(|l| !scn.labels.outside.contains(l))
        .collect();
    let sulcal_depth = field::derived::sulcal_depth(
        &brain,
        &vol.grid,
        field::derived::HULL_CLOSING_RADIUS_MM,
        gpu,
    )?;
    let fields_seconds = t.elapsed().as_secs_f64();
    let goal = planner::target_goal_mask(scn, &vol, gpu)?;
    let classes = fields.names.clone();
    let mut world = planner::build_world(scn, &vol, fields, Some(goal))?;
    planner::multigrid::attach_own_grids(&mut world, &own, gpu)?;
    let (entries, filters) = entries::find_entries(scn, &vol, &sulcal_depth, world.goal_centroid)?;
    Ok(Prepared {
        scn: eff.clone(),
        vol,
        sulcal_depth,
        world,
        entries,
        filters,
        classes,
        fields_seconds,
        scenario: given,
    })
}

/// Options of one sweep run.
#[derive(Clone, Debug)]
pub struct SweepOptions {
    pub out: PathBuf,
    pub resume: bool,
    /// `(k, n)`: plan entries whose id ≡ k (mod n).
    pub shard: Option<(usize, usize)>,
    pub backend: Backend,
    /// Entries stepped together in one lockstep group.
    pub group: usize,
    /// Entries finished between two journal appends.
    pub chunk: usize,
    /// Stop (as if killed) after this many entries; for tests of `--resume`.
    pub stop_after: Option<usize>,
    pub progress: bool,
    pub command_line: Vec<String>,
}

impl Default for SweepOptions {
    fn default() -> Self {
        SweepOptions {
            out: PathBuf::from("output"),
            resume: false,
            shard: None,
            backend: Backend::Auto,
            group: 32,
            chunk: 64,
            stop_after: None,
            progress: true,
            command_line: Vec::new(),
        }
    }
}

/// What a sweep run did.
#[derive(Debug)]
pub struct SweepReport {
    pub summary: Option<Summary>,
    pub planned_now: usize,
    pub resumed: usize,
    pub entries_in_run: usize,
    pub wall_seconds: f64,
    pub planning_seconds: f64,
    pub edges_evaluated: u64,
    pub compute_device: String,
    pub filters: FilterReport,
    pub fields_seconds: f64,
}

/// The seed of one planner run (D6): depends only on the global seed, the entry's
/// position (world mm, rounded to µm) and the heading index, never on the entry's id,
/// the voxel order, threads, shards or batch order.
pub fn entry_seed(global: u64, pos: DVec3, heading: usize) -> u64 {
    let mix = |mut z: u64| {
        // splitmix64 finaliser
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let um = |x: f64| ((x * 1000.0).round() as i64) as u64;
    let mut z = mix(global ^ ((heading as u64) << 48));
    for c in [pos.x, pos.y, pos.z] {
        z = mix(z ^ um(c));
    }
    z
}

fn method_name(m: Method) -> &'static str {
    match m {
        Method::Line => "line",
        Method::Curve => "curve",
        Method::RrtStar => "rrt",
    }
}

/// Converts a planner path to its record (arcs and a ≤ 1 mm polyline).
pub fn path_record(p: &PathResult) -> PathRecord {
    let mut polyline = Vec::new();
    for (i, a) in p.arcs.iter().enumerate() {
        let n = (a.length / 1.0).ceil().max(1.0) as usize;
        let first = if i == 0 { 0 } else { 1 };
        for k in first..=n {
            let q = a.point_at(a.length * k as f64 / n as f64);
            polyline.push(q.to_array());
        }
    }
    PathRecord {
        method: method_name(p.method).to_string(),
        cost: p.cost,
        length_mm: p.length,
        arcs: p
            .arcs
            .iter()
            .map(|a| results::ArcRecord {
                start: a.start.to_array(),
                heading: a.head.to_array(),
                curvature: a.kappa,
                length: a.length,
            })
            .collect(),
        polyline,
    }
}

/// The journal line of an entry from the outcomes of its headings (best kept).
fn entry_line(e: &Entry, outs: &[PlanOutcome], classes: usize) -> JournalLine {
    let cost_of = |o: &PlanOutcome| best_path(o).map(|p| p.cost).unwrap_or(f64::INFINITY);
    let (hi, o) = outs
        .iter()
        .enumerate()
        .min_by(|a, b| cost_of(a.1).total_cmp(&cost_of(b.1)).then(a.0.cmp(&b.0)))
        .expect("at least one heading");
    let best = best_path(o);
    let row = EntryRow {
        id: e.id,
        position: e.pos.to_array(),
        heading: e.headings[hi].to_array(),
        sulcal_depth_mm: e.sulcal_depth as f64,
        line_feasible: o.line.is_some(),
        line_cost: o.line.as_ref().map(|p| p.cost),
        curve_feasible: o.curve.is_some(),
        curve_cost: o.curve.as_ref().map(|p| p.cost),
        rrt_feasible: o.rrt.is_some(),
        rrt_cost: o.rrt.as_ref().map(|p| p.cost),
        method: best.map(|p| method_name(p.method).to_string()),
        cost: best.map(|p| p.cost),
        length_mm: best.map(|p| p.length),
        min_dist_mm: (0..classes)
            .map(|c| best.and_then(|p| p.min_dist.get(c).copied()))
            .collect(),
        rrt_first_iteration: o.rrt_first_iteration,
        iterations_used: outs.iter().map(|o| o.iterations).sum(),
        edges_evaluated: outs.iter().map(|o| o.edges_evaluated).sum(),
        failure: if best.is_some() {
            None
        } else {
            failure_of(outs)
        },
    };
    JournalLine {
        row,
        path: best.map(path_record),
    }
}

/// The failure evidence of an entry without any path: from the heading whose tree came
/// closest to the goal (ties: the first); blocked flags hold only when they hold for
/// every heading.
fn failure_of(outs: &[PlanOutcome]) -> Option<results::Failure> {
    let fs: Vec<&planner::FailureEvidence> =
        outs.iter().filter_map(|o| o.failure.as_ref()).collect();
    let f = fs
        .iter()
        .min_by(|a, b| a.closest_goal_mm.total_cmp(&b.closest_goal_mm))?;
    Some(results::Failure {
        closest_goal_mm: f.closest_goal_mm,
        tree_extent_mm: fs.iter().map(|f| f.tree_extent_mm).fold(0.0, f64::max),
        start_blocked: fs.iter().all(|f| f.start_blocked),
        heading_blocked: fs.iter().all(|f| f.heading_blocked),
    })
}

/// The chosen (MinimumCost) path of an outcome.
pub fn best_path(o: &PlanOutcome) -> Option<&PathResult> {
    match o.best? {
        Method::Line => o.line.as_ref(),
        Method::Curve => o.curve.as_ref(),
        Method::RrtStar => o.rrt.as_ref(),
    }
}

/// Plans a set of entries with the given evaluator; results do not depend on `group`
/// or the number of threads.
pub fn plan_entries(
    world: &World,
    eval: &(dyn EdgeEvaluator + Sync),
    entries: &[Entry],
    seed: u64,
    group: usize,
    parallel: bool,
) -> Result<Vec<JournalLine>> {
    let tasks: Vec<(DVec3, DVec3, u64)> = entries
        .iter()
        .flat_map(|e| {
            e.headings
                .iter()
                .enumerate()
                .map(move |(h, &d)| (e.pos, d, entry_seed(seed, e.pos, h)))
        })
        .collect();
    let group = group.max(1);
    let outs: Vec<PlanOutcome> = if parallel {
        let parts: Vec<Result<Vec<PlanOutcome>>> = tasks
            .par_chunks(group)
            .map(|c| planner::plan_lockstep(world, eval, c, group))
            .collect();
        let mut v = Vec::with_capacity(tasks.len());
        for p in parts {
            v.extend(p?);
        }
        v
    } else {
        planner::plan_lockstep(world, eval, &tasks, group)?
    };
    let classes = world.fields.classes();
    let mut lines = Vec::with_capacity(entries.len());
    let mut k = 0;
    for e in entries {
        let n = e.headings.len();
        lines.push(entry_line(e, &outs[k..k + n], classes));
        k += n;
    }
    Ok(lines)
}

/// Runs a sweep into `opts.out`.
pub fn run_sweep(scn: &Scenario, opts: &SweepOptions) -> Result<SweepReport> {
    check_shard(opts.shard)?;
    let gpu = crate::gpu::select_compute(opts.backend)?;
    run_sweep_prepared(scn, opts, gpu.as_ref(), None)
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
    let t0 = Instant::now();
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
    let _lock = manifest::DirLock::acquire(&opts.out)?;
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
    let fingerprint = manifest.fingerprint.clone();
    if opts.resume {
        if let Ok(old) = Manifest::read(&opts.out) {
            if old.fingerprint != fingerprint || old.shard != opts.shard.map(|(k, n)| [k, n]) {
                return Err(Error::Input(format!(
                    "--resume: {} holds a run of another scenario, input, version or shard (fingerprint {} vs {}); use another --out",
                    opts.out.display(),
                    old.fingerprint,
                    fingerprint
                )));
            }
        }
    }
    let owned;
    let prep = match prep {
        Some(p) => p,
        None => {
            owned = prepare(scn, gpu)?;
            &owned
        }
    };
    let total = prep.entries.len();
    let mine: Vec<Entry> = match opts.shard {
        Some((k, n)) => prep
            .entries
            .iter()
            .filter(|e| e.id % n == k)
            .cloned()
            .collect(),
        None => prep.entries.clone(),
    };
    manifest.shard = opts.shard.map(|(k, n)| [k, n]);
    manifest.entries_total = total;
    manifest.entries_planned = mine.len();
    manifest.write(&opts.out)?;
    let (mut journal, done_lines) = results::Journal::open(&opts.out, opts.resume)?;
    let done: std::collections::BTreeSet<usize> = done_lines.iter().map(|l| l.row.id).collect();
    let todo: Vec<Entry> = mine
        .iter()
        .filter(|e| !done.contains(&e.id))
        .cloned()
        .collect();
    let resumed = mine.len() - todo.len();
    let cpu_eval = planner::multigrid::evaluator(&prep.world)?;
    let own_grids = prep.world.has_own_grids();
    // Edge batches go to the GPU that `select_compute` chose (a real one for `auto`,
    // any for `gpu`) when the fields fit its storage binding; otherwise to the CPU.
    let gpu_eval = match gpu {
        // `auto` hands over a context only for a real GPU (D8); `gpu` always does.
        // Obstacle classes on their own grids are evaluated on the CPU only.
        Some(_) if own_grids => {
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
    let eval: &(dyn EdgeEvaluator + Sync) = match &gpu_eval {
        Some(g) => g,
        None => &*cpu_eval,
    };
    if let (Some(ctx), None) = (gpu, gpu_eval.as_ref()) {
        // The fields ran on the GPU but the edges fall back to the CPU: say so.
        manifest.compute_device = format!(
            "{} (distance fields); CPU, {} threads (edge evaluation)",
            ctx.describe(),
            rayon::current_num_threads()
        );
        manifest.write(&opts.out)?;
    }
    let bar = if opts.progress {
        indicatif::ProgressBar::new(mine.len() as u64)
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
    bar.set_position(resumed as u64);
    let tp = Instant::now();
    let mut planned_now = 0usize;
    let mut edges = 0u64;
    let mut all_lines = done_lines;
    // One GPU dispatch and readback per lockstep round costs far more than a CPU batch,
    // so GPU rounds gather more entries (results do not depend on either size).
    let (group, chunk) = if gpu_eval.is_some() {
        let g = opts.group.max(GPU_GROUP);
        (g, opts.chunk.max(2 * g))
    } else {
        (opts.group, opts.chunk.max(1))
    };
    for c in todo.chunks(chunk) {
        let c = match opts.stop_after {
            Some(s) if planned_now >= s => break,
            Some(s) => &c[..c.len().min(s - planned_now)],
            None => c,
        };
        let lines = plan_entries(&prep.world, eval, c, scn.planner.seed, group, true)?;
        if let Some(ctx) = gpu {
            // A device lost or faulted mid-run is an error, never silently bad results;
            // the journal keeps what was done, so `--resume` continues.
            ctx.check_errors()?;
        }
        edges += lines.iter().map(|l| l.row.edges_evaluated).sum::<u64>();
        journal.append(&lines)?;
        planned_now += lines.len();
        bar.inc(lines.len() as u64);
        all_lines.extend(lines);
    }
    bar.finish_and_clear();
    let planning_seconds = tp.elapsed().as_secs_f64();
    let complete = all_lines.len() == mine.len();
    let summary = if complete {
        let (summary, res) = results::write_final(&opts.out, all_lines, &prep.classes)?;
        write_maps_from(&opts.out, &prep.vol, &res)?;
        Some(summary)
    } else {
        None
    };
    if complete {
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
            },
        )?;
    }
    Ok(SweepReport {
        summary,
        planned_now,
        resumed,
        entries_in_run: mine.len(),
        wall_seconds: t0.elapsed().as_secs_f64(),
        planning_seconds,
        edges_evaluated: edges,
        compute_device,
        filters: prep.filters.clone(),
        fields_seconds: prep.fields_seconds,
    })
}

/// Writes the per-entry metrics of `res` as NIfTI maps on `vol`'s grid into `dir`
/// (value at each entry voxel, 0 elsewhere; infeasible entries −1), for overlay in
/// 3D Slicer.
pub fn write_maps_from(dir: &Path, vol: &LabelVolume, res: &results::ResultsFile) -> Result<()> {
    let grid = &vol.grid;
    let mut cost = crate::volume::Volume::filled(grid.clone(), 0.0f32);
    let mut status = crate::volume::Volume::filled(grid.clone(), 0u32);
    let mut dist: Vec<_> = res
        .obstacle_classes
        .iter()
        .map(|_| crate::volume::Volume::filled(grid.clone(), 0.0f32))
        .collect();
    for r in &res.entries {
        let Some(v) = grid.nearest_voxel(DVec3::from_array(r.position)) else {
            continue;
        };
        let idx = grid.index(v[0], v[1], v[2]);
        cost.data[idx] = r.cost.map(|c| c as f32).unwrap_or(-1.0);
        status.data[idx] = if r.line_feasible {
            3
        } else if r.feasible() {
            2
        } else {
            1
        };
        for (c, d) in dist.iter_mut().enumerate() {
            d.data[idx] = r.min_dist_mm[c].map(|x| x as f32).unwrap_or(-1.0);
        }
    }
    use crate::volume::nifti_io;
    nifti_io::write_float(
        &dir.join("map_cost.nii.gz"),
        &cost,
        "needleplan best path cost",
    )?;
    nifti_io::write_labels(&dir.join("map_feasible.nii.gz"), &status)?;
    for (c, d) in dist.iter().enumerate() {
        let name = &res.obstacle_classes[c];
        nifti_io::write_float(
            &dir.join(format!("map_min_dist_{name}.nii.gz")),
            d,
            "needleplan min distance mm",
        )?;
    }
    Ok(())
}

/// Joins shard outputs into the files a single run writes. Refuses shards of different
/// scenarios, inputs, seeds or versions; reports missing or duplicate shards by number.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Summary> {
    if dirs.is_empty() {
        return Err(Error::Input("merge: no shard directories given".into()));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let _lock = manifest::DirLock::acquire(out)?;
    let mut manifests = Vec::new();
    let mut unreadable = Vec::new();
    for d in dirs {
        if d.join("manifest.json").exists() {
            manifests.push((d.clone(), Manifest::read(d)?));
        } else {
            unreadable.push(d.display().to_string());
        }
    }
    let Some((d0, m0)) = manifests.first() else {
        return Err(Error::Input(format!(
            "merge: no shard output found (no manifest.json in {})",
            unreadable.join(", ")
        )));
    };
    let n = match m0.shard {
        Some([_, n]) => n,
        None => {
            return Err(Error::Input(format!(
                "merge: {} is not a shard (no --shard in its manifest)",
                d0.display()
            )))
        }
    };
    let mut seen = vec![Vec::new(); n];
    for (d, m) in &manifests {
        if m.fingerprint != m0.fingerprint
            || m.needleplan_version != m0.needleplan_version
            || m.seed != m0.seed
        {
            return Err(Error::Input(format!(
                "merge: {} comes from another scenario, input, seed or version than {}",
                d.display(),
                d0.display()
            )));
        }
        match m.shard {
            Some([k, nn]) if nn == n && k < n => seen[k].push(d.clone()),
            _ => {
                return Err(Error::Input(format!(
                    "merge: {} is not one of {n} shards",
                    d.display()
                )))
            }
        }
    }
    let dup: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, v)| v.len() > 1)
        .map(|(k, _)| k.to_string())
        .collect();
    if !dup.is_empty() {
        return Err(Error::Input(format!(
            "merge: duplicate shards {}",
            dup.join(", ")
        )));
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_empty())
        .map(|(k, _)| k.to_string())
        .collect();
    if !missing.is_empty() {
        let why = if unreadable.is_empty() {
            String::new()
        } else {
            format!(" (no manifest.json in {})", unreadable.join(", "))
        };
        return Err(Error::Input(format!(
            "merge: missing shards {} of {n}{why}; rerun them (sweep --shard K/{n} --resume) and merge again",
            missing.join(", ")
        )));
    }
    let mut lines = Vec::new();
    for (d, m) in &manifests {
        if m.finished_utc.is_none() {
            let k = m.shard.map(|s| s[0]).unwrap_or(0);
            return Err(Error::Input(format!(
                "merge: shard {k} ({}) did not finish; rerun it with --resume",
                d.display()
            )));
        }
        let (l, _) = results::read_journal(&d.join("journal.jsonl"))?;
        if l.len() != m.entries_planned {
            return Err(Error::Input(format!(
                "merge: {} holds {} of its {} entries",
                d.display(),
                l.len(),
                m.entries_planned
            )));
        }
        lines.extend(l);
    }
    let scn = Scenario::from_toml(&m0.scenario, Path::new(&m0.scenario_dir))?;
    let classes: Vec<String> = scn
        .labels
        .obstacles
        .iter()
        .map(|o| o.name.clone())
        .collect();
    let (summary, res) = results::write_final(out, lines, &classes)?;
    let (_, vol) = scn.load_model()?;
    write_maps_from(out, &vol, &res)?;
    let mut m = m0.clone();
    m.shard = None;
    m.subcommand = Some("merge".into());
    m.entries_planned = m.entries_total;
    m.command_line = std::env::args().collect();
    m.finished_utc = Some(manifest::now_utc());
    m.wall_seconds = None;
    m.write(out)?;
    manifest::write_run_info(out, &manifest::merged_run_info(&manifests)?)?;
    Ok(summary)
}
