//! The `needleplan` binary: parse → validate → run → exit code.

mod cli;

use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::Parser;

use cli::{
    BenchArgs, Cli, Command, FieldsArgs, FiguresArgs, MergeArgs, PhantomArgs, PlanArgs, ReportArgs,
    ScenarioArgs, ScenarioOpt, ScoreArgs, StudyArgs, SweepArgs,
};
use needleplan::volume::{nifti_io, phantom};
use needleplan::Scenario;

fn main() -> ExitCode {
    // Before any thread starts (see gpu::headless_runtime_dir).
    needleplan::gpu::headless_runtime_dir();
    let cli = Cli::parse();
    let level = match cli.verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(level))
        .format_timestamp(None)
        .init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Scenario(a) => cmd_scenario(a),
        Command::Phantom(a) => cmd_phantom(a),
        Command::Sweep(a) => cmd_sweep(a),
        Command::Merge(a) => cmd_merge(a),
        Command::Fields(a) => cmd_fields(a),
        Command::Plan(a) => cmd_plan(a),
        Command::Figures(a) => cmd_figures(a),
        Command::Bench(a) => cmd_bench(a),
        Command::Study(a) => cmd_study(a),
        Command::Report(a) => cmd_report(a),
        Command::Score(a) => cmd_score(a),
    }
}

/// Loads the scenario named by `--scenario`, or the built-in default.
fn load_scenario(opt: &ScenarioOpt) -> Result<Scenario> {
    match &opt.scenario {
        Some(p) => Ok(Scenario::load(p)?),
        None => Ok(Scenario::default()),
    }
}

/// Refuses a scenario with `[[targets]]` in a command that plans to one target.
fn one_target(scn: &Scenario, command: &str) -> Result<()> {
    if !scn.targets.is_empty() {
        bail!(
            "{command}: scenario {:?} has [[targets]]; use `sweep`, or pass a sweep folder of one target (OUT/<target>/), or a scenario with one [target]",
            scn.name
        );
    }
    Ok(())
}

/// `--out` if given, else `output/<scenario name>/` joined with `sub` (may be empty).
fn out_or_default(
    out: Option<std::path::PathBuf>,
    scn: &Scenario,
    sub: &str,
) -> Result<std::path::PathBuf> {
    match out {
        Some(o) => Ok(o),
        None => Ok(default_output_dir(scn)?.join(sub)),
    }
}

fn default_output_dir(scn: &Scenario) -> Result<std::path::PathBuf> {
    Ok(needleplan::sweep::manifest::default_output_dir(scn)?)
}

/// Creates the output folder `dir`, locks it against a second run writing into it at
/// once and starts its manifest (written now, finished by [`finish_output`]).
fn start_output(
    dir: &std::path::Path,
    subcommand: &str,
    scn: &Scenario,
    backend: needleplan::gpu::Backend,
    device: &str,
) -> Result<(
    needleplan::sweep::manifest::DirLock,
    needleplan::sweep::Manifest,
)> {
    std::fs::create_dir_all(dir)
        .map_err(|e| needleplan::Error::Io {
            path: dir.to_path_buf(),
            cause: e,
        })
        .context("creating the output folder")?;
    let lock = needleplan::sweep::manifest::DirLock::acquire(dir)?;
    let m = needleplan::sweep::Manifest::start(
        subcommand,
        scn,
        backend,
        device,
        std::env::args().collect(),
    )?;
    m.write(dir)?;
    Ok((lock, m))
}

/// Completes and rewrites the manifest of a finished run in `dir`.
fn finish_output(
    dir: &std::path::Path,
    mut m: needleplan::sweep::Manifest,
    t0: std::time::Instant,
) -> Result<()> {
    m.finish(t0.elapsed().as_secs_f64());
    m.write(dir)?;
    Ok(())
}

fn cmd_scenario(a: ScenarioArgs) -> Result<()> {
    if a.print_default {
        print!("{}", Scenario::default().to_toml());
        return Ok(());
    }
    if let Some(p) = a.check {
        let s = Scenario::load(&p)?;
        let (_, vol) = s.load_model()?;
        eprintln!(
            "{}: ok ({}×{}×{} voxels)",
            p.display(),
            vol.grid.dims[0],
            vol.grid.dims[1],
            vol.grid.dims[2]
        );
        print!("{}", s.to_toml());
        return Ok(());
    }
    bail!("nothing to do: pass --print-default or --check FILE")
}

fn cmd_phantom(a: PhantomArgs) -> Result<()> {
    let vol = phantom::generate(a.resolution as f64);
    nifti_io::write_labels(&a.out, &vol)?;
    eprintln!(
        "wrote {} ({}×{}×{} voxels of {} mm)",
        a.out.display(),
        vol.grid.dims[0],
        vol.grid.dims[1],
        vol.grid.dims[2],
        a.resolution
    );
    Ok(())
}

fn set_threads(threads: Option<usize>) -> Result<()> {
    if let Some(n) = threads {
        if n == 0 {
            bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting the thread count")?;
    }
    Ok(())
}

fn cmd_sweep(a: SweepArgs) -> Result<()> {
    set_threads(a.threads)?;
    let mut scn = load_scenario(&a.scenario)?;
    if let Some(c) = a.clearance {
        scn.cost.clearance = c;
    }
    if let Some(n) = a.iterations {
        scn.planner.iterations = n;
    }
    if let Some(n) = a.max_iterations {
        scn.planner.max_iterations = n;
    }
    if let Some(s) = a.seed {
        scn.planner.seed = s;
    }
    scn.validate()?;
    let out = match a.out {
        Some(o) => o,
        None => default_output_dir(&scn)?,
    };
    let opts = needleplan::sweep::SweepOptions {
        out: out.clone(),
        resume: a.resume,
        shard: a.shard,
        backend: a.backend,
        group: a.group,
        stop_after: a.stop_after,
        progress: true,
        command_line: std::env::args().collect(),
        ..Default::default()
    };
    if !scn.targets.is_empty() {
        return sweep_targets(&scn, &opts, a.no_figures);
    }
    let rep = needleplan::sweep::run_sweep(&scn, &opts)
        .with_context(|| format!("sweep of scenario {:?}", scn.name))?;
    eprintln!("entry filters: {}", rep.filters);
    eprintln!(
        "compute: {}; distance fields {:.2} s",
        rep.compute_device, rep.fields_seconds
    );
    if rep.resumed > 0 {
        eprintln!("resumed: {} entries were already done", rep.resumed);
    }
    let per = if rep.planned_now > 0 {
        rep.planning_seconds / rep.planned_now as f64
    } else {
        0.0
    };
    eprintln!(
        "planned {} entries in {:.2} s: {:.2} ms per entry, {:.1} entries/s, {:.3e} edges/s",
        rep.planned_now,
        rep.planning_seconds,
        per * 1e3,
        if per > 0.0 { 1.0 / per } else { 0.0 },
        rep.edges_evaluated as f64 / rep.planning_seconds.max(1e-9)
    );
    match &rep.summary {
        Some(s) => {
            println!("{s}");
            after_sweep(&scn, &out, !a.no_figures)?;
            eprintln!("results in {}", out.display());
        }
        None => eprintln!(
            "stopped after {} of {} entries; continue with --resume",
            rep.resumed + rep.planned_now,
            rep.entries_in_run
        ),
    }
    Ok(())
}

/// `sweep` of a scenario with `[[targets]]`: one sweep per target into OUT/<name>/
/// (with Fig. 7 and 8 each), then the bilateral summary.
fn sweep_targets(
    scn: &Scenario,
    opts: &needleplan::sweep::SweepOptions,
    no_figures: bool,
) -> Result<()> {
    use needleplan::study::{targets, Reuse};
    if opts.shard.is_some() {
        bail!("--shard: scenario {:?} has [[targets]]; sweep one target at a time to shard it, or shard a study over its points", scn.name);
    }
    let gpu = needleplan::gpu::select_compute(opts.backend)?;
    let mut reuse = Reuse::new(gpu.as_ref());
    let run = targets::run_targets(scn, opts, gpu.as_ref(), &mut reuse, opts.resume)
        .with_context(|| format!("sweep of scenario {:?}", scn.name))?;
    eprintln!("{}", reuse.stats);
    for (name, dir, rep) in &run.sweeps {
        let name = name.as_deref().unwrap_or("target");
        match rep {
            None => eprintln!("{name}: already finished in {}", dir.display()),
            Some(r) if r.summary.is_none() => eprintln!(
                "{name}: stopped after {} of {} entries; continue with --resume",
                r.resumed + r.planned_now,
                r.entries_in_run
            ),
            Some(r) => eprintln!(
                "{name}: {} planned in {:.2} s ({})",
                r.planned_now, r.planning_seconds, r.filters
            ),
        }
        if let Ok(res) = needleplan::sweep::results::read_results(dir) {
            let s = needleplan::sweep::Summary::of(&res.entries, &res.obstacle_classes);
            println!("== {name} ==\n{s}");
        }
        if rep.as_ref().is_some_and(|r| r.summary.is_some()) {
            let one = needleplan::sweep::manifest::scenario_of_run(dir)?;
            after_sweep(&one, dir, !no_figures)?;
        }
    }
    match &run.bilateral {
        Some(b) => {
            println!("{b}");
            eprintln!("wrote {}", opts.out.join("bilateral.json").display());
        }
        None if run
            .sweeps
            .iter()
            .all(|s| s.2.as_ref().is_none_or(|r| r.summary.is_some())) =>
        {
            eprintln!("no bilateral summary: the targets are not one left and one right")
        }
        None => {}
    }
    eprintln!("results in {}", opts.out.display());
    Ok(())
}

fn cmd_study(a: StudyArgs) -> Result<()> {
    use needleplan::study;
    set_threads(a.threads)?;
    let mut scn = load_scenario(&a.scenario)?;
    if let Some(n) = a.iterations {
        scn.planner.iterations = n;
    }
    if let Some(s) = a.seed {
        scn.planner.seed = s;
    }
    scn.validate()?;
    let varies = a
        .vary
        .iter()
        .map(|v| study::Vary::parse(v, &scn))
        .collect::<needleplan::Result<Vec<_>>>()?;
    let out = out_or_default(a.out, &scn, "study")?;
    let opts = study::StudyOptions {
        out: out.clone(),
        shard: a.shard,
        resume: a.resume,
        collect_only: a.collect,
        backend: a.backend,
        group: a.group,
        progress: true,
        command_line: std::env::args().collect(),
    };
    let rep = study::run_study(&scn, &varies, &opts)
        .with_context(|| format!("study of scenario {:?}", scn.name))?;
    eprintln!("compute: {}; {}", rep.compute_device, rep.reuse);
    eprintln!(
        "{} of {} points in this run: {} sweeps planned, {} already finished, {:.2} s",
        rep.points_mine, rep.points_total, rep.sweeps_run, rep.sweeps_skipped, rep.wall_seconds
    );
    for (dir, b) in &rep.bilateral {
        println!("{}:\n{b}", dir.display());
    }
    match &rep.rows {
        Some(rows) => {
            print!("{}", study_table(&varies, rows));
            eprintln!(
                "wrote {} and {}",
                out.join("study.csv").display(),
                out.join("study.png").display()
            );
        }
        None => eprintln!(
            "not every point has finished: study.csv and study.png are written by the run that finishes the last one (run again with --resume)"
        ),
    }
    Ok(())
}

/// The study's rows as a text table (percent of entries feasible).
fn study_table(varies: &[needleplan::study::Vary], rows: &[needleplan::study::StudyRow]) -> String {
    let mut s = String::new();
    let keys: Vec<String> = varies.iter().map(|v| v.key.clone()).collect();
    s.push_str(&format!(
        "{}  {:>7} {:>15} {:>15} {:>15} {:>15} {:>8}\n",
        keys.join("  "),
        "entries",
        "straight",
        "arc",
        "RRT*",
        "any",
        "median c"
    ));
    for r in rows {
        let vals: Vec<String> = r
            .values
            .iter()
            .zip(varies)
            .zip(&keys)
            .map(|(((_, x), v), k)| format!("{:>w$}", v.label(*x), w = k.chars().count()))
            .collect();
        let m = &r.summary;
        let f = |n: usize| {
            format!(
                "{n} ({:.1} %)",
                if m.entries == 0 {
                    0.0
                } else {
                    100.0 * n as f64 / m.entries as f64
                }
            )
        };
        let t = r
            .target
            .as_deref()
            .map(|t| format!(" {t}"))
            .unwrap_or_default();
        s.push_str(&format!(
            "{}  {:>7} {:>15} {:>15} {:>15} {:>15} {:>8}{t}\n",
            vals.join("  "),
            m.entries,
            f(m.feasible_straight),
            f(m.feasible_curve),
            f(m.feasible_rrt),
            f(m.feasible_any),
            m.median_cost
                .map(|c| format!("{c:.4}"))
                .unwrap_or_else(|| "-".into())
        ));
    }
    s
}

fn cmd_merge(a: MergeArgs) -> Result<()> {
    use needleplan::sweep::manifest::scenario_of_run;
    let out = match a.out {
        Some(o) => o,
        None => default_output_dir(&scenario_of_run(&a.shards[0])?)?,
    };
    let s = needleplan::sweep::merge(&a.shards, &out)?;
    println!("{s}");
    let scn = scenario_of_run(&out)?;
    after_sweep(&scn, &out, !a.no_figures)?;
    eprintln!("merged {} shards into {}", a.shards.len(), out.display());
    Ok(())
}

/// After a finished sweep (or merge) in `dir`: Fig. 7 and 8 (with `figures`; a missing
/// GPU adapter only skips them with a warning), then the cortex map meshes, the
/// best-path markups and `report.html`.
fn after_sweep(scn: &Scenario, dir: &std::path::Path, figures: bool) -> Result<()> {
    let res = needleplan::sweep::results::read_results(dir)?;
    let (eff, vol) = scn.load_model()?;
    let cortex = needleplan::scenario_figures::cortex_mesh(&eff, &vol)?;
    if figures {
        match needleplan::scenario_figures::Painter::new() {
            Ok(painter) => {
                let w = needleplan::scenario_figures::sweep_figures(
                    &painter,
                    scn,
                    &cortex,
                    &res,
                    dir,
                    (1600, 1200),
                )?;
                report_written(&w);
            }
            Err(e) => eprintln!("warning: Fig. 7 and 8 skipped: {e}"),
        }
    }
    write_report_files(scn, dir, &cortex, &res)
}

/// Writes the 3-D exports and `report.html` of the sweep in `dir`.
fn write_report_files(
    scn: &Scenario,
    dir: &std::path::Path,
    cortex: &needleplan::render::Mesh,
    res: &needleplan::sweep::results::ResultsFile,
) -> Result<()> {
    use needleplan::report;
    let t = std::time::Instant::now();
    let paths = report::read_paths(dir)?;
    let files = report::write_exports(dir, &scn.name, cortex, res, &paths)?;
    let page = report::write_report(dir, Some(cortex))?;
    for f in files.iter().chain(std::iter::once(&page)) {
        eprintln!("wrote {}", f.display());
    }
    log::info!("report and exports in {:.2} s", t.elapsed().as_secs_f64());
    Ok(())
}

fn cmd_report(a: ReportArgs) -> Result<()> {
    use needleplan::sweep::manifest::{check_provenance, scenario_of_run};
    let (given, from) = given_and_from(&a.scenario, &a.from)?;
    if !from.join("results.json").exists() {
        bail!(
            "{} holds no finished sweep (no results.json); run `needleplan sweep` first or pass its folder with --from",
            from.display()
        );
    }
    // The scenario given must be the sweep's; without one, the sweep's own.
    let scn = match given {
        Some(s) => check_provenance(&from, &s)?,
        None => scenario_of_run(&from)?,
    };
    after_sweep(&scn, &from, false)
}

/// The scenario a reader of a sweep folder was given (`-s`, if any) and the folder it
/// reads: `--from`, else that scenario's default folder, else the built-in default's.
fn given_and_from(
    scenario: &ScenarioOpt,
    from: &Option<std::path::PathBuf>,
) -> Result<(Option<Scenario>, std::path::PathBuf)> {
    let given = match &scenario.scenario {
        Some(p) => Some(Scenario::load(p)?),
        None => None,
    };
    let from = match (from, &given) {
        (Some(f), _) => f.clone(),
        (None, Some(s)) => default_output_dir(s)?,
        (None, None) => default_output_dir(&Scenario::default())?,
    };
    Ok((given, from))
}

fn report_written(w: &[needleplan::scenario_figures::Written]) {
    for f in w {
        eprintln!("wrote {} ({:.2} s)", f.path.display(), f.seconds);
        if let Some(n) = &f.note {
            eprintln!("  {n}");
        }
    }
}

fn cmd_figures(a: FiguresArgs) -> Result<()> {
    use needleplan::scenario_figures;
    use needleplan::sweep::manifest::{check_provenance, scenario_of_run};
    let (given, from) = given_and_from(&a.scenario, &a.from)?;
    let has_results = from.join("results.json").exists();
    // The scenario to draw: the one given, checked against the sweep's manifest; else
    // the sweep's own; else (no sweep yet) the built-in default.
    let scn = match (given, has_results) {
        (Some(s), true) => check_provenance(&from, &s)?,
        (Some(s), false) => s,
        (None, true) => scenario_of_run(&from)?,
        (None, false) => Scenario::default(),
    };
    let from = &from;
    let out = a.out.clone().unwrap_or_else(|| from.clone());
    one_target(&scn, "figures")?;
    let painter = scenario_figures::Painter::new()?;
    if !has_results {
        eprintln!(
            "no sweep results in {}: running the sweep first",
            from.display()
        );
        let opts = needleplan::sweep::SweepOptions {
            out: from.clone(),
            command_line: std::env::args().collect(),
            ..Default::default()
        };
        needleplan::sweep::run_sweep(&scn, &opts)?;
    }
    let res = needleplan::sweep::results::read_results(from)?;
    if a.trials == 0 {
        bail!("--trials must be at least 1");
    }
    let row = match a.entry {
        Some(id) => res
            .entries
            .iter()
            .find(|r| r.id == id)
            .with_context(|| format!("--entry {id}: no such entry in {}", from.display()))?,
        None => scenario_figures::showcase_entry(&res).context("the sweep has no entries")?,
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let prep = needleplan::sweep::prepare(&scn, None)?;
    let cortex = scenario_figures::cortex_mesh(&prep.scn, &prep.vol)?;
    let mut written = scenario_figures::sweep_figures(&painter, &scn, &cortex, &res, &out, a.size)?;
    written.extend(scenario_figures::planning_figures(
        &painter, &prep.scn, &prep, row, &out, a.size, a.trials,
    )?);
    report_written(&written);
    Ok(())
}

fn cmd_fields(a: FieldsArgs) -> Result<()> {
    use needleplan::field;
    use needleplan::FloatVolume;

    if !(a.closing_radius_mm.is_finite() && (0.0..=100.0).contains(&a.closing_radius_mm)) {
        bail!(
            "--closing-radius-mm must be between 0 and 100, got {}",
            a.closing_radius_mm
        );
    }
    let given = load_scenario(&a.scenario)?;
    let out = out_or_default(a.out, &given, "fields")?;
    let (scn, vol, own) = given
        .load_model_grids()
        .context("loading the label volume")?;
    let gpu = needleplan::gpu::select_compute(a.backend)?;
    let device = match &gpu {
        Some(ctx) => ctx.describe(),
        None => format!("CPU ({} threads)", rayon::current_num_threads()),
    };
    log::info!("distance fields on {device}");
    let t_run = std::time::Instant::now();
    let (_lock, manifest) = start_output(&out, "fields", &given, a.backend, &device)?;
    let t0 = std::time::Instant::now();
    let fields = field::compute_fields(&scn, &vol, gpu.as_ref())?;
    log::info!(
        "{} distance fields in {:.3} s",
        fields.classes(),
        t0.elapsed().as_secs_f64()
    );
    for (c, (name, data)) in fields.names.iter().zip(fields.fields).enumerate() {
        let path = out.join(format!("dist_{name}.nii.gz"));
        // A class on its own grid: its distance map on that grid (D2).
        let fv = match own.get(c).and_then(Option::as_ref) {
            Some(cg) => FloatVolume {
                grid: cg.grid.clone(),
                data: field::edt(&cg.mask, &cg.grid, gpu.as_ref())?,
            },
            None => FloatVolume {
                grid: vol.grid.clone(),
                data,
            },
        };
        nifti_io::write_float(&path, &fv, &format!("distance to {name} (mm)"))?;
        eprintln!("wrote {}", path.display());
    }
    let mut outside = scn.labels.outside.clone();
    outside.sort_unstable();
    let brain: Vec<bool> = vol
        .data
        .iter()
        .map(|v| outside.binary_search(v).is_err())
        .collect();
    let t0 = std::time::Instant::now();
    let depth = field::sulcal_depth(&brain, &vol.grid, a.closing_radius_mm, gpu.as_ref())?;
    log::info!("sulcal depth in {:.3} s", t0.elapsed().as_secs_f64());
    let path = out.join("sulcal_depth.nii.gz");
    let fv = FloatVolume {
        grid: vol.grid.clone(),
        data: depth,
    };
    nifti_io::write_float(&path, &fv, "sulcal depth (mm)")?;
    eprintln!("wrote {}", path.display());
    finish_output(&out, manifest, t_run)
}

fn cmd_plan(a: PlanArgs) -> Result<()> {
    use glam::DVec3;
    use needleplan::planner::{self, export};
    use std::time::Instant;

    let mut scn = load_scenario(&a.scenario)?;
    if let Some(c) = a.clearance {
        scn.cost.clearance = c;
    }
    if let Some(n) = a.iterations {
        scn.planner.iterations = n;
    }
    if let Some(n) = a.max_iterations {
        scn.planner.max_iterations = n;
    }
    if let Some(k) = a.seed {
        scn.planner.seed = k;
    }
    scn.validate()?;
    let out_dir = out_or_default(a.out, &scn, "plan")?;
    one_target(&scn, "plan")?;
    let given = scn.clone();
    let (scn, vol, own) = given.load_model_grids()?;
    if vol.grid.nearest_voxel(DVec3::from_array(a.entry)).is_none() {
        bail!(
            "--entry {:?} mm lies outside the volume of scenario {:?}",
            a.entry,
            scn.name
        );
    }
    let t_run = Instant::now();
    let (_lock, manifest) = start_output(
        &out_dir,
        "plan",
        &given,
        needleplan::gpu::Backend::Cpu,
        &format!("CPU ({} threads)", rayon::current_num_threads()),
    )?;
    let t = Instant::now();
    let fields = needleplan::field::compute_fields(&scn, &vol, None)?;
    let mut world = planner::build_world(&scn, &vol, fields, None)?;
    planner::multigrid::attach_own_grids(&mut world, &own, None)?;
    eprintln!(
        "distance fields and world: {:.2} s",
        t.elapsed().as_secs_f64()
    );
    let entry = DVec3::from_array(a.entry);
    // Say why nothing can be found when the entry itself is too close to an obstacle.
    let v = world.fields.grid.voxel_from_world().transform_point3(entry);
    for (c, name) in world.fields.names.iter().enumerate() {
        let d = world.fields.sample_voxel(c, v.to_array()) as f64;
        if d <= world.cost.r_c {
            eprintln!(
                "warning: the entry is {d:.2} mm from {name}, within r_c = {} mm: no path can start there",
                world.cost.r_c
            );
        }
    }
    let heading = match a.heading {
        Some(h) => DVec3::from_array(h)
            .try_normalize()
            .context("--heading must not be the zero vector")?,
        None => (world.goal_point - entry)
            .try_normalize()
            .context("the entry coincides with the target point")?,
    };
    let eval = planner::multigrid::evaluator(&world)?;
    // Line + curve alone, for their timing.
    let t = Instant::now();
    let mut qs = vec![planner::linear::query(&world, entry)];
    qs.extend(planner::curve::query(&world, entry, heading));
    let mut tmp = Vec::new();
    eval.evaluate(&qs, &mut tmp)?;
    let t_lc = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let out = planner::plan_one(&world, &*eval, entry, heading, scn.planner.seed)?;
    let t_all = t.elapsed().as_secs_f64();
    println!(
        "entry {entry:?} heading {heading:?} target point {:?}",
        world.goal_point
    );
    for (name, p, secs) in [
        ("line", &out.line, t_lc),
        ("curve", &out.curve, t_lc),
        ("rrt_star", &out.rrt, t_all),
    ] {
        match p {
            Some(p) => {
                let md: Vec<String> = world
                    .fields
                    .names
                    .iter()
                    .zip(&p.min_dist)
                    .map(|(n, d)| format!("{n} {d:.2} mm"))
                    .collect();
                println!(
                    "{name:9} feasible  cost {:.4}  length {:.1} mm  min dist {}  time {:.1} ms",
                    p.cost,
                    p.length,
                    md.join(", "),
                    secs * 1e3
                );
            }
            None => println!("{name:9} infeasible  time {:.1} ms", secs * 1e3),
        }
    }
    match out.rrt_first_iteration {
        Some(i) => println!(
            "rrt_star first solution after {i} iterations; {} iterations run (N = {}, max {})",
            out.iterations, scn.planner.iterations, scn.planner.max_iterations
        ),
        None => println!(
            "rrt_star no solution in {} iterations (N = {}, max {})",
            out.iterations, scn.planner.iterations, scn.planner.max_iterations
        ),
    }
    if let (None, Some(f)) = (out.best, out.failure) {
        println!(
            "why: the tree came within {:.1} mm of the target and grew {:.1} mm from the entry ({} vertices); start within r_c of an obstacle: {}; heading cone blocked: {}",
            f.closest_goal_mm,
            f.tree_extent_mm,
            f.tree_vertices,
            if f.start_blocked { "yes" } else { "no" },
            if f.heading_blocked { "yes" } else { "no" },
        );
    }
    match out.best {
        Some(m) => println!("best: {}", m.name()),
        None => println!("best: none (no feasible path)"),
    }
    let pj = out_dir.join("path.json");
    let doc = export::outcome_json(entry, heading, &out, &world.fields);
    needleplan::sweep::results::write_atomic(&pj, serde_json::to_string_pretty(&doc)?.as_bytes())?;
    if let Some(best) = out.best_path() {
        let mj = out_dir.join("path.mrk.json");
        let doc = export::slicer_markups(best, best.method.name());
        needleplan::sweep::results::write_atomic(
            &mj,
            serde_json::to_string_pretty(&doc)?.as_bytes(),
        )?;
        eprintln!("wrote {} and {}", pj.display(), mj.display());
    } else {
        eprintln!("wrote {} (no feasible path, no markups)", pj.display());
    }
    finish_output(&out_dir, manifest, t_run)
}

fn cmd_bench(a: BenchArgs) -> Result<()> {
    let mut scn = load_scenario(&a.scenario)?;
    if let Some(c) = a.clearance {
        scn.cost.clearance = c;
    }
    scn.validate()?;
    let json = match a.json {
        Some(j) => j,
        None => default_output_dir(&scn)?.join("bench.json"),
    };
    one_target(&scn, "bench")?;
    let gpu = match needleplan::gpu::GpuContext::new(false) {
        Ok(c) => Some(c),
        Err(e) => {
            eprintln!("no GPU adapter ({e}): GPU stages are skipped");
            None
        }
    };
    let opts = needleplan::bench::BenchOptions {
        quick: a.quick,
        only: a.only.clone(),
        ..Default::default()
    };
    let rep = needleplan::bench::run(&scn, gpu.as_ref(), &opts)
        .with_context(|| format!("benchmark of scenario {:?}", scn.name))?;
    print!("{}", rep.table());
    if let Some(dir) = json.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(&serde_json::Value::Object(rep.json))?;
    needleplan::sweep::results::write_atomic(&json, text.as_bytes())?;
    eprintln!("wrote {}", json.display());
    if !rep.failed_checks.is_empty() {
        bail!("agreement checks failed: {}", rep.failed_checks.join(", "));
    }
    Ok(())
}

fn cmd_score(a: ScoreArgs) -> Result<()> {
    use needleplan::score::{self, input, output};
    use std::time::Instant;

    let mut scn = load_scenario(&a.scenario)?;
    if let Some(n) = a.iterations {
        scn.planner.iterations = n;
    }
    if let Some(k) = a.seed {
        scn.planner.seed = k;
    }
    scn.validate()?;
    let system = input::CoordinateSystem::parse(&a.csv_coordinates).context("--csv-coordinates")?;
    let trajectories = input::read_trajectories(&a.paths, system)?;
    let out = out_or_default(a.out.clone(), &scn, "score")?;
    let t_run = Instant::now();
    let given = scn.clone();
    let (scn, vol, own) = given.load_model_grids()?;
    let fields = needleplan::field::compute_fields(&scn, &vol, None)?;
    let mut world = needleplan::planner::build_world(&scn, &vol, fields, None)?;
    needleplan::planner::multigrid::attach_own_grids(&mut world, &own, None)?;
    let classes = score::classes_of(&scn, &vol, &world, &own)?;
    score::check_inside(&world, &trajectories).with_context(|| format!("{}", a.paths.display()))?;
    let (_lock, manifest) = start_output(
        &out,
        "score",
        &given,
        needleplan::gpu::Backend::Cpu,
        &format!("CPU ({} threads)", rayon::current_num_threads()),
    )?;
    let opts = score::ScoreOptions {
        seed: scn.planner.seed,
    };
    let scores = score::score(&world, &classes, &trajectories, &opts)?;
    let names: Vec<String> = classes.iter().map(|c| c.name.clone()).collect();
    for t in &scores {
        print_score(
            &t.trajectory.name,
            "given",
            &t.given,
            &names,
            world.cost.r_c,
        );
        match &t.ours {
            Some(o) => print_score(
                &t.trajectory.name,
                &format!("ours ({})", o.method.name()),
                &o.score,
                &names,
                world.cost.r_c,
            ),
            None => println!(
                "{}  ours: no feasible path from this entry",
                t.trajectory.name
            ),
        }
    }
    let write = |name: &str, text: String| -> Result<()> {
        needleplan::sweep::results::write_atomic(&out.join(name), text.as_bytes())?;
        Ok(())
    };
    write("scores.csv", output::to_csv(&scores, &names))?;
    let doc = output::to_json(&scores, &names, world.needle.kappa_max, world.cost.r_c);
    write("scores.json", serde_json::to_string_pretty(&doc)?)?;
    write(
        "needleplan_paths.mrk.json",
        serde_json::to_string_pretty(&output::our_markups(&scores))?,
    )?;
    eprintln!(
        "wrote scores.csv, scores.json and needleplan_paths.mrk.json in {}",
        out.display()
    );
    finish_output(&out, manifest, t_run)
}

fn print_score(
    name: &str,
    which: &str,
    p: &needleplan::score::PathScore,
    classes: &[String],
    r_c: f64,
) {
    let cl: Vec<String> = classes
        .iter()
        .zip(&p.clearance)
        .map(|(n, c)| match c {
            Some(c) => format!(
                "{n} {:.3} mm at s = {:.2} mm ({:.2}, {:.2}, {:.2})",
                c.distance, c.s, c.point.x, c.point.y, c.point.z
            ),
            None => format!("{n} none"),
        })
        .collect();
    println!(
        "{name}  {which}: length {:.1} mm, cost {:.4}, max curvature {:.4}/mm{}, {}, {}; clearance {}",
        p.length_mm,
        p.cost,
        p.max_curvature,
        if p.within_kappa_max { "" } else { " (over κ_max)" },
        if p.ends_in_target { "ends in the target" } else { "misses the target" },
        if p.clear {
            format!("clear of r_c = {r_c} mm")
        } else {
            format!("within r_c = {r_c} mm of an obstacle")
        },
        cl.join("; ")
    );
}
