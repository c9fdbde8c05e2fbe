//! `needleplan study`: one sweep per point of a grid of scenario keys.

use anyhow::{Context, Result};

use super::common::{out_or_default, scenario_with, set_threads, Overrides};
use super::StudyArgs;

pub fn run(a: StudyArgs) -> Result<()> {
    use needleplan::study;
    set_threads(a.threads)?;
    let scn = scenario_with(
        &a.scenario,
        Overrides::new(None, a.iterations, None, a.seed),
    )?;
    let varies = a
        .vary
        .iter()
        .map(|v| study::Vary::parse(v, &scn))
        .collect::<needleplan::Result<Vec<_>>>()?;
    let out = out_or_default(a.out, &scn, "study")?;
    let opts = study::StudyOptions {
        out: out.clone(),
        shard: a.shard,
        resume: a.resume,
        collect_only: a.collect,
        backend: a.backend,
        group: a.group,
        progress: true,
        command_line: std::env::args().collect(),
    };
    let rep = study::run_study(&scn, &varies, &opts)
        .with_context(|| format!("study of scenario {:?}", scn.name))?;
    eprintln!("compute: {}; {}", rep.compute_device, rep.reuse);
    eprintln!(
        "{} of {} points in this run: {} sweeps planned, {} already finished, {:.2} s",
        rep.points_mine, rep.points_total, rep.sweeps_run, rep.sweeps_skipped, rep.wall_seconds
    );
    for (dir, b) in &rep.bilateral {
        println!("{}:\n{b}", dir.display());
    }
    match &rep.rows {
        Some(rows) => {
            print!("{}", study_table(&varies, rows));
            eprintln!(
                "wrote {} and {}",
                out.join("study.csv").display(),
                out.join("study.png").display()
            );
        }
        None => eprintln!(
            "not every point has finished: study.csv and study.png are written by the run that finishes the last one (run again with --resume)"
        ),
    }
    Ok(())
}

/// The study's rows as a text table (percent of entries feasible).
fn study_table(varies: &[needleplan::study::Vary], rows: &[needleplan::study::StudyRow]) -> String {
    let mut s = String::new();
    let keys: Vec<String> = varies.iter().map(|v| v.key.clone()).collect();
    s.push_str(&format!(
        "{}  {:>7} {:>15} {:>15} {:>15} {:>15} {:>8}\n",
        keys.join("  "),
        "entries",
        "straight",
        "arc",
        "RRT*",
        "any",
        "median c"
    ));
    for r in rows {
        let vals: Vec<String> = r
            .values
            .iter()
            .zip(varies)
            .zip(&keys)
            .map(|(((_, x), v), k)| format!("{:>w$}", v.label(*x), w = k.chars().count()))
            .collect();
        let m = &r.summary;
        let f = |n: usize| {
            format!(
                "{n} ({:.1} %)",
                if m.entries == 0 {
                    0.0
                } else {
                    100.0 * n as f64 / m.entries as f64
                }
            )
        };
        let t = r
            .target
            .as_deref()
            .map(|t| format!(" {t}"))
            .unwrap_or_default();
        s.push_str(&format!(
            "{}  {:>7} {:>15} {:>15} {:>15} {:>15} {:>8}{t}\n",
            vals.join("  "),
            m.entries,
            f(m.feasible_straight),
            f(m.feasible_curve),
            f(m.feasible_rrt),
            f(m.feasible_any),
            m.median_cost
                .map(|c| format!("{c:.4}"))
                .unwrap_or_else(|| "-".into())
        ));
    }
    s
}
