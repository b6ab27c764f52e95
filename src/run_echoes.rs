//! The echoes of a finished run, for what is made after it (the report's similarity figure, the
//! recording's waveforms): read back from the dataset on disk where the run wrote one, else taken from
//! the frames the run still holds in memory (all of them after a batch simulation, a thinned sample
//! after a simulation with SLAM alongside and no dataset kept).

use anyhow::{Context, Result};
use echoslam_slam::{Dataset, DatasetReader, Frame};
use std::borrow::Cow;
use std::path::Path;

/// Where a finished run's echoes come from (see the module documentation).
pub enum RunEchoes {
    OnDisk(DatasetReader),
    InMemory,
}

impl RunEchoes {
    /// The dataset in `dir`, or the frames in memory when there is none.
    pub fn open(dir: Option<&Path>) -> Result<Self> {
        match dir {
            Some(dir) => Ok(Self::OnDisk(DatasetReader::open(dir).with_context(|| format!("reading back dataset {}", dir.display()))?)),
            None => Ok(Self::InMemory),
        }
    }

    /// Whether frame `k` of `dataset` (the run's frames, perhaps without their echoes) has echoes here.
    pub fn has(&self, dataset: &Dataset, k: usize) -> bool {
        match self {
            Self::OnDisk(reader) => (k as u64) < reader.len(),
            Self::InMemory => dataset.frames.get(k).is_some_and(|f| !f.echoes.is_empty() && f.echoes.len() == dataset.header.sensors.len()),
        }
    }

    /// The first frame at or after `k` and before `end` that has echoes here.
    pub fn first_from(&self, dataset: &Dataset, k: usize, end: usize) -> Option<usize> {
        match self {
            Self::OnDisk(_) => (k < end && self.has(dataset, k)).then_some(k),
            Self::InMemory => (k..end.min(dataset.frames.len())).find(|&j| self.has(dataset, j)),
        }
    }

    /// The frames at `indices` (ascending, each one that [`has`](Self::has) echoes), with their echoes,
    /// one at a time: a long run's are never all in memory at once.
    pub fn frames<'a>(&'a self, dataset: &'a Dataset, indices: Vec<usize>) -> Box<dyn Iterator<Item = Result<Cow<'a, Frame>>> + 'a> {
        match self {
            Self::OnDisk(reader) => Box::new(
                reader.frames_at(indices.into_iter().map(|k| k as u64)).map(|frame| frame.map(Cow::Owned).context("reading back the dataset")),
            ),
            Self::InMemory => Box::new(indices.into_iter().map(move |k| {
                dataset.frames.get(k).map(Cow::Borrowed).with_context(|| format!("frame {k} is not in the run's {} frames", dataset.frames.len()))
            })),
        }
    }
}
