//! The exhaustive entry-point search (D7, D9, D10): every entry planned with line,
//! arc and RRT*, in lockstep groups whose candidate edges are evaluated in one batch,
//! with resumable, shardable, mergeable results.

pub mod entries;
pub mod exchange;
pub mod manifest;
mod maps;
mod merge;
pub mod results;
mod run;
pub mod single;
pub mod tolerance;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

use glam::DVec3;
use rayon::prelude::*;

use crate::cost::EdgeEvaluator;
use crate::error::{Error, Result};
use crate::field::{self, DistanceFields};
use crate::gpu::{Backend, GpuContext};
use crate::planner::profile::{ProfileIndex, ProfileRecord, PROFILE_STEP_MM};
use crate::planner::{self, Clearances, Method, PathResult, PlanOutcome, World};
use crate::scenario::Scenario;
use crate::volume::LabelVolume;

pub use entries::{Entry, FilterReport};
pub use exchange::{arcs_of, ExchangeSummary};
pub use manifest::Manifest;
pub use maps::write_maps_from;
pub use merge::merge;
pub use results::{EntryRow, JournalLine, PathRecord, Summary};
pub use run::{run_sweep, run_sweep_prepared};

/// A row's place on the cortex for the placement tolerance ([`tolerance`], which reads
/// no results type).
impl tolerance::Placed for EntryRow {
    fn placed_at(&self) -> [f64; 3] {
        self.position
    }
    fn has_path(&self) -> bool {
        self.feasible()
    }
}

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
    prepare_with(scn, gpu, &Control::default())
}

/// [`prepare`], stopping with [`Error::Cancelled`] between its stages once `control`
/// is cancelled.
pub fn prepare_with(
    scn: &Scenario,
    gpu: Option<&GpuContext>,
    control: &Control,
) -> Result<Prepared> {
    prepare_fields(scn, gpu, control, false)
}

/// [`prepare_with`]; with `map_field` (and the map search as the scenario's method),
/// the map search's cost-to-go field (D17) is built too, on a thread of its own while
/// the sulcal depth and the entries are computed (the build is serial). A sweep asks for
/// it when it will not read the field from a file.
pub fn prepare_fields(
    scn: &Scenario,
    gpu: Option<&GpuContext>,
    control: &Control,
    map_field: bool,
) -> Result<Prepared> {
    prepare_fields_from(scn, scn.load_model_grids()?, gpu, control, map_field)
}

/// A scenario's model as [`Scenario::load_model_grids`] reads it: the effective
/// scenario, the label volume and the obstacle classes' own grids.
pub type Model = (
    Scenario,
    LabelVolume,
    Vec<Option<crate::volume::compose::ClassGrid>>,
);

/// [`prepare_fields`] from `model`, read from `scn` by [`Scenario::load_model_grids`].
pub fn prepare_fields_from(
    scn: &Scenario,
    model: Model,
    gpu: Option<&GpuContext>,
    control: &Control,
    map_field: bool,
) -> Result<Prepared> {
    let given = scn.clone();
    let (eff, vol, own) = model;
    control.check()?;
    let scn = &eff;
    let t = Instant::now();
    let fields: DistanceFields = field::compute_fields(scn, &vol, gpu)?;
    let fields_seconds = t.elapsed().as_secs_f64();
    control.check()?;
    let goal = planner::target_goal_mask(scn, &vol, gpu)?;
    let classes = fields.names.clone();
    let mut world = planner::build_world(scn, &vol, fields, Some(goal))?;
    planner::multigrid::attach_own_grids(&mut world, &own, gpu)?;
    let map_field = map_field && world.planner.method == crate::scenario::PlanMethod::Map;
    let (sulcal_depth, found) = std::thread::scope(|sc| -> Result<_> {
        let builder = map_field.then(|| {
            sc.spawn(|| {
                world.map_shared();
            })
        });
        let depth = (|| -> Result<_> {
            let brain: Vec<bool> = vol
                .data
                .iter()
                .map(|l| !scn.labels.outside.contains(l))
                .collect();
            let t = Instant::now();
            let (d, hull) = field::derived::sulcal_depth_with_hull(
                &brain,
                &vol.grid,
                field::derived::HULL_CLOSING_RADIUS_MM,
                gpu,
            )?;
            let depth_seconds = t.elapsed().as_secs_f64();
            control.check()?;
            // The entries take the depth's hull when the CPU built it (as they would
            // build it themselves); a device's hull is left to them.
            let hull = gpu.is_none().then_some(&hull);
            let found = entries::find_entries_with(scn, &vol, &d, hull, world.goal_centroid)?;
            Ok((d, (found, depth_seconds)))
        })();
        if let Some(b) = builder {
            b.join()
                .map_err(|_| Error::Input("the cost-to-go builder panicked".into()))?;
        }
        depth
    })?;
    let ((entries, filters), depth_seconds) = found;
    // The distance fields and the sulcal depth (not the world, the entries or the field).
    let fields_seconds = fields_seconds + depth_seconds;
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
    /// Cancellation and progress, for a caller on another thread (the Python module);
    /// the default is never cancelled and read by no one.
    pub control: Control,
    /// The map search's cost-to-go field file (D17) to read, or to write when missing;
    /// `None`: `cost_to_go.bin` in `out` (rebuilt by a fresh run, read by `--resume`).
    pub cost_to_go: Option<PathBuf>,
}

/// Stops a running sweep from another thread and reports its progress. Clones share
/// one state. A sweep checks it between its preparation stages and before each
/// lockstep group, and stops with [`Error::Cancelled`]: the groups in flight are
/// dropped, every chunk journaled before stays (so `--resume` continues), and no
/// output file is left half written.
#[derive(Clone, Debug, Default)]
pub struct Control {
    cancelled: Arc<AtomicBool>,
    done: Arc<AtomicUsize>,
    total: Arc<AtomicUsize>,
}

impl Control {
    /// Asks the sweep to stop at its next check.
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::SeqCst);
    }

    /// True once [`Control::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::SeqCst)
    }

    /// `Err(Error::Cancelled)` once cancelled.
    pub fn check(&self) -> Result<()> {
        if self.is_cancelled() {
            Err(Error::Cancelled)
        } else {
            Ok(())
        }
    }

    /// Entries finished (resumed ones included) and entries of the run; `(0, 0)` until
    /// planning starts.
    pub fn progress(&self) -> (usize, usize) {
        (
            self.done.load(Ordering::SeqCst),
            self.total.load(Ordering::SeqCst),
        )
    }

    pub(crate) fn set_progress(&self, done: usize, total: usize) {
        self.total.store(total, Ordering::SeqCst);
        self.done.store(done, Ordering::SeqCst);
    }

    pub(crate) fn add_done(&self, n: usize) {
        self.done.fetch_add(n, Ordering::SeqCst);
    }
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
            control: Control::default(),
            cost_to_go: None,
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
    /// The neighbour exchange of a whole map run (D17), when it ran.
    pub exchange: Option<ExchangeSummary>,
    /// What a finished run wrote (for its report, without reading it back).
    pub written: Option<results::Written>,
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

/// The method of a stored name (`line`, `curve`, `rrt`, `map`).
pub(crate) fn method_from_name(s: &str) -> Option<Method> {
    [Method::Line, Method::Curve, Method::RrtStar, Method::Map]
        .into_iter()
        .find(|&m| method_name(m) == s)
}

fn method_name(m: Method) -> &'static str {
    match m {
        Method::Line => "line",
        Method::Curve => "curve",
        Method::RrtStar => "rrt",
        Method::Map => "map",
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
fn entry_line(
    world: &World,
    profiles: Option<&ProfileIndex>,
    e: &Entry,
    outs: &[PlanOutcome],
) -> Result<JournalLine> {
    let classes = world.fields.classes();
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
        map_feasible: o.map.is_some(),
        map_cost: o.map.as_ref().map(|p| p.cost),
        search_end: o.map_end.map(|e| e.label()),
        map_exchange: false,
        map_second_look: false,
        map_refined: false,
        method: best.map(|p| method_name(p.method).to_string()),
        cost: best.map(|p| p.cost),
        length_mm: best.map(|p| p.length),
        min_dist_mm: (0..classes)
            .map(|c| best.and_then(|p| p.min_dist.get(c).copied()))
            .collect(),
        placement_tolerance_mm: None,
        rrt_first_iteration: o.rrt_first_iteration,
        iterations_used: outs.iter().map(|o| o.iterations).sum(),
        edges_evaluated: outs.iter().map(|o| o.edges_evaluated).sum(),
        failure: if best.is_some() {
            None
        } else {
            failure_of(outs)
        },
        end: results::EndColumns::of(world, e.pos.to_array(), best.map(|p| p.arcs.as_slice())),
    };
    let profile = match (best, profiles) {
        (Some(p), Some(ix)) => Some(ProfileRecord::of(
            method_name(p.method),
            &ix.profile(&p.arcs, PROFILE_STEP_MM)?,
        )),
        _ => None,
    };
    Ok(JournalLine {
        row,
        path: best.map(path_record),
        profile,
    })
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
        Method::Map => o.map.as_ref(),
    }
}

/// Plans a set of entries with the given evaluator; results do not depend on `group`
/// or the number of threads. The lines carry no profile (see [`plan_entries_profiled`]).
pub fn plan_entries(
    world: &World,
    eval: &(dyn EdgeEvaluator + Sync),
    entries: &[Entry],
    seed: u64,
    group: usize,
    parallel: bool,
) -> Result<Vec<JournalLine>> {
    plan_entries_inner(
        world,
        Profiles::None,
        eval,
        entries,
        seed,
        group,
        parallel,
        &Control::default(),
    )
}

/// Where the lines of [`plan_entries_profiled`] get the clearance profile of their
/// chosen path (issue 23).
#[derive(Clone, Copy)]
pub enum Profiles<'a> {
    /// Nowhere: the lines carry no profile, and each its path's exact clearance.
    None,
    /// From this index (the world's, built once per run), as each line is planned.
    Now(&'a ProfileIndex<'a>),
    /// In a later stage ([`exchange::fill_profiles`]), which also gives each line its
    /// path's exact clearance, the profile's closest approach per class: the lines
    /// carry neither (a map run with the neighbour exchange, whose paths may still
    /// change; on the real 2 mm STN case this measures each clearance once instead of
    /// twice).
    Later,
}

/// [`plan_entries`] (in parallel) with the clearance profile of each chosen path (issue
/// 23) as `profiles` says, checking `control` before each lockstep group — a cancelled
/// call returns [`Error::Cancelled`] and no lines.
pub fn plan_entries_profiled(
    world: &World,
    profiles: Profiles<'_>,
    eval: &(dyn EdgeEvaluator + Sync),
    entries: &[Entry],
    seed: u64,
    group: usize,
    control: &Control,
) -> Result<Vec<JournalLine>> {
    plan_entries_inner(world, profiles, eval, entries, seed, group, true, control)
}

fn plan_entries_inner(
    world: &World,
    profiles: Profiles<'_>,
    eval: &(dyn EdgeEvaluator + Sync),
    entries: &[Entry],
    seed: u64,
    group: usize,
    parallel: bool,
    control: &Control,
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
    let which = match profiles {
        Profiles::Later => Clearances::Later,
        _ => Clearances::Best,
    };
    let profiles = match profiles {
        Profiles::Now(ix) => Some(ix),
        _ => None,
    };
    let outs: Vec<PlanOutcome> = if parallel {
        let parts: Vec<Result<Vec<PlanOutcome>>> = tasks
            .par_chunks(group)
            .map(|c| {
                control.check()?;
                planner::plan_by_method_with(world, eval, c, group, which)
            })
            .collect();
        let mut v = Vec::with_capacity(tasks.len());
        for p in parts {
            v.extend(p?);
        }
        v
    } else {
        control.check()?;
        planner::plan_by_method_with(world, eval, &tasks, group, which)?
    };
    let mut starts = Vec::with_capacity(entries.len());
    let mut k = 0;
    for e in entries {
        starts.push(k);
        k += e.headings.len();
    }
    let line =
        |(e, &k): (&Entry, &usize)| entry_line(world, profiles, e, &outs[k..k + e.headings.len()]);
    if parallel {
        entries.par_iter().zip(&starts).map(line).collect()
    } else {
        entries.iter().zip(&starts).map(line).collect()
    }
}
