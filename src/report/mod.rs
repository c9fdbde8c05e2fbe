//! What a person opens after a sweep, and what other tools open: the self-contained
//! `report.html` ([`html`]), the cortex map as a 3-D mesh with per-vertex values
//! ([`mesh_export`]) and every best path in one 3D Slicer markups file ([`markups`]).
//!
//! The generators are pure (data in, bytes out); this module reads a sweep folder,
//! calls them and writes their files atomically.

pub mod html;
pub mod markups;
pub mod mesh_export;
pub mod slices;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::planner::profile::ProfileRecord;
use crate::render::Mesh;
use crate::sweep::results::{self, write_atomic, PathRecord, ResultsFile};
use crate::sweep::Manifest;

// Provenance (`run_info.json`) is written by the sweep, so it lives in
// `sweep::manifest`; re-exported here at its former path.
pub use crate::sweep::manifest::{
    machine, merged_run_info, read_run_info, write_run_info, RunInfo, RUN_INFO,
};
pub use html::{CortexView, Figure, ReportInput};

/// The report's file name.
pub const REPORT: &str = "report.html";
/// The cortex map as legacy VTK PolyData.
pub const MESH_VTK: &str = "cortex_map.vtk";
/// The cortex map as binary PLY.
pub const MESH_PLY: &str = "cortex_map.ply";
/// Every best path as 3D Slicer curves.
pub const MARKUPS: &str = "best_paths.mrk.json";
/// Reads `paths.json` ([`crate::sweep::results::read_paths`]).
pub use crate::sweep::results::read_paths;

/// Reads `profiles.json` (the clearance profile of each best path, issue 23) by entry
/// id; empty for a sweep written before profiles.
pub fn read_profiles(dir: &Path) -> Result<HashMap<usize, ProfileRecord>> {
    #[derive(serde::Deserialize)]
    struct Item {
        id: usize,
        profile: ProfileRecord,
    }
    #[derive(serde::Deserialize)]
    struct Doc {
        profiles: Vec<Item>,
    }
    let p = dir.join("profiles.json");
    if !p.exists() {
        return Ok(HashMap::new());
    }
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    let doc: Doc =
        serde_json::from_str(&text).map_err(|e| Error::Input(format!("{}: {e}", p.display())))?;
    Ok(doc
        .profiles
        .into_iter()
        .map(|i| (i.id, i.profile))
        .collect())
}

/// Writes the cortex map (`cortex_map.vtk`, `cortex_map.ply`) and `best_paths.mrk.json`
/// into `dir`; returns the files written.
pub fn write_exports(
    dir: &Path,
    title: &str,
    cortex: &Mesh,
    res: &ResultsFile,
    paths: &[(usize, PathRecord)],
) -> Result<Vec<PathBuf>> {
    let title = format!("needleplan cortex map {title}");
    let vtk = dir.join(MESH_VTK);
    let ply = dir.join(MESH_PLY);
    let mrk = dir.join(MARKUPS);
    // The meshes and the markups are independent: built and written in parallel.
    let (meshes, markups) = rayon::join(
        || -> Result<()> {
            let map = mesh_export::cortex_map(cortex, res)?;
            let (a, b) = rayon::join(
                || write_atomic(&vtk, &mesh_export::to_vtk(&map, &title)),
                || write_atomic(&ply, &mesh_export::to_ply(&map, &title)),
            );
            a.and(b)
        },
        || -> Result<()> {
            let by_id: HashMap<usize, &PathRecord> = paths.iter().map(|(i, p)| (*i, p)).collect();
            let mut text = markups::best_paths_markups(&res.entries, &by_id, &res.obstacle_classes);
            text.push('\n');
            write_atomic(&mrk, text.as_bytes())
        },
    );
    meshes?;
    markups?;
    Ok(vec![vtk, ply, mrk])
}

/// The figures a report embeds, in order, with captions.
fn figure_list(classes: &[String]) -> Vec<(&'static str, String)> {
    vec![
        (
            "fig7.png",
            format!(
                "Fig. 7. Entry-point maps on the cortex, seen from the left and from above: \
                 (a) sulcal depth of the feasible entries; then the minimum distance of each \
                 entry's best path to {}; the total cost of the best path; last, the \
                 placement tolerance, the distance along the cortex to the nearest entry \
                 without a path. Grey: no feasible path. The single panels are fig7a.png, \
                 fig7b.png, …",
                classes.join(", ")
            ),
        ),
        (
            "fig8.png",
            "Fig. 8. Entries feasible with any (curved) path beside those feasible with a \
             straight path, with counts and percentages."
                .into(),
        ),
        (
            "fig5.png",
            "Fig. 5. Obstacles, target and the straight, single-arc and RRT* paths of one \
             entry in 3-D, with frontal and lateral projections."
                .into(),
        ),
        (
            "fig6.png",
            "Fig. 6. RRT* from the same entry over seeded trials: mean best cost (± 1 sd) and \
             success rate against iterations."
                .into(),
        ),
    ]
}

/// The folder's files worth naming in the report, with what they hold.
fn file_list(dir: &Path, classes: &[String]) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = vec![
        (
            MARKUPS.into(),
            "3D Slicer markups: every best path as a curve named \"entry <id>\" (RAS mm), cost and clearance in its description".into(),
        ),
        (
            MESH_VTK.into(),
            "cortex surface (VTK PolyData, RAS mm) with per-vertex entry_id, status, cost, min_dist_<class>_mm, placement_tolerance_mm, sulcal_depth_mm of the nearest entry within 4 mm (NaN where none): 3D Slicer, ParaView".into(),
        ),
        (
            MESH_PLY.into(),
            "the same cortex map as binary PLY (MeshLab, ParaView)".into(),
        ),
        (
            "map_feasible.nii.gz".into(),
            "label map on the input grid: 3 straight path feasible, 2 only curved, 1 none, 0 no entry".into(),
        ),
        (
            "map_cost.nii.gz".into(),
            "best-path cost at each entry voxel (−1 infeasible)".into(),
        ),
    ];
    for c in classes {
        v.push((
            format!("map_min_dist_{c}.nii.gz"),
            format!("minimum distance of the best path to {c} (mm, −1 infeasible)"),
        ));
    }
    v.extend([
        (
            "map_placement_tolerance.nii.gz".to_string(),
            "placement tolerance at each feasible entry voxel: mm along the cortex to the nearest entry without a path (−1 none)".to_string(),
        ),
        ("results.csv".to_string(), "one row per entry".to_string()),
        (
            "profiles.json".to_string(),
            "clearance profile of every best path: exact distance and nearest voxel centre per class every 0.5 mm of depth and at each closest approach, curvature".to_string(),
        ),
        (
            "paths.json".into(),
            "arcs and ≤ 1 mm polylines of the best paths".into(),
        ),
        (
            "manifest.json".into(),
            "version, resolved scenario, input checksums, seed, backend, command line".into(),
        ),
    ]);
    v.into_iter()
        .filter(|(f, _)| dir.join(f).exists())
        .collect()
}

/// Cell size (mm) of the coarse cortex in the report's 3-D view.
pub const VIEW_CELL_MM: f32 = 3.0;

/// Writes `report.html` of the finished sweep in `dir`, whose results and paths (as
/// read back from it) are `res`, `paths` and `profiles`, with `cortex` in its 3-D view, coarsened,
/// and `slices` in the needle's-eye viewer; returns its path.
pub fn write_report(
    dir: &Path,
    res: &ResultsFile,
    paths: &[(usize, PathRecord)],
    profiles: &HashMap<usize, ProfileRecord>,
    cortex: Option<&Mesh>,
    slices: Option<&slices::SliceVolume>,
) -> Result<PathBuf> {
    let manifest = Manifest::read(dir).ok();
    let run = read_run_info(dir)?;
    let mut figures = Vec::new();
    for (file, caption) in figure_list(&res.obstacle_classes) {
        let p = dir.join(file);
        if p.exists() {
            let png = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
            figures.push(Figure {
                file: file.to_string(),
                caption,
                png,
            });
        }
    }
    let files = file_list(dir, &res.obstacle_classes);
    let view = cortex.map(|m| {
        let (positions, triangles) = mesh_export::decimate(m, VIEW_CELL_MM);
        CortexView {
            positions,
            triangles,
        }
    });
    let inp = ReportInput {
        results: res,
        paths,
        profiles,
        manifest: manifest.as_ref(),
        run: run.as_ref(),
        figures: &figures,
        files: &files,
        generated_utc: crate::sweep::manifest::now_utc(),
        cortex: view.as_ref(),
        slices,
    };
    let page = html::render(&inp);
    let out = dir.join(REPORT);
    write_atomic(&out, page.as_bytes())?;
    Ok(out)
}

/// What [`after_sweep`] wrote.
#[derive(Debug, Default)]
pub struct AfterSweep {
    /// Fig. 7 and 8, in the order drawn.
    pub figures: Vec<crate::render::figures::from_sweep::Written>,
    /// Why the figures were skipped (no GPU adapter), when they were.
    pub figures_skipped: Option<String>,
    /// The 3-D exports, then `report.html`.
    pub files: Vec<PathBuf>,
}

/// The model a report draws on, which depends only on the scenario: its effective form,
/// the label volume, the cortex mesh ([`crate::render::figures::from_sweep::cortex_mesh`])
/// and the T1 image when the scenario names one.
pub struct ReportModel {
    /// The scenario the model was built from (a model is used only for that one).
    scenario: crate::Scenario,
    eff: crate::Scenario,
    vol: crate::LabelVolume,
    cortex: Mesh,
    t1: Option<crate::FloatVolume>,
}

impl ReportModel {
    /// Loads the model of `scn`, builds its cortex mesh and reads its T1 image.
    pub fn build(scn: &crate::Scenario) -> Result<ReportModel> {
        let (eff, vol) = scn.load_model()?;
        let (cortex, t1) = rayon::join(
            || crate::render::figures::from_sweep::cortex_mesh(&eff, &vol),
            || -> Result<_> {
                match &eff.volume.t1 {
                    Some(p) => Ok(Some(crate::volume::nifti_io::read_float(&eff.resolve(p))?)),
                    None => Ok(None),
                }
            },
        );
        Ok(ReportModel {
            scenario: scn.clone(),
            cortex: cortex?,
            t1: t1?,
            eff,
            vol,
        })
    }

    /// Builds the model of `scn` in idle time ([`crate::idle`]) while a sweep runs; take
    /// it with [`crate::idle::IdleJob::ready`] for [`after_sweep_with`] (which builds it
    /// itself when it was not ready).
    pub fn in_idle_time(
        scn: &crate::Scenario,
    ) -> Option<crate::idle::IdleJob<Result<ReportModel>>> {
        let scn = scn.clone();
        crate::idle::spawn("needleplan-model", move || ReportModel::build(&scn))
    }
}

/// What follows a finished sweep (or merge) in `dir`, as `needleplan sweep` does it:
/// Fig. 7 and 8 (with `figures`; a missing GPU adapter only skips them, saying why),
/// then the cortex map meshes, the best-path markups and `report.html`.
pub fn after_sweep(scn: &crate::Scenario, dir: &Path, figures: bool) -> Result<AfterSweep> {
    after_sweep_with(scn, dir, figures, None, None)
}

/// [`after_sweep`] with the report's model of `scn` built ahead (e.g. in idle time by
/// [`ReportModel::in_idle_time`]; a model built for another scenario is built again
/// here), and with the results, paths and profiles the sweep just wrote into `dir`
/// (`written`, from [`crate::sweep::SweepReport`]) instead of reading them back. The
/// files written are the same either way (`tests/report.rs`).
pub fn after_sweep_with(
    scn: &crate::Scenario,
    dir: &Path,
    figures: bool,
    ahead: Option<ReportModel>,
    written: Option<results::Written>,
) -> Result<AfterSweep> {
    use crate::render::figures::from_sweep;
    let t = std::time::Instant::now();
    let ahead = ahead.filter(|m| m.scenario == *scn);
    log::info!(
        "report model {}",
        if ahead.is_some() {
            "built ahead"
        } else {
            "built now"
        }
    );
    // Reading back the results, the model (then its cortex mesh) and the paths are
    // independent; so are the figures and the exports, slices and T1 (the report, which
    // embeds the figures and lists every file, comes last).
    let (read, model) = rayon::join(
        || -> Result<_> {
            if let Some(w) = written {
                return Ok((w.results, w.paths, w.profiles));
            }
            let (res, (paths, profiles)) = rayon::join(
                || results::read_results(dir),
                || rayon::join(|| read_paths(dir), || read_profiles(dir)),
            );
            Ok((res?, paths?, profiles?))
        },
        || match ahead {
            Some(m) => Ok(m),
            None => ReportModel::build(scn),
        },
    );
    let ((res, paths, profiles), model) = (read?, model?);
    let ReportModel {
        eff,
        vol,
        cortex,
        t1,
        ..
    } = model;
    log::info!(
        "results read back, volume and cortex mesh in {:.2} s",
        t.elapsed().as_secs_f64()
    );
    let mut done = AfterSweep::default();
    let t = std::time::Instant::now();
    let (figs, rest) = rayon::join(
        || -> Result<_> {
            if !figures {
                return Ok((Vec::new(), None));
            }
            Ok(match from_sweep::Painter::new() {
                Ok(painter) => (
                    from_sweep::sweep_figures(&painter, scn, &cortex, &res, dir, (1600, 1200))?,
                    None,
                ),
                Err(e) => (Vec::new(), Some(e.to_string())),
            })
        },
        || -> Result<_> {
            let (files, slices) = rayon::join(
                || write_exports(dir, &scn.name, &cortex, &res, &paths),
                || -> Result<_> { slices::slice_volume(&eff, &vol, t1.as_ref(), &paths) },
            );
            Ok((files?, slices?))
        },
    );
    (done.figures, done.figures_skipped) = figs?;
    let (files, slices) = rest?;
    done.files = files;
    done.files.push(write_report(
        dir,
        &res,
        &paths,
        &profiles,
        Some(&cortex),
        slices.as_ref(),
    )?);
    log::info!(
        "figures, exports and report in {:.2} s",
        t.elapsed().as_secs_f64()
    );
    Ok(done)
}
