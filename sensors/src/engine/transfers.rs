//! The path transfers an engine renders with: from a scene's tables, or computed once and shared with
//! the other engines that render the same paths.

use super::*;

/// The transfers of one frame's paths at an engine's band centres ([`EchoEngine::path_transfers`]).
#[derive(Clone, Debug)]
pub struct PathTransfers {
    /// The tables they were computed with (world materials, medium, wave and band centres).
    pub(super) tables: std::sync::Arc<BandTransfer>,
    /// Whether the transfers were split into arrivals (`synthesis.split_arrivals`).
    pub(super) split: bool,
    /// Per path, its arrivals at every band centre; None where the maker did not compute them (paths
    /// outside its windows).
    pub(super) arrivals: Vec<Option<Arrivals>>,
}

/// The transfer of a path from `table`: split into arrivals, or one arrival.
pub(super) fn table_transfer(table: &BandTransfer, split: bool) -> impl FnMut(usize, &crate::paths::Path, &[f64], &mut Arrivals) + '_ {
    let mut scratch = ApertureScratch::default();
    move |_, path, f_hz, out| {
        if split {
            table.fill_arrivals(path, out, &mut scratch);
        } else {
            out.reset(f_hz.len());
            table.fill(path, out.single());
        }
    }
}
