//! Contiguous template storage and the distance kernels.
//!
//! Templates are rows of one `Vec<f32>`, each padded with zeros to a multiple of [`PAD`] values so the
//! kernels run on whole 16-value chunks with independent accumulators (auto-vectorised: 1 AVX-512, 2 AVX2
//! or 4 SSE registers per chunk, the same arithmetic order everywhere, hence the same results).
//!
//! Beside each template the store keeps its coarse coordinates: its projection onto an orthonormal
//! basis of `coarse_dims` principal directions, learned once from the first `train_templates` templates
//! (PCA through the eigenvectors of their centred Gram matrix, then re-orthonormalised). An orthogonal
//! projection never lengthens a vector, |P(a − b)| ≤ |a − b| for any orthonormal basis, so the coarse
//! distance is a lower bound of the exact one whatever data the basis was learned from; searches scan
//! the small coarse rows and compute exact distances only where the bound cannot rule a template out.
//! Results stay exact. Until the basis exists (fewer templates than `train_templates`) searches are
//! exhaustive, which is cheap at that size.
//!
//! Each template is kept a second time in bfloat16 (2 bytes a value), with the norm of its rounding
//! error. A template that the coarse bound cannot rule out is first ruled out, where it can be, from that
//! copy: |q − b| ≥ |q − b̃| − |b̃ − b|. Noisy templates (radar) spread their distances over every value, so
//! most candidates are given up only after much of a row; reading half the bytes for them is what
//! matters, and only the few that survive are read in f32 for their exact distance.

use rayon::prelude::*;

use super::search::f32_at_least;

/// Row padding (values); kernels work on chunks of this many values.
pub const PAD: usize = 16;
/// Templates per parallel work item.
const PARALLEL_CHUNK: usize = 1024;

#[derive(Clone, Debug, Default)]
pub(crate) struct TemplateStore {
    /// Values per template (0 until the first one is stored).
    pub dim: usize,
    pub stride: usize,
    /// Requested coarse dimensions (0: no coarse index).
    coarse_target: usize,
    /// Templates from which the basis is learned.
    train_templates: usize,
    /// Orthonormal basis, `coarse_dim × dim` row-major (empty until learned).
    basis: Vec<f32>,
    pub coarse_dim: usize,
    pub coarse_stride: usize,
    pub values: Vec<f32>,
    /// Coarse coordinates, column-major: `coarse[j][i]` is coordinate j of template i, so the scan
    /// vectorises over templates without horizontal sums.
    pub coarse: Vec<Vec<f32>>,
    pub norm_sq: Vec<f64>,
    /// Every template again in bfloat16 (the same rows and padding), for ruling templates out at half
    /// the bytes read.
    half: Vec<u16>,
    /// |b̃ − b| of each template's bfloat16 row (its rounding error), rounded up.
    half_error: Vec<f32>,
    /// Σ of all templates, for the sum of squared distances to all of them in O(dim).
    sum: Vec<f64>,
    sum_norm_sq: f64,
    len: usize,
}

impl TemplateStore {
    /// Fixes the template length; `coarse_dims` 0 means no coarse index.
    pub fn init(&mut self, dim: usize, coarse_dims: usize, train_templates: usize) {
        self.dim = dim;
        self.stride = dim.div_ceil(PAD) * PAD;
        self.coarse_target = if coarse_dims * 2 <= dim {
            coarse_dims.min(train_templates.saturating_sub(1))
        } else {
            0
        };
        self.train_templates = train_templates;
        self.sum = vec![0.0; dim];
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn has_coarse(&self) -> bool {
        self.coarse_dim > 0
    }

    pub fn row(&self, i: usize) -> &[f32] {
        &self.values[i * self.stride..i * self.stride + self.dim]
    }

    pub fn padded_row(&self, i: usize) -> &[f32] {
        &self.values[i * self.stride..(i + 1) * self.stride]
    }

    /// Writes `values` zero-padded to `stride` into `out` (resized).
    pub fn pad_into(&self, values: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(values);
        out.resize(self.stride, 0.0);
    }

    /// Coarse coordinates of `values` (length `dim`) into `out` (resized to `coarse_stride`).
    pub fn project_into(&self, values: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.resize(self.coarse_stride, 0.0);
        for (o, u) in out.iter_mut().zip(self.basis.chunks_exact(self.dim)) {
            *o = dot(values, u);
        }
    }

    /// Whether template `i`'s bfloat16 row proves |query − row i|² > `limit` (`query` padded to the
    /// stride): |q − b| ≥ |q − b̃| − |b̃ − b| over every prefix of the values, and `slack` covers the f32
    /// sums' rounding.
    pub fn half_exceeds(&self, i: usize, query: &[f32], limit: f32, slack: f64) -> bool {
        let threshold = ((limit as f64).sqrt() + self.half_error[i] as f64).powi(2) / (1.0 - slack);
        let row = &self.half[i * self.stride..(i + 1) * self.stride];
        exceeds_bf16(query, row, f32_at_least(threshold))
    }

    pub fn push(&mut self, values: &[f32]) {
        debug_assert_eq!(values.len(), self.dim);
        self.values.extend_from_slice(values);
        self.values.resize((self.len + 1) * self.stride, 0.0);
        let mut error_sq = 0.0f64;
        for &x in values {
            let h = to_bf16(x);
            error_sq += (from_bf16(h) as f64 - x as f64).powi(2);
            self.half.push(h);
        }
        self.half.resize((self.len + 1) * self.stride, 0);
        self.half_error.push(f32_at_least(error_sq.sqrt() * (1.0 + 1e-9)));
        let norm_sq: f64 = values.iter().map(|&v| (v as f64) * (v as f64)).sum();
        self.norm_sq.push(norm_sq);
        self.sum_norm_sq += norm_sq;
        for (s, &v) in self.sum.iter_mut().zip(values) {
            *s += v as f64;
        }
        self.len += 1;
        if self.has_coarse() {
            let mut coarse = Vec::with_capacity(self.coarse_stride);
            self.project_into(values, &mut coarse);
            for (column, &c) in self.coarse.iter_mut().zip(&coarse) {
                column.push(c);
            }
        } else if self.coarse_target > 0 && self.len == self.train_templates {
            self.learn_basis();
        }
    }

    /// PCA of the stored templates: the leading eigenvectors v_j of the centred Gram matrix G = X Xᵀ
    /// give the principal directions u_j = Xᵀ v_j / √λ_j; two Gram–Schmidt passes in f64 make them
    /// orthonormal to rounding. Then every stored template is projected.
    fn learn_basis(&mut self) {
        let (n, dim) = (self.len, self.dim);
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n as f64).collect();
        let centred: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                self.row(i)
                    .iter()
                    .zip(&mean)
                    .map(|(&v, m)| v as f64 - m)
                    .collect()
            })
            .collect();
        let gram = nalgebra::DMatrix::<f64>::from_fn(n, n, |i, j| {
            centred[i].iter().zip(&centred[j]).map(|(a, b)| a * b).sum()
        });
        let eigen = nalgebra::SymmetricEigen::new(gram);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| {
            eigen.eigenvalues[b]
                .total_cmp(&eigen.eigenvalues[a])
                .then(a.cmp(&b))
        });
        let largest = eigen.eigenvalues[order[0]].max(0.0);
        let mut basis: Vec<Vec<f64>> = Vec::with_capacity(self.coarse_target);
        for &k in &order {
            if basis.len() == self.coarse_target {
                break;
            }
            let lambda = eigen.eigenvalues[k];
            if !(lambda > 1e-12 * largest) {
                break;
            }
            let mut u = vec![0.0f64; dim];
            for (i, row) in centred.iter().enumerate() {
                let w = eigen.eigenvectors[(i, k)];
                u.iter_mut().zip(row).for_each(|(u, x)| *u += w * x);
            }
            for _ in 0..2 {
                for b in &basis {
                    let p: f64 = u.iter().zip(b).map(|(x, y)| x * y).sum();
                    u.iter_mut().zip(b).for_each(|(x, y)| *x -= p * y);
                }
            }
            let norm = u.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 1e-6 * lambda.sqrt() {
                u.iter_mut().for_each(|x| *x /= norm);
                basis.push(u);
            }
        }
        self.coarse_dim = basis.len();
        self.coarse_stride = self.coarse_dim.div_ceil(PAD) * PAD;
        self.basis = basis
            .iter()
            .flat_map(|u| u.iter().map(|&x| x as f32))
            .collect();
        self.coarse = vec![Vec::with_capacity(2 * n); self.coarse_dim];
        let mut coarse = Vec::with_capacity(self.coarse_stride);
        for i in 0..n {
            let row = self.values[i * self.stride..i * self.stride + dim].to_vec();
            self.project_into(&row, &mut coarse);
            for (column, &c) in self.coarse.iter_mut().zip(&coarse) {
                column.push(c);
            }
        }
    }

    /// Σ_i |q − b_i|² over all stored templates = n|q|² + Σ|b_i|² − 2 q·Σb_i (f64, clamped at 0).
    pub fn sum_sq_distances(&self, query: &[f32], query_norm_sq: f64) -> f64 {
        let dot: f64 = self
            .sum
            .iter()
            .zip(query)
            .map(|(&s, &q)| s * q as f64)
            .sum();
        (self.len as f64 * query_norm_sq + self.sum_norm_sq - 2.0 * dot).max(0.0)
    }

    /// `out[i] = |query − coarse row i|²` for every template (parallel in blocks when `len ≥ parallel_min`;
    /// each output sums its coordinates in the same order either way).
    pub fn coarse_sq_distances(
        &self,
        query_coarse: &[f32],
        out: &mut Vec<f32>,
        parallel_min: usize,
    ) {
        out.clear();
        out.resize(self.len, 0.0);
        let q = &query_coarse[..self.coarse_dim];
        if self.len >= parallel_min && rayon::current_num_threads() > 1 {
            out.par_chunks_mut(4 * PARALLEL_CHUNK)
                .enumerate()
                .for_each(|(c, chunk)| {
                    coarse_block(q, &self.coarse, c * 4 * PARALLEL_CHUNK, chunk)
                });
        } else {
            for (c, chunk) in out.chunks_mut(4 * PARALLEL_CHUNK).enumerate() {
                coarse_block(q, &self.coarse, c * 4 * PARALLEL_CHUNK, chunk)
            }
        }
    }

    /// `out[i] = |query − row i|²` for every template (`query` padded to `stride`).
    pub fn exact_sq_distances(&self, query: &[f32], out: &mut Vec<f32>, parallel_min: usize) {
        sq_distances(
            query,
            &self.values,
            self.stride,
            self.len,
            out,
            parallel_min,
        );
    }
}

/// Squared distances from `query` to each of the `n` rows of `rows` (row stride `stride`), in parallel
/// chunks when `n ≥ parallel_min`; each output depends on its row only, so the result is independent of
/// the thread count.
fn sq_distances(
    query: &[f32],
    rows: &[f32],
    stride: usize,
    n: usize,
    out: &mut Vec<f32>,
    parallel_min: usize,
) {
    out.clear();
    out.resize(n, 0.0);
    if n >= parallel_min && rayon::current_num_threads() > 1 {
        out.par_chunks_mut(PARALLEL_CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                let first = c * PARALLEL_CHUNK;
                sq_distances_serial(
                    query,
                    &rows[first * stride..(first + chunk.len()) * stride],
                    stride,
                    chunk,
                );
            });
    } else {
        sq_distances_serial(query, &rows[..n * stride], stride, out);
    }
}

/// Adds (q_j − coarse[j][first + k])² over j into `out[k]` (one block, L1-resident).
fn coarse_block(q: &[f32], coarse: &[Vec<f32>], first: usize, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            return unsafe { coarse_block_avx512(q, coarse, first, out) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { coarse_block_avx2(q, coarse, first, out) };
        }
    }
    coarse_block_inline(q, coarse, first, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn coarse_block_avx512(q: &[f32], coarse: &[Vec<f32>], first: usize, out: &mut [f32]) {
    coarse_block_inline(q, coarse, first, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn coarse_block_avx2(q: &[f32], coarse: &[Vec<f32>], first: usize, out: &mut [f32]) {
    coarse_block_inline(q, coarse, first, out)
}

#[inline(always)]
fn coarse_block_inline(q: &[f32], coarse: &[Vec<f32>], first: usize, out: &mut [f32]) {
    let len = out.len();
    for (&qj, column) in q.iter().zip(coarse) {
        for (o, &c) in out.iter_mut().zip(&column[first..first + len]) {
            let d = qj - c;
            *o += d * d;
        }
    }
}

fn sq_distances_serial(query: &[f32], rows: &[f32], stride: usize, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            return unsafe { sq_distances_avx512(query, rows, stride, out) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { sq_distances_avx2(query, rows, stride, out) };
        }
    }
    sq_distances_inline(query, rows, stride, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn sq_distances_avx512(query: &[f32], rows: &[f32], stride: usize, out: &mut [f32]) {
    sq_distances_inline(query, rows, stride, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sq_distances_avx2(query: &[f32], rows: &[f32], stride: usize, out: &mut [f32]) {
    sq_distances_inline(query, rows, stride, out)
}

#[inline(always)]
fn sq_distances_inline(query: &[f32], rows: &[f32], stride: usize, out: &mut [f32]) {
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(stride)) {
        *o = sq_dist_inline(query, row);
    }
}

/// The bfloat16 nearest to `x` (ties to even; `x` finite).
fn to_bf16(x: f32) -> u16 {
    let bits = x.to_bits();
    ((bits + 0x7FFF + ((bits >> 16) & 1)) >> 16) as u16
}

#[inline(always)]
fn from_bf16(h: u16) -> f32 {
    f32::from_bits((h as u32) << 16)
}

/// Whether Σ (q_j − b̃_j)² over some prefix of whole [`PAD`]-value chunks exceeds `threshold` (`q` and
/// the bfloat16 row `b` of equal length, a multiple of `PAD`). Squares only add, so the first prefix
/// that exceeds it settles it.
fn exceeds_bf16(q: &[f32], b: &[u16], threshold: f32) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            return unsafe { exceeds_bf16_avx512(q, b, threshold) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { exceeds_bf16_avx2(q, b, threshold) };
        }
    }
    exceeds_bf16_inline(q, b, threshold)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn exceeds_bf16_avx512(q: &[f32], b: &[u16], threshold: f32) -> bool {
    exceeds_bf16_inline(q, b, threshold)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn exceeds_bf16_avx2(q: &[f32], b: &[u16], threshold: f32) -> bool {
    exceeds_bf16_inline(q, b, threshold)
}

#[inline(always)]
fn exceeds_bf16_inline(q: &[f32], b: &[u16], threshold: f32) -> bool {
    let mut acc = [[0.0f32; PAD]; 2];
    let block = CHUNKS_PER_LOOK * PAD;
    for (gq, gb) in q.chunks(block).zip(b.chunks(block)) {
        for (k, (cq, cb)) in gq.chunks_exact(PAD).zip(gb.chunks_exact(PAD)).enumerate() {
            let acc = &mut acc[k & 1];
            for l in 0..PAD {
                let d = cq[l] - from_bf16(cb[l]);
                acc[l] += d * d;
            }
        }
        let mut lanes = [0.0f32; PAD];
        for l in 0..PAD {
            lanes[l] = acc[0][l] + acc[1][l];
        }
        if reduce(lanes) > threshold {
            return true;
        }
    }
    false
}

/// |a − b|² of two slices whose length is a multiple of [`PAD`].
pub fn sq_dist(a: &[f32], b: &[f32]) -> f32 {
    let mut out = [0.0f32];
    sq_distances_serial(a, b, a.len(), &mut out);
    out[0]
}

/// [`sq_dist`], given up as soon as the partial sum passes `limit`: `None` then, and the full distance
/// (bit for bit [`sq_dist`]'s) otherwise. Squares only add, and rounded addition never decreases, so a
/// partial sum above `limit` means the whole is too. Most templates a search visits lie beyond its radius
/// and are dropped after part of their values.
pub fn sq_dist_within(a: &[f32], b: &[f32], limit: f32) -> Option<f32> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            return unsafe { sq_dist_within_avx512(a, b, limit) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { sq_dist_within_avx2(a, b, limit) };
        }
    }
    sq_dist_within_inline(a, b, limit)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn sq_dist_within_avx512(a: &[f32], b: &[f32], limit: f32) -> Option<f32> {
    sq_dist_within_inline(a, b, limit)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sq_dist_within_avx2(a: &[f32], b: &[f32], limit: f32) -> Option<f32> {
    sq_dist_within_inline(a, b, limit)
}

/// Chunks between two looks at the partial sum in [`sq_dist_within`].
const CHUNKS_PER_LOOK: usize = 8;

#[inline(always)]
fn sq_dist_within_inline(a: &[f32], b: &[f32], limit: f32) -> Option<f32> {
    let mut acc = [[0.0f32; PAD]; 2];
    let lanes = |acc: &[[f32; PAD]; 2]| {
        let mut lanes = [0.0f32; PAD];
        for l in 0..PAD {
            lanes[l] = acc[0][l] + acc[1][l];
        }
        lanes
    };
    let block = CHUNKS_PER_LOOK * PAD;
    for (g, (ga, gb)) in a.chunks(block).zip(b.chunks(block)).enumerate() {
        for (k, (ca, cb)) in ga.chunks_exact(PAD).zip(gb.chunks_exact(PAD)).enumerate() {
            // The same accumulator as sq_dist_inline's for chunk g·CHUNKS_PER_LOOK + k (an even count).
            let acc = &mut acc[k & 1];
            for l in 0..PAD {
                let d = ca[l] - cb[l];
                acc[l] += d * d;
            }
        }
        if (g + 1) * block < a.len() && reduce(lanes(&acc)) > limit {
            return None;
        }
    }
    Some(reduce(lanes(&acc)))
}

/// Two 16-lane accumulators over alternate chunks, reduced pairwise in a fixed order.
#[inline(always)]
fn sq_dist_inline(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [[0.0f32; PAD]; 2];
    for (k, (ca, cb)) in a.chunks_exact(PAD).zip(b.chunks_exact(PAD)).enumerate() {
        let acc = &mut acc[k & 1];
        for l in 0..PAD {
            let d = ca[l] - cb[l];
            acc[l] += d * d;
        }
    }
    let mut lanes = [0.0f32; PAD];
    for l in 0..PAD {
        lanes[l] = acc[0][l] + acc[1][l];
    }
    reduce(lanes)
}

#[inline(always)]
fn reduce(mut lanes: [f32; PAD]) -> f32 {
    let mut width = PAD / 2;
    while width > 0 {
        for l in 0..width {
            lanes[l] += lanes[l + width];
        }
        width /= 2;
    }
    lanes[0]
}

/// a·b of two equally long slices of any length (16 independent lanes, fixed reduction order).
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; PAD];
    let chunks = a.len() / PAD;
    for (ca, cb) in a.chunks_exact(PAD).zip(b.chunks_exact(PAD)) {
        for l in 0..PAD {
            acc[l] += ca[l] * cb[l];
        }
    }
    for (l, (x, y)) in a[chunks * PAD..].iter().zip(&b[chunks * PAD..]).enumerate() {
        acc[l] += x * y;
    }
    reduce(acc)
}

/// Σ|a − b| of two equally long slices of any length.
#[inline]
pub fn abs_diff_sum(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; PAD];
    let chunks = a.len() / PAD;
    for (ca, cb) in a.chunks_exact(PAD).zip(b.chunks_exact(PAD)) {
        for l in 0..PAD {
            acc[l] += (ca[l] - cb[l]).abs();
        }
    }
    for (l, (x, y)) in a[chunks * PAD..].iter().zip(&b[chunks * PAD..]).enumerate() {
        acc[l] += (x - y).abs();
    }
    reduce(acc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_match_scalar_sums_and_coarse_distance_is_a_lower_bound() {
        let dim = 100;
        let make = |t: usize| -> Vec<f32> {
            (0..dim)
                .map(|i| {
                    (((i + 3 * t) * 7919) % 97) as f32 / 97.0 - 0.5
                        + (t as f32 * 0.3 + i as f32 * 0.05).sin()
                })
                .collect()
        };
        let mut store = TemplateStore::default();
        store.init(dim, 10, 20);
        for t in 0..30 {
            store.push(&make(t));
            assert_eq!(store.has_coarse(), t + 1 >= 20);
        }
        assert_eq!(
            (store.stride, store.coarse_dim, store.coarse_stride),
            (112, 10, 16)
        );
        // The learned basis is orthonormal.
        for j in 0..10 {
            for k in 0..10 {
                let d = dot(
                    &store.basis[j * dim..(j + 1) * dim],
                    &store.basis[k * dim..(k + 1) * dim],
                );
                assert!(
                    (d - if j == k { 1.0 } else { 0.0 }).abs() < 1e-5,
                    "u{j}·u{k} = {d}"
                );
            }
        }
        let a = make(100);
        let mut qa = Vec::new();
        store.pad_into(&a, &mut qa);
        let mut ca = Vec::new();
        store.project_into(&a, &mut ca);
        let (mut coarse, mut exact) = (Vec::new(), Vec::new());
        store.coarse_sq_distances(&ca, &mut coarse, usize::MAX);
        store.exact_sq_distances(&qa, &mut exact, usize::MAX);
        for i in 0..30 {
            let b = store.row(i);
            let want: f64 = a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum();
            assert!((exact[i] as f64 - want).abs() < 1e-4 * want);
            assert!(
                coarse[i] <= exact[i] && coarse[i] > 0.3 * exact[i],
                "bound {} of {}",
                coarse[i],
                exact[i]
            );
        }
        let b = store.row(0).to_vec();
        let l1: f64 = a.iter().zip(&b).map(|(x, y)| (x - y).abs() as f64).sum();
        assert!((abs_diff_sum(&a, &b) as f64 - l1).abs() < 1e-4);
        let norm: f64 = a.iter().map(|&x| (x as f64).powi(2)).sum();
        let total: f64 = exact.iter().map(|&d| d as f64).sum();
        assert!((store.sum_sq_distances(&a, norm) - total).abs() < 1e-4 * total);
    }

    #[test]
    fn the_bfloat16_rows_never_rule_out_a_template_within_the_limit_and_rule_out_far_ones() {
        // Noisy rows, as a radar's templates: shared structure under white noise.
        let dim = 768;
        let mut state = 12345u64;
        let mut noise = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.06
        };
        let mut make = |t: usize| -> Vec<f32> {
            (0..dim)
                .map(|i| ((t % 7) as f32 * 0.37 + i as f32 * 0.01).sin() * 0.03 + noise())
                .collect()
        };
        let mut store = TemplateStore::default();
        store.init(dim, 32, 400);
        for t in 0..1000 {
            store.push(&make(t));
        }
        let (mut ruled_out, mut far) = (0, 0);
        for q in 0..20 {
            let mut query = Vec::new();
            store.pad_into(&make(5000 + q), &mut query);
            let mut exact = Vec::new();
            store.exact_sq_distances(&query, &mut exact, usize::MAX);
            let nearest = exact.iter().copied().fold(f32::INFINITY, f32::min);
            for (i, &d) in exact.iter().enumerate() {
                assert!(!store.half_exceeds(i, &query, d, crate::local_view::BOUND_SLACK), "template {i} ruled out at its own distance {d}");
                if d > 1.2 * nearest {
                    far += 1;
                    ruled_out += store.half_exceeds(i, &query, nearest, crate::local_view::BOUND_SLACK) as usize;
                }
            }
        }
        assert!(far > 10_000 && ruled_out == far, "{ruled_out} of {far} far templates ruled out");
    }

    #[test]
    fn bfloat16_rounds_to_nearest_and_a_tie_to_even() {
        for x in [0.0f32, 1.0, -1.0, 0.1, 3.14159, -2.5e-3, 1e-30, 65504.0] {
            let y = from_bf16(to_bf16(x));
            assert!((y - x).abs() <= x.abs() / 256.0, "{x} → {y}");
        }
        assert_eq!(from_bf16(to_bf16(1.0 + 1.0 / 256.0)), 1.0, "a tie goes to even");
        assert_eq!(from_bf16(to_bf16(1.0 + 3.0 / 256.0)), 1.0 + 4.0 / 256.0, "a tie goes to even");
    }

    #[test]
    fn parallel_and_serial_scans_agree_bit_for_bit() {
        let dim = 64;
        let mut store = TemplateStore::default();
        store.init(dim, 0, 0);
        for t in 0..3000 {
            let row: Vec<f32> = (0..dim)
                .map(|i| ((t * 31 + i * 17) % 101) as f32 * 0.01)
                .collect();
            store.push(&row);
        }
        let q: Vec<f32> = (0..dim).map(|i| (i % 5) as f32 * 0.1).collect();
        let (mut serial, mut parallel) = (Vec::new(), Vec::new());
        store.exact_sq_distances(&q, &mut serial, usize::MAX);
        store.exact_sq_distances(&q, &mut parallel, 1);
        assert_eq!(serial, parallel);
    }
}
