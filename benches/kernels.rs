//! Criterion benchmarks of the inner kernels (issue 7): arc sampling, trilinear lookup,
//! the nearest-reachable scan (eq. 5), NearestReachable and Near through the spatial
//! index against their linear scans at 1000 and 10000 vertices (issue 13), and the EDT
//! row pass. Each kernel's result is checked once before it is timed.
//!
//! `cargo bench --bench kernels`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::DVec3;
use needleplan::field::{self, cpu};
use needleplan::geometry::Arc;
use needleplan::planner::index::{self, TreeIndex};
use needleplan::planner::{self, rrt_star, EntryPlanner};
use needleplan::volume::phantom;
use needleplan::Scenario;
use rand::{RngExt, SeedableRng};

fn arc_sampling(c: &mut Criterion) {
    let arc = Arc::curve(DVec3::ZERO, DVec3::Z, DVec3::new(10.0, 0.0, 60.0)).expect("arc");
    // The end point is the target: the arc is right.
    assert!((arc.point_at(arc.length) - DVec3::new(10.0, 0.0, 60.0)).length() < 1e-9);
    let n = 1000;
    let mut g = c.benchmark_group("kernels");
    g.throughput(Throughput::Elements(n));
    g.bench_function("arc_point_at", |b| {
        b.iter(|| {
            let mut s = DVec3::ZERO;
            for k in 0..n {
                s += arc.point_at(black_box(k as f64 * 0.061));
            }
            s
        })
    });
    g.finish();
}

fn trilinear(c: &mut Criterion) {
    let dims = [91, 109, 91];
    let len = dims[0] * dims[1] * dims[2];
    // A linear field is reproduced exactly by trilinear interpolation.
    let data: Vec<f32> = (0..len)
        .map(|i| {
            let (x, y, z) = (
                i % dims[0],
                (i / dims[0]) % dims[1],
                i / (dims[0] * dims[1]),
            );
            (x + 2 * y + 3 * z) as f32
        })
        .collect();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let pts: Vec<[f64; 3]> = (0..1000)
        .map(|_| {
            [
                rng.random_range(0.0..90.0),
                rng.random_range(0.0..108.0),
                rng.random_range(0.0..90.0),
            ]
        })
        .collect();
    for p in &pts {
        let want = p[0] + 2.0 * p[1] + 3.0 * p[2];
        let got = field::trilinear(&dims, &data, *p) as f64;
        assert!((got - want).abs() < 1e-3 * (1.0 + want), "{got} vs {want}");
    }
    let mut g = c.benchmark_group("kernels");
    g.throughput(Throughput::Elements(pts.len() as u64));
    g.bench_function("trilinear", |b| {
        b.iter(|| {
            pts.iter()
                .map(|p| field::trilinear(&dims, &data, black_box(*p)))
                .sum::<f32>()
        })
    });
    g.finish();
}

fn nearest_reachable(c: &mut Criterion) {
    let scn = Scenario::default();
    let vol = phantom::generate(2.0);
    let fields = field::compute_fields(&scn, &vol, None).expect("fields");
    let world = planner::build_world(&scn, &vol, fields, None).expect("world");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
    let c0 = world.goal_centroid;
    let pos: Vec<DVec3> = (0..1000)
        .map(|_| {
            c0 + DVec3::new(
                rng.random_range(-40.0..40.0),
                rng.random_range(-40.0..40.0),
                rng.random_range(0.0..60.0),
            )
        })
        .collect();
    let head: Vec<DVec3> = (0..1000)
        .map(|_| {
            DVec3::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                -1.0,
            )
            .normalize()
        })
        .collect();
    let queries: Vec<DVec3> = (0..64)
        .map(|_| {
            c0 + DVec3::new(
                rng.random_range(-30.0..30.0),
                rng.random_range(-30.0..30.0),
                rng.random_range(-10.0..30.0),
            )
        })
        .collect();
    // Check against a plain minimum of eq. (5) over the reachable vertices.
    let k2 = world.needle.kappa_max.powi(2);
    for &q in &queries {
        let mut best = (f64::INFINITY, None);
        for (v, (&p, &h)) in pos.iter().zip(&head).enumerate() {
            let cv = q - p;
            let along = cv.dot(h);
            let d2 = cv.length_squared();
            if along <= 0.0 || 4.0 * (d2 - along * along).max(0.0) > k2 * d2 * d2 {
                continue;
            }
            let omc = 1.0 - along / d2.sqrt();
            let rho =
                world.planner.w_d * d2 / world.diagonal.powi(2) + world.planner.w_theta * omc * omc;
            if rho < best.0 {
                best = (rho, Some(v));
            }
        }
        assert_eq!(
            rrt_star::nearest_reachable_scan(&world, &pos, &head, q),
            best.1
        );
    }
    let mut g = c.benchmark_group("kernels");
    g.throughput(Throughput::Elements(queries.len() as u64));
    g.bench_function("nearest_reachable_scan_1000", |b| {
        b.iter(|| {
            queries
                .iter()
                .filter_map(|&q| {
                    rrt_star::nearest_reachable_scan(&world, &pos, &head, black_box(q))
                })
                .sum::<usize>()
        })
    });
    g.finish();
}

/// NearestReachable and Near on grown RRT* trees (about 1000 and 10000 iterations) of
/// the real 2 mm STN case (the phantom when `../shared` is absent): the spatial index
/// against the linear scans, same answers checked first.
fn tree_queries(c: &mut Criterion) {
    let real =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/mni-stn-left-2mm.toml");
    let prep = Scenario::load(&real)
        .ok()
        .and_then(|s| needleplan::sweep::prepare(&s, None).ok())
        .unwrap_or_else(|| {
            needleplan::sweep::prepare(&Scenario::default(), None).expect("phantom")
        });
    let mut world = prep.world.clone();
    let eval = needleplan::cost::CpuEvaluator::new(&world.fields, &world.cost).expect("eval");
    let grow = |world: &planner::World, pos: DVec3, head: DVec3| {
        let mut p = EntryPlanner::new(world, pos, head, 5);
        let (mut qs, mut rs) = (Vec::new(), Vec::new());
        while p.propose(world, &mut qs) {
            needleplan::cost::EdgeEvaluator::evaluate(&eval, &qs, &mut rs).expect("eval");
            p.accept(world, &rs);
            qs.clear();
        }
        p
    };
    // The first entry from the middle on whose tree grows.
    world.planner.iterations = 300;
    world.planner.max_iterations = 300;
    let half = prep.entries.len() / 2;
    let e = prep.entries[half..]
        .iter()
        .chain(&prep.entries[..half])
        .find(|e| grow(&world, e.pos, e.headings[0]).tree().len() > 100)
        .expect("an entry whose tree grows");
    let eq = rrt_star::eq5(&world);
    let mut g = c.benchmark_group("tree_queries");
    for n in [1000usize, 10000] {
        world.planner.iterations = n;
        world.planner.max_iterations = n;
        let p = grow(&world, e.pos, e.headings[0]);
        let t = p.tree();
        let (lo, hi) = world.bounds;
        let mut idx = TreeIndex::new(
            lo - DVec3::ONE,
            hi + DVec3::ONE,
            rrt_star::index_cell(&world),
        );
        for (v, (&q, &h)) in t.pos.iter().zip(&t.head).enumerate() {
            idx.insert(v as u32, q, h);
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let queries: Vec<DVec3> = (0..256)
            .map(|_| {
                let k = world.free_voxels()[rng.random_range(0..world.free_count)];
                world.fields.grid.world(world.fields.grid.ijk(k as usize))
            })
            .collect();
        let r2 = world.planner.eta * world.planner.eta;
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for &q in &queries {
            assert_eq!(
                idx.nearest_reachable(&eq, q),
                index::scan(&eq, &t.pos, &t.head, q)
            );
            idx.near(q, r2, &mut a);
            index::near_scan(&t.pos, q, r2, &mut b);
            assert_eq!(a, b);
        }
        let v = t.len();
        g.throughput(Throughput::Elements(queries.len() as u64));
        g.bench_function(format!("nearest_scan_{v}"), |bch| {
            bch.iter(|| {
                queries
                    .iter()
                    .filter_map(|&q| index::scan(&eq, &t.pos, &t.head, black_box(q)))
                    .sum::<usize>()
            })
        });
        g.bench_function(format!("nearest_index_{v}"), |bch| {
            bch.iter(|| {
                queries
                    .iter()
                    .filter_map(|&q| idx.nearest_reachable(&eq, black_box(q)))
                    .sum::<usize>()
            })
        });
        g.bench_function(format!("near_scan_{v}"), |bch| {
            bch.iter(|| {
                let mut s = 0;
                for &q in &queries {
                    index::near_scan(&t.pos, black_box(q), r2, &mut a);
                    s += a.len();
                }
                s
            })
        });
        g.bench_function(format!("near_index_{v}"), |bch| {
            bch.iter(|| {
                let mut s = 0;
                for &q in &queries {
                    idx.near(black_box(q), r2, &mut a);
                    s += a.len();
                }
                s
            })
        });
    }
    g.finish();
}

fn edt_row(c: &mut Criterion) {
    let n = 256;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
    let row: Vec<f32> = (0..n)
        .map(|_| {
            if rng.random::<f64>() < 0.05 {
                rng.random_range(0.0..50.0)
            } else {
                1.0e30
            }
        })
        .collect();
    let (mut v, mut z, mut fv) = (Vec::new(), Vec::new(), Vec::new());
    let mut out = row.clone();
    cpu::envelope_row(1.0, &mut out, &mut v, &mut z, &mut fv);
    for (q, &o) in out.iter().enumerate() {
        let want = row
            .iter()
            .enumerate()
            .filter(|(_, &f)| f < 1.0e30)
            .map(|(p, &f)| (q as f32 - p as f32).powi(2) + f)
            .fold(f32::INFINITY, f32::min);
        assert!(
            (o - want).abs() <= 1e-3 * (1.0 + want),
            "{q}: {o} vs {want}"
        );
    }
    let mut g = c.benchmark_group("kernels");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("edt_row_pass_256", |b| {
        b.iter(|| {
            let mut line = row.clone();
            cpu::envelope_row(1.0, black_box(&mut line), &mut v, &mut z, &mut fv);
            line[n / 2]
        })
    });
    g.finish();
}

criterion_group!(
    benches,
    arc_sampling,
    trilinear,
    nearest_reachable,
    tree_queries,
    edt_row
);
criterion_main!(benches);
