//! `needleplan figures`: every figure from a sweep's results (the sweep first when
//! there is none).

use anyhow::{bail, Context, Result};

use super::common::{given_and_from, one_target, report_written};
use super::FiguresArgs;
use needleplan::Scenario;

pub fn run(a: FiguresArgs) -> Result<()> {
    use needleplan::render::figures::from_sweep;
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
    let painter = from_sweep::Painter::new()?;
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
        None => from_sweep::showcase_entry(&res).context("the sweep has no entries")?,
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let prep = needleplan::sweep::prepare(&scn, None)?;
    // Re-planning the shown entry reuses the sweep's map-search field (D17).
    let field = from.join(needleplan::planner::cost_to_go::FILE_NAME);
    if field.exists() {
        prep.world.cost_to_go_file(&field)?;
    }
    let cortex = from_sweep::cortex_mesh(&prep.scn, &prep.vol)?;
    let mut written = from_sweep::sweep_figures(&painter, &scn, &cortex, &res, &out, a.size)?;
    // The sweep's own path of the entry when the map search gave it: the neighbour
    // exchange (D17) may have improved it beyond what the entry's search alone finds.
    let sweep_path = if row.method.as_deref() == Some("map") && from.join("paths.json").exists() {
        needleplan::sweep::results::read_path(from, row.id)?
    } else {
        None
    };
    written.extend(from_sweep::planning_figures(
        &painter,
        &prep.scn,
        &prep,
        row,
        sweep_path.as_ref(),
        &out,
        a.size,
        a.trials,
    )?);
    report_written(&written);
    Ok(())
}
