//! A saved view store: the templates, their positions and the configuration; the coarse index, the
//! bfloat16 copies and the sums are rebuilt on loading.

use super::*;

/// What is saved of the local views: the configuration and the templates with their positions; the
/// coarse index and sums are rebuilt on loading.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LocalViewsState {
    config: LocalViewConfig,
    /// Values per template.
    dim: usize,
    /// All templates as stored, row after row (`len × dim`).
    templates: Vec<f32>,
    positions: Vec<Option<[f64; 2]>>,
}

#[derive(Serialize)]
pub(super) struct LocalViewsStateRef<'a> {
    config: &'a LocalViewConfig,
    dim: usize,
    templates: Vec<f32>,
    positions: &'a [Option<[f64; 2]>],
}

impl Serialize for LocalViews {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let templates = (0..self.len())
            .flat_map(|i| self.store.row(i).iter().copied())
            .collect();
        LocalViewsStateRef {
            config: &self.config,
            dim: self.store.dim,
            templates,
            positions: &self.positions,
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for LocalViews {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let state = LocalViewsState::deserialize(deserializer)?;
        let mut views = LocalViews::new(&state.config).map_err(D::Error::custom)?;
        let n = state.positions.len();
        if state.templates.len() != n * state.dim || (n > 0 && state.dim == 0) {
            return Err(D::Error::custom(format!(
                "local views: {} template values for {n} views of {} values",
                state.templates.len(),
                state.dim
            )));
        }
        if state.templates.iter().any(|v| !v.is_finite()) {
            return Err(D::Error::custom("local views: non-finite template value"));
        }
        if state.dim > 0 {
            views.start(state.dim).map_err(D::Error::custom)?;
            for row in state.templates.chunks_exact(state.dim) {
                views.store.push(row);
            }
        }
        views.positions = state.positions;
        Ok(views)
    }
}
