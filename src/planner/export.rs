//! Path export (D10): JSON polylines with arcs, and 3D Slicer markups curves.

use glam::DVec3;
use serde_json::{json, Value};

use super::{PathResult, PlanOutcome};
use crate::field::DistanceFields;

/// Polyline (world mm) through a path's arcs, with points at most `spacing` mm apart.
pub fn polyline(p: &PathResult, spacing: f64) -> Vec<DVec3> {
    let mut pts: Vec<DVec3> = Vec::new();
    for a in &p.arcs {
        let s = a.sample(spacing);
        let skip = usize::from(!pts.is_empty());
        pts.extend_from_slice(&s[skip..]);
    }
    pts
}

fn v3(v: DVec3) -> Value {
    json!([v.x, v.y, v.z])
}

/// One path as JSON: cost, length, minimum distance per class, polyline and arcs.
pub fn path_json(p: &PathResult, fields: &DistanceFields) -> Value {
    let md: serde_json::Map<String, Value> = fields
        .names
        .iter()
        .zip(&p.min_dist)
        .map(|(n, d)| (n.clone(), json!(d)))
        .collect();
    json!({
        "method": p.method.name(),
        "cost": p.cost,
        "length_mm": p.length,
        "min_dist_mm": md,
        "polyline_mm": polyline(p, 1.0).into_iter().map(v3).collect::<Vec<_>>(),
        "arcs": p.arcs.iter().map(|a| json!({
            "start": v3(a.start),
            "heading": v3(a.head),
            "curvature": a.kappa,
            "length": a.length,
        })).collect::<Vec<_>>(),
    })
}

/// The outcome of one entry as JSON (every method, the chosen one, convergence data).
pub fn outcome_json(
    entry: DVec3,
    heading: DVec3,
    out: &PlanOutcome,
    fields: &DistanceFields,
) -> Value {
    let opt = |p: &Option<PathResult>| p.as_ref().map_or(Value::Null, |p| path_json(p, fields));
    json!({
        "entry_mm": v3(entry),
        "heading": v3(heading),
        "best": out.best.map(|m| m.name()),
        "rrt_first_iteration": out.rrt_first_iteration,
        "iterations_used": out.iterations,
        "search_end": out.map_end.map(|e| e.label()),
        "edges_evaluated": out.edges_evaluated,
        "failure": out.failure.filter(|_| out.best.is_none()).map(|f| json!({
            "closest_goal_mm": f.closest_goal_mm,
            "tree_extent_mm": f.tree_extent_mm,
            "start_blocked": f.start_blocked,
            "heading_blocked": f.heading_blocked,
        })),
        "paths": {
            "line": opt(&out.line),
            "curve": opt(&out.curve),
            "rrt_star": opt(&out.rrt),
            "map": opt(&out.map),
        },
    })
}

/// A 3D Slicer markups curve (`.mrk.json`, RAS, mm) through the path's polyline.
pub fn slicer_markups(p: &PathResult, name: &str) -> Value {
    let pts: Vec<Value> = polyline(p, 1.0)
        .into_iter()
        .enumerate()
        .map(|(i, q)| {
            json!({
                "id": (i + 1).to_string(),
                "label": format!("{name}-{}", i + 1),
                "position": [q.x, q.y, q.z],
                "positionStatus": "defined",
            })
        })
        .collect();
    json!({
        "@schema": "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#",
        "markups": [{
            "type": "Curve",
            "name": name,
            "coordinateSystem": "RAS",
            "coordinateUnits": "mm",
            "controlPoints": pts,
        }],
    })
}
