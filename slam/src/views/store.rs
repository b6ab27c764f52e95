//! Contiguous template storage and the distance kernels.
//!
//! Templates are rows of one `Vec<f32>`, each padded with zeros to a multiple of [`PAD`] values so the
//! kernels run on whole 16-value chunks with independent accumulators (auto-vectorised: 1 AVX-512, 2 AVX2
//! or 4 SSE registers per chunk, the same arithmetic order everywhere, hence the same results).
//!
//! Beside each template the store keeps its coarse coordinates: the orthogonal projection onto
//! block-constant vectors (block sums / √block length). An orthogonal projection never lengthens a
//! vector, so the coarse distance is a lower bound of the exact one; searches scan the small coarse rows
//! and compute exact distances only where the bound cannot rule a template out. Results stay exact.

use rayon::prelude::*;

/// Row padding (values); kernels work on chunks of this many values.
pub const PAD: usize = 16;
/// Templates per parallel work item.
const PARALLEL_CHUNK: usize = 1024;

#[derive(Clone, Debug, Default)]
pub(crate) struct TemplateStore {
    /// Values per template (0 until the first one is stored).
    pub dim: usize,
    pub stride: usize,
    /// Values averaged into one coarse coordinate (0: no coarse index).
    block: usize,
    pub coarse_dim: usize,
    pub coarse_stride: usize,
    pub values: Vec<f32>,
    pub coarse: Vec<f32>,
    pub norm_sq: Vec<f64>,
    /// Σ of all templates, for the sum of squared distances to all of them in O(dim).
    sum: Vec<f64>,
    sum_norm_sq: f64,
    len: usize,
}

impl TemplateStore {
    /// Fixes the template length; `coarse_dims` 0 (or ≥ dim / 2) means no coarse index.
    pub fn init(&mut self, dim: usize, coarse_dims: usize) {
        self.dim = dim;
        self.stride = dim.div_ceil(PAD) * PAD;
        if coarse_dims > 0 && coarse_dims * 2 <= dim {
            self.block = dim.div_ceil(coarse_dims);
            self.coarse_dim = dim.div_ceil(self.block);
            self.coarse_stride = self.coarse_dim.div_ceil(PAD) * PAD;
        }
        self.sum = vec![0.0; dim];
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn has_coarse(&self) -> bool {
        self.block > 0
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
        for (j, chunk) in values
            .chunks(self.block.max(1))
            .enumerate()
            .take(self.coarse_dim)
        {
            let sum: f64 = chunk.iter().map(|&v| v as f64).sum();
            out[j] = (sum / (chunk.len() as f64).sqrt()) as f32;
        }
    }

    pub fn push(&mut self, values: &[f32]) {
        debug_assert_eq!(values.len(), self.dim);
        self.values.extend_from_slice(values);
        self.values.resize((self.len + 1) * self.stride, 0.0);
        if self.has_coarse() {
            let mut coarse = Vec::new();
            self.project_into(values, &mut coarse);
            self.coarse.extend_from_slice(&coarse);
        }
        let norm_sq: f64 = values.iter().map(|&v| (v as f64) * (v as f64)).sum();
        self.norm_sq.push(norm_sq);
        self.sum_norm_sq += norm_sq;
        for (s, &v) in self.sum.iter_mut().zip(values) {
            *s += v as f64;
        }
        self.len += 1;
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

    /// `out[i] = |query − coarse row i|²` for every template.
    pub fn coarse_sq_distances(
        &self,
        query_coarse: &[f32],
        out: &mut Vec<f32>,
        parallel_min: usize,
    ) {
        sq_distances(
            query_coarse,
            &self.coarse,
            self.coarse_stride,
            self.len,
            out,
            parallel_min,
        );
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

/// |a − b|² of two slices whose length is a multiple of [`PAD`].
pub fn sq_dist(a: &[f32], b: &[f32]) -> f32 {
    let mut out = [0.0f32];
    sq_distances_serial(a, b, a.len(), &mut out);
    out[0]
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
        let a: Vec<f32> = (0..dim)
            .map(|i| ((i * 7919) % 97) as f32 / 97.0 - 0.5)
            .collect();
        let b: Vec<f32> = (0..dim)
            .map(|i| ((i * 104729) % 89) as f32 / 89.0 - 0.5)
            .collect();
        let mut store = TemplateStore::default();
        store.init(dim, 10);
        assert_eq!((store.stride, store.coarse_dim), (112, 10));
        store.push(&b);
        let mut qa = Vec::new();
        store.pad_into(&a, &mut qa);
        let exact: f64 = a
            .iter()
            .zip(&b)
            .map(|(x, y)| ((x - y) as f64).powi(2))
            .sum();
        assert!((sq_dist(&qa, store.padded_row(0)) as f64 - exact).abs() < 1e-4);
        let mut ca = Vec::new();
        store.project_into(&a, &mut ca);
        let mut out = Vec::new();
        store.coarse_sq_distances(&ca, &mut out, usize::MAX);
        assert!((out[0] as f64) <= exact && out[0] > 0.0);
        let l1: f64 = a.iter().zip(&b).map(|(x, y)| (x - y).abs() as f64).sum();
        assert!((abs_diff_sum(&a, &b) as f64 - l1).abs() < 1e-4);
        let norm: f64 = a.iter().map(|&x| (x as f64).powi(2)).sum();
        assert!((store.sum_sq_distances(&a, norm) - exact).abs() < 1e-9);
    }

    #[test]
    fn parallel_and_serial_scans_agree_bit_for_bit() {
        let dim = 64;
        let mut store = TemplateStore::default();
        store.init(dim, 0);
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
