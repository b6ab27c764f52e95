//! The network's Gaussian kernels and their separable, wrap-around convolution over (x, y, θ).

/// A normalised 1-D Gaussian of `size` taps and `variance_cells2`; the 3-D kernel is its outer cube,
/// which is the normalised isotropic 3-D Gaussian of OpenRatSLAM's weight builder.
pub(super) fn gaussian_kernel(size: usize, variance_cells2: f64) -> Vec<f32> {
    let half = (size / 2) as f64;
    let taps: Vec<f64> =
        (0..size).map(|i| (-(i as f64 - half).powi(2) / (2.0 * variance_cells2)).exp()).collect();
    let total: f64 = taps.iter().sum();
    taps.iter().map(|t| (t / total) as f32).collect()
}

/// Convolves `src` (dims x, y, θ; x fastest) with the cube of the 1-D `kernel`, wrap-around on every
/// axis, into `out`; `scratch` (same size) holds the middle pass. The y and θ passes add whole rows /
/// layers scaled by each tap (contiguous, vectorisable), and rows and layers without activity are
/// skipped, so the cost follows the size of the packet rather than of the network. AVX2 where the
/// processor has it (wider vectors; separate multiplies and adds, so the same bits).
pub(super) fn separable_convolve(src: &[f32], out: &mut [f32], scratch: &mut [f32], kernel: &[f32], dims: [usize; 3]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (checked just above).
        unsafe { separable_convolve_avx2(src, out, scratch, kernel, dims) };
        return;
    }
    separable_convolve_portable(src, out, scratch, kernel, dims);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn separable_convolve_avx2(src: &[f32], out: &mut [f32], scratch: &mut [f32], kernel: &[f32], dims: [usize; 3]) {
    separable_convolve_portable(src, out, scratch, kernel, dims);
}

#[inline(always)]
fn separable_convolve_portable(
    src: &[f32],
    out: &mut [f32],
    scratch: &mut [f32],
    kernel: &[f32],
    dims: [usize; 3],
) {
    let [nx, ny, nt] = dims;
    let layer = nx * ny;
    let half = kernel.len() / 2;
    // Pass along x: src → out, row by row.
    out.fill(0.0);
    for (src_layer, out_layer) in src.chunks_exact(layer).zip(out.chunks_exact_mut(layer)) {
        if is_zero(src_layer) {
            continue;
        }
        for (row, out_row) in src_layer.chunks_exact(nx).zip(out_layer.chunks_exact_mut(nx)) {
            if is_zero(row) {
                continue;
            }
            for (i, &v) in row.iter().enumerate() {
                if v == 0.0 {
                    continue;
                }
                if i >= half && i - half + kernel.len() <= nx {
                    // Away from the row's ends the taps land in order without wrapping: no modulo.
                    for (o, &w) in out_row[i - half..i - half + kernel.len()].iter_mut().zip(kernel) {
                        *o += v * w;
                    }
                } else {
                    for (k, &w) in kernel.iter().enumerate() {
                        out_row[(i + k + nx - half) % nx] += v * w;
                    }
                }
            }
        }
    }
    // Pass along y: out → scratch, whole rows per tap.
    scratch.fill(0.0);
    for (in_layer, scratch_layer) in out.chunks_exact(layer).zip(scratch.chunks_exact_mut(layer)) {
        if is_zero(in_layer) {
            continue;
        }
        for (y, row) in in_layer.chunks_exact(nx).enumerate() {
            if is_zero(row) {
                continue;
            }
            for (k, &w) in kernel.iter().enumerate() {
                let target = (y + k + ny - half) % ny;
                axpy(&mut scratch_layer[target * nx..(target + 1) * nx], row, w);
            }
        }
    }
    // Pass along θ: scratch → out, whole layers per tap.
    out.fill(0.0);
    for t in 0..nt {
        let source = &scratch[t * layer..(t + 1) * layer];
        if is_zero(source) {
            continue;
        }
        for (k, &w) in kernel.iter().enumerate() {
            let target = (t + k + nt - half) % nt;
            axpy(&mut out[target * layer..(target + 1) * layer], source, w);
        }
    }
}

/// True when every value is 0 (either sign). Most of the network is zero, so these scans were half of a
/// step as an element-by-element early exit; the bits of a block of values are OR'd together (a loop the
/// compiler vectorises), stopping at the first block with a non-zero.
#[inline(always)]
pub(super) fn is_zero(values: &[f32]) -> bool {
    const BLOCK: usize = 8;
    let mut blocks = values.chunks_exact(BLOCK);
    for block in &mut blocks {
        // v == ±0 exactly when no bit but the sign is set (a NaN has exponent bits, so it is not zero).
        if block.iter().fold(0u32, |acc, v| acc | (v.to_bits() << 1)) != 0 {
            return false;
        }
    }
    blocks.remainder().iter().all(|&v| v == 0.0)
}

/// dst += w · src.
#[inline(always)]
fn axpy(dst: &mut [f32], src: &[f32], w: f32) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d += w * s;
    }
}
