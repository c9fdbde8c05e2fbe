//! From sweep results to the figure painters (D11): the one file of [`crate::render`]
//! that reads a sweep. Fig. 7 and 8 from a finished sweep's results, Fig. 5 and 6 by
//! re-planning one entry of it (its paths in 3-D, and the convergence of RRT* over many
//! seeded trials); the painters beside it take plain data only.
//! (Formerly `needleplan::render::figures::from_sweep`, still re-exported under that name.)

use std::path::Path;
use std::time::Instant;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::geometry::Arc;
use crate::gpu::GpuContext;
use crate::planner::{self, PathResult};
use crate::render::annotate::compose_grid;
use crate::render::figures::{
    self, Band, ConvergenceSeries, CortexFigureOptions, EntryMap, FeasibilityComparison, Fig5Data,
    Fig5Obstacle, Fig5Path,
};
use crate::render::{save_png, Mesh, Renderer};
use crate::scenario::Scenario;
use crate::sweep::results::{EntryRow, ResultsFile};
use crate::sweep::{self, Prepared};
use crate::volume::{nifti_io, LabelVolume};

pub use super::Written;

/// The renderer and its device, built once for all figures.
pub struct Painter {
    pub ctx: GpuContext,
    pub renderer: Renderer,
}

impl Painter {
    /// Opens a GPU context (a software adapter is fine) and builds the pipelines.
    pub fn new() -> Result<Painter> {
        let ctx = GpuContext::new(false).map_err(|e| {
            Error::Gpu(format!(
                "figures need a GPU adapter (a software one is fine): {e}"
            ))
        })?;
        let renderer = Renderer::new(&ctx)?;
        Ok(Painter { ctx, renderer })
    }
}

/// The cortex surface of a volume: the tissue mask (every label neither outside nor a
/// no-entry label such as CSF, so that CSF-filled sulci show as folds), smoothed;
/// coarser sampling on fine grids keeps the mesh near 100k vertices.
pub fn cortex_mesh(scn: &Scenario, vol: &LabelVolume) -> Result<Mesh> {
    let brain: Vec<bool> = vol
        .data
        .iter()
        .map(|l| !scn.labels.outside.contains(l) && !scn.labels.no_entry.contains(l))
        .collect();
    let stride = if vol.grid.spacing().min_element() < 1.5 {
        2
    } else {
        1
    };
    crate::render::smooth::smooth_surface(&brain, &vol.grid, stride, 10)
}

fn save(
    out: &Path,
    name: &str,
    img: &image::RgbaImage,
    t: Instant,
    list: &mut Vec<Written>,
) -> Result<()> {
    let path = out.join(format!("{name}.png"));
    save_png(&path, img)?;
    list.push(Written {
        name: name.to_string(),
        path,
        seconds: t.elapsed().as_secs_f64(),
        note: None,
    });
    Ok(())
}

/// Fig. 7 (one panel per quantity, and the composite) and Fig. 8 from sweep results.
pub fn sweep_figures(
    p: &Painter,
    scn: &Scenario,
    cortex: &Mesh,
    res: &ResultsFile,
    out: &Path,
    size: (u32, u32),
) -> Result<Vec<Written>> {
    if res.entries.is_empty() {
        return Err(Error::Input("the sweep has no entries to draw".into()));
    }
    let opts = CortexFigureOptions {
        width: size.0,
        height: size.1,
        ..CortexFigureOptions::default()
    };
    let entries: Vec<DVec3> = res
        .entries
        .iter()
        .map(|r| DVec3::from_array(r.position))
        .collect();
    let feasible = |r: &EntryRow, v: f64| r.feasible().then_some(v);
    let mut values: Vec<(String, String, Vec<Option<f64>>)> = vec![(
        "Feasible entry points: sulcal depth".into(),
        "sulcal depth (mm)".into(),
        res.entries
            .iter()
            .map(|r| feasible(r, r.sulcal_depth_mm))
            .collect(),
    )];
    for (c, name) in res.obstacle_classes.iter().enumerate() {
        values.push((
            format!("Minimum distance of the best path to {name}"),
            "distance (mm)".into(),
            res.entries
                .iter()
                .map(|r| r.min_dist_mm.get(c).copied().flatten())
                .collect(),
        ));
    }
    values.push((
        "Total cost of the best path".into(),
        "cost c (dimensionless)".into(),
        res.entries.iter().map(|r| r.cost).collect(),
    ));
    values.push((
        "Placement tolerance of the entry".into(),
        "mm along the cortex to the nearest entry without a path".into(),
        res.entries
            .iter()
            .map(|r| r.placement_tolerance_mm)
            .collect(),
    ));
    // With a clinical target and a free approach: the angle at which each entry's lead
    // arrives, against the straight line from the entry to the target.
    if scn.target.approach.is_none() && res.entries.iter().any(|r| r.end.is_some()) {
        values.push((
            "Approach angle of the final straight".into(),
            "degrees to the entry-to-target line".into(),
            res.entries
                .iter()
                .map(|r| r.end.as_ref().and_then(|e| e.approach_angle_deg))
                .collect(),
        ));
    }
    // Rendered in turn (one device), encoded and written in parallel at the end: PNG
    // encoding took about half of each figure's time.
    let mut done: Vec<(String, image::RgbaImage, f64)> = Vec::new();
    let mut small: Vec<image::RgbaImage> = Vec::new();
    for (i, (title, label, v)) in values.iter().enumerate() {
        let t = Instant::now();
        let map = EntryMap {
            cortex,
            entries: &entries,
            values: v,
            title: format!("{title} — {}", scn.name),
            label: label.clone(),
            range: None,
        };
        let img = figures::entry_map_panel(&p.ctx, &p.renderer, &map, &opts)?;
        small.push(image::imageops::resize(
            &img,
            img.width() / 2,
            img.height() / 2,
            image::imageops::FilterType::Triangle,
        ));
        done.push((
            format!("fig7{}", (b'a' + i as u8) as char),
            img,
            t.elapsed().as_secs_f64(),
        ));
    }
    let t = Instant::now();
    let comp = compose_grid(&small, 2, (opts.height / 120).max(4), true);
    done.push(("fig7".into(), comp, t.elapsed().as_secs_f64()));
    let t = Instant::now();
    let curved: Vec<bool> = res.entries.iter().map(EntryRow::feasible).collect();
    let straight: Vec<bool> = res.entries.iter().map(|r| r.line_feasible).collect();
    let f8 = figures::fig8(
        &p.ctx,
        &p.renderer,
        &FeasibilityComparison {
            cortex,
            entries: &entries,
            curved: &curved,
            straight: &straight,
            title: format!("Feasible entry points — {}", scn.name),
        },
        &opts,
    )?;
    done.push(("fig8".into(), f8, t.elapsed().as_secs_f64()));
    use rayon::prelude::*;
    done.into_par_iter()
        .map(|(name, img, secs)| {
            let t = Instant::now();
            let path = out.join(format!("{name}.png"));
            save_png(&path, &img)?;
            Ok(Written {
                name,
                path,
                seconds: secs + t.elapsed().as_secs_f64(),
                note: None,
            })
        })
        .collect()
}

/// The entry Fig. 5 and 6 show: the cheapest entry whose straight path is blocked but
/// a curved one exists; else the cheapest feasible entry; else the first.
pub fn showcase_entry(res: &ResultsFile) -> Option<&EntryRow> {
    let by_cost = |a: &&EntryRow, b: &&EntryRow| {
        a.cost
            .unwrap_or(f64::INFINITY)
            .total_cmp(&b.cost.unwrap_or(f64::INFINITY))
            .then(a.id.cmp(&b.id))
    };
    res.entries
        .iter()
        .filter(|r| !r.line_feasible && r.feasible())
        .min_by(by_cost)
        .or_else(|| res.entries.iter().filter(|r| r.feasible()).min_by(by_cost))
        .or_else(|| res.entries.first())
}

fn polyline(arcs: &[Arc]) -> Vec<DVec3> {
    let mut pts = Vec::new();
    for (i, a) in arcs.iter().enumerate() {
        let s = a.sample(1.0);
        pts.extend(s.into_iter().skip(usize::from(i > 0)));
    }
    pts
}

/// Fig. 5 (paths of one entry in 3-D and in two projections) and Fig. 6 (RRT* best
/// cost and success rate against iterations over `trials` seeded runs).
pub fn planning_figures(
    p: &Painter,
    scn: &Scenario,
    prep: &Prepared,
    row: &EntryRow,
    map_path: Option<&crate::sweep::PathRecord>,
    out: &Path,
    size: (u32, u32),
    trials: usize,
) -> Result<Vec<Written>> {
    let world = &prep.world;
    let entry = prep
        .entries
        .iter()
        .find(|e| e.id == row.id)
        .ok_or_else(|| {
            Error::Input(format!(
                "entry {} is not among the scenario's entries",
                row.id
            ))
        })?;
    let heading = DVec3::from_array(row.heading);
    let eval = crate::planner::multigrid::evaluator(world)?;
    let seed = sweep::entry_seed(scn.planner.seed, entry.pos, 0);
    let t = Instant::now();
    let out1 = planner::plan_one(world, &*eval, entry.pos, heading, seed)?;
    // The map path as the sweep reported it (`map_path`, after the neighbour exchange),
    // else the entry's own map search.
    let map = match map_path {
        Some(rec) => sweep::exchange::path_result(rec, &row.min_dist_mm),
        None => planner::map::search_lockstep(
            world,
            world.map_shared(),
            &*eval,
            &[(entry.pos, heading)],
            1,
        )?
        .pop()
        .and_then(|o| o.path),
    };
    let named = |p: &Option<PathResult>, ok: &str, blocked: &str, fallback: Option<Vec<Arc>>| match (
        p, fallback,
    ) {
        (Some(p), _) => Some((ok.to_string(), polyline(&p.arcs))),
        (None, Some(arcs)) => Some((blocked.to_string(), polyline(&arcs))),
        (None, None) => None,
    };
    let straight = Arc::line(entry.pos, world.goal_point);
    let arc = Arc::curve(entry.pos, heading, world.goal_point);
    let mut paths = Vec::new();
    let colors = [[230, 150, 20], [30, 170, 90], [200, 30, 30], [40, 90, 220]];
    for (i, item) in [
        named(
            &out1.line,
            "straight line",
            "straight line (blocked)",
            Some(vec![straight]),
        ),
        named(
            &out1.curve,
            "single arc",
            "single arc (infeasible)",
            arc.map(|a| vec![a]),
        ),
        named(&out1.rrt, "RRT*", "", None),
        named(&map, "map search", "", None),
    ]
    .into_iter()
    .enumerate()
    {
        if let Some((name, points)) = item {
            let cost = [&out1.line, &out1.curve, &out1.rrt, &map][i]
                .as_ref()
                .map(|p| p.cost);
            let name = match cost {
                Some(c) => format!("{name}, c = {c:.3}"),
                None => name,
            };
            paths.push(Fig5Path {
                name,
                points,
                color: colors[i],
            });
        }
    }
    let vol = &prep.vol;
    let brain: Vec<bool> = vol
        .data
        .iter()
        .map(|l| !scn.labels.outside.contains(l))
        .collect();
    let masks: Vec<Vec<bool>> = scn
        .labels
        .obstacles
        .iter()
        .map(|o| vol.mask_of(&o.labels))
        .collect();
    let palette = [
        [60, 120, 230],
        [200, 40, 160],
        [240, 200, 40],
        [90, 200, 200],
    ];
    let obstacles = scn
        .labels
        .obstacles
        .iter()
        .zip(&masks)
        .enumerate()
        .map(|(i, (o, m))| Fig5Obstacle {
            name: o.name.clone(),
            mask: m,
            color: palette[i % palette.len()],
            opacity: 0.45,
        })
        .collect();
    let t1 = match &scn.volume.t1 {
        Some(path) => Some(nifti_io::read_float(&scn.resolve(path))?),
        None => None,
    };
    let f5 = figures::fig5(
        &p.ctx,
        &p.renderer,
        &Fig5Data {
            grid: &vol.grid,
            brain: &brain,
            obstacles,
            target: world.goal_point,
            paths,
            background: t1.as_ref(),
            title: format!(
                "Paths from entry {} ({:.0}, {:.0}, {:.0}) mm — {}",
                entry.id, entry.pos.x, entry.pos.y, entry.pos.z, scn.name
            ),
            width: size.0,
            height: size.1,
        },
    )?;
    let mut written = Vec::new();
    save(out, "fig5", &f5, t, &mut written)?;
    // The views of the entry's cheapest path (issue 23): profile, needle's eye,
    // straightened.
    let cheapest = [&out1.line, &out1.curve, &out1.rrt, &map]
        .into_iter()
        .flatten()
        .min_by(|a, b| a.cost.total_cmp(&b.cost));
    if let Some(best) = cheapest {
        use super::path_figures::{path_figures, PathViewVolume};
        let prof =
            planner::profile::path_profile(world, &best.arcs, planner::profile::PROFILE_STEP_MM)?;
        let views = PathViewVolume::new(scn, vol, world)?;
        let what = format!("entry {}, {}", entry.id, best.method.name());
        written.extend(path_figures(scn, vol, world, &views, best, &prof, &what, out)?.0);
    }
    // Fig. 6: many seeded trials from the same entry.
    let t = Instant::now();
    let n = scn.planner.iterations;
    let iterations: Vec<f64> = (1..=n).map(|i| i as f64).collect();
    let seeds: Vec<u64> = (0..trials)
        .map(|k| sweep::entry_seed(scn.planner.seed ^ 0x6F16_0000, entry.pos, k))
        .collect();
    use rayon::prelude::*;
    let runs: Vec<Result<Vec<Option<f64>>>> = seeds
        .par_iter()
        .map(|&s| {
            let o = planner::plan_one(world, &*eval, entry.pos, heading, s)?;
            let mut v: Vec<Option<f64>> = o
                .best_cost_per_iteration
                .iter()
                .map(|c| c.is_finite().then_some(*c))
                .collect();
            v.resize(n, v.last().copied().flatten());
            Ok(v)
        })
        .collect();
    let runs = runs.into_iter().collect::<Result<Vec<_>>>()?;
    let series =
        ConvergenceSeries::from_trials("RRT*", [200, 30, 30], &iterations, &runs, Band::StdDev)?;
    let f6 = figures::fig6(
        &[series],
        &format!(
            "RRT* from entry {} over {trials} seeded trials — {}",
            entry.id, scn.name
        ),
        "best path cost c",
        size.0.min(1600),
        size.1.min(1000),
    )?;
    save(out, "fig6", &f6, t, &mut written)?;
    let finals: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.last().copied().flatten())
        .collect();
    let firsts: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.iter().position(Option::is_some).map(|i| (i + 1) as f64))
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let sd = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
    };
    if let Some(w) = written.last_mut() {
        w.note = Some(format!(
            "RRT* from entry {} (straight path {}): success {}/{trials} at N = {n}; best cost {:.4} ± {:.4}; first solution after {:.1} ± {:.1} iterations",
            entry.id,
            if row.line_feasible { "feasible" } else { "blocked" },
            finals.len(),
            mean(&finals),
            sd(&finals),
            mean(&firsts),
            sd(&firsts)
        ));
    }
    Ok(written)
}
