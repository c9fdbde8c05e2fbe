//! One 1-D pass of the exact Euclidean distance transform (D2) along one voxel axis of a
//! box of voxels: the Felzenszwalb–Huttenlocher lower envelope of parabolas, one
//! invocation per line, in place on `data`. CPU twin: `envelope_1d` in src/field/cpu.rs.

// Keep in sync with `EdtParams` in src/field/gpu.rs (48 bytes).
struct Params {
    nx: u32,
    ny: u32,
    nz: u32,
    // 0 = x, 1 = y, 2 = z
    axis: u32,
    // squared spacing along `axis` (mm² per voxel², or 1 for voxel units)
    w: f32,
    // number of lines in the box along `axis`
    lines: u32,
    // invocations per row of the 2-D dispatch grid
    row_width: u32,
    // 1: carry the features in `feat`; 0: distances only (`feat`, `sfe` unused)
    ft: u32,
    // the whole grid's dimensions (features are its linear voxel indices)
    gnx: u32,
    gny: u32,
    gnz: u32,
    // the order among equidistant features (`TieOrder::packed` in src/field/ties.rs):
    // bits 0-5 the voxel axis read for world x, y, z, bits 6-8 the flips of axes 0-2
    order: u32,
}

// Keep in sync with `EMPTY` in src/field/cpu.rs: "no feature on this line".
const EMPTY: f32 = 1.0e30;

@group(0) @binding(0) var<uniform> P: Params;
// squared distances, x fastest within the box
@group(0) @binding(1) var<storage, read_write> data: array<f32>;
// per line, `n` slots each: parabola roots, heights, and start abscissae
@group(0) @binding(2) var<storage, read_write> sv: array<u32>;
@group(0) @binding(3) var<storage, read_write> sf: array<f32>;
@group(0) @binding(4) var<storage, read_write> sz: array<f32>;
// features (linear voxel indices of the nearest sites) of `data`, and of the roots
@group(0) @binding(5) var<storage, read_write> feat: array<u32>;
@group(0) @binding(6) var<storage, read_write> sfe: array<u32>;

// Where the parabolas rooted at p < r (heights fp, fr) of w (q - x)^2 + f cross.
fn intersect(w: f32, p: u32, fp: f32, r: u32, fr: f32) -> f32 {
    let pf = f32(p);
    let rf = f32(r);
    return ((fr + w * rf * rf) - (fp + w * pf * pf)) / (2.0 * w * (rf - pf));
}

// The sort key of feature `f` (`TieOrder::key_of_index` in src/field/ties.rs).
fn key(f: u32) -> vec3<u32> {
    var ijk = array<u32, 3>(f % P.gnx, (f / P.gnx) % P.gny, f / (P.gnx * P.gny));
    let dims = array<u32, 3>(P.gnx, P.gny, P.gnz);
    for (var a = 0u; a < 3u; a++) {
        if ((P.order >> (6u + a)) & 1u) != 0u {
            ijk[a] = dims[a] - 1u - ijk[a];
        }
    }
    return vec3<u32>(ijk[P.order & 3u], ijk[(P.order >> 2u) & 3u], ijk[(P.order >> 4u) & 3u]);
}

// True when feature `a` comes before feature `b` (`TieOrder::before`).
fn before(a: u32, b: u32) -> bool {
    let ka = key(a);
    let kb = key(b);
    if ka.x != kb.x {
        return ka.x < kb.x;
    }
    if ka.y != kb.y {
        return ka.y < kb.y;
    }
    return ka.z < kb.z;
}

// The value at abscissa `qf` of the parabola at envelope slot `j` (as the distance is).
fn value_at(j: u32, qf: f32, w: f32) -> f32 {
    let d = qf - f32(sv[j]);
    return w * d * d + sf[j];
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let l = gid.x + gid.y * P.row_width;
    if l >= P.lines {
        return;
    }
    var n: u32;
    var base: u32;
    var stride: u32;
    if P.axis == 0u {
        // l = j + ny * k
        n = P.nx;
        stride = 1u;
        base = l * P.nx;
    } else if P.axis == 1u {
        // l = i + nx * k
        n = P.ny;
        stride = P.nx;
        base = (l % P.nx) + P.nx * P.ny * (l / P.nx);
    } else {
        // l = i + nx * j
        n = P.nz;
        stride = P.nx * P.ny;
        base = l;
    }
    let s0 = l * n;
    let w = P.w;

    // Lower envelope of the parabolas of the finite sites.
    var k = 0u;
    var any = false;
    for (var q = 0u; q < n; q++) {
        let fq = data[base + q * stride];
        if fq >= EMPTY {
            continue;
        }
        if !any {
            any = true;
            sv[s0] = q;
            sf[s0] = fq;
            sz[s0] = -EMPTY;
            if P.ft != 0u {
                sfe[s0] = feat[base + q * stride];
            }
            continue;
        }
        var s = intersect(w, sv[s0 + k], sf[s0 + k], q, fq);
        // k > 0 whenever this holds: sz[s0] = -EMPTY is below every intersection. With
        // features, a parabola the new one meets where it starts stays (it ties there).
        while s < sz[s0 + k] || (P.ft == 0u && s == sz[s0 + k]) {
            k -= 1u;
            s = intersect(w, sv[s0 + k], sf[s0 + k], q, fq);
        }
        k += 1u;
        sv[s0 + k] = q;
        sf[s0 + k] = fq;
        sz[s0 + k] = s;
        if P.ft != 0u {
            sfe[s0 + k] = feat[base + q * stride];
        }
    }
    if !any {
        // The line holds EMPTY everywhere already.
        return;
    }

    // Read the envelope off at every sample.
    let last = k;
    var j = 0u;
    for (var q = 0u; q < n; q++) {
        let qf = f32(q);
        while j < last && sz[s0 + j + 1u] < qf {
            j += 1u;
        }
        let d = qf - f32(sv[s0 + j]);
        data[base + q * stride] = w * d * d + sf[s0 + j];
        if P.ft != 0u {
            // Of the parabolas tied at q (the neighbours of j with its value), the
            // first feature in the order.
            let here = w * d * d + sf[s0 + j];
            var best = sfe[s0 + j];
            var t = j;
            while t < last && value_at(s0 + t + 1u, qf, w) == here {
                t += 1u;
                if before(sfe[s0 + t], best) {
                    best = sfe[s0 + t];
                }
            }
            t = j;
            while t > 0u && value_at(s0 + t - 1u, qf, w) == here {
                t -= 1u;
                if before(sfe[s0 + t], best) {
                    best = sfe[s0 + t];
                }
            }
            feat[base + q * stride] = best;
        }
    }
}
