//! Every best path of a sweep in one 3D Slicer markups file (`best_paths.mrk.json`):
//! one `Curve` per entry, named by the entry id, with its cost and clearance in the
//! description, control points in RAS mm (the file states `"coordinateSystem": "RAS"`).

use serde_json::{json, Value};

use crate::sweep::results::{EntryRow, PathRecord};

/// The markups schema the file declares (the one Slicer writes, v1.0.3).
pub const SCHEMA: &str = "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#";

/// Control point coordinates are rounded to this many mm (0.1 µm) to keep the file small.
pub const ROUND_MM: f64 = 1e-4;

/// `x` rounded to [`ROUND_MM`], as the double nearest to that decimal (so it prints as
/// the short decimal: a product `k × 1e-4` would print as `-62.581700000000005`).
fn round(x: f64) -> f64 {
    const PER_MM: f64 = 1e4;
    (x * PER_MM).round() / PER_MM
}

/// The curve's name for an entry.
pub fn curve_name(id: usize) -> String {
    format!("entry {id}")
}

/// One line: method, cost, length and the clearance to each class.
pub fn description(row: &EntryRow, path: &PathRecord, classes: &[String]) -> String {
    let clear: Vec<String> = classes
        .iter()
        .zip(&row.min_dist_mm)
        .map(|(c, d)| match d {
            Some(d) => format!("{c} {d:.3} mm"),
            None => format!("{c} -"),
        })
        .collect();
    format!(
        "needleplan best path of entry {}: {}, cost {:.6}, length {:.3} mm; clearance {}",
        row.id,
        path.method,
        path.cost,
        path.length_mm,
        clear.join(", ")
    )
}

/// The markups document: `rows` and `paths` by entry (entries without a path skipped).
pub fn best_paths_markups(
    rows: &[EntryRow],
    paths: &std::collections::HashMap<usize, &PathRecord>,
    classes: &[String],
) -> Value {
    let markups: Vec<Value> = rows
        .iter()
        .filter_map(|r| paths.get(&r.id).map(|p| (r, *p)))
        .map(|(r, p)| {
            let desc = description(r, p, classes);
            let name = curve_name(r.id);
            let pts: Vec<Value> = p
                .polyline
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    let mut cp = json!({
                        "id": (i + 1).to_string(),
                        "label": format!("{name}-{}", i + 1),
                        "position": [round(q[0]), round(q[1]), round(q[2])],
                        "positionStatus": "defined",
                    });
                    if i == 0 {
                        // Slicer shows a control point's description in its table.
                        cp["description"] = json!(desc);
                    }
                    cp
                })
                .collect();
            json!({
                "type": "Curve",
                "name": name,
                "description": desc,
                "coordinateSystem": "RAS",
                "coordinateUnits": "mm",
                "locked": true,
                "labelFormat": "%N-%d",
                "controlPoints": pts,
                "display": { "pointLabelsVisibility": false, "glyphScale": 0.5 },
            })
        })
        .collect();
    json!({ "@schema": SCHEMA, "markups": markups })
}
