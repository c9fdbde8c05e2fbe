//! The sweep's report and 3-D exports opened by real readers (issue 15): `report.html`
//! in headless Chromium (its in-page self-check, console errors, a screenshot), the
//! cortex map meshes in VTK's reader and meshio, the best-path markups against Slicer's markups schema
//! fields and the coordinate system they state.
//!
//! Tools: Debian's `chromium`, `python3-vtk9` and `python3-meshio` (`.ci/run` installs them). When one
//! is missing the test prints why and skips, unless `NEEDLEPLAN_REQUIRE_TOOLS=1`,
//! `NEEDLEPLAN_REQUIRE_GPU=1` or `CI=true` is set: then it fails.
//! `NEEDLEPLAN_REPORT_DIR=<sweep folder>` also checks that folder's report and prints its
//! size and load time (how the 1 mm case is measured).

mod cli_common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cli_common::{no_partial, run_in, stderr, Fixture};
use serde_json::Value;

fn tools_required() -> bool {
    let on = |k: &str, v: &str| std::env::var(k).is_ok_and(|s| s == v);
    on("NEEDLEPLAN_REQUIRE_TOOLS", "1") || on("NEEDLEPLAN_REQUIRE_GPU", "1") || on("CI", "true")
}

/// Skips (printing why) or fails, per the rule above.
fn missing(tool: &str) {
    if tools_required() {
        panic!("{tool} is required (NEEDLEPLAN_REQUIRE_TOOLS/NEEDLEPLAN_REQUIRE_GPU/CI) but missing; .ci/run installs it");
    }
    eprintln!("skipped: {tool} not found (set NEEDLEPLAN_REQUIRE_TOOLS=1 to make this a failure)");
}

fn chromium() -> Option<PathBuf> {
    for name in ["chromium", "chromium-headless-shell", "chromium-browser"] {
        for dir in ["/usr/bin", "/usr/local/bin", "/usr/lib/chromium"] {
            let p = Path::new(dir).join(name);
            if p.exists() {
                return Some(p);
            }
        }
    }
    None
}

/// A Python that imports `module` (Debian's first: python3-meshio and python3-vtk9
/// install there).
fn python_with(module: &str) -> Option<PathBuf> {
    for p in ["/usr/bin/python3", "python3"] {
        let ok = Command::new(p)
            .args(["-c", &format!("import {module}")])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if ok {
            return Some(PathBuf::from(p));
        }
    }
    None
}

/// Runs a command with a time limit; returns (stdout, stderr).
fn run_limited(mut c: Command, limit: Duration) -> (String, String) {
    let tmp = tempfile::tempdir().unwrap();
    let (o, e) = (tmp.path().join("out"), tmp.path().join("err"));
    c.stdout(std::fs::File::create(&o).unwrap())
        .stderr(std::fs::File::create(&e).unwrap());
    let mut child = c.spawn().expect("the tool starts");
    let t = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if t.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{c:?} ran longer than {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    (
        std::fs::read_to_string(o).unwrap(),
        std::fs::read_to_string(e).unwrap(),
    )
}

fn headless(browser: &Path, profile: &Path) -> Command {
    let mut c = Command::new(browser);
    c.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        // Software WebGL (SwiftShader) for the 3-D view; the page is our own file.
        "--enable-unsafe-swiftshader",
        "--enable-logging=stderr",
        "--v=0",
    ])
    .arg(format!("--user-data-dir={}", profile.display()));
    c
}

fn file_url(p: &Path) -> String {
    format!("file://{}", std::fs::canonicalize(p).unwrap().display())
}

/// What the page's self-check found, plus Chromium's console lines and wall time.
struct PageCheck {
    result: Value,
    console: Vec<String>,
    wall_s: f64,
}

/// Opens `report` with `#selfcheck`, dumps the DOM and reads `#np-selfcheck` back.
fn self_check(browser: &Path, report: &Path) -> PageCheck {
    let profile = tempfile::tempdir().unwrap();
    let mut c = headless(browser, profile.path());
    c.arg("--dump-dom")
        .arg(format!("{}#selfcheck", file_url(report)));
    let t = Instant::now();
    let (dom, err) = run_limited(c, Duration::from_secs(120));
    let wall_s = t.elapsed().as_secs_f64();
    let start = dom
        .find("<pre id=\"np-selfcheck\"")
        .unwrap_or_else(|| panic!("no #np-selfcheck in the dumped DOM; chromium said:\n{err}"));
    let body = &dom[start..];
    let open = body.find('>').unwrap() + 1;
    let close = body.find("</pre>").unwrap();
    let text = body[open..close]
        .replace("&quot;", "\"")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&");
    assert!(
        !text.is_empty(),
        "the self-check wrote nothing (the script failed?); chromium said:\n{err}"
    );
    let result: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
    let console = err
        .lines()
        .filter(|l| l.contains("CONSOLE"))
        .map(str::to_string)
        .collect();
    PageCheck {
        result,
        console,
        wall_s,
    }
}

/// Asserts the self-check of a page of `n` entries of which `feasible` are feasible.
fn assert_page_ok(pc: &PageCheck, n: usize, feasible: usize) {
    let r = &pc.result;
    assert_eq!(r["errors"], serde_json::json!([]), "page errors: {r}");
    let bad: Vec<&String> = pc
        .console
        .iter()
        .filter(|l| l.contains("Uncaught") || l.contains("Error"))
        .collect();
    assert!(bad.is_empty(), "console errors: {bad:?}");
    assert_eq!(r["entries"], n as u64, "{r}");
    assert_eq!(r["tr_in_table"], n as u64, "every entry is a <tr>: {r}");
    assert_eq!(
        r["tr_after_filters"], n as u64,
        "filters hide, not remove: {r}"
    );
    assert_eq!(r["cost_ascending"], true, "{r}");
    assert_eq!(r["costs_checked"], feasible as u64, "{r}");
    assert_eq!(
        r["tolerance_top_row"], r["tolerance_max"],
        "sorting by placement tolerance, largest first, puts the largest on top: {r}"
    );
    assert_eq!(r["feasible_shown"], feasible as u64, "{r}");
    assert_eq!(r["infeasible_shown"], (n - feasible) as u64, "{r}");
    assert_eq!(r["detail_ok"], true, "{r}");
    // The 3-D view draws something where WebGL exists, and says why not where it doesn't.
    let v = r["view3d"].as_str().unwrap_or("");
    if v == "drawn" {
        assert!(
            r["view3d_nonblank"].as_f64().unwrap() > 0.02,
            "3-D view blank: {r}"
        );
    } else {
        assert!(v.starts_with("unavailable: "), "3-D view: {r}");
    }
}

/// Asserts the needle's-eye viewer's self-check (on the feasible entry whose best path
/// passes closest to an obstacle, every 0.5 mm of depth): the needle's own voxel is
/// free space, no obstacle voxel centre drawn inside the r_c circle lies within r_c of
/// the needle point, the slider redraws the slice, and the canvas is not blank; the
/// clearance chart's minimum is the reported clearance.
fn assert_needle_view_ok(pc: &PageCheck, res: &needleplan::sweep::results::ResultsFile) {
    let r = &pc.result["needle"];
    let tight = res
        .entries
        .iter()
        .filter(|e| e.feasible())
        .min_by(|a, b| {
            let m = |e: &needleplan::sweep::EntryRow| {
                e.min_dist_mm
                    .iter()
                    .flatten()
                    .copied()
                    .fold(f64::INFINITY, f64::min)
            };
            m(a).total_cmp(&m(b))
        })
        .expect("a feasible entry");
    assert_eq!(
        r["entry"], tight.id as u64,
        "the viewer checks the tightest path: {r}"
    );
    let len = tight.length_mm.unwrap();
    // The page walks 0, 0.5, … up to its length (+1e-9); a length that is a multiple
    // of 0.5 mm but for rounding (a path of 8 mm primitives) counts its end.
    assert_eq!(
        r["slices"],
        (len / 0.5 + 1e-6).floor() as u64 + 1,
        "a slice every 0.5 mm: {r}"
    );
    assert_eq!(
        r["centre_not_free"], 0,
        "the needle's pixel is free space: {r}"
    );
    assert_eq!(
        r["obstacle_centres_within_rc"], 0,
        "an obstacle voxel within r_c of the needle: {r}"
    );
    assert_eq!(r["slider_moves"], true, "{r}");
    assert!(
        r["colours"].as_u64().unwrap() > 8,
        "canvas nearly blank: {r}"
    );
    assert!(
        r["lit_fraction"].as_f64().unwrap() > 0.2,
        "canvas mostly dark: {r}"
    );
    // The clearance chart of the same path, drawn from the embedded profile: its minimum
    // per class is the reported clearance.
    assert!(
        r["chart_points"].as_u64().unwrap() as f64 >= 2.0 * len,
        "a chart point every 0.5 mm per class: {r}"
    );
    assert!(
        r["chart_min_error"].as_f64().unwrap() < 0.01,
        "chart minimum vs reported clearance: {r}"
    );
}

/// Screenshot of the page; asserts it is not blank (many colours, over 1 % of the
/// pixels off the background; a blank page has one colour).
fn screenshot(browser: &Path, report: &Path, out: &Path, size: (u32, u32), hash: &str) {
    let profile = tempfile::tempdir().unwrap();
    let mut c = headless(browser, profile.path());
    c.arg(format!("--screenshot={}", out.display()))
        .arg(format!("--window-size={},{}", size.0, size.1))
        .arg(format!("{}{hash}", file_url(report)));
    let (_, err) = run_limited(c, Duration::from_secs(120));
    let img = image::open(out)
        .unwrap_or_else(|e| panic!("screenshot {}: {e}; chromium said:\n{err}", out.display()))
        .to_rgb8();
    assert_eq!((img.width(), img.height()), size);
    let bg = *img.get_pixel(0, img.height() - 1);
    let mut colours = std::collections::HashSet::new();
    let mut other = 0usize;
    for p in img.pixels() {
        colours.insert(p.0);
        if p.0.iter().zip(bg.0).any(|(a, b)| a.abs_diff(b) > 24) {
            other += 1;
        }
    }
    let frac = other as f64 / (img.width() * img.height()) as f64;
    assert!(
        colours.len() > 200 && frac > 0.01,
        "screenshot looks blank: {} colours, {:.1} % non-background",
        colours.len(),
        frac * 100.0
    );
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// One quick sweep of the phantom through the binary, shared by the tests.
fn swept() -> &'static (Fixture, PathBuf) {
    static S: std::sync::OnceLock<(Fixture, PathBuf)> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        let fx = Fixture::new();
        let scn = fx.default_scenario("quick.toml", "vol.nii", |t| {
            t.replace("stride = 1", "stride = 2")
                .replace("iterations = 1000", "iterations = 100")
        });
        let out = fx.p("out");
        let o = run_in(
            fx.path(),
            &["sweep", "-s", &scn, "--backend", "cpu", "--out", "out"],
            &[],
        );
        assert!(o.status.success(), "sweep failed:\n{}", stderr(&o));
        (fx, out)
    })
}

#[test]
fn a_sweep_writes_report_meshes_and_markups() {
    let (_, out) = swept();
    for f in [
        "report.html",
        "cortex_map.vtk",
        "cortex_map.ply",
        "best_paths.mrk.json",
        "run_info.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    no_partial(out);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    // Self-contained: no external resources at all.
    for bad in [
        "src=\"http",
        "href=\"http",
        "src=\"//",
        "url(http",
        "<link ",
    ] {
        assert!(
            !html.contains(bad),
            "report references an outside resource ({bad})"
        );
    }
    let info = read_json(&out.join("run_info.json"));
    assert!(info["filters"]["kept"].as_u64().unwrap() > 0);
    assert!(
        html.contains("entry candidates"),
        "filters missing from the summary"
    );
    // A map-search run names the map search's budget, not RRT*'s N alone.
    assert!(
        html.contains("map search, at most 6000 edges per entry (RRT* fallback: N = 100"),
        "the summary's search line"
    );
    assert!(!html.contains("seed, iterations"));
}

#[test]
fn report_rebuilds_with_the_report_command() {
    let (fx, out) = swept();
    let before = std::fs::metadata(out.join("report.html")).unwrap().len();
    std::fs::remove_file(out.join("best_paths.mrk.json")).unwrap();
    let o = run_in(fx.path(), &["report", "--from", "out"], &[]);
    assert!(o.status.success(), "report failed:\n{}", stderr(&o));
    assert!(out.join("best_paths.mrk.json").is_file());
    let after = std::fs::metadata(out.join("report.html")).unwrap().len();
    // Only the generation time differs.
    assert!(before.abs_diff(after) < 8, "{before} vs {after} bytes");
    let o = run_in(fx.path(), &["report", "--from", "nowhere"], &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).starts_with("error: "), "{}", stderr(&o));
}

/// The report's model built ahead (as `sweep` builds it in idle time) gives the same
/// files as the model built by the report itself, byte for byte but for the report's
/// generation time; a model of another scenario is not used.
#[test]
fn a_model_built_ahead_gives_the_same_report_files() {
    let (fx, out) = swept();
    let scn = needleplan::sweep::manifest::scenario_of_run(out).unwrap();
    let copy = |name: &str| {
        let d = fx.p(name);
        std::fs::create_dir_all(&d).unwrap();
        for e in std::fs::read_dir(out).unwrap() {
            let e = e.unwrap();
            if e.file_type().unwrap().is_file() {
                std::fs::copy(e.path(), d.join(e.file_name())).unwrap();
            }
        }
        d
    };
    let (now, ahead, other, given) = (
        copy("model-now"),
        copy("model-ahead"),
        copy("model-other"),
        copy("model-given"),
    );
    needleplan::report::after_sweep(&scn, &now, false).unwrap();
    let model = needleplan::report::ReportModel::build(&scn).unwrap();
    needleplan::report::after_sweep_with(&scn, &ahead, false, Some(model), None).unwrap();
    // The results, paths and profiles handed over in memory, as `sweep` hands over what
    // it wrote (that they equal the files: `tests/sweep.rs`).
    let written = needleplan::sweep::results::Written {
        results: needleplan::sweep::results::read_results(out).unwrap(),
        paths: needleplan::report::read_paths(out).unwrap(),
        profiles: needleplan::report::read_profiles(out).unwrap(),
    };
    needleplan::report::after_sweep_with(&scn, &given, false, None, Some(written)).unwrap();
    // A model of another scenario (CSF no longer carved out of the cortex, so another
    // mesh) is not used.
    let mut renamed = scn.clone();
    assert!(!renamed.labels.no_entry.is_empty());
    renamed.labels.no_entry.clear();
    let foreign = needleplan::report::ReportModel::build(&renamed).unwrap();
    needleplan::report::after_sweep_with(&scn, &other, false, Some(foreign), None).unwrap();
    let strip = |t: String| {
        t.lines()
            .map(|l| match l.find("report generated ") {
                Some(i) => l[..i].to_string(),
                None => l.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    for f in [
        "report.html",
        "cortex_map.vtk",
        "cortex_map.ply",
        "best_paths.mrk.json",
    ] {
        let a = std::fs::read(now.join(f)).unwrap();
        for d in [&ahead, &other, &given] {
            let b = std::fs::read(d.join(f)).unwrap();
            if f == "report.html" {
                let (a, b) = (
                    String::from_utf8(a.clone()).unwrap(),
                    String::from_utf8(b).unwrap(),
                );
                assert!(strip(a) == strip(b), "{f} differs in {}", d.display());
            } else {
                assert!(a == b, "{f} differs in {}", d.display());
            }
        }
    }
}

/// The page's data written in parallel parts is the text of the whole object written
/// at once, on a real sweep folder (rows, paths with profiles, the cortex view and the
/// needle's-eye volumes).
#[test]
fn the_page_data_in_parallel_parts_is_the_whole_object() {
    use needleplan::report::{html, mesh_export, read_paths, read_profiles, slices};
    let (_, out) = swept();
    let scn = needleplan::sweep::manifest::scenario_of_run(out).unwrap();
    let res = needleplan::sweep::results::read_results(out).unwrap();
    let paths = read_paths(out).unwrap();
    let profiles = read_profiles(out).unwrap();
    assert!(!paths.is_empty() && !profiles.is_empty());
    let (eff, vol) = scn.load_model().unwrap();
    let mesh = needleplan::render::figures::from_sweep::cortex_mesh(&eff, &vol).unwrap();
    let (positions, triangles) = mesh_export::decimate(&mesh, needleplan::report::VIEW_CELL_MM);
    let view = html::CortexView {
        positions,
        triangles,
    };
    let sv = slices::slice_volume(&eff, &vol, None, &paths).unwrap();
    assert!(sv.is_some());
    let manifest = needleplan::sweep::Manifest::read(out).ok();
    assert!(manifest.is_some());
    let files = vec![("results.csv".to_string(), "the table".to_string())];
    let inp = html::ReportInput {
        results: &res,
        paths: &paths,
        profiles: &profiles,
        manifest: manifest.as_ref(),
        run: None,
        figures: &[],
        files: &files,
        generated_utc: "now".into(),
        cortex: Some(&view),
        slices: sv.as_ref(),
    };
    let whole = html::script_json(&html::page_data(&inp));
    assert!(html::page_data_script(&inp) == whole);
    let v: Value = serde_json::from_str(&whole).unwrap();
    assert_eq!(v["rows"].as_array().unwrap().len(), res.entries.len());
    assert_eq!(v["paths"].as_object().unwrap().len(), paths.len());
    assert!(v["mesh"]["pos"].is_string() && v["slices"]["labels"]["data"].is_string());
}

#[test]
fn markups_parse_as_slicer_markups_in_ras() {
    let (fx, out) = swept();
    let doc = read_json(&out.join("best_paths.mrk.json"));
    let res = needleplan::sweep::results::read_results(out).unwrap();
    let paths = needleplan::report::read_paths(out).unwrap();
    assert!(doc["@schema"]
        .as_str()
        .unwrap()
        .contains("/Markups/Resources/Schema/markups-schema-v1.0.3.json"));
    let marks = doc["markups"].as_array().unwrap();
    let feasible: Vec<_> = res.entries.iter().filter(|r| r.feasible()).collect();
    assert!(!feasible.is_empty());
    assert_eq!(marks.len(), feasible.len());
    assert_eq!(paths.len(), feasible.len());
    // The target: the phantom's left STN voxels (label 4), in RAS world mm.
    let vol = needleplan::volume::nifti_io::read_labels(&fx.p("vol.nii")).unwrap();
    let stn: Vec<glam::DVec3> = (0..vol.grid.len())
        .filter(|&i| vol.data[i] == 4)
        .map(|i| vol.grid.world(vol.grid.ijk(i)))
        .filter(|p| p.x < 0.0)
        .collect();
    assert!(!stn.is_empty());
    let near_stn = |p: glam::DVec3| stn.iter().map(|q| q.distance(p)).fold(f64::MAX, f64::min);
    for ((m, r), (id, p)) in marks.iter().zip(&feasible).zip(&paths) {
        assert_eq!(r.id, *id);
        assert_eq!(m["type"], "Curve");
        assert_eq!(m["name"], format!("entry {}", r.id));
        assert_eq!(m["coordinateSystem"], "RAS");
        assert_eq!(m["coordinateUnits"], "mm");
        let desc = m["description"].as_str().unwrap();
        assert!(
            desc.contains(&format!("cost {:.6}", r.cost.unwrap())),
            "{desc}"
        );
        for (c, d) in res.obstacle_classes.iter().zip(&r.min_dist_mm) {
            assert!(
                desc.contains(&format!("{c} {:.3} mm", d.unwrap())),
                "{desc}"
            );
        }
        let cps = m["controlPoints"].as_array().unwrap();
        assert_eq!(cps.len(), p.polyline.len());
        for (cp, q) in cps.iter().zip(&p.polyline) {
            let pos: Vec<f64> = cp["position"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(pos.len(), 3);
            for k in 0..3 {
                assert!((pos[k] - q[k]).abs() <= 0.6e-4, "{pos:?} vs {q:?}");
            }
            assert_eq!(cp["positionStatus"], "defined");
            assert!(cp["id"].is_string() && cp["label"].is_string());
        }
        // RAS honoured: read as RAS the curve starts at the entry and ends in the left
        // STN; read as LPS (x, y negated) it would end on the other side.
        let first = &cps[0]["position"];
        let last = &cps[cps.len() - 1]["position"];
        let v = |x: &Value| {
            glam::DVec3::new(
                x[0].as_f64().unwrap(),
                x[1].as_f64().unwrap(),
                x[2].as_f64().unwrap(),
            )
        };
        assert!(v(first).distance(glam::DVec3::from_array(r.position)) < 1e-3);
        assert!(
            near_stn(v(last)) < 3.0,
            "entry {} ends {:.1} mm from the STN",
            r.id,
            near_stn(v(last))
        );
        let lps = v(last) * glam::DVec3::new(-1.0, -1.0, 1.0);
        assert!(near_stn(lps) > 10.0);
    }
}

#[test]
fn meshes_read_by_vtk_and_meshio_match_results_csv() {
    let (fx, out) = swept();
    let res = needleplan::sweep::results::read_results(out).unwrap();
    let scn = needleplan::Scenario::load(&fx.p("quick.toml")).unwrap();
    let vol = scn.load_volume().unwrap();
    let cortex = needleplan::scenario_figures::cortex_mesh(&scn, &vol).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/report/check_mesh.py");
    for (mesh, module, package) in [
        ("cortex_map.vtk", "vtkmodules.vtkIOLegacy", "python3-vtk9"),
        ("cortex_map.ply", "meshio", "python3-meshio"),
    ] {
        let Some(py) = python_with(module) else {
            missing(&format!("python3 with {module} (Debian: {package})"));
            continue;
        };
        let mut c = Command::new(&py);
        c.arg(&script)
            .arg(out.join(mesh))
            .arg(out.join("results.csv"));
        let (stdout, err) = run_limited(c, Duration::from_secs(120));
        let r: Value = serde_json::from_str(stdout.trim())
            .unwrap_or_else(|e| panic!("{mesh}: {e}; python said:\n{err}"));
        if mesh.ends_with(".vtk") {
            // The coordinate system, as 3D Slicer reads it from the header.
            assert!(r["header"].as_str().unwrap().contains("SPACE=RAS"), "{r}");
        }
        assert_eq!(r["points"], cortex.positions.len() as u64, "{mesh}: {r}");
        assert_eq!(
            r["triangles"],
            cortex.triangle_count() as u64,
            "{mesh}: {r}"
        );
        let mut names = vec![
            "cost".to_string(),
            "entry_id".into(),
            "status".into(),
            "placement_tolerance_mm".into(),
            "sulcal_depth_mm".into(),
        ];
        for c in &res.obstacle_classes {
            names.push(format!("min_dist_{c}_mm"));
        }
        names.sort();
        assert_eq!(r["arrays"], serde_json::json!(names), "{mesh}");
        for (name, bad) in r["mismatches"].as_object().unwrap() {
            assert_eq!(
                bad, 0,
                "{mesh}: {name} differs from results.csv at {bad} vertices"
            );
        }
        // Every vertex value is some entry's: ranges lie within the CSV's.
        for (name, cr) in r["csv_ranges"].as_object().unwrap() {
            let mr = &r["ranges"][name];
            if mr.is_null() {
                continue;
            }
            let f = |v: &Value, k: usize| v[k].as_f64().unwrap();
            assert!(
                f(mr, 0) >= f(cr, 0) - 1e-4 && f(mr, 1) <= f(cr, 1) + 1e-4,
                "{mesh} {name}: {mr} outside {cr}"
            );
        }
        // Most entries colour some vertex (the patch rule of Fig. 7).
        let seen = r["entries_seen"].as_u64().unwrap() as f64;
        assert!(seen > 0.5 * res.entries.len() as f64, "{mesh}: {r}");
        assert!(r["with_entry"].as_u64().unwrap() > 0);
    }
}

#[test]
fn report_works_in_headless_chromium() {
    let Some(browser) = chromium() else {
        return missing("chromium");
    };
    let (_, out) = swept();
    let res = needleplan::sweep::results::read_results(out).unwrap();
    let feasible = res.entries.iter().filter(|r| r.feasible()).count();
    let report = out.join("report.html");
    let pc = self_check(&browser, &report);
    assert_page_ok(&pc, res.entries.len(), feasible);
    assert_needle_view_ok(&pc, &res);
    eprintln!(
        "phantom report: {} entries, {} bytes, ready after {} ms from navigation start, chromium {:.2} s, 3-D view {} {}",
        res.entries.len(),
        std::fs::metadata(&report).unwrap().len(),
        pc.result["timing_ms"]["ready"],
        pc.wall_s,
        pc.result["view3d"],
        pc.result["view3d_nonblank"]
    );
    let shots = tempfile::tempdir().unwrap();
    let first_feasible = res.entries.iter().find(|r| r.feasible()).unwrap().id;
    screenshot(
        &browser,
        &report,
        &shots.path().join("shot.png"),
        (1280, 1000),
        &format!("#entry={first_feasible}"),
    );
    if let Some(dir) = std::env::var_os("NEEDLEPLAN_REPORT_DIR") {
        let dir = PathBuf::from(dir);
        let res = needleplan::sweep::results::read_results(&dir).unwrap();
        let feasible = res.entries.iter().filter(|r| r.feasible()).count();
        let report = dir.join("report.html");
        let pc = self_check(&browser, &report);
        assert_page_ok(&pc, res.entries.len(), feasible);
        eprintln!(
            "{}: {} entries, {} bytes, script starts {} ms, parse {} ms, table {} ms, table ready after {} ms from navigation start, 3-D view built in {} ms more; chromium run {:.2} s; 3-D view {} {}",
            report.display(),
            res.entries.len(),
            std::fs::metadata(&report).unwrap().len(),
            pc.result["timing_ms"]["script_start"],
            pc.result["timing_ms"]["parse"],
            pc.result["timing_ms"]["build"],
            pc.result["timing_ms"]["ready"],
            pc.result["timing_ms"]["view3d"],
            pc.wall_s,
            pc.result["view3d"],
            pc.result["view3d_nonblank"]
        );
        if let Some(shot) = std::env::var_os("NEEDLEPLAN_REPORT_SHOT") {
            let hash = std::env::var("NEEDLEPLAN_REPORT_HASH").unwrap_or_default();
            screenshot(&browser, &report, Path::new(&shot), (1400, 1100), &hash);
        }
    }
}

/// 10⁴ synthetic entries (no figures): every row present, sorting and filters right.
/// The needle's-eye viewer on real anatomy with its T1 (the 2 mm STN scenario from
/// `../shared`), and the page's added size.
#[test]
fn needle_view_on_real_anatomy_in_headless_chromium() {
    let Some(browser) = chromium() else {
        return missing("chromium");
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scn = root.join("scenarios/mni-stn-left-2mm.toml");
    if !root.join("../shared/data/mni-dbs/t1_2mm.nii.gz").exists() {
        return missing("../shared/data/mni-dbs beside the crate");
    }
    let tmp = tempfile::tempdir().unwrap();
    let o = run_in(
        tmp.path(),
        &[
            "sweep",
            "-s",
            scn.to_str().unwrap(),
            "--backend",
            "cpu",
            "--no-figures",
            "--out",
            "out",
        ],
        &[],
    );
    assert!(o.status.success(), "sweep failed:\n{}", stderr(&o));
    let out = tmp.path().join("out");
    let res = needleplan::sweep::results::read_results(&out).unwrap();
    let feasible = res.entries.iter().filter(|r| r.feasible()).count();
    let pc = self_check(&browser, &out.join("report.html"));
    assert_page_ok(&pc, res.entries.len(), feasible);
    assert_needle_view_ok(&pc, &res);
    assert_eq!(
        pc.result["needle"]["t1"], true,
        "the scenario has a T1: {}",
        pc.result
    );
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    let a = page.find("id=\"np-data\">").unwrap();
    let data: Value =
        serde_json::from_str(&page[a + 13..a + page[a..].find("</script>").unwrap()]).unwrap();
    eprintln!(
        "2 mm report: {} bytes, viewer volumes {} bytes",
        page.len(),
        data["slices"].to_string().len()
    );
}

#[test]
fn ten_thousand_entries_in_headless_chromium() {
    use needleplan::report::html;
    use needleplan::sweep::results::{ArcRecord, EntryRow, PathRecord, ResultsFile};
    let Some(browser) = chromium() else {
        return missing("chromium");
    };
    let n = 10_000;
    let mut rows = Vec::with_capacity(n);
    let mut paths = Vec::new();
    for id in 0..n {
        // A deterministic mix: every third infeasible, costs in scrambled order.
        let feasible = id % 3 != 0;
        let cost = feasible.then(|| 1.0 + ((id * 7919) % 1000) as f64 / 1000.0);
        // On a slanted plane, so the left lateral 3-D view sees an area of points.
        let (u, v) = ((id % 100) as f64 / 99.0, (id / 100) as f64 / 99.0);
        let pos = [-60.0 + 20.0 * u, -60.0 + 100.0 * v, 10.0 + 60.0 * u];
        rows.push(EntryRow {
            id,
            position: pos,
            heading: [0.0, 0.0, -1.0],
            sulcal_depth_mm: (id % 17) as f64,
            line_feasible: feasible && id % 2 == 0,
            line_cost: (feasible && id % 2 == 0).then(|| cost.unwrap() + 0.01),
            curve_feasible: feasible,
            curve_cost: cost,
            rrt_feasible: feasible,
            rrt_cost: cost.map(|c| c + 0.02),
            map_feasible: false,
            map_cost: None,
            search_end: None,
            map_exchange: false,
            map_second_look: false,
            map_refined: false,
            method: feasible.then(|| "curve".to_string()),
            cost,
            length_mm: feasible.then_some(70.0),
            min_dist_mm: vec![feasible.then_some(4.5), feasible.then_some(6.0)],
            placement_tolerance_mm: feasible.then_some((id % 17) as f64 * 0.5),
            rrt_first_iteration: feasible.then_some(id % 300),
            iterations_used: 0,
            failure: None,
            end: None,
            edges_evaluated: 1000,
        });
        if let Some(c) = cost {
            paths.push((
                id,
                PathRecord {
                    method: "curve".into(),
                    cost: c,
                    length_mm: 70.0,
                    arcs: vec![ArcRecord {
                        start: pos,
                        heading: [0.0, 0.0, -1.0],
                        curvature: 0.01,
                        length: 70.0,
                    }],
                    polyline: vec![pos, [pos[0], pos[1], pos[2] - 70.0]],
                },
            ));
        }
    }
    let feasible = rows.iter().filter(|r| r.feasible()).count();
    let res = ResultsFile {
        cost_model: String::new(),
        obstacle_classes: vec!["ventricles".into(), "vessels".into()],
        entries: rows,
    };
    let page = html::render(&html::ReportInput {
        results: &res,
        paths: &paths,
        profiles: &Default::default(),
        manifest: None,
        run: None,
        figures: &[],
        files: &[],
        generated_utc: "test".into(),
        cortex: None,
        slices: None,
    });
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report.html");
    std::fs::write(&report, &page).unwrap();
    let pc = self_check(&browser, &report);
    assert_page_ok(&pc, n, feasible);
    eprintln!(
        "10⁴ synthetic entries: {} bytes, script starts {} ms, parse {} ms, table {} ms, ready after {} ms from navigation start; chromium run {:.2} s; 3-D view {} {} {}",
        page.len(),
        pc.result["timing_ms"]["script_start"],
        pc.result["timing_ms"]["parse"],
        pc.result["timing_ms"]["build"],
        pc.result["timing_ms"]["ready"],
        pc.wall_s,
        pc.result["view3d"],
        pc.result["view3d_nonblank"],
        pc.result["view3d_ms"]
    );
}
