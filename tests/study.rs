//! Studies and several targets (issue 16) on a thinned phantom: a study's points equal
//! separate sweeps byte for byte; straight feasibility does not change with κ_max and
//! never rises with r_c; arc feasibility never falls as κ_max grows (same entries and
//! headings); shards and resume per point; `[[targets]]` runs equal single-target sweeps.

use std::path::Path;

use needleplan::gpu::Backend;
use needleplan::scenario::{NamedTarget, Side};
use needleplan::study::{self, targets, Reuse, StudyOptions, Vary};
use needleplan::sweep::{self, results, SweepOptions};
use needleplan::Scenario;

/// The phantom STN scenario, thinned (every 6th entry, N = 40): the line and arc of
/// every entry are planned exactly; RRT* is short.
fn scenario() -> Scenario {
    let mut scn = Scenario::default();
    scn.planner.iterations = 40;
    scn.entry.stride = 6;
    scn
}

fn study_opts(out: &Path) -> StudyOptions {
    StudyOptions {
        out: out.to_path_buf(),
        backend: Backend::Cpu,
        progress: false,
        group: 16,
        ..StudyOptions::default()
    }
}

fn read(dir: &Path, name: &str) -> Vec<u8> {
    std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(name).display()))
}

const SAME: [&str; 6] = [
    "results.csv",
    "results.json",
    "paths.json",
    "summary.json",
    "map_cost.nii.gz",
    "map_feasible.nii.gz",
];

/// Rows of every point of a one-key study, in the key's order.
fn point_rows(out: &Path, vary: &Vary) -> Vec<Vec<results::EntryRow>> {
    vary.values
        .iter()
        .map(|v| {
            let dir = out.join(format!("{}={}", vary.key, vary.label(*v)));
            results::read_results(&dir).unwrap().entries
        })
        .collect()
}

#[test]
fn a_two_point_study_equals_two_separate_sweeps_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let base = scenario();
    let vary = Vary::parse("cost.r_c=1.5,2.5", &base).unwrap();
    let rep = study::run_study(
        &base,
        std::slice::from_ref(&vary),
        &study_opts(&tmp.path().join("s")),
    )
    .unwrap();
    assert_eq!((rep.points_total, rep.sweeps_run), (2, 2));
    // The second point reused the volume and fields: only the parameters changed.
    assert_eq!((rep.reuse.full, rep.reuse.parameters), (1, 1));
    for v in &vary.values {
        let mut one = base.clone();
        one.cost.r_c = *v;
        let single = tmp.path().join(format!("single-{v}"));
        let o = SweepOptions {
            out: single.clone(),
            backend: Backend::Cpu,
            progress: false,
            ..SweepOptions::default()
        };
        sweep::run_sweep(&one, &o).unwrap();
        let point = tmp.path().join("s").join(format!("cost.r_c={v}"));
        for f in SAME {
            assert!(
                read(&point, f) == read(&single, f),
                "{f} differs at r_c = {v}"
            );
        }
        // The point's manifest is that of a sweep of the same scenario: `sweep --resume`
        // into it, or a merge, would accept it.
        let (a, b) = (
            sweep::Manifest::read(&point).unwrap(),
            sweep::Manifest::read(&single).unwrap(),
        );
        assert_eq!(a.fingerprint, b.fingerprint);
    }
    let csv = String::from_utf8(read(&tmp.path().join("s"), "study.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv.starts_with("point,cost.r_c,entries,feasible_straight,feasible_arc,feasible_rrt,feasible_any,median_cost,best_cost,median_clearance_vessels_mm,median_clearance_ventricles_mm,wall_seconds,dir\n"), "{csv}");
    let rows = rep.rows.unwrap();
    for (r, v) in rows.iter().zip(&vary.values) {
        let res = results::read_results(&tmp.path().join("s").join(&r.dir)).unwrap();
        assert_eq!(r.values[0].1, *v);
        assert_eq!(
            r.summary.feasible_straight,
            res.entries.iter().filter(|e| e.line_feasible).count()
        );
        assert!(
            csv.contains(&format!(
                "\n{},{v},{},{},{},",
                r.point, r.summary.entries, r.summary.feasible_straight, r.summary.feasible_curve
            )),
            "{csv}"
        );
    }
    assert!(tmp.path().join("s/study.png").exists());
}

#[test]
fn kappa_max_leaves_straight_paths_alone_and_never_loses_an_arc() {
    let tmp = tempfile::tempdir().unwrap();
    let base = scenario();
    let vary = Vary::parse("needle.kappa_max=0.005:0.05:4", &base).unwrap();
    study::run_study(&base, std::slice::from_ref(&vary), &study_opts(tmp.path())).unwrap();
    let pts = point_rows(tmp.path(), &vary);
    let mut arcs_gained = 0;
    for w in pts.windows(2) {
        let (lo, hi) = (&w[0], &w[1]);
        assert_eq!(lo.len(), hi.len());
        for (a, b) in lo.iter().zip(hi) {
            // Same entries and headings at every κ_max.
            assert_eq!((a.id, a.position, a.heading), (b.id, b.position, b.heading));
            assert_eq!(a.line_feasible, b.line_feasible, "entry {}", a.id);
            assert_eq!(a.line_cost, b.line_cost, "entry {}", a.id);
            assert!(
                !a.curve_feasible || b.curve_feasible,
                "entry {} lost its arc",
                a.id
            );
            if a.curve_feasible {
                // The arc is the same curve, so the same cost.
                assert_eq!(a.curve_cost, b.curve_cost, "entry {}", a.id);
            }
            arcs_gained += usize::from(b.curve_feasible && !a.curve_feasible);
        }
    }
    // The property is not vacuous: some arcs become feasible as the needle bends more.
    assert!(arcs_gained > 0);
    assert!(pts[0].iter().any(|r| r.line_feasible));
}

#[test]
fn a_larger_r_c_never_adds_a_straight_path() {
    let tmp = tempfile::tempdir().unwrap();
    let base = scenario();
    let vary = Vary::parse("cost.r_c=0.5:3.5:4", &base).unwrap();
    let rep =
        study::run_study(&base, std::slice::from_ref(&vary), &study_opts(tmp.path())).unwrap();
    assert_eq!(
        rep.reuse.full, 1,
        "r_c must not recompute the distance fields"
    );
    let pts = point_rows(tmp.path(), &vary);
    let mut lost = 0;
    for w in pts.windows(2) {
        for (a, b) in w[0].iter().zip(&w[1]) {
            assert_eq!(a.id, b.id);
            assert!(
                !b.line_feasible || a.line_feasible,
                "entry {} gained a straight path",
                a.id
            );
            lost += usize::from(a.line_feasible && !b.line_feasible);
        }
    }
    assert!(
        lost > 0,
        "r_c from 0.5 to 3.5 mm should block some straight paths"
    );
}

#[test]
fn shards_then_resume_collect_the_study_and_skip_finished_points() {
    let tmp = tempfile::tempdir().unwrap();
    let base = scenario();
    let varies = [
        Vary::parse("needle.kappa_max=0.01,0.04", &base).unwrap(),
        Vary::parse("cost.a1=0.1,0.5", &base).unwrap(),
    ];
    let mut o = study_opts(tmp.path());
    o.shard = Some((0, 2));
    let r0 = study::run_study(&base, &varies, &o).unwrap();
    assert_eq!((r0.points_total, r0.points_mine, r0.sweeps_run), (4, 2, 2));
    assert!(r0.rows.is_none() && !tmp.path().join("study.csv").exists());
    // Points 0 and 2 are done: κ = 0.01 and 0.04 with a1 = 0.1.
    assert!(tmp
        .path()
        .join("needle.kappa_max=0.04/cost.a1=0.1/results.json")
        .exists());
    assert!(!tmp
        .path()
        .join("needle.kappa_max=0.04/cost.a1=0.5/results.json")
        .exists());
    o.shard = None;
    o.resume = true;
    let r1 = study::run_study(&base, &varies, &o).unwrap();
    assert_eq!((r1.sweeps_run, r1.sweeps_skipped), (2, 2));
    let rows = r1.rows.unwrap();
    assert_eq!(rows.len(), 4);
    let res = results::read_results(&tmp.path().join("needle.kappa_max=0.01/cost.a1=0.5")).unwrap();
    let m = sweep::Manifest::read(&tmp.path().join("needle.kappa_max=0.01/cost.a1=0.5")).unwrap();
    assert!(
        m.scenario.contains("a1 = 0.5") && m.scenario.contains("a2 = 0.5"),
        "{}",
        m.scenario
    );
    assert_eq!(rows[1].summary.entries, res.entries.len());
    // Another study into the same folder is refused.
    let other = [Vary::parse("needle.kappa_max=0.02", &base).unwrap()];
    let e = study::run_study(&base, &other, &o).unwrap_err().to_string();
    assert!(e.contains("another study"), "{e}");
}

#[test]
fn several_targets_equal_single_target_sweeps_and_pair_up() {
    let tmp = tempfile::tempdir().unwrap();
    let mut base = scenario();
    base.targets = vec![
        NamedTarget {
            name: "stn-left".into(),
            label: 4,
            side: Side::Left,
            shell: None,
        },
        NamedTarget {
            name: "stn-right".into(),
            label: 4,
            side: Side::Right,
            shell: None,
        },
    ];
    base.targets_min_separation_mm = Some(30.0);
    base.validate().unwrap();
    let o = SweepOptions {
        out: tmp.path().join("multi"),
        backend: Backend::Cpu,
        progress: false,
        ..SweepOptions::default()
    };
    let mut reuse = Reuse::new(None);
    let run = targets::run_targets(&base, &o, None, &mut reuse, false).unwrap();
    assert_eq!(run.run, 2);
    assert_eq!((reuse.stats.full, reuse.stats.target), (1, 1));
    for (name, one) in base.target_scenarios() {
        let name = name.unwrap();
        let single = tmp.path().join(format!("single-{name}"));
        sweep::run_sweep(
            &one,
            &SweepOptions {
                out: single.clone(),
                ..o.clone()
            },
        )
        .unwrap();
        let dir = tmp.path().join("multi").join(&name);
        for f in SAME {
            assert!(read(&dir, f) == read(&single, f), "{name}: {f} differs");
        }
        // Entries come from the target's hemisphere.
        let res = results::read_results(&dir).unwrap();
        let left = name.ends_with("left");
        assert!(
            res.entries.iter().all(|r| (r.position[0] < 0.0) == left),
            "{name}"
        );
    }
    let b = run.bilateral.expect("a left and a right target");
    assert_eq!(b.min_separation_mm, 30.0);
    assert_eq!(b.sides.len(), 2);
    let json: targets::Bilateral =
        serde_json::from_slice(&read(&tmp.path().join("multi"), "bilateral.json")).unwrap();
    assert_eq!(json, b);
    let p = &b.pairs[0];
    let (l, r) = p.best.clone().expect("a separated pair");
    let d = ((l.position[0] - r.position[0]).powi(2)
        + (l.position[1] - r.position[1]).powi(2)
        + (l.position[2] - r.position[2]).powi(2))
    .sqrt();
    assert!(d >= 30.0 && (d - p.separation_mm.unwrap()).abs() < 1e-9);
    // Nothing cheaper exists among the separated pairs.
    let rows = |n: &str| {
        results::read_results(&tmp.path().join("multi").join(n))
            .unwrap()
            .entries
    };
    let (lr, rr) = (rows("stn-left"), rows("stn-right"));
    for a in lr.iter().filter(|x| x.feasible()) {
        for c in rr.iter().filter(|x| x.feasible()) {
            let pa = glam::DVec3::from_array(a.position);
            if pa.distance(glam::DVec3::from_array(c.position)) >= 30.0 {
                assert!(a.cost.unwrap() + c.cost.unwrap() >= p.total_cost.unwrap() - 1e-12);
            }
        }
    }
    // Resume skips both finished targets.
    let again = targets::run_targets(&base, &o, None, &mut Reuse::new(None), true).unwrap();
    assert_eq!((again.run, again.skipped), (0, 2));
}

#[test]
fn a_study_point_keeps_the_map_field_unless_its_keys_change_it() {
    let base = scenario();
    let mut reuse = Reuse::new(None);
    let (prep, _) = reuse.prepare(&base).expect("prepare");
    let built = prep.world.map_shared().ctg.values.clone();
    // κ_max and the seed do not enter the field: the next point takes it over unbuilt.
    let mut kappa = base.clone();
    kappa.needle.kappa_max = 0.03;
    kappa.planner.seed = 5;
    let (prep, _) = reuse.prepare(&kappa).expect("prepare");
    let kept = prep
        .world
        .built_cost_to_go()
        .expect("the field is carried over");
    assert!(kept
        .values
        .iter()
        .zip(&built)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    // r_c does: that point builds its own.
    let mut rc = kappa.clone();
    rc.cost.r_c = 2.5;
    let (prep, _) = reuse.prepare(&rc).expect("prepare");
    assert!(prep.world.built_cost_to_go().is_none());
}
