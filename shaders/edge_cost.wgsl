// Bulk edge evaluation (D9): one invocation per candidate edge computes f_D, the
// minimum interpolated distance per obstacle class and the safe collision flag, with
// the same per-element steps as the CPU twin in src/cost/cpu.rs (f32 here).
// Keep the structs in sync with src/cost/gpu.rs (GpuEdge, GpuParams, GpuEval).
//
// Exact clearance (P.exact = 1, see src/cost/gpu.rs): the bound is only a pre-filter. An
// element it does not prove clear by more than P.margin marks the edge uncertain
// (collides = 2) and the host finishes that edge on the CPU; otherwise f_D and min_dist
// use the feature-transform candidate distance (the features of the trilinear cell's
// 8 corners, as ExactDistance::candidate).

struct Edge {
    start: vec4<f32>,    // xyz start (mm), w = kappa (1/mm)
    head: vec4<f32>,     // xyz unit heading, w = local arc length of the first element
    normal: vec4<f32>,   // xyz unit normal toward the centre (0 when straight), w = length (mm)
    weights: vec4<f32>,  // x = weight of the first element, y = of the last, z = L_min, w = unused
    count: vec4<u32>,    // x = number of elements
}

struct Params {
    voxel_from_world: mat4x4<f32>,
    world_from_voxel: mat4x4<f32>,
    spacing2: vec4<f32>,  // squared voxel spacing per axis (mm²)
    dims: vec4<u32>,      // nx, ny, nz, number of classes
    h: f32,
    a1: f32,
    a2: f32,
    eps: f32,
    r_c: f32,
    g_max: f32,
    n_edges: u32,
    far: f32,
    exact: u32,     // 1: exact clearance (features), 0: bound only
    margin: f32,    // mm the bound must clear r_c by on the GPU in exact mode
    n_vox: u32,     // voxels per class in `features`
    flips: u32,     // bit a: voxel axis a runs against its world axis (TieOrder::flipped)
}

struct Eval {
    min_dist: vec4<f32>,
    cost: f32,
    f_d: f32,
    collides: u32,
    elements: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> edges: array<Edge>;
@group(0) @binding(2) var<storage, read_write> evals: array<Eval>;
@group(0) @binding(3) var<storage, read> field0: array<f32>;
@group(0) @binding(4) var<storage, read> field1: array<f32>;
@group(0) @binding(5) var<storage, read> field2: array<f32>;
@group(0) @binding(6) var<storage, read> field3: array<f32>;
// feature transform of every class, class c at offset c * n_vox (4 bytes when unused)
@group(0) @binding(7) var<storage, read> features: array<u32>;

const NO_FEATURE: u32 = 0xffffffffu;

// The lower corner along axis a of the trilinear cell of voxel coordinate x (clamped,
// n >= 2): min(floor(x), n - 2), or x - 1 on a voxel plane of a flipped axis (the cell
// on the world's + side), as cell_index in src/field/exact.rs.
fn cell_index(x: f32, n: u32, a: u32) -> u32 {
    let i = u32(floor(x));
    if ((P.flips >> a) & 1u) != 0u && i > 0u && f32(i) == x {
        return i - 1u;
    }
    return min(i, n - 2u);
}

// Candidate distance (mm) of class c at voxel point v: the nearest of the features of
// the 8 corners of the trilinear cell (per axis cell_index(vc) and +1, vc = v
// clamped to the voxel-centre box), as ExactDistance::candidate.
fn candidate(c: u32, v: vec3<f32>) -> f32 {
    var lo = vec3<u32>(0u);
    var hi = vec3<u32>(0u);
    for (var a = 0u; a < 3u; a = a + 1u) {
        let na = P.dims[a];
        if (na > 1u) {
            let x = clamp(v[a], 0.0, f32(na - 1u));
            let f = cell_index(x, na, a);
            lo[a] = f;
            hi[a] = f + 1u;
        }
    }
    let nx = P.dims.x;
    let nxy = P.dims.x * P.dims.y;
    var best = 3.0e38;
    var last = NO_FEATURE;
    let m = mat3x3<f32>(P.world_from_voxel[0].xyz, P.world_from_voxel[1].xyz, P.world_from_voxel[2].xyz);
    for (var k = lo.z; k <= hi.z; k = k + 1u) {
        for (var j = lo.y; j <= hi.y; j = j + 1u) {
            for (var i = lo.x; i <= hi.x; i = i + 1u) {
                let f = features[c * P.n_vox + i + nx * j + nxy * k];
                if (f != last && f != NO_FEATURE) {
                    last = f;
                    let fk = f / nxy;
                    let r = f - fk * nxy;
                    let fj = r / nx;
                    let fi = r - fj * nx;
                    let d = m * (vec3<f32>(f32(fi), f32(fj), f32(fk)) - v);
                    best = min(best, dot(d, d));
                }
            }
        }
    }
    if (best > 1.0e38) {
        return P.far;
    }
    return sqrt(best);
}

fn sinc(x: f32) -> f32 {
    if (abs(x) < 1e-3) {
        let x2 = x * x;
        return 1.0 - x2 / 6.0 + x2 * x2 / 120.0;
    }
    return sin(x) / x;
}

fn arc_point(e: Edge, s: f32) -> vec3<f32> {
    let x = e.start.w * s;
    let a = s * sinc(x);
    let b = s * sin(0.5 * x) * sinc(0.5 * x);
    return e.start.xyz + e.head.xyz * a + e.normal.xyz * b;
}

fn corner(c: u32, idx: u32) -> f32 {
    switch c {
        case 0u: { return field0[idx]; }
        case 1u: { return field1[idx]; }
        case 2u: { return field2[idx]; }
        default: { return field3[idx]; }
    }
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ei = gid.x;
    if (ei >= P.n_edges) {
        return;
    }
    let e = edges[ei];
    let n = e.count.x;
    let n_o = P.dims.w;
    var min_dist = vec4<f32>(P.far);
    var collides = 0u;
    var sum_wg = 0.0;
    let nx = P.dims.x;
    let nxy = P.dims.x * P.dims.y;
    let sx = select(0u, 1u, P.dims.x > 1u);
    let sy = select(0u, nx, P.dims.y > 1u);
    let sz = select(0u, nxy, P.dims.z > 1u);
    for (var j = 0u; j < n; j = j + 1u) {
        var w = P.h;
        if (j == n - 1u) { w = e.weights.y; }
        if (j == 0u) { w = e.weights.x; }
        if (w <= 0.0) { continue; }
        let s_local = e.head.w + f32(j) * P.h;
        let p = arc_point(e, s_local);
        let v = (P.voxel_from_world * vec4<f32>(p, 1.0)).xyz;
        var i0 = vec3<u32>(0u);
        var t = vec3<f32>(0.0);
        var vc = vec3<f32>(0.0);
        for (var a = 0u; a < 3u; a = a + 1u) {
            let na = P.dims[a];
            let x = clamp(v[a], 0.0, f32(na - 1u));
            vc[a] = x;
            if (na > 1u) {
                let i = cell_index(x, na, a);
                i0[a] = i;
                t[a] = x - f32(i);
            }
        }
        let dv = v - vc;
        var clamp_mm = 0.0;
        if (any(dv != vec3<f32>(0.0))) {
            clamp_mm = length((P.world_from_voxel * vec4<f32>(dv, 0.0)).xyz);
        }
        let base = i0.x + nx * i0.y + nxy * i0.z;
        let var_t = P.spacing2.x * t.x * (1.0 - t.x) + P.spacing2.y * t.y * (1.0 - t.y)
            + P.spacing2.z * t.z * (1.0 - t.z);
        var gsum = 0.0;
        var uncertain = false;
        for (var c = 0u; c < n_o; c = c + 1u) {
            var d = 0.0;
            var q = 0.0;
            for (var k = 0u; k < 8u; k = k + 1u) {
                var o = 0u;
                var wt = 1.0;
                if ((k & 1u) != 0u) { o = o + sx; wt = wt * t.x; } else { wt = wt * (1.0 - t.x); }
                if ((k & 2u) != 0u) { o = o + sy; wt = wt * t.y; } else { wt = wt * (1.0 - t.y); }
                if ((k & 4u) != 0u) { o = o + sz; wt = wt * t.z; } else { wt = wt * (1.0 - t.z); }
                let val = corner(c, base + o);
                d = d + wt * val;
                q = q + wt * val * val;
            }
            let lb = sqrt(max(q - var_t, 0.0)) - clamp_mm - 0.5 * P.h;
            if (P.exact != 0u) {
                if (lb <= P.r_c + P.margin) {
                    uncertain = true;
                    break;
                }
                // g = 1 where the bound proves d ≥ ε_d (as the CPU twin).
                if (lb + 0.5 * P.h >= P.eps) {
                    d = P.eps;
                } else {
                    d = min(candidate(c, v), P.eps);
                }
            } else if (lb <= P.r_c) {
                collides = 1u;
            }
            min_dist[c] = min(min_dist[c], d);
            let den = min(d, P.eps) - P.r_c;
            var g = P.g_max;
            if (den > 0.0) {
                g = min((P.eps - P.r_c) / den, P.g_max);
            }
            gsum = gsum + g;
        }
        if (uncertain) {
            collides = 2u;
            break;
        }
        sum_wg = sum_wg + w * gsum / f32(n_o);
    }
    let f_l = e.normal.w / e.weights.z;
    let f_d = sum_wg / e.weights.z;
    var out: Eval;
    out.min_dist = min_dist;
    out.cost = P.a1 * f_l + P.a2 * f_d;
    out.f_d = f_d;
    out.collides = collides;
    out.elements = n;
    evals[ei] = out;
}
