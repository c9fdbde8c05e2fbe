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
    let [nx, ny, nz] = vol.grid.dims;
    let mut out = Vec::new();
    for k in 1..nz - 1 {
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                if vol.get(i, j, k) != 1 {
                    continue;
                }
                let p = vol.grid.world([i, j, k]);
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
