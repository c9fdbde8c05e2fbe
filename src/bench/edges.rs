//! Edge-evaluation stage: CPU, GPU and brute-force evaluators, throughput and agreement.

#[allow(unused_imports)]
use super::*;

pub(super) fn stage_edges(
    rep: &mut BenchReport,
    scn: &Scenario,
    prep: &sweep::Prepared,
    gpu: Option<&GpuContext>,
    quick: bool,
) -> Result<Value> {
    reset_peak();
    let world = &prep.world;
    let cpu_eval = CpuEvaluator::new(&world.fields, &world.cost)?;
    let rec = Recorder {
        inner: &cpu_eval,
        log: Mutex::new(Vec::new()),
    };
    let n_entries = if quick { 4 } else { 36 };
    let tasks: Vec<(DVec3, DVec3, u64)> = subset(&prep.entries, n_entries)
        .iter()
        .map(|e| {
            (
                e.pos,
                e.headings[0],
                sweep::entry_seed(world.planner.seed, e.pos, 0),
            )
        })
        .collect();
    planner::plan_lockstep(world, &rec, &tasks, 32)?;
    let edges = rec
        .log
        .into_inner()
        .map_err(|_| Error::Input("edge recorder poisoned".into()))?;
    if edges.is_empty() {
        return Err(Error::Input("the sweep proposed no edges".into()));
    }
    // CPU, one thread (edge by edge), and CPU batch on all threads.
    let (cpu_out, t_cpu1) = secs(|| {
        Ok(edges
            .iter()
            .map(|e| cpu_eval.evaluate_one(e))
            .collect::<Vec<_>>())
    })?;
    let mut tmp = Vec::new();
    let (_, t_cpu_batch) = secs(|| cpu_eval.evaluate(&edges, &mut tmp))?;
    let elements: u64 = cpu_out.iter().map(|e| e.elements as u64).sum();
    let ne = edges.len() as f64;
    rep.row(
        "edges",
        format!("recorded from plan_lockstep on {} entries", tasks.len()),
        format!("{} edges, {} elements", edges.len(), elements),
    );
    rep.row(
        "edges",
        "CPU evaluator, 1 thread",
        format!(
            "{}edges/s, {}elements/s",
            si(ne / t_cpu1),
            si(elements as f64 / t_cpu1)
        ),
    );
    rep.row(
        "edges",
        format!(
            "CPU evaluator, batch on {} threads",
            rayon::current_num_threads()
        ),
        format!("{}edges/s", si(ne / t_cpu_batch)),
    );
    // Brute force on a seeded sample, one thread.
    let brute = BruteEvaluator::new(scn, &prep.vol, &scn.cost)?;
    let n_brute = if quick { 150 } else { 1500 }.min(edges.len());
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let idx: Vec<usize> = (0..n_brute)
        .map(|_| rng.random_range(0..edges.len()))
        .collect();
    let (bout, t_brute) = secs(|| {
        Ok(idx
            .iter()
            .map(|&i| brute.evaluate_one(&edges[i]))
            .collect::<Vec<_>>())
    })?;
    let b_el: u64 = bout.iter().map(|b| b.eval.elements as u64).sum();
    let brute_eps = n_brute as f64 / t_brute;
    let cpu_eps = ne / t_cpu1;
    rep.row(
        "edges",
        format!("brute-force literal eq. (3), 1 thread ({n_brute} edges)"),
        format!(
            "{}edges/s, {}elements/s",
            si(brute_eps),
            si(b_el as f64 / t_brute)
        ),
    );
    // The same work for both: the CPU evaluator, one thread, on exactly the brute
    // force's sample (repeated until 50 ms have passed, for a readable time).
    let (reps, t_same) = secs(|| {
        let t = Instant::now();
        let mut reps = 0usize;
        while reps == 0 || t.elapsed().as_secs_f64() < 0.05 {
            for &i in &idx {
                std::hint::black_box(cpu_eval.evaluate_one(&edges[i]));
            }
            reps += 1;
        }
        Ok(reps)
    })?;
    let cpu_same_eps = (reps * idx.len()) as f64 / t_same;
    rep.row(
        "edges",
        format!(
            "speed-up CPU / brute force, same {n_brute} edges, 1 thread each{}",
            target(quick, "≥ 100×")
        ),
        format!("{:.0}×", cpu_same_eps / brute_eps),
    );
    // Agreement with brute force.
    let half_voxel = 0.5 * prep.vol.grid.spacing().min_element();
    let mut rels = Vec::with_capacity(bout.len());
    let mut rels_free = Vec::with_capacity(bout.len());
    let (mut agree, mut fast_only, mut brute_only) = (0usize, 0usize, 0usize);
    let (mut fast_only_viol, mut brute_only_viol) = (0usize, 0usize);
    for (b, &i) in bout.iter().zip(&idx) {
        let f = &cpu_out[i];
        let r = (f.f_d - b.eval.f_d).abs() / b.eval.f_d.abs().max(1e-12);
        if f.f_d.is_finite() {
            rels.push(r);
        }
        if !f.collides && !b.eval.collides {
            rels_free.push(r);
        }
        match (f.collides, b.eval.collides) {
            (x, y) if x == y => agree += 1,
            (true, false) => {
                fast_only += 1;
                if b.margin >= half_voxel {
                    fast_only_viol += 1;
                }
            }
            _ => {
                brute_only += 1;
                if b.margin >= half_voxel {
                    brute_only_viol += 1;
                }
            }
        }
    }
    let st = RelStats::of(rels);
    let st_free = RelStats::of(rels_free);
    let frac = st.within(1e-3);
    rep.row(
        "edges",
        "check f_D vs brute (tolerance 1e-3 rel)",
        format!(
            "{:.1} % within 1e-3, {:.1} % within 1e-2, median {:.1e}, p95 {:.1e}, max {:.2e}",
            frac * 100.0,
            st.within(1e-2) * 100.0,
            st.quantile(0.5),
            st.quantile(0.95),
            st.max()
        ),
    );
    rep.row(
        "edges",
        "  same, on the edges both find free",
        format!(
            "{} edges: {:.1} % within 1e-3, median {:.1e}, max {:.2e} ({})",
            st_free.0.len(),
            st_free.within(1e-3) * 100.0,
            st_free.quantile(0.5),
            st_free.max(),
            match world.cost.clearance {
                Clearance::Exact => "feature-transform candidates vs exact distance",
                Clearance::Bound => "trilinear field vs exact distance",
            }
        ),
    );
    if world.cost.clearance == Clearance::Exact && st_free.quantile(0.5) > 1e-6 {
        rep.failed_checks.push("edges_fd_exact_median".into());
    }
    let max_rel = st.max();
    rep.row(
        "edges",
        "check collisions vs brute",
        format!(
            "{agree} agree; fast-only (conservative) {fast_only} ({fast_only_viol} beyond ½ voxel); \
             brute-only (unsafe) {brute_only} ({brute_only_viol} beyond ½ voxel)"
        ),
    );
    // The fast evaluator must never miss a collision the literal one sees clearly.
    if brute_only_viol > 0 {
        rep.failed_checks.push("edges_collision_unsafe".into());
    }
    let exact_json = exact_agreement(rep, scn, prep, &edges, &idx, &cpu_out, quick)?;
    // GPU evaluator.
    let mut gpu_json = Value::Null;
    if let Some(ctx) = gpu {
        let g = GpuEvaluator::new(ctx, &world.fields, &world.cost)?;
        let mut gout = Vec::new();
        g.evaluate(&edges[..edges.len().min(64)], &mut gout)?; // warm-up
        let (_, t_gpu) = secs(|| g.evaluate(&edges, &mut gout))?;
        // f_D is compared on the edges the CPU finds free: on colliding edges (never
        // used by a planner) g(d) is steep near r_c and amplifies the shader's f32
        // rounding; there the collision flags must agree.
        let mut rels = Vec::with_capacity(gout.len());
        let mut rels_all = Vec::with_capacity(gout.len());
        let mut coll_diff = 0usize;
        for (a, b) in gout.iter().zip(&cpu_out) {
            let r = (a.f_d - b.f_d).abs() / b.f_d.abs().max(1e-12);
            rels_all.push(r);
            if !b.collides {
                rels.push(r);
            }
            coll_diff += usize::from(a.collides != b.collides);
        }
        let gs = RelStats::of(rels);
        let gs_all = RelStats::of(rels_all);
        let max_rel_g = gs.max();
        let ok = max_rel_g <= 1e-5 && coll_diff == 0 && gout.len() == cpu_out.len();
        rep.row(
            "edges",
            "GPU evaluator, one batch",
            format!(
                "{}edges/s, {}elements/s",
                si(ne / t_gpu),
                si(elements as f64 / t_gpu)
            ),
        );
        rep.row(
            "edges",
            "check GPU vs CPU (f_D 1e-5 rel)",
            format!(
                "free edges: max rel {max_rel_g:.2e}; {coll_diff} collision flags differ: {} \
                 (all edges: {:.2} % within 1e-5, max rel {:.2e})",
                if ok { "ok" } else { "FAIL" },
                gs_all.within(1e-5) * 100.0,
                gs_all.max()
            ),
        );
        if !ok {
            rep.failed_checks.push("edges_gpu_cpu".into());
        }
        gpu_json = json!({"seconds": t_gpu, "edges_per_s": ne / t_gpu,
            "elements_per_s": elements as f64 / t_gpu, "free_edges_max_rel_fd_vs_cpu": max_rel_g,
            "all_edges_fraction_within_1e-5": gs_all.within(1e-5), "all_edges_max_rel": gs_all.max(),
            "collision_flags_differ": coll_diff, "passed": ok});
    }
    Ok(json!({
        "entries": tasks.len(), "edges": edges.len(), "elements": elements,
        "cpu_1thread": {"seconds": t_cpu1, "edges_per_s": cpu_eps, "elements_per_s": elements as f64 / t_cpu1},
        "cpu_batch": {"threads": rayon::current_num_threads(), "seconds": t_cpu_batch, "edges_per_s": ne / t_cpu_batch},
        "brute_1thread": {"edges": n_brute, "seconds": t_brute, "edges_per_s": brute_eps,
            "elements_per_s": b_el as f64 / t_brute},
        "speedup_cpu_over_brute": cpu_same_eps / brute_eps,
        "speedup_edges": n_brute,
        "target_speedup": (!quick).then_some(100.0),
        "check_brute": {"fd_fraction_within_1e-3": frac, "fd_max_rel": max_rel,
            "fd_fraction_within_1e-2": st.within(1e-2), "fd_median_rel": st.quantile(0.5),
            "fd_p95_rel": st.quantile(0.95),
            "free_edges": st_free.0.len(), "free_fd_fraction_within_1e-3": st_free.within(1e-3),
            "free_fd_median_rel": st_free.quantile(0.5), "free_fd_max_rel": st_free.max(),
            "collisions_agree": agree, "fast_only": fast_only, "fast_only_beyond_half_voxel": fast_only_viol,
            "brute_only": brute_only, "brute_only_beyond_half_voxel": brute_only_viol,
            "passed": brute_only_viol == 0},
        "gpu": gpu_json,
        "exact": exact_json,
        "peak_rss_mib": peak_mib(),
    }))
}

/// The exact-clearance agreement table: collisions of the continuous edge against
/// brute-force samples every 0.1 mm, the bound-only evaluator's rejections, and the
/// feature-transform candidate distance against the exact one at random points.
fn exact_agreement(
    rep: &mut BenchReport,
    scn: &Scenario,
    prep: &sweep::Prepared,
    edges: &[EdgeQuery],
    idx: &[usize],
    cpu_out: &[EdgeEval],
    quick: bool,
) -> Result<Value> {
    let world = &prep.world;
    let r_c = world.cost.r_c;
    let mut exact_cost = world.cost.clone();
    exact_cost.clearance = Clearance::Exact;
    let mut bound_cost = world.cost.clone();
    bound_cost.clearance = Clearance::Bound;
    let exact = CpuEvaluator::new(&world.fields, &exact_cost)?;
    let bound = CpuEvaluator::new(&world.fields, &bound_cost)?;
    let brute = BruteEvaluator::new(scn, &prep.vol, &scn.cost)?;
    // Throughput of the two models on the same recorded edges, one thread.
    let (eo, t_e) = secs(|| {
        Ok(edges
            .iter()
            .map(|e| exact.evaluate_one(e))
            .collect::<Vec<_>>())
    })?;
    let (bo, t_b) = secs(|| {
        Ok(edges
            .iter()
            .map(|e| bound.evaluate_one(e))
            .collect::<Vec<_>>())
    })?;
    let ne = edges.len() as f64;
    rep.row(
        "edges",
        "CPU evaluator exact / bound only, 1 thread",
        format!(
            "{}edges/s / {}edges/s ({:.2}× the time)",
            si(ne / t_e),
            si(ne / t_b),
            t_e / t_b
        ),
    );
    let rescued = eo
        .iter()
        .zip(&bo)
        .filter(|(e, b)| b.collides && !e.collides)
        .count();
    let unsafe_bound = eo
        .iter()
        .zip(&bo)
        .filter(|(e, b)| e.collides && !b.collides)
        .count();
    rep.row(
        "edges",
        "bound-only rejections the exact model accepts",
        format!(
            "{rescued} of {} edges ({:.1} %); bound accepts what exact rejects: {unsafe_bound}",
            edges.len(),
            100.0 * rescued as f64 / ne
        ),
    );
    // Continuous collisions against brute force at 0.1 mm samples.
    let (mut agree, mut near, mut differ) = (0usize, 0usize, 0usize);
    for &i in idx {
        let q = &edges[i];
        let m = (0..brute.classes())
            .map(|c| brute.sampled_min(c, &[q.arc], 0.1, r_c + 0.1))
            .fold(f64::INFINITY, f64::min);
        let e = exact.evaluate_one(q).collides;
        if (m - r_c).abs() <= 0.01 {
            near += 1;
        } else if (m <= r_c) == e {
            agree += 1;
        } else {
            differ += 1;
        }
    }
    rep.row(
        "edges",
        "check exact collisions vs brute force every 0.1 mm",
        format!(
            "{agree} agree, {differ} differ, {near} within 0.01 mm of r_c: {}",
            if differ == 0 { "ok" } else { "FAIL" }
        ),
    );
    if differ > 0 {
        rep.failed_checks.push("edges_exact_collisions".into());
    }
    let _ = cpu_out;
    // Candidate distance vs exact distance at random points of the brain.
    let x = crate::field::exact::ExactDistance::new(&world.fields)
        .ok_or_else(|| Error::Input("the fields carry no feature transform".into()))?;
    let n_pts = if quick { 20_000 } else { 1_000_000 };
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let g = &world.fields.grid;
    let eps = world.cost.epsilon_d;
    let mut per_class = Vec::new();
    for c in 0..world.fields.classes() {
        let (mut exact_n, mut below_eps, mut max_err) = (0usize, 0usize, 0f64);
        let mut errs = Vec::new();
        let t = std::time::Instant::now();
        for _ in 0..n_pts {
            let vi = world.free_voxels()[rng.random_range(0..world.free_count)] as usize;
            let [i, j, k] = g.ijk(vi);
            let v = DVec3::new(
                i as f64 + rng.random::<f64>() - 0.5,
                j as f64 + rng.random::<f64>() - 0.5,
                k as f64 + rng.random::<f64>() - 0.5,
            );
            let cand = x.candidate(c, v);
            // Only distances below ε_d enter f_D.
            let ex = x.exact(c, v, cand, eps);
            if ex > eps {
                continue;
            }
            below_eps += 1;
            let err = cand.min(eps) - ex;
            if err <= 1e-9 {
                exact_n += 1;
            } else {
                errs.push(err);
            }
            max_err = max_err.max(err);
        }
        let secs_c = t.elapsed().as_secs_f64();
        let frac = exact_n as f64 / below_eps.max(1) as f64;
        rep.row(
            "edges",
            format!("candidate distance vs exact, class {} ({n_pts} random brain points)", world.fields.names[c]),
            format!(
                "{below_eps} within ε_d: {:.4} % exact, max error {max_err:.3} mm ({:.2} µs per exact query)",
                frac * 100.0,
                secs_c / n_pts as f64 * 1e6
            ),
        );
        per_class.push(
            json!({"class": world.fields.names[c], "points": n_pts, "within_eps": below_eps,
            "fraction_exact": frac, "max_error_mm": max_err}),
        );
    }
    Ok(
        json!({"exact_seconds": t_e, "bound_seconds": t_b, "rescued_edges": rescued,
        "bound_accepts_exact_rejects": unsafe_bound,
        "continuous_vs_brute": {"agree": agree, "differ": differ, "within_0_01": near},
        "candidates": per_class}),
    )
}

/// Sorted relative errors.
pub(super) struct RelStats(Vec<f64>);

impl RelStats {
    fn of(mut v: Vec<f64>) -> Self {
        v.sort_by(f64::total_cmp);
        RelStats(v)
    }
    fn within(&self, tol: f64) -> f64 {
        self.0.iter().filter(|&&x| x <= tol).count() as f64 / self.0.len().max(1) as f64
    }
    fn quantile(&self, q: f64) -> f64 {
        if self.0.is_empty() {
            return 0.0;
        }
        self.0[((self.0.len() - 1) as f64 * q).round() as usize]
    }
    fn max(&self) -> f64 {
        self.0.last().copied().unwrap_or(0.0)
    }
}
