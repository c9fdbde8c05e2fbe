//! Scenarios: which volume, what each label means, the target, entry constraints (D7)
//! and every planner parameter with the paper's defaults (D12).
//!
//! A scenario is a TOML file; every key is optional and takes the default of
//! [`Scenario::default`] (the built-in phantom, STN left). Unknown keys are errors.
//! Relative paths resolve from the scenario file's folder.
//!
//! The scenario is data: this module holds its types and parsing; [`defaults`] the
//! paper's values and the label presets, [`validate`] the range and consistency checks
//! with their messages, and [`keys`] the scenario as a table of dotted keys (behind
//! `--vary` and `--print-default`). It reads no volume: loading a scenario's volumes
//! ([`Scenario::load_model`], [`Scenario::load_volume`]) lives in
//! [`crate::volume::compose`], one floor up.

pub mod clinical;
pub mod defaults;
pub mod keys;
pub mod validate;

pub use defaults::LABEL_PRESETS;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A complete planning problem description.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// A short name used in titles and manifests.
    pub name: String,
    /// With `[[targets]]`: the least distance (mm) between a left and a right trajectory
    /// at the cortex for the bilateral summary's best pair (default 20 mm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub targets_min_separation_mm: Option<f64>,
    pub volume: VolumeSpec,
    pub labels: Labels,
    pub target: TargetSpec,
    pub entry: EntrySpec,
    pub needle: Needle,
    pub cost: CostParams,
    pub planner: PlannerParams,
    /// Several targets planned in one run, each with entries from its own hemisphere
    /// (see [`Scenario::target_scenarios`]); when given, `[target]` is not used.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub targets: Vec<NamedTarget>,
    /// Folder that relative paths resolve from (the scenario file's folder).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// Where the label volume and the other inputs come from.
///
/// With `brain` set, the inputs may be separate files, each on its own grid (D1): the
/// brain mask, obstacle masks (`labels.obstacles[].masks`), a target mask
/// (`target.mask`), no-entry and region masks (`entry.*_mask`). They meet in world mm
/// on the *working grid*: `grid`'s when given, else the brain mask's, else the label
/// volume's. Selector masks are read onto it by nearest neighbour
/// ([`crate::volume::resample`]); obstacle masks must lie on it (so that no resampling
/// moves an obstacle).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "VolumeToml")]
pub struct VolumeSpec {
    /// A NIfTI label volume; `"phantom"` (the default) selects the built-in phantom;
    /// empty (the default when `brain` is given) means none.
    #[serde(skip_serializing_if = "String::is_empty")]
    pub path: String,
    /// Voxel size of the built-in phantom in mm (1 or 2).
    pub phantom_resolution_mm: f64,
    /// Optional T1 image on the same grid, used as figure background.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t1: Option<String>,
    /// Optional brain (free-space) mask; replaces "not `labels.outside`".
    #[serde(skip_serializing_if = "Option::is_none")]
    pub brain: Option<MaskSpec>,
    /// Optional NIfTI file whose grid is the working grid.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grid: Option<String>,
}

/// `[volume]` as written: `path` defaults to the phantom only without a brain mask.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VolumeToml {
    path: Option<String>,
    phantom_resolution_mm: Option<f64>,
    t1: Option<String>,
    brain: Option<MaskSpec>,
    grid: Option<String>,
}

impl TryFrom<VolumeToml> for VolumeSpec {
    type Error = String;

    fn try_from(t: VolumeToml) -> std::result::Result<Self, String> {
        let d = VolumeSpec::default();
        let path = match (t.path, &t.brain) {
            (Some(p), _) => p,
            (None, Some(_)) => String::new(),
            (None, None) => d.path,
        };
        if path.is_empty() && t.brain.is_none() {
            return Err("volume: an empty path needs a brain mask (volume.brain)".into());
        }
        Ok(VolumeSpec {
            path,
            phantom_resolution_mm: t.phantom_resolution_mm.unwrap_or(d.phantom_resolution_mm),
            t1: t.t1,
            brain: t.brain,
            grid: t.grid,
        })
    }
}

/// One obstacle class: a name, the labels of the label volume and the mask files that
/// belong to it (their union is the class).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleClass {
    pub name: String,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub labels: Vec<u32>,
    /// Separate mask files of this class (on the working grid).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub masks: Vec<MaskSpec>,
}

/// The role of each label value.
///
/// `preset` names a set of roles ([`LABEL_PRESETS`]); each of `outside`, `obstacles`
/// and `no_entry` given beside it replaces the preset's list. Without a preset the
/// roles start from `"mni-dbs"` (the labels of `mni-dbs/README.md` and the phantom).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LabelsToml")]
pub struct Labels {
    /// The preset the roles started from, when one was named.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Labels outside the brain (outside the search space).
    pub outside: Vec<u32>,
    /// Obstacle classes, in order; each gets its own distance field and f_D term.
    pub obstacles: Vec<ObstacleClass>,
    /// Labels that are inside the brain but may not be entry points (e.g. sulcal CSF).
    pub no_entry: Vec<u32>,
}

/// `[labels]` as written in a scenario file: a preset and the lists that override it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LabelsToml {
    preset: Option<String>,
    outside: Option<Vec<u32>>,
    obstacles: Option<Vec<ObstacleClass>>,
    no_entry: Option<Vec<u32>>,
}

impl TryFrom<LabelsToml> for Labels {
    type Error = String;

    fn try_from(t: LabelsToml) -> std::result::Result<Self, String> {
        let mut l = match &t.preset {
            Some(name) => Labels::preset(name).ok_or_else(|| {
                let known: Vec<&str> = LABEL_PRESETS.iter().map(|p| p.0).collect();
                format!(
                    "labels.preset: unknown preset {name:?} (known: {})",
                    known.join(", ")
                )
            })?,
            None => Labels::default(),
        };
        if let Some(v) = t.outside {
            l.outside = v;
        }
        if let Some(v) = t.obstacles {
            l.obstacles = v;
        }
        if let Some(v) = t.no_entry {
            l.no_entry = v;
        }
        Ok(l)
    }
}

/// Which side of the midline (x = 0, world mm).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Left,
    Right,
    Any,
}

impl Side {
    /// True when world x lies on this side (x < 0 is left in RAS+).
    pub fn contains_x(self, x: f64) -> bool {
        match self {
            Side::Left => x < 0.0,
            Side::Right => x > 0.0,
            Side::Any => true,
        }
    }
}

/// A shell target: free voxels within `min_mm..=max_mm` of the target label.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shell {
    pub min_mm: f64,
    pub max_mm: f64,
}

/// The goal region Q_goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TargetSpec {
    /// The target label (4 = STN, 5 = fornix in the shipped volumes).
    pub label: u32,
    /// Which hemisphere's part of the label is the target.
    pub side: Side,
    /// When set, the goal is a shell around the label, not the label itself.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shell: Option<Shell>,
    /// A target mask file (binary, labels, or a probabilistic map with a threshold)
    /// used instead of `label`; read onto the working grid by nearest neighbour.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mask: Option<MaskSpec>,
    /// A target point (world mm, RAS): the goal instead of the label, which then only
    /// measures `in_target_mm` ([`clinical`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point: Option<[f64; 3]>,
    /// A target point in AC-PC coordinates (mm), from `acpc` or `acpc_markups`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point_acpc: Option<[f64; 3]>,
    /// How far (mm) the tip may end from the target point (default 1.0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tolerance_mm: Option<f64>,
    /// The AC-PC fiducials (world mm, RAS).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub acpc: Option<clinical::AcpcFiducials>,
    /// A 3D Slicer markups file with control points labelled AC, PC and MS (or IH).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub acpc_markups: Option<String>,
    /// The origin of the AC-PC frame (default the mid-commissural point).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub acpc_origin: Option<clinical::AcpcOrigin>,
    /// The last `final_straight_mm` of every path are one straight segment ending at
    /// the tip (0: no such constraint).
    #[serde(skip_serializing_if = "clinical::is_zero")]
    pub final_straight_mm: f64,
    /// The cone the final heading must lie in.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub approach: Option<clinical::Approach>,
}

/// One of several targets (`[[targets]]`): a name (its output folder) and the goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedTarget {
    /// Folder name of this target's results: letters, digits, `-`, `_`, `.`.
    pub name: String,
    pub label: u32,
    pub side: Side,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shell: Option<Shell>,
}

impl NamedTarget {
    /// The goal as a `[target]` section.
    pub fn spec(&self) -> TargetSpec {
        TargetSpec {
            label: self.label,
            side: self.side,
            shell: self.shell,
            ..TargetSpec::default()
        }
    }
}

/// Default least separation (mm) of a bilateral pair at the cortex.
pub const DEFAULT_TARGETS_MIN_SEPARATION_MM: f64 = 20.0;

/// Entry hemisphere rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hemisphere {
    /// The side of the target (midline not crossed); for `side = "any"` both sides.
    Target,
    Left,
    Right,
    Both,
}

/// How each entry's initial heading is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HeadingMode {
    /// The inward surface normal (D7 default).
    Normal,
    /// Straight toward the target centroid.
    Target,
    /// A cone of headings around the inward normal; the best result is kept.
    Cone,
}

/// A mask from another NIfTI file, on any grid (selector masks are read onto the
/// working grid by nearest neighbour).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaskSpec {
    pub path: String,
    /// Label values that count as "in the mask" (empty: any non-zero value).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub labels: Vec<u32>,
    /// For a probabilistic map: values ≥ this count as in the mask.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f64>,
}

/// Entry-point constraints (D7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EntrySpec {
    pub hemisphere: Hemisphere,
    /// Hairline: entries must lie posterior to this coronal plane (world y, mm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hairline_y_mm: Option<f64>,
    /// Optional posterior limit (world y, mm): entries must lie anterior to it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub posterior_y_mm: Option<f64>,
    /// Optional lower limit (world z, mm): entries must lie above it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_z_mm: Option<f64>,
    /// Entries deeper than this below the brain's closed outer hull are in a sulcus.
    pub max_sulcal_depth_mm: f64,
    /// Optional sulcus mask: entries on these labels are removed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sulcus_mask: Option<MaskSpec>,
    /// Optional region mask: only entries on these labels are kept.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub region_mask: Option<MaskSpec>,
    /// Optional no-entry mask: entries on it are removed (as `labels.no_entry`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_entry_mask: Option<MaskSpec>,
    pub heading: HeadingMode,
    /// Half-angle of the heading cone (degrees), for `heading = "cone"`.
    pub cone_half_angle_deg: f64,
    /// Number of headings on the cone (plus the axis), for `heading = "cone"`.
    pub cone_samples: usize,
    /// Keep every n-th candidate (1 = all), to thin very dense entry sets.
    pub stride: usize,
}

/// The needle's physical limit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Needle {
    /// Maximum curvature κ_max = 1 / r_min (1/mm).
    pub kappa_max: f64,
}

/// Cost function parameters (eq. 1–3, D5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostParams {
    /// Weight of the length term f_L.
    pub a1: f64,
    /// Weight of the distance term f_D.
    pub a2: f64,
    /// Distance (mm) beyond which obstacles do not affect the cost.
    pub epsilon_d: f64,
    /// Minimum admissible distance (mm) to any obstacle.
    pub r_c: f64,
    /// Element spacing along an edge, in units of the smallest voxel spacing.
    pub element_spacing_vox: f64,
    /// How clearance is decided (D2): `"exact"` (the default: collisions, reported
    /// distances and f_D from the exact distance to obstacle voxel centres) or
    /// `"bound"` (the trilinear lower bound only, the fast approximate baseline).
    pub clearance: Clearance,
}

/// The clearance model of [`CostParams::clearance`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Clearance {
    /// Exact decisions and numbers for the obstacle-voxel-centre model (D2).
    #[default]
    Exact,
    /// The conservative trilinear bound alone: safe, but rejects some feasible paths,
    /// and reports interpolated distances (a baseline, not exact).
    Bound,
}

impl Clearance {
    /// The scenario / CLI spelling.
    pub fn name(self) -> &'static str {
        match self {
            Clearance::Exact => "exact",
            Clearance::Bound => "bound",
        }
    }

    /// Parses `exact` or `bound`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "exact" => Some(Clearance::Exact),
            "bound" => Some(Clearance::Bound),
            _ => None,
        }
    }
}

/// Which search plans each entry ([`PlannerParams::method`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlanMethod {
    /// LinearPath, CurvePath and the map search (D17); RRT* only where the map search
    /// ran out of budget without a path.
    #[default]
    Map,
    /// The paper's Alg. 1: LinearPath, CurvePath and RRT* per entry (D14 budget).
    Paper,
}

impl PlanMethod {
    /// The scenario / CLI spelling.
    pub fn name(self) -> &'static str {
        match self {
            PlanMethod::Map => "map",
            PlanMethod::Paper => "paper",
        }
    }

    /// Parses `map` or `paper`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "map" => Some(PlanMethod::Map),
            "paper" => Some(PlanMethod::Paper),
            _ => None,
        }
    }
}

/// Planner parameters: RRT* (Alg. 1, eq. 5, D6) and the map search (D17).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerParams {
    /// Weight of the position term in eq. (5).
    pub w_d: f64,
    /// Weight of the orientation term in eq. (5).
    pub w_theta: f64,
    /// Steering step (arc length, mm).
    pub eta: f64,
    /// Number of RRT* iterations N: the anytime budget of an entry that has a solution
    /// (D14; the paper's N).
    pub iterations: usize,
    /// Largest number of RRT* iterations of an entry (D14): one without a solution
    /// after N iterations continues up to this many. `max_iterations = iterations`
    /// gives the paper's fixed budget; a value below `iterations` counts as `iterations`.
    pub max_iterations: usize,
    /// Length of the refinement phase (D14) as a fraction of N: an entry with a
    /// solution runs `refine_fraction · N` more iterations, counted from N or from its
    /// first solution, whichever is later (0: none).
    pub refine_fraction: f64,
    /// Probability that a refinement iteration samples around the best path instead
    /// of the whole free space.
    pub refine_path_bias: f64,
    /// Radius (mm) of the tube around the best path that refinement samples from.
    pub refine_tube_mm: f64,
    /// Probability of sampling inside the goal region instead of free space.
    pub goal_bias: f64,
    /// RRT* near-radius constant γ (mm); computed from the free-space volume when absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
    /// Global seed; each entry's seed derives from it and the entry's position (mm).
    pub seed: u64,
    /// `"map"` (the default, D17) or `"paper"` (Alg. 1 per entry).
    pub method: PlanMethod,
    /// Map search: primitive arc length ℓ (mm) at the first level; η when absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_step_mm: Option<f64>,
    /// Map search: bending directions at the first level.
    pub map_directions: usize,
    /// Map search: finer levels after the first (each halves ℓ, doubles the
    /// directions and the heading and position resolution).
    pub map_levels: u32,
    /// Map search: relative tolerance δ of its two settling rules.
    pub map_tolerance: f64,
    /// Map search: edges without a fall of the best cost by more than δ after which an
    /// entry with a path stops (grown by (best / estimate)², see `map_settle_growth`).
    pub map_settle_edges: u64,
    /// Map search: largest growth factor of the settling window.
    pub map_settle_growth: f64,
    /// Map search: the share (0 to 1) of the pose estimate's turning term in the floor
    /// that *settled* compares the best cost with (0: the field alone).
    pub map_floor_turning: f64,
    /// Map search: most edges evaluated for one entry (its time cap).
    pub map_max_edges: u64,
    /// Map search: candidates per entry and round of the neighbour exchange
    /// (`planner::exchange`); 0 turns the exchange off.
    pub map_exchange_candidates: usize,
    /// Map search: after the exchange, an entry whose best cost is more than this many
    /// times the cheapest of its neighbours' is searched twice more, with two greedier
    /// orders (the *second look*, `planner::map::search_second_look`; default 1.75); 0
    /// turns it off, and with it the search again of an entry the estimate fooled
    /// (`sweep::exchange`).
    pub map_second_look: f64,
    /// Map search: at the end of a sweep, each path's last turn is tried at 1.25–2×
    /// its primitive's length (`planner::refine`; default true).
    pub map_refine: bool,
}

impl Scenario {
    /// Parses a scenario from TOML text; `base_dir` anchors relative paths.
    pub fn from_toml(text: &str, base_dir: &Path) -> Result<Self> {
        let mut s: Scenario =
            toml::from_str(text).map_err(|e| Error::Scenario(one_line(&e.to_string())))?;
        s.base_dir = base_dir.to_path_buf();
        s.validate()?;
        Ok(s)
    }

    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let base = path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        Self::from_toml(&text, &base).map_err(|e| match e {
            Error::Scenario(m) => Error::Scenario(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// The single-target scenarios of a scenario: for `[[targets]]`, one per target
    /// (named `<name>/<target>`, its `[target]` that target, every other key shared);
    /// otherwise the scenario itself, with no target name.
    pub fn target_scenarios(&self) -> Vec<(Option<String>, Scenario)> {
        if self.targets.is_empty() {
            return vec![(None, self.clone())];
        }
        self.targets
            .iter()
            .map(|t| {
                let mut one = self.clone();
                one.targets.clear();
                one.targets_min_separation_mm = None;
                one.target = t.spec();
                one.name = format!("{}/{}", self.name, t.name);
                (Some(t.name.clone()), one)
            })
            .collect()
    }

    /// All obstacle labels of all classes.
    pub fn obstacle_labels(&self) -> Vec<u32> {
        self.labels
            .obstacles
            .iter()
            .flat_map(|o| o.labels.iter().copied())
            .collect()
    }

    /// Resolves a path from the scenario against its folder.
    pub fn resolve(&self, p: &str) -> PathBuf {
        let pb = PathBuf::from(p);
        if pb.is_absolute() {
            pb
        } else {
            self.base_dir.join(pb)
        }
    }

    /// True when the scenario uses the built-in phantom.
    pub fn uses_phantom(&self) -> bool {
        self.volume.path == "phantom"
    }

    /// True when the scenario uses separate input files (a brain mask or obstacle
    /// masks) that [`Scenario::load_model`] composes onto a working grid.
    pub fn has_separate_inputs(&self) -> bool {
        self.volume.brain.is_some()
            || self.volume.grid.is_some()
            || self.labels.obstacles.iter().any(|o| !o.masks.is_empty())
    }
}

/// Folds a multi-line message (toml's errors quote the source) into one line.
fn one_line(s: &str) -> String {
    let parts: Vec<&str> = s
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.chars().all(|c| c == '|' || c == '^' || c == ' '))
        .collect();
    parts.join(" ")
}

#[cfg(test)]
mod tests;
