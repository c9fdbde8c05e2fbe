//! Property tests of the arc primitives (D3): end point, eq. (4), tangents, splits.

use glam::DVec3;
use needleplan::geometry::Arc;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

mod common;
use common::rand_unit;

fn rand_point(rng: &mut Pcg64Mcg, scale: f64) -> DVec3 {
    rand_unit(rng) * rng.random::<f64>() * scale
}

#[test]
fn curve_hits_target_with_eq4_curvature_and_start_tangent() {
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut checked = 0;
    for _ in 0..2000 {
        let a = rand_point(&mut rng, 50.0);
        let h = rand_unit(&mut rng);
        let p = a + rand_point(&mut rng, 40.0);
        let c = p - a;
        match Arc::curve(a, h, p) {
            None => assert!(c.dot(h) <= 0.0, "ahead point refused"),
            Some(arc) => {
                assert!(c.dot(h) > 0.0);
                let err = (arc.end() - p).length();
                assert!(err < 1e-9 * (1.0 + c.length()), "end {err}");
                let k4 = 2.0 * c.cross(h).length() / c.length_squared();
                assert!(
                    (arc.kappa - k4).abs() <= 1e-9 * (1.0 + k4),
                    "{} vs {k4}",
                    arc.kappa
                );
                assert!((arc.tangent_at(0.0) - h).length() < 1e-12);
                // End heading is the start heading reflected about the chord.
                let u = c.normalize();
                let refl = 2.0 * h.dot(u) * u - h;
                assert!((arc.end_heading() - refl).length() < 1e-9);
                // Points stay on the circle: |point − centre| = 1/κ.
                if arc.kappa > 1e-6 {
                    let centre = a + arc.normal / arc.kappa;
                    for i in 0..=8 {
                        let s = arc.length * i as f64 / 8.0;
                        let r = (arc.point_at(s) - centre).length();
                        assert!((r * arc.kappa - 1.0).abs() < 1e-9);
                    }
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 500);
}

#[test]
fn straight_and_nearly_straight_arcs_are_robust() {
    let a = DVec3::new(1.0, 2.0, 3.0);
    let h = DVec3::new(0.0, 0.0, 1.0);
    let s = Arc::curve(a, h, a + 10.0 * h).unwrap();
    assert_eq!(s.kappa, 0.0);
    assert!((s.length - 10.0).abs() < 1e-12);
    assert!((s.end() - (a + 10.0 * h)).length() < 1e-12);
    for eps in [1e-3, 1e-6, 1e-9, 1e-11] {
        let p = a + 10.0 * h + DVec3::new(eps, 0.0, 0.0);
        let arc = Arc::curve(a, h, p).unwrap();
        assert!((arc.end() - p).length() < 1e-10, "eps {eps}");
        assert!(arc.kappa.is_finite() && arc.length.is_finite());
        assert!((arc.length - 10.0).abs() < 1e-3);
    }
    let l = Arc::line(a, DVec3::new(4.0, 6.0, 3.0));
    assert_eq!(l.kappa, 0.0);
    assert!((l.length - 5.0).abs() < 1e-12);
    assert!((l.end() - DVec3::new(4.0, 6.0, 3.0)).length() < 1e-12);
    assert!(Arc::curve(a, h, a - h).is_none());
    assert!(
        Arc::curve(a, h, a + DVec3::X).is_none(),
        "perpendicular is not ahead"
    );
}

#[test]
fn split_arcs_reproduce_the_original() {
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    for _ in 0..500 {
        let a = rand_point(&mut rng, 50.0);
        let h = rand_unit(&mut rng);
        let Some(arc) = Arc::curve(a, h, a + rand_point(&mut rng, 40.0)) else {
            continue;
        };
        let s = rng.random::<f64>() * arc.length;
        let (p, q) = arc.split_at(s);
        assert!((p.length + q.length - arc.length).abs() < 1e-12);
        assert!((p.end() - q.start).length() < 1e-9);
        assert!(
            (p.end_heading() - q.head).length() < 1e-9,
            "G1 at the split"
        );
        for i in 0..=10 {
            let t = arc.length * i as f64 / 10.0;
            let (pt, tg) = if t <= s {
                (p.point_at(t), p.tangent_at(t))
            } else {
                (q.point_at(t - s), q.tangent_at(t - s))
            };
            assert!((pt - arc.point_at(t)).length() < 1e-9);
            assert!((tg - arc.tangent_at(t)).length() < 1e-9);
        }
        assert_eq!(q.kappa, arc.kappa);
    }
}

#[test]
fn sample_spacing_and_ends() {
    let arc = Arc::curve(DVec3::ZERO, DVec3::Z, DVec3::new(5.0, 0.0, 20.0)).unwrap();
    let pts = arc.sample(1.0);
    assert!((pts[0] - DVec3::ZERO).length() < 1e-12);
    assert!((pts.last().unwrap() - arc.end()).length() < 1e-12);
    for w in pts.windows(2) {
        assert!((w[1] - w[0]).length() <= 1.0 + 1e-12);
    }
}

#[test]
fn biarcs_join_two_poses_g1_within_the_curvature_bound() {
    // Over many random pose pairs: when a biarc is returned, it starts at p0 along t0,
    // its two arcs meet in position and tangent, it ends at p1 along t1, and both
    // curvatures are within the bound. Far, nearly aligned poses must get one.
    let mut rng = Pcg64Mcg::seed_from_u64(17);
    let (mut found, mut easy) = (0, 0);
    for i in 0..4000 {
        let p0 = rand_point(&mut rng, 30.0);
        let t0 = rand_unit(&mut rng);
        let (p1, t1, must) = if i % 2 == 0 {
            // An easy pair: 40–60 mm ahead, a few mm aside, tangent within 10°.
            let side = rand_unit(&mut rng);
            let side = (side - side.dot(t0) * t0).normalize_or_zero();
            let p1 = p0 + t0 * rng.random_range(40.0..60.0) + side * rng.random_range(0.0..2.0);
            let t1 = (t0 + rand_unit(&mut rng) * rng.random_range(0.0..0.08)).normalize();
            (p1, t1, true)
        } else {
            (rand_point(&mut rng, 60.0), rand_unit(&mut rng), false)
        };
        let kmax = 0.025;
        let Some((a, b)) = needleplan::geometry::biarc(p0, t0, p1, t1, kmax) else {
            assert!(!must, "no biarc for an easy pair {p0} {t0} → {p1} {t1}");
            continue;
        };
        found += 1;
        easy += usize::from(must);
        assert!(a.start.distance(p0) < 1e-12 && a.head.dot(t0) > 1.0 - 1e-12);
        assert!(
            a.end().distance(b.start) < 1e-9,
            "joint gap {}",
            a.end().distance(b.start)
        );
        assert!(a.end_heading().dot(b.head) > 1.0 - 1e-12, "joint not G1");
        assert!(
            b.end().distance(p1) < 1e-8,
            "end off by {}",
            b.end().distance(p1)
        );
        let ang = b.end_heading().dot(t1).clamp(-1.0, 1.0).acos();
        assert!(ang < 1e-6, "end tangent off by {ang} rad");
        assert!(a.kappa <= kmax && b.kappa <= kmax);
    }
    assert_eq!(easy, 2000);
    assert!(found > 2000, "{found}");
}

/// The biarc of `geometry::biarc`'s documented construction, built for every λ with no
/// shortcut: the reference its curvature pre-checks must not change.
fn biarc_reference(p0: DVec3, t0: DVec3, p1: DVec3, t1: DVec3, kmax: f64) -> Option<(Arc, Arc)> {
    let (t0, t1) = (t0.normalize(), t1.normalize());
    let v = p1 - p0;
    let mut best: Option<(f64, (Arc, Arc))> = None;
    for lambda in [1.0, 0.5, 2.0, 0.25, 4.0] {
        let a = 2.0 * lambda * (1.0 - t0.dot(t1));
        let b = v.dot(t0 + lambda * t1);
        let alpha = if a <= 1e-12 {
            if b > 0.0 {
                v.length_squared() / (2.0 * b)
            } else {
                continue;
            }
        } else {
            (-b + (b * b + a * v.length_squared()).sqrt()) / a
        };
        if !(alpha > 0.0 && alpha.is_finite()) {
            continue;
        }
        let q0 = p0 + alpha * t0;
        let Some(tm) = (p1 - lambda * alpha * t1 - q0).try_normalize() else {
            continue;
        };
        if t0.dot(tm) <= -1.0 + 1e-9 || tm.dot(t1) <= -1.0 + 1e-9 {
            continue;
        }
        let pm = q0 + alpha * tm;
        let Some(a1) = Arc::curve(p0, t0, pm) else {
            continue;
        };
        let Some(a2) = Arc::curve(pm, a1.end_heading(), p1) else {
            continue;
        };
        if a1.kappa > kmax || a2.kappa > kmax || a2.end_heading().dot(t1) < 1.0 - 1e-9 {
            continue;
        }
        let len = a1.length + a2.length;
        if best.as_ref().is_none_or(|(l, _)| len < *l) {
            best = Some((len, (a1, a2)));
        }
    }
    best.map(|(_, b)| b)
}

#[test]
fn the_biarcs_curvature_prechecks_change_no_biarc() {
    // Pairs of every kind: random, nearly aligned, and bent near the curvature bound
    // (where the pre-checks reject some λ and keep others).
    let mut rng = Pcg64Mcg::seed_from_u64(188);
    let (mut some, mut none) = (0, 0);
    for i in 0..20000 {
        let p0 = rand_point(&mut rng, 30.0);
        let t0 = rand_unit(&mut rng);
        let (p1, t1) = match i % 3 {
            0 => (rand_point(&mut rng, 60.0), rand_unit(&mut rng)),
            1 => {
                let p1 = p0
                    + t0 * rng.random_range(5.0..70.0)
                    + rand_unit(&mut rng) * rng.random_range(0.0..8.0);
                (
                    p1,
                    (t0 + rand_unit(&mut rng) * rng.random_range(0.0..0.6)).normalize(),
                )
            }
            _ => {
                // Along a circle of curvature near the bound, then a small perturbation.
                let k = 0.025 * rng.random_range(0.8..1.2);
                let n = rand_unit(&mut rng);
                let n = (n - n.dot(t0) * t0).normalize();
                let arc = Arc {
                    start: p0,
                    head: t0,
                    kappa: k,
                    length: rng.random_range(5.0..60.0),
                    normal: n,
                };
                (arc.end() + rand_unit(&mut rng) * 0.3, arc.end_heading())
            }
        };
        let got = needleplan::geometry::biarc(p0, t0, p1, t1, 0.025);
        let want = biarc_reference(p0, t0, p1, t1, 0.025);
        assert_eq!(got, want, "pair {p0} {t0} → {p1} {t1}");
        if got.is_some() {
            some += 1
        } else {
            none += 1
        }
    }
    assert!(some > 3000 && none > 3000, "{some} biarcs, {none} without");
}

#[test]
fn a_walk_along_an_arc_stays_on_its_points() {
    // `Arc::walk` advances the angle by the addition formulas instead of a sine and
    // cosine per point; over many seeds (curvatures from 0 to well past κ_max, negative
    // first arc lengths as the element grid gives them, walks of up to 2000 steps) point
    // k stays within (k + 1)·2e-15 + 1e-13 mm of `point_at` of its arc length.
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    let mut worst = 0.0f64;
    for seed in 0..400 {
        let a = rand_point(&mut rng, 50.0);
        let h = rand_unit(&mut rng);
        let t = a + h + rand_point(&mut rng, 40.0);
        let Some(mut arc) = Arc::curve(a, h, t) else {
            continue;
        };
        if seed % 5 == 0 {
            arc = Arc::line(a, a + h * 30.0);
        }
        arc.length = 10.0 + 90.0 * rng.random::<f64>();
        let ds = 0.05 + rng.random::<f64>();
        let first = -0.5 * ds + rng.random::<f64>() * ds;
        let n = (arc.length / ds).ceil() as usize + 1;
        for (k, p) in arc.walk(first, ds).take(n).enumerate() {
            let s = first + ds * k as f64;
            let e = (p - arc.point_at(s)).length();
            worst = worst.max(e);
            let tol = (k + 1) as f64 * 2e-15 + 1e-13;
            assert!(
                e < tol,
                "seed {seed}: point {k} of {n} off by {e} mm (κ {})",
                arc.kappa
            );
        }
    }
    eprintln!("largest distance to point_at: {worst:e} mm");
}
