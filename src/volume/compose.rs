//! Separate inputs, one model (D1, D2): a brain mask, obstacle masks, a label volume
//! and selector masks, each from its own file, composed on the working grid.
//!
//! The working grid is `volume.grid`'s when given, else the brain mask's, else the
//! label volume's. On it, every voxel gets a label made of role flags:
//!
//! | bit | role |
//! | --- | --- |
//! | 0 | brain: in `volume.brain` (else: the label volume's label is not `outside`) |
//! | 1 | no entry: the label volume's label is in `labels.no_entry` |
//! | 2 + i | obstacle class i: in one of its mask files, or its label in the label volume |
//!
//! and the scenario the pipeline runs with has its roles rewritten to these values
//! (`outside` = no brain and no obstacle flag: an obstacle voxel outside the brain mask
//! is not free space either way). A target given as a label of the label volume
//! becomes `target.mask` on that file, so every selector is read the same way.
//!
//! Selector masks (brain, target, no entry, region, sulcus) are read onto the working
//! grid by nearest neighbour at its voxel centres ([`super::resample`]), with a warning
//! when a file's grid does not overlap the working grid. An obstacle class keeps the
//! one grid its files (masks, or the label volume for its labels) share: on the
//! working grid its voxels are flagged as they are; on another grid it is returned as
//! a [`ClassGrid`] whose EDT is computed on that grid ([`crate::planner::multigrid`]),
//! and it is read onto the working grid by nearest neighbour only to select (free
//! space, entry candidates). No resampling moves an obstacle. A class whose files lie
//! on different grids is refused with an error naming it.

use crate::error::{Error, Result};
use crate::scenario::{MaskSpec, ObstacleClass, Scenario};
use crate::volume::resample::{
    coincide, load_onto, nearest_onto, read_mask, warn_if_apart, Select,
};
use crate::volume::{nifti_io, phantom, Grid, LabelVolume, Volume};

/// Flag of the brain role.
pub const BRAIN: u32 = 1;
/// Flag of the no-entry role.
pub const NO_ENTRY: u32 = 2;
/// Flag of obstacle class `i`.
pub fn obstacle_flag(i: usize) -> u32 {
    4 << i
}

/// An obstacle class on its own grid: the grid its voxel centres lie on and its mask.
#[derive(Clone, Debug, PartialEq)]
pub struct ClassGrid {
    pub grid: Grid,
    pub mask: Vec<bool>,
}

/// Composes the inputs of `scn` on its working grid (see the module docs); per class,
/// its own grid when that is not the working grid.
pub fn compose(scn: &Scenario) -> Result<(Scenario, LabelVolume, Vec<Option<ClassGrid>>)> {
    let n_o = scn.labels.obstacles.len();
    if n_o > 8 {
        return Err(Error::Scenario(format!(
            "separate inputs support up to 8 obstacle classes, got {n_o}"
        )));
    }
    let labels: Option<LabelVolume> = if scn.volume.path.is_empty() {
        None
    } else if scn.uses_phantom() {
        Some(phantom::generate(scn.volume.phantom_resolution_mm))
    } else {
        Some(nifti_io::read_labels(&scn.resolve(&scn.volume.path))?)
    };
    if let Some(v) = &labels {
        scn.check_labels(v)?;
    }
    let working: Grid = match (&scn.volume.grid, &scn.volume.brain, &labels) {
        (Some(g), _, _) => nifti_io::read_grid(&scn.resolve(g))?,
        (None, Some(b), _) => nifti_io::read_grid(&scn.resolve(&b.path))?,
        (None, None, Some(v)) => v.grid.clone(),
        (None, None, None) => {
            return Err(Error::Scenario(
                "no working grid: give volume.path, volume.brain or volume.grid".into(),
            ))
        }
    };
    working.validate()?;
    let n = working.len();
    let mut data = vec![0u32; n];
    // Brain.
    let brain = match (&scn.volume.brain, &labels) {
        (Some(b), _) => load_onto(&scn.resolve(&b.path), b, &working, "volume.brain")?,
        (None, Some(v)) => {
            warn_if_apart(
                &v.grid,
                &working,
                "volume.path",
                &scn.resolve(&scn.volume.path),
            );
            let m: Vec<bool> = v
                .data
                .iter()
                .map(|l| !scn.labels.outside.contains(l))
                .collect();
            nearest_onto(&v.grid, &m, &working)
        }
        (None, None) => unreachable!("a working grid needs a brain mask or labels"),
    };
    // No entry (labels of the label volume).
    let no_entry = match &labels {
        Some(v) if !scn.labels.no_entry.is_empty() => {
            nearest_onto(&v.grid, &v.mask_of(&scn.labels.no_entry), &working)
        }
        _ => vec![false; n],
    };
    for i in 0..n {
        data[i] = (u32::from(brain[i]) * BRAIN) | (u32::from(no_entry[i]) * NO_ENTRY);
    }
    // Obstacles: each class on the one grid its files share; on the working grid its
    // voxels are flagged as they are, on another grid it keeps that grid and is read
    // onto the working grid by nearest neighbour only to select (free space, entries).
    let mut own: Vec<Option<ClassGrid>> = Vec::with_capacity(n_o);
    for (c, class) in scn.labels.obstacles.iter().enumerate() {
        let mut grid: Option<Grid> = None;
        let mut mask: Vec<bool> = Vec::new();
        let mut add = |g: &Grid, m: Vec<bool>, from: &str| -> Result<()> {
            match &grid {
                None => {
                    grid = Some(g.clone());
                    mask = m;
                }
                Some(g0) if coincide(g0, g) => {
                    for (a, b) in mask.iter_mut().zip(m) {
                        *a |= b;
                    }
                }
                Some(_) => {
                    return Err(Error::Scenario(format!(
                        "obstacle class {:?}: {from} lies on another grid than the class's other files; a class keeps one grid",
                        class.name
                    )))
                }
            }
            Ok(())
        };
        if !class.labels.is_empty() {
            let v = labels
                .as_ref()
                .expect("validated: labels need a label volume");
            add(&v.grid, v.mask_of(&class.labels), &scn.volume.path)?;
        }
        for m in &class.masks {
            let path = scn.resolve(&m.path);
            let (g, mk) = read_mask(&path, &Select::of(m))?;
            g.validate()
                .map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
            add(&g, mk, &m.path)?;
        }
        let g = grid.expect("validated: a class has labels or masks");
        if !mask.iter().any(|&b| b) {
            eprintln!("warning: obstacle class {:?} has no voxel", class.name);
        }
        let on_working = coincide(&g, &working);
        let flags = if on_working {
            mask.clone()
        } else {
            warn_if_apart(
                &g,
                &working,
                &format!("obstacle class {:?}", class.name),
                &scn.resolve(class.masks.first().map_or(&scn.volume.path, |m| &m.path)),
            );
            nearest_onto(&g, &mask, &working)
        };
        for (d, b) in data.iter_mut().zip(flags) {
            if b {
                *d |= obstacle_flag(c);
            }
        }
        own.push((!on_working).then_some(ClassGrid { grid: g, mask }));
    }
    let all = 1u32 << (2 + n_o);
    let with = |f: u32| (0..all).filter(|v| v & f != 0).collect::<Vec<u32>>();
    let obstacle_bits: u32 = (0..n_o).map(obstacle_flag).sum();
    let mut eff = scn.clone();
    // The roles now refer to the composed volume, which no file holds: name it so, and
    // drop the inputs that are already composed.
    eff.volume.path = "(composed on the working grid)".into();
    eff.volume.brain = None;
    eff.volume.grid = None;
    eff.labels.preset = None;
    eff.labels.outside = (0..all)
        .filter(|v| v & BRAIN == 0 && v & obstacle_bits == 0)
        .collect();
    eff.labels.no_entry = with(NO_ENTRY);
    eff.labels.obstacles = scn
        .labels
        .obstacles
        .iter()
        .enumerate()
        .map(|(c, o)| ObstacleClass {
            name: o.name.clone(),
            labels: with(obstacle_flag(c)),
            masks: Vec::new(),
        })
        .collect();
    if eff.target.mask.is_none() {
        let path = scn.resolve(&scn.volume.path);
        if scn.uses_phantom() {
            return Err(Error::Scenario(
                "the phantom's target label cannot be read onto another grid; give target.mask"
                    .into(),
            ));
        }
        eff.target.mask = Some(MaskSpec {
            path: path.display().to_string(),
            labels: vec![scn.target.label],
            threshold: None,
        });
    }
    Ok((
        eff,
        Volume {
            grid: working,
            data,
        },
        own,
    ))
}

/// Loading a scenario's volumes: the scenario itself is data ([`crate::scenario`]
/// reads no volume); these methods sit here, beside the composition they call.
impl Scenario {
    /// The planning model on the working grid: the scenario the pipeline runs with and
    /// its label volume. For a single label volume that is this scenario and its
    /// volume; with separate inputs, a volume composed on the working grid whose labels
    /// are role flags, and this scenario with its label roles rewritten to them (see
    /// the module docs).
    pub fn load_model(&self) -> Result<(Scenario, LabelVolume)> {
        let (s, v, _) = self.load_model_grids()?;
        Ok((s, v))
    }

    /// [`Scenario::load_model`] and, per obstacle class, its own grid and mask when it
    /// does not lie on the working grid (see [`crate::planner::multigrid`]).
    pub fn load_model_grids(&self) -> Result<(Scenario, LabelVolume, Vec<Option<ClassGrid>>)> {
        if self.has_separate_inputs() {
            compose(self)
        } else {
            let n = self.labels.obstacles.len();
            Ok((self.clone(), self.load_volume()?, vec![None; n]))
        }
    }

    /// Loads (or generates) the label volume and checks the scenario's labels against it.
    pub fn load_volume(&self) -> Result<LabelVolume> {
        let vol = if self.uses_phantom() {
            phantom::generate(self.volume.phantom_resolution_mm)
        } else {
            nifti_io::read_labels(&self.resolve(&self.volume.path))?
        };
        self.check_labels(&vol)?;
        Ok(vol)
    }

    /// Every label the scenario names must occur in the volume.
    pub fn check_labels(&self, vol: &LabelVolume) -> Result<()> {
        let mut present = vec![false; 1 << 16];
        let mut big = std::collections::BTreeSet::new();
        for &v in &vol.data {
            if (v as usize) < present.len() {
                present[v as usize] = true;
            } else {
                big.insert(v);
            }
        }
        let has = |l: u32| {
            if (l as usize) < present.len() {
                present[l as usize]
            } else {
                big.contains(&l)
            }
        };
        let what = if self.uses_phantom() {
            "the built-in phantom".to_string()
        } else {
            self.volume.path.clone()
        };
        if self.targets.is_empty() && self.target.mask.is_none() && !has(self.target.label) {
            return Err(Error::Scenario(format!(
                "target label {} does not occur in {what}",
                self.target.label
            )));
        }
        for t in &self.targets {
            if !has(t.label) {
                return Err(Error::Scenario(format!(
                    "targets {:?}: label {} does not occur in {what}",
                    t.name, t.label
                )));
            }
        }
        for o in &self.labels.obstacles {
            if o.masks.is_empty() && !o.labels.iter().any(|&l| has(l)) {
                return Err(Error::Scenario(format!(
                    "obstacle class {:?}: none of its labels {:?} occurs in {what}",
                    o.name, o.labels
                )));
            }
        }
        Ok(())
    }
}
