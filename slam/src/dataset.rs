//! The dataset: a header (sensors, units, provenance) and frames (time, odometry, ground truth, sensor
//! poses, echoes). On disk, see [`DatasetWriter`] for the format.

use serde::{Deserialize, Serialize};

/// A planar pose: position in metres, heading in radians (counter-clockwise from +x).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

/// A 3-D pose: position in metres and unit quaternion (w, x, y, z) from the sensor frame to the world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose3 {
    pub position_m: [f64; 3],
    pub rotation_wxyz: [f64; 4],
}

/// The odometry increment since the previous frame, in the previous frame's body frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Forward displacement in metres.
    pub dx_m: f64,
    /// Leftward displacement in metres.
    pub dy_m: f64,
    /// Heading change in radians (counter-clockwise positive).
    pub dyaw_rad: f64,
}

/// One sensor's echoes in one frame: `channels × samples` samples, row-major (channel-major).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EchoBlock {
    pub channels: usize,
    pub samples: usize,
    pub data: Vec<f32>,
}

/// One sensor as described in the dataset header; every frame's echo block for it has this shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorInfo {
    /// Unique sensor name, e.g. "radar" or "sonar".
    pub name: String,
    /// "radar", "sonar" or another free-form kind.
    pub kind: String,
    /// Sample rate in Hz.
    pub fs_hz: f64,
    /// Time of the first sample after emission, in seconds.
    pub t0_s: f64,
    pub channels: usize,
    pub samples: usize,
    /// One label per channel, e.g. "pulse0_rx0" or "left".
    pub channel_labels: Vec<String>,
    /// Carrier / centre frequency per channel in Hz (0 where not meaningful).
    pub channel_centre_hz: Vec<f64>,
    /// Name of the sensor mount whose world pose is in each frame (index into `DatasetHeader::mounts`).
    pub mount: String,
    /// Sample unit, e.g. "V" or "Pa" (relative units are fine; say so).
    pub unit: String,
}

/// Metadata that precedes the frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetHeader {
    /// Format version; readers refuse versions they do not know.
    pub format_version: u32,
    pub sensors: Vec<SensorInfo>,
    /// Names of the sensor mounts whose world poses every frame carries, in order.
    pub mounts: Vec<String>,
    /// Encoder ticks per wheel revolution (0 when there are no wheel ticks).
    pub ticks_per_revolution: u32,
    /// Wheel radius (m) and track (m) that turn ticks into odometry (0 when unknown).
    pub wheel_radius_m: f64,
    pub track_m: f64,
    /// Free-form provenance: scenario text, seed, software version, world, robot.
    pub provenance: serde_json::Value,
}

/// One frame: what the robot knew at one sensor pulse.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Frame index from 0.
    pub index: u64,
    /// Time in seconds since the start of the run.
    pub time_s: f64,
    /// Odometry increment since the previous frame (as reported, drift included).
    pub odometry: Odometry,
    /// Cumulative raw encoder ticks (left, right), when known.
    pub wheel_ticks: Option<[i64; 2]>,
    /// Ground-truth chassis pose, when known.
    pub ground_truth: Option<Pose2>,
    /// World pose of every mount named in the header (empty on hardware without ground truth).
    pub mount_poses: Vec<Pose3>,
    /// One block per sensor of the header, in order.
    pub echoes: Vec<EchoBlock>,
}

/// A dataset in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    pub header: DatasetHeader,
    pub frames: Vec<Frame>,
}

/// Errors reading or writing datasets, with the file, frame and field at fault.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io { path: String, #[source] source: std::io::Error },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
    #[error("frame {index}: {message}")]
    BadFrame { index: u64, message: String },
}

pub struct DatasetWriter;
pub struct DatasetReader;
