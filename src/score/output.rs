//! Outputs of `needleplan score`: `scores.csv` (two rows per trajectory, the given
//! path and needleplan's), `scores.json` and `needleplan_paths.mrk.json` (our paths as
//! 3D Slicer curves, RAS mm).

use serde_json::{json, Value};

use super::{Kind, PathScore, TrajectoryScore};
use crate::planner::export;
use crate::planner::PathResult;

fn v3(v: glam::DVec3) -> Value {
    json!([v.x, v.y, v.z])
}

/// Quotes a CSV field when it needs it.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn kind_name(k: Kind) -> &'static str {
    match k {
        Kind::Straight => "straight",
        Kind::Polyline => "polyline",
    }
}

/// The CSV text: a header, then per trajectory a `given` row and a `needleplan` row
/// (empty values when needleplan found no path).
pub fn to_csv(scores: &[TrajectoryScore], classes: &[String]) -> String {
    let mut s = String::from(
        "name,path,method,entry_x,entry_y,entry_z,length_mm,cost,f_l,f_d,max_curvature,within_kappa_max,ends_in_target,clear",
    );
    for c in classes {
        let c = field(c);
        s.push_str(&format!(
            ",{c}_min_mm,{c}_at_s_mm,{c}_at_x,{c}_at_y,{c}_at_z,{c}_site_x,{c}_site_y,{c}_site_z"
        ));
    }
    s.push('\n');
    let row = |s: &mut String,
               name: &str,
               path: &str,
               method: &str,
               e: glam::DVec3,
               p: Option<&PathScore>| {
        s.push_str(&format!(
            "{},{path},{method},{},{},{}",
            field(name),
            e.x,
            e.y,
            e.z
        ));
        match p {
            Some(p) => {
                s.push_str(&format!(
                    ",{},{},{},{},{},{},{},{}",
                    p.length_mm,
                    p.cost,
                    p.f_l,
                    p.f_d,
                    p.max_curvature,
                    p.within_kappa_max,
                    p.ends_in_target,
                    p.clear
                ));
                for c in &p.clearance {
                    match c {
                        Some(c) => s.push_str(&format!(
                            ",{},{},{},{},{},{},{},{}",
                            c.distance,
                            c.s,
                            c.point.x,
                            c.point.y,
                            c.point.z,
                            c.site.x,
                            c.site.y,
                            c.site.z
                        )),
                        None => s.push_str(",,,,,,,,"),
                    }
                }
            }
            None => {
                s.push_str(",,,,,,,,");
                for _ in classes {
                    s.push_str(",,,,,,,,");
                }
            }
        }
        s.push('\n');
    };
    for t in scores {
        let e = t.trajectory.points[0];
        row(
            &mut s,
            &t.trajectory.name,
            "given",
            kind_name(t.trajectory.kind),
            e,
            Some(&t.given),
        );
        row(
            &mut s,
            &t.trajectory.name,
            "needleplan",
            t.ours.as_ref().map_or("none", |o| o.method.name()),
            e,
            t.ours.as_ref().map(|o| &o.score),
        );
    }
    s
}

fn score_json(p: &PathScore, classes: &[String]) -> Value {
    let cl: serde_json::Map<String, Value> = classes
        .iter()
        .zip(&p.clearance)
        .map(|(n, c)| {
            (
                n.clone(),
                c.map_or(Value::Null, |c| {
                    json!({
                        "min_mm": c.distance,
                        "at_s_mm": c.s,
                        "at_mm": v3(c.point),
                        "obstacle_voxel_mm": v3(c.site),
                    })
                }),
            )
        })
        .collect();
    json!({
        "length_mm": p.length_mm,
        "cost": p.cost,
        "f_l": p.f_l,
        "f_d": p.f_d,
        "max_curvature": p.max_curvature,
        "within_kappa_max": p.within_kappa_max,
        "ends_in_target": p.ends_in_target,
        "clear": p.clear,
        "clearance": cl,
    })
}

/// The JSON document: parameters and one object per trajectory.
pub fn to_json(scores: &[TrajectoryScore], classes: &[String], kappa_max: f64, r_c: f64) -> Value {
    let items: Vec<Value> = scores
        .iter()
        .map(|t| {
            json!({
                "name": t.trajectory.name,
                "kind": kind_name(t.trajectory.kind),
                "points_mm": t.trajectory.points.iter().map(|p| v3(*p)).collect::<Vec<_>>(),
                "given": score_json(&t.given, classes),
                "needleplan": t.ours.as_ref().map_or(Value::Null, |o| json!({
                    "method": o.method.name(),
                    "initial_heading": v3(t.heading),
                    "planner_cost": o.planner_cost,
                    "score": score_json(&o.score, classes),
                    "arcs": o.arcs.iter().map(|a| json!({
                        "start": v3(a.start),
                        "heading": v3(a.head),
                        "curvature": a.kappa,
                        "length": a.length,
                    })).collect::<Vec<_>>(),
                })),
            })
        })
        .collect();
    json!({
        "coordinates": "world mm, RAS+",
        "kappa_max": kappa_max,
        "r_c_mm": r_c,
        "classes": classes,
        "trajectories": items,
    })
}

/// Our paths as one 3D Slicer markups file: one curve per trajectory with a path,
/// named `<trajectory> needleplan <method>`, RAS mm, points ≤ 1 mm apart.
pub fn our_markups(scores: &[TrajectoryScore]) -> Value {
    let mut markups = Vec::new();
    for t in scores {
        let Some(o) = &t.ours else { continue };
        let p = PathResult {
            method: o.method,
            arcs: o.arcs.clone(),
            cost: o.planner_cost,
            length: o.score.length_mm,
            min_dist: Vec::new(),
        };
        let name = format!("{} needleplan {}", t.trajectory.name, o.method.name());
        let doc = export::slicer_markups(&p, &name);
        if let Some(m) = doc["markups"].as_array().and_then(|a| a.first()) {
            markups.push(m.clone());
        }
    }
    json!({
        "@schema": "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#",
        "markups": markups,
    })
}
