//! The views of one planned path (issue 23), from a world and the path's profile to the
//! painters: `profile.png` ([`super::profile_chart`]), `needle_view.png`
//! ([`super::needle_view`]) and `curved_planar.png` ([`super::curved_planar`]). CPU
//! only (no GPU adapter needed), so `plan` draws them everywhere.

use std::path::Path;
use std::time::Instant;

use super::curved_planar::{curved_planar, CurvedPlanarData};
use super::needle_view::{needle_view, NeedleView, NeedleViewData, SectionAt};
use super::profile_chart::{profile_chart, ProfileChart, ProfileSeries};
use super::sections::{FramedPath, Sampler, SectionClass, SectionVolume};
use super::{save_png, Written};
use crate::error::Result;
use crate::planner::profile::Profile;
use crate::planner::{PathResult, World};
use crate::scenario::Scenario;
use crate::volume::{nifti_io, FloatVolume, LabelVolume};

/// Colours of the obstacle classes in these views (class order; Fig. 5's palette).
pub const CLASS_COLORS: [[u8; 3]; 4] = [
    [60, 120, 230],
    [220, 50, 170],
    [240, 200, 40],
    [90, 200, 200],
];

/// Depth step (mm) of the needle view's fixed sections.
pub const SECTION_EVERY_MM: f64 = 10.0;

/// Masks and the optional T1 the section views need, read once.
pub struct PathViewVolume {
    pub classes: Vec<(String, Vec<bool>)>,
    pub brain: Vec<bool>,
    pub target: Vec<bool>,
    pub t1: Option<FloatVolume>,
}

impl PathViewVolume {
    /// From the scenario's label volume (obstacle labels per class, the world's goal as
    /// the target) and its T1 (`volume.t1`), when it has one on the label grid.
    pub fn new(scn: &Scenario, vol: &LabelVolume, world: &World) -> Result<PathViewVolume> {
        let t1 = match &scn.volume.t1 {
            Some(p) => Some(nifti_io::read_float(&scn.resolve(p))?),
            None => None,
        };
        Ok(PathViewVolume {
            classes: scn
                .labels
                .obstacles
                .iter()
                .map(|o| (o.name.clone(), vol.mask_of(&o.labels)))
                .collect(),
            brain: vol
                .data
                .iter()
                .map(|l| !scn.labels.outside.contains(l))
                .collect(),
            target: world.goal.clone(),
            t1,
        })
    }

    /// The sampler of the sections, on `vol`'s grid.
    pub fn sampler<'a>(&'a self, vol: &'a LabelVolume) -> Sampler<'a> {
        Sampler::new(SectionVolume {
            grid: &vol.grid,
            classes: self
                .classes
                .iter()
                .enumerate()
                .map(|(i, (n, m))| SectionClass {
                    name: n.clone(),
                    mask: m,
                    color: CLASS_COLORS[i % CLASS_COLORS.len()],
                })
                .collect(),
            target: &self.target,
            brain: &self.brain,
            background: self.t1.as_ref().filter(|b| b.grid.dims == vol.grid.dims),
        })
    }
}

/// The needle view's sections: every [`SECTION_EVERY_MM`] from the entry, then the
/// closest approach to each class.
pub fn sections_of(profile: &Profile) -> Vec<SectionAt> {
    let length = profile
        .samples
        .iter()
        .map(|s| s.depth_mm)
        .fold(0.0, f64::max);
    let mut v: Vec<SectionAt> = (0..)
        .map(|k| k as f64 * SECTION_EVERY_MM)
        .take_while(|d| *d < length)
        .map(|d| SectionAt {
            depth: d,
            label: format!("depth {d:.0} mm"),
            mark: None,
        })
        .collect();
    for (c, i) in profile.closest.iter().enumerate() {
        if let Some(i) = i {
            let s = &profile.samples[*i];
            if let Some(n) = s.nearest[c] {
                v.push(SectionAt {
                    depth: s.depth_mm,
                    label: format!(
                        "closest to {}: {:.2} mm at {:.1} mm",
                        profile.classes[c], n.dist_mm, s.depth_mm
                    ),
                    mark: Some((n.world_mm, CLASS_COLORS[c % CLASS_COLORS.len()])),
                });
            }
        }
    }
    v
}

/// Draws `profile.png`, `needle_view.png` and `curved_planar.png` of `path` into `out`;
/// `what` names the path in the titles (e.g. "entry 12, map search").
#[allow(clippy::too_many_arguments)]
pub fn path_figures(
    scn: &Scenario,
    vol: &LabelVolume,
    world: &World,
    views: &PathViewVolume,
    path: &PathResult,
    profile: &Profile,
    what: &str,
    out: &Path,
) -> Result<(Vec<Written>, NeedleView)> {
    let mut written = Vec::new();
    let mut save = |name: &str, img: &image::RgbaImage, t: Instant| -> Result<()> {
        let p = out.join(format!("{name}.png"));
        save_png(&p, img)?;
        written.push(Written {
            name: name.into(),
            path: p,
            seconds: t.elapsed().as_secs_f64(),
            note: None,
        });
        Ok(())
    };
    let t = Instant::now();
    let closest: Vec<Option<(f64, f64)>> = (0..profile.classes.len())
        .map(|c| {
            let s = &profile.samples[profile.closest[c]?];
            Some((s.depth_mm, s.nearest[c]?.dist_mm))
        })
        .collect();
    let chart = ProfileChart {
        depth_mm: profile.samples.iter().map(|s| s.depth_mm).collect(),
        curvature_per_mm: profile.samples.iter().map(|s| s.curvature).collect(),
        classes: profile
            .classes
            .iter()
            .enumerate()
            .map(|(c, n)| ProfileSeries {
                name: n.clone(),
                color: CLASS_COLORS[c % CLASS_COLORS.len()],
                dist_mm: profile
                    .samples
                    .iter()
                    .map(|s| s.nearest[c].map_or(f64::NAN, |n| n.dist_mm))
                    .collect(),
                closest: closest[c],
            })
            .collect(),
        r_c: world.cost.r_c,
        kappa_max: world.needle.kappa_max,
        title: format!("Clearance profile — {what} — {}", scn.name),
        width: 1600,
        height: 1000,
    };
    save("profile", &profile_chart(&chart)?, t)?;
    let t = Instant::now();
    let framed = FramedPath::new(&path.arcs);
    let sampler = views.sampler(vol);
    let nv = needle_view(&NeedleViewData {
        path: &framed,
        sampler: &sampler,
        sections: sections_of(profile),
        r_c: world.cost.r_c,
        half_width_mm: 15.0,
        panel_px: 360,
        columns: 5,
        title: format!("Needle's-eye view — {what} — {}", scn.name),
    })?;
    save("needle_view", &nv.image, t)?;
    let t = Instant::now();
    let (cp, _, _) = curved_planar(&CurvedPlanarData {
        path: &framed,
        sampler: &sampler,
        r_c: world.cost.r_c,
        half_width_mm: 15.0,
        height_px: 1000,
        closest,
        title: format!("Straightened path — {what} — {}", scn.name),
    })?;
    save("curved_planar", &cp, t)?;
    Ok((written, nv))
}
