//! Frames handed from the simulation to the SLAM runs that follow it while it is still running: the
//! simulation appends each frame once it is written, every reader takes them in order, waiting for the
//! next one. Once every reader has passed a frame its echoes are let go (bar a thinned sample, where
//! asked), so memory holds the frames the slowest reader has still to take and, for scoring, every
//! frame's motion (time, odometry, ground truth): a few hundred bytes a frame, where the echoes are
//! hundreds of kilobytes.

use echoslam_slam::{Dataset, DatasetHeader, Frame};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

/// The shared log of a run's frames (see the module documentation).
pub struct FrameFeed {
    state: Mutex<FeedState>,
    changed: Condvar,
}

/// Which echoes a feed keeps once every reader has passed their frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeptEchoes {
    /// None: the frames' echoes are read back from the dataset on disk where wanted.
    None,
    /// Those of every `stride`-th frame, the stride a power of two doubled whenever more than
    /// `max_frames` would be kept: a sample evenly spread over the whole run, of bounded size.
    Sample { max_frames: usize },
}

struct FeedState {
    header: Option<DatasetHeader>,
    /// Every frame published; below `released` only the kept ones still hold their echoes.
    frames: Vec<Arc<Frame>>,
    /// Frames taken by each reader made by [`FrameFeed::reader`] (`usize::MAX` once it is dropped).
    cursors: Vec<usize>,
    /// Frames that every reader has passed.
    released: usize,
    /// Most frames published and not yet passed by every reader: [`FrameFeed::push`] waits beyond it.
    max_backlog: usize,
    kept: KeptEchoes,
    /// The sample's stride ([`KeptEchoes::Sample`]).
    stride: usize,
    /// No frame will follow (the simulation ended, or failed).
    closed: bool,
}

impl FeedState {
    /// Lets go of the echoes of every frame all readers have passed, bar the sample's.
    fn release(&mut self) {
        let upto = self.cursors.iter().copied().min().unwrap_or(usize::MAX).min(self.frames.len());
        for k in self.released..upto {
            if !self.keeps(k) {
                self.frames[k] = Arc::new(self.frames[k].motion());
            }
        }
        self.released = self.released.max(upto);
        if let KeptEchoes::Sample { max_frames } = self.kept {
            while self.released.div_ceil(self.stride) > max_frames.max(1) {
                self.stride *= 2;
                for k in (self.stride / 2..self.released).step_by(self.stride) {
                    self.frames[k] = Arc::new(self.frames[k].motion());
                }
            }
        }
    }

    fn keeps(&self, k: usize) -> bool {
        matches!(self.kept, KeptEchoes::Sample { .. }) && k % self.stride == 0
    }
}

/// One reader's pass over the feed's frames (from [`FrameFeed::reader`]): every frame in order, each as
/// soon as it is appended, ending when the feed is closed and read to the end. Frames it has passed no
/// longer wait for it; dropping it lets go of the rest.
pub struct FeedReader<'a> {
    feed: &'a FrameFeed,
    id: usize,
    next: usize,
}

impl Iterator for FeedReader<'_> {
    type Item = Arc<Frame>;

    fn next(&mut self) -> Option<Arc<Frame>> {
        let k = self.next;
        {
            let mut state = self.feed.lock();
            state.cursors[self.id] = k;
            state.release();
        }
        // A push may be waiting for room.
        self.feed.changed.notify_all();
        let state = self.feed.wait_until(|s| s.frames.len() > k || s.closed);
        let frame = state.frames.get(k).cloned();
        self.next += usize::from(frame.is_some());
        frame
    }
}

impl Drop for FeedReader<'_> {
    fn drop(&mut self) {
        let mut state = self.feed.lock();
        state.cursors[self.id] = usize::MAX;
        state.release();
        drop(state);
        self.feed.changed.notify_all();
    }
}

impl FrameFeed {
    /// An empty feed that keeps the echoes `kept` says once its readers have passed them, and holds at
    /// most `max_backlog` (≥ 1) frames that a reader has still to take: the simulation waits for the
    /// slowest SLAM run rather than memory growing with how far that run lags.
    pub fn new(kept: KeptEchoes, max_backlog: usize) -> Self {
        let state = FeedState {
            header: None,
            frames: Vec::new(),
            cursors: Vec::new(),
            released: 0,
            max_backlog: max_backlog.max(1),
            kept,
            stride: 1,
            closed: false,
        };
        Self { state: Mutex::new(state), changed: Condvar::new() }
    }

    /// A reader of every frame from the first. Make the readers before the first frame is pushed: frames
    /// published while there is no reader are passed at once.
    pub fn reader(&self) -> FeedReader<'_> {
        let mut state = self.lock();
        state.cursors.push(0);
        FeedReader { feed: self, id: state.cursors.len() - 1, next: 0 }
    }

    /// Publishes the dataset header (before any frame).
    pub fn set_header(&self, header: &DatasetHeader) {
        self.lock().header = Some(header.clone());
        self.changed.notify_all();
    }

    /// Appends the next frame, once fewer than the backlog's bound wait for a reader.
    pub fn push(&self, frame: Frame) {
        let mut state = self.wait_until(|s| s.frames.len() - s.released < s.max_backlog);
        state.frames.push(Arc::new(frame));
        state.release();
        drop(state);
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

    /// The dataset of everything published: every frame's motion, with the echoes the feed still holds
    /// (the sample's, and those of frames a reader had not passed). Frames still held by a reader are
    /// copied (none are, once every reader has finished).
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
    use echoslam_slam::EchoBlock;

    fn header() -> DatasetHeader {
        DatasetHeader {
            format_version: 1,
            sensors: vec![],
            mounts: vec![],
            ticks_per_revolution: 0,
            wheel_radius_m: 0.0,
            track_m: 0.0,
            provenance: serde_json::Value::Null,
            storage: Default::default(),
        }
    }

    fn frame(index: u64) -> Frame {
        Frame {
            index,
            time_s: index as f64,
            odometry: Default::default(),
            wheel_ticks: None,
            ground_truth: None,
            mount_poses: vec![],
            echoes: vec![EchoBlock::zeros(1, 4)],
        }
    }

    fn with_echoes(feed: &FrameFeed) -> Vec<u64> {
        feed.lock().frames.iter().filter(|f| !f.echoes.is_empty()).map(|f| f.index).collect()
    }

    #[test]
    fn readers_get_every_frame_in_order_while_it_is_written_and_the_dataset_keeps_their_motion() {
        let feed = FrameFeed::new(KeptEchoes::None, usize::MAX);
        let readers: Vec<_> = (0..3).map(|_| feed.reader()).collect();
        let seen: Vec<Vec<u64>> = std::thread::scope(|scope| {
            let readers: Vec<_> = readers
                .into_iter()
                .map(|frames| {
                    let feed = &feed;
                    scope.spawn(move || {
                        assert!(feed.header().is_some(), "header published before the frames");
                        frames.map(|f| {
                            assert_eq!(f.echoes.len(), 1, "frame {} reached a reader without its echoes", f.index);
                            f.index
                        })
                        .collect::<Vec<_>>()
                    })
                })
                .collect();
            feed.set_header(&header());
            for index in 0..500 {
                feed.push(frame(index));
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
        assert_eq!(dataset.frames[499].time_s, 499.0);
        assert!(dataset.frames.iter().all(|f| f.echoes.is_empty()), "every reader passed every frame: no echoes kept");
    }

    #[test]
    fn echoes_wait_for_the_slowest_reader_and_go_once_it_has_passed() {
        let feed = FrameFeed::new(KeptEchoes::None, usize::MAX);
        let mut fast = feed.reader();
        let mut slow = feed.reader();
        feed.set_header(&header());
        for index in 0..10 {
            feed.push(frame(index));
        }
        for _ in 0..10 {
            fast.next().expect("frame");
        }
        assert_eq!(with_echoes(&feed).len(), 10, "the slow reader has taken none");
        let taken: Vec<_> = slow.by_ref().take(4).collect();
        drop(taken);
        // The slow reader holds frame 3 until it asks for the next one.
        slow.next().expect("frame 4");
        assert_eq!(with_echoes(&feed), (4..10).collect::<Vec<_>>());
        drop(slow);
        assert_eq!(with_echoes(&feed), vec![9], "a dropped reader holds nothing back; the fast one holds its last frame");
        drop(fast);
        assert_eq!(with_echoes(&feed), Vec::<u64>::new());
    }

    #[test]
    fn the_simulation_waits_for_the_slowest_reader_beyond_the_backlog() {
        let feed = FrameFeed::new(KeptEchoes::None, 8);
        let reader = feed.reader();
        feed.set_header(&header());
        let most_waiting = std::thread::scope(|scope| {
            let slow = scope.spawn(|| {
                let mut most = 0;
                for frame in reader {
                    std::thread::sleep(std::time::Duration::from_micros(200));
                    most = most.max(with_echoes(&feed).len());
                    assert!(frame.index < 100);
                }
                most
            });
            for index in 0..100 {
                feed.push(frame(index));
                let waiting = with_echoes(&feed).len();
                assert!(waiting <= 8, "{waiting} frames wait for the reader, at most 8");
            }
            feed.close();
            slow.join().expect("reader")
        });
        assert!(most_waiting <= 8 && most_waiting >= 1, "{most_waiting}");
    }

    #[test]
    fn a_kept_sample_stays_evenly_spread_and_bounded_however_long_the_run() {
        for (frames, max_frames) in [(10u64, 16), (1000, 16), (1023, 7), (4281, 512)] {
            let feed = FrameFeed::new(KeptEchoes::Sample { max_frames }, usize::MAX);
            feed.set_header(&header());
            for index in 0..frames {
                feed.push(frame(index));
            }
            feed.close();
            let kept = with_echoes(&feed);
            assert!(kept.len() <= max_frames, "{frames} frames: {} kept, at most {max_frames}", kept.len());
            assert!(kept.len() > max_frames / 2 || kept.len() == frames as usize, "{frames} frames: only {} kept", kept.len());
            let stride = kept.get(1).map_or(1, |k| k - kept[0]);
            assert!(kept.iter().enumerate().all(|(i, &k)| k == i as u64 * stride), "{frames} frames: {kept:?} not evenly spread");
        }
    }

    #[test]
    fn a_feed_closed_before_its_header_gives_none() {
        let feed = FrameFeed::new(KeptEchoes::None, usize::MAX);
        feed.close();
        assert!(feed.header().is_none());
        assert_eq!(feed.reader().count(), 0);
        assert!(feed.into_dataset().is_none());
    }
}
