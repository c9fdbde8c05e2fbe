//! "Using your own data" (README, issue 17): separate NIfTI masks built from
//! `../shared/data/mni-dbs` in a temporary folder (never in the project) — a brain
//! mask, one mask per obstacle class, a probabilistic STN map, a CSF no-entry mask —
//! and a FreeSurfer-aseg-like label volume with the `freesurfer-aseg` preset. Both give
//! exactly the single-label sweep's results; `score` then scores two straight
//! trajectories with clearances equal to brute force. Selector masks on a grid that
//! misses the working grid are warned about.

mod cli_common;
mod common;

use std::path::Path;

use glam::DVec3;
use needleplan::geometry::Arc;
use needleplan::score::{self, input, CoordinateSystem};
use needleplan::volume::{nifti_io, FloatVolume, LabelVolume, Volume};
use needleplan::Scenario;

use cli_common::run_in;

/// The README's worked example: writes the separate masks of `labels` into `dir`.
fn write_masks(dir: &Path, labels: &LabelVolume) {
    let g = &labels.grid;
    let mask = |f: &dyn Fn(u32) -> bool| LabelVolume {
        grid: g.clone(),
        data: labels.data.iter().map(|&l| u32::from(f(l))).collect(),
    };
    nifti_io::write_labels(&dir.join("brain.nii.gz"), &mask(&|l| l != 0)).unwrap();
    nifti_io::write_labels(&dir.join("vessels.nii.gz"), &mask(&|l| l == 3)).unwrap();
    nifti_io::write_labels(&dir.join("ventricles.nii.gz"), &mask(&|l| l == 2)).unwrap();
    nifti_io::write_labels(&dir.join("csf.nii.gz"), &mask(&|l| l == 6)).unwrap();
    // A probabilistic STN map: 0.8 inside, 0.3 on the 6-neighbours, 0 elsewhere.
    let mut p = vec![0f32; g.len()];
    for i in 0..g.len() {
        if labels.data[i] == 4 {
            let [x, y, z] = g.ijk(i);
            for (dx, dy, dz) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                for s in [-1i64, 1] {
                    let (a, b, c) = (x as i64 + s * dx, y as i64 + s * dy, z as i64 + s * dz);
                    let j = g.index(a as usize, b as usize, c as usize);
                    if labels.data[j] != 4 {
                        p[j] = 0.3;
                    }
                }
            }
            p[i] = 0.8;
        }
    }
    let fv = FloatVolume {
        grid: g.clone(),
        data: p,
    };
    nifti_io::write_float(&dir.join("stn_prob.nii.gz"), &fv, "STN probability").unwrap();
    // An aseg-like volume: cortex 3/42, lateral ventricles 4/43, VentralDC 28/60 (where
    // the STN lies), CSF 24; vessels and fornix become white matter 2/41.
    let aseg: Vec<u32> = (0..g.len())
        .map(|i| {
            let left = g.world(g.ijk(i)).x < 0.0;
            let side = |l: u32, r: u32| if left { l } else { r };
            match labels.data[i] {
                0 => 0,
                1 => side(3, 42),
                2 => side(4, 43),
                3 | 5 => side(2, 41),
                4 => side(28, 60),
                6 => 24,
                other => panic!("unexpected label {other}"),
            }
        })
        .collect();
    nifti_io::write_labels(
        &dir.join("aseg.nii.gz"),
        &Volume {
            grid: g.clone(),
            data: aseg,
        },
    )
    .unwrap();
}

fn scenario_texts(mni: &Path) -> [(String, String); 3] {
    let sulcus = mni.join("aux_cortex_gyral_sulcal_2mm.nii.gz");
    let single = format!(
        "name = \"stn\"\n[volume]\npath = \"{}\"\n[target]\nlabel = 4\nside = \"left\"\n[entry]\nsulcus_mask = {{ path = \"{}\", labels = [2] }}\n",
        mni.join("dbs_labels_2mm.nii.gz").display(),
        sulcus.display()
    );
    let separate = format!(
        r#"name = "stn"
[volume]
brain = {{ path = "brain.nii.gz" }}

[labels]
obstacles = [
  {{ name = "vessels", masks = [{{ path = "vessels.nii.gz" }}] }},
  {{ name = "ventricles", masks = [{{ path = "ventricles.nii.gz" }}] }},
]

[target]
mask = {{ path = "stn_prob.nii.gz", threshold = 0.5 }}
side = "left"

[entry]
no_entry_mask = {{ path = "csf.nii.gz" }}
sulcus_mask = {{ path = "{}", labels = [2] }}
"#,
        sulcus.display()
    );
    let aseg = format!(
        r#"name = "stn"
[volume]
path = "aseg.nii.gz"

[labels]
preset = "freesurfer-aseg"
obstacles = [
  {{ name = "vessels", masks = [{{ path = "vessels.nii.gz" }}] }},
  {{ name = "ventricles", labels = [4, 5, 14, 15, 43, 44, 72] }},
]

[target]
mask = {{ path = "stn_prob.nii.gz", threshold = 0.5 }}
side = "left"

[entry]
sulcus_mask = {{ path = "{}", labels = [2] }}
"#,
        sulcus.display()
    );
    [
        ("single.toml".into(), single),
        ("own.toml".into(), separate),
        ("aseg.toml".into(), aseg),
    ]
}

fn sweep(dir: &Path, scn: &str, out: &str) -> String {
    let o = run_in(
        dir,
        &[
            "sweep",
            "-s",
            scn,
            "--backend",
            "cpu",
            "--iterations",
            "150",
            "--no-figures",
            "--out",
            out,
        ],
        &[],
    );
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{scn}: {err}");
    assert!(!err.contains("does not overlap"), "{scn}: {err}");
    std::fs::read_to_string(dir.join(out).join("results.csv")).unwrap()
}

#[test]
fn separate_masks_and_the_aseg_preset_sweep_like_the_label_volume_and_score() {
    let Some(mni) = common::mni_dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let labels = nifti_io::read_labels(&mni.join("dbs_labels_2mm.nii.gz")).unwrap();
    write_masks(d, &labels);
    for (name, text) in scenario_texts(&mni) {
        std::fs::write(d.join(name), text).unwrap();
    }
    let single = sweep(d, "single.toml", "out_single");
    let own = sweep(d, "own.toml", "out_own");
    let aseg = sweep(d, "aseg.toml", "out_aseg");
    assert!(
        single.lines().count() > 1000,
        "the 2 mm STN case has >1000 entries"
    );
    assert_eq!(own, single, "separate masks = the single label volume");
    assert_eq!(
        aseg, single,
        "the aseg preset + masks = the single label volume"
    );

    // Score two straight trajectories on the separate masks.
    std::fs::write(
        d.join("two.csv"),
        "name,entry_x,entry_y,entry_z,target_x,target_y,target_z\n\
         frontal,-30,10,60,-11.1,-12.7,-7.6\nparietal,-35,-30,60,-11.1,-12.7,-7.6\n",
    )
    .unwrap();
    let o = run_in(
        d,
        &[
            "score", "-s", "own.toml", "--paths", "two.csv", "--out", "scored",
        ],
        &[],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("scored/scores.json")).unwrap())
            .unwrap();
    let trajs = input::read_trajectories(&d.join("two.csv"), CoordinateSystem::Ras).unwrap();
    for (c, (class, label)) in [("vessels", 3u32), ("ventricles", 2)]
        .into_iter()
        .enumerate()
    {
        let sites: Vec<DVec3> = (0..labels.grid.len())
            .filter(|&i| labels.data[i] == label)
            .map(|i| labels.grid.world(labels.grid.ijk(i)))
            .collect();
        for (k, t) in trajs.iter().enumerate() {
            let seg = Arc::line(t.points[0], t.points[1]);
            let brute = sites
                .iter()
                .map(|&q| score::clearance::closest_on_arc(&seg, q).1)
                .fold(f64::INFINITY, f64::min);
            let got = doc["trajectories"][k]["given"]["clearance"][class]["min_mm"]
                .as_f64()
                .unwrap();
            assert!(
                (got - brute).abs() < 1e-9,
                "{} {class}: {got} vs {brute}",
                t.name
            );
            let _ = c;
        }
    }
    assert!(d.join("scored/needleplan_paths.mrk.json").exists());
}

#[test]
fn a_selector_mask_that_misses_the_working_grid_is_warned_about() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let ph = needleplan::volume::phantom::generate(2.0);
    nifti_io::write_labels(&d.join("ph.nii.gz"), &ph).unwrap();
    // A region mask 500 mm away: nothing is selected, and stderr says why.
    let mut far = ph.clone();
    far.grid.world_from_voxel.w_axis.x += 500.0;
    nifti_io::write_labels(&d.join("far.nii.gz"), &far).unwrap();
    std::fs::write(
        d.join("s.toml"),
        "[volume]\npath = \"ph.nii.gz\"\n[entry]\nregion_mask = { path = \"far.nii.gz\" }\n",
    )
    .unwrap();
    let o = run_in(
        d,
        &[
            "sweep",
            "-s",
            "s.toml",
            "--backend",
            "cpu",
            "--no-figures",
            "--out",
            "o",
        ],
        &[],
    );
    let err = cli_common::expect_error(&o, &["no entry candidates"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("warning: entry.region_mask")
            && stderr.contains("does not overlap the working grid"),
        "{err}\n{stderr}"
    );
}

#[test]
fn a_class_whose_files_lie_on_different_grids_is_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let ph = needleplan::volume::phantom::generate(2.0);
    nifti_io::write_labels(&d.join("ph.nii.gz"), &ph).unwrap();
    let mut shifted = ph.clone();
    shifted.grid.world_from_voxel.w_axis.y += 1.0;
    nifti_io::write_labels(&d.join("v.nii.gz"), &shifted.map(|l| u32::from(l == 3))).unwrap();
    // Labels of the label volume and a mask on another grid in one class: refused.
    let text = "[volume]\npath = \"ph.nii.gz\"\n[labels]\nobstacles = [{ name = \"vessels\", labels = [3], masks = [{ path = \"v.nii.gz\" }] }, { name = \"ventricles\", labels = [2] }]\n";
    let s = Scenario::from_toml(text, d).unwrap();
    let m = s.load_model().unwrap_err().to_string();
    assert!(m.contains("\"vessels\"") && m.contains("one grid"), "{m}");
    // The mask alone is a class on its own grid.
    let text = "[volume]\npath = \"ph.nii.gz\"\n[labels]\nobstacles = [{ name = \"vessels\", masks = [{ path = \"v.nii.gz\" }] }, { name = \"ventricles\", labels = [2] }]\n";
    let s = Scenario::from_toml(text, d).unwrap();
    let (_, _, own) = s.load_model_grids().unwrap();
    assert_eq!(own[0].as_ref().unwrap().grid, shifted.grid);
    assert!(own[1].is_none());
    // On the phantom's own grid the same mask lies on the working grid and equals label 3.
    nifti_io::write_labels(&d.join("v.nii.gz"), &ph.map(|l| u32::from(l == 3))).unwrap();
    let (eff, vol, own) = s.load_model_grids().unwrap();
    assert!(own.iter().all(Option::is_none));
    assert_eq!(
        vol.mask_of(&eff.labels.obstacles[0].labels),
        ph.mask_of(&[3])
    );
}

/// An oblique grid of `n`³ voxels of `sp` mm centred at `c`, rotated by `angle`.
fn oblique_grid(n: usize, sp: f64, c: DVec3, angle: f64) -> needleplan::Grid {
    let rot = glam::DMat3::from_quat(glam::DQuat::from_axis_angle(
        DVec3::new(1.0, 0.5, 0.3).normalize(),
        angle,
    ));
    let lin = rot * sp;
    let half = (n as f64 - 1.0) / 2.0;
    let origin = c - lin * DVec3::splat(half);
    needleplan::Grid {
        dims: [n, n, n],
        world_from_voxel: glam::DMat4::from_cols(
            lin.x_axis.extend(0.0),
            lin.y_axis.extend(0.0),
            lin.z_axis.extend(0.0),
            origin.extend(1.0),
        ),
    }
}

#[test]
fn an_oblique_half_millimetre_vessel_mask_keeps_its_grid_and_every_path_is_exactly_safe() {
    use needleplan::planner::{self, multigrid};
    use needleplan::volume::compose::ClassGrid;
    let Some(mni) = common::mni_dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let labels = nifti_io::read_labels(&mni.join("dbs_labels_2mm.nii.gz")).unwrap();
    // The same vessels at 0.5 mm on an oblique grid (20°) over a 100 mm cube of the left
    // hemisphere: a voxel is vessel when its centre falls in a 2 mm vessel voxel.
    let og = oblique_grid(200, 0.5, DVec3::new(-30.0, -10.0, 30.0), 20f64.to_radians());
    let vmask: Vec<u32> = (0..og.len())
        .map(|i| {
            let p = og.world(og.ijk(i));
            labels
                .grid
                .nearest_voxel(p)
                .map_or(0, |v| u32::from(labels.get(v[0], v[1], v[2]) == 3))
        })
        .collect();
    nifti_io::write_labels(
        &d.join("vessels_oblique.nii.gz"),
        &Volume {
            grid: og.clone(),
            data: vmask.clone(),
        },
    )
    .unwrap();
    // What needleplan reads back (the sform is stored in f32).
    let og = nifti_io::read_grid(&d.join("vessels_oblique.nii.gz")).unwrap();
    let base = format!(
        "[volume]\npath = \"{}\"\n[target]\nlabel = 4\nside = \"left\"\n[entry]\nstride = 8\n[planner]\niterations = 150\n",
        mni.join("dbs_labels_2mm.nii.gz").display()
    );
    let oblique = format!(
        "{base}[labels]\nobstacles = [{{ name = \"vessels\", masks = [{{ path = \"vessels_oblique.nii.gz\" }}] }}, {{ name = \"ventricles\", labels = [2] }}]\n"
    );
    let s_obl = Scenario::from_toml(&oblique, d).unwrap();
    let s_lab = Scenario::from_toml(&base, d).unwrap();
    let p_obl = needleplan::sweep::prepare(&s_obl, None).unwrap();
    let p_lab = needleplan::sweep::prepare(&s_lab, None).unwrap();
    let w = &p_obl.world;
    assert!(w.has_own_grids());
    assert_eq!(
        w.class_fields[0].grid, og,
        "the vessels keep their oblique grid"
    );
    assert_eq!(w.class_fields[1].grid, labels.grid);
    // The exact obstacle model of the oblique run: the 0.5 mm voxel centres.
    let obl_mask: Vec<bool> = vmask.iter().map(|&v| v == 1).collect();
    let vessels = score::ExactClass {
        name: "vessels".into(),
        parts: vec![score::SitePart::new(
            og.clone(),
            obl_mask,
            w.class_fields[0].fields[0].clone(),
        )],
    };
    let ventricles = score::ExactClass {
        name: "ventricles".into(),
        parts: vec![score::SitePart::new(
            labels.grid.clone(),
            labels.mask_of(&[2]),
            w.fields.fields[1].clone(),
        )],
    };
    let plan = |p: &needleplan::sweep::Prepared| {
        let eval = multigrid::evaluator(&p.world).unwrap();
        let tasks: Vec<(DVec3, DVec3, u64)> = p
            .entries
            .iter()
            .map(|e| {
                (
                    e.pos,
                    e.headings[0],
                    needleplan::sweep::entry_seed(0, e.pos, 0),
                )
            })
            .collect();
        planner::plan_lockstep(&p.world, &*eval, &tasks, 32).unwrap()
    };
    let outs = plan(&p_obl);
    let mut feasible = 0;
    let mut closest = f64::INFINITY;
    for o in &outs {
        for path in [&o.line, &o.curve, &o.rrt].into_iter().flatten() {
            feasible += 1;
            for class in [&vessels, &ventricles] {
                let c = score::clearance::path_clearance(class, &path.arcs).unwrap();
                assert!(
                    c.distance > w.cost.r_c,
                    "{} path {:?} is {} mm from {}",
                    path.method.name(),
                    path.arcs[0].start,
                    c.distance,
                    class.name
                );
                closest = closest.min(c.distance);
            }
        }
    }
    let lab_feasible: usize = plan(&p_lab)
        .iter()
        .map(|o| [&o.line, &o.curve, &o.rrt].into_iter().flatten().count())
        .sum();
    eprintln!(
        "oblique 0.5 mm vessels: {feasible} feasible paths over {} entries, closest exact approach {closest:.3} mm; label-grid vessels: {lab_feasible}",
        outs.len()
    );
    assert!(feasible > 0 && lab_feasible > 0);

    // Where the grids coincide the per-class evaluator is the single-grid one: the
    // label-grid world evaluated class by class gives the same decisions and distances.
    let mut w2 = p_lab.world.clone();
    let own = vec![
        Some(ClassGrid {
            grid: labels.grid.clone(),
            mask: labels.mask_of(&[3]),
        }),
        None,
    ];
    multigrid::attach_own_grids(&mut w2, &own, None).unwrap();
    let multi = multigrid::evaluator(&w2).unwrap();
    let single = multigrid::evaluator(&p_lab.world).unwrap();
    let mut qs = Vec::new();
    for o in plan(&p_lab) {
        for path in [&o.line, &o.curve, &o.rrt].into_iter().flatten() {
            let mut s0 = 0.0;
            for a in &path.arcs {
                qs.push(needleplan::cost::EdgeQuery {
                    arc: *a,
                    s0,
                    l_min: p_lab.world.l_min(path.arcs[0].start),
                });
                s0 += a.length;
            }
        }
    }
    for e in &p_lab.entries {
        qs.push(planner::linear::query(&p_lab.world, e.pos));
    }
    let (mut a, mut b) = (Vec::new(), Vec::new());
    multi.evaluate(&qs, &mut a).unwrap();
    single.evaluate(&qs, &mut b).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.collides, y.collides);
        assert_eq!(x.min_dist, y.min_dist);
        assert_eq!(x.elements, y.elements);
        assert!(
            x.cost == y.cost || (x.cost - y.cost).abs() <= 1e-12 * y.cost,
            "{} vs {}",
            x.cost,
            y.cost
        );
    }
}
