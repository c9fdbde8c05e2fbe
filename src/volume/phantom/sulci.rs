//! The phantom's sulci (D13): named, curved, branching clefts placed roughly where they
//! lie on a human brain (central, pre- and postcentral, frontal, intraparietal,
//! temporal, occipital sulci and the rami of the Sylvian fissure), with widths in mm,
//! floors 8–20 mm deep and arteries running along them inside the CSF.
//!
//! Each sulcus is a mid-line on the cerebral ellipsoid (left hemisphere; the right is
//! its mirror image), swept inward along the radius from the cerebrum's centre into a
//! sheet. A voxel belongs to the cleft when its centre lies within the half-width of
//! the sheet, measured across it: the half-open slab `[-h, h)` with
//! `2h = max(width, res · |across|∞)` is one voxel per grid column where the width is
//! below a voxel, so every cleft stays a connected wall-to-wall cut at 2 mm (a naive
//! digital plane, without 6-tunnels). The outer [`OPEN_DEPTH_MM`] of a cleft is
//! outside the brain (the open mouth of the sulcus), the rest is CSF.

use glam::DVec3;

use super::{surface_of, CEREBRUM_C};

/// Depth (mm) down to which a cleft is open (outside the brain mask); CSF below.
pub const OPEN_DEPTH_MM: f64 = 4.0;
/// Floor depth (mm) at a sulcus's two ends; it deepens to the sulcus's maximum midway.
pub const MIN_FLOOR_MM: f64 = 8.0;
/// Depth of a sulcal artery's axis above the local floor (mm).
pub const ARTERY_ABOVE_FLOOR_MM: f64 = 4.0;
/// Radius of the sulcal arteries (mm) before widening to stay connected on the grid.
pub const ARTERY_RADIUS_MM: f64 = 0.75;

/// The rounded shoulders of the gyri either side of a sulcus: within
/// [`SHOULDER_WIDTH_MM`] of a mid-line the surface drops by up to [`OPEN_DEPTH_MM`]
/// (a parabola in the distance), so a cleft opens into a groove at the surface.
pub const SHOULDER_WIDTH_MM: f64 = 5.0;

/// Depth (mm) of the surface at distance `d` (mm) from a sulcus's mid-line.
pub fn shoulder_mm(d: f64) -> f64 {
    let u = (1.0 - d / SHOULDER_WIDTH_MM).max(0.0);
    OPEN_DEPTH_MM * u * u
}

/// Amplitude and wavelength (mm) of the sideways wiggle laid over every mid-line.
const WIGGLE_AMP: f64 = 1.2;
const WIGGLE_LAMBDA: f64 = 17.0;
/// Spacing (mm) of the samples along a mid-line.
const STEP: f64 = 1.5;

/// One sulcus as written in the table: name, width and greatest floor depth (mm), the
/// stretch (fractions of its length) that carries an artery, and control points on or
/// near the left cerebral surface (MNI-like mm), through which a smooth curve runs.
struct Spec {
    name: &'static str,
    width: f64,
    max_depth: f64,
    artery: Option<(f64, f64)>,
    points: &'static [[f64; 3]],
}

/// The sulci of the left hemisphere, placed after the MNI152 brain by eye.
const SPECS: &[Spec] = &[
    Spec {
        name: "central",
        width: 2.2,
        max_depth: 20.0,
        artery: Some((0.1, 0.9)),
        points: &[
            [-4.0, -42.0, 77.0],
            [-16.0, -38.0, 75.0],
            [-28.0, -30.0, 70.0],
            [-36.0, -24.0, 64.0],
            [-42.0, -27.0, 57.0],
            [-50.0, -20.0, 47.0],
            [-58.0, -13.0, 35.0],
            [-63.0, -8.0, 22.0],
        ],
    },
    Spec {
        name: "superior precentral",
        width: 1.8,
        max_depth: 15.0,
        artery: Some((0.15, 0.85)),
        points: &[
            [-12.0, -21.0, 76.0],
            [-24.0, -15.0, 72.0],
            [-36.0, -10.0, 64.0],
            [-45.0, -6.0, 56.0],
        ],
    },
    Spec {
        name: "inferior precentral",
        width: 1.8,
        max_depth: 14.0,
        artery: None,
        points: &[
            [-50.0, -2.0, 50.0],
            [-56.0, 3.0, 40.0],
            [-61.0, 7.0, 28.0],
            [-63.0, 9.0, 16.0],
        ],
    },
    Spec {
        name: "postcentral",
        width: 1.8,
        max_depth: 16.0,
        artery: Some((0.15, 0.85)),
        points: &[
            [-10.0, -53.0, 76.0],
            [-24.0, -48.0, 71.0],
            [-38.0, -41.0, 62.0],
            [-50.0, -34.0, 50.0],
            [-58.0, -29.0, 38.0],
            [-63.0, -25.0, 26.0],
        ],
    },
    Spec {
        name: "superior frontal",
        width: 1.6,
        max_depth: 14.0,
        artery: Some((0.25, 0.85)),
        points: &[
            [-24.0, -15.0, 72.0],
            [-25.0, -2.0, 70.0],
            [-25.0, 12.0, 64.0],
            [-23.0, 26.0, 56.0],
            [-21.0, 40.0, 45.0],
            [-19.0, 52.0, 30.0],
        ],
    },
    Spec {
        name: "medial frontal",
        width: 1.2,
        max_depth: 9.0,
        artery: None,
        points: &[
            [-11.0, -4.0, 76.0],
            [-12.0, 12.0, 71.0],
            [-11.0, 28.0, 63.0],
            [-9.0, 42.0, 52.0],
        ],
    },
    Spec {
        name: "intermediate frontal",
        width: 1.2,
        max_depth: 10.0,
        artery: None,
        points: &[
            [-41.0, 3.0, 60.0],
            [-41.0, 15.0, 54.0],
            [-38.0, 29.0, 46.0],
            [-34.0, 43.0, 34.0],
        ],
    },
    Spec {
        name: "inferior frontal",
        width: 1.6,
        max_depth: 14.0,
        artery: Some((0.2, 0.7)),
        points: &[
            [-52.0, 0.0, 47.0],
            [-53.0, 12.0, 40.0],
            [-49.0, 26.0, 32.0],
            [-43.0, 40.0, 22.0],
            [-36.0, 50.0, 10.0],
        ],
    },
    Spec {
        name: "frontomarginal",
        width: 1.4,
        max_depth: 10.0,
        artery: None,
        points: &[[-10.0, 63.0, 18.0], [-24.0, 60.0, 12.0], [-36.0, 54.0, 4.0]],
    },
    Spec {
        name: "Sylvian anterior ascending ramus",
        width: 1.6,
        max_depth: 12.0,
        artery: None,
        points: &[[-57.0, 13.0, 2.0], [-56.0, 16.0, 12.0], [-54.0, 18.0, 22.0]],
    },
    Spec {
        name: "Sylvian anterior horizontal ramus",
        width: 1.6,
        max_depth: 12.0,
        artery: None,
        points: &[[-57.0, 11.0, -1.0], [-53.0, 21.0, -1.0], [-47.0, 30.0, 1.0]],
    },
    Spec {
        name: "Sylvian posterior ascending ramus",
        width: 1.8,
        max_depth: 14.0,
        artery: None,
        points: &[
            [-59.0, -38.0, 15.0],
            [-56.0, -45.0, 24.0],
            [-51.0, -51.0, 32.0],
        ],
    },
    Spec {
        name: "intraparietal",
        width: 2.0,
        max_depth: 18.0,
        artery: Some((0.1, 0.8)),
        points: &[
            [-46.0, -35.0, 52.0],
            [-40.0, -46.0, 56.0],
            [-34.0, -58.0, 55.0],
            [-30.0, -70.0, 48.0],
            [-28.0, -82.0, 36.0],
            [-27.0, -90.0, 24.0],
        ],
    },
    Spec {
        name: "superior parietal",
        width: 1.4,
        max_depth: 11.0,
        artery: None,
        points: &[
            [-8.0, -64.0, 72.0],
            [-18.0, -66.0, 66.0],
            [-29.0, -66.0, 54.0],
        ],
    },
    Spec {
        name: "intermediate (Jensen)",
        width: 1.4,
        max_depth: 11.0,
        artery: None,
        points: &[
            [-54.0, -58.0, 34.0],
            [-45.0, -61.0, 44.0],
            [-37.0, -62.0, 52.0],
        ],
    },
    Spec {
        name: "transverse occipital",
        width: 1.4,
        max_depth: 11.0,
        artery: None,
        points: &[
            [-12.0, -92.0, 40.0],
            [-22.0, -93.0, 32.0],
            [-32.0, -89.0, 22.0],
        ],
    },
    Spec {
        name: "inferior occipital",
        width: 1.4,
        max_depth: 10.0,
        artery: None,
        points: &[
            [-50.0, -80.0, -4.0],
            [-42.0, -90.0, -4.0],
            [-32.0, -98.0, -2.0],
        ],
    },
    Spec {
        name: "middle temporal",
        width: 1.4,
        max_depth: 10.0,
        artery: None,
        points: &[
            [-64.0, -8.0, -18.0],
            [-66.0, -26.0, -12.0],
            [-64.0, -44.0, -4.0],
            [-58.0, -60.0, 6.0],
        ],
    },
    Spec {
        name: "superior temporal",
        width: 2.0,
        max_depth: 18.0,
        artery: Some((0.1, 0.9)),
        points: &[
            [-56.0, 14.0, -18.0],
            [-62.0, 0.0, -12.0],
            [-65.0, -18.0, -4.0],
            [-64.0, -36.0, 6.0],
            [-58.0, -52.0, 18.0],
            [-50.0, -62.0, 30.0],
        ],
    },
    Spec {
        name: "inferior temporal",
        width: 1.5,
        max_depth: 12.0,
        artery: None,
        points: &[
            [-56.0, 4.0, -28.0],
            [-63.0, -14.0, -24.0],
            [-64.0, -34.0, -18.0],
            [-60.0, -52.0, -10.0],
            [-52.0, -70.0, -2.0],
        ],
    },
    Spec {
        name: "lateral occipital",
        width: 1.5,
        max_depth: 12.0,
        artery: None,
        points: &[
            [-48.0, -74.0, 16.0],
            [-42.0, -84.0, 12.0],
            [-34.0, -94.0, 8.0],
            [-24.0, -100.0, 6.0],
        ],
    },
    Spec {
        name: "parieto-occipital",
        width: 2.0,
        max_depth: 16.0,
        artery: None,
        points: &[
            [-2.0, -76.0, 54.0],
            [-10.0, -80.0, 52.0],
            [-19.0, -85.0, 47.0],
        ],
    },
];

/// A point of a sulcus's mid-line, as built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SulcusPoint {
    /// On the cerebral ellipsoid (mm, left hemisphere).
    pub surface: DVec3,
    /// Unit vector from `surface` towards the cerebrum's centre: the sheet runs along it.
    pub inward: DVec3,
    /// Unit normal of the sheet (across the cleft), tangent to the surface.
    pub across: DVec3,
    /// Depth (mm along `inward`) of the cleft's floor here.
    pub floor_mm: f64,
    /// Depth (mm along `inward`) of the artery's axis here, where the sulcus has one.
    pub artery_mm: Option<f64>,
}

/// A sulcus of the left hemisphere, as built.
#[derive(Clone, Debug, PartialEq)]
pub struct Sulcus {
    pub name: &'static str,
    /// Width of the cleft (mm), before widening to one voxel on coarse grids.
    pub width_mm: f64,
    /// Samples along the mid-line, about 1.5 mm apart.
    pub points: Vec<SulcusPoint>,
}

/// Catmull–Rom point between `p1` and `p2` at `t` in 0..1.
fn catmull_rom(p0: DVec3, p1: DVec3, p2: DVec3, p3: DVec3, t: f64) -> DVec3 {
    let (t2, t3) = (t * t, t * t * t);
    0.5 * ((2.0 * p1)
        + (p2 - p0) * t
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2
        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * t3)
}

/// Unit direction from `s` towards the cerebrum's centre.
fn inward_at(s: DVec3) -> DVec3 {
    (CEREBRUM_C - s).normalize()
}

/// The sheet normal at sample `i` of `pts` (the tangent crossed with the inward radius).
fn across_at(pts: &[DVec3], i: usize) -> DVec3 {
    let a = pts[i.saturating_sub(1)];
    let b = pts[(i + 1).min(pts.len() - 1)];
    (b - a).cross(inward_at(pts[i])).normalize()
}

/// The sulci of the left hemisphere as built: smooth curves through the table's
/// control points on the cerebral ellipsoid, with a gentle sideways wiggle, floors
/// from [`MIN_FLOOR_MM`] at the ends to the sulcus's maximum midway, and the artery
/// [`ARTERY_ABOVE_FLOOR_MM`] above the floor along its stretch.
pub fn sulci() -> Vec<Sulcus> {
    SPECS
        .iter()
        .enumerate()
        .map(|(n, spec)| {
            let ctrl: Vec<DVec3> = spec
                .points
                .iter()
                .map(|&p| surface_of(DVec3::from_array(p)))
                .collect();
            let m = ctrl.len();
            let mut curve = Vec::new();
            for i in 0..m - 1 {
                let (p0, p1, p2) = (ctrl[i.saturating_sub(1)], ctrl[i], ctrl[i + 1]);
                let p3 = ctrl[(i + 2).min(m - 1)];
                let steps = ((p2 - p1).length() / STEP).ceil().max(1.0) as usize;
                for s in 0..steps {
                    curve.push(surface_of(catmull_rom(
                        p0,
                        p1,
                        p2,
                        p3,
                        s as f64 / steps as f64,
                    )));
                }
            }
            curve.push(ctrl[m - 1]);
            // The wiggle: a sideways offset along the sheet normal, back onto the surface.
            let phase = 1.7 * n as f64;
            let mut arc = 0.0;
            let mut wiggled = Vec::with_capacity(curve.len());
            for i in 0..curve.len() {
                if i > 0 {
                    arc += (curve[i] - curve[i - 1]).length();
                }
                let w = WIGGLE_AMP * (std::f64::consts::TAU * arc / WIGGLE_LAMBDA + phase).sin();
                wiggled.push(surface_of(curve[i] + w * across_at(&curve, i)));
            }
            let mut lengths = vec![0.0];
            for w in wiggled.windows(2) {
                lengths.push(lengths[lengths.len() - 1] + (w[1] - w[0]).length());
            }
            let total = lengths[lengths.len() - 1].max(1e-9);
            let points = (0..wiggled.len())
                .map(|i| {
                    let t = lengths[i] / total;
                    let floor = MIN_FLOOR_MM
                        + (spec.max_depth - MIN_FLOOR_MM)
                            * (std::f64::consts::PI * t).sin().powf(0.6);
                    let artery_mm = spec
                        .artery
                        .filter(|&(a, b)| (a..=b).contains(&t))
                        .map(|_| floor - ARTERY_ABOVE_FLOOR_MM);
                    SulcusPoint {
                        surface: wiggled[i],
                        inward: inward_at(wiggled[i]),
                        across: across_at(&wiggled, i),
                        floor_mm: floor,
                        artery_mm,
                    }
                })
                .collect();
            Sulcus {
                name: spec.name,
                width_mm: spec.width,
                points,
            }
        })
        .collect()
}

/// What a point of the cerebrum is with respect to the sulci.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Cleft {
    None,
    /// In a cleft, below [`OPEN_DEPTH_MM`]: CSF.
    Csf,
    /// In a cleft's open mouth: outside the brain.
    Open,
    /// In a sulcal artery.
    Artery,
}

/// One piece of a sheet: the mid-line from `a` to `b` with its values at both ends.
struct Segment {
    a: DVec3,
    ab: DVec3,
    inv_len2: f64,
    across: DVec3,
    half_width: f64,
    floor: [f64; 2],
    artery: Option<[f64; 2]>,
}

/// The sulcal sheets at one resolution, binned by position on the surface.
pub struct Sheets {
    res: f64,
    artery_r: f64,
    /// Square of the farthest a voxel can lie from a segment (mm) and still be in its
    /// cleft, artery or shoulder.
    reach2: f64,
    segments: Vec<Segment>,
    bins: Vec<Vec<u32>>,
    lo: DVec3,
    dims: [usize; 3],
}

/// Bin size (mm) of the segment index.
const CELL: f64 = 3.0;
/// How far from a segment (mm on the surface) a voxel's surface point may lie and still
/// be in its cleft, artery or shoulder (the widest of these over the smallest radius
/// ratio where each occurs, with room to spare).
const REACH: f64 = 6.0;

impl Sheets {
    pub fn new(res: f64, artery_r: f64) -> Sheets {
        let mut segments = Vec::new();
        for s in sulci() {
            for w in s.points.windows(2) {
                let (p, q) = (w[0], w[1]);
                let ab = q.surface - p.surface;
                let across = ab
                    .cross(inward_at(0.5 * (p.surface + q.surface)))
                    .normalize();
                let inf_norm = across.abs().max_element();
                segments.push(Segment {
                    a: p.surface,
                    ab,
                    inv_len2: 1.0 / ab.length_squared().max(1e-12),
                    across,
                    half_width: 0.5 * s.width_mm.max(res * inf_norm),
                    floor: [p.floor_mm, q.floor_mm],
                    artery: p.artery_mm.zip(q.artery_mm).map(|(a, b)| [a, b]),
                });
            }
        }
        let lo = segments.iter().fold(DVec3::splat(f64::INFINITY), |m, s| {
            m.min(s.a).min(s.a + s.ab)
        }) - REACH;
        let hi = segments
            .iter()
            .fold(DVec3::splat(f64::NEG_INFINITY), |m, s| {
                m.max(s.a).max(s.a + s.ab)
            })
            + REACH;
        let n = |a: f64| ((a / CELL).ceil() as usize).max(1);
        let dims = [n(hi.x - lo.x), n(hi.y - lo.y), n(hi.z - lo.z)];
        let mut bins = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        let cell = |v: DVec3| -> [usize; 3] {
            let c = ((v - lo) / CELL).floor();
            [
                (c.x.max(0.0) as usize).min(dims[0] - 1),
                (c.y.max(0.0) as usize).min(dims[1] - 1),
                (c.z.max(0.0) as usize).min(dims[2] - 1),
            ]
        };
        for (idx, s) in segments.iter().enumerate() {
            let b = s.a + s.ab;
            let (c0, c1) = (cell(s.a.min(b) - REACH), cell(s.a.max(b) + REACH));
            for k in c0[2]..=c1[2] {
                for j in c0[1]..=c1[1] {
                    for i in c0[0]..=c1[0] {
                        bins[i + dims[0] * (j + dims[1] * k)].push(idx as u32);
                    }
                }
            }
        }
        let cleft2 = segments
            .iter()
            .map(|s| s.half_width * s.half_width)
            .fold(0.0, f64::max)
            + 0.25 * res * res;
        let reach2 = cleft2
            .max(artery_r * artery_r)
            .max(SHOULDER_WIDTH_MM * SHOULDER_WIDTH_MM);
        Sheets {
            res,
            artery_r,
            reach2,
            segments,
            bins,
            lo,
            dims,
        }
    }

    /// Classifies a point of the left hemisphere whose radial projection onto the
    /// cerebral ellipsoid is `s`, at `depth` mm below it, where distances shrink by
    /// `ratio` (its distance from the centre over that of `s`).
    pub fn classify(&self, s: DVec3, depth: f64, ratio: f64) -> Cleft {
        let c = ((s - self.lo) / CELL).floor();
        if c.min_element() < 0.0 {
            return Cleft::None;
        }
        let [i, j, k] = [c.x as usize, c.y as usize, c.z as usize];
        if i >= self.dims[0] || j >= self.dims[1] || k >= self.dims[2] {
            return Cleft::None;
        }
        let mut out = Cleft::None;
        let mut nearest2 = f64::INFINITY;
        for &idx in &self.bins[i + self.dims[0] * (j + self.dims[1] * k)] {
            let seg = &self.segments[idx as usize];
            let u = ((s - seg.a).dot(seg.ab) * seg.inv_len2).clamp(0.0, 1.0);
            let d = (s - (seg.a + u * seg.ab)) * ratio;
            let d2 = d.length_squared();
            nearest2 = nearest2.min(d2);
            // Beyond every cleft, artery and shoulder of this segment.
            if d2 >= self.reach2 {
                continue;
            }
            if let Some([a0, a1]) = seg.artery {
                let da = a0 + u * (a1 - a0);
                if d2 + (depth - da) * (depth - da) < self.artery_r * self.artery_r {
                    return Cleft::Artery;
                }
            }
            let floor = seg.floor[0] + u * (seg.floor[1] - seg.floor[0]);
            if depth >= floor || out == Cleft::Open {
                continue;
            }
            let across = d.dot(seg.across);
            let along = (d - across * seg.across).length();
            if (-seg.half_width..seg.half_width).contains(&across) && along <= 0.5 * self.res {
                out = out.max(if depth < OPEN_DEPTH_MM {
                    Cleft::Open
                } else {
                    Cleft::Csf
                });
            }
        }
        let nearest = nearest2.sqrt();
        if out == Cleft::None && depth < shoulder_mm(nearest) {
            return Cleft::Open;
        }
        out
    }
}
