//! The planner's spatial index (D14) answers NearestReachable (eq. 5) and Near exactly
//! as the linear scans do, ties included, over random trees and grown RRT* trees.

mod common;

use common::*;
use glam::DVec3;
use needleplan::cost::{CpuEvaluator, EdgeEvaluator};
use needleplan::planner::index::{self, Eq5, TreeIndex};
use needleplan::planner::{rrt_star, EntryPlanner, World};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Compares index and scans for `queries` over the vertex set; returns how many
/// nearest queries had an answer and how many of those had a tie at the minimum.
fn compare(
    eq: &Eq5,
    lo: DVec3,
    hi: DVec3,
    cell: f64,
    pos: &[DVec3],
    head0: &[DVec3],
    head: &[DVec3],
    queries: &[DVec3],
    radii: &[f64],
) -> (usize, usize) {
    let mut idx = TreeIndex::new(lo, hi, cell);
    for (v, &p) in pos.iter().enumerate() {
        idx.insert(v as u32, p, head0[v]);
    }
    // Headings that changed after insertion (as rewiring does).
    for v in 0..pos.len() {
        if head[v] != head0[v] {
            idx.set_heading(v as u32, head[v]);
        }
    }
    let (mut answered, mut ties) = (0, 0);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for (i, &q) in queries.iter().enumerate() {
        let want = index::scan(eq, pos, head, q);
        let got = idx.nearest_reachable(eq, q);
        assert_eq!(got, want, "nearest of query {i} at {q:?}");
        if let Some(w) = want {
            answered += 1;
            let best = eq.rho(q, pos[w], head[w], f64::INFINITY).unwrap();
            let n = (0..pos.len())
                .filter(|&v| eq.rho(q, pos[v], head[v], f64::INFINITY) == Some(best))
                .count();
            ties += usize::from(n > 1);
        }
        let r = radii[i % radii.len()];
        index::near_scan(pos, q, r * r, &mut a);
        idx.near(q, r * r, &mut b);
        assert_eq!(a, b, "near of query {i} at {q:?}, r = {r}");
    }
    (answered, ties)
}

fn random_eq(rng: &mut Pcg64Mcg) -> Eq5 {
    let diag: f64 = rng.random_range(20.0..400.0);
    let kappa: f64 = rng.random_range(0.005..0.5);
    Eq5 {
        inv_diag2: 1.0 / (diag * diag),
        w_d: rng.random_range(0.0..1.0),
        w_t: rng.random_range(0.0..1.0),
        k2: kappa * kappa,
    }
}

/// The k-d tree changes as it is used: leaves split, the whole tree is rebuilt when the
/// count doubles, and headings turn between insertions. Queries at every stage, with
/// clustered points (as a tree near its root) and headings that turn by small and by
/// large angles, must still equal the scan.
#[test]
fn index_equals_scan_while_growing_and_turning() {
    let mut rng = Pcg64Mcg::seed_from_u64(29);
    let mut checked = 0;
    for trial in 0..8 {
        let eq = random_eq(&mut rng);
        let size = [30.0, 200.0][trial % 2];
        let mut idx = TreeIndex::new(DVec3::ZERO, DVec3::splat(size), 8.0);
        let (mut pos, mut head): (Vec<DVec3>, Vec<DVec3>) = (Vec::new(), Vec::new());
        for v in 0..2500u32 {
            // Half the points cluster around earlier ones.
            let p = if v > 0 && rng.random::<f64>() < 0.5 {
                let u = rng.random_range(0..pos.len());
                pos[u] + rand_unit(&mut rng) * rng.random_range(0.0..2.0)
            } else {
                DVec3::new(
                    rng.random_range(0.0..size),
                    rng.random_range(0.0..size),
                    rng.random_range(0.0..size),
                )
            };
            let h = rand_unit(&mut rng);
            idx.insert(v, p, h);
            pos.push(p);
            head.push(h);
            if rng.random::<f64>() < 0.3 {
                let u = rng.random_range(0..pos.len());
                let turned = if rng.random::<f64>() < 0.7 {
                    (head[u] + rand_unit(&mut rng) * 0.1).normalize()
                } else {
                    rand_unit(&mut rng)
                };
                head[u] = turned;
                idx.set_heading(u as u32, turned);
            }
            if v % 97 == 0 || v == 2499 {
                for _ in 0..20 {
                    let q = DVec3::new(
                        rng.random_range(-0.1 * size..1.1 * size),
                        rng.random_range(-0.1 * size..1.1 * size),
                        rng.random_range(-0.1 * size..1.1 * size),
                    );
                    assert_eq!(
                        idx.nearest_reachable(&eq, q),
                        index::scan(&eq, &pos, &head, q),
                        "trial {trial}, {} vertices, query {q:?}",
                        pos.len()
                    );
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 2000);
}

#[test]
fn index_equals_scan_on_random_trees_with_ties() {
    let mut rng = Pcg64Mcg::seed_from_u64(13);
    let (mut answered, mut ties) = (0, 0);
    for trial in 0..60 {
        let eq = random_eq(&mut rng);
        let size: f64 = rng.random_range(5.0..200.0);
        let n = [1, 2, 10, 100, 1000, 3000][trial % 6];
        // Integer lattice points and axis headings make exact ties common; copies of
        // earlier vertices make ties between different ids certain.
        let lattice = trial % 3 == 0;
        let mut pos = Vec::with_capacity(n);
        let mut head = Vec::with_capacity(n);
        for v in 0..n {
            if v > 0 && rng.random::<f64>() < 0.1 {
                let u = rng.random_range(0..v);
                pos.push(pos[u]);
                head.push(head[u]);
                continue;
            }
            let p = DVec3::new(
                rng.random_range(0.0..size),
                rng.random_range(0.0..size),
                rng.random_range(0.0..size),
            );
            if lattice {
                pos.push(p.round());
                head.push(
                    [
                        DVec3::X,
                        DVec3::Y,
                        DVec3::Z,
                        -DVec3::Z,
                        DVec3::ONE.normalize(),
                    ][rng.random_range(0..5)],
                );
            } else {
                pos.push(p);
                head.push(rand_unit(&mut rng));
            }
        }
        // Queries inside, around and far outside the box (and outside the index box).
        let queries: Vec<DVec3> = (0..300)
            .map(|k| {
                let s = if k % 10 == 0 { 3.0 } else { 1.2 };
                let q = DVec3::new(
                    rng.random_range(-0.2 * s * size..s * size),
                    rng.random_range(-0.2 * s * size..s * size),
                    rng.random_range(-0.2 * s * size..s * size),
                );
                if lattice {
                    q.round()
                } else {
                    q
                }
            })
            .collect();
        // Some headings change after insertion, as rewiring does.
        let head0: Vec<DVec3> = head
            .iter()
            .map(|&h| {
                if rng.random::<f64>() < 0.2 {
                    rand_unit(&mut rng)
                } else {
                    h
                }
            })
            .collect();
        let cell = [size / 20.0, size / 3.0, 1.0, 8.0][trial % 4];
        let radii = [0.0, 1.0, size / 10.0, size / 2.0, 8.0];
        let (a, t) = compare(
            &eq,
            DVec3::ZERO,
            DVec3::splat(size * 0.7),
            cell,
            &pos,
            &head0,
            &head,
            &queries,
            &radii,
        );
        answered += a;
        ties += t;
    }
    assert!(answered > 5000, "{answered} nearest queries answered");
    assert!(ties > 100, "only {ties} ties: the tie check was vacuous");
}

/// Grows RRT* trees in `world` from `entries` and checks the index on them.
fn check_grown_trees(world: &World, entries: &[(DVec3, DVec3)], iterations: usize) -> usize {
    let eval = CpuEvaluator::new(&world.fields, &world.cost).unwrap();
    let mut w = world.clone();
    w.planner.iterations = iterations;
    w.planner.max_iterations = iterations;
    let eq = rrt_star::eq5(&w);
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    let mut vertices = 0;
    for (k, &(e, h)) in entries.iter().enumerate() {
        let mut p = EntryPlanner::new(&w, e, h, 100 + k as u64);
        let (mut qs, mut rs) = (Vec::new(), Vec::new());
        while p.propose(&w, &mut qs) {
            eval.evaluate(&qs, &mut rs).unwrap();
            p.accept(&w, &rs);
            qs.clear();
        }
        let t = p.tree();
        vertices += t.len();
        let (lo, hi) = w.bounds;
        let queries: Vec<DVec3> = (0..400)
            .map(|_| {
                lo + (hi - lo)
                    * DVec3::new(
                        rng.random_range(-0.1..1.1),
                        rng.random_range(-0.1..1.1),
                        rng.random_range(-0.1..1.1),
                    )
            })
            .chain(t.pos.iter().take(100).copied())
            .collect();
        compare(
            &eq,
            lo.min(e) - DVec3::ONE,
            hi.max(e) + DVec3::ONE,
            rrt_star::index_cell(&w),
            &t.pos,
            &t.head,
            &t.head,
            &queries,
            &[w.planner.eta, 2.0, 0.5],
        );
        // The scan over the planner's own tree agrees with the public scan.
        for &q in queries.iter().take(20) {
            assert_eq!(
                rrt_star::nearest_reachable_scan(&w, &t.pos, &t.head, q),
                index::scan(&eq, &t.pos, &t.head, q)
            );
        }
    }
    vertices
}

#[test]
fn index_equals_scan_on_grown_synthetic_trees() {
    let scn = synthetic_scenario();
    let (world, s, _) = synthetic_world(&scn);
    let entries: Vec<(DVec3, DVec3)> = (0..4)
        .map(|i| {
            (
                s.entry + DVec3::new(i as f64 * 2.0 - 3.0, 0.0, -(i as f64)),
                DVec3::new(0.0, 0.0, -1.0),
            )
        })
        .collect();
    let v = check_grown_trees(&world, &entries, 800);
    assert!(v > 1000, "trees too small: {v} vertices");
}

#[test]
fn index_equals_scan_on_grown_real_trees() {
    if mni_dir().is_none() {
        return;
    }
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let scn = needleplan::Scenario::load(&root.join("scenarios/mni-stn-left-2mm.toml")).unwrap();
    let prep = needleplan::sweep::prepare(&scn, None).unwrap();
    let entries: Vec<(DVec3, DVec3)> = prep
        .entries
        .iter()
        .step_by(prep.entries.len() / 3)
        .take(3)
        .map(|e| (e.pos, e.headings[0]))
        .collect();
    let v = check_grown_trees(&prep.world, &entries, 1500);
    assert!(v > 500, "trees too small: {v} vertices");
}
