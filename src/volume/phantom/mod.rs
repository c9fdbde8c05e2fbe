//! The built-in procedural brain phantom (D13): a deterministic label volume in an
//! MNI-like frame with the structures a DBS planner meets.
//!
//! Frame: RAS+ millimetres, axis-aligned voxels whose centres sit at
//! `(-90, -126, -72) + res * (i, j, k)`, covering x −90..90, y −126..90, z −72..108 like
//! MNI152 (2 mm: 91×109×91 voxels; 1 mm: 181×217×181).
//!
//! Labels (as in `mni-dbs`): 0 outside, 1 parenchyma, 2 ventricles, 3 vessels, 4 STN,
//! 5 fornix, 6 CSF (sulci below their open mouths, midline and Sylvian fissures). Where
//! structures overlap the later one of 1, 6, 2, 3, 5, 4 wins, as in the real atlas.
//!
//! Built in two passes: every voxel is first classified analytically (brain mask with
//! its lobes, the named sulci of [`sulci`] with their open mouths, CSF and arteries, the
//! fissures), in parallel over z slices; then the deep structures (ventricles, deep
//! veins and arteries, fornix, STN) are stamped as tubes and ellipsoids. No randomness
//! is used: the sulci come from a fixed table of control points, so every call gives the
//! same bytes.

use glam::DVec3;
use rayon::prelude::*;

use super::{Grid, LabelVolume, Volume};

mod sulci;
pub use sulci::{
    shoulder_mm, sulci, Sulcus, SulcusPoint, ARTERY_RADIUS_MM, MIN_FLOOR_MM, OPEN_DEPTH_MM,
    SHOULDER_WIDTH_MM,
};
use sulci::{Cleft, Sheets};

/// Label values of the phantom (same as the `mni-dbs` atlas).
pub const OUTSIDE: u32 = 0;
pub const PARENCHYMA: u32 = 1;
pub const VENTRICLE: u32 = 2;
pub const VESSEL: u32 = 3;
pub const STN: u32 = 4;
pub const FORNIX: u32 = 5;
pub const CSF: u32 = 6;

/// Centre of the left STN (mm); the right one is its mirror image.
pub const STN_LEFT_CENTRE: DVec3 = DVec3::new(-11.0, -13.0, -7.0);
/// Mammillary body centres (mm), where the fornix columns end.
pub const MAMMILLARY: [DVec3; 2] = [DVec3::new(-2.4, -7.9, -14.7), DVec3::new(2.4, -7.9, -14.7)];

/// World position of voxel (0, 0, 0)'s centre.
const ORIGIN: DVec3 = DVec3::new(-90.0, -126.0, -72.0);
/// Extent of the grid beyond the origin (mm).
const EXTENT: DVec3 = DVec3::new(180.0, 216.0, 180.0);

/// Cerebrum ellipsoid: centre and semi-axes (upper and lower half differ in z).
const CEREBRUM_C: DVec3 = DVec3::new(0.0, -18.0, 18.0);
const CEREBRUM_A: f64 = 68.0;
const CEREBRUM_B: f64 = 84.0;
const CEREBRUM_TOP: f64 = 60.0;
const CEREBRUM_BOTTOM: f64 = 44.0;

/// Priority of each label when structures overlap (higher wins); `None` for outside.
fn rank(label: u32) -> u8 {
    match label {
        PARENCHYMA => 1,
        CSF => 2,
        VENTRICLE => 3,
        VESSEL => 4,
        FORNIX => 5,
        STN => 6,
        _ => 0,
    }
}

/// Generates the phantom at `resolution_mm` (1 or 2) in an MNI-like frame.
///
/// Other values are accepted (clamped to 1..=4 mm; non-finite gives 2 mm) so the
/// function never panics; scenarios and the CLI only allow 1 and 2.
pub fn generate(resolution_mm: f64) -> LabelVolume {
    let res = if resolution_mm.is_finite() {
        resolution_mm.clamp(1.0, 4.0)
    } else {
        2.0
    };
    let n = |e: f64| (e / res).floor() as usize + 1;
    let dims = [n(EXTENT.x), n(EXTENT.y), n(EXTENT.z)];
    let grid = Grid::axis_aligned(dims, DVec3::splat(res), ORIGIN);
    let [nx, ny, _] = dims;
    let mut data = vec![OUTSIDE; grid.len()];
    let shape = Shape::new(res);
    data.par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, slice)| {
            for j in 0..ny {
                for i in 0..nx {
                    let p = ORIGIN + res * DVec3::new(i as f64, j as f64, k as f64);
                    slice[i + nx * j] = shape.base_label(p);
                }
            }
        });
    let mut vol = Volume { grid, data };
    let mut st = Stamper { vol: &mut vol, res };
    for side in [-1.0, 1.0] {
        lateral_ventricle(&mut st, side);
    }
    third_and_fourth_ventricles(&mut st);
    deep_vessels(&mut st);
    for side in [-1.0, 1.0] {
        fornix(&mut st, side);
        stn(&mut st, side);
    }
    vol
}

/// Where the ray from the cerebrum's centre through `p` meets the cerebral ellipsoid.
fn surface_of(p: DVec3) -> DVec3 {
    let q = p - CEREBRUM_C;
    CEREBRUM_C + q / ellipsoid_radius(q).max(1e-12)
}

/// Lobes laid over the cerebral ellipsoid: (unit direction from the centre, left side;
/// relative change of the radius; angular reach, as a chord of the unit sphere). The
/// temporal lobe reaches lower, the frontal base rises, the occipital lobe comes down
/// over the cerebellum, and the parietal lobes are wider than the frontal ones.
const LOBES: [([f64; 3], f64, f64); 5] = [
    ([-0.5517, -0.0502, -0.8325], 0.22, 0.63),
    ([-0.2999, 0.5498, -0.7796], -0.15, 0.63),
    ([-0.3030, -0.8081, -0.5051], 0.08, 0.63),
    ([-0.9023, -0.3509, 0.2506], 0.05, 0.81),
    ([-0.8071, 0.5549, 0.2018], -0.05, 0.72),
];

/// The largest factor by which [`LOBES`] scale a ray (1 + the positive amplitudes).
const LOBES_MAX: f64 = 1.35;
const _: () = {
    let mut sum = 1.0;
    let mut i = 0;
    while i < LOBES.len() {
        if LOBES[i].1 > 0.0 {
            sum += LOBES[i].1;
        }
        i += 1;
    }
    assert!(
        sum <= LOBES_MAX,
        "LOBES_MAX is below the lobes' largest scale"
    );
};

/// The ellipsoid's own "radius" of `q`, before the lobes.
fn plain_ellipsoid_radius(q: DVec3) -> f64 {
    let c = if q.z >= 0.0 {
        CEREBRUM_TOP
    } else {
        CEREBRUM_BOTTOM
    };
    DVec3::new(q.x / CEREBRUM_A, q.y / CEREBRUM_B, q.z / c).length()
}

/// The cerebrum's "radius" of `q` (relative to its centre): 1 on its surface, which
/// is an ellipsoid (flatter below) scaled along each ray by [`LOBES`], each a smooth
/// bump `amp · (1 − (chord / reach)²)²` on the sphere of directions.
fn ellipsoid_radius(q: DVec3) -> f64 {
    let e = plain_ellipsoid_radius(q);
    let len = q.length();
    if len < 1e-9 {
        return e;
    }
    let u = DVec3::new(-q.x.abs(), q.y, q.z) / len;
    let mut scale = 1.0;
    for &(dir, amp, reach) in &LOBES {
        // Squared chord between the two unit vectors.
        let chord2 = 2.0 - 2.0 * u.dot(DVec3::from_array(dir));
        let f = 1.0 - chord2 / (reach * reach);
        if f > 0.0 {
            scale += amp * f * f;
        }
    }
    e / scale
}

/// Width (mm) of the Sylvian fissure.
const SYLVIAN_WIDTH_MM: f64 = 3.0;
/// Deepest point below the surface (mm) that a sulcus can reach.
const SHELL_MM: f64 = 22.0;

/// The analytic part: brain mask, sulci, fissures and sulcal arteries.
struct Shape {
    res: f64,
    /// Half-width of the Sylvian fissure (mm).
    sylvian_hw: f64,
    sheets: Sheets,
}

impl Shape {
    fn new(res: f64) -> Self {
        Shape {
            res,
            // A horizontal-ish slab: one voxel per column at least.
            sylvian_hw: 0.5 * SYLVIAN_WIDTH_MM.max(res),
            sheets: Sheets::new(res, tube_radius(ARTERY_RADIUS_MM, res)),
        }
    }

    fn base_label(&self, p: DVec3) -> u32 {
        let q = p - CEREBRUM_C;
        // The lobes scale a ray by at most LOBES_MAX, so beyond that the point is out.
        let re = if plain_ellipsoid_radius(q) < LOBES_MAX {
            ellipsoid_radius(q)
        } else {
            f64::INFINITY
        };
        let in_cerebrum = re < 1.0;
        let in_cerebellum = (p - DVec3::new(0.0, -58.0, -40.0)) / DVec3::new(48.0, 28.0, 20.0);
        let in_cerebellum = in_cerebellum.length_squared() < 1.0;
        let in_stem = dist_to_segment(
            p,
            DVec3::new(0.0, -18.0, -12.0),
            DVec3::new(0.0, -36.0, -68.0),
        ) < 11.0;
        if !(in_cerebrum || in_cerebellum || in_stem) {
            return OUTSIDE;
        }
        if !in_cerebrum {
            return PARENCHYMA;
        }
        if in_vallecula(p) {
            return OUTSIDE;
        }
        let rho = q.length();
        // Depth below the cerebral surface along the ray from the centre.
        let depth = (1.0 - re) * rho / re.max(1e-12);
        // An open cleft mouth is outside the brain, unless the cerebellum or the stem is there.
        let open = if in_cerebellum || in_stem {
            PARENCHYMA
        } else {
            OUTSIDE
        };
        if depth < SHELL_MM && re > 0.5 {
            // Mirror the pattern so both hemispheres have the same sulci.
            let m = DVec3::new(-p.x.abs(), p.y, p.z);
            // On the ray through `m`, which has the same radius `re` as `p`.
            let s = CEREBRUM_C + (m - CEREBRUM_C) / re;
            match self.sheets.classify(s, depth, re) {
                Cleft::Artery => return VESSEL,
                Cleft::Open => return open,
                Cleft::Csf => return CSF,
                Cleft::None => {}
            }
        }
        if let Some(d) = self.sylvian_distance(p, re) {
            if (-self.sylvian_hw..self.sylvian_hw).contains(&d) || depth < shoulder_mm(d.abs()) {
                return if depth < OPEN_DEPTH_MM { open } else { CSF };
            }
        }
        if self.in_midline_fissure(p) {
            return CSF;
        }
        PARENCHYMA
    }

    /// The interhemispheric fissure: CSF at x ≈ 0 from the top down to the corpus
    /// callosum, and down to the base in front of and behind it.
    fn in_midline_fissure(&self, p: DVec3) -> bool {
        if p.x.abs() > 0.5 * self.res.max(1.0) + 0.01 {
            return false;
        }
        let bottom = match corpus_callosum_top(p.y) {
            Some(z) => z + 0.5,
            None if p.y > 0.0 => -25.0,
            None => 2.0,
        };
        p.z > bottom
    }

    /// The Sylvian (lateral) fissure, a cleft running back and up on each side: the
    /// signed height of `p` above its mid-plane, where the fissure can be.
    fn sylvian_distance(&self, p: DVec3, re: f64) -> Option<f64> {
        let ax = p.x.abs();
        if ax < 30.0 || !(-42.0..=12.0).contains(&p.y) || re < 0.55 {
            return None;
        }
        Some(p.z - sylvian_z(p.y))
    }
}

/// Height of the corpus callosum's upper surface at `y`, or `None` outside it.
fn corpus_callosum_top(y: f64) -> Option<f64> {
    let u = (y + 3.0) / 36.0;
    (u.abs() < 1.0).then(|| 12.0 + 14.0 * (1.0 - u * u).sqrt())
}

/// The gap below the frontal lobe and in front of the temporal pole (the Sylvian
/// vallecula): below the Sylvian fissure's plane, extended forward, lateral to the
/// insula, except for a 4 mm rim of frontal operculum and the rounded temporal pole
/// (its tip at y ≈ 20, z ≈ −16).
fn in_vallecula(p: DVec3) -> bool {
    if p.x.abs() < 26.0 || p.y < 10.0 || p.z > sylvian_z(p.y) - 4.0 {
        return false;
    }
    let u = ((p.z + 16.0) / 12.0).clamp(-1.0, 1.0);
    p.y > 12.0 + 8.0 * (1.0 - u * u).sqrt()
}

/// Height of the Sylvian fissure at `y` (it rises towards the back).
fn sylvian_z(y: f64) -> f64 {
    -2.0 - 0.38 * (y - 8.0)
}

/// A tube radius that stays connected on the voxel grid.
fn tube_radius(r: f64, res: f64) -> f64 {
    r.max(0.87 * res)
}

fn dist_to_segment(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    (p - (a + t * ab)).length()
}

/// Writes labels into the brain (never outside it) where they outrank what is there.
struct Stamper<'a> {
    vol: &'a mut LabelVolume,
    res: f64,
}

impl Stamper<'_> {
    /// Sets `label` at every voxel centre within the box `lo..hi` where `inside` holds.
    fn region(&mut self, lo: DVec3, hi: DVec3, label: u32, inside: impl Fn(DVec3) -> bool) {
        let dims = self.vol.grid.dims;
        let to_i = |v: f64, o: f64, n: usize, up: bool| -> usize {
            let f = (v - o) / self.res;
            let f = if up { f.ceil() } else { f.floor() };
            f.clamp(0.0, (n - 1) as f64) as usize
        };
        let (i0, i1) = (
            to_i(lo.x, ORIGIN.x, dims[0], false),
            to_i(hi.x, ORIGIN.x, dims[0], true),
        );
        let (j0, j1) = (
            to_i(lo.y, ORIGIN.y, dims[1], false),
            to_i(hi.y, ORIGIN.y, dims[1], true),
        );
        let (k0, k1) = (
            to_i(lo.z, ORIGIN.z, dims[2], false),
            to_i(hi.z, ORIGIN.z, dims[2], true),
        );
        let r = rank(label);
        for k in k0..=k1 {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let p = ORIGIN + self.res * DVec3::new(i as f64, j as f64, k as f64);
                    let idx = self.vol.grid.index(i, j, k);
                    let cur = self.vol.data[idx];
                    if cur != OUTSIDE && rank(cur) < r && inside(p) {
                        self.vol.data[idx] = label;
                    }
                }
            }
        }
    }

    /// A tube of radius `r` (mm, widened to stay connected) along a polyline.
    fn tube(&mut self, pts: &[DVec3], r: f64, label: u32) {
        let r = tube_radius(r, self.res);
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            self.region(a.min(b) - r, a.max(b) + r, label, |p| {
                dist_to_segment(p, a, b) < r
            });
        }
    }

    /// An axis-aligned ellipsoid.
    fn ellipsoid(&mut self, c: DVec3, semi: DVec3, label: u32) {
        self.region(c - semi, c + semi, label, |p| {
            ((p - c) / semi).length_squared() < 1.0
        });
    }

    /// Axis-aligned ellipsoids swept along a polyline of (centre, semi-axes) keys,
    /// sampled every 0.5 mm: a tube with an elliptic, varying cross-section.
    fn sweep(&mut self, keys: &[(DVec3, DVec3)], label: u32) {
        for w in keys.windows(2) {
            let ((a, sa), (b, sb)) = (w[0], w[1]);
            let steps = ((b - a).length() / 0.5).ceil().max(1.0) as usize;
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                self.ellipsoid(a.lerp(b, t), sa.lerp(sb, t), label);
            }
        }
    }
}

fn v(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

/// A C-shaped lateral ventricle: frontal horn, body over the thalamus, atrium,
/// occipital horn and the temporal horn curving down and forward.
fn lateral_ventricle(st: &mut Stamper, s: f64) {
    let main = [
        (v(s * 9.0, 30.0, 10.0), v(3.0, 3.0, 4.5)),
        (v(s * 11.0, 20.0, 15.0), v(5.0, 3.0, 6.0)),
        (v(s * 11.0, 5.0, 18.0), v(6.0, 3.0, 4.5)),
        (v(s * 12.0, -10.0, 19.0), v(6.5, 3.0, 4.0)),
        (v(s * 15.0, -25.0, 18.0), v(6.5, 3.0, 4.5)),
        (v(s * 21.0, -37.0, 12.0), v(6.0, 4.0, 6.0)),
        (v(s * 27.0, -38.0, 2.0), v(4.5, 4.0, 4.5)),
        (v(s * 31.0, -28.0, -8.0), v(3.5, 3.5, 3.0)),
        (v(s * 31.0, -15.0, -15.0), v(3.0, 3.0, 2.5)),
        (v(s * 28.0, -5.0, -19.0), v(2.5, 2.5, 2.0)),
    ];
    st.sweep(&main, VENTRICLE);
    let occipital = [
        (v(s * 21.0, -37.0, 12.0), v(4.0, 3.0, 4.0)),
        (v(s * 22.0, -52.0, 8.0), v(3.0, 3.0, 3.0)),
        (v(s * 20.0, -62.0, 6.0), v(2.0, 2.0, 2.0)),
    ];
    st.sweep(&occipital, VENTRICLE);
    // Interventricular foramen (of Monro): from the body, behind the fornix column
    // and in front of the venous angle, down into the third ventricle.
    st.tube(
        &[
            v(s * 9.0, -1.5, 15.0),
            v(s * 4.0, -2.5, 10.0),
            v(0.0, -3.0, 6.0),
        ],
        1.8,
        VENTRICLE,
    );
}

/// The third ventricle (a thin midline slit between the thalami) and the fourth.
fn third_and_fourth_ventricles(st: &mut Stamper) {
    let hw = 1.6;
    st.region(v(-hw, -20.0, -8.0), v(hw, 0.0, 10.0), VENTRICLE, |p| {
        let a = (p.y + 10.0) / 10.0;
        let b = (p.z - 1.0) / 9.0;
        p.x.abs() < hw && a * a + b * b < 1.0
    });
    st.ellipsoid(v(0.0, -44.0, -32.0), v(5.0, 4.0, 6.0), VENTRICLE);
}

/// Arteries along the midline and in the Sylvian fissure, deep veins near the ventricles.
fn deep_vessels(st: &mut Stamper) {
    // Anterior cerebral / pericallosal artery: up in front of the genu, then along
    // the top of the corpus callosum.
    let mut aca = vec![v(0.0, 12.0, -12.0), v(0.0, 30.0, -2.0), v(0.0, 37.0, 10.0)];
    for i in 0..=14 {
        let y = 32.0 - 5.0 * i as f64;
        let z = corpus_callosum_top(y).unwrap_or(12.0) + 2.5;
        aca.push(v(0.0, y, z));
    }
    st.tube(&aca, 1.25, VESSEL);
    // Callosomarginal artery, higher in the fissure.
    st.tube(
        &[
            v(0.0, 37.0, 10.0),
            v(0.0, 42.0, 26.0),
            v(0.0, 32.0, 42.0),
            v(0.0, 12.0, 50.0),
            v(0.0, -15.0, 52.0),
        ],
        1.0,
        VESSEL,
    );
    for s in [-1.0, 1.0] {
        // Middle cerebral artery: M1 to the insula, M2 along the Sylvian fissure.
        let mut mca = vec![
            v(s * 4.0, 4.0, -14.0),
            v(s * 14.0, 4.0, -13.0),
            v(s * 26.0, 6.0, -9.0),
        ];
        for y in [6.0, -5.0, -20.0, -35.0] {
            mca.push(v(s * (38.0 + 0.3 * (6.0 - y)), y, sylvian_z(y)));
        }
        st.tube(&mca, 1.4, VESSEL);
        // Internal cerebral vein along the roof of the third ventricle.
        st.tube(
            &[
                v(s * 1.5, -5.0, 10.5),
                v(s * 1.5, -12.0, 11.0),
                v(s * 1.5, -25.0, 11.5),
                v(s * 1.0, -36.0, 9.0),
            ],
            1.0,
            VESSEL,
        );
        // Thalamostriate vein along the floor of the lateral ventricle.
        st.tube(
            &[
                v(s * 17.0, -22.0, 14.5),
                v(s * 14.0, -10.0, 14.0),
                v(s * 9.0, -6.0, 13.0),
                v(s * 4.0, -5.5, 11.5),
                v(s * 1.5, -5.0, 10.5),
            ],
            1.0,
            VESSEL,
        );
    }
    // Great cerebral vein (of Galen) behind the splenium.
    st.tube(
        &[v(0.0, -36.0, 9.0), v(0.0, -44.0, 8.0), v(0.0, -50.0, 12.0)],
        1.5,
        VESSEL,
    );
}

/// The fornix of one side: from the hippocampal tail up the crus, forward under the
/// corpus callosum as the body, down in front of the third ventricle as the column,
/// ending in the mammillary body.
fn fornix(st: &mut Stamper, s: f64) {
    let m = MAMMILLARY[usize::from(s > 0.0)];
    let pts = [
        v(s * 27.0, -30.0, -10.0),
        v(s * 24.0, -37.0, -1.0),
        v(s * 17.0, -38.0, 8.0),
        v(s * 8.0, -29.0, 14.0),
        v(s * 4.0, -18.0, 16.0),
        v(s * 3.0, -8.0, 16.0),
        v(s * 2.8, 0.0, 13.0),
        v(s * 2.8, 2.0, 5.0),
        v(s * 2.6, -1.0, -3.0),
        v(s * 2.4, -5.0, -10.0),
        m,
    ];
    st.tube(&pts, 1.5, FORNIX);
    st.ellipsoid(m, DVec3::splat(2.0f64.max(0.87 * st.res)), FORNIX);
}

/// One subthalamic nucleus: an ellipsoid of 11×6.5×5 mm whose long axis runs
/// posterior, lateral and upward, as in the CIT168 atlas.
fn stn(st: &mut Stamper, s: f64) {
    let c = v(s * -STN_LEFT_CENTRE.x, STN_LEFT_CENTRE.y, STN_LEFT_CENTRE.z);
    let u = v(s * 0.55, -0.75, 0.37).normalize();
    let w = u.cross(DVec3::Z).normalize();
    let t = w.cross(u);
    let semi = v(5.5, 3.25, 2.5);
    st.region(c - semi.x, c + semi.x, STN, |p| {
        let d = p - c;
        let a = d.dot(u) / semi.x;
        let b = d.dot(w) / semi.y;
        let e = d.dot(t) / semi.z;
        a * a + b * b + e * e < 1.0
    });
}
