//! What the needle's-eye view ([`super::needle_view`]) and the straightened view
//! ([`super::curved_planar`]) share: the path's own frame and the volume sampled in it.
//!
//! **Frame.** The tangent is the path's. The two lateral axes `u`, `v` form a
//! rotation-minimising frame (Wang et al. 2008, double reflection, every
//! [`FRAME_STEP_MM`]): `u` starts as the superior direction (+z, RAS) projected
//! perpendicular to the entry tangent (+x when the tangent is vertical), `v = t × u`,
//! and the frame is carried along without twisting about the tangent. So "up" in a
//! section is superior at the entry and drifts only as the path bends.
//!
//! **Sampling.** Labels are read by nearest neighbour (each voxel as its cube); the
//! background (a T1 on the label grid) trilinearly, windowed to its 1st–99.5th
//! percentiles over the brain. Pixels of an obstacle class are tinted with its colour and outlined where
//! a 4-neighbour differs; the target likewise in green.

use glam::DVec3;
use image::{Rgba, RgbaImage};

use crate::geometry::Arc;
use crate::volume::{FloatVolume, Grid};

/// Arc-length step (mm) of the frame transport.
pub const FRAME_STEP_MM: f64 = 0.05;

/// Colour of the target's tint and outline.
pub const TARGET_COLOR: [u8; 3] = [40, 190, 70];
/// Colour of the r_c circle / band.
pub const RC_COLOR: [u8; 3] = [255, 200, 0];
/// Colour of the needle.
pub const NEEDLE_COLOR: [u8; 3] = [255, 255, 255];

/// The path's frame at one depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathFrame {
    /// Arc length (mm) from the entry.
    pub depth: f64,
    pub point: DVec3,
    pub tangent: DVec3,
    /// Lateral axes (unit, ⟂ tangent and each other); `v = tangent × u`.
    pub u: DVec3,
    pub v: DVec3,
}

/// The path (its arcs, entry first) with its rotation-minimising frame.
#[derive(Clone, Debug)]
pub struct FramedPath {
    arcs: Vec<Arc>,
    frames: Vec<PathFrame>,
    /// Total arc length (mm).
    pub length: f64,
}

impl FramedPath {
    /// Frames every [`FRAME_STEP_MM`] along `arcs` (see the module docs).
    pub fn new(arcs: &[Arc]) -> FramedPath {
        let length: f64 = arcs.iter().map(|a| a.length).sum();
        let n = ((length / FRAME_STEP_MM).ceil() as usize).max(1);
        let mut frames: Vec<PathFrame> = Vec::with_capacity(n + 1);
        for i in 0..=n {
            let d = length * i as f64 / n as f64;
            let (p, t) = point_tangent(arcs, d);
            let u = match frames.last() {
                None => {
                    let up = DVec3::Z - t * t.z;
                    if up.length() > 1e-6 {
                        up.normalize()
                    } else {
                        (DVec3::X - t * t.x).normalize()
                    }
                }
                Some(f) => {
                    // Double reflection (Wang et al. 2008).
                    let v1 = p - f.point;
                    let c1 = v1.length_squared();
                    if c1 == 0.0 {
                        f.u
                    } else {
                        let r_l = f.u - v1 * (2.0 / c1 * v1.dot(f.u));
                        let t_l = f.tangent - v1 * (2.0 / c1 * v1.dot(f.tangent));
                        let v2 = t - t_l;
                        let c2 = v2.length_squared();
                        let r = if c2 == 0.0 {
                            r_l
                        } else {
                            r_l - v2 * (2.0 / c2 * v2.dot(r_l))
                        };
                        (r - t * r.dot(t)).normalize()
                    }
                }
            };
            frames.push(PathFrame {
                depth: d,
                point: p,
                tangent: t,
                u,
                v: t.cross(u),
            });
        }
        FramedPath {
            arcs: arcs.to_vec(),
            frames,
            length,
        }
    }

    /// The frame at `depth` (clamped to the path): the exact point and tangent, the
    /// lateral axes of the nearest transported frame made perpendicular to the tangent.
    /// Beyond the tip (`depth` > length) the frame moves straight on along the tip's
    /// tangent, so views can show what lies ahead of the needle.
    pub fn at(&self, depth: f64) -> PathFrame {
        let d = depth.clamp(0.0, self.length);
        let (p, t) = point_tangent(&self.arcs, d);
        let p = p + t * (depth - d).max(0.0);
        let n = self.frames.len() - 1;
        let i = ((d / self.length.max(1e-12)) * n as f64).round() as usize;
        let f = self.frames[i.min(n)];
        let u = (f.u - t * f.u.dot(t)).normalize();
        PathFrame {
            depth: depth.max(0.0),
            point: p,
            tangent: t,
            u,
            v: t.cross(u),
        }
    }
}

/// Point and unit tangent at arc length `d` of a chain of arcs.
fn point_tangent(arcs: &[Arc], d: f64) -> (DVec3, DVec3) {
    let mut rest = d;
    for (i, a) in arcs.iter().enumerate() {
        if rest <= a.length || i + 1 == arcs.len() {
            let s = rest.clamp(0.0, a.length);
            return (a.point_at(s), a.tangent_at(s).normalize());
        }
        rest -= a.length;
    }
    (DVec3::ZERO, DVec3::Z)
}

/// One obstacle class of a section: its name, mask on the label grid and colour.
#[derive(Clone, Debug)]
pub struct SectionClass<'a> {
    pub name: String,
    pub mask: &'a [bool],
    pub color: [u8; 3],
}

/// The volume a section is cut from: masks on one label grid, an optional T1 on it.
#[derive(Clone, Debug)]
pub struct SectionVolume<'a> {
    pub grid: &'a Grid,
    pub classes: Vec<SectionClass<'a>>,
    pub target: &'a [bool],
    pub brain: &'a [bool],
    /// A T1 on `grid` (another grid is ignored: the brain mask is shown instead).
    pub background: Option<&'a FloatVolume>,
}

/// What a section shows at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SectionPixel {
    /// Background grey in [0, 1].
    pub grey: f32,
    /// The obstacle class there (first in class order), if any.
    pub class: Option<u8>,
    pub target: bool,
}

/// A [`SectionVolume`] ready to sample (background scale computed once).
#[derive(Clone, Debug)]
pub struct Sampler<'a> {
    vol: SectionVolume<'a>,
    /// (offset, range) of the background's window.
    bg_scale: (f32, f32),
}

impl<'a> Sampler<'a> {
    pub fn new(vol: SectionVolume<'a>) -> Sampler<'a> {
        // Window: the 1st to the 99.5th percentile of the T1 over the brain.
        let bg_scale = match vol.background.filter(|b| b.grid.dims == vol.grid.dims) {
            Some(b) => {
                let mut v: Vec<f32> = b
                    .data
                    .iter()
                    .zip(vol.brain)
                    .filter(|(x, &br)| br && x.is_finite())
                    .map(|(x, _)| *x)
                    .collect();
                if v.is_empty() {
                    (0.0, 1.0)
                } else {
                    v.sort_by(f32::total_cmp);
                    let q = |f: usize| v[(v.len() - 1) * f / 1000];
                    let (lo, hi) = (q(10), q(995));
                    (lo, (hi - lo).max(1e-12))
                }
            }
            None => (0.0, 1.0),
        };
        Sampler { vol, bg_scale }
    }

    /// The classes (name, colour).
    pub fn classes(&self) -> Vec<(String, [u8; 3])> {
        self.vol
            .classes
            .iter()
            .map(|c| (c.name.clone(), c.color))
            .collect()
    }

    /// True when a T1 is shown.
    pub fn has_background(&self) -> bool {
        self.vol
            .background
            .is_some_and(|b| b.grid.dims == self.vol.grid.dims)
    }

    /// The section at world point `p`.
    pub fn sample(&self, p: DVec3) -> SectionPixel {
        let g = self.vol.grid;
        let Some(ijk) = g.nearest_voxel(p) else {
            return SectionPixel {
                grey: 0.0,
                class: None,
                target: false,
            };
        };
        let i = g.index(ijk[0], ijk[1], ijk[2]);
        let class = self
            .vol
            .classes
            .iter()
            .position(|c| c.mask[i])
            .map(|c| c as u8);
        let grey = match self.vol.background.filter(|b| b.grid.dims == g.dims) {
            Some(b) => ((trilinear(b, p) - self.bg_scale.0) / self.bg_scale.1).clamp(0.0, 1.0),
            None => {
                if self.vol.brain[i] {
                    0.75
                } else {
                    0.1
                }
            }
        };
        SectionPixel {
            grey,
            class,
            target: self.vol.target[i],
        }
    }
}

/// Trilinear value of `vol` at world point `p` (0 outside).
fn trilinear(vol: &FloatVolume, p: DVec3) -> f32 {
    let g = &vol.grid;
    let v = g.voxel_from_world().transform_point3(p);
    let d = g.dims;
    let mut acc = 0.0f64;
    let base = v.floor();
    let f = v - base;
    for corner in 0..8u32 {
        let o = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
        let mut w = 1.0;
        let mut ijk = [0usize; 3];
        for a in 0..3 {
            let c = base[a] as i64 + o[a] as i64;
            if c < 0 || c >= d[a] as i64 {
                return 0.0;
            }
            ijk[a] = c as usize;
            w *= if o[a] == 1 { f[a] } else { 1.0 - f[a] };
        }
        acc += w * vol.data[g.index(ijk[0], ijk[1], ijk[2])] as f64;
    }
    acc as f32
}

/// Paints a section of `w`×`h` pixels at (x0, y0) of `img`: pixel (x, y) shows
/// `sampler` at `world(x, y)`. Returns the class per pixel (row-major), for tests.
pub fn paint_section(
    img: &mut RgbaImage,
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    sampler: &Sampler,
    world: impl Fn(u32, u32) -> DVec3,
) -> Vec<Option<u8>> {
    let px: Vec<SectionPixel> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| sampler.sample(world(x, y)))
        .collect();
    let colors = sampler.classes();
    let at = |x: i64, y: i64| -> Option<&SectionPixel> {
        (x >= 0 && y >= 0 && x < w as i64 && y < h as i64).then(|| &px[(y * w as i64 + x) as usize])
    };
    for y in 0..h {
        for x in 0..w {
            let s = &px[(y * w + x) as usize];
            let g = 255.0 * s.grey;
            let mut c = [g, g, g];
            let edge = |f: &dyn Fn(&SectionPixel) -> bool| {
                f(s) && [(-1, 0), (1, 0), (0, -1), (0, 1)]
                    .iter()
                    .any(|(dx, dy)| at(x as i64 + dx, y as i64 + dy).is_some_and(|n| !f(n)))
            };
            let mut tint = |col: [u8; 3], a: f32| {
                for k in 0..3 {
                    c[k] = c[k] * (1.0 - a) + col[k] as f32 * a;
                }
            };
            if s.target {
                tint(TARGET_COLOR, 0.35);
            }
            if let Some(k) = s.class {
                tint(colors[k as usize].1, 0.45);
            }
            if edge(&|p: &SectionPixel| p.target) {
                tint(TARGET_COLOR, 1.0);
            }
            for (k, (_, col)) in colors.iter().enumerate() {
                if edge(&|p: &SectionPixel| p.class == Some(k as u8)) {
                    tint(*col, 1.0);
                }
            }
            img.put_pixel(
                x0 + x,
                y0 + y,
                Rgba([c[0] as u8, c[1] as u8, c[2] as u8, 255]),
            );
        }
    }
    px.iter().map(|p| p.class).collect()
}

/// A dashed circle of radius `r` px around (cx, cy).
pub fn dashed_circle(img: &mut RgbaImage, cx: f32, cy: f32, r: f32, width: f32, color: [u8; 3]) {
    let n = 48;
    for i in (0..n).step_by(2) {
        let a0 = std::f32::consts::TAU * i as f32 / n as f32;
        let a1 = std::f32::consts::TAU * (i + 1) as f32 / n as f32;
        crate::render::annotate::draw_line(
            img,
            [cx + r * a0.cos(), cy + r * a0.sin()],
            [cx + r * a1.cos(), cy + r * a1.sin()],
            width,
            color,
        );
    }
}

/// A scale bar of `mm` millimetres (`px_per_mm` px each) with its label, its left end at
/// (x, y), drawn in white on a dark box.
pub fn scale_bar(img: &mut RgbaImage, x: f32, y: f32, mm: f64, px_per_mm: f64, font_px: f32) {
    let len = (mm * px_per_mm) as f32;
    let label = format!("{} mm", crate::render::plot::trim_number(mm));
    let (tw, th) = crate::render::text::text_size(&label, font_px);
    crate::render::annotate::fill_rect(
        img,
        (x - 6.0) as i64,
        (y - th - 10.0) as i64,
        (len.max(tw) + 12.0) as i64,
        (th + 22.0) as i64,
        [0, 0, 0],
    );
    crate::render::annotate::draw_line(img, [x, y + 4.0], [x + len, y + 4.0], 4.0, [255, 255, 255]);
    crate::render::text::draw_text(
        img,
        &label,
        x,
        y - th - 6.0,
        font_px,
        [255, 255, 255],
        crate::render::text::Align::Left,
    );
}
