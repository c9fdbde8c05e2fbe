//! Sweep results (D10): one row per entry, the chosen paths, and the append-only
//! journal that makes a sweep resumable and shardable.
//!
//! Every finished entry is appended to `journal.jsonl` as one JSON line (written with a
//! single `write_all`, then flushed and synced per batch), so a killed run loses at most
//! the entries in flight; a torn last line is discarded on resume. The final files
//! (`results.csv`, `results.json`, `paths.json`) are always written from journal rows
//! sorted by entry id, through a temporary file and a rename, so a single run and a
//! merge of shards produce the same bytes.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::tolerance::SurfaceGraph;
use crate::error::{Error, Result};

/// One arc of a reported path (world mm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArcRecord {
    pub start: [f64; 3],
    pub heading: [f64; 3],
    pub curvature: f64,
    pub length: f64,
}

/// A reported path: its arcs and a polyline sampled at ≤ 1 mm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PathRecord {
    pub method: String,
    pub cost: f64,
    pub length_mm: f64,
    pub arcs: Vec<ArcRecord>,
    pub polyline: Vec<[f64; 3]>,
}

/// The results of one entry point (D10).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EntryRow {
    pub id: usize,
    pub position: [f64; 3],
    pub heading: [f64; 3],
    pub sulcal_depth_mm: f64,
    pub line_feasible: bool,
    pub line_cost: Option<f64>,
    pub curve_feasible: bool,
    pub curve_cost: Option<f64>,
    pub rrt_feasible: bool,
    pub rrt_cost: Option<f64>,
    /// The map search (D17) found a path (false where it did not run).
    #[serde(default)]
    pub map_feasible: bool,
    #[serde(default)]
    pub map_cost: Option<f64>,
    /// How the map search ended (`settled`, `no gain`, `exhausted at ℓ mm`, `budget`,
    /// `blocked at entry`); absent where it did not run (`--method paper`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search_end: Option<String>,
    /// The chosen path came from the map search's neighbour exchange (D17): a
    /// neighbour's corridor, joined by a biarc from this entry.
    #[serde(default)]
    pub map_exchange: bool,
    /// The chosen path came from the map search's second look (D17): the entry's own
    /// search once more, with a greedier order, because its cost stood far above its
    /// neighbours'.
    #[serde(default)]
    pub map_second_look: bool,
    /// The chosen path's last turn was lengthened off the lattice by the map search's
    /// refinement (D17, `planner::refine`), after any exchange or second look.
    #[serde(default)]
    pub map_refined: bool,
    /// `line`, `curve`, `rrt`, `map`, or None when no path is feasible.
    pub method: Option<String>,
    pub cost: Option<f64>,
    pub length_mm: Option<f64>,
    /// Minimum distance (mm) along the chosen path, per obstacle class (scenario order).
    pub min_dist_mm: Vec<Option<f64>>,
    /// Placement tolerance (mm): the distance along the cortex to the nearest entry
    /// candidate without a path (`tolerance` module). Computed from all rows when the
    /// final files are written; `None` in the journal, in a shard's own files, for
    /// entries without a path and where no candidate of the entry's patch lacks one.
    #[serde(default)]
    pub placement_tolerance_mm: Option<f64>,
    pub rrt_first_iteration: Option<usize>,
    /// RRT* iterations this entry used (D14; summed over its headings).
    #[serde(default)]
    pub iterations_used: usize,
    pub edges_evaluated: u64,
    /// Why no path was found; present only for entries without any feasible path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<Failure>,
    /// How the chosen path ends, with a clinical target (a target point, a final
    /// straight or an approach cone); absent without one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<EndColumns>,
}

/// The columns of a clinical target ([`crate::planner::finish::EndMeasure`]), each
/// empty for an entry without a path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct EndColumns {
    pub tip_error_mm: Option<f64>,
    pub final_heading: Option<[f64; 3]>,
    pub approach_angle_deg: Option<f64>,
    pub final_straight_mm: Option<f64>,
    pub in_target_mm: Option<f64>,
}

impl EndColumns {
    /// The columns of the path `arcs` from `entry` (`None` without a clinical target).
    pub fn of(
        world: &crate::planner::World,
        entry: [f64; 3],
        arcs: Option<&[crate::geometry::Arc]>,
    ) -> Option<EndColumns> {
        if !world.finish.active() {
            return None;
        }
        let m = arcs.and_then(|a| {
            world
                .finish
                .measure(world, glam::DVec3::from_array(entry), a)
        });
        Some(match m {
            None => EndColumns::default(),
            Some(m) => EndColumns {
                tip_error_mm: m.tip_error_mm,
                final_heading: Some(m.final_heading.to_array()),
                approach_angle_deg: Some(m.approach_angle_deg),
                final_straight_mm: Some(m.final_straight_mm),
                in_target_mm: m.in_target_mm,
            },
        })
    }
}

/// The evidence of an infeasible entry (D14), from its RRT* tree (the heading whose
/// tree came closest to the goal).
///
/// JSON: the object `failure` of a row; CSV: the columns of the same names (empty for
/// feasible entries).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// Closest approach of the tree to the goal: the smallest distance (mm) from a tree
    /// vertex to a goal voxel centre.
    pub closest_goal_mm: f64,
    /// How far the tree grew: the largest distance (mm) from the entry to a vertex.
    pub tree_extent_mm: f64,
    /// The entry lies within r_c of an obstacle voxel centre (exact distance).
    pub start_blocked: bool,
    /// No edge from the entry along its heading(s) was collision-free: the tree never
    /// grew beyond the entry.
    pub heading_blocked: bool,
}

impl EntryRow {
    /// True when any path is feasible.
    pub fn feasible(&self) -> bool {
        self.method.is_some()
    }
}

/// A row for unit tests: at `position`, feasible by a straight line of cost `cost`
/// (70 mm, one edge evaluated) when `cost` is given, else with no path.
#[cfg(test)]
pub(crate) fn test_line_row(id: usize, position: [f64; 3], cost: Option<f64>) -> EntryRow {
    EntryRow {
        id,
        position,
        heading: [0.0, 0.0, -1.0],
        sulcal_depth_mm: 0.0,
        line_feasible: cost.is_some(),
        line_cost: cost,
        curve_feasible: false,
        curve_cost: None,
        rrt_feasible: false,
        rrt_cost: None,
        map_feasible: false,
        map_cost: None,
        search_end: None,
        map_exchange: false,
        map_second_look: false,
        map_refined: false,
        method: cost.map(|_| "line".to_string()),
        cost,
        length_mm: cost.map(|_| 70.0),
        min_dist_mm: vec![],
        placement_tolerance_mm: None,
        rrt_first_iteration: None,
        iterations_used: 0,
        failure: None,
        end: None,
        edges_evaluated: 1,
    }
}

/// One journal line: the row and its chosen path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JournalLine {
    pub row: EntryRow,
    pub path: Option<PathRecord>,
    /// The clearance profile of the chosen path (issue 23); absent in journals written
    /// before profiles existed and for entries without a path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<crate::planner::profile::ProfileRecord>,
}

/// Appends finished entries to `journal.jsonl`.
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
}

impl Journal {
    /// Opens the journal in `dir`. With `resume`, existing complete lines are kept and
    /// returned (a torn last line is cut off); without, the journal starts empty.
    pub fn open(dir: &Path, resume: bool) -> Result<(Journal, Vec<JournalLine>)> {
        let path = dir.join("journal.jsonl");
        let mut kept = Vec::new();
        if resume && path.exists() {
            let (lines, good_len) = read_journal(&path)?;
            kept = lines;
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(&path)
                .map_err(|e| Error::io(&path, e))?;
            f.set_len(good_len).map_err(|e| Error::io(&path, e))?;
        } else if path.exists() {
            std::fs::remove_file(&path).map_err(|e| Error::io(&path, e))?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        Ok((Journal { path, file }, kept))
    }

    /// Appends a batch of lines and makes them durable.
    pub fn append(&mut self, lines: &[JournalLine]) -> Result<()> {
        self.append_groups(&[lines])
    }

    /// Appends several groups of lines, then flushes and syncs once.
    pub fn append_groups(&mut self, groups: &[&[JournalLine]]) -> Result<()> {
        for l in groups.iter().flat_map(|g| g.iter()) {
            let mut s = serde_json::to_string(l).map_err(|e| Error::Input(e.to_string()))?;
            s.push('\n');
            self.file
                .write_all(s.as_bytes())
                .map_err(|e| Error::io(&self.path, e))?;
        }
        self.file.flush().map_err(|e| Error::io(&self.path, e))?;
        self.file.sync_data().map_err(|e| Error::io(&self.path, e))
    }
}

/// Reads a journal; returns its complete lines and the byte length they occupy.
pub fn read_journal(path: &Path) -> Result<(Vec<JournalLine>, u64)> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut r = std::io::BufReader::new(f);
    let mut out = Vec::new();
    let mut good = 0u64;
    let mut buf = String::new();
    loop {
        buf.clear();
        let n = r.read_line(&mut buf).map_err(|e| Error::io(path, e))?;
        if n == 0 || !buf.ends_with('\n') {
            break;
        }
        match serde_json::from_str::<JournalLine>(buf.trim_end()) {
            Ok(l) => {
                out.push(l);
                good += n as u64;
            }
            Err(_) => break,
        }
    }
    Ok((out, good))
}

pub use crate::atomic::write_atomic;

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

/// The CSV text of the rows (sorted by id by the caller).
pub fn to_csv(rows: &[EntryRow], classes: &[String]) -> String {
    let mut s = String::from(
        "id,x_mm,y_mm,z_mm,heading_x,heading_y,heading_z,sulcal_depth_mm,line_feasible,line_cost,curve_feasible,curve_cost,rrt_feasible,rrt_cost,map_feasible,map_cost,method,cost,length_mm",
    );
    for c in classes {
        s.push_str(&format!(",min_dist_{c}_mm"));
    }
    s.push_str(",placement_tolerance_mm,rrt_first_iteration,iterations_used,edges_evaluated,closest_goal_mm,tree_extent_mm,start_blocked,heading_blocked,search_end,map_exchange,map_second_look,map_refined");
    // The clinical target's columns, only with one.
    let clinical = rows.iter().any(|r| r.end.is_some());
    if clinical {
        s.push_str(",tip_error_mm,final_heading_x,final_heading_y,final_heading_z,approach_angle_deg,final_straight_mm,in_target_mm");
    }
    s.push('\n');
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.id,
            r.position[0],
            r.position[1],
            r.position[2],
            r.heading[0],
            r.heading[1],
            r.heading[2],
            r.sulcal_depth_mm,
            r.line_feasible,
            opt(r.line_cost),
            r.curve_feasible,
            opt(r.curve_cost),
            r.rrt_feasible,
            opt(r.rrt_cost),
            r.map_feasible,
            opt(r.map_cost),
            r.method.as_deref().unwrap_or(""),
            opt(r.cost),
            opt(r.length_mm),
        ));
        for d in &r.min_dist_mm {
            s.push_str(&format!(",{}", opt(*d)));
        }
        s.push_str(&format!(",{}", opt(r.placement_tolerance_mm)));
        s.push_str(&format!(
            ",{},{},{}",
            r.rrt_first_iteration
                .map(|v| v.to_string())
                .unwrap_or_default(),
            r.iterations_used,
            r.edges_evaluated
        ));
        match &r.failure {
            Some(f) => s.push_str(&format!(
                ",{},{},{},{}",
                f.closest_goal_mm, f.tree_extent_mm, f.start_blocked, f.heading_blocked
            )),
            None => s.push_str(",,,,"),
        }
        s.push_str(&format!(
            ",{},{},{},{}",
            r.search_end.as_deref().unwrap_or(""),
            r.map_exchange,
            r.map_second_look,
            r.map_refined
        ));
        if clinical {
            let e = r.end.clone().unwrap_or_default();
            let h = e.final_heading.map(|h| h.map(Some)).unwrap_or([None; 3]);
            s.push_str(&format!(
                ",{},{},{},{},{},{},{}",
                opt(e.tip_error_mm),
                opt(h[0]),
                opt(h[1]),
                opt(h[2]),
                opt(e.approach_angle_deg),
                opt(e.final_straight_mm),
                opt(e.in_target_mm)
            ));
        }
        s.push('\n');
    }
    s
}

/// Summary statistics of a finished sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub entries: usize,
    pub feasible_straight: usize,
    pub feasible_curve: usize,
    pub feasible_rrt: usize,
    /// Entries with a map-search path (D17).
    #[serde(default)]
    pub feasible_map: usize,
    pub feasible_any: usize,
    pub best_cost: Option<f64>,
    pub median_cost: Option<f64>,
    /// Smallest clearance (mm) over all chosen paths, per class.
    pub min_clearance_mm: Vec<(String, Option<f64>)>,
    pub chosen: Vec<(String, usize)>,
    /// What the costs are ([`crate::cost::COST_MODEL_NOTE`]).
    #[serde(default)]
    pub cost_model: String,
}

impl Summary {
    /// Computes the summary of rows.
    pub fn of(rows: &[EntryRow], classes: &[String]) -> Summary {
        let mut costs: Vec<f64> = rows.iter().filter_map(|r| r.cost).collect();
        costs.sort_by(f64::total_cmp);
        let median = if costs.is_empty() {
            None
        } else if costs.len() % 2 == 1 {
            Some(costs[costs.len() / 2])
        } else {
            Some(0.5 * (costs[costs.len() / 2 - 1] + costs[costs.len() / 2]))
        };
        let min_clearance_mm = classes
            .iter()
            .enumerate()
            .map(|(c, name)| {
                let m = rows
                    .iter()
                    .filter_map(|r| r.min_dist_mm.get(c).copied().flatten())
                    .min_by(f64::total_cmp);
                (name.clone(), m)
            })
            .collect();
        let count = |m: &str| {
            rows.iter()
                .filter(|r| r.method.as_deref() == Some(m))
                .count()
        };
        Summary {
            entries: rows.len(),
            feasible_straight: rows.iter().filter(|r| r.line_feasible).count(),
            feasible_curve: rows.iter().filter(|r| r.curve_feasible).count(),
            feasible_rrt: rows.iter().filter(|r| r.rrt_feasible).count(),
            feasible_map: rows.iter().filter(|r| r.map_feasible).count(),
            feasible_any: rows.iter().filter(|r| r.feasible()).count(),
            best_cost: costs.first().copied(),
            median_cost: median,
            min_clearance_mm,
            chosen: ["line", "curve", "rrt", "map"]
                .iter()
                .map(|m| (m.to_string(), count(m)))
                .collect(),
            cost_model: crate::cost::COST_MODEL_NOTE.to_string(),
        }
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let pct = |n: usize| {
            if self.entries == 0 {
                0.0
            } else {
                100.0 * n as f64 / self.entries as f64
            }
        };
        writeln!(f, "entries:                  {}", self.entries)?;
        writeln!(
            f,
            "feasible, straight path:  {} ({:.1} %)",
            self.feasible_straight,
            pct(self.feasible_straight)
        )?;
        writeln!(
            f,
            "feasible, single arc:     {} ({:.1} %)",
            self.feasible_curve,
            pct(self.feasible_curve)
        )?;
        writeln!(
            f,
            "feasible, RRT*:           {} ({:.1} %)",
            self.feasible_rrt,
            pct(self.feasible_rrt)
        )?;
        writeln!(
            f,
            "feasible, any path:       {} ({:.1} %)",
            self.feasible_any,
            pct(self.feasible_any)
        )?;
        let c = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into());
        writeln!(
            f,
            "best / median cost:       {} / {}",
            c(self.best_cost),
            c(self.median_cost)
        )?;
        for (name, d) in &self.min_clearance_mm {
            writeln!(f, "min clearance {name:<11} {} mm", c(*d))?;
        }
        let chosen: Vec<String> = self
            .chosen
            .iter()
            .map(|(m, n)| format!("{m} {n}"))
            .collect();
        write!(f, "chosen method:            {}", chosen.join(", "))
    }
}

/// What [`write_final`] wrote, as it wrote it: what the report of the run reads, handed
/// over in memory instead of read back (`report::after_sweep_with`).
#[derive(Clone, Debug, PartialEq)]
pub struct Written {
    /// `results.json`.
    pub results: ResultsFile,
    /// `paths.json` ([`read_paths`]).
    pub paths: Vec<(usize, PathRecord)>,
    /// `profiles.json` by entry id.
    pub profiles: std::collections::HashMap<usize, crate::planner::profile::ProfileRecord>,
}

/// Writes `results.csv`, `results.json`, `paths.json`, `profiles.json` and `summary.json` into `dir`
/// from journal lines (sorted by id here); returns the summary and what was written. With `surface` (the brain surface the entries lie on), `lines` must be
/// every entry of the sweep and each row gets its placement tolerance
/// ([`super::tolerance`]); a shard passes `None` and leaves it to the merge.
pub fn write_final(
    dir: &Path,
    mut lines: Vec<JournalLine>,
    classes: &[String],
    surface: Option<&SurfaceGraph>,
) -> Result<(Summary, Written)> {
    lines.sort_by_key(|l| l.row.id);
    // The rows (after the placement tolerances) go to three files; the paths and the
    // profiles, which do not depend on them, to two more: all written (each through a
    // temporary file) in parallel.
    let rows_files = || -> Result<(Summary, ResultsFile)> {
        let mut rows: Vec<EntryRow> = lines.iter().map(|l| l.row.clone()).collect();
        if let Some(surface) = surface {
            let t = surface.placement_tolerance(&rows);
            for (r, t) in rows.iter_mut().zip(t) {
                r.placement_tolerance_mm = t;
            }
        }
        let summary = Summary::of(&rows, classes);
        let results = ResultsFile {
            obstacle_classes: classes.to_vec(),
            cost_model: crate::cost::COST_MODEL_NOTE.to_string(),
            entries: rows,
        };
        let (csv, (json, summary_file)) = rayon::join(
            || {
                write_atomic(
                    &dir.join("results.csv"),
                    to_csv(&results.entries, classes).as_bytes(),
                )
            },
            || {
                rayon::join(
                    || write_atomic(&dir.join("results.json"), pretty(&results).as_bytes()),
                    || write_atomic(&dir.join("summary.json"), pretty(&summary).as_bytes()),
                )
            },
        );
        csv?;
        json?;
        summary_file?;
        Ok((summary, results))
    };
    let path_files = || {
        rayon::join(
            || write_atomic(&dir.join("paths.json"), paths_json(&lines).as_bytes()),
            || {
                let profiles: Vec<(usize, &crate::planner::profile::ProfileRecord)> = lines
                    .iter()
                    .filter_map(|l| l.profile.as_ref().map(|p| (l.row.id, p)))
                    .collect();
                write_atomic(
                    &dir.join(crate::planner::profile::PROFILES_FILE),
                    crate::planner::profile::profiles_json(classes, &profiles).as_bytes(),
                )
            },
        )
    };
    let (rows, (paths, profiles)) = rayon::join(rows_files, path_files);
    paths?;
    profiles?;
    let (summary, results) = rows?;
    let mut written = Written {
        results,
        paths: Vec::new(),
        profiles: Default::default(),
    };
    for l in lines {
        if let Some(p) = l.path {
            written.paths.push((l.row.id, p));
        }
        if let Some(p) = l.profile {
            written.profiles.insert(l.row.id, p);
        }
    }
    Ok((summary, written))
}

/// The `results.json` document.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResultsFile {
    pub obstacle_classes: Vec<String>,
    /// What the costs are ([`crate::cost::COST_MODEL_NOTE`]).
    #[serde(default)]
    pub cost_model: String,
    pub entries: Vec<EntryRow>,
}

/// Reads `results.json` of a finished sweep.
pub fn read_results(dir: &Path) -> Result<ResultsFile> {
    let p = dir.join("results.json");
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    serde_json::from_str(&text).map_err(|e| Error::Input(format!("{}: {e}", p.display())))
}

/// The chosen path of entry `id` in `paths.json` of a finished sweep (`None`: the entry
/// has no path).
pub fn read_path(dir: &Path, id: usize) -> Result<Option<PathRecord>> {
    Ok(read_paths(dir)?
        .into_iter()
        .find(|(i, _)| *i == id)
        .map(|(_, p)| p))
}

/// Reads `paths.json` of a finished sweep: the chosen path of each feasible entry.
pub fn read_paths(dir: &Path) -> Result<Vec<(usize, PathRecord)>> {
    #[derive(Deserialize)]
    struct Item {
        id: usize,
        path: PathRecord,
    }
    let p = dir.join("paths.json");
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    let items: Vec<Item> =
        serde_json::from_str(&text).map_err(|e| Error::Input(format!("{}: {e}", p.display())))?;
    Ok(items.into_iter().map(|i| (i.id, i.path)).collect())
}

/// The `paths.json` text: an array of `{"id", "path"}` objects in id order, one per
/// line (compact, full precision: 4.5 MB on the real 2 mm case, against 8.2 MB pretty).
fn paths_json(lines: &[JournalLine]) -> String {
    #[derive(Serialize)]
    struct Item<'a> {
        id: usize,
        path: &'a PathRecord,
    }
    let items: Vec<String> = lines
        .iter()
        .filter_map(|l| {
            l.path.as_ref().map(|path| {
                serde_json::to_string(&Item { id: l.row.id, path }).expect("paths serialise")
            })
        })
        .collect();
    if items.is_empty() {
        return "[]\n".into();
    }
    format!("[\n{}\n]\n", items.join(",\n"))
}

/// Pretty JSON text with a trailing newline.
pub fn pretty<T: Serialize>(v: &T) -> String {
    let mut s = serde_json::to_string_pretty(v).expect("results serialise");
    s.push('\n');
    s
}
