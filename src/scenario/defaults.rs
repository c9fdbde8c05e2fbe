//! The paper's defaults (D12: Hong et al.'s κ_max, ε_d, r_c, weights, η, N, a1, a2) for
//! every scenario key, the built-in default scenario (the phantom, STN left) and the
//! label presets `labels.preset` accepts.

use std::path::PathBuf;

use super::*;

/// The label presets `labels.preset` accepts, with what each maps.
pub const LABEL_PRESETS: [(&str, &str); 2] = [
    (
        "mni-dbs",
        "the mni-dbs atlas and the phantom: outside 0, vessels 3, ventricles 2, no entry 6 (CSF)",
    ),
    (
        "freesurfer-aseg",
        "FreeSurfer aseg: outside 0, ventricles 4 5 14 15 43 44 72, no entry 24 (CSF)",
    ),
];

impl Labels {
    /// The roles of a named preset ([`LABEL_PRESETS`]), or `None` for an unknown name.
    pub fn preset(name: &str) -> Option<Labels> {
        let class = |name: &str, labels: &[u32]| ObstacleClass {
            name: name.into(),
            labels: labels.to_vec(),
            masks: Vec::new(),
        };
        let (outside, obstacles, no_entry) = match name {
            "mni-dbs" => (
                vec![0],
                vec![class("vessels", &[3]), class("ventricles", &[2])],
                vec![6],
            ),
            // FreeSurfer's aseg (FreeSurferColorLUT): 4/43 left/right lateral
            // ventricle, 5/44 inferior lateral ventricle, 14 third, 15 fourth, 72 fifth
            // ventricle; 24 CSF. aseg has no usable vessel segmentation: add vessels
            // as a class of your own (a label here or a mask file).
            "freesurfer-aseg" => (
                vec![0],
                vec![class("ventricles", &[4, 5, 14, 15, 43, 44, 72])],
                vec![24],
            ),
            _ => return None,
        };
        Some(Labels {
            preset: Some(name.into()),
            outside,
            obstacles,
            no_entry,
        })
    }
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            name: "phantom-stn-left".into(),
            volume: VolumeSpec::default(),
            labels: Labels::default(),
            target: TargetSpec::default(),
            entry: EntrySpec::default(),
            needle: Needle::default(),
            cost: CostParams::default(),
            planner: PlannerParams::default(),
            targets: Vec::new(),
            targets_min_separation_mm: None,
            base_dir: PathBuf::from("."),
        }
    }
}

impl Default for VolumeSpec {
    fn default() -> Self {
        VolumeSpec {
            path: "phantom".into(),
            phantom_resolution_mm: 2.0,
            t1: None,
            brain: None,
            grid: None,
        }
    }
}

impl Default for Labels {
    /// The `"mni-dbs"` roles, with no preset named (what a file without `[labels]` means).
    fn default() -> Self {
        Labels {
            preset: None,
            ..Labels::preset("mni-dbs").expect("the mni-dbs preset exists")
        }
    }
}

impl Default for TargetSpec {
    fn default() -> Self {
        TargetSpec {
            label: 4,
            side: Side::Left,
            shell: None,
            mask: None,
            point: None,
            point_acpc: None,
            tolerance_mm: None,
            acpc: None,
            acpc_markups: None,
            acpc_origin: None,
            final_straight_mm: 0.0,
            approach: None,
        }
    }
}

impl Default for EntrySpec {
    fn default() -> Self {
        EntrySpec {
            hemisphere: Hemisphere::Target,
            hairline_y_mm: Some(40.0),
            posterior_y_mm: Some(-50.0),
            min_z_mm: Some(10.0),
            max_sulcal_depth_mm: 3.0,
            sulcus_mask: None,
            region_mask: None,
            no_entry_mask: None,
            heading: HeadingMode::Normal,
            cone_half_angle_deg: 10.0,
            cone_samples: 6,
            stride: 1,
        }
    }
}

impl Default for Needle {
    fn default() -> Self {
        Needle { kappa_max: 0.025 }
    }
}

impl Default for CostParams {
    fn default() -> Self {
        CostParams {
            a1: 0.1,
            a2: 0.9,
            epsilon_d: 20.0,
            r_c: 2.0,
            element_spacing_vox: 0.5,
            clearance: Clearance::Exact,
        }
    }
}

impl Default for PlannerParams {
    fn default() -> Self {
        PlannerParams {
            w_d: 0.9,
            w_theta: 0.1,
            eta: 8.0,
            iterations: 1000,
            max_iterations: 10000,
            refine_fraction: 0.5,
            refine_path_bias: 0.9,
            refine_tube_mm: 2.0,
            goal_bias: 0.05,
            gamma: None,
            seed: 0,
            method: PlanMethod::Map,
            map_step_mm: None,
            map_directions: 8,
            map_levels: 2,
            map_tolerance: 0.01,
            map_settle_edges: 300,
            map_settle_growth: 8.0,
            map_floor_turning: 0.5,
            map_max_edges: 6_000,
            map_exchange_candidates: 16,
            map_second_look: 1.75,
            map_refine: true,
        }
    }
}
