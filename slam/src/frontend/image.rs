//! Small image operations shared by the front-ends: area-averaging resampling and Gaussian smoothing,
//! both separable, both planned once (weights precomputed) and run without allocating.

/// Resamples a 1-D signal of `input_len` values to `output_len` values by area averaging: output value j
/// is the mean of the input over the interval [j·L/M, (j+1)·L/M) (input samples are treated as unit-width
/// boxes, partially covered boxes weigh by their covered fraction). Conserves the mean.
#[derive(Clone, Debug)]
pub struct AreaResampler {
    input_len: usize,
    output_len: usize,
    /// Per output value: first input index and the weights from there on.
    taps: Vec<(usize, Vec<f32>)>,
}

impl AreaResampler {
    /// Plans the weights; both lengths must be ≥ 1 (checked by the callers' config validation).
    pub fn new(input_len: usize, output_len: usize) -> AreaResampler {
        let scale = input_len as f64 / output_len as f64;
        let taps = (0..output_len)
            .map(|j| {
                let lo = j as f64 * scale;
                let hi = (j + 1) as f64 * scale;
                let first = lo.floor() as usize;
                let last = ((hi.ceil() as usize).max(first + 1)).min(input_len);
                let weights = (first..last)
                    .map(|i| {
                        let overlap = (hi.min(i as f64 + 1.0) - lo.max(i as f64)).max(0.0);
                        (overlap / scale) as f32
                    })
                    .collect();
                (first, weights)
            })
            .collect();
        AreaResampler {
            input_len,
            output_len,
            taps,
        }
    }

    pub fn input_len(&self) -> usize {
        self.input_len
    }

    pub fn output_len(&self) -> usize {
        self.output_len
    }

    /// `output[j · output_stride] = Σ_i w_ji · input[i · input_stride]`.
    pub fn apply_strided(
        &self,
        input: &[f32],
        input_stride: usize,
        output: &mut [f32],
        output_stride: usize,
    ) {
        for (j, (first, weights)) in self.taps.iter().enumerate() {
            let mut acc = 0.0f32;
            for (k, w) in weights.iter().enumerate() {
                acc += w * input[(first + k) * input_stride];
            }
            output[j * output_stride] = acc;
        }
    }

    /// Contiguous version of [`AreaResampler::apply_strided`].
    pub fn apply(&self, input: &[f32], output: &mut [f32]) {
        self.apply_strided(input, 1, output, 1);
    }
}

/// A truncated (±3σ) Gaussian smoothing kernel; at the edges the kernel is cut and renormalised, so a
/// constant signal stays constant. σ = 0 means no smoothing.
#[derive(Clone, Debug)]
pub struct GaussianSmoother {
    kernel: Vec<f32>,
    half: usize,
}

impl GaussianSmoother {
    pub fn new(sigma_bins: f64) -> GaussianSmoother {
        // Below a thousandth of a bin the neighbours' weights are exp(−5e5) = 0: the identity (and σ² no
        // longer underflows into 0/0).
        if sigma_bins < 1e-3 {
            return GaussianSmoother {
                kernel: vec![1.0],
                half: 0,
            };
        }
        let half = (3.0 * sigma_bins).ceil() as usize;
        let kernel = (0..=2 * half)
            .map(|i| {
                let x = i as f64 - half as f64;
                (-0.5 * x * x / (sigma_bins * sigma_bins)).exp() as f32
            })
            .collect();
        GaussianSmoother { kernel, half }
    }

    /// Smooths `len` values read at `data[i · stride]`, writing them back; `scratch` holds `len` values.
    pub fn apply_strided(&self, data: &mut [f32], len: usize, stride: usize, scratch: &mut [f32]) {
        if self.half == 0 {
            return;
        }
        for i in 0..len {
            let lo = i.saturating_sub(self.half);
            let hi = (i + self.half + 1).min(len);
            let mut acc = 0.0f32;
            let mut norm = 0.0f32;
            for j in lo..hi {
                let w = self.kernel[j + self.half - i];
                acc += w * data[j * stride];
                norm += w;
            }
            scratch[i] = acc / norm;
        }
        for i in 0..len {
            data[i * stride] = scratch[i];
        }
    }

    /// Smooths a row-major `rows × cols` image held in `image[offset + r·row_stride + c]` along both axes.
    pub fn smooth_image(
        rows_smoother: &GaussianSmoother,
        cols_smoother: &GaussianSmoother,
        image: &mut [f32],
        rows: usize,
        cols: usize,
        row_stride: usize,
        scratch: &mut [f32],
    ) {
        for r in 0..rows {
            cols_smoother.apply_strided(&mut image[r * row_stride..], cols, 1, scratch);
        }
        for c in 0..cols {
            rows_smoother.apply_strided(&mut image[c..], rows, row_stride, scratch);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_resampling_averages_boxes_and_conserves_the_mean() {
        let r = AreaResampler::new(6, 3);
        let mut out = [0.0; 3];
        r.apply(&[1.0, 3.0, 5.0, 7.0, 9.0, 11.0], &mut out);
        assert_eq!(out, [2.0, 6.0, 10.0]);
        // 5 → 2: boxes of 2.5 inputs, the middle input split in half.
        let r = AreaResampler::new(5, 2);
        let mut out = [0.0; 2];
        r.apply(&[1.0, 1.0, 4.0, 2.0, 2.0], &mut out);
        assert!(
            (out[0] - 1.6).abs() < 1e-6 && (out[1] - 2.4).abs() < 1e-6,
            "{out:?}"
        );
        // Upsampling keeps values.
        let r = AreaResampler::new(2, 4);
        let mut out = [0.0; 4];
        r.apply(&[1.0, 3.0], &mut out);
        assert_eq!(out, [1.0, 1.0, 3.0, 3.0]);
    }

    #[test]
    fn gaussian_smoothing_keeps_constants_and_spreads_an_impulse() {
        let g = GaussianSmoother::new(1.0);
        let mut flat = vec![2.0f32; 9];
        let mut scratch = vec![0.0; 9];
        g.apply_strided(&mut flat, 9, 1, &mut scratch);
        assert!(flat.iter().all(|&v| (v - 2.0).abs() < 1e-6));
        let mut impulse = vec![0.0f32; 21];
        impulse[10] = 1.0;
        let mut scratch = vec![0.0; 21];
        g.apply_strided(&mut impulse, 21, 1, &mut scratch);
        let sum: f32 = impulse.iter().sum();
        let var: f32 = impulse
            .iter()
            .enumerate()
            .map(|(i, v)| v * (i as f32 - 10.0).powi(2))
            .sum::<f32>()
            / sum;
        assert!((sum - 1.0).abs() < 1e-5);
        // Variance of the truncated sampled Gaussian (±3σ) is within 3 % of σ² = 1.
        assert!((var - 1.0).abs() < 0.03, "variance {var}");
    }
}
