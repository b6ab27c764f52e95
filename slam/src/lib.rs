//! The hardware-agnostic echo SLAM core: the [`Dataset`] / [`Frame`] types and their on-disk format,
//! front-ends that turn echoes into local view templates, local view matching, the pose cell network,
//! experience maps (single and multi-hypothesis) and evaluation metrics.
//!
//! A real robot links against this crate alone: it must never depend on physics, geometry, worlds,
//! robots or sensors crates.

pub mod dataset;
pub mod error;
pub mod eval;
pub mod experience_map;
pub mod frontend;
pub mod ids;
pub mod local_view;
pub mod pipeline;
pub mod pose_cells;
mod unbounded;

pub use dataset::{
    Dataset, DatasetError, DatasetHeader, DatasetReader, DatasetWriter, EchoBlock, Frame, Odometry,
    Pose2, Pose3, SensorInfo, Storage,
};
pub use dataset::{FrameDecoder, FrameEncoder};
pub use error::SlamError;
pub use ids::{ExperienceId, ViewId};
pub use pipeline::{Estimate, MapSnapshot, Slam, SlamConfig, SlamEvent};
