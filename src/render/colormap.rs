//! Colour maps for figures: viridis (perceptually uniform) and the grey used for
//! entries with no feasible path.

/// sRGB colour used for entry points with no feasible path (D11). Neutral (r = g = b)
/// and darker than the cortex colour, so it cannot be mistaken for a viridis value.
pub const NO_PATH_GREY: [u8; 3] = [110, 110, 110];

/// Neutral light colour of cortex away from any entry point (warm, not grey).
pub const CORTEX_NEUTRAL: [u8; 3] = [236, 222, 200];

/// Viridis anchors at t = 0, 1/9, …, 1 (matplotlib's `viridis`, sampled at ten
/// evenly spaced points); interpolated linearly in sRGB between them.
const VIRIDIS: [[u8; 3]; 10] = [
    [0x44, 0x01, 0x54],
    [0x48, 0x28, 0x78],
    [0x3e, 0x49, 0x89],
    [0x31, 0x68, 0x8e],
    [0x26, 0x82, 0x8e],
    [0x1f, 0x9e, 0x89],
    [0x35, 0xb7, 0x79],
    [0x6e, 0xce, 0x58],
    [0xb5, 0xde, 0x2b],
    [0xfd, 0xe7, 0x25],
];

/// Viridis at `t` in [0, 1] (clamped; NaN maps to 0) as sRGB bytes.
pub fn viridis(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    std::array::from_fn(|c| (a[c] as f64 + (b[c] as f64 - a[c] as f64) * f).round() as u8)
}

/// The percentiles of [`ScalarMap::robust`].
pub const ROBUST_LOW: f64 = 0.02;
pub const ROBUST_HIGH: f64 = 0.98;

/// Maps values to colours over a fixed range `[lo, hi]`; `None` is [`NO_PATH_GREY`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScalarMap {
    pub lo: f64,
    pub hi: f64,
}

impl ScalarMap {
    /// A map over `[lo, hi]`; a degenerate range is widened by ±0.5 so it still works.
    pub fn new(lo: f64, hi: f64) -> Self {
        if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
            ScalarMap {
                lo: lo - 0.5,
                hi: lo + 0.5,
            }
        } else {
            ScalarMap { lo, hi }
        }
    }

    /// The range of the finite values among `values`, or `[0, 1]` when there are none.
    pub fn fit(values: &[Option<f64>]) -> Self {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.iter().flatten().filter(|v| v.is_finite()) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        if lo.is_finite() {
            Self::new(lo, hi)
        } else {
            Self::new(0.0, 1.0)
        }
    }

    /// The robust range of the finite values among `values`: their 2nd to 98th
    /// percentile (nearest rank), so a few extreme entries do not wash out the map;
    /// [`ScalarMap::fit`] when that range is empty. Values outside it take the end
    /// colours, and the colour bar marks that they exist ([`ScalarMap::beyond`]).
    pub fn robust(values: &[Option<f64>]) -> Self {
        let mut v: Vec<f64> = values
            .iter()
            .flatten()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        if v.len() < 2 {
            return Self::fit(values);
        }
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        let (lo, hi) = (rank(ROBUST_LOW), rank(ROBUST_HIGH));
        if hi > lo {
            Self::new(lo, hi)
        } else {
            Self::fit(values)
        }
    }

    /// Whether some finite value lies below and above the range.
    pub fn beyond(&self, values: &[Option<f64>]) -> (bool, bool) {
        let f = || values.iter().flatten().filter(|v| v.is_finite());
        (f().any(|&v| v < self.lo), f().any(|&v| v > self.hi))
    }

    /// Position of `v` in the range, in [0, 1].
    pub fn normalise(&self, v: f64) -> f64 {
        ((v - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0)
    }

    /// Colour of a value; `None` or non-finite gives [`NO_PATH_GREY`].
    pub fn color(&self, v: Option<f64>) -> [u8; 3] {
        match v {
            Some(v) if v.is_finite() => viridis(self.normalise(v)),
            _ => NO_PATH_GREY,
        }
    }
}

/// sRGB bytes to linear-free float RGBA (the renderer shades in sRGB space).
pub fn rgba_f32(c: [u8; 3], alpha: f32) -> [f32; 4] {
    [
        c[0] as f32 / 255.0,
        c[1] as f32 / 255.0,
        c[2] as f32 / 255.0,
        alpha,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn luma(c: [u8; 3]) -> f64 {
        0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64
    }

    #[test]
    fn viridis_ends_and_monotone_lightness() {
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        assert_eq!(viridis(1.0), VIRIDIS[9]);
        let mut prev = -1.0;
        for s in 0..=200 {
            let l = luma(viridis(s as f64 / 200.0));
            assert!(l > prev, "lightness not increasing at {s}");
            prev = l;
        }
    }

    #[test]
    fn no_path_is_grey_and_unlike_viridis() {
        let m = ScalarMap::new(0.0, 10.0);
        assert_eq!(m.color(None), NO_PATH_GREY);
        assert_eq!(m.color(Some(f64::NAN)), NO_PATH_GREY);
        for s in 0..=100 {
            let c = viridis(s as f64 / 100.0);
            let spread = c.iter().max().unwrap() - c.iter().min().unwrap();
            assert!(spread > 40, "viridis({s}) too grey: {c:?}");
        }
    }

    #[test]
    fn fit_ignores_none_and_degenerate_ranges_widen() {
        let m = ScalarMap::fit(&[None, Some(3.0), Some(-1.0), None]);
        assert_eq!((m.lo, m.hi), (-1.0, 3.0));
        let d = ScalarMap::fit(&[Some(2.0)]);
        assert!(d.hi > d.lo);
        assert_eq!(ScalarMap::fit(&[None]).lo, 0.0);
        // The robust range: 2nd and 98th percentile of 1..=100 are 2 and 98; the ends
        // beyond it are reported.
        let vals: Vec<Option<f64>> = (1..=100).map(|i| Some(i as f64)).chain([None]).collect();
        let r = ScalarMap::robust(&vals);
        assert_eq!((r.lo, r.hi), (2.0, 98.0));
        assert_eq!(r.beyond(&vals), (true, true));
        assert_eq!(ScalarMap::robust(&[Some(1.0), Some(1.0)]).lo, 0.5);
    }
}
