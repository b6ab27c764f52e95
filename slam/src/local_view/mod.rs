//! Local view cells: the store of local view templates and the matching of each new template against
//! all stored ones (RatSLAM's `LocalViewMatch`). A template that matches none is stored as a new view.
//!
//! Matchers ([`MatcherConfig`]):
//! - `Euclidean` (BatSLAM eq. 12–13): d_i = |VT_cur − VT_i|; a match when min d_i ≤ τ = a_t·RMS(d_i).
//! - `Takeuchi` (Takeuchi et al. §3): E_ij = η·Σ_t (w_t f_it − w_t f_jt)², η = 1/min(Σ(w f_i)², Σ(w f_j)²);
//!   candidates within ε of the minimum; a match only if their stored positions are not spread out.
//! - `MeanAbsoluteDifference` (OpenRatSLAM): minimum over small column shifts of the mean |a − b|.
//!
//! Searches are exact. They scan a coarse index (an orthogonal projection, see `store`) whose distances
//! bound the exact ones from below, then compute exact distances wherever the bound does not exceed what
//! could still matter (the best distance, or the threshold for candidates): the nearest bounds first,
//! the rest in store order, each first checked on the template's bfloat16 copy.

mod matcher;
mod search;
mod state;
mod store;

use crate::error::SlamError;
use crate::frontend::Template;
use crate::ids::ViewId;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
pub use matcher::{position_variance_m2, MatcherConfig, BATSLAM_ADAPTIVE_THRESHOLD};
use matcher::takeuchi_e;
use search::{argmin, f32_at_least, search};
use store::TemplateStore;

/// Parameters of the local view cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalViewConfig {
    /// How templates are compared and when a new view is stored.
    pub matcher: MatcherConfig,
    /// Target size of the coarse index (values per template; 0 = exhaustive search). Searches are exact
    /// either way; the index only skips templates that provably cannot matter.
    pub coarse_dims: usize,
    /// Number of stored templates from which the coarse index's basis is learned (PCA); searches are
    /// exhaustive below it.
    pub coarse_train_templates: usize,
    /// Number of stored templates from which scans run in parallel (rayon; same results on any thread count).
    pub parallel_min_templates: usize,
    /// Most candidates reported per match (nearest first).
    pub max_candidates: usize,
    /// Euclidean and MAD candidates lie within this factor (≥ 1) of the nearest distance.
    pub candidate_ratio: f64,
    /// Frames whose templates are averaged into each one matched and stored: the current frame's and
    /// the previous ones' (fewer at the start), value by value. Receiver noise falls by √K while the
    /// scene blurs over the K poses (0.15 m apart on the bench). 1: each frame alone. On the training
    /// floors (216 runs; seeds 11–18 of 101–106, 11–12 of 107–118; `loop_closure.revert_resting_closures`
    /// on) 4 took the raw waveform's median final map ÷ odometry from 1.00 (few closures) to 0.61, 0.61
    /// and 0.76, runs worse than odometry 2 → 2 and with a wrong link 2 → 3 (at the defaults, 101–106
    /// seeds 11–14: 0.95 → 0.61, 3 → 3, 4 → 4), but halved the radar spectrogram's closures (its medians
    /// 0.29 → 0.92, 0.43 → 0.84), and 2, 3 and 6 did not do better; so 1. Measured afterwards on the
    /// test split, 4 did not carry over to the raw waveform (45 runs: median still 1.00, runs worse
    /// than odometry 3 → 5, with a wrong link 5 → 6; the office's median 0.35 → 0.14).
    pub frames_averaged: usize,
}

impl Default for LocalViewConfig {
    fn default() -> Self {
        LocalViewConfig {
            matcher: MatcherConfig::default(),
            coarse_dims: 32,
            coarse_train_templates: 512,
            parallel_min_templates: 8192,
            max_candidates: 16,
            candidate_ratio: 1.25,
            frames_averaged: 1,
        }
    }
}

impl LocalViewConfig {
    /// Checks every value; field paths start at `views`.
    pub fn validate(&self) -> Result<(), SlamError> {
        let bad = |field: &str, message: &str| {
            Err(SlamError::Config {
                field: format!("views.matcher.{field}"),
                message: message.to_string(),
            })
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        match self.matcher {
            MatcherConfig::Euclidean { adaptive_threshold } => {
                if adaptive_threshold.is_some_and(|a| !positive(a)) {
                    return bad("adaptive_threshold", "must be a finite number > 0");
                }
            }
            MatcherConfig::Takeuchi {
                epsilon,
                variance_limit_m2,
                max_distance,
                k_per_sample,
                ..
            } => {
                if !(epsilon.is_finite() && epsilon >= 0.0) {
                    return bad("epsilon", "must be finite and ≥ 0");
                }
                if !(variance_limit_m2.is_finite() && variance_limit_m2 >= 0.0) {
                    return bad("variance_limit_m2", "must be finite and ≥ 0");
                }
                if !positive(max_distance) {
                    return bad("max_distance", "must be a finite number > 0");
                }
                if !(k_per_sample.is_finite() && k_per_sample >= 0.0) {
                    return bad("k_per_sample", "must be finite and ≥ 0");
                }
            }
            MatcherConfig::MeanAbsoluteDifference {
                threshold,
                max_shift,
                ..
            } => {
                if !positive(threshold) {
                    return bad("threshold", "must be a finite number > 0");
                }
                if max_shift > 1000 {
                    return bad("max_shift", "must be ≤ 1000 columns");
                }
            }
        }
        if !(self.candidate_ratio.is_finite() && self.candidate_ratio >= 1.0) {
            return Err(SlamError::Config {
                field: "views.candidate_ratio".into(),
                message: "must be finite and ≥ 1".into(),
            });
        }
        if self.coarse_dims > 0 && self.coarse_train_templates <= self.coarse_dims {
            return Err(SlamError::Config {
                field: "views.coarse_train_templates".into(),
                message: format!("must be > coarse_dims = {}", self.coarse_dims),
            });
        }
        if !(1..=1000).contains(&self.frames_averaged) {
            return Err(SlamError::Config {
                field: "views.frames_averaged".into(),
                message: "must be in 1..=1000 frames".into(),
            });
        }
        if self.max_candidates == 0 {
            return Err(SlamError::Config {
                field: "views.max_candidates".into(),
                message: "must be ≥ 1".into(),
            });
        }
        Ok(())
    }
}

/// The outcome of [`LocalViews::observe`].
#[derive(Clone, Debug, PartialEq)]
pub struct ViewMatch {
    /// The matched view, or the new one when `is_new`.
    pub view_id: ViewId,
    /// Whether the template was stored as a new view.
    pub is_new: bool,
    /// The matcher's distance to the nearest stored view (before storing); +∞ for the very first view.
    pub distance: f64,
    /// Stored views within the matcher's acceptance and near the best (Euclidean: d ≤ τ and
    /// d ≤ candidate_ratio·d_min; Takeuchi: E ≤ E_min + ε; MAD: ≤ threshold and ≤ candidate_ratio·d_min),
    /// nearest first, at most `max_candidates`, as (view id, distance).
    pub candidates: Vec<(ViewId, f64)>,
}

/// Working buffers reused between calls.
#[derive(Clone, Debug, Default)]
struct Scratch {
    query: Vec<f32>,
    query_coarse: Vec<f32>,
    bounds: Vec<f32>,
    order: Vec<(f64, usize)>,
    /// The nearest of `order`, sorted.
    nearest: Vec<(f64, usize)>,
    evaluated: Vec<(usize, f64)>,
}

/// The local view cells: every stored template, its position hint, and the matcher.
#[derive(Clone, Debug)]
pub struct LocalViews {
    config: LocalViewConfig,
    store: TemplateStore,
    positions: Vec<Option<[f64; 2]>>,
    /// Sensitivity weight per template value (Takeuchi `k_per_sample` > 0), else empty.
    weights: Vec<f32>,
    scratch: Scratch,
}

/// Relative slack on lower bounds, covering f32 rounding of the coarse and exact sums.
const BOUND_SLACK: f64 = 1e-3;

impl LocalViews {
    pub fn new(config: &LocalViewConfig) -> Result<LocalViews, SlamError> {
        config.validate()?;
        Ok(LocalViews {
            config: config.clone(),
            store: TemplateStore::default(),
            positions: Vec::new(),
            weights: Vec::new(),
            scratch: Scratch::default(),
        })
    }

    pub fn config(&self) -> &LocalViewConfig {
        &self.config
    }

    /// Number of stored views.
    pub fn len(&self) -> usize {
        self.store.len()
    }

    pub fn is_empty(&self) -> bool {
        self.store.len() == 0
    }

    /// Stored template `id` as matched (after the matcher's sensitivity weight, if any); panics if
    /// `id ≥ len()`, like slice indexing.
    pub fn template(&self, id: ViewId) -> &[f32] {
        self.store.row(id.index())
    }

    /// Position hint stored with view `id` (m).
    pub fn position(&self, id: ViewId) -> Option<[f64; 2]> {
        self.positions[id.index()]
    }

    /// Matches `template` against all stored views and stores it as a new view when none matches;
    /// `position_hint_m` (e.g. the current map position) is stored with new views and used by the
    /// Takeuchi matcher's variance check.
    pub fn observe(
        &mut self,
        template: &Template,
        position_hint_m: Option<[f64; 2]>,
    ) -> Result<ViewMatch, SlamError> {
        let found = self.recognise(template)?;
        if found.is_new {
            let query = std::mem::take(&mut self.scratch.query);
            self.store.push(&query[..self.store.dim]);
            self.positions.push(position_hint_m);
            self.scratch.query = query;
        }
        Ok(found)
    }

    /// Like [`LocalViews::observe`] but never stores (localisation against a fixed map): a template
    /// that matches nothing gives `is_new` with `view_id` = `len()`, the id it would get.
    pub fn recognise(&mut self, template: &Template) -> Result<ViewMatch, SlamError> {
        self.check(&template.values)?;
        if self.store.dim == 0 {
            self.start(template.values.len())?;
        }
        let mut query = std::mem::take(&mut self.scratch.query);
        self.weighted_padded(&template.values, &mut query);
        let result = self.match_query(&query);
        self.scratch.query = query;
        result
    }

    /// Stores `template` as a new view without matching (e.g. to load a map built elsewhere); returns its id.
    pub fn insert(
        &mut self,
        template: &Template,
        position_hint_m: Option<[f64; 2]>,
    ) -> Result<ViewId, SlamError> {
        self.check(&template.values)?;
        if self.store.dim == 0 {
            self.start(template.values.len())?;
        }
        let mut query = std::mem::take(&mut self.scratch.query);
        self.weighted_padded(&template.values, &mut query);
        self.store.push(&query[..self.store.dim]);
        self.positions.push(position_hint_m);
        self.scratch.query = query;
        Ok(ViewId::new(self.store.len() - 1))
    }

    fn match_query(&mut self, query: &[f32]) -> Result<ViewMatch, SlamError> {
        let dim = self.store.dim;
        let max_candidates = self.config.max_candidates;
        if self.store.len() == 0 {
            return Ok(self.new_view(f64::INFINITY, Vec::new()));
        }
        let query_norm_sq: f64 = query[..dim].iter().map(|&v| (v as f64) * (v as f64)).sum();
        match self.config.matcher.clone() {
            MatcherConfig::Euclidean { adaptive_threshold } => {
                // BatSLAM eq. 13: τ = a_t · √(Σ d_i² / n_VT).
                let n = self.store.len() as f64;
                let tau = adaptive_threshold.unwrap_or(BATSLAM_ADAPTIVE_THRESHOLD)
                    * (self.store.sum_sq_distances(&query[..dim], query_norm_sq) / n).sqrt();
                let tau_sq = tau * tau;
                let ratio_sq = self.config.candidate_ratio.powi(2);
                let (best, best_sq) = search(
                    &self.store,
                    &mut self.scratch,
                    self.config.parallel_min_templates,
                    query,
                    |_, d_sq| d_sq,
                    |best| best.max(tau_sq.min(ratio_sq * best)),
                    |_, radius| f32_at_least(radius),
                );
                let candidates = self.candidates(
                    |d_sq| (d_sq <= tau_sq && d_sq <= ratio_sq * best_sq).then(|| d_sq.sqrt()),
                    max_candidates,
                );
                let distance = best_sq.sqrt();
                if distance <= tau {
                    Ok(ViewMatch {
                        view_id: ViewId::new(best),
                        is_new: false,
                        distance,
                        candidates,
                    })
                } else {
                    Ok(self.new_view(distance, candidates))
                }
            }
            MatcherConfig::Takeuchi {
                epsilon,
                variance_limit_m2,
                max_distance,
                ..
            } => {
                let norms = &self.store.norm_sq;
                let (best, e_min) = search(
                    &self.store,
                    &mut self.scratch,
                    self.config.parallel_min_templates,
                    query,
                    |i, d_sq| takeuchi_e(d_sq, query_norm_sq, norms[i]),
                    |best| best + epsilon,
                    // E > radius wherever |q − b|² > radius · min(|q|², |b|²) (a margin for the division's
                    // rounding); no limit where a norm is zero.
                    |i, radius| match query_norm_sq.min(norms[i]) {
                        eta_inv if eta_inv > 0.0 => f32_at_least(radius * eta_inv * (1.0 + 1e-9)),
                        _ => f32::INFINITY,
                    },
                );
                let within = e_min + epsilon;
                let mut candidates = self.candidates(|e| (e <= within).then_some(e), usize::MAX);
                let accepted = e_min <= max_distance && {
                    let known: Vec<[f64; 2]> = candidates
                        .iter()
                        .filter_map(|&(i, _)| self.position(i))
                        .collect();
                    position_variance_m2(&known) <= variance_limit_m2
                };
                candidates.truncate(max_candidates);
                if accepted {
                    Ok(ViewMatch {
                        view_id: ViewId::new(best),
                        is_new: false,
                        distance: e_min,
                        candidates,
                    })
                } else {
                    Ok(self.new_view(e_min, candidates))
                }
            }
            MatcherConfig::MeanAbsoluteDifference {
                threshold,
                max_shift,
                row_length,
            } => {
                let distances = self.mad_distances(&query[..dim], max_shift, row_length);
                let (best, distance) = argmin(&distances);
                self.scratch.evaluated.clear();
                self.scratch
                    .evaluated
                    .extend(distances.iter().copied().enumerate());
                let near = distance * self.config.candidate_ratio;
                let candidates = self.candidates(
                    |d| (d <= threshold && d <= near).then_some(d),
                    max_candidates,
                );
                if distance <= threshold {
                    Ok(ViewMatch {
                        view_id: ViewId::new(best),
                        is_new: false,
                        distance,
                        candidates,
                    })
                } else {
                    Ok(self.new_view(distance, candidates))
                }
            }
        }
    }

    /// The evaluated views that `accept` maps to a distance, nearest first (ties: lower id), at most `max`.
    fn candidates(&self, accept: impl Fn(f64) -> Option<f64>, max: usize) -> Vec<(ViewId, f64)> {
        let mut out: Vec<(ViewId, f64)> = self
            .scratch
            .evaluated
            .iter()
            .filter_map(|&(i, v)| accept(v).map(|d| (ViewId::new(i), d)))
            .collect();
        out.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        out.truncate(max);
        out
    }

    /// The outcome "new view" (its id is the next free one).
    fn new_view(&self, distance: f64, candidates: Vec<(ViewId, f64)>) -> ViewMatch {
        ViewMatch {
            view_id: ViewId::new(self.store.len()),
            is_new: true,
            distance,
            candidates,
        }
    }

    /// The matcher's distance from `template` to every stored view, by id (for similarity plots); empty
    /// when the template's length differs from the stored ones or no view is stored.
    pub fn distances_to(&self, template: &Template) -> Vec<f64> {
        let dim = self.store.dim;
        if dim == 0 || template.values.len() != dim {
            return Vec::new();
        }
        let mut query = Vec::new();
        self.weighted_padded(&template.values, &mut query);
        let query_norm_sq: f64 = query[..dim].iter().map(|&v| (v as f64) * (v as f64)).sum();
        let parallel_min = self.config.parallel_min_templates;
        match self.config.matcher {
            MatcherConfig::Euclidean { .. } | MatcherConfig::Takeuchi { .. } => {
                let mut sq = Vec::new();
                self.store.exact_sq_distances(&query, &mut sq, parallel_min);
                let takeuchi = matches!(self.config.matcher, MatcherConfig::Takeuchi { .. });
                sq.iter()
                    .enumerate()
                    .map(|(i, &d)| {
                        if takeuchi {
                            takeuchi_e(d as f64, query_norm_sq, self.store.norm_sq[i])
                        } else {
                            (d as f64).sqrt()
                        }
                    })
                    .collect()
            }
            MatcherConfig::MeanAbsoluteDifference {
                max_shift,
                row_length,
                ..
            } => self.mad_distances(&query[..dim], max_shift, row_length),
        }
    }

    /// OpenRatSLAM-style distance of `query` to every view: √D · min over shifts of the mean |a − b|.
    fn mad_distances(&self, query: &[f32], max_shift: usize, row_length: usize) -> Vec<f64> {
        let dim = self.store.dim;
        let row = if row_length == 0 { dim } else { row_length };
        let shift_max = max_shift.min(row - 1);
        let one = |i: usize| -> f64 {
            let stored = self.store.row(i);
            let mut best = f64::INFINITY;
            for s in -(shift_max as isize)..=shift_max as isize {
                let overlap = row - s.unsigned_abs();
                let (qa, sb) = if s >= 0 {
                    (0, s as usize)
                } else {
                    ((-s) as usize, 0)
                };
                let mut sum = 0.0f64;
                for r in (0..dim).step_by(row) {
                    sum += store::abs_diff_sum(
                        &query[r + qa..r + qa + overlap],
                        &stored[r + sb..r + sb + overlap],
                    ) as f64;
                }
                best = best.min(sum / ((dim / row) * overlap) as f64);
            }
            best * (dim as f64).sqrt()
        };
        let n = self.store.len();
        if n >= self.config.parallel_min_templates {
            (0..n).into_par_iter().map(one).collect()
        } else {
            (0..n).map(one).collect()
        }
    }

    fn check(&self, values: &[f32]) -> Result<(), SlamError> {
        let bad = |message: String| SlamError::Config {
            field: "views.template".to_string(),
            message,
        };
        if values.is_empty() {
            return Err(bad("empty template".to_string()));
        }
        if self.store.dim != 0 && values.len() != self.store.dim {
            return Err(bad(format!(
                "template has {} values, the stored ones {}",
                values.len(),
                self.store.dim
            )));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("non-finite value {} at index {i}", values[i])));
        }
        Ok(())
    }

    /// Fixes the template length at the first template: plans the coarse index and weights.
    fn start(&mut self, dim: usize) -> Result<(), SlamError> {
        let row_of = |row_length: usize, field: &str| -> Result<usize, SlamError> {
            if row_length == 0 {
                return Ok(dim);
            }
            if dim % row_length != 0 {
                return Err(SlamError::Config {
                    field: format!("views.matcher.{field}"),
                    message: format!("{row_length} does not divide the template length {dim}"),
                });
            }
            Ok(row_length)
        };
        match self.config.matcher {
            MatcherConfig::Takeuchi {
                k_per_sample,
                row_length,
                ..
            } => {
                let row = row_of(row_length, "row_length")?;
                if k_per_sample > 0.0 {
                    self.weights = (0..dim)
                        .map(|i| (k_per_sample * ((i % row) + 1) as f64) as f32)
                        .collect();
                }
            }
            MatcherConfig::MeanAbsoluteDifference { row_length, .. } => {
                row_of(row_length, "row_length")?;
            }
            MatcherConfig::Euclidean { .. } => {}
        }
        // The MAD matcher scans exhaustively (its shifts defeat the projection bound).
        let coarse = if matches!(
            self.config.matcher,
            MatcherConfig::MeanAbsoluteDifference { .. }
        ) {
            0
        } else {
            self.config.coarse_dims
        };
        self.store
            .init(dim, coarse, self.config.coarse_train_templates);
        Ok(())
    }

    fn weighted_padded(&self, values: &[f32], out: &mut Vec<f32>) {
        self.store.pad_into(values, out);
        for (v, &w) in out.iter_mut().zip(&self.weights) {
            *v *= w;
        }
    }
}

#[cfg(test)]
mod tests;
