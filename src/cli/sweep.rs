//! `needleplan sweep`: the exhaustive search, then what follows a finished sweep (its
//! figures, 3-D exports and `report.html`, shared with `merge` and `report`).

use anyhow::{bail, Context, Result};

use super::common::{default_output_dir, report_written, scenario_with, set_threads, Overrides};
use super::SweepArgs;
use needleplan::Scenario;

pub fn run(a: SweepArgs) -> Result<()> {
    set_threads(a.threads)?;
    let scn = scenario_with(
        &a.scenario,
        Overrides::new(a.clearance, a.iterations, a.max_iterations, a.seed).method(a.method),
    )?;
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
        cost_to_go: a.cost_to_go.clone(),
        ..Default::default()
    };
    if !scn.targets.is_empty() {
        return sweep_targets(&scn, &opts, a.no_figures);
    }
    // The report's model (volume and cortex mesh) depends only on the scenario: it is
    // built in the sweep's idle time when the sweep is to finish here.
    let model = (opts.shard.is_none() && opts.stop_after.is_none())
        .then(|| needleplan::report::ReportModel::in_idle_time(&scn))
        .flatten();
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
    if let Some(x) = &rep.exchange {
        eprintln!("{x}");
    }
    match &rep.summary {
        Some(s) => {
            println!("{}", super::common::summary_text(s));
            after_sweep_with(&scn, &out, !a.no_figures, model, rep.written)?;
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

/// After a finished sweep (or merge) in `dir`: Fig. 7 and 8 (with `figures`; a missing
/// GPU adapter only skips them with a warning), then the cortex map meshes, the
/// best-path markups and `report.html` ([`needleplan::report::after_sweep`]).
pub fn after_sweep(scn: &Scenario, dir: &std::path::Path, figures: bool) -> Result<()> {
    after_sweep_with(scn, dir, figures, None, None)
}

/// [`after_sweep`] with the report's model built ahead
/// ([`needleplan::report::ReportModel::in_idle_time`]).
fn after_sweep_with(
    scn: &Scenario,
    dir: &std::path::Path,
    figures: bool,
    model: Option<needleplan::idle::IdleJob<needleplan::Result<needleplan::report::ReportModel>>>,
    written: Option<needleplan::sweep::results::Written>,
) -> Result<()> {
    // The model built in idle time is used only if it is ready (and built without error).
    let ahead = model.and_then(|job| job.ready()).and_then(|m| m.ok());
    let done = needleplan::report::after_sweep_with(scn, dir, figures, ahead, written)?;
    report_written(&done.figures);
    if let Some(e) = &done.figures_skipped {
        eprintln!("warning: Fig. 7 and 8 skipped: {e}");
    }
    for f in &done.files {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}
