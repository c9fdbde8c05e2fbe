//! The views of one path (issue 23): `plan` and `figures --entry` write `profile.csv`,
//! `profile.png`, `needle_view.png` and `curved_planar.png`; the images are not blank;
//! in every needle's-eye section the needle's pixel is free space and no obstacle pixel
//! lies nearer the needle than the path's clearance allows.

mod cli_common;
mod common;

use std::path::Path;

use cli_common::{run_in, stderr};
use glam::DVec3;
use needleplan::planner::{self, profile};
use needleplan::render::figures::path_figures::{path_figures, PathViewVolume};
use needleplan::sweep::Prepared;
use needleplan::Scenario;

/// Distinct colours and the spread of the grey level: a blank or flat image fails.
fn assert_not_blank(path: &Path) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8();
    let mut colors = std::collections::HashSet::new();
    let (mut sum, mut sum2, mut n) = (0.0f64, 0.0f64, 0.0f64);
    for p in img.pixels() {
        colors.insert(p.0);
        let g = (p.0[0] as f64 + p.0[1] as f64 + p.0[2] as f64) / 3.0;
        sum += g;
        sum2 += g * g;
        n += 1.0;
    }
    let sd = (sum2 / n - (sum / n).powi(2)).max(0.0).sqrt();
    assert!(
        colors.len() > 50 && sd > 10.0,
        "{}: {} colours, grey sd {sd:.1}",
        path.display(),
        colors.len()
    );
}

/// A feasible, curved best path's entry of a prepared scenario.
fn curved_entry(prep: &Prepared) -> (DVec3, DVec3) {
    let w = &prep.world;
    let eval = planner::multigrid::evaluator(w).unwrap();
    let tasks: Vec<(DVec3, DVec3, u64)> = prep
        .entries
        .iter()
        .step_by(5)
        .map(|e| (e.pos, (w.goal_point - e.pos).normalize(), 3))
        .collect();
    let outs = planner::plan_by_method(w, &*eval, &tasks, 8).unwrap();
    let k = outs
        .iter()
        .position(|o| {
            o.best_path()
                .is_some_and(|p| p.arcs.iter().any(|a| a.kappa > 0.0))
        })
        .expect("some entry has a curved path");
    (tasks[k].0, tasks[k].1)
}

/// The needle's pixel is free, and every section pixel nearer the needle than the
/// clearance minus half a voxel diagonal is free (a displayed voxel reaches that far
/// from its centre); some section shows an obstacle, so the check is not vacuous.
fn check_sections(prep: &Prepared, entry: DVec3, heading: DVec3, out: &Path) {
    let w = &prep.world;
    let eval = planner::multigrid::evaluator(w).unwrap();
    let o = planner::plan_by_method(w, &*eval, &[(entry, heading, 3)], 1)
        .unwrap()
        .pop()
        .unwrap();
    let best = o.best_path().expect("feasible");
    let prof = profile::path_profile(w, &best.arcs, profile::PROFILE_STEP_MM).unwrap();
    let views = PathViewVolume::new(&prep.scn, &prep.vol, w).unwrap();
    let (written, nv) =
        path_figures(&prep.scn, &prep.vol, w, &views, best, &prof, "test", out).unwrap();
    assert_eq!(written.len(), 3);
    let half_diag = 0.5 * prep.vol.grid.spacing().length();
    let clear = best.min_dist.iter().copied().fold(f64::INFINITY, f64::min) - half_diag;
    assert!(clear > 0.0, "clearance {clear}");
    let mut obstacle_pixels = 0;
    assert!(nv.panels.len() >= 3);
    for p in &nv.panels {
        let (nx, ny) = p.needle_px();
        assert_eq!(
            p.classes[(ny * p.size + nx) as usize],
            None,
            "needle pixel at depth {}",
            p.depth
        );
        for y in 0..p.size {
            for x in 0..p.size {
                let c = p.classes[(y * p.size + x) as usize];
                let r = ((x as f64 + 0.5 - p.size as f64 / 2.0)
                    .hypot(y as f64 + 0.5 - p.size as f64 / 2.0))
                    * p.mm_per_px;
                if c.is_some() {
                    obstacle_pixels += 1;
                    assert!(
                        r >= clear,
                        "obstacle {r:.2} mm from the needle at depth {}",
                        p.depth
                    );
                }
            }
        }
        // The figure shows the needle where the panel says (its white dot).
        let px = nv.image.get_pixel(p.x + nx, p.y + ny).0;
        assert_eq!(
            &px[..3],
            &[255, 255, 255],
            "needle dot at depth {}",
            p.depth
        );
    }
    assert!(obstacle_pixels > 0, "no section shows an obstacle");
}

#[test]
fn phantom_sections_show_free_space_at_the_needle() {
    let prep = needleplan::sweep::prepare(&Scenario::default(), None).unwrap();
    let (e, h) = curved_entry(&prep);
    let tmp = tempfile::tempdir().unwrap();
    check_sections(&prep, e, h, tmp.path());
    for f in ["profile.png", "needle_view.png", "curved_planar.png"] {
        assert_not_blank(&tmp.path().join(f));
    }
}

#[test]
fn real_anatomy_plan_writes_the_profile_and_views() {
    let Some(_) = common::mni_dir() else {
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scn_path = root.join("scenarios/mni-stn-left-2mm.toml");
    let prep = needleplan::sweep::prepare(&Scenario::load(&scn_path).unwrap(), None).unwrap();
    let (e, h) = curved_entry(&prep);
    let tmp = tempfile::tempdir().unwrap();
    check_sections(&prep, e, h, &tmp.path().join("lib"));
    let out = tmp.path().join("plan");
    let o = run_in(
        root,
        &[
            "plan",
            "-s",
            scn_path.to_str().unwrap(),
            &format!("--entry={},{},{}", e.x, e.y, e.z),
            &format!("--heading={},{},{}", h.x, h.y, h.z),
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["profile.png", "needle_view.png", "curved_planar.png"] {
        assert_not_blank(&out.join(f));
    }
    // profile.csv: a row per sample of every feasible method, its minimum per class the
    // clearance `plan` printed for the best path.
    let csv = std::fs::read_to_string(out.join("profile.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (cm, cv) = (col("method"), col("vessels_mm"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.len() > 100);
    assert!(rows.iter().all(|r| r.len() == header.len()));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("path.json")).unwrap()).unwrap();
    let best = doc["best"].as_str().unwrap();
    let reported = doc["paths"][best]["min_dist_mm"]["vessels"]
        .as_f64()
        .unwrap();
    let min = rows
        .iter()
        .filter(|r| r[cm] == best)
        .map(|r| r[cv].parse::<f64>().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert!(
        (min - reported).abs() < 0.01,
        "profile.csv {min} vs path.json {reported}"
    );
}

#[test]
fn figures_entry_writes_the_views() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = tempfile::tempdir().unwrap();
    let sweep = tmp.path().join("sweep");
    let o = run_in(
        root,
        &["sweep", "--out", sweep.to_str().unwrap(), "--no-figures"],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let res = needleplan::sweep::results::read_results(&sweep).unwrap();
    let row = res
        .entries
        .iter()
        .find(|r| r.feasible())
        .expect("a feasible entry");
    let figs = tmp.path().join("figs");
    let o = run_in(
        root,
        &[
            "figures",
            "--from",
            sweep.to_str().unwrap(),
            "--out",
            figs.to_str().unwrap(),
            "--entry",
            &row.id.to_string(),
            "--trials",
            "2",
            "--size",
            "800x600",
        ],
        &[],
    );
    if !o.status.success() && stderr(&o).contains("GPU adapter") && std::env::var_os("CI").is_none()
    {
        eprintln!("skipping: no GPU adapter for `figures`");
        return;
    }
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["profile.png", "needle_view.png", "curved_planar.png"] {
        assert_not_blank(&figs.join(f));
    }
}
