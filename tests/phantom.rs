//! Tests of the built-in brain phantom: determinism, labels, volumes, positions, and
//! that it makes the planning problem hard (straight paths often blocked).

use glam::DVec3;
use needleplan::volume::phantom::{self, MAMMILLARY, STN_LEFT_CENTRE};
use needleplan::LabelVolume;

fn ml(vol: &LabelVolume, keep: impl Fn(u32, DVec3) -> bool) -> f64 {
    let s = vol.grid.spacing();
    let mut n = 0usize;
    for (idx, &v) in vol.data.iter().enumerate() {
        if keep(v, vol.grid.world(vol.grid.ijk(idx))) {
            n += 1;
        }
    }
    n as f64 * s.x * s.y * s.z / 1000.0
}

fn check_anatomy(vol: &LabelVolume) {
    let res = vol.grid.spacing().x;
    for l in 0..=6 {
        assert!(vol.count(l) > 0, "label {l} missing at {res} mm");
    }
    assert!(
        vol.data.iter().all(|&v| v <= 6),
        "unexpected label at {res} mm"
    );
    let brain = ml(vol, |v, _| v != 0);
    let stn_l = ml(vol, |v, p| v == 4 && p.x < 0.0);
    let stn_r = ml(vol, |v, p| v == 4 && p.x > 0.0);
    let lat = ml(vol, |v, p| {
        v == 2 && p.x.abs() > 3.0 && p.z > -25.0 && p.y > -75.0
    });
    let vent = vol.volume_ml(2);
    let vessels = vol.volume_ml(3);
    let fornix = vol.volume_ml(5);
    let csf = vol.volume_ml(6);
    let par = vol.volume_ml(1);
    println!(
        "{res} mm: brain {brain:.0} mL (parenchyma {par:.0}, CSF {csf:.1}), ventricles {vent:.1} \
         (lateral {lat:.1}), vessels {vessels:.1}, fornix {fornix:.2}, STN L {stn_l:.3} R {stn_r:.3} mL"
    );
    assert!((1000.0..=1500.0).contains(&brain), "brain {brain} mL");
    assert!((10.0..=40.0).contains(&lat), "lateral ventricles {lat} mL");
    for (name, v) in [("left", stn_l), ("right", stn_r)] {
        assert!((0.1..=0.3).contains(&v), "{name} STN {v} mL at {res} mm");
    }
    assert!((1.0..=60.0).contains(&vessels), "vessels {vessels} mL");
    assert!((0.3..=4.0).contains(&fornix), "fornix {fornix} mL");
    assert!((15.0..=250.0).contains(&csf), "CSF {csf} mL");

    // STN positions; the left one lies entirely left of the midline.
    let cl = vol.centroid_where(|v, p| v == 4 && p.x < 0.0).unwrap();
    let cr = vol.centroid_where(|v, p| v == 4 && p.x > 0.0).unwrap();
    let want_r = DVec3::new(-STN_LEFT_CENTRE.x, STN_LEFT_CENTRE.y, STN_LEFT_CENTRE.z);
    assert!(
        (cl - STN_LEFT_CENTRE).length() < 1.5,
        "left STN centroid {cl}"
    );
    assert!((cr - want_r).length() < 1.5, "right STN centroid {cr}");
    let stn_x_max = vol
        .data
        .iter()
        .enumerate()
        .filter(|(_, &v)| v == 4)
        .map(|(i, _)| vol.grid.world(vol.grid.ijk(i)))
        .filter(|p| p.x < 0.0 || (*p - cl).length() < 10.0)
        .map(|p| p.x)
        .fold(f64::MIN, f64::max);
    assert!(stn_x_max < 0.0, "left STN reaches x = {stn_x_max}");

    // Fornix: body and columns near the atlas centroid, columns reach the mammillary bodies.
    let body = vol
        .centroid_where(|v, p| v == 5 && p.z > 0.0 && p.x.abs() < 6.0)
        .unwrap();
    let reference = DVec3::new(0.5, -6.1, 12.9);
    println!("{res} mm: fornix body+column centroid {body:.1} (atlas {reference})");
    assert!((body - reference).length() < 5.0, "fornix centroid {body}");
    for m in MAMMILLARY {
        let near = vol.centroid_where(|v, p| v == 5 && (p - m).length() < 3.0);
        assert!(near.is_some(), "no fornix near the mammillary body {m}");
    }
    // Third ventricle: a thin midline slit.
    let third = vol.centroid_where(|v, p| {
        v == 2 && p.x.abs() < 2.0 && p.z > -10.0 && p.z < 10.0 && p.y > -20.0 && p.y < 0.0
    });
    assert!(third.is_some(), "no third ventricle");
}

#[test]
fn phantom_2mm_is_deterministic_and_anatomical() {
    let t = std::time::Instant::now();
    let a = phantom::generate(2.0);
    println!("2 mm phantom in {:.3} s", t.elapsed().as_secs_f64());
    let b = phantom::generate(2.0);
    assert_eq!(a.grid, b.grid);
    assert!(a.data == b.data, "two calls differ");
    assert_eq!(a.grid.dims, [91, 109, 91]);
    let o = a.grid.world([0, 0, 0]);
    assert_eq!(o, DVec3::new(-90.0, -126.0, -72.0));
    check_anatomy(&a);
}

#[test]
fn phantom_1mm_is_anatomical() {
    let t = std::time::Instant::now();
    let a = phantom::generate(1.0);
    println!("1 mm phantom in {:.3} s", t.elapsed().as_secs_f64());
    assert_eq!(a.grid.dims, [181, 217, 181]);
    check_anatomy(&a);
}

#[test]
fn odd_resolutions_do_not_panic() {
    for (r, used) in [
        (f64::NAN, 2.0),
        (f64::INFINITY, 2.0),
        (-1.0, 1.0),
        (0.0, 1.0),
        (3.0, 3.0),
        (100.0, 4.0),
    ] {
        let v = phantom::generate(r);
        assert!(v.grid.validate().is_ok(), "{r}");
        assert_eq!(v.grid.spacing(), DVec3::splat(used), "{r}");
        assert!(v.count(1) > 0 && v.count(4) > 0, "{r}");
    }
}

/// Left-hemisphere cortex surface voxels in the upper frontal/parietal region.
fn left_entries(vol: &LabelVolume) -> Vec<DVec3> {
    let mut out = Vec::new();
    for ([i, j, k], p) in interior_voxels(vol, 1) {
        if !(p.x < 0.0 && (-50.0..=40.0).contains(&p.y) && p.z > 10.0) {
            continue;
        }
        let surface = [
            (i - 1, j, k),
            (i + 1, j, k),
            (i, j - 1, k),
            (i, j + 1, k),
            (i, j, k - 1),
            (i, j, k + 1),
        ]
        .iter()
        .any(|&(a, b, c)| vol.get(a, b, c) == 0);
        if surface {
            out.push(p);
        }
    }
    out
}

/// The voxels of `label` off the volume's border, with their world positions.
fn interior_voxels(vol: &LabelVolume, label: u32) -> Vec<([usize; 3], DVec3)> {
    let [nx, ny, nz] = vol.grid.dims;
    let mut out = Vec::new();
    for k in 1..nz - 1 {
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                if vol.get(i, j, k) == label {
                    out.push(([i, j, k], vol.grid.world([i, j, k])));
                }
            }
        }
    }
    out
}

fn seg_dist2(p: DVec3, a: DVec3, ab: DVec3, inv_len2: f64) -> f64 {
    let t = ((p - a).dot(ab) * inv_len2).clamp(0.0, 1.0);
    (p - (a + t * ab)).length_squared()
}

#[test]
fn straight_paths_to_the_left_stn_are_often_blocked_2mm() {
    blocked_fraction(2.0);
}

#[test]
fn straight_paths_to_the_left_stn_are_often_blocked_1mm() {
    blocked_fraction(1.0);
}

/// Entries whose straight segment to `target` passes within 2 mm of an obstacle centre.
fn count_blocked(entries: &[DVec3], target: DVec3, obstacles: &[DVec3]) -> usize {
    entries
        .iter()
        .filter(|&&e| {
            let ab = target - e;
            let inv = 1.0 / ab.length_squared();
            let (lo, hi) = (e.min(target) - 2.0, e.max(target) + 2.0);
            obstacles
                .iter()
                .any(|&o| o.cmpge(lo).all() && o.cmple(hi).all() && seg_dist2(o, e, ab, inv) < 4.0)
        })
        .count()
}

fn blocked_fraction(res: f64) {
    let vol = phantom::generate(res);
    let target = vol.centroid_where(|v, p| v == 4 && p.x < 0.0).unwrap();
    let centres = |labels: &[u32]| -> Vec<DVec3> {
        vol.data
            .iter()
            .enumerate()
            .filter(|(_, v)| labels.contains(v))
            .map(|(i, _)| vol.grid.world(vol.grid.ijk(i)))
            .collect()
    };
    let entries = left_entries(&vol);
    assert!(entries.len() > 200, "only {} entries", entries.len());
    let blocked = count_blocked(&entries, target, &centres(&[2, 3]));
    let by_ventricles = count_blocked(&entries, target, &centres(&[2]));
    let by_vessels = count_blocked(&entries, target, &centres(&[3]));
    let frac = blocked as f64 / entries.len() as f64;
    println!(
        "{res} mm: straight paths to the left STN: {blocked} of {} entries blocked ({:.0} %; \
         by ventricles {by_ventricles}, by vessels {by_vessels})",
        entries.len(),
        100.0 * frac
    );
    assert!((0.2..=0.8).contains(&frac), "blocked fraction {frac}");
    // Both obstacle kinds matter.
    assert!(by_ventricles > entries.len() / 20 && by_vessels > entries.len() / 20);
}

/// Number of 26-connected components of the voxels satisfying `keep`.
fn components(vol: &LabelVolume, keep: impl Fn(u32, DVec3) -> bool) -> usize {
    let [nx, ny, nz] = vol.grid.dims;
    let inside: Vec<bool> = (0..vol.grid.len())
        .map(|i| keep(vol.data[i], vol.grid.world(vol.grid.ijk(i))))
        .collect();
    let mut seen = vec![false; inside.len()];
    let mut n = 0;
    for start in 0..inside.len() {
        if !inside[start] || seen[start] {
            continue;
        }
        n += 1;
        seen[start] = true;
        let mut stack = vec![start];
        while let Some(idx) = stack.pop() {
            let [i, j, k] = vol.grid.ijk(idx);
            for dk in -1i64..=1 {
                for dj in -1i64..=1 {
                    for di in -1i64..=1 {
                        let (a, b, c) = (i as i64 + di, j as i64 + dj, k as i64 + dk);
                        if a < 0
                            || b < 0
                            || c < 0
                            || a >= nx as i64
                            || b >= ny as i64
                            || c >= nz as i64
                        {
                            continue;
                        }
                        let m = vol.grid.index(a as usize, b as usize, c as usize);
                        if inside[m] && !seen[m] {
                            seen[m] = true;
                            stack.push(m);
                        }
                    }
                }
            }
        }
    }
    n
}

#[test]
fn thin_structures_stay_connected_at_both_resolutions() {
    for res in [2.0, 1.0] {
        let vol = phantom::generate(res);
        for (side, s) in [("left", -1.0), ("right", 1.0)] {
            let on_side = move |p: DVec3| p.x * s > 0.0;
            let fornix = components(&vol, |v, p| v == 5 && on_side(p) && p.x.abs() > 0.5);
            assert_eq!(fornix, 1, "{side} fornix at {res} mm");
            let stn = components(&vol, |v, p| v == 4 && on_side(p));
            assert_eq!(stn, 1, "{side} STN at {res} mm");
            // The lateral ventricle, away from the midline where it joins the third.
            let lat = components(&vol, |v, p| {
                v == 2 && p.x * s > 3.0 && p.z > -25.0 && p.y > -75.0
            });
            assert_eq!(lat, 1, "{side} lateral ventricle at {res} mm");
        }
        // All ventricles together (lateral, third, via the foramina) apart from the fourth.
        let supra = components(&vol, |v, p| v == 2 && (p.z > -20.0 || p.y > -30.0));
        assert_eq!(supra, 1, "supratentorial ventricles at {res} mm");
    }
}

/// Cleft labels: the open mouth (outside), CSF and the artery in it.
fn is_cleft(v: u32) -> bool {
    matches!(v, 0 | 3 | 6)
}

/// The label of the voxel whose cube holds `p` (outside the grid: 0).
fn label_at(vol: &LabelVolume, p: DVec3) -> u32 {
    let s = vol.grid.spacing().x;
    let f = (p - vol.grid.world([0, 0, 0])) / s;
    let r = f.round();
    let [nx, ny, nz] = vol.grid.dims;
    if r.min_element() < 0.0 || r.x >= nx as f64 || r.y >= ny as f64 || r.z >= nz as f64 {
        return 0;
    }
    vol.get(r.x as usize, r.y as usize, r.z as usize)
}

/// Mid-line samples of every sulcus at least 6 mm from its ends and 12 mm from every
/// other sulcus, with the sulcus's index.
fn lone_samples() -> Vec<(usize, phantom::SulcusPoint)> {
    let all = phantom::sulci();
    let mut out = Vec::new();
    for (n, s) in all.iter().enumerate() {
        let m = s.points.len();
        for p in s.points.iter().take(m.saturating_sub(4)).skip(4) {
            let alone = all.iter().enumerate().all(|(o, t)| {
                o == n
                    || t.points
                        .iter()
                        .all(|q| (q.surface - p.surface).length() > 12.0)
            });
            if alone {
                out.push((n, *p));
            }
        }
    }
    out
}

/// Whether a cleft voxel lies on the line across the sheet at `depth` below `p`, from
/// 2 mm on one side to 2 mm on the other: every voxel the line passes through is
/// visited (an exact voxel traversal).
fn cleft_across(vol: &LabelVolume, p: &phantom::SulcusPoint, depth: f64) -> bool {
    let res = vol.grid.spacing().x;
    let c = p.surface + depth * p.inward;
    let origin = vol.grid.world([0, 0, 0]);
    // In voxel units, with voxel centres at integers (cubes from -0.5 to 0.5).
    let a = (c - 2.0 * p.across - origin) / res;
    let dir = 4.0 * p.across / res;
    let mut q = a.round();
    let mut t_max = DVec3::splat(f64::INFINITY);
    let mut t_delta = DVec3::splat(f64::INFINITY);
    let mut step = DVec3::ZERO;
    for k in 0..3 {
        if dir[k] > 0.0 {
            step[k] = 1.0;
            t_max[k] = (q[k] + 0.5 - a[k]) / dir[k];
            t_delta[k] = 1.0 / dir[k];
        } else if dir[k] < 0.0 {
            step[k] = -1.0;
            t_max[k] = (q[k] - 0.5 - a[k]) / dir[k];
            t_delta[k] = -1.0 / dir[k];
        }
    }
    loop {
        if is_cleft(label_at(vol, origin + q * res)) {
            return true;
        }
        let k = if t_max.x <= t_max.y && t_max.x <= t_max.z {
            0
        } else if t_max.y <= t_max.z {
            1
        } else {
            2
        };
        if t_max[k] > 1.0 {
            return false;
        }
        q[k] += step[k];
        t_max[k] += t_delta[k];
    }
}

#[test]
fn sulci_are_named_curves_with_widths_and_depths_in_mm() {
    let all = phantom::sulci();
    assert!(all.len() >= 15, "only {} sulci", all.len());
    for name in [
        "central",
        "postcentral",
        "intraparietal",
        "superior temporal",
    ] {
        assert!(
            all.iter().any(|s| s.name.contains(name)),
            "no {name} sulcus"
        );
    }
    for s in &all {
        assert!(
            (1.0..=3.0).contains(&s.width_mm),
            "{} width {}",
            s.name,
            s.width_mm
        );
        for p in &s.points {
            assert!(
                (8.0..=20.0).contains(&p.floor_mm),
                "{} floor {}",
                s.name,
                p.floor_mm
            );
            assert!(p.surface.x < 0.0, "{} not on the left", s.name);
            assert!((p.inward.length() - 1.0).abs() < 1e-9 && p.inward.dot(p.across).abs() < 1e-6);
        }
        // Curved, not straight: the mid-line strays from its chord.
        let (a, b) = (s.points[0].surface, s.points[s.points.len() - 1].surface);
        let stray = s
            .points
            .iter()
            .map(|p| seg_dist2(p.surface, a, b - a, 1.0 / (b - a).length_squared()).sqrt())
            .fold(0.0, f64::max);
        assert!(
            stray > 1.0,
            "{} is straight ({stray:.2} mm off its chord)",
            s.name
        );
    }
    let deepest = all.iter().flat_map(|s| &s.points).map(|p| p.floor_mm);
    let deepest = deepest.fold(0.0, f64::max);
    assert!(deepest > 18.0, "deepest floor {deepest}");
}

#[test]
fn sulci_in_the_volume_have_their_widths_and_depths() {
    let all = phantom::sulci();
    let samples = lone_samples();
    assert!(samples.len() > 200, "only {} lone samples", samples.len());
    for res in [1.0, 2.0] {
        let vol = phantom::generate(res);
        // Width: the cleft's volume per unit area of a 6 mm × (depth window) patch of
        // its sheet, below the open mouth and away from the artery and the floor.
        let mut widths: Vec<Vec<f64>> = vec![Vec::new(); all.len()];
        let mut cut = 0;
        let mut depth_err: f64 = 0.0;
        for (n, p) in &samples {
            let along = p.across.cross(p.inward);
            let (t0, t1) = (phantom::OPEN_DEPTH_MM + 1.0, p.floor_mm - 1.5);
            let skip = |t: f64| {
                p.artery_mm
                    .is_some_and(|a| (t - a).abs() < 0.87 * res + phantom::ARTERY_RADIUS_MM + 0.5)
            };
            let lo = p.surface - 6.0 - 20.0 * p.inward.abs();
            let hi = p.surface + 6.0 + 20.0 * p.inward.abs();
            let (mut count, mut window) = (0usize, 0.0);
            let step = 0.25;
            let mut t = t0;
            while t < t1 {
                if !skip(t) {
                    window += step;
                }
                t += step;
            }
            let o = vol.grid.world([0, 0, 0]);
            let ijk = |v: f64, o: f64| ((v - o) / res).round().max(0.0) as usize;
            let dims = vol.grid.dims;
            for k in ijk(lo.z, o.z)..=ijk(hi.z, o.z).min(dims[2] - 1) {
                for j in ijk(lo.y, o.y)..=ijk(hi.y, o.y).min(dims[1] - 1) {
                    for i in ijk(lo.x, o.x)..=ijk(hi.x, o.x).min(dims[0] - 1) {
                        let rel = vol.grid.world([i, j, k]) - p.surface;
                        let t = rel.dot(p.inward);
                        if t < t0 || t >= t1 || skip(t) {
                            continue;
                        }
                        if rel.dot(along).abs() < 3.0
                            && rel.dot(p.across).abs() < 4.0
                            && is_cleft(vol.get(i, j, k))
                        {
                            count += 1;
                        }
                    }
                }
            }
            if window >= 2.0 * res {
                widths[*n].push(count as f64 * res.powi(3) / (6.0 * window));
            }
            // The cleft cuts the gyri apart: a cleft voxel on the line across at mid-depth.
            if cleft_across(&vol, p, 0.5 * (t0 + t1)) {
                cut += 1;
            }
            // Depth: the cleft reaches down to its floor, and no further.
            let mut t = 0.0;
            while t < 30.0 && cleft_across(&vol, p, t + 0.25) {
                t += 0.25;
            }
            depth_err = depth_err.max((t - p.floor_mm).abs());
            assert!(
                (8.0 - res..=20.0 + res).contains(&t),
                "{} at {res} mm: cleft {t} mm deep at {:?} (floor {})",
                all[*n].name,
                p.surface,
                p.floor_mm
            );
        }
        println!(
            "{res} mm: {} samples, {cut} cut across at mid-depth, cleft depth within {depth_err:.2} mm of the floor",
            samples.len()
        );
        assert_eq!(cut, samples.len(), "a cleft is broken at {res} mm");
        assert!(depth_err <= res, "depth off by {depth_err} at {res} mm");
        for (s, w) in all.iter().zip(&widths) {
            if w.is_empty() {
                continue;
            }
            let mean = w.iter().sum::<f64>() / w.len() as f64;
            let (lo, hi) = w
                .iter()
                .fold((f64::MAX, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
            println!(
                "{res} mm: {:<34} width {:.1} mm, measured {mean:.2} ({lo:.2}–{hi:.2}) over {} samples",
                s.name,
                s.width_mm,
                w.len()
            );
            if res == 1.0 {
                assert!(
                    (1.0..=3.0).contains(&mean),
                    "{} mean width {mean} mm",
                    s.name
                );
                assert!(
                    (mean - s.width_mm).abs() < 0.2 * s.width_mm,
                    "{}: width {mean:.2} mm, meant {}",
                    s.name,
                    s.width_mm
                );
            } else {
                // At 2 mm a cleft is one voxel, or two where it is wider than the voxel
                // across: never less than a voxel's thickness, never more than its spec.
                assert!(
                    mean >= 0.5 * res && mean <= s.width_mm.max(res) * 1.2,
                    "{} mean width {mean} mm at 2 mm",
                    s.name
                );
            }
        }
    }
}

#[test]
fn sulcal_arteries_run_inside_the_csf_of_their_sulci() {
    for res in [1.0, 2.0] {
        let vol = phantom::generate(res);
        // Along the mid-lines: an artery at its depth wherever the table gives one.
        let (mut want, mut found) = (0, 0);
        for (_, p) in lone_samples() {
            if let Some(a) = p.artery_mm {
                want += 1;
                let c = p.surface + a * p.inward;
                let r = 0.87 * res;
                if (-10..=10).any(|i| label_at(&vol, c + r * 0.1 * i as f64 * p.across) == 3) {
                    found += 1;
                }
            }
        }
        println!("{res} mm: sulcal artery found at {found} of {want} mid-line samples");
        assert!(want > 100 && found == want, "{found} of {want} at {res} mm");
        // Every cortical vessel voxel (lateral to the deep veins, above the basal
        // arteries) touches CSF and never the outside: it lies within a cleft, below
        // its open mouth.
        let mut cortical = 0;
        for ([i, j, k], p) in interior_voxels(&vol, 3) {
            if p.x.abs() <= 20.0 || p.z <= 0.0 {
                continue;
            }
            cortical += 1;
            let mut csf = false;
            for (a, b, c) in (0..27).map(|n| (i + n % 3 - 1, j + n / 3 % 3 - 1, k + n / 9 - 1)) {
                let l = vol.get(a, b, c);
                assert!(l != 0, "vessel at {p} touches the outside at {res} mm");
                csf |= l == 6;
            }
            assert!(csf, "vessel at {p} has no CSF beside it at {res} mm");
        }
        println!("{res} mm: {cortical} cortical vessel voxels, all in CSF clefts");
        assert!(
            cortical as f64 * res.powi(3) > 500.0,
            "{cortical} cortical vessel voxels"
        );
    }
}

#[test]
fn entries_lie_at_a_range_of_sulcal_depths() {
    let scn = needleplan::Scenario::default();
    let prep = needleplan::sweep::prepare(&scn, None).expect("prepare the default scenario");
    let depths: Vec<f64> = prep
        .entries
        .iter()
        .map(|e| f64::from(e.sulcal_depth))
        .collect();
    let n = depths.len() as f64;
    let share = |lo: f64, hi: f64| depths.iter().filter(|&&d| d >= lo && d < hi).count() as f64 / n;
    let bins: Vec<f64> = (0..6)
        .map(|b| share(0.5 * b as f64, 0.5 * (b + 1) as f64))
        .collect();
    println!(
        "{} entries; sulcal depth shares per 0.5 mm from 0: {:?}",
        depths.len(),
        bins.iter()
            .map(|b| format!("{:.1} %", 100.0 * b))
            .collect::<Vec<_>>()
    );
    let max = depths.iter().copied().fold(0.0, f64::max);
    assert!(
        max <= scn.entry.max_sulcal_depth_mm + 1e-6,
        "entry at depth {max}"
    );
    // Crowns and the banks of the grooves: most on crowns, a sizeable share deeper,
    // spread over at least three half-millimetre bands beyond the first.
    assert!(share(0.0, 0.25) > 0.4, "crowns {:.2}", share(0.0, 0.25));
    assert!(share(0.5, 3.01) > 0.1, "banks {:.2}", share(0.5, 3.01));
    let bands = bins[1..].iter().filter(|&&b| b >= 0.02).count();
    assert!(
        bands >= 3,
        "depths in only {bands} bands beyond 0.5 mm: {bins:?}"
    );
}
