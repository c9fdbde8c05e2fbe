//! Exact EDT (D2): CPU against brute force, GPU against CPU (chunked too), trilinear
//! sampling properties, derived fields, and the real-anatomy volume.

use glam::{DMat4, DQuat, DVec3, DVec4};
use needleplan::field::{self, cpu, shell_mask, sulcal_depth, trilinear, EdtPipeline, FAR};
use needleplan::volume::{nifti_io, Grid};
use needleplan::Scenario;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

/// Brute-force squared distance (mm²) to the nearest feature voxel, f64.
fn brute_squared(mask: &[bool], dims: [usize; 3], sp: [f64; 3]) -> Vec<f64> {
    let feats: Vec<[usize; 3]> = (0..mask.len())
        .filter(|&i| mask[i])
        .map(|i| {
            [
                i % dims[0],
                (i / dims[0]) % dims[1],
                i / (dims[0] * dims[1]),
            ]
        })
        .collect();
    (0..mask.len())
        .map(|i| {
            let p = [
                i % dims[0],
                (i / dims[0]) % dims[1],
                i / (dims[0] * dims[1]),
            ];
            feats
                .iter()
                .map(|f| {
                    (0..3)
                        .map(|a| ((p[a] as f64 - f[a] as f64) * sp[a]).powi(2))
                        .sum::<f64>()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

fn random_mask(rng: &mut Pcg64, dims: [usize; 3]) -> Vec<bool> {
    let density: f64 = [0.002, 0.02, 0.1, 0.4, 0.9][rng.random_range(0..5usize)];
    (0..dims[0] * dims[1] * dims[2])
        .map(|_| rng.random::<f64>() < density)
        .collect()
}

fn random_dims(rng: &mut Pcg64, max: usize) -> [usize; 3] {
    std::array::from_fn(|_| rng.random_range(1..=max))
}

/// A rotated (and translated) affine with the given column lengths.
fn rotated_grid(dims: [usize; 3], sp: [f64; 3], rng: &mut Pcg64) -> Grid {
    let q = DQuat::from_euler(
        glam::EulerRot::XYZ,
        rng.random_range(-3.0..3.0),
        rng.random_range(-3.0..3.0),
        rng.random_range(-3.0..3.0),
    );
    let r = DMat4::from_quat(q);
    let s = DMat4::from_scale(DVec3::from_array(sp));
    let mut m = r * s;
    m.w_axis = DVec4::new(-20.0, 7.5, 3.0, 1.0);
    Grid {
        dims,
        world_from_voxel: m,
    }
}

fn assert_rel(a: f32, b: f64, rel: f64, ctx: &str) {
    let err = (a as f64 - b).abs();
    assert!(err <= rel * b.abs().max(1e-12), "{ctx}: {a} vs {b}");
}

#[test]
fn cpu_equals_brute_force_isotropic_voxel_units() {
    for seed in 0..120 {
        let mut rng = Pcg64::seed_from_u64(seed);
        let dims = random_dims(&mut rng, 14);
        let mask = random_mask(&mut rng, dims);
        let got = cpu::edt_squared_voxels(&mask, dims).unwrap();
        let want = brute_squared(&mask, dims, [1.0; 3]);
        for (i, (&g, &w)) in got.iter().zip(&want).enumerate() {
            let w = if w.is_finite() { w as f32 } else { cpu::FAR_SQ };
            assert_eq!(g, w, "seed {seed} dims {dims:?} voxel {i}");
        }
    }
}

#[test]
fn cpu_equals_brute_force_anisotropic_rotated() {
    for seed in 0..80 {
        let mut rng = Pcg64::seed_from_u64(1000 + seed);
        let dims = random_dims(&mut rng, 12);
        let sp: [f64; 3] = std::array::from_fn(|_| rng.random_range(0.3..3.0));
        let mask = random_mask(&mut rng, dims);
        let grid = rotated_grid(dims, sp, &mut rng);
        let sq = cpu::edt_squared(&mask, dims, sp).unwrap();
        let mm = cpu::edt(&mask, &grid).unwrap();
        let want = brute_squared(&mask, dims, sp);
        for i in 0..want.len() {
            let ctx = format!("seed {seed} dims {dims:?} sp {sp:?} voxel {i}");
            if want[i].is_finite() {
                assert_rel(sq[i], want[i], 1e-5, &ctx);
                assert_rel(mm[i], want[i].sqrt(), 1e-5, &ctx);
            } else {
                assert_eq!((sq[i], mm[i]), (cpu::FAR_SQ, FAR), "{ctx}");
            }
        }
    }
}

#[test]
fn empty_and_full_grids() {
    let dims = [7, 5, 3];
    let grid = Grid::axis_aligned(dims, DVec3::new(1.0, 2.0, 0.5), DVec3::ZERO);
    let empty = cpu::edt(&vec![false; grid.len()], &grid).unwrap();
    assert!(empty.iter().all(|&d| d == FAR));
    let full = cpu::edt(&vec![true; grid.len()], &grid).unwrap();
    assert!(full.iter().all(|&d| d == 0.0));
}

#[test]
fn single_voxel_at_each_corner_and_thin_grids() {
    let sp = [1.5, 0.7, 2.0];
    let mut shapes = vec![[9, 8, 7]];
    shapes.extend([
        [1, 9, 6],
        [9, 1, 6],
        [9, 6, 1],
        [1, 1, 11],
        [1, 11, 1],
        [11, 1, 1],
        [1, 1, 1],
    ]);
    for dims in shapes {
        for c in 0..8 {
            let ijk = [
                if c & 1 == 0 { 0 } else { dims[0] - 1 },
                if c & 2 == 0 { 0 } else { dims[1] - 1 },
                if c & 4 == 0 { 0 } else { dims[2] - 1 },
            ];
            let mut mask = vec![false; dims[0] * dims[1] * dims[2]];
            mask[ijk[0] + dims[0] * (ijk[1] + dims[1] * ijk[2])] = true;
            let got = cpu::edt_squared(&mask, dims, sp).unwrap();
            let want = brute_squared(&mask, dims, sp);
            for i in 0..want.len() {
                assert_rel(
                    got[i],
                    want[i],
                    1e-6,
                    &format!("dims {dims:?} corner {ijk:?} voxel {i}"),
                );
            }
        }
    }
}

#[test]
fn wrong_sizes_are_errors_not_panics() {
    assert!(cpu::edt_squared(&[true; 5], [2, 2, 2], [1.0; 3]).is_err());
    assert!(cpu::edt_squared(&[], [0, 2, 2], [1.0; 3]).is_err());
    assert!(cpu::edt_squared(&[true; 8], [2, 2, 2], [1.0, 0.0, 1.0]).is_err());
}

#[test]
fn gpu_equals_cpu_exactly_isotropic_and_closely_anisotropic_chunked_too() {
    let Some(ctx) = needleplan::gpu::test_context() else {
        return;
    };
    let pipe = EdtPipeline::new(&ctx).unwrap();
    for seed in 0..12u64 {
        let mut rng = Pcg64::seed_from_u64(2000 + seed);
        let dims = if seed == 0 {
            [1, 1, 1]
        } else {
            random_dims(&mut rng, 40)
        };
        let mask = random_mask(&mut rng, dims);
        let want = cpu::edt_squared_voxels(&mask, dims).unwrap();
        let got = pipe.run_squared(&ctx, &mask, dims, [1.0; 3]).unwrap();
        assert_eq!(got, want, "isotropic seed {seed} dims {dims:?}");
        let sp: [f64; 3] = std::array::from_fn(|_| rng.random_range(0.3..3.0));
        let want = cpu::edt_squared(&mask, dims, sp).unwrap();
        let got = pipe.run_squared(&ctx, &mask, dims, sp).unwrap();
        for i in 0..want.len() {
            assert_rel(
                got[i],
                want[i] as f64,
                1e-5,
                &format!("aniso seed {seed} voxel {i}"),
            );
        }
    }
    // Chunked == unchunked: a limit of three z-slices / three y-rows forces many chunks.
    let chunked = EdtPipeline::new(&ctx)
        .unwrap()
        .with_chunk_limit(3 * 37 * 29 * 4);
    for seed in 0..4u64 {
        let mut rng = Pcg64::seed_from_u64(3000 + seed);
        let dims = [37, 29 + seed as usize, 29];
        let mask = random_mask(&mut rng, dims);
        let a = pipe.run_squared(&ctx, &mask, dims, [1.0; 3]).unwrap();
        let b = chunked.run_squared(&ctx, &mask, dims, [1.0; 3]).unwrap();
        assert_eq!(a, b, "chunked seed {seed}");
        assert_eq!(a, cpu::edt_squared_voxels(&mask, dims).unwrap());
    }
    // A limit below one slice is refused with an error, not a panic.
    let tiny = EdtPipeline::new(&ctx).unwrap().with_chunk_limit(64);
    assert!(tiny
        .run_squared(&ctx, &[true; 1000], [10, 10, 10], [1.0; 3])
        .is_err());
    ctx.check_errors().unwrap();
}

#[test]
fn trilinear_hits_voxel_values_and_stays_within_neighbours() {
    for seed in 0..60u64 {
        let mut rng = Pcg64::seed_from_u64(4000 + seed);
        let dims = random_dims(&mut rng, 6);
        let data: Vec<f32> = (0..dims[0] * dims[1] * dims[2])
            .map(|_| rng.random_range(0.0..50.0))
            .collect();
        let at = |i: usize, j: usize, k: usize| data[i + dims[0] * (j + dims[1] * k)];
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let v = trilinear(&dims, &data, [i as f64, j as f64, k as f64]);
                    assert_eq!(v, at(i, j, k), "seed {seed} at {i},{j},{k}");
                }
            }
        }
        for _ in 0..200 {
            let v: [f64; 3] = std::array::from_fn(|a| rng.random_range(0.0..=(dims[a] - 1) as f64));
            let lo: [usize; 3] = std::array::from_fn(|a| (v[a].floor() as usize).min(dims[a] - 1));
            let hi: [usize; 3] = std::array::from_fn(|a| (lo[a] + 1).min(dims[a] - 1));
            let mut mn = f32::INFINITY;
            let mut mx = f32::NEG_INFINITY;
            for c in 0..8 {
                let i = if c & 1 == 0 { lo[0] } else { hi[0] };
                let j = if c & 2 == 0 { lo[1] } else { hi[1] };
                let k = if c & 4 == 0 { lo[2] } else { hi[2] };
                mn = mn.min(at(i, j, k));
                mx = mx.max(at(i, j, k));
            }
            let s = trilinear(&dims, &data, v);
            assert!(
                s >= mn - 1e-4 && s <= mx + 1e-4,
                "seed {seed} at {v:?}: {s} not in [{mn}, {mx}]"
            );
        }
    }
}

/// A sphere of radius 20 mm with a 2 mm-wide, 12 mm-deep slot cut from the top.
fn slotted_ball() -> (Grid, Vec<bool>) {
    let grid = Grid::axis_aligned([56, 56, 56], DVec3::ONE, DVec3::splat(-27.5));
    let mask = (0..grid.len())
        .map(|i| {
            let p = grid.world(grid.ijk(i));
            let slot = p.x.abs() < 1.0 && p.z > 8.0;
            p.length() < 20.0 && !slot
        })
        .collect();
    (grid, mask)
}

#[test]
fn sulcal_depth_is_small_on_crowns_and_deep_in_a_slot() {
    let (grid, brain) = slotted_ball();
    let depth = sulcal_depth(&brain, &grid, 10.0, None).unwrap();
    let at = |p: DVec3| {
        depth[{
            let v = grid.nearest_voxel(p).unwrap();
            grid.index(v[0], v[1], v[2])
        }]
    };
    // Crown: the ball's surface away from the slot.
    let crown = at(DVec3::new(0.5, 0.5, -19.0));
    assert!(crown > 0.0 && crown <= 2.0, "crown depth {crown}");
    // Beside the bottom of the slot (z ≈ 8.5, the hull surface is at z ≈ 19.9).
    let bottom = at(DVec3::new(1.5, 0.5, 8.5));
    assert!(bottom > 8.0, "slot-bottom depth {bottom}");
    // Outside the brain: 0.
    assert_eq!(at(DVec3::new(0.5, 0.5, 15.5)), 0.0);
    assert!(sulcal_depth(&brain, &grid, f64::NAN, None).is_err());
    if let Some(ctx) = needleplan::gpu::test_context() {
        let g = sulcal_depth(&brain, &grid, 10.0, Some(&ctx)).unwrap();
        assert_eq!(g, depth, "GPU sulcal depth differs from CPU");
    }
}

#[test]
fn shell_mask_selects_free_voxels_in_the_distance_band() {
    let grid = Grid::axis_aligned([21, 21, 21], DVec3::splat(1.0), DVec3::ZERO);
    let mut label = vec![false; grid.len()];
    label[grid.index(10, 10, 10)] = true;
    let free: Vec<bool> = (0..grid.len()).map(|i| grid.ijk(i)[0] != 12).collect();
    let shell = shell_mask(&label, &free, &grid, 1.0, 4.0, None).unwrap();
    for i in 0..grid.len() {
        let d = (grid.world(grid.ijk(i)) - DVec3::splat(10.0)).length();
        assert_eq!(
            shell[i],
            free[i] && (1.0..=4.0).contains(&d),
            "voxel {:?}",
            grid.ijk(i)
        );
    }
    assert!(shell_mask(&label, &free, &grid, 4.0, 1.0, None).is_err());
}

/// The shared real-anatomy folder, from a worktree (`../../shared`) or a CI clone (`../shared`).
fn mni_dbs() -> Option<std::path::PathBuf> {
    for rel in ["../../shared/data/mni-dbs", "../shared/data/mni-dbs"] {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
        if p.join("dbs_labels_1mm.nii.gz").exists() {
            return Some(p);
        }
    }
    eprintln!("skipping: shared/data/mni-dbs not found beside the crate");
    None
}

#[test]
fn real_anatomy_fields_match_brute_force_at_sampled_voxels() {
    let Some(dir) = mni_dbs() else {
        return;
    };
    let vol = nifti_io::read_labels(&dir.join("dbs_labels_1mm.nii.gz")).unwrap();
    let mut scn = Scenario::default();
    scn.volume.path = dir.join("dbs_labels_1mm.nii.gz").display().to_string();
    let fields = field::compute_fields(&scn, &vol, None).unwrap();
    assert_eq!(fields.names, ["vessels", "ventricles"]);
    let sp = vol.grid.spacing();
    let mut rng = Pcg64::seed_from_u64(7);
    for (c, class) in scn.labels.obstacles.iter().enumerate() {
        let feats: Vec<DVec3> = (0..vol.data.len())
            .filter(|&i| class.labels.contains(&vol.data[i]))
            .map(|i| {
                let [x, y, z] = vol.grid.ijk(i);
                DVec3::new(x as f64, y as f64, z as f64) * sp
            })
            .collect();
        assert!(!feats.is_empty());
        for _ in 0..150 {
            let i = rng.random_range(0..vol.data.len());
            let [x, y, z] = vol.grid.ijk(i);
            let p = DVec3::new(x as f64, y as f64, z as f64) * sp;
            let want = feats
                .iter()
                .map(|f| f.distance_squared(p))
                .fold(f64::INFINITY, f64::min)
                .sqrt();
            let got = fields.fields[c][i] as f64;
            assert!(
                (got - want).abs() <= 1e-3,
                "{}: voxel {i}: {got} vs {want}",
                class.name
            );
        }
    }
}

#[test]
fn fields_command_writes_one_float_volume_per_class_and_the_sulcal_depth() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fields");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_needleplan"))
        .args(["fields", "--backend", "cpu", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let scn = Scenario::default();
    let vol = scn.load_volume().unwrap();
    let want = field::compute_fields(&scn, &vol, None).unwrap();
    for (name, data) in want.names.iter().zip(&want.fields) {
        let got = nifti_io::read_float(&out.join(format!("dist_{name}.nii.gz"))).unwrap();
        assert_eq!(got.grid.dims, vol.grid.dims);
        let a = got.grid.world_from_voxel.to_cols_array();
        let b = vol.grid.world_from_voxel.to_cols_array();
        assert!(
            a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-4),
            "{name}: affine"
        );
        assert_eq!(&got.data, data, "{name}");
    }
    let depth = nifti_io::read_float(&out.join("sulcal_depth.nii.gz")).unwrap();
    assert!(depth.data.iter().any(|&d| d > 0.0));
}
