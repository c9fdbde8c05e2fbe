//! NIfTI I/O tests: round trips, fixtures written by nibabel, and malformed input.

use std::path::{Path, PathBuf};

use glam::{DMat3, DMat4, DQuat, DVec3, DVec4};
use needleplan::volume::nifti_io::{read_float, read_grid, read_labels, write_float, write_labels};
use needleplan::{FloatVolume, Grid, LabelVolume, Volume};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn affine(rot: DMat3, zooms: DVec3, trans: DVec3) -> DMat4 {
    let m = rot * DMat3::from_diagonal(zooms);
    let mut a = DMat4::from_mat3(m);
    a.w_axis = trans.extend(1.0);
    a
}

fn assert_affine_eq(got: DMat4, want: DMat4, what: &str) {
    let (g, w) = (got.to_cols_array(), want.to_cols_array());
    for (a, b) in g.iter().zip(w.iter()) {
        assert!((a - b).abs() < 1e-4, "{what}: affine\n{got}\n!=\n{want}");
    }
}

/// Grids used in round trips: isotropic, anisotropic, oblique (rotated), sheared.
fn grids() -> Vec<(&'static str, Grid)> {
    let oblique = affine(
        DMat3::from_quat(DQuat::from_axis_angle(
            DVec3::new(1.0, 2.0, 3.0).normalize(),
            0.5,
        )),
        DVec3::new(1.5, 2.0, 2.5),
        DVec3::new(-10.0, 20.0, 5.0),
    );
    let flipped = affine(
        DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0)),
        DVec3::new(0.8, 0.8, 3.0),
        DVec3::new(60.0, -40.0, -20.0),
    );
    let mut sheared = DMat4::from_diagonal(DVec4::new(1.0, 1.25, 2.0, 1.0));
    sheared.y_axis.x = 0.3;
    sheared.w_axis = DVec4::new(1.0, 2.0, 3.0, 1.0);
    vec![
        (
            "isotropic",
            Grid::axis_aligned([6, 5, 4], DVec3::splat(2.0), DVec3::new(-5.0, -4.0, -3.0)),
        ),
        (
            "anisotropic",
            Grid::axis_aligned(
                [7, 3, 5],
                DVec3::new(0.5, 1.0, 3.0),
                DVec3::new(1.0, 2.0, 3.0),
            ),
        ),
        (
            "oblique",
            Grid {
                dims: [5, 6, 3],
                world_from_voxel: oblique,
            },
        ),
        (
            "flipped",
            Grid {
                dims: [4, 4, 4],
                world_from_voxel: flipped,
            },
        ),
        (
            "sheared",
            Grid {
                dims: [3, 4, 5],
                world_from_voxel: sheared,
            },
        ),
    ]
}

#[test]
fn labels_round_trip_keep_data_and_affine() {
    let dir = tempfile::tempdir().unwrap();
    for (name, grid) in grids() {
        for (kind, max) in [("u8", 200u32), ("u16", 60000), ("u32", 100_000)] {
            let n = grid.len() as u32;
            let data: Vec<u32> = (0..n)
                .map(|i| (i * 7919) % (max + 1))
                .chain([max])
                .take(n as usize)
                .collect();
            let mut data = data;
            data[0] = max;
            let vol = Volume {
                grid: grid.clone(),
                data,
            };
            for ext in ["nii", "nii.gz"] {
                let path = dir.path().join(format!("{name}_{kind}.{ext}"));
                write_labels(&path, &vol).unwrap();
                let back = read_labels(&path).unwrap();
                assert_eq!(back.data, vol.data, "{name} {kind} {ext}");
                assert_eq!(back.grid.dims, grid.dims);
                assert_affine_eq(back.grid.world_from_voxel, grid.world_from_voxel, name);
                let g = read_grid(&path).unwrap();
                assert_affine_eq(g.world_from_voxel, grid.world_from_voxel, name);
            }
        }
    }
}

/// A header's i16 field at byte `off` (little-endian, as needleplan writes).
fn header_i16(path: &Path, off: usize) -> i16 {
    let b = std::fs::read(path).unwrap();
    i16::from_le_bytes([b[off], b[off + 1]])
}

#[test]
fn qform_is_written_only_for_rigid_times_scale_affines() {
    let dir = tempfile::tempdir().unwrap();
    for (name, grid) in grids() {
        let vol = LabelVolume::filled(grid, 1);
        let path = dir.path().join(format!("{name}.nii"));
        write_labels(&path, &vol).unwrap();
        let (qform, sform) = (header_i16(&path, 252), header_i16(&path, 254));
        assert_eq!(sform, 1, "{name}");
        assert_eq!(qform, i16::from(name != "sheared"), "{name}: qform_code");
        if qform > 0 {
            // The qform alone must give the same affine: drop the sform and re-read.
            let mut b = std::fs::read(&path).unwrap();
            b[254..256].copy_from_slice(&0i16.to_le_bytes());
            let q_only = dir.path().join(format!("{name}_q.nii"));
            std::fs::write(&q_only, b).unwrap();
            let g = read_grid(&q_only).unwrap();
            assert_affine_eq(g.world_from_voxel, vol.grid.world_from_voxel, name);
        }
    }
}

#[test]
fn labels_are_stored_in_the_smallest_type() {
    let dir = tempfile::tempdir().unwrap();
    let grid = Grid::axis_aligned([2, 2, 2], DVec3::ONE, DVec3::ZERO);
    for (max, bytes) in [(255u32, 1usize), (256, 2), (65535, 2), (65536, 4)] {
        let mut vol = LabelVolume::filled(grid.clone(), 1);
        vol.data[3] = max;
        let path = dir.path().join(format!("t{max}.nii"));
        write_labels(&path, &vol).unwrap();
        let len = std::fs::metadata(&path).unwrap().len() as usize;
        let off = f32::from_le_bytes(std::fs::read(&path).unwrap()[108..112].try_into().unwrap())
            as usize;
        assert_eq!(len - off, 8 * bytes, "max {max}");
        assert_eq!(read_labels(&path).unwrap().data, vol.data);
    }
}

#[test]
fn floats_round_trip_keep_data_and_affine() {
    let dir = tempfile::tempdir().unwrap();
    for (name, grid) in grids() {
        let data: Vec<f32> = (0..grid.len())
            .map(|i| (i as f32 * 0.37).sin() * 1e3 - 0.125)
            .collect();
        let vol = FloatVolume {
            grid: grid.clone(),
            data,
        };
        for ext in ["nii", "nii.gz"] {
            let path = dir.path().join(format!("{name}.{ext}"));
            write_float(&path, &vol, "test").unwrap();
            let back = read_float(&path).unwrap();
            assert_eq!(back.data, vol.data, "{name} {ext}");
            assert_affine_eq(back.grid.world_from_voxel, grid.world_from_voxel, name);
        }
    }
}

#[test]
fn writing_to_a_bad_name_or_folder_fails_cleanly() {
    let grid = Grid::axis_aligned([2, 2, 2], DVec3::ONE, DVec3::ZERO);
    let vol = LabelVolume::filled(grid, 1);
    let dir = tempfile::tempdir().unwrap();
    let e = write_labels(&dir.path().join("x.txt"), &vol)
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.txt") && e.contains(".nii"), "{e}");
    let e = write_labels(&dir.path().join("missing/x.nii"), &vol)
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.nii"), "{e}");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "partial files left behind");
}

fn label_value(ijk: [usize; 3]) -> u32 {
    (ijk[0] + 10 * ijk[1] + 100 * ijk[2]) as u32
}

fn rot_deg(axis: DVec3, deg: f64) -> DMat3 {
    DMat3::from_axis_angle(axis.normalize(), deg.to_radians())
}

fn check_fixture_labels(vol: &LabelVolume, what: &str) {
    assert_eq!(vol.grid.dims, [7, 5, 3], "{what}");
    for idx in 0..vol.grid.len() {
        let ijk = vol.grid.ijk(idx);
        assert_eq!(vol.data[idx], label_value(ijk), "{what} at {ijk:?}");
    }
}

#[test]
fn nibabel_oblique_sform_wins_over_a_distinct_qform() {
    let vol = read_labels(&fixture("labels_oblique_i16.nii")).unwrap();
    check_fixture_labels(&vol, "oblique");
    let s1 = affine(
        rot_deg(DVec3::new(1.0, 2.0, 3.0), 30.0),
        DVec3::new(1.5, 2.0, 2.5),
        DVec3::new(-10.0, 20.0, 5.0),
    );
    assert_affine_eq(vol.grid.world_from_voxel, s1, "oblique sform");
    // Spot-check against nibabel's own numbers (printed by make_fixtures.py).
    let c = vol.grid.world_from_voxel.x_axis;
    assert!((c.x - 1.313392526699754).abs() < 1e-5 && (c.z + 0.35782859979934895).abs() < 1e-5);
}

#[test]
fn nibabel_float_gz_reads_values_and_spacing() {
    let vol = read_float(&fixture("float_f32.nii.gz")).unwrap();
    assert_eq!(vol.grid.dims, [4, 3, 2]);
    for idx in 0..vol.grid.len() {
        let [i, j, k] = vol.grid.ijk(idx);
        let want = 0.25 * i as f32 - 1.5 * j as f32 + 10.0 * k as f32 + 0.125;
        assert_eq!(vol.data[idx], want, "at {:?}", [i, j, k]);
    }
    let want = affine(
        DMat3::IDENTITY,
        DVec3::new(0.5, 0.75, 3.0),
        DVec3::new(100.0, -50.0, 0.25),
    );
    assert_affine_eq(vol.grid.world_from_voxel, want, "float sform");
    // Fractional values are not labels.
    let e = read_labels(&fixture("float_f32.nii.gz"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("float_f32.nii.gz") && e.contains("label"), "{e}");
}

#[test]
fn nibabel_qform_only_file_uses_the_qform() {
    let vol = read_labels(&fixture("labels_qform_only.nii")).unwrap();
    check_fixture_labels(&vol, "qform only");
    let r = rot_deg(DVec3::X, -20.0) * DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0));
    let q3 = affine(r, DVec3::new(2.0, 1.0, 1.25), DVec3::new(7.0, -8.0, 9.0));
    assert_affine_eq(vol.grid.world_from_voxel, q3, "qform");
}

#[test]
fn nibabel_big_endian_file_reads() {
    let vol = read_labels(&fixture("labels_big_endian.nii")).unwrap();
    check_fixture_labels(&vol, "big endian");
    let s1 = affine(
        rot_deg(DVec3::new(1.0, 2.0, 3.0), 30.0),
        DVec3::new(1.5, 2.0, 2.5),
        DVec3::new(-10.0, 20.0, 5.0),
    );
    assert_affine_eq(vol.grid.world_from_voxel, s1, "big-endian sform");
}

// ---- malformed input -------------------------------------------------------------

/// A valid uncompressed 4×3×2 uint8 label file, as bytes.
fn valid_nii() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let grid = Grid::axis_aligned([4, 3, 2], DVec3::new(1.0, 2.0, 3.0), DVec3::ZERO);
    let vol = Volume {
        grid,
        data: (0..24).collect(),
    };
    let p = dir.path().join("ok.nii");
    write_labels(&p, &vol).unwrap();
    std::fs::read(p).unwrap()
}

fn put_i16(b: &mut [u8], off: usize, v: i16) {
    b[off..off + 2].copy_from_slice(&v.to_le_bytes());
}

fn put_f32(b: &mut [u8], off: usize, v: f32) {
    b[off..off + 4].copy_from_slice(&v.to_le_bytes());
}

fn gz(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

/// Writes `bytes` as `name`, reads it as labels, floats and grid; each must fail with a
/// one-line message naming the file and containing `want`.
fn expect_error(dir: &Path, name: &str, bytes: &[u8], want: &str) {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let msgs = [
        read_labels(&path).map(|_| ()).unwrap_err().to_string(),
        read_float(&path).map(|_| ()).unwrap_err().to_string(),
    ];
    println!("{name}: {}", msgs[0]);
    for m in msgs {
        assert!(
            m.contains(name),
            "{name}: message does not name the file: {m}"
        );
        let problem = m
            .replacen(&path.display().to_string(), "", 1)
            .to_lowercase();
        assert!(problem.contains(want), "{name}: expected {want:?} in: {m}");
        assert!(!m.contains('\n'), "{name}: multi-line message: {m}");
    }
}

#[test]
fn malformed_files_give_errors_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ok = valid_nii();
    assert_eq!(
        read_labels(&{
            let p = d.join("valid.nii");
            std::fs::write(&p, &ok).unwrap();
            p
        })
        .unwrap()
        .data,
        (0..24).collect::<Vec<u32>>()
    );

    expect_error(d, "empty.nii", &[], "truncated");
    expect_error(d, "short_header.nii", &ok[..200], "truncated");
    expect_error(d, "short_data.nii", &ok[..ok.len() - 5], "truncated");
    expect_error(
        d,
        "short_data.nii.gz",
        &gz(&ok[..ok.len() - 5]),
        "truncated",
    );

    let mut b = ok.clone();
    b[344..348].copy_from_slice(b"abc\0");
    expect_error(d, "magic.nii", &b, "magic");

    let mut b = ok.clone();
    put_i16(&mut b, 42, 40); // dim[1] = 40: the header promises more data than present.
    expect_error(d, "dims.nii", &b, "truncated");

    let mut b = ok.clone();
    put_i16(&mut b, 40, 4);
    put_i16(&mut b, 48, 2); // dim[4] = 2 time points
    expect_error(d, "four_d.nii", &b, "3-d");

    let mut b = ok.clone();
    put_i16(&mut b, 44, 0);
    expect_error(d, "zero.nii", &b, "zero");

    let mut b = ok.clone();
    put_i16(&mut b, 44, -3);
    expect_error(d, "negative.nii", &b, "negative");

    for (name, v) in [
        ("nan_spacing.nii", f32::NAN),
        ("inf_spacing.nii", f32::INFINITY),
        ("neg_spacing.nii", -1.0),
    ] {
        let mut b = ok.clone();
        put_i16(&mut b, 252, 0); // no qform
        put_i16(&mut b, 254, 0); // no sform: spacing comes from pixdim
        put_f32(&mut b, 80, v);
        expect_error(d, name, &b, "spacing");
    }
    let mut b = ok.clone();
    put_f32(&mut b, 280, f32::NAN); // srow_x[0]
    expect_error(d, "nan_sform.nii", &b, "non-finite");

    let mut b = ok.clone();
    for a in 0..3 {
        put_i16(&mut b, 42 + 2 * a, 32000);
    }
    expect_error(d, "huge.nii", &b, "exceed");
    expect_error(d, "huge.nii.gz", &gz(&b), "exceed");
    // Within the voxel limit but far beyond the file: refused as truncated, quickly.
    let mut b = ok.clone();
    for a in 0..3 {
        put_i16(&mut b, 42 + 2 * a, 1000);
    }
    let t = std::time::Instant::now();
    expect_error(d, "big_dims.nii", &b, "truncated");
    assert!(t.elapsed().as_secs_f64() < 2.0, "slow refusal");

    let mut b = ok.clone();
    put_i16(&mut b, 70, 32); // complex64
    put_i16(&mut b, 72, 64);
    expect_error(d, "complex.nii", &b, "unsupported");

    let mut b = ok.clone();
    put_i16(&mut b, 72, 16); // bitpix says 16 for uint8
    expect_error(d, "bitpix.nii", &b, "bitpix");

    let mut b = ok.clone();
    put_f32(&mut b, 108, 100.0);
    expect_error(d, "offset.nii", &b, "vox_offset");

    let mut garbage = vec![0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 3];
    garbage.extend((0..600u32).map(|i| (i * 37 % 251) as u8));
    expect_error(d, "garbage.nii.gz", &garbage, "decompress");
    let good_gz = gz(&ok);
    expect_error(d, "cut.nii.gz", &good_gz[..good_gz.len() / 2], "");

    let missing = d.join("missing.nii");
    let m = read_labels(&missing).unwrap_err().to_string();
    assert!(m.contains("missing.nii"), "{m}");

    let mut b = ok.clone();
    put_i16(&mut b, 70, 4); // int16
    put_i16(&mut b, 72, 16);
    put_i16(&mut b, 42, 2); // 2×3×2 voxels of int16 = 24 bytes, as stored
    let n = b.len();
    b[n - 24..].copy_from_slice(&[0xff; 24]); // all −1
    let p = d.join("negative_label.nii");
    std::fs::write(&p, &b).unwrap();
    assert!(read_float(&p).unwrap().data.iter().all(|&v| v == -1.0));
    let m = read_labels(&p).unwrap_err().to_string();
    assert!(
        m.contains("negative_label.nii") && m.contains("label value -1"),
        "{m}"
    );
}

/// A signed voxel index is the linear index inside the grid and `None` one step outside
/// any face (and far outside), on every voxel of an anisotropic grid and its neighbours.
#[test]
fn signed_indices_are_inside_or_none() {
    let g = Grid::axis_aligned([4, 3, 5], DVec3::new(1.0, 2.0, 0.5), DVec3::ZERO);
    let mut inside = 0;
    for k in -1..=5i64 {
        for j in -1..=3i64 {
            for i in -1..=4i64 {
                let want = (i >= 0 && j >= 0 && k >= 0 && i < 4 && j < 3 && k < 5)
                    .then(|| g.index(i as usize, j as usize, k as usize));
                assert_eq!(g.index_signed([i, j, k]), want, "{i} {j} {k}");
                inside += usize::from(want.is_some());
            }
        }
    }
    assert_eq!(inside, g.len());
    assert_eq!(g.index_signed([i64::MIN, 0, 0]), None);
    assert_eq!(g.index_signed([0, i64::MAX, 0]), None);
}
