//! Trajectories planned elsewhere: 3D Slicer markups (`.mrk.json`, lines and curves,
//! RAS or LPS) and CSV files (entry and target points, or polylines), read into world
//! millimetres RAS+ (D1).
//!
//! Markups: every markup of type `Line` or `Curve` is one trajectory, its control
//! points in order (a curve is scored as the polyline through its control points).
//! `coordinateSystem` is `"RAS"` or `"LPS"` (absent: LPS, as in Slicer's schema); LPS
//! points are turned to RAS by negating x and y. `coordinateUnits`, when present, must
//! be `"mm"`. Other markup types are refused.
//!
//! CSV (comma-separated, a header row, `#` comment lines and blank lines ignored,
//! header names case-insensitive):
//! * straight trajectories: `entry_x,entry_y,entry_z,target_x,target_y,target_z`,
//!   optionally with a `name` column; one trajectory per row;
//! * polylines: `name,x,y,z`; consecutive rows with the same name are one polyline.
//!
//! CSV coordinates are in the system the caller names (RAS by default).

use std::path::Path;

use glam::DVec3;
use serde_json::Value;

use crate::error::{Error, Result};

/// A patient coordinate system of input points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CoordinateSystem {
    /// Right, anterior, superior (NIfTI world, needleplan's own).
    Ras,
    /// Left, posterior, superior (DICOM, ITK, Slicer's default for files).
    Lps,
}

impl CoordinateSystem {
    /// Parses `RAS` or `LPS` (any case); anything else is an error naming it.
    pub fn parse(s: &str) -> Result<Self> {
        match s.trim().to_ascii_uppercase().as_str() {
            "RAS" => Ok(CoordinateSystem::Ras),
            "LPS" => Ok(CoordinateSystem::Lps),
            _ => Err(Error::Input(format!(
                "unknown coordinate system {s:?} (expected RAS or LPS)"
            ))),
        }
    }

    /// The point in RAS.
    pub fn to_ras(self, p: DVec3) -> DVec3 {
        match self {
            CoordinateSystem::Ras => p,
            CoordinateSystem::Lps => DVec3::new(-p.x, -p.y, p.z),
        }
    }
}

/// How a trajectory was given.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Two points, entry and target.
    Straight,
    /// A polyline of two or more points.
    Polyline,
}

/// One trajectory to score: its points (world mm, RAS+) from the entry to the tip.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub name: String,
    pub kind: Kind,
    pub points: Vec<DVec3>,
}

/// Reads the trajectories of a markups (`.json`) or CSV (`.csv`) file.
/// `csv_system` is the coordinate system of CSV points.
pub fn read_trajectories(path: &Path, csv_system: CoordinateSystem) -> Result<Vec<Trajectory>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let at = |e: Error| match e {
        Error::Input(m) => Error::Input(format!("{}: {m}", path.display())),
        other => other,
    };
    let out = if name.ends_with(".json") {
        parse_markups(&text).map_err(at)?
    } else if name.ends_with(".csv") {
        parse_csv(&text, csv_system).map_err(at)?
    } else {
        return Err(Error::Input(format!(
            "{}: expected a 3D Slicer markups file (.mrk.json) or a CSV file (.csv)",
            path.display()
        )));
    };
    if out.is_empty() {
        return Err(Error::Input(format!(
            "{}: no trajectories in the file",
            path.display()
        )));
    }
    Ok(out)
}

fn number3(v: &Value) -> Option<DVec3> {
    let a = v.as_array()?;
    if a.len() != 3 {
        return None;
    }
    let x = a[0].as_f64()?;
    let y = a[1].as_f64()?;
    let z = a[2].as_f64()?;
    (x.is_finite() && y.is_finite() && z.is_finite()).then(|| DVec3::new(x, y, z))
}

/// Parses the text of a 3D Slicer markups file.
pub fn parse_markups(text: &str) -> Result<Vec<Trajectory>> {
    let doc: Value = serde_json::from_str(text)
        .map_err(|e| Error::Input(format!("not a JSON markups file: {e}")))?;
    let markups = doc
        .get("markups")
        .and_then(Value::as_array)
        .ok_or_else(|| Error::Input("no \"markups\" list (not a 3D Slicer markups file)".into()))?;
    let mut out = Vec::new();
    for (mi, m) in markups.iter().enumerate() {
        let name = m
            .get("name")
            .and_then(Value::as_str)
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .unwrap_or_else(|| format!("markup-{}", mi + 1));
        let what = format!("markup {} ({name:?})", mi + 1);
        let ty = m.get("type").and_then(Value::as_str).unwrap_or("");
        let kind = match ty {
            "Line" => Kind::Straight,
            "Curve" => Kind::Polyline,
            _ => {
                return Err(Error::Input(format!(
                    "{what}: type {ty:?} is not a trajectory (expected \"Line\" or \"Curve\")"
                )))
            }
        };
        let system = match m.get("coordinateSystem") {
            None => CoordinateSystem::Lps,
            Some(Value::String(s)) => {
                CoordinateSystem::parse(s).map_err(|e| Error::Input(format!("{what}: {e}")))?
            }
            Some(v) => {
                return Err(Error::Input(format!(
                    "{what}: unknown coordinate system {v} (expected \"RAS\" or \"LPS\")"
                )))
            }
        };
        if let Some(u) = m.get("coordinateUnits") {
            if u.as_str() != Some("mm") {
                return Err(Error::Input(format!(
                    "{what}: coordinate units {u} are not \"mm\""
                )));
            }
        }
        let cps = m
            .get("controlPoints")
            .and_then(Value::as_array)
            .map(Vec::as_slice)
            .unwrap_or(&[]);
        let mut points = Vec::with_capacity(cps.len());
        for (pi, cp) in cps.iter().enumerate() {
            let p = cp.get("position").and_then(number3).ok_or_else(|| {
                Error::Input(format!(
                    "{what}: control point {} has no position [x, y, z] of three finite numbers",
                    pi + 1
                ))
            })?;
            points.push(system.to_ras(p));
        }
        check_points(&what, kind, &points)?;
        out.push(Trajectory { name, kind, points });
    }
    Ok(out)
}

fn check_points(what: &str, kind: Kind, points: &[DVec3]) -> Result<()> {
    if points.len() < 2 {
        return Err(Error::Input(format!(
            "{what}: {} control point{}, a trajectory needs at least 2",
            points.len(),
            if points.len() == 1 { "" } else { "s" }
        )));
    }
    if kind == Kind::Straight && points.len() != 2 {
        return Err(Error::Input(format!(
            "{what}: a line has {} control points, expected 2",
            points.len()
        )));
    }
    if let Some(i) = points.windows(2).position(|w| w[0] == w[1]) {
        return Err(Error::Input(format!(
            "{what}: points {} and {} coincide",
            i + 1,
            i + 2
        )));
    }
    Ok(())
}

/// Splits one CSV line into trimmed fields (double quotes group, `""` escapes).
fn csv_fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur).trim().to_string()),
            _ => cur.push(c),
        }
    }
    out.push(cur.trim().to_string());
    out
}

/// Parses the text of a CSV trajectory file (see the module docs).
pub fn parse_csv(text: &str, system: CoordinateSystem) -> Result<Vec<Trajectory>> {
    let mut rows = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_start_matches('\u{feff}')))
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (hl, header) = rows
        .next()
        .ok_or_else(|| Error::Input("empty CSV file".into()))?;
    let cols: Vec<String> = csv_fields(header)
        .into_iter()
        .map(|c| c.to_ascii_lowercase())
        .collect();
    let col = |n: &str| cols.iter().position(|c| c == n);
    let straight = [
        "entry_x", "entry_y", "entry_z", "target_x", "target_y", "target_z",
    ];
    let idx: Vec<Option<usize>> = straight.iter().map(|n| col(n)).collect();
    let name_col = col("name");
    let kind = if idx.iter().all(Option::is_some) {
        Kind::Straight
    } else if let (Some(_), Some(_), Some(_), Some(_)) = (name_col, col("x"), col("y"), col("z")) {
        Kind::Polyline
    } else {
        return Err(Error::Input(format!(
            "line {hl}: header {header:?} has neither entry_x,entry_y,entry_z,target_x,target_y,target_z nor name,x,y,z"
        )));
    };
    let value = |fields: &[String], c: usize, line: usize| -> Result<f64> {
        let f = fields.get(c).map(String::as_str).unwrap_or("");
        match f.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(Error::Input(format!(
                "line {line}: column {:?} holds {f:?}, not a finite number",
                cols[c]
            ))),
        }
    };
    let mut out: Vec<Trajectory> = Vec::new();
    for (line, text) in rows {
        let fields = csv_fields(text);
        if fields.len() > cols.len() {
            return Err(Error::Input(format!(
                "line {line}: {} fields, the header has {}",
                fields.len(),
                cols.len()
            )));
        }
        let name = name_col
            .and_then(|c| fields.get(c))
            .filter(|s| !s.is_empty())
            .cloned();
        match kind {
            Kind::Straight => {
                let v: Vec<f64> = idx
                    .iter()
                    .map(|c| value(&fields, c.expect("checked"), line))
                    .collect::<Result<_>>()?;
                let e = system.to_ras(DVec3::new(v[0], v[1], v[2]));
                let t = system.to_ras(DVec3::new(v[3], v[4], v[5]));
                let name = name.unwrap_or_else(|| format!("row-{}", out.len() + 1));
                check_points(&format!("line {line} ({name:?})"), kind, &[e, t])?;
                out.push(Trajectory {
                    name,
                    kind,
                    points: vec![e, t],
                });
            }
            Kind::Polyline => {
                let name = name.ok_or_else(|| {
                    Error::Input(format!("line {line}: a polyline row needs a name"))
                })?;
                let p = system.to_ras(DVec3::new(
                    value(&fields, col("x").expect("checked"), line)?,
                    value(&fields, col("y").expect("checked"), line)?,
                    value(&fields, col("z").expect("checked"), line)?,
                ));
                match out.last_mut() {
                    Some(t) if t.name == name => t.points.push(p),
                    _ => {
                        if out.iter().any(|t| t.name == name) {
                            return Err(Error::Input(format!(
                                "line {line}: the rows of polyline {name:?} are not consecutive"
                            )));
                        }
                        out.push(Trajectory {
                            name,
                            kind,
                            points: vec![p],
                        });
                    }
                }
            }
        }
    }
    if kind == Kind::Polyline {
        for t in &out {
            check_points(&format!("polyline {:?}", t.name), kind, &t.points)?;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markups_lines_and_curves_in_ras_and_lps() {
        let text = r#"{"markups": [
            {"type": "Line", "name": "A", "coordinateSystem": "LPS", "coordinateUnits": "mm",
             "controlPoints": [{"position": [1, 2, 3]}, {"position": [4, 5, 6]}]},
            {"type": "Curve", "name": "B", "coordinateSystem": "RAS",
             "controlPoints": [{"position": [1, 2, 3]}, {"position": [4, 5, 6]}, {"position": [7, 5, 6]}]},
            {"type": "Line", "controlPoints": [{"position": [1, 0, 0]}, {"position": [0, 1, 0]}]}
        ]}"#;
        let t = parse_markups(text).unwrap();
        assert_eq!(t.len(), 3);
        assert_eq!(t[0].name, "A");
        assert_eq!(t[0].kind, Kind::Straight);
        assert_eq!(
            t[0].points,
            vec![DVec3::new(-1.0, -2.0, 3.0), DVec3::new(-4.0, -5.0, 6.0)]
        );
        assert_eq!(t[1].kind, Kind::Polyline);
        assert_eq!(t[1].points[2], DVec3::new(7.0, 5.0, 6.0));
        // No coordinateSystem: Slicer's default, LPS.
        assert_eq!(t[2].name, "markup-3");
        assert_eq!(t[2].points[0], DVec3::new(-1.0, 0.0, 0.0));
    }

    #[test]
    fn bad_markups_get_one_line_errors() {
        for (text, needle) in [
            (
                r#"{"markups": [{"type": "Line", "coordinateSystem": "XYZ", "controlPoints": []}]}"#,
                "unknown coordinate system \"XYZ\"",
            ),
            (
                r#"{"markups": [{"type": "Curve", "name": "c", "coordinateSystem": "RAS", "controlPoints": [{"position": [1, 2, 3]}]}]}"#,
                "1 control point, a trajectory needs at least 2",
            ),
            (
                r#"{"markups": [{"type": "Fiducial", "controlPoints": []}]}"#,
                "type \"Fiducial\" is not a trajectory",
            ),
            (
                r#"{"markups": [{"type": "Line", "coordinateUnits": "um", "controlPoints": []}]}"#,
                "not \"mm\"",
            ),
            (
                r#"{"markups": [{"type": "Curve", "controlPoints": [{"position": [1, 2]}, {"position": [1, 2, 3]}]}]}"#,
                "control point 1 has no position",
            ),
            (r#"{"nothing": 1}"#, "no \"markups\" list"),
            ("{", "not a JSON markups file"),
        ] {
            let m = parse_markups(text).unwrap_err().to_string();
            assert!(m.contains(needle), "{text}: {m}");
            assert!(!m.contains('\n'), "{m}");
        }
    }

    #[test]
    fn csv_straight_and_polylines() {
        let s = "# planned by hand\nname,entry_x,entry_y,entry_z,target_x,target_y,target_z\n\
                 \"left, 1\",-30,-20,60,-11,-13,-7\n,1,2,3,4,5,6\n";
        let t = parse_csv(s, CoordinateSystem::Ras).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].name, "left, 1");
        assert_eq!(t[0].points[1], DVec3::new(-11.0, -13.0, -7.0));
        assert_eq!(t[1].name, "row-2");
        let t = parse_csv(
            "entry_x,entry_y,entry_z,target_x,target_y,target_z\n1,2,3,4,5,6\n",
            CoordinateSystem::Lps,
        )
        .unwrap();
        assert_eq!(t[0].points[0], DVec3::new(-1.0, -2.0, 3.0));
        let p = "Name,X,Y,Z\na,0,0,0\na,1,0,0\na,2,1,0\nb,5,5,5\nb,6,6,6\n";
        let t = parse_csv(p, CoordinateSystem::Ras).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].points.len(), 3);
        assert_eq!(t[0].kind, Kind::Polyline);
        assert_eq!(t[1].points[1], DVec3::new(6.0, 6.0, 6.0));
    }

    #[test]
    fn bad_csv_gets_one_line_errors() {
        for (text, needle) in [
            ("a,b,c\n1,2,3\n", "has neither"),
            (
                "name,x,y,z\na,0,0,0\nb,1,1,1\nb,2,2,2\n",
                "polyline \"a\": 1 control point",
            ),
            ("name,x,y,z\na,0,0,0\nb,1,1,1\na,2,2,2\n", "not consecutive"),
            ("name,x,y,z\na,0,zero,0\n", "column \"y\" holds \"zero\""),
            (
                "entry_x,entry_y,entry_z,target_x,target_y,target_z\n1,2,3,1,2,3\n",
                "coincide",
            ),
            ("", "empty CSV"),
        ] {
            let m = parse_csv(text, CoordinateSystem::Ras)
                .unwrap_err()
                .to_string();
            assert!(m.contains(needle), "{text}: {m}");
            assert!(!m.contains('\n'), "{m}");
        }
        let m = CoordinateSystem::parse("XYZ").unwrap_err().to_string();
        assert!(m.contains("unknown coordinate system \"XYZ\""), "{m}");
    }
}
