//! The matchers' settings and the distances they compare templates by (BatSLAM's Euclidean distance,
//! Takeuchi et al.'s E, OpenRatSLAM's mean absolute difference), and the spread of candidates' positions.

use super::*;

/// How templates are compared and when a new view is stored (TOML/JSON: `kind = "..."`).
/// Tags as in [`crate::frontend::FrontEndConfig`]: `kind = "euclidean"` (`"Euclidean"` is read too).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MatcherConfig {
    /// BatSLAM eq. 12–13. `distance` is the Euclidean distance. With one template stored τ = a_t·d_1, so
    /// the second view matches only if it is identical to the first; in general a view matches when it
    /// is markedly closer (factor a_t) to its nearest template than the RMS distance to all of them.
    #[serde(alias = "Euclidean")]
    Euclidean {
        /// Scale a_t of the adaptive threshold τ = a_t · RMS of all distances (BatSLAM: 0.5). Unset: the
        /// front-end's own ([`crate::frontend::FrontEndConfig::default_adaptive_threshold`]; BatSLAM's 0.5
        /// where no front-end is known).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        adaptive_threshold: Option<f64>,
    },
    /// Takeuchi et al. `distance` is E_ij (dimensionless; 0 for identical templates, ≈ 2 for unrelated
    /// ones of equal energy).
    #[serde(alias = "Takeuchi")]
    Takeuchi {
        /// Tolerance ε: templates with E ≤ E_min + ε are candidates (the seed's value reads ".05").
        #[serde(default = "default_epsilon")]
        epsilon: f64,
        /// Largest accepted variance of the candidates' stored positions, Σ|x − x̄|²/K (m²).
        #[serde(default = "default_variance_limit_m2")]
        variance_limit_m2: f64,
        /// Largest E_min that can match at all (above it the place is new).
        #[serde(default = "default_max_distance")]
        max_distance: f64,
        /// Sensitivity weight w_t = k·(t + 1), t the column within a row, applied by the matcher; 0 = off
        /// (the RawWaveform front-end applies w_t itself).
        #[serde(default)]
        k_per_sample: f64,
        /// Values per template row for `k_per_sample` (0: the whole template is one row).
        #[serde(default)]
        row_length: usize,
    },
    /// OpenRatSLAM. `distance` = √D · min over shifts s ∈ [−max_shift, max_shift] of the mean |a_t − b_{t+s}|
    /// over the overlapping columns of every row (D = values per template): for unit-energy templates
    /// this is the mean absolute difference in units of the per-value RMS, so one threshold suits any
    /// template size.
    MeanAbsoluteDifference {
        /// A match when the distance is ≤ this (OpenRatSLAM's vt_match_threshold, in the units above).
        #[serde(default = "default_mad_threshold")]
        threshold: f64,
        /// Largest column shift tried, both ways (OpenRatSLAM's vt_shift_match).
        #[serde(default = "default_max_shift")]
        max_shift: usize,
        /// Values per template row (the shift moves columns within rows; 0: the whole template is one row).
        /// Set it to `FrontEnd::template_shape().1`.
        #[serde(default)]
        row_length: usize,
    },
}

/// BatSLAM's a_t, for templates of no known front-end.
pub const BATSLAM_ADAPTIVE_THRESHOLD: f64 = 0.5;
pub(super) fn default_epsilon() -> f64 {
    0.05
}
pub(super) fn default_variance_limit_m2() -> f64 {
    0.3
}
pub(super) fn default_max_distance() -> f64 {
    0.5
}
pub(super) fn default_mad_threshold() -> f64 {
    0.25
}
pub(super) fn default_max_shift() -> usize {
    2
}

impl Default for MatcherConfig {
    fn default() -> Self {
        MatcherConfig::Euclidean { adaptive_threshold: None }
    }
}


/// Takeuchi et al. E_ij = |a − b|² / min(|a|², |b|²) (0 when both are zero, +∞ when only one is).
pub(super) fn takeuchi_e(d_sq: f64, a_norm_sq: f64, b_norm_sq: f64) -> f64 {
    let eta_inv = a_norm_sq.min(b_norm_sq);
    if eta_inv > 0.0 {
        d_sq / eta_inv
    } else if d_sq == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

/// Σ|x − x̄|² / K of K positions (m²); 0 for none or one.
pub fn position_variance_m2(positions: &[[f64; 2]]) -> f64 {
    if positions.len() < 2 {
        return 0.0;
    }
    let k = positions.len() as f64;
    let mean = positions
        .iter()
        .fold([0.0, 0.0], |m, p| [m[0] + p[0] / k, m[1] + p[1] / k]);
    positions
        .iter()
        .map(|p| (p[0] - mean[0]).powi(2) + (p[1] - mean[1]).powi(2))
        .sum::<f64>()
        / k
}
