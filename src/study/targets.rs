//! Several targets in one run (`[[targets]]`): one sweep per target into
//! `DIR/<target name>/`, each exactly the sweep of the single-target scenario
//! [`Scenario::target_scenarios`] gives (entries from that target's hemisphere), on
//! one volume and one set of distance fields; then the bilateral summary.
//!
//! The bilateral summary pairs every left target with every right target: entries and
//! feasible entries per side, and the pair of feasible entries (one per side) of least
//! total cost whose trajectories lie at least `targets_min_separation_mm` apart at the
//! cortex, i.e. whose entry points do (the trajectories start on the brain surface).

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::reuse::Reuse;
use super::sweep_finished;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::scenario::{Scenario, Side, DEFAULT_TARGETS_MIN_SEPARATION_MM};
use crate::sweep::results::{self, EntryRow};
use crate::sweep::{self, SweepOptions, SweepReport};

/// What [`run_targets`] did.
#[derive(Debug, Default)]
pub struct TargetsRun {
    /// Sweeps planned now and sweeps found finished (`resume`).
    pub run: usize,
    pub skipped: usize,
    /// Seconds of the sweeps planned now (preparation included).
    pub seconds: f64,
    /// Per target (None: the single `[target]`): its folder and, when run now, its report.
    pub sweeps: Vec<(Option<String>, PathBuf, Option<SweepReport>)>,
    /// The bilateral summary, when every target finished and there are left and right
    /// targets.
    pub bilateral: Option<Bilateral>,
}

/// Runs the sweep of every target of `scn` (or of its single target) into `opts.out`
/// (`opts.out/<name>/` per target of `[[targets]]`), preparing through `reuse`. With
/// `resume`, finished sweeps are skipped and unfinished ones continue.
pub fn run_targets(
    scn: &Scenario,
    opts: &SweepOptions,
    gpu: Option<&GpuContext>,
    reuse: &mut Reuse<'_>,
    resume: bool,
) -> Result<TargetsRun> {
    let multi = !scn.targets.is_empty();
    if multi && opts.shard.is_some() {
        return Err(Error::Param {
            name: "--shard",
            msg: "a scenario with [[targets]] is not sharded by entries; shard a study over its points, or sweep one target at a time".into(),
        });
    }
    let t0 = Instant::now();
    let mut run = TargetsRun::default();
    let mut all_done = true;
    for (name, one) in scn.target_scenarios() {
        let dir = match &name {
            Some(n) => opts.out.join(n),
            None => opts.out.clone(),
        };
        if resume && sweep_finished(&dir, &one)? {
            run.skipped += 1;
            run.sweeps.push((name, dir, None));
            continue;
        }
        let o = SweepOptions {
            out: dir.clone(),
            resume,
            ..opts.clone()
        };
        let named = |e: Error| match &name {
            Some(n) => Error::Input(format!("target {n:?}: {e}")),
            None => e,
        };
        let (prep, _) = reuse.prepare(&one).map_err(named)?;
        if multi && run.run == 0 {
            // Every target's label must occur before the first sweep starts.
            scn.check_labels(&prep.vol)?;
        }
        let rep = sweep::run_sweep_prepared(&one, &o, gpu, Some(prep)).map_err(named)?;
        all_done &= rep.summary.is_some();
        run.run += 1;
        run.sweeps.push((name, dir, Some(rep)));
    }
    run.seconds = t0.elapsed().as_secs_f64();
    if multi && all_done {
        run.bilateral = bilateral_summary(scn, &opts.out)?;
        if let Some(b) = &run.bilateral {
            results::write_atomic(
                &opts.out.join("bilateral.json"),
                results::pretty(b).as_bytes(),
            )?;
            results::write_atomic(&opts.out.join("bilateral.txt"), format!("{b}\n").as_bytes())?;
        }
    }
    Ok(run)
}

/// One side's target in the bilateral summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SideCount {
    pub target: String,
    pub side: Side,
    pub entries: usize,
    pub feasible_straight: usize,
    pub feasible_any: usize,
}

/// One entry of a bilateral pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairEnd {
    pub id: usize,
    pub position: [f64; 3],
    pub method: String,
    pub cost: f64,
}

/// The best pair of a left and a right target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BilateralPair {
    pub left_target: String,
    pub right_target: String,
    /// Pairs of feasible entries, and how many of them are far enough apart.
    pub pairs_feasible: usize,
    pub pairs_separated: usize,
    /// The separated pair of least total cost (ties: smaller ids).
    pub best: Option<(PairEnd, PairEnd)>,
    /// Distance (mm) between the best pair's entry points, and its total cost.
    pub separation_mm: Option<f64>,
    pub total_cost: Option<f64>,
    /// The best pair without the separation limit, for comparison.
    pub best_unconstrained_cost: Option<f64>,
}

/// The bilateral summary (`bilateral.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bilateral {
    pub scenario_name: String,
    pub min_separation_mm: f64,
    pub sides: Vec<SideCount>,
    pub pairs: Vec<BilateralPair>,
}

impl std::fmt::Display for Bilateral {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let pct = |n: usize, d: usize| {
            if d == 0 {
                0.0
            } else {
                100.0 * n as f64 / d as f64
            }
        };
        writeln!(f, "bilateral summary of {}", self.scenario_name)?;
        for s in &self.sides {
            writeln!(
                f,
                "  {:<12} {:>5}: {} entries, {} feasible with any path ({:.1} %), {} straight ({:.1} %)",
                s.target,
                format!("{:?}", s.side).to_lowercase(),
                s.entries,
                s.feasible_any,
                pct(s.feasible_any, s.entries),
                s.feasible_straight,
                pct(s.feasible_straight, s.entries)
            )?;
        }
        for (i, p) in self.pairs.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(
                f,
                "  {} + {}: {} feasible pairs, {} at least {} mm apart at the cortex",
                p.left_target,
                p.right_target,
                p.pairs_feasible,
                p.pairs_separated,
                self.min_separation_mm
            )?;
            match (&p.best, p.separation_mm, p.total_cost) {
                (Some((l, r)), Some(d), Some(c)) => {
                    let at = |e: &PairEnd| {
                        format!(
                            "entry {} ({:.1}, {:.1}, {:.1}) mm, {} c = {:.4}",
                            e.id, e.position[0], e.position[1], e.position[2], e.method, e.cost
                        )
                    };
                    write!(
                        f,
                        "\n    best pair: left {}; right {}; {d:.1} mm apart, total cost {c:.4}",
                        at(l),
                        at(r)
                    )?;
                    if let Some(u) = p.best_unconstrained_cost {
                        write!(f, " (without the limit {u:.4})")?;
                    }
                }
                _ => write!(f, "\n    no pair meets the limit")?,
            }
        }
        Ok(())
    }
}

/// The bilateral summary of the finished target sweeps under `out`; `None` when the
/// scenario has no left and right targets.
pub fn bilateral_summary(scn: &Scenario, out: &Path) -> Result<Option<Bilateral>> {
    let min_sep = scn
        .targets_min_separation_mm
        .unwrap_or(DEFAULT_TARGETS_MIN_SEPARATION_MM);
    let mut sides = Vec::new();
    let mut rows: Vec<(String, Side, Vec<EntryRow>)> = Vec::new();
    for t in &scn.targets {
        let res = results::read_results(&out.join(&t.name))?;
        let e = &res.entries;
        sides.push(SideCount {
            target: t.name.clone(),
            side: t.side,
            entries: e.len(),
            feasible_straight: e.iter().filter(|r| r.line_feasible).count(),
            feasible_any: e.iter().filter(|r| r.feasible()).count(),
        });
        rows.push((t.name.clone(), t.side, res.entries));
    }
    let mut pairs = Vec::new();
    for (ln, ls, lr) in &rows {
        if *ls != Side::Left {
            continue;
        }
        for (rn, rs, rr) in &rows {
            if *rs == Side::Right {
                pairs.push(best_pair(ln, lr, rn, rr, min_sep));
            }
        }
    }
    if pairs.is_empty() {
        return Ok(None);
    }
    Ok(Some(Bilateral {
        scenario_name: scn.name.clone(),
        min_separation_mm: min_sep,
        sides,
        pairs,
    }))
}

/// Feasible entries by cost (ties: id).
fn by_cost(rows: &[EntryRow]) -> Vec<(&EntryRow, f64)> {
    let mut v: Vec<(&EntryRow, f64)> = rows.iter().filter_map(|r| r.cost.map(|c| (r, c))).collect();
    v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.id.cmp(&b.0.id)));
    v
}

fn end(r: &EntryRow, c: f64) -> PairEnd {
    PairEnd {
        id: r.id,
        position: r.position,
        method: r.method.clone().unwrap_or_default(),
        cost: c,
    }
}

/// The least-cost pair of entries `min_sep` apart (exhaustive over all pairs).
pub fn best_pair(
    left_name: &str,
    left: &[EntryRow],
    right_name: &str,
    right: &[EntryRow],
    min_sep: f64,
) -> BilateralPair {
    let (l, r) = (by_cost(left), by_cost(right));
    let mut best: Option<(f64, usize, usize, f64)> = None;
    let mut separated = 0usize;
    for (i, (a, ca)) in l.iter().enumerate() {
        let pa = DVec3::from_array(a.position);
        for (j, (b, cb)) in r.iter().enumerate() {
            let d = pa.distance(DVec3::from_array(b.position));
            if d < min_sep {
                continue;
            }
            separated += 1;
            // Sorted by cost and id: the first separated pair of a smaller total wins.
            let total = ca + cb;
            if best.is_none_or(|(t, ..)| total < t) {
                best = Some((total, i, j, d));
            }
        }
    }
    let unconstrained = match (l.first(), r.first()) {
        (Some(a), Some(b)) => Some(a.1 + b.1),
        _ => None,
    };
    BilateralPair {
        left_target: left_name.to_string(),
        right_target: right_name.to_string(),
        pairs_feasible: l.len() * r.len(),
        pairs_separated: separated,
        best: best.map(|(_, i, j, _)| (end(l[i].0, l[i].1), end(r[j].0, r[j].1))),
        separation_mm: best.map(|b| b.3),
        total_cost: best.map(|b| b.0),
        best_unconstrained_cost: unconstrained,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(id: usize, x: f64, cost: Option<f64>) -> EntryRow {
        results::test_line_row(id, [x, 0.0, 60.0], cost)
    }

    #[test]
    fn best_pair_respects_the_separation_and_minimises_the_total() {
        // The cheapest left (x = −5) and right (x = 5) are 10 mm apart: refused at 20.
        let left = vec![
            row(0, -5.0, Some(1.0)),
            row(1, -30.0, Some(1.5)),
            row(2, -40.0, None),
        ];
        let right = vec![row(0, 5.0, Some(1.1)), row(1, 25.0, Some(1.2))];
        let p = best_pair("l", &left, "r", &right, 20.0);
        assert_eq!(p.pairs_feasible, 4);
        // (−5, 25): 30 mm, 2.2; (−30, 5): 35 mm, 2.6; (−30, 25): 55 mm, 2.7.
        assert_eq!(p.pairs_separated, 3);
        let (a, b) = p.best.clone().unwrap();
        assert_eq!((a.id, b.id), (0, 1));
        assert!((p.total_cost.unwrap() - 2.2).abs() < 1e-12);
        assert!((p.separation_mm.unwrap() - 30.0).abs() < 1e-12);
        assert!((p.best_unconstrained_cost.unwrap() - 2.1).abs() < 1e-12);
        // A direct minimum over the separated pairs agrees for every limit.
        for lim in [0.0, 10.0, 31.0, 36.0, 56.0] {
            let p = best_pair("l", &left, "r", &right, lim);
            let mut want: Option<f64> = None;
            for a in left.iter().filter(|r| r.cost.is_some()) {
                for b in right.iter().filter(|r| r.cost.is_some()) {
                    if (a.position[0] - b.position[0]).abs() >= lim {
                        let t = a.cost.unwrap() + b.cost.unwrap();
                        want = Some(want.map_or(t, |w: f64| w.min(t)));
                    }
                }
            }
            assert_eq!(p.total_cost, want, "limit {lim}");
        }
    }
}
