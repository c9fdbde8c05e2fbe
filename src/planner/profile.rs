//! The clearance profile of a path (issue 23): along the needle, every
//! [`PROFILE_STEP_MM`] of arc length from the entry and at its end, the exact distance
//! to each obstacle class (D2: to the class's obstacle voxel centres), which voxel
//! centre is nearest, and the local curvature; plus, per class, the path's exact
//! closest approach as an extra sample, so that the profile's minimum per class *is*
//! the path's clearance (not a sample near it).
//!
//! * Distances at a point come from a k-d tree of the class's obstacle voxel centres
//!   (`planner::site_tree`: the exact nearest centre, as a brute-force scan finds it),
//!   on the class's own grid when the world has one ([`World::class_fields`]), else on
//!   the working grid.
//! * The closest approach is found by branch and bound over the pieces between
//!   consecutive breakpoints (the samples and the joints of the arcs, so each piece
//!   lies on one arc and is at most one step long): a piece `[a, b]` with exact end
//!   distances `d_a`, `d_b` has no point nearer than `(d_a + d_b − (b − a)) / 2`
//!   (distance is 1-Lipschitz along the arc), pieces are visited by increasing bound
//!   while that bound is below the best so far, and each visited piece is solved
//!   exactly ([`ExactDistance::piece_closest`]).
//! * Curvature is the κ of the arc the sample lies on (at a joint: the arc that starts
//!   there; the end: the last arc).
//!
//! [`ProfileRecord`] is the compact form stored by the sweep (`profiles.json`, see its
//! docs for the exact layout); [`profile_csv`] is the table `plan` writes.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::site_tree::{ClassSites, Found};
use super::World;
use crate::error::{Error, Result};
use crate::field::exact::ExactDistance;
use crate::field::DistanceFields;
use crate::geometry::Arc;
use crate::volume::Grid;

/// The sweep's file of best-path profiles ([`profiles_json`]).
pub const PROFILES_FILE: &str = "profiles.json";

/// Spacing (mm of arc length) of the regular samples of a profile.
pub const PROFILE_STEP_MM: f64 = 0.5;

/// What a sample of a profile is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleKind {
    /// At a multiple of the step from the entry (the entry itself is the first).
    Step,
    /// The path's end (when it is not a multiple of the step).
    End,
    /// The exact closest approach of the path to class `c`.
    Closest(usize),
}

/// The nearest obstacle voxel centre of one class at a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nearest {
    /// Exact distance (mm) from the sample to it.
    pub dist_mm: f64,
    /// Its voxel (i, j, k) on the class's grid ([`Profile::grids`]).
    pub ijk: [u32; 3],
    /// Its centre (world mm).
    pub world_mm: DVec3,
}

/// One sample of a profile.
#[derive(Clone, Debug, PartialEq)]
pub struct ProfileSample {
    /// Arc length (mm) from the entry.
    pub depth_mm: f64,
    /// The path's point there (world mm).
    pub point: DVec3,
    /// Curvature (1/mm) of the arc it lies on.
    pub curvature: f64,
    pub kind: SampleKind,
    /// Per obstacle class; `None` for a class without voxels.
    pub nearest: Vec<Option<Nearest>>,
}

/// The clearance profile of one path.
#[derive(Clone, Debug, PartialEq)]
pub struct Profile {
    /// Obstacle class names (scenario order).
    pub classes: Vec<String>,
    /// The grid each class's voxel indices refer to.
    pub grids: Vec<Grid>,
    /// Spacing of the regular samples (mm).
    pub step_mm: f64,
    /// Samples by increasing depth (at equal depth: regular before end before closest
    /// approaches, those in class order).
    pub samples: Vec<ProfileSample>,
    /// Per class, the index in `samples` of its closest approach (`None` without voxels).
    pub closest: Vec<Option<usize>>,
}

impl Profile {
    /// The smallest distance (mm) of class `c` over the samples.
    pub fn min_dist(&self, c: usize) -> Option<f64> {
        self.samples
            .iter()
            .filter_map(|s| s.nearest[c].map(|n| n.dist_mm))
            .reduce(f64::min)
    }
}

/// A piece between two breakpoints of one arc: (arc, local a, local b, index of the
/// breakpoint at a, at b: their nearest centres per class are at `index × classes` in
/// the profile's flat table of breakpoints).
type Piece = (usize, f64, f64, usize, usize);

/// The exact-distance queries of each class of a world: (fields, class index in them).
pub(crate) fn class_queries(world: &World) -> Result<Vec<(ExactDistance<'_>, usize)>> {
    fn make(f: &DistanceFields) -> Result<ExactDistance<'_>> {
        ExactDistance::new(f)
            .ok_or_else(|| Error::Input("the distance fields carry no feature transform".into()))
    }
    if world.has_own_grids() {
        world
            .class_fields
            .iter()
            .map(|f| Ok((make(f)?, 0)))
            .collect()
    } else {
        let x = make(&world.fields)?;
        Ok((0..world.fields.classes())
            .map(|c| (x.clone(), c))
            .collect())
    }
}

/// Per class of `world`, its grid and the k-d trees of its obstacle voxel centres
/// (`queries`: [`class_queries`] of the world).
pub(crate) fn class_sites(
    world: &World,
    queries: &[(ExactDistance<'_>, usize)],
) -> (Vec<Grid>, Vec<ClassSites>) {
    let grids = grids_of(world);
    let sites = queries
        .iter()
        .zip(&grids)
        .map(|((x, c), g)| ClassSites::new(&x.fields().fields[*c], g))
        .collect();
    (grids, sites)
}

pub(crate) fn grids_of(world: &World) -> Vec<Grid> {
    if world.has_own_grids() {
        world.class_fields.iter().map(|f| f.grid.clone()).collect()
    } else {
        vec![world.fields.grid.clone(); world.fields.classes()]
    }
}

/// The profile of the path `arcs` (in order, entry first) in `world`, with regular
/// samples every `step_mm` (> 0) of arc length. Errors on an empty path or a bad step.
/// Builds the world's [`ProfileIndex`]; for many paths build it once and call
/// [`ProfileIndex::profile`].
pub fn path_profile(world: &World, arcs: &[Arc], step_mm: f64) -> Result<Profile> {
    ProfileIndex::new(world)?.profile(arcs, step_mm)
}

/// What profiles of one world need, built once: per class a k-d tree of its obstacle
/// voxel centres (for the distance at a sample) and the exact-distance queries on its
/// fields (for the closest approach).
///
/// On a grid with orthogonal axes the tree holds only the class's *boundary* voxels
/// (those with a face neighbour outside the class or the grid). That is exact for a
/// point p in no obstacle voxel's closed cell: were its nearest centre s (or any centre
/// tied with it) interior, p lies outside s's cell, so along some axis a its offset
/// from s exceeds half the spacing, and the neighbour s ± a (in the class) is strictly
/// nearer. A point in or on an obstacle voxel's cell (a path that collides) asks a tree
/// of all the class's voxels, built on first use. On the real 1 mm case this took the
/// profiles of a sweep from 1.18 s to 0.64 s on one thread (0.23 s to 0.21 s at 2 mm).
#[derive(Clone, Debug)]
pub struct ProfileIndex<'a> {
    names: Vec<String>,
    grids: Vec<Grid>,
    /// Per class, its voxel centres for nearest-centre queries.
    sites: Vec<ClassSites>,
    queries: Vec<(ExactDistance<'a>, usize)>,
}

impl<'a> ProfileIndex<'a> {
    /// The index of `world`'s obstacle classes (each on its own grid where the world
    /// has one, else on the working grid).
    pub fn new(world: &'a World) -> Result<ProfileIndex<'a>> {
        let queries = class_queries(world)?;
        let (grids, sites) = class_sites(world, &queries);
        Ok(ProfileIndex {
            names: world.fields.names.clone(),
            grids,
            sites,
            queries,
        })
    }

    /// The nearest obstacle voxel centre of class `c` to `p` ([`ClassSites::nearest`]).
    fn nearest(&self, c: usize, p: DVec3, hint: Option<usize>) -> Option<Found<'_>> {
        let (x, xc) = &self.queries[c];
        self.sites[c].nearest(&x.fields().fields[*xc], &self.grids[c], p, hint)
    }

    /// The nearest obstacle voxel centre of class `c` to `p`, and whether it came from
    /// the class's boundary tree at index `.1` (a hint for the next query). Where the
    /// feature transform certifies it ([`ExactDistance::certified_feature`]: the 8
    /// corners of `p`'s cell share one feature, a nearest centre of the whole cell) that
    /// feature is the answer with no tree search; else [`Self::nearest`] (of centres at
    /// the same distance, the first by world position). Of centres at the same distance
    /// either may come back, by rules that depend on world positions only (not on the
    /// voxel order); the distance is the same.
    fn nearest_centre(
        &self,
        c: usize,
        p: DVec3,
        hint: Option<usize>,
    ) -> Option<(Nearest, Option<usize>)> {
        let (x, xc) = &self.queries[c];
        if let Some(ijk) = x.certified_feature(*xc, x.voxel(p)) {
            let w = self.grids[c].world(ijk.map(|v| v as usize));
            let n = Nearest {
                dist_mm: w.distance_squared(p).sqrt(),
                ijk,
                world_mm: w,
            };
            return Some((n, None));
        }
        self.nearest(c, p, hint).map(|(d2, t, i, own)| {
            let n = Nearest {
                dist_mm: d2.sqrt(),
                ijk: t.ijk[i],
                world_mm: t.pts[i],
            };
            (n, own.then_some(i))
        })
    }

    /// The profile of the path `arcs` (in order, entry first), with regular samples
    /// every `step_mm` (> 0) of arc length. Errors on an empty path or a bad step.
    pub fn profile(&self, arcs: &[Arc], step_mm: f64) -> Result<Profile> {
        if arcs.is_empty() {
            return Err(Error::Input("profile of an empty path".into()));
        }
        if !(step_mm > 0.0 && step_mm.is_finite()) {
            return Err(Error::Input(format!(
                "profile step {step_mm} mm must be positive"
            )));
        }
        let queries = &self.queries;
        let grids = self.grids.clone();
        let n_o = queries.len();
        // The previous query's nearest site per class starts the next search (samples
        // are 0.5 mm apart, so it is close to the answer).
        let mut hints = vec![None; self.sites.len()];
        let mut nearest_into = |p: DVec3, out: &mut Vec<Option<Nearest>>| {
            for (c, h) in hints.iter_mut().enumerate() {
                out.push(self.nearest_centre(c, p, *h).map(|(n, own)| {
                    if own.is_some() {
                        *h = own;
                    }
                    n
                }));
            }
        };
        let total: f64 = arcs.iter().map(|a| a.length).sum();
        // Breakpoints per arc: local arc lengths of the regular samples inside it, and its
        // two ends; their nearest centres in one flat table (`n_o` per breakpoint);
        // pieces between them: (arc, a, b, breakpoint at a, at b).
        let expect = (total / step_mm) as usize + 2 * arcs.len() + 2;
        let mut samples = Vec::with_capacity(expect + n_o);
        let mut pieces: Vec<Piece> = Vec::with_capacity(expect);
        let mut table: Vec<Option<Nearest>> = Vec::with_capacity(expect * n_o);
        let mut locals: Vec<(f64, Option<SampleKind>)> = Vec::new();
        let mut s0 = 0.0;
        let last = arcs.len() - 1;
        for (ai, arc) in arcs.iter().enumerate() {
            // (local s, the sample it is: None for a joint that is no sample).
            locals.clear();
            let mut k = (s0 / step_mm).ceil() as i64;
            loop {
                let local = k as f64 * step_mm - s0;
                // A sample at a joint belongs to the arc starting there; the last arc
                // takes the path's end too.
                if local > arc.length || (local == arc.length && ai != last) {
                    break;
                }
                locals.push((local.max(0.0), Some(SampleKind::Step)));
                k += 1;
            }
            if locals.first().is_none_or(|l| l.0 > 0.0) {
                locals.insert(0, (0.0, None));
            }
            if locals.last().is_none_or(|l| l.0 < arc.length) {
                locals.push((arc.length, (ai == last).then_some(SampleKind::End)));
            }
            let mut prev: Option<(f64, usize)> = None;
            for &(local, kind) in &locals {
                let p = arc.point_at(local);
                let bp = table.len() / n_o.max(1);
                nearest_into(p, &mut table);
                if let Some(kind) = kind {
                    samples.push(ProfileSample {
                        depth_mm: if kind == SampleKind::End {
                            total
                        } else {
                            s0 + local
                        },
                        point: p,
                        curvature: arc.kappa,
                        kind,
                        nearest: table[bp * n_o..].to_vec(),
                    });
                }
                if let Some((a, ba)) = prev.take() {
                    if local > a {
                        pieces.push((ai, a, local, ba, bp));
                    }
                }
                prev = Some((local, bp));
            }
            s0 += arc.length;
        }
        let at = |bp: usize, c: usize| table[bp * n_o + c];
        // The arc-length start of each arc.
        let starts: Vec<f64> = arcs
            .iter()
            .scan(0.0, |s, a| {
                let v = *s;
                *s += a.length;
                Some(v)
            })
            .collect();
        let mut closest = vec![None; n_o];
        let mut extra = Vec::new();
        for (c, (x, xc)) in queries.iter().enumerate() {
            // The best breakpoint: an upper bound attained by a real voxel centre.
            let mut best: Option<(f64, usize, f64)> = None;
            for (pi, p) in pieces.iter().enumerate() {
                for (s, n) in [(p.1, at(p.3, c)), (p.2, at(p.4, c))] {
                    if let Some(n) = n {
                        if best.is_none_or(|b| n.dist_mm < b.0) {
                            best = Some((n.dist_mm, pi, s));
                        }
                    }
                }
            }
            let Some(mut best) = best else { continue };
            let mut order: Vec<(f64, usize)> = pieces
                .iter()
                .enumerate()
                .filter_map(|(pi, p)| {
                    let (da, db) = (at(p.3, c)?.dist_mm, at(p.4, c)?.dist_mm);
                    Some((0.5 * (da + db - (p.2 - p.1)), pi))
                })
                .collect();
            order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for &(lb, pi) in &order {
                if lb >= best.0 {
                    break;
                }
                let p = &pieces[pi];
                if let Some((d, s, _)) = x.piece_closest(*xc, &arcs[p.0], p.1, p.2, best.0) {
                    if d < best.0 {
                        best = (d, pi, s);
                    }
                }
            }
            let (_, pi, s) = best;
            let ai = pieces[pi].0;
            let point = arcs[ai].point_at(s);
            let mut near = Vec::with_capacity(n_o);
            nearest_into(point, &mut near);
            // The closed form on the piece and the point query measure the same pair up to
            // rounding; keep the smaller, so that the profile's minimum is the path's.
            if let (Some(n), true) = (near[c].as_mut(), best.0 < f64::INFINITY) {
                n.dist_mm = n.dist_mm.min(best.0);
            }
            extra.push(ProfileSample {
                depth_mm: (starts[ai] + s).min(total),
                point,
                curvature: arcs[ai].kappa,
                kind: SampleKind::Closest(c),
                nearest: near,
            });
        }
        samples.extend(extra);
        let rank = |k: SampleKind| match k {
            SampleKind::Step => 0,
            SampleKind::End => 1,
            SampleKind::Closest(c) => 2 + c,
        };
        samples.sort_by(|a, b| {
            a.depth_mm
                .total_cmp(&b.depth_mm)
                .then(rank(a.kind).cmp(&rank(b.kind)))
        });
        for (i, s) in samples.iter().enumerate() {
            if let SampleKind::Closest(c) = s.kind {
                closest[c] = Some(i);
            }
        }
        Ok(Profile {
            classes: self.names.clone(),
            grids,
            step_mm,
            samples,
            closest,
        })
    }
}

/// The header of [`profile_csv`] for the given classes.
pub fn profile_csv_header(classes: &[String]) -> String {
    let mut h = String::from("method,depth_mm,sample,x_mm,y_mm,z_mm,curvature_per_mm");
    for c in classes {
        h.push_str(&format!(
            ",{c}_mm,{c}_i,{c}_j,{c}_k,{c}_x_mm,{c}_y_mm,{c}_z_mm"
        ));
    }
    h.push('\n');
    h
}

/// The rows of `profile` as CSV (no header; see [`profile_csv_header`]): per sample the
/// method, depth (mm), `step`, `end` or `closest_<class>`, the point (world mm), the
/// curvature (1/mm) and per class the exact distance (mm), the nearest voxel (i, j, k)
/// on the class's grid and its centre (world mm); empty fields for a class without
/// voxels. Millimetres to 4 decimals, curvature to 7.
pub fn profile_csv(method: &str, profile: &Profile) -> String {
    let mut out = String::new();
    for s in &profile.samples {
        let kind = match s.kind {
            SampleKind::Step => "step".to_string(),
            SampleKind::End => "end".to_string(),
            SampleKind::Closest(c) => format!("closest_{}", profile.classes[c]),
        };
        out.push_str(&format!(
            "{method},{:.4},{kind},{:.4},{:.4},{:.4},{:.7}",
            s.depth_mm, s.point.x, s.point.y, s.point.z, s.curvature
        ));
        for n in &s.nearest {
            match n {
                Some(n) => out.push_str(&format!(
                    ",{:.4},{},{},{},{:.4},{:.4},{:.4}",
                    n.dist_mm,
                    n.ijk[0],
                    n.ijk[1],
                    n.ijk[2],
                    n.world_mm.x,
                    n.world_mm.y,
                    n.world_mm.z
                )),
                None => out.push_str(",,,,,,,"),
            }
        }
        out.push('\n');
    }
    out
}

/// A profile as stored by the sweep, one per best path (`profiles.json`), columnar:
///
/// ```json
/// {"method": "map", "step_mm": 0.5,
///  "depth_mm": [0, 0.5, 1, …, 61.2345],
///  "curvature_per_mm": [0, 0, …, 0.0213456],
///  "dist_mm": [[d0, d1, …], [d0, d1, …]],
///  "nearest_ijk": [[i0, j0, k0, i1, j1, k1, …], […]],
///  "closest": [37, 102]}
/// ```
///
/// * `n` samples, by increasing depth (arc length from the entry, mm): the regular
///   samples at multiples of `step_mm`, the path's end (the last sample), and per class
///   its exact closest approach (at equal depth after the regular sample).
/// * `curvature_per_mm[i]`: κ (1/mm) of the arc sample i lies on.
/// * `dist_mm[c][i]`: exact distance (mm) from sample i to the nearest obstacle voxel
///   centre of class c (classes in the order of the file's `obstacle_classes`);
///   `nearest_ijk[c][3i..3i+3]`: that voxel centre's (i, j, k) on class c's grid
///   (the file's `grids[c]`). A class without voxels has empty lists.
/// * `closest[c]`: index of class c's closest-approach sample (null without voxels);
///   `dist_mm[c][closest[c]]` is the path's clearance to c, the minimum of `dist_mm[c]`.
/// * Depth and distances are rounded to 0.001 mm, curvature to 1e-7 /mm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProfileRecord {
    pub method: String,
    pub step_mm: f64,
    pub depth_mm: Vec<f64>,
    pub curvature_per_mm: Vec<f64>,
    pub dist_mm: Vec<Vec<f64>>,
    pub nearest_ijk: Vec<Vec<u32>>,
    pub closest: Vec<Option<usize>>,
}

/// `v` to the nearest multiple k·10⁻ᵈ of `unit` = 10⁻ᵈ, as the double nearest to that
/// decimal (so it prints in its shortest form): k / 10ᵈ, a correctly rounded division of
/// two exact doubles, is that double (what printing k·unit with d decimals and parsing
/// it back gives; a unit test compares the two).
fn round_to(v: f64, unit: f64) -> f64 {
    let digits = (-unit.log10()).ceil().max(0.0) as i32;
    (v / unit).round() / 10f64.powi(digits)
}

impl ProfileRecord {
    /// The stored form of `p` (rounded, see the type's docs).
    pub fn of(method: &str, p: &Profile) -> ProfileRecord {
        let n_o = p.classes.len();
        let has = |c: usize| p.samples.iter().any(|s| s.nearest[c].is_some());
        ProfileRecord {
            method: method.to_string(),
            step_mm: p.step_mm,
            depth_mm: p
                .samples
                .iter()
                .map(|s| round_to(s.depth_mm, 1e-3))
                .collect(),
            curvature_per_mm: p
                .samples
                .iter()
                .map(|s| round_to(s.curvature, 1e-7))
                .collect(),
            dist_mm: (0..n_o)
                .map(|c| {
                    if !has(c) {
                        return Vec::new();
                    }
                    p.samples
                        .iter()
                        .map(|s| s.nearest[c].map_or(f64::NAN, |n| round_to(n.dist_mm, 1e-3)))
                        .collect()
                })
                .collect(),
            nearest_ijk: (0..n_o)
                .map(|c| {
                    let mut v = Vec::with_capacity(3 * p.samples.len());
                    for n in p.samples.iter().filter_map(|s| s.nearest[c]) {
                        v.extend_from_slice(&n.ijk);
                    }
                    v
                })
                .collect(),
            closest: p.closest.clone(),
        }
    }
}

/// The text of `profiles.json`: the profile of each entry's chosen path, one entry per
/// line, by entry id:
///
/// ```json
/// {"format": "needleplan-profiles-1",
///  "obstacle_classes": ["vessels", "ventricles"],
///  "profiles": [
/// {"id": 0, "profile": {…ProfileRecord…}},
/// {"id": 3, "profile": {…}}
/// ]}
/// ```
///
/// `profile` is a [`ProfileRecord`]; an entry without a path has no line. Voxel indices
/// refer to each class's obstacle grid: the label volume's (the grid of the sweep's
/// `map_*.nii.gz`) unless the scenario gives the class masks on a grid of their own.
pub fn profiles_json(classes: &[String], items: &[(usize, &ProfileRecord)]) -> String {
    let mut s = format!(
        "{{\"format\": \"needleplan-profiles-1\",\n\"obstacle_classes\": {},\n\"profiles\": [\n",
        serde_json::to_string(classes).expect("names serialise")
    );
    for (i, (id, p)) in items.iter().enumerate() {
        s.push_str(&format!(
            "{{\"id\": {id}, \"profile\": {}}}{}\n",
            serde_json::to_string(p).expect("profiles serialise"),
            if i + 1 < items.len() { "," } else { "" }
        ));
    }
    s.push_str("]}\n");
    s
}

#[cfg(test)]
mod tests {
    use super::round_to;

    /// The rule `round_to` replaced: print at the unit's precision and parse back.
    fn printed(v: f64, unit: f64) -> f64 {
        let r = (v / unit).round() * unit;
        let digits = (-unit.log10()).ceil().max(0.0) as usize;
        format!("{r:.digits$}").parse().unwrap_or(r)
    }

    #[test]
    fn rounding_equals_printing_and_parsing_back() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(446);
        for unit in [1e-3, 1e-7] {
            for i in 0..200_000 {
                // Values of every size the profiles hold, and exact ties k + ½ units.
                let u: f64 = rng.random();
                let v = match i % 4 {
                    0 => (u - 0.5) * 400.0,
                    1 => u * 0.05,
                    2 => (rng.random_range(0..2_000_000u64) as f64 - 1e6 + 0.5) * unit,
                    _ => (u - 0.5) * 1e-5,
                };
                let (a, b) = (round_to(v, unit), printed(v, unit));
                assert!(a.to_bits() == b.to_bits(), "{v} at {unit}: {a} against {b}");
            }
            for v in [0.0, -0.0, f64::NAN, f64::INFINITY, -f64::INFINITY] {
                let (a, b) = (round_to(v, unit), printed(v, unit));
                assert!(
                    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "{v}"
                );
            }
        }
    }
}
