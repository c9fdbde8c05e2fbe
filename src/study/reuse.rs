//! Preparation reused across the sweeps of a study or of several targets: the volume,
//! distance fields and sulcal depth are computed once, and for each next scenario only
//! what its changed keys feed is recomputed.
//!
//! | changed section | recomputed |
//! | --- | --- |
//! | `volume`, `labels` (or the scenario folder) | everything ([`sweep::prepare`]) |
//! | `target` | goal mask, world, entries (fields, sulcal depth kept) |
//! | `entry` | entries |
//! | `needle`, `cost`, `planner` | the world's parameters only (κ_max, r_c, weights…) |
//!
//! r_c and the cost weights change which elements collide and what they cost, not the
//! distance fields; κ_max and the planner's keys change nothing upstream of planning.

use std::time::Instant;

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::planner::{self, World};
use crate::scenario::Scenario;
use crate::sweep::{self, entries, Prepared};

/// How much a [`Reuse::prepare`] call recomputed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Recomputed {
    /// Nothing: the scenario is the one prepared last.
    Nothing,
    /// The world's needle, cost and planner parameters.
    Parameters,
    /// The entry candidates.
    Entries,
    /// Goal mask, world and entries.
    Target,
    /// Volume, fields, world and entries.
    Everything,
}

/// Counts of what was recomputed, for the study's log.
#[derive(Clone, Debug, Default)]
pub struct ReuseStats {
    /// Full preparations (volume, fields…) and their seconds.
    pub full: usize,
    pub full_seconds: f64,
    /// Re-targets, entry recomputations and parameter changes.
    pub target: usize,
    pub entries: usize,
    pub parameters: usize,
    /// Seconds of all partial recomputations together.
    pub partial_seconds: f64,
}

impl std::fmt::Display for ReuseStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "volume and fields prepared {}× ({:.2} s); goal recomputed {}×, entries {}×, parameters only {}× ({:.2} s)",
            self.full, self.full_seconds, self.target, self.entries, self.parameters, self.partial_seconds
        )
    }
}

/// The last preparation and the compute device it runs on.
pub struct Reuse<'g> {
    gpu: Option<&'g GpuContext>,
    prep: Option<Prepared>,
    pub stats: ReuseStats,
}

impl<'g> Reuse<'g> {
    /// Nothing prepared yet; fields will be computed on `gpu` when given.
    pub fn new(gpu: Option<&'g GpuContext>) -> Self {
        Reuse {
            gpu,
            prep: None,
            stats: ReuseStats::default(),
        }
    }

    /// The preparation of `scn` (a single-target scenario), recomputing only what
    /// differs from the last one; returns it and what was recomputed.
    pub fn prepare(&mut self, scn: &Scenario) -> Result<(&Prepared, Recomputed)> {
        let t = Instant::now();
        let level = match &self.prep {
            None => Recomputed::Everything,
            Some(p) => what_changed(&p.scenario, scn),
        };
        let old = self.prep.take();
        let prep = match old {
            Some(p) if level == Recomputed::Nothing => p,
            Some(p) if level != Recomputed::Everything => partial(p, scn, level, self.gpu)?,
            old => {
                // Drop the old volume and fields before computing the new ones.
                drop(old);
                sweep::prepare(scn, self.gpu)?
            }
        };
        let secs = t.elapsed().as_secs_f64();
        match level {
            Recomputed::Nothing => {}
            Recomputed::Everything => {
                self.stats.full += 1;
                self.stats.full_seconds += secs;
            }
            other => {
                match other {
                    Recomputed::Target => self.stats.target += 1,
                    Recomputed::Entries => self.stats.entries += 1,
                    _ => self.stats.parameters += 1,
                }
                self.stats.partial_seconds += secs;
            }
        }
        let prep = self.prep.insert(prep);
        debug_assert!(prep.matches(scn));
        Ok((prep, level))
    }
}

/// The least recomputation that turns a preparation of `old` into one of `new`.
pub fn what_changed(old: &Scenario, new: &Scenario) -> Recomputed {
    if old.volume != new.volume || old.labels != new.labels || old.base_dir != new.base_dir {
        Recomputed::Everything
    } else if old.target != new.target || old.targets != new.targets {
        Recomputed::Target
    } else if old.entry != new.entry {
        Recomputed::Entries
    } else if old.needle != new.needle || old.cost != new.cost || old.planner != new.planner {
        Recomputed::Parameters
    } else {
        Recomputed::Nothing
    }
}

/// Rebuilds the parts of `p` that `level` names for `scn`, keeping the volume, the
/// distance fields and the sulcal depth (moved, never copied).
fn partial(
    p: Prepared,
    scn: &Scenario,
    level: Recomputed,
    gpu: Option<&GpuContext>,
) -> Result<Prepared> {
    if scn.has_separate_inputs() {
        // The roles live on a composed volume (and maybe on own grids): prepare anew.
        drop(p);
        return sweep::prepare(scn, gpu);
    }
    let Prepared {
        scn: _,
        vol,
        sulcal_depth,
        world,
        mut entries,
        mut filters,
        classes,
        fields_seconds,
        scenario: _,
    } = p;
    // The map search's field, kept for a new world of the same fingerprint (D17).
    let old_field = world.built_cost_to_go().map(|c| {
        (
            planner::cost_to_go::CostToGo::fingerprint(&world),
            c.clone(),
        )
    });
    let World {
        fields, free, goal, ..
    } = world;
    let world = if level == Recomputed::Target {
        let goal = planner::target_goal_mask(scn, &vol, gpu)?;
        planner::build_world(scn, &vol, fields, Some(goal))?
    } else {
        // Same labels and target: the free and goal masks stand; the world's
        // parameters and what derives from them (γ, element spacing…) are rebuilt.
        World::new(scn, fields, free, goal)?
    };
    if let Some((fp, ctg)) = old_field {
        if planner::cost_to_go::CostToGo::fingerprint(&world) == fp {
            world.install_cost_to_go(ctg);
        }
    }
    if level >= Recomputed::Entries {
        (entries, filters) = entries::find_entries(scn, &vol, &sulcal_depth, world.goal_centroid)?;
    }
    Ok(Prepared {
        scn: scn.clone(),
        vol,
        sulcal_depth,
        world,
        entries,
        filters,
        classes,
        fields_seconds,
        scenario: scn.clone(),
    })
}
