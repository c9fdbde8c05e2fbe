//! The self-contained `report.html` of a sweep, as a pure function of its data: the
//! summary, the resolved scenario and the figures are rendered here; the entry table
//! is built in the page, in one pass, from the rows embedded as JSON (so rows of any
//! shape, new fields included, show up without changes here).

use std::fmt::Write as _;

use serde_json::{json, Value};

use super::slices::{Compact, SliceVolume};
use crate::planner::profile::ProfileRecord;
use crate::sweep::manifest::RunInfo;
use crate::sweep::results::{PathRecord, ResultsFile, Summary};
use crate::sweep::Manifest;

const CSS: &str = include_str!("../../assets/report/report.css");
const JS: &str = include_str!("../../assets/report/report.js");
/// regl 2.1.1 from the npm registry (MIT), for the 3-D view; shipped with its licence.
const REGL: &str = include_str!("../../assets/report/vendor/regl-2.1.1.min.js");
const REGL_LICENSE: &str = include_str!("../../assets/report/vendor/regl-LICENSE.txt");

/// The cortex for the report's 3-D view (a coarse copy: see `mesh_export::decimate`).
#[derive(Clone, Debug, Default)]
pub struct CortexView {
    pub positions: Vec<[f32; 3]>,
    pub triangles: Vec<u16>,
}

/// An embedded figure.
#[derive(Clone, Debug)]
pub struct Figure {
    /// The PNG's file name in the sweep folder.
    pub file: String,
    pub caption: String,
    pub png: Vec<u8>,
}

/// Everything the report shows.
#[derive(Clone, Debug)]
pub struct ReportInput<'a> {
    pub results: &'a ResultsFile,
    /// The chosen path of each feasible entry, by id.
    pub paths: &'a [(usize, PathRecord)],
    /// The clearance profile of each chosen path, by id (may be empty).
    pub profiles: &'a std::collections::HashMap<usize, ProfileRecord>,
    pub manifest: Option<&'a Manifest>,
    pub run: Option<&'a RunInfo>,
    pub figures: &'a [Figure],
    /// Other files of the folder worth naming (3-D exports, maps), with what they hold.
    pub files: &'a [(String, String)],
    /// When the report was generated (UTC).
    pub generated_utc: String,
    /// The cortex for the 3-D view; without it the view shows the entries alone.
    pub cortex: Option<&'a CortexView>,
    /// The needle's-eye viewer's volumes; without them the entry detail has no viewer.
    pub slices: Option<&'a SliceVolume>,
}

/// Escapes text for HTML element content and attribute values.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            _ => o.push(c),
        }
    }
    o
}

/// JSON text safe inside a `<script>` element: every `<` escaped as `\u003c`.
pub fn script_json(v: &Value) -> String {
    serde_json::to_string(v)
        .expect("report data serialises")
        .replace('<', "\\u003c")
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut o = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= c.len() {
                o.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                o.push('=');
            }
        }
    }
    o
}

fn pct(n: usize, of: usize) -> String {
    if of == 0 {
        "–".into()
    } else {
        format!("{:.1} %", 100.0 * n as f64 / of as f64)
    }
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".into(), |x| format!("{x:.digits$}"))
}

/// One part of [`page_data`]: its key and how to build its value.
type PagePart<'a> = (&'static str, Box<dyn Fn() -> Value + Send + Sync + 'a>);

/// The parts of [`page_data`], each built on its own.
fn page_parts<'a>(inp: &'a ReportInput<'a>) -> Vec<PagePart<'a>> {
    let paths = move || -> Value {
        let m: serde_json::Map<String, Value> = inp
            .paths
            .iter()
            .map(|(id, p)| {
                (
                    id.to_string(),
                    json!({
                        "method": p.method,
                        "cost": p.cost,
                        "length_mm": p.length_mm,
                        "arcs": p.arcs.iter().map(|a| json!([a.curvature, a.length])).collect::<Vec<_>>(),
                        // Each arc's start and initial heading: with the next arc's start
                        // (or `end`) they fix its plane, so the page can walk the path.
                        // (rounded to 1e-7: the page's path moves by < 1e-5 mm at 100 mm).
                        "geom": p.arcs.iter().map(|a| {
                            let r = |x: f64| (x * 1e7).round() / 1e7;
                            json!([r(a.start[0]), r(a.start[1]), r(a.start[2]), r(a.heading[0]), r(a.heading[1]), r(a.heading[2])])
                        }).collect::<Vec<_>>(),
                        "end": p.polyline.last(),
                        "profile": inp.profiles.get(id).map(page_profile),
                    }),
                )
            })
            .collect();
        Value::Object(m)
    };
    let m = inp.manifest;
    let mesh = move || -> Value {
        json!(inp.cortex.map(|c| {
            let pos: Vec<u8> = c
                .positions
                .iter()
                .flatten()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            let idx: Vec<u8> = c.triangles.iter().flat_map(|v| v.to_le_bytes()).collect();
            json!({"pos": base64(&pos), "idx": base64(&idx)})
        }))
    };
    let slices = move || -> Value {
        let compact = |c: &Compact| json!({"dims": c.dims, "affine": c.world_from_voxel, "data": base64(&c.bytes)});
        json!(inp.slices.map(|s| {
            json!({
                "labels": compact(&s.labels),
                "t1": s.t1.as_ref().map(compact),
                "classes": s.classes,
                "r_c": s.r_c,
            })
        }))
    };
    vec![
        ("mesh", Box::new(mesh)),
        ("slices", Box::new(slices)),
        (
            "classes",
            Box::new(move || json!(inp.results.obstacle_classes)),
        ),
        ("rows", Box::new(move || json!(inp.results.entries))),
        ("paths", Box::new(paths)),
        (
            "iterations",
            Box::new(move || json!(m.map(|m| m.iterations))),
        ),
        (
            "scenario_arg",
            Box::new(move || json!(m.and_then(|m| scenario_arg(&m.command_line)))),
        ),
        (
            "files",
            Box::new(move || json!(inp.files.iter().map(|(f, _)| f).collect::<Vec<_>>())),
        ),
    ]
}

/// The data the page's script reads: rows as written, compact paths (method, cost,
/// length and each arc's curvature and length), classes and settings.
pub fn page_data(inp: &ReportInput) -> Value {
    Value::Object(
        page_parts(inp)
            .into_iter()
            .map(|(k, f)| (k.to_string(), f()))
            .collect(),
    )
}

/// [`script_json`] of [`page_data`], its parts built and written in parallel (the same
/// text: the parts are joined in the order the JSON object writes its keys).
pub fn page_data_script(inp: &ReportInput) -> String {
    use rayon::prelude::*;
    let parts = page_parts(inp);
    let order: serde_json::Map<String, Value> = parts
        .iter()
        .map(|(k, _)| (k.to_string(), Value::Null))
        .collect();
    let texts: Vec<String> = order
        .keys()
        .collect::<Vec<_>>()
        .par_iter()
        .map(|k| {
            let (_, f) = parts.iter().find(|(n, _)| n == k).expect("a part per key");
            format!("{}:{}", script_json(&json!(k)), script_json(&f()))
        })
        .collect();
    format!("{{{}}}", texts.join(","))
}

/// A profile as the page's chart reads it: `step` (mm); `d`, per class, base64 of
/// little-endian u16 distances in 0.01 mm (rounded, capped at 655.35) at the regular
/// samples, depth = index × step; `extra`, per class, the samples off that grid (the
/// end and the closest approaches) as `[depth, distance]`; `closest`, per class,
/// `[depth, distance]` of the closest approach, unrounded (the reported clearance).
fn page_profile(p: &ProfileRecord) -> Value {
    let regular: Vec<usize> = (0..p.depth_mm.len())
        .filter(|&i| {
            let k = p.depth_mm[i] / p.step_mm;
            (k - k.round()).abs() < 1e-6 && (i == 0 || p.depth_mm[i - 1] < p.depth_mm[i])
        })
        .collect();
    let d: Vec<String> = p
        .dist_mm
        .iter()
        .map(|dc| {
            let bytes: Vec<u8> = regular
                .iter()
                .filter_map(|&i| dc.get(i))
                .flat_map(|x| ((x * 100.0).round().clamp(0.0, 65535.0) as u16).to_le_bytes())
                .collect();
            base64(&bytes)
        })
        .collect();
    let extra: Vec<Vec<[f64; 2]>> = p
        .dist_mm
        .iter()
        .map(|dc| {
            (0..dc.len())
                .filter(|i| regular.binary_search(i).is_err())
                .map(|i| [p.depth_mm[i], dc[i]])
                .collect()
        })
        .collect();
    let closest: Vec<Option<[f64; 2]>> = p
        .closest
        .iter()
        .zip(&p.dist_mm)
        .map(|(c, dc)| c.map(|i| [p.depth_mm[i], dc[i]]))
        .collect();
    json!({"step": p.step_mm, "n": regular.len(), "d": d, "extra": extra, "closest": closest})
}

/// The `-s FILE` a run was given, if any.
fn scenario_arg(cmd: &[String]) -> Option<String> {
    let mut it = cmd.iter();
    while let Some(a) = it.next() {
        if a == "-s" || a == "--scenario" {
            return it.next().cloned();
        }
        if let Some(v) = a.strip_prefix("--scenario=") {
            return Some(v.to_string());
        }
    }
    None
}

fn summary_html(inp: &ReportInput, s: &Summary, o: &mut String) {
    let n = s.entries;
    let row = |o: &mut String, k: &str, v: &str| {
        let _ = writeln!(o, "<tr><th>{}</th><td>{}</td></tr>", esc(k), v);
    };
    o.push_str("<section id=\"summary\"><h2>Summary</h2><div class=\"cards\">");
    for (label, k) in [
        ("entries", n),
        ("feasible, straight", s.feasible_straight),
        ("feasible, single arc", s.feasible_curve),
        ("feasible, RRT*", s.feasible_rrt),
        ("feasible, map search", s.feasible_map),
        ("feasible, any path", s.feasible_any),
    ] {
        let sub = if label == "entries" {
            "planned".to_string()
        } else {
            pct(k, n)
        };
        let _ = write!(
            o,
            "<div class=\"card\"><div class=\"big\">{k}</div><div>{}</div><div class=\"sub\">{}</div></div>",
            esc(label),
            esc(&sub)
        );
    }
    o.push_str("</div><div class=\"two\"><table class=\"kv\">");
    if let Some(f) = inp.run.and_then(|r| r.filters.as_ref()) {
        let mut t = format!("{} surface voxels", f.surface_voxels);
        for (name, k) in &f.removed {
            let _ = write!(t, "; −{k} {name}");
        }
        let _ = write!(t, " → {} entry candidates", f.kept);
        row(o, "entry filters", &esc(&t));
    } else {
        row(o, "entry filters", "not recorded for this run");
    }
    let chosen: Vec<String> = s.chosen.iter().map(|(m, k)| format!("{m} {k}")).collect();
    row(o, "chosen method", &esc(&chosen.join(", ")));
    row(
        o,
        "best / median cost",
        &format!("{} / {}", num(s.best_cost, 4), num(s.median_cost, 4)),
    );
    row(o, "what a cost is", &esc(crate::cost::COST_MODEL_NOTE));
    for (name, d) in &s.min_clearance_mm {
        row(
            o,
            &format!("min clearance, {name}"),
            &format!("{} mm", num(*d, 3)),
        );
    }
    o.push_str("</table><table class=\"kv\">");
    let run = inp.run;
    match (inp.manifest, run) {
        (Some(m), _) => {
            let wall = m
                .wall_seconds
                .or(run.and_then(|r| r.wall_seconds))
                .map_or("–".to_string(), |w| format!("{w:.2} s"));
            row(o, "wall time (sweep)", &esc(&wall));
            row(o, "compute", &esc(&m.compute_device));
            row(
                o,
                "version",
                &esc(&format!("needleplan {}", m.needleplan_version)),
            );
            // The search's own budget: the map search's edges (its RRT* fallback's N
            // beside it), or the paper's RRT* N.
            let scn =
                crate::Scenario::from_toml(&m.scenario, std::path::Path::new(&m.scenario_dir)).ok();
            match scn.as_ref().map(|s| (s.planner.method, &s.planner)) {
                Some((crate::scenario::PlanMethod::Map, p)) => row(
                    o,
                    "search, seed",
                    &esc(&format!(
                        "map search, at most {} edges per entry (RRT* fallback: N = {}, at most {}); seed {}",
                        p.map_max_edges, m.iterations, p.max_iterations, m.seed
                    )),
                ),
                Some((_, p)) => row(
                    o,
                    "search, seed",
                    &esc(&format!(
                        "RRT* per entry, N = {} (at most {} without a solution); seed {}",
                        m.iterations, p.max_iterations, m.seed
                    )),
                ),
                None => row(
                    o,
                    "seed, iterations",
                    &esc(&format!("{}, N = {}", m.seed, m.iterations)),
                ),
            }
            row(
                o,
                "fingerprint",
                &format!("<code>{}</code>", esc(&m.fingerprint)),
            );
            row(
                o,
                "started / finished",
                &esc(&format!(
                    "{} / {}",
                    m.started_utc,
                    m.finished_utc.as_deref().unwrap_or("–")
                )),
            );
            row(
                o,
                "command",
                &format!("<code>{}</code>", esc(&m.command_line.join(" "))),
            );
        }
        (None, _) => row(o, "manifest", "no manifest.json in the folder"),
    }
    if let Some(r) = run {
        row(o, "machine", &esc(&r.machine));
        for sh in &r.shards {
            row(o, "shard", &esc(sh));
        }
    }
    let _ = write!(o, "</table></div></section>");
}

/// The whole page.
pub fn render(inp: &ReportInput) -> String {
    let res = inp.results;
    let s = Summary::of(&res.entries, &res.obstacle_classes);
    let name = inp
        .manifest
        .map(|m| m.scenario_name.clone())
        .unwrap_or_else(|| "sweep".into());
    let mut o = String::with_capacity(
        (1 << 16)
            + inp
                .figures
                .iter()
                .map(|f| f.png.len() * 4 / 3)
                .sum::<usize>(),
    );
    let _ = write!(
        o,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
<meta name=\"generator\" content=\"needleplan {}\">\
<title>needleplan report — {}</title>\
<script>window.__npErrors=[];window.addEventListener('error',function(e){{window.__npErrors.push(String(e.message||e));}});</script>\
<style>{CSS}</style></head><body>",
        env!("CARGO_PKG_VERSION"),
        esc(&name)
    );
    let _ = write!(
        o,
        "<header><h1>needleplan sweep: {}</h1><p class=\"sub\">report generated {} by needleplan {}; every number is read from this folder's results</p>\
<nav><a href=\"#summary\">Summary</a> <a href=\"#entries\">Entries</a> <a href=\"#view3d\">3-D map</a> <a href=\"#figures\">Figures</a> <a href=\"#files\">Files</a> <a href=\"#scenario\">Scenario</a></nav></header><main>",
        esc(&name),
        esc(&inp.generated_utc),
        env!("CARGO_PKG_VERSION")
    );
    summary_html(inp, &s, &mut o);
    // The entry table: header here, rows from the data.
    o.push_str("<section id=\"entries\"><h2>Entries</h2><div class=\"controls\">\
<label>show <select id=\"np-filter\"><option value=\"all\">all entries</option><option value=\"feasible\">feasible</option>\
<option value=\"infeasible\">infeasible</option><option value=\"curved-only\">curved only (straight blocked)</option></select></label> \
<span id=\"np-count\"></span> <span class=\"hint\">click a column to sort, a row for its detail</span></div>\
<div class=\"split\"><div class=\"tablewrap\"><table id=\"np-table\"><thead><tr>");
    let mut cols: Vec<(String, String)> = vec![
        ("id".into(), "id".into()),
        ("method".into(), "method".into()),
        ("cost".into(), "cost".into()),
        ("clearance".into(), "min clearance (mm)".into()),
    ];
    for (c, n) in res.obstacle_classes.iter().enumerate() {
        cols.push((format!("d{c}"), format!("{n} (mm)")));
    }
    cols.extend([
        ("length".into(), "length (mm)".into()),
        ("first".into(), "RRT* first solution (iteration)".into()),
        ("tolerance".into(), "placement tolerance (mm)".into()),
        ("depth".into(), "sulcal depth (mm)".into()),
        ("lar".into(), "feasible: line / arc / RRT* / map".into()),
    ]);
    for (k, label) in &cols {
        let _ = write!(
            o,
            "<th data-key=\"{}\" title=\"sort by {}\">{}</th>",
            esc(k),
            esc(label),
            esc(label)
        );
    }
    let _ = write!(
        o,
        "</tr></thead><tbody id=\"np-rows\"></tbody></table></div>\
<aside id=\"np-detail\"><p class=\"hint\">Select an entry to see its paths, why it failed, and the files to load in 3D Slicer.</p></aside></div></section>"
    );
    o.push_str("<section id=\"view3d\"><h2>3-D cortex map</h2><div class=\"controls\"><label>colour by <select id=\"np-3d-metric\">\
<option value=\"status\">feasibility</option><option value=\"cost\">cost</option><option value=\"clearance\">min clearance</option><option value=\"tolerance\">placement tolerance</option>\
<option value=\"depth\">sulcal depth</option></select></label> <span id=\"np-3d-legend\"></span> <span class=\"hint\">drag to turn, wheel to zoom; the entry selected in the table is ringed</span></div>\
<div id=\"np-3d\"></div></section>");
    o.push_str("<section id=\"figures\"><h2>Figures</h2>");
    if inp.figures.is_empty() {
        o.push_str("<p>No figures in this folder (the sweep ran with <code>--no-figures</code> or without a GPU adapter; <code>needleplan figures</code> renders them).</p>");
    }
    for f in inp.figures {
        let _ = write!(
            o,
            "<figure><img alt=\"{}\" src=\"data:image/png;base64,{}\"><figcaption><b>{}</b> {}</figcaption></figure>",
            esc(&f.file),
            base64(&f.png),
            esc(&f.file),
            esc(&f.caption)
        );
    }
    o.push_str("</section>");
    o.push_str(
        "<section id=\"files\"><h2>Files for 3D Slicer and other tools</h2><table class=\"kv\">",
    );
    for (f, what) in inp.files {
        let _ = write!(
            o,
            "<tr><th><code>{}</code></th><td>{}</td></tr>",
            esc(f),
            esc(what)
        );
    }
    o.push_str("</table></section>");
    let toml = inp
        .manifest
        .map_or("(no manifest.json)", |m| m.scenario.as_str());
    let _ = write!(
        o,
        "<section id=\"scenario\"><h2>Scenario, as resolved (every default filled in)</h2><pre>{}</pre></section>",
        esc(toml)
    );
    let _ = write!(
        o,
        "<section id=\"licences\"><h2>Third-party code in this report</h2><p>The 3-D view uses regl 2.1.1 (npm registry), under this licence:</p><pre>{}</pre></section>",
        esc(REGL_LICENSE)
    );
    let _ = write!(
        o,
        "</main><pre id=\"np-selfcheck\" hidden></pre><pre id=\"np-errors\" hidden></pre>\
<script type=\"application/json\" id=\"np-data\">{}</script>\
<script>/*! regl 2.1.1, MIT licence: see \"Third-party code in this report\" */\n{REGL}</script><script>{JS}</script></body></html>\n",
        page_data_script(inp)
    );
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::entries::FilterReport;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o, "{i:?}");
        }
    }

    #[test]
    fn escaping() {
        assert_eq!(
            esc("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
        let v = json!({"s": "</script><!--"});
        let t = script_json(&v);
        assert!(!t.contains('<'));
        assert_eq!(serde_json::from_str::<Value>(&t).unwrap(), v);
    }

    #[test]
    fn page_holds_summary_figures_data_and_scenario() {
        use crate::sweep::results::EntryRow;
        let row = |id: usize, cost: Option<f64>| EntryRow {
            id,
            position: [-30.0, -10.0, 50.0],
            heading: [0.0, 0.0, -1.0],
            sulcal_depth_mm: 1.0,
            line_feasible: false,
            line_cost: None,
            curve_feasible: cost.is_some(),
            curve_cost: cost,
            rrt_feasible: false,
            rrt_cost: None,
            map_feasible: false,
            map_cost: None,
            search_end: None,
            map_exchange: false,
            map_second_look: false,
            map_refined: false,
            method: cost.map(|_| "curve".into()),
            cost,
            length_mm: cost.map(|_| 60.0),
            min_dist_mm: vec![cost.map(|_| 3.25)],
            placement_tolerance_mm: None,
            rrt_first_iteration: None,
            iterations_used: 0,
            failure: None,
            end: None,
            edges_evaluated: 5,
        };
        let res = ResultsFile {
            cost_model: String::new(),
            obstacle_classes: vec!["vessels".into()],
            entries: vec![row(3, Some(1.5)), row(8, None), row(9, Some(1.25))],
        };
        let figs = vec![Figure {
            file: "fig8.png".into(),
            caption: "Fig. 8 <caption>".into(),
            png: b"\x89PNG fake".to_vec(),
        }];
        let run = RunInfo {
            machine: "box".into(),
            filters: Some(FilterReport {
                surface_voxels: 100,
                removed: vec![("other hemisphere".into(), 40)],
                kept: 60,
            }),
            wall_seconds: Some(2.0),
            shards: vec![],
            stage_seconds: vec![],
        };
        let page = render(&ReportInput {
            results: &res,
            paths: &[],
            profiles: &Default::default(),
            manifest: None,
            run: Some(&run),
            figures: &figs,
            files: &[],
            generated_utc: "now".into(),
            cortex: None,
            slices: None,
        });
        assert!(page.starts_with("<!DOCTYPE html>"));
        assert!(page.contains(&format!(
            "data:image/png;base64,{}",
            base64(b"\x89PNG fake")
        )));
        assert!(page.contains("Fig. 8 &lt;caption&gt;"));
        assert!(page.contains("100 surface voxels; −40 other hemisphere → 60 entry candidates"));
        assert!(page.contains("1.2500 / 1.3750"), "best / median cost");
        assert!(page.contains("3.250 mm"), "min clearance");
        assert!(page.contains("<th data-key=\"d0\""), "a column per class");
        // The rows travel as JSON, every field included.
        let a = page.find("id=\"np-data\">").unwrap() + "id=\"np-data\">".len();
        let b = a + page[a..].find("</script>").unwrap();
        let data: Value = serde_json::from_str(&page[a..b]).unwrap();
        assert_eq!(data["rows"].as_array().unwrap().len(), 3);
        assert_eq!(data["rows"][1]["edges_evaluated"], 5);
        assert!(data["mesh"].is_null());
        assert!(
            page.contains("Mikola Lysenko"),
            "regl's licence ships with it"
        );
    }

    #[test]
    fn scenario_argument_is_found() {
        let c = |v: &[&str]| scenario_arg(&v.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        assert_eq!(c(&["np", "sweep", "-s", "a.toml"]), Some("a.toml".into()));
        assert_eq!(
            c(&["np", "sweep", "--scenario=b.toml"]),
            Some("b.toml".into())
        );
        assert_eq!(c(&["np", "sweep"]), None);
    }
}
