//! Exact 3-D Euclidean distance transform on the CPU (D2): the Felzenszwalb–Huttenlocher
//! lower envelope of parabolas, one 1-D pass per voxel axis, with anisotropic spacing,
//! parallel over lines with rayon. This is the CPU twin of `shaders/edt_axis.wgsl`.
//!
//! Distances are measured along the voxel axes with the grid's spacings (the lengths of
//! the affine's columns), so a rotated affine gives the same result as an axis-aligned
//! one with the same spacings.
//!
//! Passes: one task per z-slice runs the x pass (contiguous rows) and then the y pass
//! (columns gathered into a per-task scratch line); one task per y-row then runs the z
//! pass on the `nx × nz` block of that row, gathered into scratch so each 1-D transform
//! reads contiguous memory.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::volume::Grid;

use super::{TieOrder, FAR};

/// Internal "no feature on this line yet" value (keep in sync with `EMPTY` in
/// `shaders/edt_axis.wgsl`). Sites at or above it are skipped by the envelope.
pub(crate) const EMPTY: f32 = 1.0e30;

/// Squared distance reported where a class has no feature at all (`FAR²`).
pub const FAR_SQ: f32 = FAR * FAR;

/// Scratch space for the 1-D transforms of lines of up to `n` samples (one per task).
#[derive(Default)]
struct Scratch {
    v: Vec<u32>,
    z: Vec<f32>,
    fv: Vec<f32>,
    /// Features (sites' linear voxel indices) of the envelope's parabolas.
    fe: Vec<u32>,
}

impl Scratch {
    fn ensure(&mut self, n: usize) {
        if self.v.len() < n {
            self.v.resize(n, 0);
            self.z.resize(n, 0.0);
            self.fv.resize(n, 0.0);
            self.fe.resize(n, 0);
        }
    }

    /// Transforms `line` in place (see [`envelope_1d`]).
    #[inline]
    fn run(&mut self, w: f32, line: &mut [f32]) {
        envelope_1d::<false>(
            w,
            line,
            &mut [],
            &mut self.v,
            &mut self.z,
            &mut self.fv,
            &mut [],
            None,
        );
    }

    /// Transforms `line` and carries its features `feat` along, ties going to the first
    /// feature in `order` (see [`envelope_1d`]).
    #[inline]
    fn run_ft(&mut self, w: f32, line: &mut [f32], feat: &mut [u32], order: &TieOrder) {
        envelope_1d::<true>(
            w,
            line,
            feat,
            &mut self.v,
            &mut self.z,
            &mut self.fv,
            &mut self.fe,
            Some(order),
        );
    }
}

/// Intersection abscissa of the parabolas rooted at `p < r` with heights `fp`, `fr`,
/// for `w (q − x)² + f`. Same expression as `intersect` in `edt_axis.wgsl`.
#[inline(always)]
fn intersect(w: f32, p: u32, fp: f32, r: u32, fr: f32) -> f32 {
    let pf = p as f32;
    let rf = r as f32;
    ((fr + w * rf * rf) - (fp + w * pf * pf)) / (2.0 * w * (rf - pf))
}

/// One 1-D transform in place: `f[q] ← min_p w (q − p)² + f[p]` over the sites with
/// `f[p] < EMPTY`; a line without sites stays `EMPTY`. `v`, `z` and `fv` hold at least
/// `f.len()` values: the roots and heights of the envelope's parabolas and `z[k]`, where
/// parabola k starts to win. Mirrors `main` in `shaders/edt_axis.wgsl`.
///
/// With `FT`, `feat[q]` holds the feature (nearest site's linear voxel index) of sample
/// q and is carried along: the output feature of q is the input feature of the root of
/// the parabola that wins at q (`fe` holds the roots' features). Where several
/// parabolas take the same value at q (equidistant features), the feature is the first
/// of theirs in `order` ([`TieOrder`]: by world position, not by the storage order), so
/// that, pass after pass, every voxel gets the first of all its nearest features. For
/// that the envelope keeps a parabola that meets two others in one point (it wins only
/// there; without features it is dropped), and the readout compares the values of the
/// neighbouring parabolas at q with the same arithmetic as the distance. The distances
/// are those without features. Mirrors `main` in `shaders/edt_axis.wgsl`.
#[inline]
#[allow(clippy::too_many_arguments)]
fn envelope_1d<const FT: bool>(
    w: f32,
    f: &mut [f32],
    feat: &mut [u32],
    v: &mut [u32],
    z: &mut [f32],
    fv: &mut [f32],
    fe: &mut [u32],
    order: Option<&TieOrder>,
) {
    let n = f.len();
    let (v, z, fv) = (&mut v[..n], &mut z[..n], &mut fv[..n]);
    // Build the lower envelope of the parabolas of the finite sites.
    let mut k: usize = 0;
    let mut any = false;
    for (q, &fq) in f.iter().enumerate() {
        if fq >= EMPTY {
            continue;
        }
        let qq = q as u32;
        if !any {
            any = true;
            v[0] = qq;
            fv[0] = fq;
            z[0] = -EMPTY;
            if FT {
                fe[0] = feat[q];
            }
            continue;
        }
        let mut s = intersect(w, v[k], fv[k], qq, fq);
        // With features, a parabola that the new one meets where it starts (s = z[k])
        // stays: it ties at that point.
        while s < z[k] || (!FT && s == z[k]) {
            // k > 0 here: z[0] = -EMPTY is below every intersection of finite sites.
            k -= 1;
            s = intersect(w, v[k], fv[k], qq, fq);
        }
        k += 1;
        v[k] = qq;
        fv[k] = fq;
        z[k] = s;
        if FT {
            fe[k] = feat[q];
        }
    }
    if !any {
        return;
    }
    // Read the envelope off at every sample.
    let last = k;
    let mut k = 0usize;
    for (q, o) in f.iter_mut().enumerate() {
        let qf = q as f32;
        while k < last && z[k + 1] < qf {
            k += 1;
        }
        let d = qf - v[k] as f32;
        *o = w * d * d + fv[k];
        if FT {
            let order = order.expect("an order for the features");
            let at = |j: usize| {
                let d = qf - v[j] as f32;
                w * d * d + fv[j]
            };
            let here = *o;
            let mut best = fe[k];
            // The parabolas tied with k at q are its neighbours on the envelope.
            let mut j = k;
            while j < last && at(j + 1) == here {
                j += 1;
                if order.before(fe[j], best) {
                    best = fe[j];
                }
            }
            let mut j = k;
            while j > 0 && at(j - 1) == here {
                j -= 1;
                if order.before(fe[j], best) {
                    best = fe[j];
                }
            }
            feat[q] = best;
        }
    }
}

/// One 1-D squared-distance transform in place (the row pass of the EDT, public for
/// the kernel benchmark): `f[q] ← min_p w (q − p)² + f[p]` over the sites with
/// `f[p] < EMPTY`. The scratch vectors grow to `f.len()` as needed.
pub fn envelope_row(w: f32, f: &mut [f32], v: &mut Vec<u32>, z: &mut Vec<f32>, fv: &mut Vec<f32>) {
    let n = f.len();
    if v.len() < n {
        v.resize(n, 0);
        z.resize(n, 0.0);
        fv.resize(n, 0.0);
    }
    envelope_1d::<false>(w, f, &mut [], v, z, fv, &mut [], None);
}

/// The first pass on a row of the binary mask: squared distance `w d²` to the nearest
/// feature along the row (two sweeps; the same value the envelope gives for heights 0).
#[inline]
fn binary_row(w: f32, mask: &[bool], out: &mut [f32]) {
    let n = mask.len();
    // Forward sweep: distance to the nearest feature at or before q.
    let mut last: Option<usize> = None;
    for q in 0..n {
        if mask[q] {
            last = Some(q);
        }
        out[q] = match last {
            Some(p) => {
                let d = (q - p) as f32;
                w * d * d
            }
            None => EMPTY,
        };
    }
    // Backward sweep: a feature after q may be nearer.
    let mut next: Option<usize> = None;
    for q in (0..n).rev() {
        if mask[q] {
            next = Some(q);
        }
        if let Some(p) = next {
            let d = (p - q) as f32;
            let x = w * d * d;
            if x < out[q] {
                out[q] = x;
            }
        }
    }
}

/// Stride between the lines of a transposed block: odd, so that a power-of-two line
/// length does not map every column write onto the same few cache sets.
#[inline]
fn block_stride(n: usize) -> usize {
    n | 1
}

/// Transforms each line of length `n` stored at stride `block_stride(n)` in `block`
/// (`live[l]` false: line l is all `EMPTY` and is skipped).
#[inline]
fn run_lines(s: &mut Scratch, w: f32, block: &mut [f32], n: usize, live: &[bool]) {
    for (line, &l) in block.chunks_mut(block_stride(n)).zip(live) {
        if l {
            s.run(w, &mut line[..n]);
        }
    }
}

pub(crate) fn check(mask_len: usize, dims: [usize; 3], spacing: [f64; 3]) -> Result<()> {
    if dims.contains(&0) {
        return Err(Error::Input(format!(
            "EDT: grid has a zero dimension: {dims:?}"
        )));
    }
    let n = dims[0]
        .checked_mul(dims[1])
        .and_then(|v| v.checked_mul(dims[2]))
        .ok_or_else(|| Error::Input(format!("EDT: grid {dims:?} is too large")))?;
    if n != mask_len {
        return Err(Error::Input(format!(
            "EDT: mask has {mask_len} voxels but the grid {dims:?} has {n}"
        )));
    }
    if dims.iter().any(|&d| d > u32::MAX as usize / 2) {
        return Err(Error::Input(format!(
            "EDT: grid {dims:?} is too long along an axis"
        )));
    }
    if spacing.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(Error::Input(format!(
            "EDT: voxel spacing must be positive and finite, got {spacing:?}"
        )));
    }
    Ok(())
}

/// Per-axis weights `w_a = spacing_a²` (f32), as the GPU path uses them.
pub(crate) fn weights(spacing: [f64; 3]) -> [f32; 3] {
    [
        (spacing[0] * spacing[0]) as f32,
        (spacing[1] * spacing[1]) as f32,
        (spacing[2] * spacing[2]) as f32,
    ]
}

/// What the last pass writes: the squared distance, or its square root (mm).
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Finish {
    /// Squared distance; `EMPTY` where there is no feature.
    SquaredRaw,
    /// Distance; [`FAR`] where there is no feature.
    Sqrt,
}

#[inline(always)]
fn finish(x: f32, how: Finish) -> f32 {
    match how {
        Finish::SquaredRaw => x,
        Finish::Sqrt => {
            if x >= EMPTY {
                FAR
            } else {
                x.sqrt()
            }
        }
    }
}

/// Squared EDT with `EMPTY` where there is no feature (internal; shared with derived fields).
pub(crate) fn edt_squared_raw(
    mask: &[bool],
    dims: [usize; 3],
    spacing: [f64; 3],
) -> Result<Vec<f32>> {
    edt_with(mask, dims, spacing, Finish::SquaredRaw)
}

/// The three passes. x and y run in one task per z-slice: binary rows, then the slice
/// transposed into a block of y lines. z runs in one task per y-row (`z_pass`).
pub(crate) fn edt_with(
    mask: &[bool],
    dims: [usize; 3],
    spacing: [f64; 3],
    how: Finish,
) -> Result<Vec<f32>> {
    check(mask.len(), dims, spacing)?;
    let [nx, ny, nz] = dims;
    let w = weights(spacing);
    // Every value is written by the x pass; zeroed memory is the cheapest to get.
    let mut data = vec![0f32; mask.len()];
    let last_xy = if nz == 1 { how } else { Finish::SquaredRaw };
    data.par_chunks_mut(nx * ny)
        .zip(mask.par_chunks(nx * ny))
        .for_each_init(
            || (Scratch::default(), Vec::<f32>::new(), Vec::<bool>::new()),
            |(s, block, live), (slice, mslice)| {
                s.ensure(ny);
                for (row, mrow) in slice.chunks_mut(nx).zip(mslice.chunks(nx)) {
                    binary_row(w[0], mrow, row);
                }
                if ny > 1 {
                    let st = block_stride(ny);
                    block.resize(nx * st, 0.0);
                    live.clear();
                    live.resize(nx, false);
                    for (j, row) in slice.chunks(nx).enumerate() {
                        for (i, &x) in row.iter().enumerate() {
                            block[i * st + j] = x;
                            live[i] |= x < EMPTY;
                        }
                    }
                    run_lines(s, w[1], block, ny, live);
                    for (j, row) in slice.chunks_mut(nx).enumerate() {
                        for (i, x) in row.iter_mut().enumerate() {
                            *x = finish(block[i * st + j], last_xy);
                        }
                    }
                } else if last_xy != Finish::SquaredRaw {
                    slice.iter_mut().for_each(|x| *x = finish(*x, last_xy));
                }
            },
        );
    if nz > 1 {
        z_pass(&mut data, dims, w[2], how);
    }
    Ok(data)
}

/// The z pass: one task per y-row j gathers the `nz` rows `(·, j, k)` into a block
/// `[i][k]`, transforms each i line, and writes the rows back through `how`.
fn z_pass(data: &mut [f32], dims: [usize; 3], w: f32, how: Finish) {
    let [nx, ny, nz] = dims;
    let mut groups: Vec<Vec<&mut [f32]>> = (0..ny).map(|_| Vec::with_capacity(nz)).collect();
    for (r, row) in data.chunks_mut(nx).enumerate() {
        groups[r % ny].push(row);
    }
    groups.into_par_iter().for_each_init(
        || (Scratch::default(), Vec::<f32>::new(), Vec::<bool>::new()),
        |(s, block, live), mut rows| {
            s.ensure(nz);
            let st = block_stride(nz);
            block.resize(nx * st, 0.0);
            live.clear();
            live.resize(nx, false);
            for (k, row) in rows.iter().enumerate() {
                for (i, &x) in row.iter().enumerate() {
                    block[i * st + k] = x;
                    live[i] |= x < EMPTY;
                }
            }
            run_lines(s, w, block, nz, live);
            for (k, row) in rows.iter_mut().enumerate() {
                for (i, x) in row.iter_mut().enumerate() {
                    *x = finish(block[i * st + k], how);
                }
            }
        },
    );
}

/// "No feature": the class has no voxel at all (keep in sync with `NO_FEATURE` in
/// `shaders/edt_axis.wgsl`).
pub const NO_FEATURE: u32 = u32::MAX;

/// [`binary_row`] that also writes each sample's feature: `base + p` for the nearest
/// site p of the row (of two equidistant ones the first in `order`, as the envelope),
/// [`NO_FEATURE`] for none.
#[inline]
fn binary_row_ft(
    w: f32,
    mask: &[bool],
    out: &mut [f32],
    feat: &mut [u32],
    base: u32,
    order: &TieOrder,
) {
    binary_row(w, mask, out);
    let n = mask.len();
    let mut last: Option<usize> = None;
    for q in 0..n {
        if mask[q] {
            last = Some(q);
        }
        feat[q] = last.map_or(NO_FEATURE, |p| base + p as u32);
    }
    let mut next: Option<usize> = None;
    for q in (0..n).rev() {
        if mask[q] {
            next = Some(q);
        }
        if let Some(p) = next {
            // The backward sweep wins when strictly nearer (as in `binary_row`), or as
            // near and first in the order.
            let f = base + p as u32;
            match forward_distance(q, feat[q], base) {
                Some(back) if p - q > back => {}
                Some(back) if p - q == back && !order.before(f, feat[q]) => {}
                _ => feat[q] = f,
            }
        }
    }
}

/// The distance (voxels) from sample q back to its forward feature `f`, if it has one.
#[inline(always)]
fn forward_distance(q: usize, f: u32, base: u32) -> Option<usize> {
    (f != NO_FEATURE).then(|| q - (f - base) as usize)
}

/// Exact EDT with feature transform (D2): per voxel the distance (mm) to the nearest
/// voxel centre where `mask` is true ([`FAR`] where there is none) and that voxel
/// centre's linear index ([`NO_FEATURE`] where there is none); of equidistant ones, the
/// first in [`TieOrder`] (by world position). The distances are those of [`edt`]; the
/// features are carried through the same three passes.
pub fn edt_ft(mask: &[bool], grid: &Grid) -> Result<(Vec<f32>, Vec<u32>)> {
    let sp = grid.spacing();
    let dims = grid.dims;
    let spacing = [sp.x, sp.y, sp.z];
    check(mask.len(), dims, spacing)?;
    if mask.len() > NO_FEATURE as usize {
        return Err(Error::Input(format!(
            "EDT: grid {dims:?} has too many voxels for u32 features"
        )));
    }
    let [nx, ny, nz] = dims;
    let w = weights(spacing);
    let order = TieOrder::of(grid);
    let order = &order;
    let mut data = vec![0f32; mask.len()];
    let mut feat = vec![NO_FEATURE; mask.len()];
    let how = Finish::Sqrt;
    let last_xy = if nz == 1 { how } else { Finish::SquaredRaw };
    data.par_chunks_mut(nx * ny)
        .zip(feat.par_chunks_mut(nx * ny))
        .zip(mask.par_chunks(nx * ny))
        .enumerate()
        .for_each_init(
            || {
                (
                    Scratch::default(),
                    Vec::<f32>::new(),
                    Vec::<u32>::new(),
                    Vec::<bool>::new(),
                )
            },
            |(s, block, fblock, live), (k, ((slice, fslice), mslice))| {
                for (j, ((row, frow), mrow)) in slice
                    .chunks_mut(nx)
                    .zip(fslice.chunks_mut(nx))
                    .zip(mslice.chunks(nx))
                    .enumerate()
                {
                    binary_row_ft(w[0], mrow, row, frow, (nx * (j + ny * k)) as u32, order);
                }
                if ny > 1 {
                    let mut rows: Vec<(&mut [f32], &mut [u32])> =
                        slice.chunks_mut(nx).zip(fslice.chunks_mut(nx)).collect();
                    columns_ft(&mut rows, w[1], last_xy, s, block, fblock, live, order);
                } else if last_xy != Finish::SquaredRaw {
                    slice.iter_mut().for_each(|x| *x = finish(*x, last_xy));
                }
            },
        );
    if nz > 1 {
        z_pass_ft(&mut data, &mut feat, dims, w[2], how, order);
    }
    Ok((data, feat))
}

/// [`z_pass`] carrying the features.
fn z_pass_ft(
    data: &mut [f32],
    feat: &mut [u32],
    dims: [usize; 3],
    w: f32,
    how: Finish,
    order: &TieOrder,
) {
    let [nx, ny, nz] = dims;
    let mut groups: Vec<Vec<(&mut [f32], &mut [u32])>> =
        (0..ny).map(|_| Vec::with_capacity(nz)).collect();
    for (r, row) in data.chunks_mut(nx).zip(feat.chunks_mut(nx)).enumerate() {
        groups[r % ny].push(row);
    }
    groups.into_par_iter().for_each_init(
        || {
            (
                Scratch::default(),
                Vec::<f32>::new(),
                Vec::<u32>::new(),
                Vec::<bool>::new(),
            )
        },
        |(s, block, fblock, live), mut rows| {
            columns_ft(&mut rows, w, how, s, block, fblock, live, order);
        },
    );
}

/// One feature-carrying pass across `rows` (rows of equal length, the line direction
/// running from row to row): the rows are transposed into `block` and `fblock`, each
/// line that holds a site is transformed with weight `w` (ties by `order`), and the
/// results are written back with `how` applied.
#[allow(clippy::too_many_arguments)]
fn columns_ft(
    rows: &mut [(&mut [f32], &mut [u32])],
    w: f32,
    how: Finish,
    s: &mut Scratch,
    block: &mut Vec<f32>,
    fblock: &mut Vec<u32>,
    live: &mut Vec<bool>,
    order: &TieOrder,
) {
    let n = rows.len();
    let Some(nx) = rows.first().map(|r| r.0.len()) else {
        return;
    };
    s.ensure(n);
    let st = block_stride(n);
    block.resize(nx * st, 0.0);
    fblock.resize(nx * st, 0);
    live.clear();
    live.resize(nx, false);
    for (k, (row, frow)) in rows.iter().enumerate() {
        for (i, (&x, &f)) in row.iter().zip(frow.iter()).enumerate() {
            block[i * st + k] = x;
            fblock[i * st + k] = f;
            live[i] |= x < EMPTY;
        }
    }
    for ((line, fline), &l) in block
        .chunks_mut(st)
        .zip(fblock.chunks_mut(st))
        .zip(live.iter())
    {
        if l {
            s.run_ft(w, &mut line[..n], &mut fline[..n], order);
        }
    }
    for (k, (row, frow)) in rows.iter_mut().enumerate() {
        for (i, (x, f)) in row.iter_mut().zip(frow.iter_mut()).enumerate() {
            *x = finish(block[i * st + k], how);
            *f = fblock[i * st + k];
        }
    }
}

/// Squared distance (mm²) from every voxel centre to the nearest feature voxel centre,
/// with per-axis voxel `spacing` (mm). [`FAR_SQ`] everywhere when `mask` has no feature.
///
/// `mask` uses the layout of [`Grid::index`] (x fastest) and must hold
/// `dims[0]·dims[1]·dims[2]` values; an error otherwise.
pub fn edt_squared(mask: &[bool], dims: [usize; 3], spacing: [f64; 3]) -> Result<Vec<f32>> {
    let mut d = edt_squared_raw(mask, dims, spacing)?;
    d.par_iter_mut().for_each(|x| {
        if *x >= EMPTY {
            *x = FAR_SQ;
        }
    });
    Ok(d)
}

/// Squared distance in voxel units (unit spacing): exact integers (as f32) up to 2²⁴.
pub fn edt_squared_voxels(mask: &[bool], dims: [usize; 3]) -> Result<Vec<f32>> {
    edt_squared(mask, dims, [1.0; 3])
}

/// Distance (mm) from every voxel centre of `grid` to the nearest voxel centre where
/// `mask` is true; [`FAR`] everywhere when there is none.
pub fn edt(mask: &[bool], grid: &Grid) -> Result<Vec<f32>> {
    let sp = grid.spacing();
    edt_with(mask, grid.dims, [sp.x, sp.y, sp.z], Finish::Sqrt)
}

/// Square root of every value, `EMPTY` → [`FAR`].
pub(crate) fn sqrt_in_place(d: &mut [f32]) {
    d.par_iter_mut().for_each(|x| {
        *x = if *x >= EMPTY { FAR } else { x.sqrt() };
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_dimensional_envelope_matches_brute_force() {
        let f = [EMPTY, 4.0, EMPTY, EMPTY, 0.0, 9.0, EMPTY, 1.0];
        let n = f.len();
        let mut s = Scratch::default();
        s.ensure(n);
        let mut line = f;
        s.run(2.0, &mut line);
        for (q, &got) in line.iter().enumerate() {
            let want = (0..n)
                .filter(|&p| f[p] < EMPTY)
                .map(|p| 2.0 * ((q as f32 - p as f32).powi(2)) + f[p])
                .fold(f32::INFINITY, f32::min);
            assert_eq!(got, want, "q = {q}");
        }
    }

    #[test]
    fn binary_row_equals_envelope_of_zero_heights() {
        let mask = [false, true, false, false, false, true, false, false, false];
        let mut a = [0f32; 9];
        binary_row(1.7, &mask, &mut a);
        let mut b: Vec<f32> = mask.iter().map(|&m| if m { 0.0 } else { EMPTY }).collect();
        let mut s = Scratch::default();
        s.ensure(9);
        s.run(1.7, &mut b);
        assert_eq!(a.to_vec(), b);
        let mut e = [0f32; 4];
        binary_row(1.0, &[false; 4], &mut e);
        assert!(e.iter().all(|&x| x == EMPTY));
    }
}
