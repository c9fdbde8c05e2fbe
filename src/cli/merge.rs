//! `needleplan merge`: join shard outputs into the files one run writes.

use anyhow::Result;

use super::common::default_output_dir;
use super::sweep::after_sweep;
use super::MergeArgs;

pub fn run(a: MergeArgs) -> Result<()> {
    use needleplan::sweep::manifest::scenario_of_run;
    let out = match a.out {
        Some(o) => o,
        None => default_output_dir(&scenario_of_run(&a.shards[0])?)?,
    };
    let s = needleplan::sweep::merge(&a.shards, &out)?;
    println!("{}", super::common::summary_text(&s));
    let scn = scenario_of_run(&out)?;
    after_sweep(&scn, &out, !a.no_figures)?;
    eprintln!("merged {} shards into {}", a.shards.len(), out.display());
    Ok(())
}
