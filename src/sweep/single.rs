//! One entry planned on its own, as `needleplan plan` and the Python `plan` do it: the
//! model and world of a scenario, the start heading, and, from a finished sweep of the
//! same scenario, that entry's heading, field and exchanged path (`plan --from`).

use std::path::{Path, PathBuf};

use glam::DVec3;

use super::exchange::{sweep_entry, take_sweep_path, SweepEntry};
use crate::error::{Error, Result};
use crate::planner::{self, PlanOutcome, World};
use crate::scenario::Scenario;
use crate::volume::LabelVolume;

/// What to plan.
#[derive(Clone, Debug, Default)]
pub struct EntryRequest {
    /// Entry point (world mm).
    pub entry: [f64; 3],
    /// Start heading (any length); `None`: the sweep's heading with `sweep`, else toward
    /// the target point.
    pub heading: Option<[f64; 3]>,
    /// A finished sweep of this scenario holding this entry (refused for another).
    pub sweep: Option<PathBuf>,
    /// The map search's cost-to-go field file to read (else the sweep's, when it has one).
    pub cost_to_go: Option<PathBuf>,
    /// Name the entry, heading and sweep in messages as the command line's options
    /// (`--entry`, `--heading`, `--from`).
    pub cli: bool,
}

/// An entry planned by [`plan_entry`], with the world it was planned in.
#[derive(Debug)]
pub struct EntryPlan {
    /// The scenario as given (checked against the sweep's with `sweep`).
    pub given: Scenario,
    /// The scenario its model was loaded with (separate inputs composed).
    pub scn: Scenario,
    pub vol: LabelVolume,
    pub world: World,
    pub entry: DVec3,
    pub heading: DVec3,
    pub outcome: PlanOutcome,
    /// The sweep's entry, with `sweep`.
    pub from_sweep: Option<SweepEntry>,
    /// The map search's own cost before the sweep's path was taken.
    pub own_map_cost: Option<f64>,
    /// The cost of the sweep's path, when it replaced the map search's.
    pub taken: Option<f64>,
    /// Wall seconds for the distance fields and the world (with its field), and for the
    /// plan (with the sweep's path evaluated again).
    pub world_seconds: f64,
    pub plan_seconds: f64,
}

/// The first half of [`plan_entry`]: the scenario checked (against the sweep's with
/// `sweep`), its model loaded and the entry checked to lie in its volume. A caller that
/// writes output can claim its folder between the two halves, so that a bad request
/// writes nothing.
#[derive(Debug)]
pub struct EntryModel {
    given: Scenario,
    scn: Scenario,
    vol: LabelVolume,
    own: Vec<Option<crate::volume::compose::ClassGrid>>,
    from: Option<SweepEntry>,
}

impl EntryModel {
    /// The scenario as given (checked against the sweep's with `sweep`).
    pub fn given(&self) -> &Scenario {
        &self.given
    }
}

/// Checks `req` against `given` and loads its model ([`EntryModel`]). Errors, each in
/// one line: a scenario of several targets, a non-finite entry or one outside the
/// volume, a sweep of another scenario or without this entry.
pub fn load_entry(given: &Scenario, req: &EntryRequest) -> Result<EntryModel> {
    let name = |cli: &'static str, api: &'static str| if req.cli { cli } else { api };
    let (given, from) = match &req.sweep {
        Some(d) => {
            let scn = super::manifest::check_provenance(d, given)?;
            let e = sweep_entry(d, req.entry).map_err(|e| {
                if req.cli {
                    Error::Input(format!("--from: {e}"))
                } else {
                    e
                }
            })?;
            (scn, Some(e))
        }
        None => (given.clone(), None),
    };
    if !given.targets.is_empty() {
        return Err(Error::Input(format!(
            "plan: scenario {:?} has [[targets]]; plan with a scenario of one [target]",
            given.name
        )));
    }
    if req.entry.iter().any(|v| !v.is_finite()) {
        return Err(Error::Input(format!(
            "{} {:?} mm is not finite",
            name("--entry", "entry"),
            req.entry
        )));
    }
    let (scn, vol, own) = given.load_model_grids()?;
    if vol
        .grid
        .nearest_voxel(DVec3::from_array(req.entry))
        .is_none()
    {
        return Err(Error::Input(format!(
            "{} {:?} mm lies outside the volume of scenario {:?}",
            name("--entry", "entry"),
            req.entry,
            scn.name
        )));
    }
    Ok(EntryModel {
        given,
        scn,
        vol,
        own,
        from,
    })
}

/// Plans one entry of `given` by its method (D17's default or the paper's), on the CPU:
/// [`load_entry`], then [`EntryModel::plan`].
pub fn plan_entry(given: &Scenario, req: &EntryRequest) -> Result<EntryPlan> {
    load_entry(given, req)?.plan(req)
}

impl EntryModel {
    /// The second half of [`plan_entry`]: fields, world (with the field file of
    /// `req.cost_to_go` or the sweep's), heading, the plan, and the sweep's path where it
    /// is cheaper. Errors: a zero heading, an entry at the target point, a foreign field
    /// file, a sweep path that no longer evaluates to its cost.
    pub fn plan(self, req: &EntryRequest) -> Result<EntryPlan> {
        let EntryModel {
            given,
            scn,
            vol,
            own,
            from,
        } = self;
        let entry = DVec3::from_array(req.entry);
        let t = std::time::Instant::now();
        let fields = crate::field::compute_fields(&scn, &vol, None)?;
        let mut world = planner::build_world(&scn, &vol, fields, None)?;
        planner::multigrid::attach_own_grids(&mut world, &own, None)?;
        let sweep_field = req
            .sweep
            .as_deref()
            .map(|d| d.join(planner::cost_to_go::FILE_NAME))
            .filter(|f| f.exists());
        if let Some(f) = req.cost_to_go.as_ref().or(sweep_field.as_ref()) {
            world.cost_to_go_file(f)?;
        }
        let heading = match (req.heading, &from) {
            (Some(h), _) => DVec3::from_array(h).try_normalize().ok_or_else(|| {
                Error::Input(format!(
                    "{} must not be the zero vector",
                    if req.cli { "--heading" } else { "heading" }
                ))
            })?,
            (None, Some(se)) => DVec3::from_array(se.row.heading),
            (None, None) => (world.goal_point - entry)
                .try_normalize()
                .ok_or_else(|| Error::Input("the entry coincides with the target point".into()))?,
        };
        let world_seconds = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let eval = planner::multigrid::evaluator(&world)?;
        let mut outcome =
            planner::plan_by_method(&world, &*eval, &[(entry, heading, scn.planner.seed)], 1)?
                .pop()
                .expect("one outcome per entry");
        let own_map_cost = outcome.map.as_ref().map(|m| m.cost);
        let taken = match &from {
            Some(se) => {
                take_sweep_path(&world, &*eval, se, heading, &mut outcome).map_err(|e| {
                    let d = req.sweep.as_deref().unwrap_or(Path::new("?"));
                    if req.cli {
                        Error::Input(format!("--from {}: {e}", d.display()))
                    } else {
                        e
                    }
                })?
            }
            None => None,
        };
        drop(eval);
        let plan_seconds = t.elapsed().as_secs_f64();
        Ok(EntryPlan {
            given,
            scn,
            vol,
            world,
            entry,
            heading,
            outcome,
            from_sweep: from,
            own_map_cost,
            taken,
            world_seconds,
            plan_seconds,
        })
    }
}
