//! Frames handed from the simulation to the SLAM runs that follow it while it is still running: the
//! simulation appends each frame once it is written, every run reads them in order, waiting for the next
//! one, and at the end the frames become the dataset the evaluation scores, without a copy.

use echoslam_slam::{Dataset, DatasetHeader, Frame};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

/// The shared log of a run's frames (see the module documentation).
#[derive(Default)]
pub struct FrameFeed {
    state: Mutex<FeedState>,
    changed: Condvar,
}

#[derive(Default)]
struct FeedState {
    header: Option<DatasetHeader>,
    frames: Vec<Arc<Frame>>,
    /// No frame will follow (the simulation ended, or failed).
    closed: bool,
}

impl FrameFeed {
    /// Publishes the dataset header (before any frame).
    pub fn set_header(&self, header: &DatasetHeader) {
        self.lock().header = Some(header.clone());
        self.changed.notify_all();
    }

    /// Appends the next frame.
    pub fn push(&self, frame: Frame) {
        self.lock().frames.push(Arc::new(frame));
        self.changed.notify_all();
    }

    /// Says that no frame will follow; readers then end after the last one.
    pub fn close(&self) {
        self.lock().closed = true;
        self.changed.notify_all();
    }

    /// The header, once published; `None` if the feed closed without one.
    pub fn header(&self) -> Option<DatasetHeader> {
        let state = self.wait_until(|s| s.header.is_some() || s.closed);
        state.header.clone()
    }

    /// Every frame in order, each as soon as it is appended; ends when the feed is closed and read to
    /// the end.
    pub fn frames(&self) -> impl Iterator<Item = Arc<Frame>> + '_ {
        (0..).map_while(move |k| {
            let state = self.wait_until(|s| s.frames.len() > k || s.closed);
            state.frames.get(k).cloned()
        })
    }

    /// The dataset of everything published. Frames still held by a reader are copied (none are, once
    /// every reader has finished).
    pub fn into_dataset(self) -> Option<Dataset> {
        let state = self.state.into_inner().unwrap_or_else(|poisoned| poisoned.into_inner());
        let frames = state.frames.into_iter().map(|f| Arc::try_unwrap(f).unwrap_or_else(|f| (*f).clone())).collect();
        Some(Dataset { header: state.header?, frames })
    }

    fn lock(&self) -> MutexGuard<'_, FeedState> {
        // A reader that panicked leaves consistent state behind (every change is one push or flag).
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    fn wait_until(&self, ready: impl Fn(&FeedState) -> bool) -> MutexGuard<'_, FeedState> {
        let state = self.lock();
        self.changed.wait_while(state, |s| !ready(s)).unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readers_get_every_frame_in_order_while_it_is_written_and_the_dataset_keeps_them() {
        let feed = FrameFeed::default();
        let header = DatasetHeader {
            format_version: 1,
            sensors: vec![],
            mounts: vec![],
            ticks_per_revolution: 0,
            wheel_radius_m: 0.0,
            track_m: 0.0,
            provenance: serde_json::Value::Null,
            storage: Default::default(),
        };
        let seen: Vec<Vec<u64>> = std::thread::scope(|scope| {
            let readers: Vec<_> = (0..3)
                .map(|_| {
                    scope.spawn(|| {
                        assert!(feed.header().is_some(), "header published before the frames");
                        feed.frames().map(|f| f.index).collect::<Vec<_>>()
                    })
                })
                .collect();
            feed.set_header(&header);
            for index in 0..500 {
                feed.push(Frame {
                    index,
                    time_s: index as f64,
                    odometry: Default::default(),
                    wheel_ticks: None,
                    ground_truth: None,
                    mount_poses: vec![],
                    echoes: vec![],
                });
                if index % 100 == 0 {
                    std::thread::yield_now();
                }
            }
            feed.close();
            readers.into_iter().map(|r| r.join().expect("reader")).collect()
        });
        for indices in seen {
            assert_eq!(indices, (0..500).collect::<Vec<_>>());
        }
        let dataset = feed.into_dataset().expect("dataset");
        assert_eq!(dataset.frames.len(), 500);
        assert_eq!(dataset.frames[499].index, 499);
    }

    #[test]
    fn a_feed_closed_before_its_header_gives_none() {
        let feed = FrameFeed::default();
        feed.close();
        assert!(feed.header().is_none());
        assert_eq!(feed.frames().count(), 0);
        assert!(feed.into_dataset().is_none());
    }
}
