//! Validation of a scenario: every parameter's range and the consistency of the label
//! roles, targets and inputs, each failure one message naming the key.

use super::{MaskSpec, Scenario};
use crate::error::{Error, Result};

fn finite_in(name: &'static str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Error::Param {
            name,
            msg: format!("{v} is outside [{lo}, {hi}]"),
        })
    }
}

impl Scenario {
    /// Checks every parameter's range and the consistency of the label roles.
    pub fn validate(&self) -> Result<()> {
        let c = &self.cost;
        finite_in("needle.kappa_max", self.needle.kappa_max, 1e-6, 10.0)?;
        if self.needle.kappa_max <= 0.0 {
            return Err(Error::Param {
                name: "needle.kappa_max",
                msg: "must be > 0".into(),
            });
        }
        finite_in("cost.a1", c.a1, 0.0, 1e6)?;
        finite_in("cost.a2", c.a2, 0.0, 1e6)?;
        if c.a1 + c.a2 <= 0.0 {
            return Err(Error::Param {
                name: "cost.a1 + cost.a2",
                msg: "the weights must not both be zero".into(),
            });
        }
        finite_in("cost.r_c", c.r_c, 0.0, 1e3)?;
        finite_in("cost.epsilon_d", c.epsilon_d, 0.0, 1e4)?;
        if c.r_c >= c.epsilon_d {
            return Err(Error::Param {
                name: "cost.r_c",
                msg: format!(
                    "r_c = {} must be smaller than epsilon_d = {}",
                    c.r_c, c.epsilon_d
                ),
            });
        }
        finite_in("cost.element_spacing_vox", c.element_spacing_vox, 0.01, 4.0)?;
        let p = &self.planner;
        finite_in("planner.w_d", p.w_d, 0.0, 1.0)?;
        finite_in("planner.w_theta", p.w_theta, 0.0, 1.0)?;
        finite_in("planner.eta", p.eta, 1e-3, 1e4)?;
        finite_in("planner.goal_bias", p.goal_bias, 0.0, 1.0)?;
        finite_in("planner.refine_fraction", p.refine_fraction, 0.0, 100.0)?;
        finite_in("planner.refine_path_bias", p.refine_path_bias, 0.0, 1.0)?;
        finite_in("planner.refine_tube_mm", p.refine_tube_mm, 1e-3, 1e3)?;
        if let Some(l) = p.map_step_mm {
            finite_in("planner.map_step_mm", l, 1e-2, 1e3)?;
        }
        finite_in("planner.map_tolerance", p.map_tolerance, 0.0, 1.0)?;
        finite_in("planner.map_settle_growth", p.map_settle_growth, 1.0, 1e4)?;
        finite_in("planner.map_floor_turning", p.map_floor_turning, 0.0, 1.0)?;
        if p.map_second_look != 0.0 {
            finite_in("planner.map_second_look", p.map_second_look, 1.0, 1e3)?;
        }
        let int_in = |name: &'static str, v: u64, lo: u64, hi: u64| {
            if v < lo || v > hi {
                return Err(Error::Param {
                    name,
                    msg: format!("{v} must be between {lo} and {hi}"),
                });
            }
            Ok(())
        };
        int_in("planner.map_directions", p.map_directions as u64, 1, 256)?;
        int_in("planner.map_levels", u64::from(p.map_levels), 0, 4)?;
        int_in(
            "planner.map_settle_edges",
            p.map_settle_edges,
            1,
            1_000_000_000,
        )?;
        int_in("planner.map_max_edges", p.map_max_edges, 1, 1_000_000_000)?;
        int_in(
            "planner.map_exchange_candidates",
            p.map_exchange_candidates as u64,
            0,
            1024,
        )?;
        if p.iterations == 0 || p.iterations > 10_000_000 {
            return Err(Error::Param {
                name: "planner.iterations",
                msg: format!("{} must be between 1 and 10000000", p.iterations),
            });
        }
        if p.max_iterations == 0 || p.max_iterations > 10_000_000 {
            return Err(Error::Param {
                name: "planner.max_iterations",
                msg: format!("{} must be between 1 and 10000000", p.max_iterations),
            });
        }
        if let Some(g) = p.gamma {
            finite_in("planner.gamma", g, 1e-6, 1e6)?;
        }
        if self.volume.path == "phantom" {
            let r = self.volume.phantom_resolution_mm;
            if r != 1.0 && r != 2.0 {
                return Err(Error::Param {
                    name: "volume.phantom_resolution_mm",
                    msg: format!("{r} is not 1 or 2"),
                });
            }
        }
        self.validate_targets()?;
        self.validate_clinical()?;
        if !self.targets.is_empty() {
            // `[target]` is not used; each of `[[targets]]` was checked as one.
        } else if let Some(sh) = self.target.shell {
            finite_in("target.shell.min_mm", sh.min_mm, 0.0, 1e3)?;
            finite_in("target.shell.max_mm", sh.max_mm, 0.0, 1e3)?;
            if sh.max_mm <= sh.min_mm {
                return Err(Error::Param {
                    name: "target.shell",
                    msg: format!("max_mm = {} must exceed min_mm = {}", sh.max_mm, sh.min_mm),
                });
            }
        }
        let e = &self.entry;
        finite_in("entry.max_sulcal_depth_mm", e.max_sulcal_depth_mm, 0.0, 1e3)?;
        finite_in(
            "entry.cone_half_angle_deg",
            e.cone_half_angle_deg,
            0.0,
            89.0,
        )?;
        if e.stride == 0 {
            return Err(Error::Param {
                name: "entry.stride",
                msg: "must be ≥ 1".into(),
            });
        }
        if e.cone_samples == 0 || e.cone_samples > 64 {
            return Err(Error::Param {
                name: "entry.cone_samples",
                msg: format!("{} must be between 1 and 64", e.cone_samples),
            });
        }
        if self.labels.obstacles.is_empty() {
            return Err(Error::Scenario(
                "labels.obstacles: at least one obstacle class is required".into(),
            ));
        }
        let no_labels = self.volume.path.is_empty();
        let mut masks: Vec<(&str, &MaskSpec)> = Vec::new();
        for (what, m) in [
            ("volume.brain", &self.volume.brain),
            ("target.mask", &self.target.mask),
            ("entry.sulcus_mask", &self.entry.sulcus_mask),
            ("entry.region_mask", &self.entry.region_mask),
            ("entry.no_entry_mask", &self.entry.no_entry_mask),
        ] {
            if let Some(m) = m {
                masks.push((what, m));
            }
        }
        for o in &self.labels.obstacles {
            for m in &o.masks {
                masks.push(("labels.obstacles[].masks", m));
            }
        }
        for (what, m) in masks {
            if let Some(t) = m.threshold {
                if !t.is_finite() {
                    return Err(Error::Scenario(format!(
                        "{what}: threshold {t} is not finite"
                    )));
                }
                if !m.labels.is_empty() {
                    return Err(Error::Scenario(format!(
                        "{what} {}: give labels or a threshold, not both",
                        m.path
                    )));
                }
            }
        }
        if self.uses_phantom() && (self.volume.brain.is_some() || self.volume.grid.is_some()) {
            return Err(Error::Scenario(
                "volume.brain and volume.grid need a label volume file or none, not the phantom"
                    .into(),
            ));
        }
        if no_labels && self.target.mask.is_none() {
            return Err(Error::Scenario(
                "without a label volume (volume.path) the target needs target.mask".into(),
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        for o in &self.labels.obstacles {
            if o.name.is_empty() || (o.labels.is_empty() && o.masks.is_empty()) {
                return Err(Error::Scenario(format!(
                    "labels.obstacles: class {:?} needs a name and at least one label or mask",
                    o.name
                )));
            }
            if no_labels && !o.labels.is_empty() {
                return Err(Error::Scenario(format!(
                    "labels.obstacles: class {:?} names labels but there is no label volume (volume.path)",
                    o.name
                )));
            }
            if !seen.insert(o.name.clone()) {
                return Err(Error::Scenario(format!(
                    "labels.obstacles: class {:?} appears twice",
                    o.name
                )));
            }
            for l in &o.labels {
                if self.labels.outside.contains(l) {
                    return Err(Error::Scenario(format!(
                        "label {l} is both outside and obstacle {:?}",
                        o.name
                    )));
                }
            }
        }
        if self.targets.is_empty()
            && self.target.mask.is_none()
            && self.labels.outside.contains(&self.target.label)
        {
            return Err(Error::Scenario(format!(
                "target label {} is listed as outside",
                self.target.label
            )));
        }
        if self.targets.is_empty()
            && self.target.mask.is_none()
            && self.target.shell.is_none()
            && self.obstacle_labels().contains(&self.target.label)
        {
            return Err(Error::Scenario(format!(
                "target label {} is an obstacle; use target.shell to plan to its neighbourhood",
                self.target.label
            )));
        }
        Ok(())
    }

    /// Checks `[[targets]]` and `targets_min_separation_mm`; each target must be a valid
    /// `[target]` of this scenario.
    fn validate_targets(&self) -> Result<()> {
        if let Some(d) = self.targets_min_separation_mm {
            finite_in("targets_min_separation_mm", d, 0.0, 1e4)?;
            if self.targets.is_empty() {
                return Err(Error::Scenario(
                    "targets_min_separation_mm needs a list of [[targets]]".into(),
                ));
            }
        }
        let mut names = std::collections::BTreeSet::new();
        for t in &self.targets {
            let ok = !t.name.is_empty()
                && t.name != "."
                && t.name != ".."
                && t.name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
            if !ok {
                return Err(Error::Scenario(format!(
                    "targets: name {:?} must be a folder name of letters, digits, '-', '_' and '.'",
                    t.name
                )));
            }
            if !names.insert(t.name.clone()) {
                return Err(Error::Scenario(format!(
                    "targets: name {:?} appears twice",
                    t.name
                )));
            }
            let mut one = self.clone();
            one.targets.clear();
            one.targets_min_separation_mm = None;
            one.target = t.spec();
            one.validate()
                .map_err(|e| Error::Scenario(format!("targets {:?}: {e}", t.name)))?;
        }
        Ok(())
    }
}
