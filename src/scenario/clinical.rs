//! Clinical targets: a target point (world mm or AC-PC coordinates), the final straight
//! segment a DBS lead needs, and the cone its heading must lie in.
//!
//! **The AC-PC frame.** From three fiducials in world mm (RAS): the anterior
//! commissure AC, the posterior commissure PC and a midline point M (mid-sagittal,
//! usually interhemispheric, above the AC-PC line):
//!
//! * y = (AC − PC)/‖AC − PC‖, anterior;
//! * z = the part of M − PC perpendicular to y, normalised, turned to point superior
//!   (world +z); it lies in the mid-sagittal plane through AC, PC and M;
//! * x = y × z, to the right (a left target has negative x);
//! * the origin is the mid-commissural point (AC + PC)/2 by default, or AC or PC
//!   (`target.acpc_origin`).
//!
//! A point (x, y, z) in AC-PC mm is `origin + x·X + y·Y + z·Z` in world mm.

use std::path::Path;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::Scenario;
use crate::error::{Error, Result};

/// The three AC-PC fiducials (world mm, RAS).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcpcFiducials {
    pub ac: [f64; 3],
    pub pc: [f64; 3],
    pub midline: [f64; 3],
}

/// Where the AC-PC frame has its origin.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AcpcOrigin {
    /// The mid-commissural point (AC + PC)/2.
    #[default]
    Mcp,
    Ac,
    Pc,
}

/// The cone of allowed final headings: within `max_angle_deg` of `direction`, which
/// points from the entry side toward the target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Approach {
    pub direction: [f64; 3],
    pub max_angle_deg: f64,
}

/// The default of `target.tolerance_mm`.
pub const DEFAULT_TOLERANCE_MM: f64 = 1.0;

/// Serde's test for an unset `final_straight_mm`.
pub fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// The AC-PC frame of three fiducials: origin and unit axes in world mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcpcFrame {
    pub origin: DVec3,
    pub x: DVec3,
    pub y: DVec3,
    pub z: DVec3,
}

/// Distance (mm) the midline point must keep from the AC-PC line.
const MIN_MIDLINE_OFFSET_MM: f64 = 1.0;

impl AcpcFrame {
    /// The frame of `f` (module docs); an error names collinear or coincident fiducials.
    pub fn new(f: &AcpcFiducials, origin: AcpcOrigin) -> Result<AcpcFrame> {
        let ac = DVec3::from_array(f.ac);
        let pc = DVec3::from_array(f.pc);
        let m = DVec3::from_array(f.midline);
        if !(ac.is_finite() && pc.is_finite() && m.is_finite()) {
            return Err(Error::Scenario(
                "target.acpc: a fiducial is not finite".into(),
            ));
        }
        let d = ac - pc;
        if d.length() < 1e-6 {
            return Err(Error::Scenario(
                "target.acpc: AC and PC coincide; the AC-PC line is undefined".into(),
            ));
        }
        let y = d / d.length();
        let w = m - pc;
        let perp = w - w.dot(y) * y;
        if perp.length() < MIN_MIDLINE_OFFSET_MM {
            return Err(Error::Scenario(format!(
                "target.acpc: the fiducials are collinear (the midline point lies {:.3} mm from the AC-PC line; it must be at least {MIN_MIDLINE_OFFSET_MM} mm off it)",
                perp.length()
            )));
        }
        let mut z = perp / perp.length();
        if z.z < 0.0 {
            z = -z;
        }
        let x = y.cross(z);
        let origin = match origin {
            AcpcOrigin::Mcp => 0.5 * (ac + pc),
            AcpcOrigin::Ac => ac,
            AcpcOrigin::Pc => pc,
        };
        Ok(AcpcFrame { origin, x, y, z })
    }

    /// World mm (RAS) of a point in AC-PC mm.
    pub fn to_world(&self, p: DVec3) -> DVec3 {
        self.origin + p.x * self.x + p.y * self.y + p.z * self.z
    }

    /// AC-PC mm of a world point.
    pub fn to_acpc(&self, w: DVec3) -> DVec3 {
        let d = w - self.origin;
        DVec3::new(d.dot(self.x), d.dot(self.y), d.dot(self.z))
    }
}

/// Reads AC, PC and the midline point from a 3D Slicer markups file (`.mrk.json`):
/// control points labelled `AC`, `PC` and `MS` or `IH` (any case), in RAS or LPS as
/// the markup's `coordinateSystem` says (LPS when unset, as Slicer writes it).
pub fn read_acpc_markups(path: &Path) -> Result<AcpcFiducials> {
    let name = path.display();
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::Input(format!("target.acpc_markups {name}: {e}")))?;
    let doc: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::Input(format!("target.acpc_markups {name}: not JSON: {e}")))?;
    let markups = doc
        .get("markups")
        .and_then(|m| m.as_array())
        .ok_or_else(|| Error::Input(format!("target.acpc_markups {name}: no \"markups\" list")))?;
    let (mut ac, mut pc, mut ms) = (None, None, None);
    for mk in markups {
        let lps = match mk.get("coordinateSystem").and_then(|c| c.as_str()) {
            None | Some("LPS") => true,
            Some("RAS") => false,
            Some(other) => {
                return Err(Error::Input(format!(
                    "target.acpc_markups {name}: unknown coordinateSystem {other:?} (RAS or LPS)"
                )))
            }
        };
        let points = mk.get("controlPoints").and_then(|c| c.as_array());
        for cp in points.into_iter().flatten() {
            let label = cp.get("label").and_then(|l| l.as_str()).unwrap_or("");
            let pos = cp
                .get("position")
                .and_then(|p| p.as_array())
                .filter(|p| p.len() == 3)
                .and_then(|p| {
                    let v: Option<Vec<f64>> = p.iter().map(|x| x.as_f64()).collect();
                    v
                })
                .ok_or_else(|| {
                    Error::Input(format!(
                        "target.acpc_markups {name}: control point {label:?} has no position [x, y, z]"
                    ))
                })?;
            let mut p = [pos[0], pos[1], pos[2]];
            if lps {
                p[0] = -p[0];
                p[1] = -p[1];
            }
            let slot = match label.trim().to_ascii_uppercase().as_str() {
                "AC" => &mut ac,
                "PC" => &mut pc,
                "MS" | "IH" => &mut ms,
                _ => {
                    return Err(Error::Input(format!(
                        "target.acpc_markups {name}: unknown control point label {label:?} (expected AC, PC and MS or IH)"
                    )))
                }
            };
            if slot.replace(p).is_some() {
                return Err(Error::Input(format!(
                    "target.acpc_markups {name}: the label {label:?} appears twice"
                )));
            }
        }
    }
    let need = |v: Option<[f64; 3]>, what: &str| {
        v.ok_or_else(|| {
            Error::Input(format!(
                "target.acpc_markups {name}: no control point labelled {what}"
            ))
        })
    };
    Ok(AcpcFiducials {
        ac: need(ac, "AC")?,
        pc: need(pc, "PC")?,
        midline: need(ms, "MS or IH")?,
    })
}

impl Scenario {
    /// The AC-PC frame of the scenario's fiducials (`target.acpc` or
    /// `target.acpc_markups`), `None` when it has neither.
    pub fn acpc_frame(&self) -> Result<Option<AcpcFrame>> {
        let t = &self.target;
        let fid = match (&t.acpc, &t.acpc_markups) {
            (Some(_), Some(_)) => {
                return Err(Error::Scenario(
                    "target.acpc and target.acpc_markups both given; use one".into(),
                ))
            }
            (Some(f), None) => *f,
            (None, Some(m)) => read_acpc_markups(&self.resolve(m))?,
            (None, None) => return Ok(None),
        };
        AcpcFrame::new(&fid, t.acpc_origin.unwrap_or_default()).map(Some)
    }

    /// The target point in world mm (`target.point`, or `target.point_acpc` through the
    /// AC-PC frame), `None` when the goal is a region.
    pub fn target_point(&self) -> Result<Option<DVec3>> {
        let t = &self.target;
        match (t.point, t.point_acpc) {
            (Some(_), Some(_)) => Err(Error::Scenario(
                "target.point and target.point_acpc both given; use one".into(),
            )),
            (Some(p), None) => Ok(Some(DVec3::from_array(p))),
            (None, Some(a)) => {
                let frame = self.acpc_frame()?.ok_or_else(|| {
                    Error::Scenario(
                        "target.point_acpc needs the fiducials: target.acpc = { ac, pc, midline } or target.acpc_markups".into(),
                    )
                })?;
                Ok(Some(frame.to_world(DVec3::from_array(a))))
            }
            (None, None) => Ok(None),
        }
    }

    /// True when the scenario constrains how a path ends: a target point, a final
    /// straight segment or an approach cone.
    pub fn has_clinical_target(&self) -> bool {
        let t = &self.target;
        t.point.is_some()
            || t.point_acpc.is_some()
            || t.final_straight_mm > 0.0
            || t.approach.is_some()
    }

    /// The range checks of the clinical keys (one message naming the key).
    pub(crate) fn validate_clinical(&self) -> Result<()> {
        let t = &self.target;
        let param = |name: &'static str, msg: String| Error::Param { name, msg };
        for (name, p) in [
            ("target.point", t.point),
            ("target.point_acpc", t.point_acpc),
        ] {
            if let Some(p) = p {
                if !p.iter().all(|v| v.is_finite() && v.abs() < 1e5) {
                    return Err(param(name, format!("{p:?} is not a finite point")));
                }
            }
        }
        if let Some(tol) = t.tolerance_mm {
            if !(tol.is_finite() && tol > 0.0 && tol <= 50.0) {
                return Err(param(
                    "target.tolerance_mm",
                    format!("{tol} is outside (0, 50]"),
                ));
            }
            if t.point.is_none() && t.point_acpc.is_none() {
                return Err(param(
                    "target.tolerance_mm",
                    "needs a target point (target.point or target.point_acpc)".into(),
                ));
            }
        }
        let l = t.final_straight_mm;
        if !(l.is_finite() && (0.0..=200.0).contains(&l)) {
            return Err(param(
                "target.final_straight_mm",
                format!("{l} is outside [0, 200]"),
            ));
        }
        if let Some(a) = t.approach {
            let d = DVec3::from_array(a.direction);
            if !(d.is_finite() && d.length() > 1e-9) {
                return Err(param(
                    "target.approach.direction",
                    format!("{:?} is not a usable direction", a.direction),
                ));
            }
            let m = a.max_angle_deg;
            if !(m.is_finite() && m > 0.0 && m <= 90.0) {
                return Err(param(
                    "target.approach.max_angle_deg",
                    format!("{m} is outside (0, 90]"),
                ));
            }
        }
        if (t.point.is_some() || t.point_acpc.is_some()) && t.shell.is_some() {
            return Err(Error::Scenario(
                "target.point and target.shell exclude each other: the point is the goal".into(),
            ));
        }
        if t.point_acpc.is_none() && (t.acpc.is_some() || t.acpc_markups.is_some()) {
            // Fiducials alone are fine (`needleplan acpc` uses them), but they must be valid.
            self.acpc_frame()?;
        }
        if t.acpc_origin.is_some() && t.acpc.is_none() && t.acpc_markups.is_none() {
            return Err(param(
                "target.acpc_origin",
                "needs target.acpc or target.acpc_markups".into(),
            ));
        }
        self.target_point()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fid() -> AcpcFiducials {
        AcpcFiducials {
            ac: [0.5, 1.5, -4.0],
            pc: [0.5, -24.5, -2.0],
            midline: [0.5, -10.0, 40.0],
        }
    }

    #[test]
    fn hand_computed_frame() {
        // AC − PC = (0, 26, −2): y = (0, 13, −1)/√170. M − PC = (0, 14.5, 42); its part
        // along y is (14.5·13 − 42)/√170 · y, so z ∝ (0, 14.5, 42) − (146.5/170)(0, 13, −1)
        // = (0, 14.5 − 11.2029…, 42 + 0.86176…) ∝ (0, 1, 13): z = (0, 1, 13)/√170.
        // x = y × z = (13·13 + 1, 0, 0)/170 = (1, 0, 0).
        let f = AcpcFrame::new(&fid(), AcpcOrigin::Mcp).unwrap();
        let s = 170f64.sqrt();
        assert!((f.y - DVec3::new(0.0, 13.0 / s, -1.0 / s)).length() < 1e-12);
        assert!((f.z - DVec3::new(0.0, 1.0 / s, 13.0 / s)).length() < 1e-12);
        assert!((f.x - DVec3::X).length() < 1e-12);
        assert!((f.origin - DVec3::new(0.5, -11.5, -3.0)).length() < 1e-12);
        // "12 mm lateral (left), 2 mm posterior, 4 mm inferior to the MCP".
        let w = f.to_world(DVec3::new(-12.0, -2.0, -4.0));
        let want = DVec3::new(
            0.5 - 12.0,
            -11.5 + (-2.0 * 13.0 - 4.0) / s,
            -3.0 + (2.0 - 52.0) / s,
        );
        assert!((w - want).length() < 1e-12, "{w} {want}");
        let ac = AcpcFrame::new(&fid(), AcpcOrigin::Ac).unwrap();
        assert!((ac.to_world(DVec3::ZERO) - DVec3::new(0.5, 1.5, -4.0)).length() < 1e-12);
        let pc = AcpcFrame::new(&fid(), AcpcOrigin::Pc).unwrap();
        assert!(
            (pc.to_acpc(DVec3::new(0.5, 1.5, -4.0)) - DVec3::new(0.0, 2.0 * s, 0.0)).length()
                < 1e-12
        );
    }

    #[test]
    fn round_trip_and_right_handed() {
        let mut rng = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 40.0 - 20.0
        };
        for _ in 0..500 {
            let f = AcpcFiducials {
                ac: [next(), 10.0 + next(), next()],
                pc: [next(), -20.0 + next(), next()],
                midline: [next(), next(), 60.0 + next()],
            };
            let Ok(fr) = AcpcFrame::new(&f, AcpcOrigin::Mcp) else {
                continue;
            };
            assert!((fr.x.cross(fr.y) - fr.z).length() < 1e-12);
            assert!(fr.z.z >= 0.0);
            let p = DVec3::new(next(), next(), next());
            let back = fr.to_acpc(fr.to_world(p));
            assert!((back - p).length() < 1e-9, "{p} {back}");
        }
    }

    #[test]
    fn bad_fiducials_are_named() {
        let mut f = fid();
        // On the AC-PC line, beyond PC: PC − (AC − PC).
        f.midline = [0.5, -24.5 - 26.0, -2.0 + 2.0];
        let e = AcpcFrame::new(&f, AcpcOrigin::Mcp).unwrap_err().to_string();
        assert!(e.contains("collinear"), "{e}");
        f.pc = f.ac;
        let e = AcpcFrame::new(&f, AcpcOrigin::Mcp).unwrap_err().to_string();
        assert!(e.contains("coincide"), "{e}");
    }

    #[test]
    fn markups_in_lps_equal_fiducials_in_ras() {
        let dir = std::env::temp_dir().join(format!("needleplan-acpc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = fid();
        let lps = |p: [f64; 3]| [-p[0], -p[1], p[2]];
        let doc = serde_json::json!({
            "@schema": "https://raw.githubusercontent.com/slicer/slicer/main/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#",
            "markups": [{
                "type": "Fiducial",
                "coordinateSystem": "LPS",
                "controlPoints": [
                    {"id": "1", "label": "ac", "position": lps(f.ac)},
                    {"id": "2", "label": "PC", "position": lps(f.pc)},
                    {"id": "3", "label": "IH", "position": lps(f.midline)},
                ]
            }]
        });
        let path = dir.join("acpc.mrk.json");
        std::fs::write(&path, doc.to_string()).unwrap();
        assert_eq!(read_acpc_markups(&path).unwrap(), f);
        let bad = doc.to_string().replace("\"IH\"", "\"RN\"");
        std::fs::write(&path, bad).unwrap();
        let e = read_acpc_markups(&path).unwrap_err().to_string();
        assert!(e.contains("unknown control point label \"RN\""), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
