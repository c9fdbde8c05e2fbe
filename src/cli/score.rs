//! `needleplan score`: score trajectories planned elsewhere beside ours.

use anyhow::{Context, Result};

use super::common::{finish_output, out_or_default, scenario_with, start_output, Overrides};
use super::ScoreArgs;

pub fn run(a: ScoreArgs) -> Result<()> {
    use needleplan::score::{self, input, output};
    use std::time::Instant;

    let scn = scenario_with(
        &a.scenario,
        Overrides::new(None, a.iterations, None, a.seed),
    )?;
    let system = input::CoordinateSystem::parse(&a.csv_coordinates).context("--csv-coordinates")?;
    let trajectories = input::read_trajectories(&a.paths, system)?;
    let out = out_or_default(a.out.clone(), &scn, "score")?;
    let t_run = Instant::now();
    let given = scn.clone();
    let (scn, vol, own) = given.load_model_grids()?;
    let fields = needleplan::field::compute_fields(&scn, &vol, None)?;
    let mut world = needleplan::planner::build_world(&scn, &vol, fields, None)?;
    needleplan::planner::multigrid::attach_own_grids(&mut world, &own, None)?;
    if let Some(f) = &a.cost_to_go {
        world.cost_to_go_file(f)?;
    }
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
