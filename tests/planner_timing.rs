//! Timing of the planner (run with `cargo test --release --test planner_timing --
//! --ignored --nocapture`): ms per entry and success rates, one thread.

mod common;

use std::time::Instant;

use common::*;
use glam::DVec3;
use needleplan::cost::CpuEvaluator;
use needleplan::planner::{build_world, plan_lockstep, Method};
use needleplan::Scenario;

fn one_thread<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(f)
}

#[test]
#[ignore = "timing; run explicitly"]
fn timing_synthetic_100_seeds() {
    for bias in [0.05, 0.1, 0.2] {
        let mut scn = synthetic_scenario();
        scn.planner.goal_bias = bias;
        let (world, s, _) = synthetic_world(&scn);
        let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
        let entries: Vec<_> = (0..100u64).map(|k| (s.entry, DVec3::NEG_Z, k)).collect();
        let t = Instant::now();
        let out = one_thread(|| plan_lockstep(&world, &eval, &entries, 1).unwrap());
        let dt = t.elapsed().as_secs_f64();
        let ok: Vec<f64> = out
            .iter()
            .filter_map(|o| o.rrt.as_ref().map(|p| p.cost))
            .collect();
        let edges: u64 = out.iter().map(|o| o.edges_evaluated).sum();
        eprintln!(
            "synthetic goal_bias {bias}: RRT* success {}/100, mean cost {:.4}, {:.2} ms per entry, {:.0} edges per entry",
            ok.len(),
            ok.iter().sum::<f64>() / ok.len().max(1) as f64,
            dt * 10.0,
            edges as f64 / 100.0
        );
    }
}

#[test]
#[ignore = "timing; run explicitly"]
fn timing_mni_stn_left_2mm() {
    let Some(dir) = mni_dir() else { return };
    let mut scn = Scenario::default();
    scn.volume.path = dir.join("dbs_labels_2mm.nii.gz").display().to_string();
    let vol = scn.load_volume().unwrap();
    let t = Instant::now();
    let fields = needleplan::field::naive::naive_fields(&scn, &vol);
    eprintln!("naive EDT (2 classes): {:.2} s", t.elapsed().as_secs_f64());
    let world = build_world(&scn, &vol, fields, None).unwrap();
    // Entry candidates: left brain-surface voxels above z = 10 mm, y in (-50, 40).
    let g = &vol.grid;
    let mut entries = Vec::new();
    for k in 1..g.dims[2] - 1 {
        for j in 1..g.dims[1] - 1 {
            for i in 1..g.dims[0] - 1 {
                let idx = g.index(i, j, k);
                if vol.data[idx] != 1 {
                    continue;
                }
                let p = g.world([i, j, k]);
                if p.x >= -5.0 || p.z <= 10.0 || p.y <= -50.0 || p.y >= 40.0 {
                    continue;
                }
                let outside_nb = [
                    (1i64, 0i64, 0i64),
                    (-1, 0, 0),
                    (0, 1, 0),
                    (0, -1, 0),
                    (0, 0, 1),
                    (0, 0, -1),
                ]
                .iter()
                .any(|&(a, b, c)| {
                    let n = g.index(
                        (i as i64 + a) as usize,
                        (j as i64 + b) as usize,
                        (k as i64 + c) as usize,
                    );
                    vol.data[n] == 0
                });
                if outside_nb {
                    entries.push(p);
                }
            }
        }
    }
    let stride = (entries.len() / 100).max(1);
    let entries: Vec<_> = entries
        .iter()
        .step_by(stride)
        .enumerate()
        .map(|(n, &e)| (e, (world.goal_point - e).normalize(), n as u64))
        .collect();
    let eval = CpuEvaluator::new(&world.fields, &scn.cost).unwrap();
    let t = Instant::now();
    let out = one_thread(|| plan_lockstep(&world, &eval, &entries, 1).unwrap());
    let dt = t.elapsed().as_secs_f64();
    let n = entries.len() as f64;
    let count = |m: Method| {
        out.iter()
            .filter(|o| match m {
                Method::Line => o.line.is_some(),
                Method::Curve => o.curve.is_some(),
                Method::RrtStar => o.rrt.is_some(),
                Method::Map => o.map.is_some(),
            })
            .count()
    };
    let any = out.iter().filter(|o| o.best.is_some()).count();
    eprintln!(
        "MNI 2 mm STN left: {} entries, line {} curve {} rrt* {} any {}; {:.2} ms per entry (N = {}, 1 thread)",
        entries.len(),
        count(Method::Line),
        count(Method::Curve),
        count(Method::RrtStar),
        any,
        dt * 1e3 / n,
        scn.planner.iterations
    );
}
