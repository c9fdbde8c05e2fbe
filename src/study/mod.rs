//! Studies (issue 16): one sweep per value of one or more varied numeric scenario keys
//! (`--vary KEY=V1,V2,…` or `KEY=START:STOP:COUNT`; several make a grid), on a volume
//! and fields prepared once ([`reuse`]), each point's sweep in `DIR/<key>=<value>/`
//! exactly as `needleplan sweep` of that point's scenario writes it; then `study.csv`
//! (one row per point) and the study figure ([`figure`]).
//!
//! Points are numbered in grid order (the first `--vary` slowest); `--shard K/N` runs
//! the points whose number ≡ K (mod N). A point whose sweep finished (its manifest
//! says so, for the same scenario, inputs and version) is skipped on `--resume`, an
//! unfinished one continues from its journal. `study.csv` and the figure are written
//! by the run that finds every point finished, so a Slurm array of shards followed by
//! one `--resume` run without `--shard` collects a study.

pub mod figure;
pub mod reuse;
pub mod targets;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::gpu::{Backend, GpuContext};
use crate::scenario::keys::{key_kind, set_key, KeyKind, DERIVED};
use crate::scenario::Scenario;
use crate::sweep::{manifest, results, Manifest, Summary, SweepOptions};

pub use reuse::{Recomputed, Reuse, ReuseStats};

/// One varied key and its values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vary {
    /// Dotted scenario key, e.g. `needle.kappa_max`.
    pub key: String,
    /// The values, in the order given.
    pub values: Vec<f64>,
    /// True for an integer key (`planner.iterations`, `planner.seed`…).
    pub integer: bool,
}

impl Vary {
    /// The text of value `v` in folder names and tables (shortest round-trip form).
    pub fn label(&self, v: f64) -> String {
        if self.integer {
            format!("{}", v as i64)
        } else {
            format!("{v}")
        }
    }

    /// Parses `KEY=V1,V2,…` or `KEY=START:STOP:COUNT` and checks the key against
    /// `base`: it must be a numeric key of the scenario, every value must give a valid
    /// scenario, integer keys take integers. Range values are rounded to 12
    /// significant digits (so 0.005:0.05:10 gives 0.01, not 0.010000000000000002).
    pub fn parse(text: &str, base: &Scenario) -> Result<Vary> {
        let bad = |msg: String| Error::Param {
            name: "--vary",
            msg,
        };
        let (key, spec) = text.split_once('=').ok_or_else(|| {
            bad(format!(
                "{text:?} is not KEY=V1,V2,… or KEY=START:STOP:COUNT"
            ))
        })?;
        let key = key.trim().to_string();
        if let Some((_, leader)) = DERIVED.iter().find(|(k, _)| *k == key) {
            return Err(bad(format!(
                "{key} follows {leader} ({key} = 1 − {leader}); vary {leader}"
            )));
        }
        let kind = key_kind(base, &key)?;
        let num = |s: &str| -> Result<f64> {
            let v: f64 = s
                .trim()
                .parse()
                .map_err(|_| bad(format!("{key}: {s:?} is not a number")))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(bad(format!("{key}: {s:?} is not finite")))
            }
        };
        let values: Vec<f64> = if spec.contains(':') {
            let parts: Vec<&str> = spec.split(':').collect();
            if parts.len() != 3 {
                return Err(bad(format!(
                    "{key}: range {spec:?} is not START:STOP:COUNT"
                )));
            }
            let (a, b) = (num(parts[0])?, num(parts[1])?);
            let n: usize = parts[2]
                .trim()
                .parse()
                .map_err(|_| bad(format!("{key}: count {:?} is not a whole number", parts[2])))?;
            if n == 0 || (n == 1 && a != b) {
                return Err(bad(format!(
                    "{key}: a range of {n} values from {a} to {b} needs a count ≥ 2"
                )));
            }
            (0..n)
                .map(|i| {
                    let v = if n == 1 {
                        a
                    } else {
                        a + (b - a) * i as f64 / (n - 1) as f64
                    };
                    round_sig(v, 12)
                })
                .collect()
        } else {
            spec.split(',').map(num).collect::<Result<_>>()?
        };
        if values.is_empty() {
            return Err(bad(format!("{key}: no values")));
        }
        let integer = kind == KeyKind::Integer;
        if integer {
            if let Some(v) = values.iter().find(|v| v.fract() != 0.0) {
                return Err(bad(format!("{key} takes whole numbers, got {v}")));
            }
        }
        for (i, v) in values.iter().enumerate() {
            if values[..i].contains(v) {
                return Err(bad(format!("{key}: value {v} is given twice")));
            }
        }
        let vary = Vary {
            key,
            values,
            integer,
        };
        for &v in &vary.values {
            vary.apply(base, v)?;
        }
        Ok(vary)
    }

    /// `scn` with this key set to `v` (and `cost.a2 = 1 − a1` for `cost.a1`), validated.
    pub fn apply(&self, scn: &Scenario, v: f64) -> Result<Scenario> {
        let mut s = set_key(scn, &self.key, v, self.integer)?;
        if self.key == "cost.a1" {
            s.cost.a2 = 1.0 - v;
        }
        s.validate().map_err(|e| Error::Param {
            name: "--vary",
            msg: format!("{}={}: {e}", self.key, self.label(v)),
        })?;
        Ok(s)
    }
}

/// Rounds to `digits` significant decimal digits.
fn round_sig(v: f64, digits: usize) -> f64 {
    if v == 0.0 {
        return 0.0;
    }
    format!("{v:.*e}", digits - 1).parse().unwrap_or(v)
}

/// One grid point: the value of every varied key, its scenario and its folder.
#[derive(Clone, Debug)]
pub struct Point {
    /// Number in grid order.
    pub index: usize,
    /// `(key, value)` per varied key.
    pub values: Vec<(String, f64)>,
    /// Folder below the study's, `key=value` per varied key (nested).
    pub rel_dir: PathBuf,
    pub scenario: Scenario,
}

/// The grid of a study: every combination of the varied values, first key slowest.
pub fn grid(base: &Scenario, varies: &[Vary]) -> Result<Vec<Point>> {
    if varies.is_empty() {
        return Err(Error::Param {
            name: "--vary",
            msg: "a study needs at least one --vary KEY=VALUES".into(),
        });
    }
    for (i, v) in varies.iter().enumerate() {
        if varies[..i].iter().any(|w| w.key == v.key) {
            return Err(Error::Param {
                name: "--vary",
                msg: format!("{} is varied twice", v.key),
            });
        }
    }
    let total: usize = varies.iter().map(|v| v.values.len()).product();
    let mut points = Vec::with_capacity(total);
    for index in 0..total {
        let mut rem = index;
        let mut pick = vec![0usize; varies.len()];
        for (k, v) in varies.iter().enumerate().rev() {
            pick[k] = rem % v.values.len();
            rem /= v.values.len();
        }
        let mut scn = base.clone();
        let mut values = Vec::new();
        let mut rel_dir = PathBuf::new();
        for (v, &i) in varies.iter().zip(&pick) {
            let x = v.values[i];
            scn = v.apply(&scn, x)?;
            values.push((v.key.clone(), x));
            rel_dir.push(format!("{}={}", v.key, v.label(x)));
        }
        points.push(Point {
            index,
            values,
            rel_dir,
            scenario: scn,
        });
    }
    Ok(points)
}

/// Options of a study run.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    pub out: PathBuf,
    /// `(k, n)`: run the points whose number ≡ k (mod n).
    pub shard: Option<(usize, usize)>,
    /// Skip finished points and continue unfinished ones.
    pub resume: bool,
    /// Plan nothing: collect the finished points, or fail naming the unfinished ones.
    pub collect_only: bool,
    pub backend: Backend,
    pub group: usize,
    pub progress: bool,
    pub command_line: Vec<String>,
}

impl Default for StudyOptions {
    fn default() -> Self {
        StudyOptions {
            out: PathBuf::from("output/study"),
            shard: None,
            resume: false,
            collect_only: false,
            backend: Backend::Auto,
            group: 32,
            progress: true,
            command_line: Vec::new(),
        }
    }
}

/// The study's own record (`study.json`): its keys and values and the base scenario,
/// so shards and resumed runs of another study into the same folder are refused.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudySpec {
    pub needleplan_version: String,
    pub scenario_name: String,
    /// The base scenario, resolved (TOML).
    pub scenario: String,
    pub varies: Vec<Vary>,
}

/// The obstacle class names of a study's median clearances, from its first row (every
/// row of a study has the same classes); none without rows.
pub(crate) fn clearance_classes(first: Option<&StudyRow>) -> Vec<String> {
    first
        .map(|r| {
            r.median_clearance_mm
                .iter()
                .map(|(c, _)| c.clone())
                .collect()
        })
        .unwrap_or_default()
}

/// One row of `study.csv`: a point (and target, with `[[targets]]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudyRow {
    pub point: usize,
    pub values: Vec<(String, f64)>,
    /// The target's name with `[[targets]]`.
    pub target: Option<String>,
    pub summary: Summary,
    /// Median over the entries with a path of the chosen path's clearance, per class.
    pub median_clearance_mm: Vec<(String, Option<f64>)>,
    /// Seconds of the point's sweep (planning and writing; preparation is shared).
    pub wall_seconds: f64,
    /// Folder of the point's (target's) sweep, relative to the study's.
    pub dir: PathBuf,
}

/// What a study run did.
#[derive(Debug)]
pub struct StudyReport {
    pub points_total: usize,
    /// Points this run was given (its shard).
    pub points_mine: usize,
    /// Sweeps (point × target) planned now and found finished.
    pub sweeps_run: usize,
    pub sweeps_skipped: usize,
    /// Every row, when every point has finished (then `study.csv` is written).
    pub rows: Option<Vec<StudyRow>>,
    pub reuse: ReuseStats,
    pub wall_seconds: f64,
    pub compute_device: String,
    /// Bilateral summaries written, one per point (with `[[targets]]`).
    pub bilateral: Vec<(PathBuf, targets::Bilateral)>,
}

/// The median of `v` (sorted here), `None` when empty.
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

/// True when `dir` holds a finished sweep of `scn` (same fingerprint) with its summary.
pub fn sweep_finished(dir: &Path, scn: &Scenario) -> Result<bool> {
    let Ok(m) = Manifest::read(dir) else {
        return Ok(false);
    };
    if m.finished_utc.is_none() || m.shard.is_some() || !dir.join("summary.json").exists() {
        return Ok(false);
    }
    let inputs = manifest::scenario_inputs(scn)?;
    Ok(m.fingerprint == manifest::fingerprint(scn, &inputs))
}

/// The study row of a finished sweep in `dir`.
fn row_of(point: &Point, target: Option<String>, dir: &Path, rel: PathBuf) -> Result<StudyRow> {
    let res = results::read_results(dir)?;
    let m = Manifest::read(dir)?;
    let summary = Summary::of(&res.entries, &res.obstacle_classes);
    let median_clearance_mm = res
        .obstacle_classes
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let v: Vec<f64> = res
                .entries
                .iter()
                .filter_map(|r| r.min_dist_mm.get(c).copied().flatten())
                .collect();
            (name.clone(), median(v))
        })
        .collect();
    Ok(StudyRow {
        point: point.index,
        values: point.values.clone(),
        target,
        summary,
        median_clearance_mm,
        wall_seconds: m.wall_seconds.unwrap_or(f64::NAN),
        dir: rel,
    })
}

/// Runs a study of `base` over the grid of `varies` into `opts.out`.
pub fn run_study(base: &Scenario, varies: &[Vary], opts: &StudyOptions) -> Result<StudyReport> {
    let t0 = Instant::now();
    let points = grid(base, varies)?;
    if let Some((k, n)) = opts.shard {
        if n == 0 || k >= n {
            return Err(Error::Param {
                name: "--shard",
                msg: format!("{k}/{n}: need 0 ≤ K < N"),
            });
        }
    }
    std::fs::create_dir_all(&opts.out).map_err(|e| Error::io(&opts.out, e))?;
    let spec = StudySpec {
        needleplan_version: env!("CARGO_PKG_VERSION").to_string(),
        scenario_name: base.name.clone(),
        scenario: base.to_toml(),
        varies: varies.to_vec(),
    };
    let spec_path = opts.out.join("study.json");
    if let Ok(text) = std::fs::read_to_string(&spec_path) {
        let old: Option<StudySpec> = serde_json::from_str(&text).ok();
        if old.as_ref() != Some(&spec) {
            return Err(Error::Input(format!(
                "{} holds another study (other scenario, keys, values or version); use another --out",
                opts.out.display()
            )));
        }
    } else {
        results::write_atomic(&spec_path, results::pretty(&spec).as_bytes())?;
    }
    let gpu = crate::gpu::select_compute(opts.backend)?;
    let compute_device = gpu
        .as_ref()
        .map(GpuContext::describe)
        .unwrap_or_else(|| format!("CPU ({} threads)", rayon::current_num_threads()));
    let mine: Vec<&Point> = points
        .iter()
        .filter(|p| !opts.collect_only && opts.shard.is_none_or(|(k, n)| p.index % n == k))
        .collect();
    let mut reuse = Reuse::new(gpu.as_ref());
    let (mut run, mut skipped) = (0, 0);
    let mut bilateral = Vec::new();
    for p in &mine {
        let dir = opts.out.join(&p.rel_dir);
        let sweep_opts = SweepOptions {
            out: dir.clone(),
            resume: opts.resume,
            backend: opts.backend,
            group: opts.group,
            progress: opts.progress,
            command_line: opts.command_line.clone(),
            ..SweepOptions::default()
        };
        let label: Vec<String> = p
            .values
            .iter()
            .zip(varies)
            .map(|((k, v), vary)| format!("{k}={}", vary.label(*v)))
            .collect();
        let rep = targets::run_targets(
            &p.scenario,
            &sweep_opts,
            gpu.as_ref(),
            &mut reuse,
            opts.resume,
        )
        .map_err(|e| {
            Error::Input(format!(
                "study point {} ({}): {e}",
                p.index,
                label.join(", ")
            ))
        })?;
        run += rep.run;
        skipped += rep.skipped;
        if opts.progress {
            eprintln!(
                "point {}/{} ({}): {}",
                p.index + 1,
                points.len(),
                label.join(", "),
                if rep.run == 0 {
                    "already finished".to_string()
                } else {
                    format!("{:.2} s", rep.seconds)
                }
            );
        }
        if let Some(b) = rep.bilateral {
            bilateral.push((dir, b));
        }
    }
    let rows = collect(&points, &opts.out)?;
    if opts.collect_only && rows.is_none() {
        let mut missing = Vec::new();
        for p in &points {
            for (name, scn) in p.scenario.target_scenarios() {
                let mut dir = opts.out.join(&p.rel_dir);
                if let Some(n) = &name {
                    dir.push(n);
                }
                if !sweep_finished(&dir, &scn)? {
                    missing.push(p.index.to_string());
                    break;
                }
            }
        }
        return Err(Error::Input(format!(
            "--collect: points {} of {} have not finished (rerun their shards with --resume; point k is in shard k mod N)",
            missing.join(", "),
            points.len()
        )));
    }
    if let Some(rows) = &rows {
        let classes = clearance_classes(rows.first());
        results::write_atomic(
            &opts.out.join("study.csv"),
            to_csv(varies, rows, &classes).as_bytes(),
        )?;
        results::write_atomic(
            &opts.out.join("study_rows.json"),
            results::pretty(rows).as_bytes(),
        )?;
        let img = figure::study_figure(&figure::StudyPlot::new(base, varies, rows)?)?;
        crate::render::save_png(&opts.out.join("study.png"), &img)?;
    }
    Ok(StudyReport {
        points_total: points.len(),
        points_mine: mine.len(),
        sweeps_run: run,
        sweeps_skipped: skipped,
        rows,
        reuse: reuse.stats,
        wall_seconds: t0.elapsed().as_secs_f64(),
        compute_device,
        bilateral,
    })
}

/// The rows of every point when every point's sweeps have finished, else `None`.
fn collect(points: &[Point], out: &Path) -> Result<Option<Vec<StudyRow>>> {
    let mut rows = Vec::new();
    for p in points {
        for (name, scn) in p.scenario.target_scenarios() {
            let mut rel = p.rel_dir.clone();
            if let Some(n) = &name {
                rel.push(n);
            }
            let dir = out.join(&rel);
            if !sweep_finished(&dir, &scn)? {
                return Ok(None);
            }
            rows.push(row_of(p, name, &dir, rel)?);
        }
    }
    Ok(Some(rows))
}

/// The text of `study.csv`.
pub fn to_csv(varies: &[Vary], rows: &[StudyRow], classes: &[String]) -> String {
    let opt = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
    let mut s = String::from("point");
    for v in varies {
        s.push_str(&format!(",{}", v.key));
    }
    let multi = rows.iter().any(|r| r.target.is_some());
    if multi {
        s.push_str(",target");
    }
    s.push_str(
        ",entries,feasible_straight,feasible_arc,feasible_rrt,feasible_any,median_cost,best_cost",
    );
    for c in classes {
        s.push_str(&format!(",median_clearance_{c}_mm"));
    }
    s.push_str(",wall_seconds,dir\n");
    for r in rows {
        s.push_str(&r.point.to_string());
        for (v, (_, x)) in varies.iter().zip(&r.values) {
            s.push_str(&format!(",{}", v.label(*x)));
        }
        if multi {
            s.push_str(&format!(",{}", r.target.as_deref().unwrap_or("")));
        }
        let m = &r.summary;
        s.push_str(&format!(
            ",{},{},{},{},{},{},{}",
            m.entries,
            m.feasible_straight,
            m.feasible_curve,
            m.feasible_rrt,
            m.feasible_any,
            opt(m.median_cost),
            opt(m.best_cost)
        ));
        for c in classes {
            let v = r
                .median_clearance_mm
                .iter()
                .find(|(n, _)| n == c)
                .and_then(|(_, v)| *v);
            s.push_str(&format!(",{}", opt(v)));
        }
        s.push_str(&format!(",{:.3},{}\n", r.wall_seconds, r.dir.display()));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_and_lists_parse_against_the_scenario() {
        let base = Scenario::default();
        let v = Vary::parse("needle.kappa_max=0.005:0.05:10", &base).unwrap();
        assert_eq!(v.values.len(), 10);
        assert_eq!(v.values[1], 0.01);
        assert_eq!(v.values[9], 0.05);
        assert_eq!(v.label(v.values[2]), "0.015");
        let v = Vary::parse("planner.iterations=100,200", &base).unwrap();
        assert!(v.integer);
        assert_eq!(v.label(200.0), "200");
        assert!(Vary::parse("planner.iterations=100.5", &base).is_err());
        let v = Vary::parse("planner.gamma=50,60", &base).unwrap();
        assert_eq!(v.apply(&base, 50.0).unwrap().planner.gamma, Some(50.0));
        let a = Vary::parse("cost.a1=0.2,0.5", &base).unwrap();
        let s = a.apply(&base, 0.2).unwrap();
        assert_eq!((s.cost.a1, s.cost.a2), (0.2, 1.0 - 0.2));
    }

    #[test]
    fn bad_keys_and_values_are_refused_naming_them() {
        let base = Scenario::default();
        for (t, what) in [
            ("needle.kappa=0.1", "needle.kappa"),
            ("name=1", "numeric"),
            ("cost.a2=0.5", "cost.a1"),
            ("needle.kappa_max=0.1,x", "\"x\""),
            ("needle.kappa_max=0.1:0.2", "START:STOP:COUNT"),
            ("needle.kappa_max=-1", "kappa_max"),
            ("cost.r_c=1,1", "twice"),
            ("kappa_max", "KEY="),
        ] {
            let m = Vary::parse(t, &base).unwrap_err().to_string();
            assert!(m.contains(what), "{t}: {m}");
            assert!(!m.contains('\n'), "{t}: {m}");
        }
    }

    #[test]
    fn grid_orders_points_first_key_slowest() {
        let base = Scenario::default();
        let a = Vary::parse("needle.kappa_max=0.01,0.02", &base).unwrap();
        let b = Vary::parse("cost.r_c=1,2,3", &base).unwrap();
        let g = grid(&base, &[a, b]).unwrap();
        assert_eq!(g.len(), 6);
        assert_eq!(
            g[4].values,
            vec![("needle.kappa_max".into(), 0.02), ("cost.r_c".into(), 2.0)]
        );
        assert_eq!(
            g[4].rel_dir,
            PathBuf::from("needle.kappa_max=0.02/cost.r_c=2")
        );
        assert_eq!(g[4].scenario.needle.kappa_max, 0.02);
        assert_eq!(g[4].scenario.cost.r_c, 2.0);
    }

    #[test]
    fn what_changed_names_the_least_recomputation() {
        let base = Scenario::default();
        let mut s = base.clone();
        s.needle.kappa_max = 0.05;
        assert_eq!(reuse::what_changed(&base, &s), Recomputed::Parameters);
        s.entry.stride = 2;
        assert_eq!(reuse::what_changed(&base, &s), Recomputed::Entries);
        s.target.side = crate::scenario::Side::Right;
        assert_eq!(reuse::what_changed(&base, &s), Recomputed::Target);
        s.volume.phantom_resolution_mm = 1.0;
        assert_eq!(reuse::what_changed(&base, &s), Recomputed::Everything);
        assert_eq!(reuse::what_changed(&base, &base), Recomputed::Nothing);
    }
}
