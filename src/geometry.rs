//! Needle path primitives (D3): circular arcs `Curve(q_a, p)` and rigid lines
//! `Line(q_a, p)`, with numerically robust evaluation near zero curvature.
//!
//! An [`Arc`] leaves `start` along the unit tangent `head` and bends toward the unit
//! normal `normal` with curvature `kappa` (1/mm) for `length` mm. A straight arc has
//! `kappa = 0` and `normal = 0`. Points are evaluated with `sin(x)/x` forms, so no
//! expression divides by a tiny curvature.

use glam::DVec3;

/// `sin(x)/x`, exact at 0 and accurate for small `x` (Taylor series below 1e-4).
#[inline]
pub fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        let x2 = x * x;
        1.0 - x2 / 6.0 + x2 * x2 / 120.0
    } else {
        x.sin() / x
    }
}

/// A constant-curvature edge of a needle path (a circular arc or a straight segment).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Arc {
    /// Start point (world mm).
    pub start: DVec3,
    /// Unit tangent at the start.
    pub head: DVec3,
    /// Curvature (1/mm), ≥ 0.
    pub kappa: f64,
    /// Arc length (mm), ≥ 0.
    pub length: f64,
    /// Unit normal at the start, toward the centre of curvature; zero when straight.
    pub normal: DVec3,
}

impl Arc {
    /// `Curve(q_a, p)` (D3): the arc that leaves `start` tangent to `head` and passes
    /// through `p`. `None` when `p` is not ahead (chord · head ≤ 0) or `head` is not a
    /// usable direction. Curvature is eq. (4): κ = 2‖(p − a) × h‖ / ‖p − a‖²; the arc is
    /// straight (κ = 0) when `p` lies on the heading line (to 1e-12 relative).
    pub fn curve(start: DVec3, head: DVec3, p: DVec3) -> Option<Arc> {
        let hl = head.length();
        if !(hl > 0.0) || !hl.is_finite() {
            return None;
        }
        let h = head / hl;
        let c = p - start;
        let along = c.dot(h);
        if !(along > 0.0) {
            return None;
        }
        let cl2 = c.length_squared();
        let cl = cl2.sqrt();
        let perp = c - along * h;
        let pl = perp.length();
        if pl <= 1e-12 * cl {
            return Some(Arc {
                start,
                head: h,
                kappa: 0.0,
                length: cl,
                normal: DVec3::ZERO,
            });
        }
        // α = angle between heading and chord, in (0, π/2); the tangent turns by 2α.
        let alpha = pl.atan2(along);
        let kappa = 2.0 * pl / cl2;
        // length = 2α/κ = |c| · α / sin α (robust as α → 0).
        let length = cl * alpha / (pl / cl);
        Some(Arc {
            start,
            head: h,
            kappa,
            length,
            normal: perp / pl,
        })
    }

    /// `Line(q_a, p)`: the straight segment from `start` to `p` (ignores any heading).
    /// When `p == start` the arc has length 0 and heading +x.
    pub fn line(start: DVec3, p: DVec3) -> Arc {
        let c = p - start;
        let l = c.length();
        let head = if l > 0.0 { c / l } else { DVec3::X };
        Arc {
            start,
            head,
            kappa: 0.0,
            length: l,
            normal: DVec3::ZERO,
        }
    }

    /// True when the arc is straight.
    #[inline]
    pub fn is_straight(&self) -> bool {
        self.kappa == 0.0
    }

    /// Point at arc length `s` (any real `s`: the circle or line is extended).
    #[inline]
    pub fn point_at(&self, s: f64) -> DVec3 {
        // With t = κs/2: sin(κs)/κ = s·sinc(t)·cos t and (1 − cos κs)/κ = s·sin t·sinc(t),
        // from one sine and cosine of t.
        let t = 0.5 * self.kappa * s;
        let (st, ct) = t.sin_cos();
        let sc = if t.abs() < 1e-4 {
            let t2 = t * t;
            1.0 - t2 / 6.0 + t2 * t2 / 120.0
        } else {
            st / t
        };
        self.start + self.head * (s * sc * ct) + self.normal * (s * st * sc)
    }

    /// The points at arc lengths `first`, `first` + `ds`, `first` + 2·`ds`, … (without
    /// end: the caller stops), from four sines for the whole walk (of the step angle, the
    /// first point's angle and their halves): the turning angle advances by κ·ds per
    /// step by the angle-addition formulas, with 1 − cos kept in its own stable form.
    /// Point k equals [`Self::point_at`] of its arc length to within
    /// (k + 1)·2e-15 + 1e-13 mm (`tests/geometry.rs`).
    pub fn walk(&self, first: f64, ds: f64) -> ArcWalk {
        let d = self.kappa * ds;
        let h = (0.5 * d).sin();
        let t = self.kappa * first;
        let ht = (0.5 * t).sin();
        ArcWalk {
            start: self.start,
            head: self.head,
            normal: self.normal,
            kappa: self.kappa,
            first,
            ds,
            k: 0,
            sin_d: d.sin(),
            vers_d: 2.0 * h * h,
            sin: t.sin(),
            vers: 2.0 * ht * ht,
        }
    }

    /// Unit tangent at arc length `s`.
    #[inline]
    pub fn tangent_at(&self, s: f64) -> DVec3 {
        let x = self.kappa * s;
        self.head * x.cos() + self.normal * x.sin()
    }

    /// Unit normal (toward the centre) at arc length `s`; zero when straight.
    #[inline]
    pub fn normal_at(&self, s: f64) -> DVec3 {
        let x = self.kappa * s;
        self.normal * x.cos() - self.head * x.sin()
    }

    /// End point.
    #[inline]
    pub fn end(&self) -> DVec3 {
        self.point_at(self.length)
    }

    /// Unit tangent at the end (= the start heading reflected about the chord).
    #[inline]
    pub fn end_heading(&self) -> DVec3 {
        self.tangent_at(self.length).normalize()
    }

    /// Splits at arc length `s` (clamped to `[0, length]`) into two arcs on the same
    /// circle: `[0, s]` and `[s, length]`.
    pub fn split_at(&self, s: f64) -> (Arc, Arc) {
        let s = s.clamp(0.0, self.length);
        let first = Arc { length: s, ..*self };
        let second = Arc {
            start: self.point_at(s),
            head: self.tangent_at(s).normalize(),
            kappa: self.kappa,
            length: self.length - s,
            normal: if self.is_straight() {
                DVec3::ZERO
            } else {
                self.normal_at(s).normalize()
            },
        };
        (first, second)
    }

    /// Polyline through the arc with segments no longer than `spacing` mm (both ends
    /// included; at least two points).
    pub fn sample(&self, spacing: f64) -> Vec<DVec3> {
        let n = if spacing > 0.0 && self.length > 0.0 {
            ((self.length / spacing).ceil() as usize).max(1)
        } else {
            1
        };
        (0..=n)
            .map(|i| self.point_at(self.length * i as f64 / n as f64))
            .collect()
    }
}

/// A G1 biarc: two arcs from `p0` (tangent `t0`) to `p1` (tangent `t1`), meeting with
/// a common tangent. Of the one-parameter family (tangent lengths α at `p0` and λ·α at
/// `p1`), the shortest whose two curvatures are ≤ `kappa_max` is returned, over
/// λ ∈ {1, 1/2, 2, 1/4, 4} (ties: the earlier λ). `None` when none qualifies, when an
/// arc would turn by π or more, or when a tangent is unusable.
///
/// Construction: with control points q0 = p0 + α·t0 and q1 = p1 − λα·t1 and
/// ‖q1 − q0‖ = (1 + λ)α, the joint is q0 + α·(q1 − q0)/‖q1 − q0‖; α solves
/// 2λ(1 − t0·t1)·α² + 2(v·(t0 + λ t1))·α − ‖v‖² = 0 (v = p1 − p0), positive root.
/// The first arc is `Curve(p0, t0, joint)`; the second is `Curve(joint, the first arc's
/// end tangent, p1)`, so the inner joint is G1 to rounding, and its end tangent equals
/// `t1` up to rounding.
pub fn biarc(p0: DVec3, t0: DVec3, p1: DVec3, t1: DVec3, kappa_max: f64) -> Option<(Arc, Arc)> {
    let t0 = t0.try_normalize()?;
    let t1 = t1.try_normalize()?;
    let v = p1 - p0;
    let v2 = v.length_squared();
    if !(v2 > 0.0) || !v2.is_finite() {
        return None;
    }
    let mut best: Option<(f64, (Arc, Arc))> = None;
    for lambda in [1.0, 0.5, 2.0, 0.25, 4.0] {
        let w = t0 + lambda * t1;
        let a = 2.0 * lambda * (1.0 - t0.dot(t1));
        let b = v.dot(w);
        let alpha = if a <= 1e-12 {
            // Parallel tangents: the quadratic term vanishes.
            if b > 0.0 {
                v2 / (2.0 * b)
            } else {
                continue;
            }
        } else {
            (-b + (b * b + a * v2).sqrt()) / a
        };
        if !(alpha > 0.0) || !alpha.is_finite() {
            continue;
        }
        let q0 = p0 + alpha * t0;
        let q1 = p1 - lambda * alpha * t1;
        let Some(tm) = (q1 - q0).try_normalize() else {
            continue;
        };
        // The tangent may turn by less than π on each arc.
        if t0.dot(tm) <= -1.0 + 1e-9 || tm.dot(t1) <= -1.0 + 1e-9 {
            continue;
        }
        let pm = q0 + alpha * tm;
        // Curvature pre-checks before any arc is built (most tangent pairs fail here): the
        // first arc's κ = 2‖c⊥‖/‖c‖² as `Arc::curve` computes it; the second's with the
        // joint tangent `tm` (the first arc's end tangent up to rounding), skipped for a
        // chord under 0.01 mm. The margins (1e-9 relative, 1e-12 /mm) exceed rounding, so
        // a pair rejected here fails the checks on the built arcs too.
        let too_bent = |from: DVec3, h: DVec3, to: DVec3, min_chord2: f64| {
            let c = to - from;
            let c2 = c.length_squared();
            let along = c.dot(h);
            along > 0.0
                && c2 > min_chord2
                && 2.0 * (c - along * h).length() / c2 > kappa_max * (1.0 + 1e-9) + 1e-12
        };
        if too_bent(p0, t0, pm, 0.0) || too_bent(pm, tm, p1, 1e-4) {
            continue;
        }
        let Some(a1) = Arc::curve(p0, t0, pm) else {
            continue;
        };
        let Some(a2) = Arc::curve(pm, a1.end_heading(), p1) else {
            continue;
        };
        if a1.kappa > kappa_max || a2.kappa > kappa_max {
            continue;
        }
        // The second arc must arrive along t1 (it does, but for rounding).
        if a2.end_heading().dot(t1) < 1.0 - 1e-9 {
            continue;
        }
        let len = a1.length + a2.length;
        if best.as_ref().is_none_or(|(l, _)| len < *l) {
            best = Some((len, (a1, a2)));
        }
    }
    best.map(|(_, b)| b)
}

/// The points of [`Arc::walk`].
#[derive(Clone, Debug)]
pub struct ArcWalk {
    start: DVec3,
    head: DVec3,
    normal: DVec3,
    kappa: f64,
    first: f64,
    ds: f64,
    /// Points returned so far.
    k: u64,
    /// sin and 1 − cos of the step angle κ·ds.
    sin_d: f64,
    vers_d: f64,
    /// sin and 1 − cos of the angle at the next point.
    sin: f64,
    vers: f64,
}

impl Iterator for ArcWalk {
    type Item = DVec3;

    #[inline]
    fn next(&mut self) -> Option<DVec3> {
        let k = self.k;
        self.k += 1;
        if self.kappa == 0.0 {
            return Some(self.start + self.head * (self.first + self.ds * k as f64));
        }
        let r = 1.0 / self.kappa;
        let p = self.start + self.head * (self.sin * r) + self.normal * (self.vers * r);
        let (s, v) = (self.sin, self.vers);
        let cos_d = 1.0 - self.vers_d;
        // sin(θ + δ) = sin θ cos δ + cos θ sin δ; 1 − cos(θ + δ) = (1 − cos θ) cos δ
        // + (1 − cos δ) + sin θ sin δ (no cancellation for small angles).
        self.sin = s * cos_d + (1.0 - v) * self.sin_d;
        self.vers = v * cos_d + self.vers_d + s * self.sin_d;
        Some(p)
    }
}
