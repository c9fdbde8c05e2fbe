//! `needleplan plan`: line, arc and the map search (D17) or RRT* from one entry, with why
//! when nothing is found.

use anyhow::Result;
use needleplan::sweep::single::{load_entry, EntryPlan, EntryRequest};

use super::common::{
    finish_output, one_target, out_or_default, scenario_with, start_output, Overrides,
};
use super::PlanArgs;

pub fn run(a: PlanArgs) -> Result<()> {
    use needleplan::planner::{self, export};
    use std::time::Instant;

    let mut scn = scenario_with(
        &a.scenario,
        Overrides::new(a.clearance, a.iterations, a.max_iterations, a.seed).method(a.method),
    )?;
    if a.target.is_some() || a.target_acpc.is_some() {
        scn.target.point = a.target;
        scn.target.point_acpc = a.target_acpc;
        scn.validate()?;
    }
    if let Some(t) = scn.target_point()? {
        let d = (glam::DVec3::from_array(a.entry) - t).length();
        let l = scn.target.final_straight_mm;
        if l > 0.0 && l >= d {
            anyhow::bail!(
                "target.final_straight_mm = {l} mm is not shorter than the entry's distance to the target point ({d:.2} mm)"
            );
        }
    }
    let out_dir = out_or_default(a.out.clone(), &scn, "plan")?;
    one_target(&scn, "plan")?;
    // A sweep to take the entry's pose, field and path from: of this scenario only (its
    // seed and N when not given). The request is checked and the model loaded before the
    // output folder is claimed, so a bad one writes nothing.
    let req = EntryRequest {
        entry: a.entry,
        heading: a.heading,
        sweep: a.from.clone(),
        cost_to_go: a.cost_to_go.clone(),
        cli: true,
    };
    let model = load_entry(&scn, &req)?;
    let t_run = Instant::now();
    let (_lock, manifest) = start_output(
        &out_dir,
        "plan",
        model.given(),
        needleplan::gpu::Backend::Cpu,
        &format!("CPU ({} threads)", rayon::current_num_threads()),
    )?;
    let EntryPlan {
        scn,
        vol,
        world,
        entry,
        heading,
        outcome: out,
        from_sweep,
        own_map_cost,
        taken,
        world_seconds,
        plan_seconds: t_all,
        ..
    } = model.plan(&req)?;
    eprintln!("distance fields and world: {world_seconds:.2} s");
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
    let eval = planner::multigrid::evaluator(&world)?;
    // Line + curve alone, for their timing.
    let t = Instant::now();
    let mut qs = vec![planner::linear::query(&world, entry)];
    qs.extend(planner::curve::queries(&world, entry, heading));
    let mut tmp = Vec::new();
    eval.evaluate(&qs, &mut tmp)?;
    let t_lc = t.elapsed().as_secs_f64();
    drop(eval);
    if let (Some(e), Some(c)) = (&from_sweep, taken) {
        println!(
            "map       the sweep's path of entry {} ({}{}): cost {c:.4} here, against {} from this entry's own search",
            e.row.id,
            if e.row.map_exchange {
                "from its neighbour exchange"
            } else if e.row.map_second_look {
                "from its second look"
            } else {
                "the sweep's own search"
            },
            if e.row.map_refined {
                ", its last turn refined"
            } else {
                ""
            },
            own_map_cost.map_or("none".to_string(), |o| format!("{o:.4}"))
        );
    }

    let mm = |v: glam::DVec3| format!("({:.2}, {:.2}, {:.2})", v.x, v.y, v.z);
    println!(
        "entry {} mm  heading {}  target point {} mm",
        mm(entry),
        mm(heading),
        mm(world.goal_point)
    );
    for (name, p, secs) in [
        ("line", &out.line, t_lc),
        ("curve", &out.curve, t_lc),
        ("rrt_star", &out.rrt, t_all),
        ("map", &out.map, t_all),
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
            None if name == "rrt_star" && out.map_end.is_some() && out.iterations == 0 => {
                println!("{name:9} not run")
            }
            None if name == "map" && out.map_end.is_none() => println!("{name:9} not run"),
            None => println!("{name:9} infeasible  time {:.1} ms", secs * 1e3),
        }
    }
    if let Some(e) = out.map_end {
        println!(
            "map search: {} ({} edges evaluated)",
            e.label(),
            out.edges_evaluated
        );
    }
    match out.rrt_first_iteration {
        _ if out.map_end.is_some() && out.iterations == 0 => {
            println!("rrt_star not run: it runs only where the map search ran out of budget")
        }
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
            "why: the search came within {:.1} mm of the target and grew {:.1} mm from the entry ({} vertices); start within r_c of an obstacle: {}; heading cone blocked: {}",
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
    if let Some(m) = out
        .best_path()
        .filter(|_| world.finish.active())
        .and_then(|p| world.finish.measure(&world, entry, &p.arcs))
    {
        let tip = m.tip_error_mm.map_or(String::new(), |e| {
            format!("tip {e:.2e} mm from the target point, ")
        });
        let inside = m.in_target_mm.map_or(String::new(), |l| {
            format!(", {l:.1} mm of it in the target label")
        });
        println!(
            "end: {tip}final heading {}, {:.2}° to the {}, final straight {:.1} mm{inside}",
            mm(m.final_heading),
            m.approach_angle_deg,
            if world.finish.cone.is_some() {
                "approach direction"
            } else {
                "entry-to-target line"
            },
            m.final_straight_mm
        );
    }
    // The clearance profile of every feasible path (issue 23), one table with a
    // `method` column.
    let mut csv = planner::profile::profile_csv_header(&world.fields.names);
    let mut profiles = Vec::new();
    for p in [&out.line, &out.curve, &out.rrt, &out.map]
        .into_iter()
        .flatten()
    {
        let prof =
            planner::profile::path_profile(&world, &p.arcs, planner::profile::PROFILE_STEP_MM)?;
        csv.push_str(&planner::profile::profile_csv(p.method.name(), &prof));
        profiles.push((p.method, prof));
    }
    if !profiles.is_empty() {
        let pc = out_dir.join("profile.csv");
        needleplan::sweep::results::write_atomic(&pc, csv.as_bytes())?;
        eprintln!("wrote {}", pc.display());
    }
    if let Some(best) = out.best_path() {
        use needleplan::render::figures::path_figures::{path_figures, PathViewVolume};
        let prof = &profiles
            .iter()
            .find(|(m, _)| *m == best.method)
            .expect("the best path was profiled")
            .1;
        let views = PathViewVolume::new(&scn, &vol, &world)?;
        let what = format!(
            "entry ({:.1}, {:.1}, {:.1}) mm, {}",
            entry.x,
            entry.y,
            entry.z,
            best.method.name()
        );
        let (written, _) = path_figures(&scn, &vol, &world, &views, best, prof, &what, &out_dir)?;
        for w in written {
            eprintln!("wrote {} ({:.2} s)", w.path.display(), w.seconds);
        }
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
