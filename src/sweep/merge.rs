//! `needleplan merge`: shard outputs joined into the files one run writes.

use std::path::{Path, PathBuf};

use super::{manifest, maps::write_maps_from, results, Manifest, Summary};
use crate::error::{Error, Result};
use crate::scenario::Scenario;

/// Joins shard outputs into the files a single run writes. Refuses shards of different
/// scenarios, inputs, seeds or versions; reports missing or duplicate shards by number.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Summary> {
    if dirs.is_empty() {
        return Err(Error::Input("merge: no shard directories given".into()));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let _lock = manifest::DirLock::acquire(out)?;
    let mut manifests = Vec::new();
    let mut unreadable = Vec::new();
    for d in dirs {
        if d.join("manifest.json").exists() {
            manifests.push((d.clone(), Manifest::read(d)?));
        } else {
            unreadable.push(d.display().to_string());
        }
    }
    let Some((d0, m0)) = manifests.first() else {
        return Err(Error::Input(format!(
            "merge: no shard output found (no manifest.json in {})",
            unreadable.join(", ")
        )));
    };
    let n = match m0.shard {
        Some([_, n]) => n,
        None => {
            return Err(Error::Input(format!(
                "merge: {} is not a shard (no --shard in its manifest)",
                d0.display()
            )))
        }
    };
    let mut seen = vec![Vec::new(); n];
    for (d, m) in &manifests {
        if m.fingerprint != m0.fingerprint
            || m.needleplan_version != m0.needleplan_version
            || m.seed != m0.seed
        {
            return Err(Error::Input(format!(
                "merge: {} comes from another scenario, input, seed or version than {}",
                d.display(),
                d0.display()
            )));
        }
        match m.shard {
            Some([k, nn]) if nn == n && k < n => seen[k].push(d.clone()),
            _ => {
                return Err(Error::Input(format!(
                    "merge: {} is not one of {n} shards",
                    d.display()
                )))
            }
        }
    }
    let dup: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, v)| v.len() > 1)
        .map(|(k, _)| k.to_string())
        .collect();
    if !dup.is_empty() {
        return Err(Error::Input(format!(
            "merge: duplicate shards {}",
            dup.join(", ")
        )));
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_empty())
        .map(|(k, _)| k.to_string())
        .collect();
    if !missing.is_empty() {
        let why = if unreadable.is_empty() {
            String::new()
        } else {
            format!(" (no manifest.json in {})", unreadable.join(", "))
        };
        return Err(Error::Input(format!(
            "merge: missing shards {} of {n}{why}; rerun them (sweep --shard K/{n} --resume) and merge again",
            missing.join(", ")
        )));
    }
    let mut lines = Vec::new();
    for (d, m) in &manifests {
        if m.finished_utc.is_none() {
            let k = m.shard.map(|s| s[0]).unwrap_or(0);
            return Err(Error::Input(format!(
                "merge: shard {k} ({}) did not finish; rerun it with --resume",
                d.display()
            )));
        }
        let (l, _) = results::read_journal(&d.join("journal.jsonl"))?;
        if l.len() != m.entries_planned {
            return Err(Error::Input(format!(
                "merge: {} holds {} of its {} entries",
                d.display(),
                l.len(),
                m.entries_planned
            )));
        }
        lines.extend(l);
    }
    let scn = Scenario::from_toml(&m0.scenario, Path::new(&m0.scenario_dir))?;
    let classes: Vec<String> = scn
        .labels
        .obstacles
        .iter()
        .map(|o| o.name.clone())
        .collect();
    // A map sweep's neighbour exchange needs every entry, so the shards left it here
    // (the same stage as a whole run's: the merge equals one run).
    let (model, vol) = if super::exchange::enabled(&scn.planner) {
        let prep = super::prepare_with(&scn, None, &super::Control::default())?;
        let eval = crate::planner::multigrid::evaluator(&prep.world)?;
        if let Some(x) = super::exchange::apply(&prep.world, &*eval, &mut lines)? {
            eprintln!("{x}");
        }
        super::exchange::fill_profiles(&prep.world, &mut lines)?;
        (prep.scn, prep.vol)
    } else {
        scn.load_model()?
    };
    let surface = super::tolerance::SurfaceGraph::new(&model, &vol);
    let (summary, written) = results::write_final(out, lines, &classes, Some(&surface))?;
    write_maps_from(out, &vol, &written.results)?;
    let mut m = m0.clone();
    m.shard = None;
    m.subcommand = Some("merge".into());
    m.entries_planned = m.entries_total;
    m.command_line = std::env::args().collect();
    m.finished_utc = Some(manifest::now_utc());
    m.wall_seconds = None;
    m.write(out)?;
    manifest::write_run_info(out, &manifest::merged_run_info(&manifests)?)?;
    Ok(summary)
}
