//! Every best path of a sweep in one 3D Slicer markups file (`best_paths.mrk.json`):
//! one `Curve` per entry, named by the entry id, with its cost and clearance in the
//! description, control points in RAS mm (the file states `"coordinateSystem": "RAS"`).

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
    let mut d = format!(
        "needleplan best path of entry {}: {}, cost {:.6}, length {:.3} mm; clearance {}",
        row.id,
        path.method,
        path.cost,
        path.length_mm,
        clear.join(", ")
    );
    // With a clinical target: where the final straight starts, and how the tip ends.
    if let Some(e) = &row.end {
        if let Some(l) = e.final_straight_mm {
            d.push_str(&format!(
                "; final straight {l:.3} mm from depth {:.3} mm",
                (path.length_mm - l).max(0.0)
            ));
        }
        if let Some(t) = e.tip_error_mm {
            d.push_str(&format!("; tip {t:.4} mm from the target point"));
        }
        if let Some(a) = e.approach_angle_deg {
            d.push_str(&format!("; approach angle {a:.2}°"));
        }
    }
    d
}

/// The markups document as JSON text: `rows` and `paths` by entry (entries without a
/// path skipped). Written directly (keys in sorted order, numbers and strings as
/// `serde_json` writes them): a sweep's file holds some 10⁵ control points, and a
/// document tree of them took a third of the report's time.
pub fn best_paths_markups(
    rows: &[EntryRow],
    paths: &std::collections::HashMap<usize, &PathRecord>,
    classes: &[String],
) -> String {
    fn text(b: &mut Vec<u8>, s: &str) {
        serde_json::to_writer(&mut *b, s).expect("a string serialises");
    }
    fn num(b: &mut Vec<u8>, x: f64) {
        serde_json::to_writer(&mut *b, &x).expect("a number serialises");
    }
    let mut b: Vec<u8> = Vec::new();
    b.extend_from_slice(b"{\"@schema\":");
    text(&mut b, SCHEMA);
    b.extend_from_slice(b",\"markups\":[");
    let mut first = true;
    for (r, p) in rows
        .iter()
        .filter_map(|r| paths.get(&r.id).map(|p| (r, *p)))
    {
        if !first {
            b.push(b',');
        }
        first = false;
        let desc = description(r, p, classes);
        let name = curve_name(r.id);
        b.extend_from_slice(b"{\"controlPoints\":[");
        for (i, q) in p.polyline.iter().enumerate() {
            if i > 0 {
                b.push(b',');
            }
            b.push(b'{');
            if i == 0 {
                // Slicer shows a control point's description in its table.
                b.extend_from_slice(b"\"description\":");
                text(&mut b, &desc);
                b.push(b',');
            }
            b.extend_from_slice(format!("\"id\":\"{}\",\"label\":", i + 1).as_bytes());
            text(&mut b, &format!("{name}-{}", i + 1));
            b.extend_from_slice(b",\"position\":[");
            for (k, &x) in q.iter().enumerate() {
                if k > 0 {
                    b.push(b',');
                }
                num(&mut b, round(x));
            }
            b.extend_from_slice(b"],\"positionStatus\":\"defined\"}");
        }
        b.extend_from_slice(
            b"],\"coordinateSystem\":\"RAS\",\"coordinateUnits\":\"mm\",\"description\":",
        );
        text(&mut b, &desc);
        b.extend_from_slice(
            b",\"display\":{\"glyphScale\":0.5,\"pointLabelsVisibility\":false},\"labelFormat\":\"%N-%d\",\"locked\":true,\"name\":",
        );
        text(&mut b, &name);
        b.extend_from_slice(b",\"type\":\"Curve\"}");
    }
    b.extend_from_slice(b"]}");
    String::from_utf8(b).expect("JSON text is UTF-8")
}
