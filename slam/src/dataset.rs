//! The dataset: a header (sensors, units, provenance) and frames (time, odometry, ground truth, sensor
//! poses, echoes), in memory and on disk.
//!
//! On disk a dataset is a directory with these files (format versions 1 and 2, documented field by field
//! in `slam/README.md`):
//! - `header.json`: the [`DatasetHeader`] as JSON plus `"format": "echoslam-dataset"` and
//!   `record_layout` (every record field's name, numpy dtype, shape and byte offset), written atomically;
//! - `frames.bin`: one fixed-size little-endian record per frame, appended and flushed frame by frame,
//!   so an interrupted run leaves whole records plus at most one partial record, which readers ignore;
//! - or, for a compressed dataset ([`Storage::zstd_chunk_frames`], version 2), `frames.zst`: the same
//!   records, a standard zstd frame per chunk of records (`zstd -d` gives `frames.bin`), each appended
//!   and flushed whole, so an interrupted run leaves whole chunks plus at most one partial chunk;
//! - `closed.json`, written atomically when the writer finishes: the frame count and a CRC-32 of every
//!   [`CHECKSUM_CHUNK_FRAMES`] frames' records. A dataset without it was not closed (the writer was
//!   interrupted, or is still writing); one whose records disagree with it was changed after it was closed.
//!
//! A live process sends the same records over a pipe or socket with [`FrameEncoder`] /
//! [`FrameDecoder`]: magic, length-prefixed header JSON, then records.

mod chunks;
mod header_file;
mod layout;
mod reader;
mod stream;
mod writer;

use std::fs::{self, File, OpenOptions};
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

pub use layout::{
    adc_code, code_value, RecordField, RecordLayout, FIXED_RECORD_BYTES, FLAG_GROUND_TRUTH, FLAG_MOUNT_POSES,
    FLAG_WHEEL_TICKS, KNOWN_FLAGS, MOUNT_POSE_BYTES, QUATERNION_NORM_TOLERANCE, RECORD_ALIGN_BYTES,
};
pub use stream::{FrameDecoder, FrameEncoder, STREAM_MAGIC};

use chunks::{Chunk, ChunkBuffer};
use header_file::{header_from_json, header_to_json};
use layout::RecordCodec;
pub use reader::{DatasetReader, Frames};
pub use writer::DatasetWriter;
pub(crate) use writer::write_atomic;
use writer::frames_file;

/// The on-disk format version [`DatasetHeader::new`] makes. Version 1 (float32 samples, no compression,
/// no [`Storage`] or ADC steps) is read and written as well.
pub const FORMAT_VERSION: u32 = 2;
/// The oldest format version this code reads and writes.
pub const OLDEST_FORMAT_VERSION: u32 = 1;
/// The `format` tag of `header.json` and of the stream header.
pub const FORMAT_NAME: &str = "echoslam-dataset";
/// File name of the header inside a dataset directory.
pub const HEADER_FILE: &str = "header.json";
/// File name of the frame records inside a dataset directory.
pub const FRAMES_FILE: &str = "frames.bin";
/// File name of the zstd-compressed frame records of a compressed dataset.
pub const COMPRESSED_FRAMES_FILE: &str = "frames.zst";
/// File name of the record a finished writer leaves: frame count and checksums ([`ClosedDataset`]).
pub const CLOSED_FILE: &str = "closed.json";
/// Frames per CRC-32 in `closed.json`: a mismatch names a range this long (about 60 MB of the default run).
pub const CHECKSUM_CHUNK_FRAMES: u64 = 256;

/// What `closed.json` holds: written when a dataset is finished, checked by every reader.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClosedDataset {
    /// Whole frames written.
    pub frames: u64,
    /// Frames covered by each checksum (the last may cover fewer).
    pub chunk_frames: u64,
    /// CRC-32 (IEEE) of each chunk's records, in order.
    pub crc32: Vec<u32>,
}

/// Poses and odometry increments, the math crate's (serialised as they are named there).
pub use echoslam_numerics::{Odometry, Pose2, Pose3};

/// One sensor's echoes in one frame: `channels × samples` samples, row-major (channel-major).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EchoBlock {
    pub channels: usize,
    pub samples: usize,
    pub data: Vec<f32>,
}

/// One sensor as described in the dataset header; every frame's echo block for it has this shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
    /// Name of the sensor mount whose world pose is in each frame (one of `DatasetHeader::mounts`, or
    /// empty when the sensor has no mount pose).
    pub mount: String,
    /// Sample unit, e.g. "V" or "Pa" (relative units are fine; say so).
    pub unit: String,
    /// ADC step (one code) in the sample unit when every sample is an ADC code × this step, else 0.
    /// Format version 2: with [`Storage::adc_codes`] such samples are stored as int16 codes.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub adc_step: f64,
}

fn is_zero(value: &f64) -> bool {
    *value == 0.0
}

/// How the records are stored (format version 2; version 1 is always the default: float32 samples in
/// `frames.bin`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Storage {
    /// Sensors with an [`SensorInfo::adc_step`] keep their samples as int16 codes (lossless: the writer
    /// refuses a sample off the grid); the others stay float32.
    pub adc_codes: bool,
    /// Records in `frames.zst`, one zstd frame per this many records (the last may hold fewer); 0 keeps
    /// them uncompressed in `frames.bin`.
    pub zstd_chunk_frames: u64,
}

impl Storage {
    /// Float32 samples, uncompressed (what format version 1 stores).
    pub const FULL: Storage = Storage { adc_codes: false, zstd_chunk_frames: 0 };
    /// ADC codes as int16, zstd chunks of 16 records (about a second and a half of the default run).
    pub const COMPACT: Storage = Storage { adc_codes: true, zstd_chunk_frames: 16 };
    /// Largest chunk a reader accepts, in records.
    pub const MAX_CHUNK_FRAMES: u64 = 4096;

    fn is_full(&self) -> bool {
        *self == Storage::FULL
    }

    /// True when the records are zstd chunks in `frames.zst`.
    pub fn compressed(&self) -> bool {
        self.zstd_chunk_frames > 0
    }
}

/// Metadata that precedes the frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
    /// How the records are stored (format version 2).
    #[serde(default, skip_serializing_if = "Storage::is_full")]
    pub storage: Storage,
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

impl Frame {
    /// The frame without its echoes: what scoring a run needs (time, odometry, ground truth, mounts),
    /// a few hundred bytes where the echoes are hundreds of kilobytes.
    pub fn motion(&self) -> Frame {
        Frame {
            index: self.index,
            time_s: self.time_s,
            odometry: self.odometry,
            wheel_ticks: self.wheel_ticks,
            ground_truth: self.ground_truth,
            mount_poses: self.mount_poses.clone(),
            echoes: Vec::new(),
        }
    }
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
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
    #[error("frame {index}: {message}")]
    BadFrame { index: u64, message: String },
}

impl DatasetError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        DatasetError::Io {
            path: path.display().to_string(),
            source,
        }
    }

    fn invalid(path: &Path, message: impl Into<String>) -> Self {
        DatasetError::Invalid {
            path: path.display().to_string(),
            message: message.into(),
        }
    }
}

impl EchoBlock {
    /// A block of zeros of the given shape.
    pub fn zeros(channels: usize, samples: usize) -> Self {
        Self {
            channels,
            samples,
            data: vec![0.0; channels * samples],
        }
    }

    /// The samples of one channel (`None` when `channel` is out of range or the block is malformed).
    pub fn channel(&self, channel: usize) -> Option<&[f32]> {
        if channel >= self.channels || self.data.len() != self.channels * self.samples {
            return None;
        }
        Some(&self.data[channel * self.samples..(channel + 1) * self.samples])
    }
}

fn check_finite(field: &str, value: f64) -> Result<(), (String, String)> {
    if value.is_finite() {
        Ok(())
    } else {
        Err((field.to_string(), format!("must be finite, got {value}")))
    }
}

impl DatasetHeader {
    /// A header of the current format version with the given sensors and mounts, no wheel geometry and
    /// empty provenance.
    pub fn new(sensors: Vec<SensorInfo>, mounts: Vec<String>) -> Self {
        Self {
            format_version: FORMAT_VERSION,
            sensors,
            mounts,
            ticks_per_revolution: 0,
            wheel_radius_m: 0.0,
            track_m: 0.0,
            provenance: serde_json::Value::Null,
            storage: Storage::FULL,
        }
    }

    /// Checks that the header is self-consistent; the error names the field (`sensors[1].channels`).
    pub fn validate(&self) -> Result<(), DatasetError> {
        self.check()
            .map_err(|(field, message)| DatasetError::Invalid {
                path: "header".to_string(),
                message: format!("field `{field}`: {message}"),
            })?;
        RecordLayout::for_header(self).map_err(|(field, message)| DatasetError::Invalid {
            path: "header".to_string(),
            message: format!("field `{field}`: {message}"),
        })?;
        Ok(())
    }

    /// The record layout this header implies.
    pub fn record_layout(&self) -> Result<RecordLayout, DatasetError> {
        self.validate()?;
        RecordLayout::for_header(self).map_err(|(field, message)| DatasetError::Invalid {
            path: "header".to_string(),
            message: format!("field `{field}`: {message}"),
        })
    }

    /// Index of the sensor called `name`.
    pub fn sensor_index(&self, name: &str) -> Option<usize> {
        self.sensors.iter().position(|s| s.name == name)
    }

    /// Consistency checks; the error is (field path, message).
    pub(crate) fn check(&self) -> Result<(), (String, String)> {
        if !(OLDEST_FORMAT_VERSION..=FORMAT_VERSION).contains(&self.format_version) {
            return Err((
                "format_version".into(),
                format!(
                    "version {} is not supported (this code knows versions {OLDEST_FORMAT_VERSION}–{FORMAT_VERSION})",
                    self.format_version
                ),
            ));
        }
        if self.format_version < 2 && !self.storage.is_full() {
            return Err(("storage".into(), "needs format_version 2 (version 1 stores float32 samples uncompressed)".into()));
        }
        if self.storage.zstd_chunk_frames > Storage::MAX_CHUNK_FRAMES {
            return Err((
                "storage.zstd_chunk_frames".into(),
                format!("must be at most {}, got {}", Storage::MAX_CHUNK_FRAMES, self.storage.zstd_chunk_frames),
            ));
        }
        for (i, mount) in self.mounts.iter().enumerate() {
            let field = format!("mounts[{i}]");
            check_name(&field, mount)?;
            if self.mounts[..i].contains(mount) {
                return Err((field, format!("duplicate mount name `{mount}`")));
            }
        }
        for (i, s) in self.sensors.iter().enumerate() {
            let f = |name: &str| format!("sensors[{i}].{name}");
            check_name(&f("name"), &s.name)?;
            if self.sensors[..i].iter().any(|o| o.name == s.name) {
                return Err((f("name"), format!("duplicate sensor name `{}`", s.name)));
            }
            if s.kind.is_empty() {
                return Err((f("kind"), "must not be empty".into()));
            }
            check_finite(&f("fs_hz"), s.fs_hz)?;
            if s.fs_hz <= 0.0 {
                return Err((f("fs_hz"), format!("must be > 0 Hz, got {}", s.fs_hz)));
            }
            check_finite(&f("t0_s"), s.t0_s)?;
            if s.channels == 0 {
                return Err((f("channels"), "must be > 0".into()));
            }
            if s.samples == 0 {
                return Err((f("samples"), "must be > 0".into()));
            }
            if s.channel_labels.len() != s.channels {
                return Err((
                    f("channel_labels"),
                    format!(
                        "{} labels for {} channels",
                        s.channel_labels.len(),
                        s.channels
                    ),
                ));
            }
            if s.channel_centre_hz.len() != s.channels {
                return Err((
                    f("channel_centre_hz"),
                    format!(
                        "{} values for {} channels",
                        s.channel_centre_hz.len(),
                        s.channels
                    ),
                ));
            }
            for (c, hz) in s.channel_centre_hz.iter().enumerate() {
                let field = format!("sensors[{i}].channel_centre_hz[{c}]");
                check_finite(&field, *hz)?;
                if *hz < 0.0 {
                    return Err((field, format!("must be >= 0 Hz, got {hz}")));
                }
            }
            check_finite(&f("adc_step"), s.adc_step)?;
            if s.adc_step < 0.0 {
                return Err((f("adc_step"), format!("must be >= 0 (0 = not an ADC grid), got {}", s.adc_step)));
            }
            if s.adc_step > 0.0 && self.format_version < 2 {
                return Err((f("adc_step"), "needs format_version 2".into()));
            }
            if !s.mount.is_empty() && !self.mounts.contains(&s.mount) {
                return Err((
                    f("mount"),
                    format!("`{}` is not one of the mounts {:?}", s.mount, self.mounts),
                ));
            }
        }
        for (field, value) in [
            ("wheel_radius_m", self.wheel_radius_m),
            ("track_m", self.track_m),
        ] {
            check_finite(field, value)?;
            if value < 0.0 {
                return Err((
                    field.into(),
                    format!("must be >= 0 m (0 = unknown), got {value}"),
                ));
            }
        }
        Ok(())
    }
}

/// Names become numpy field names (`echo.<name>`): printable, no dots or whitespace.
fn check_name(field: &str, name: &str) -> Result<(), (String, String)> {
    if name.is_empty() {
        return Err((field.to_string(), "must not be empty".into()));
    }
    if name
        .chars()
        .any(|c| c.is_whitespace() || c.is_control() || c == '.')
    {
        return Err((
            field.to_string(),
            format!("`{name}` must not contain whitespace, control characters or `.`"),
        ));
    }
    Ok(())
}

impl Frame {
    /// Checks the frame against `header`: finite time, odometry, ground truth and mount poses (unit
    /// quaternions), one echo block per sensor with the header's shape, and finite samples. The error
    /// names the frame, and the sensor, channel and sample at fault.
    pub fn validate(&self, header: &DatasetHeader) -> Result<(), DatasetError> {
        let bad = |message: String| DatasetError::BadFrame {
            index: self.index,
            message,
        };
        if !self.time_s.is_finite() {
            return Err(bad(format!("time_s must be finite, got {}", self.time_s)));
        }
        let o = &self.odometry;
        for (name, v) in [("dx_m", o.dx_m), ("dy_m", o.dy_m), ("dyaw_rad", o.dyaw_rad)] {
            if !v.is_finite() {
                return Err(bad(format!("odometry.{name} must be finite, got {v}")));
            }
        }
        if let Some(gt) = &self.ground_truth {
            for (name, v) in [("x_m", gt.x_m), ("y_m", gt.y_m), ("yaw_rad", gt.yaw_rad)] {
                if !v.is_finite() {
                    return Err(bad(format!("ground_truth.{name} must be finite, got {v}")));
                }
            }
        }
        if !self.mount_poses.is_empty() && self.mount_poses.len() != header.mounts.len() {
            return Err(bad(format!(
                "{} mount poses, but the header names {} mounts (give all or none)",
                self.mount_poses.len(),
                header.mounts.len()
            )));
        }
        for (pose, name) in self.mount_poses.iter().zip(&header.mounts) {
            if pose
                .position_m
                .iter()
                .chain(&pose.rotation_wxyz)
                .any(|v| !v.is_finite())
            {
                return Err(bad(format!(
                    "mount pose `{name}` has a non-finite value: {pose:?}"
                )));
            }
            let norm = pose.rotation_wxyz.iter().map(|q| q * q).sum::<f64>().sqrt();
            if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                return Err(bad(format!(
                    "mount pose `{name}`: quaternion norm {norm} is not 1"
                )));
            }
        }
        if self.echoes.len() != header.sensors.len() {
            return Err(bad(format!(
                "{} echo blocks, but the header names {} sensors",
                self.echoes.len(),
                header.sensors.len()
            )));
        }
        for (block, sensor) in self.echoes.iter().zip(&header.sensors) {
            if block.channels != sensor.channels || block.samples != sensor.samples {
                return Err(bad(format!(
                    "sensor `{}`: echo block is {} channels × {} samples, the header says {} × {}",
                    sensor.name, block.channels, block.samples, sensor.channels, sensor.samples
                )));
            }
            if block.data.len() != block.channels * block.samples {
                return Err(bad(format!(
                    "sensor `{}`: echo block holds {} samples, expected {} channels × {} samples = {}",
                    sensor.name,
                    block.data.len(),
                    block.channels,
                    block.samples,
                    block.channels * block.samples
                )));
            }
            if let Some(k) = block.data.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "sensor `{}` channel {} sample {}: value {} is not finite",
                    sensor.name,
                    k / block.samples,
                    k % block.samples,
                    block.data[k]
                )));
            }
        }
        Ok(())
    }
}

/// Checks the index sequence and time order of consecutive frames (shared by file and stream writers).
#[derive(Clone, Debug, Default)]
pub(crate) struct FrameOrder {
    next_index: u64,
    last_time_s: Option<f64>,
}

impl FrameOrder {
    pub fn check(&self, frame: &Frame) -> Result<(), DatasetError> {
        if frame.index != self.next_index {
            return Err(DatasetError::BadFrame {
                index: frame.index,
                message: format!("index out of sequence: expected frame {}", self.next_index),
            });
        }
        if let Some(last) = self.last_time_s {
            if frame.time_s < last {
                return Err(DatasetError::BadFrame {
                    index: frame.index,
                    message: format!(
                        "time_s {} is before the previous frame's {last}",
                        frame.time_s
                    ),
                });
            }
        }
        Ok(())
    }

    pub fn advance(&mut self, frame: &Frame) {
        self.next_index = frame.index + 1;
        self.last_time_s = Some(frame.time_s);
    }

    pub fn count(&self) -> u64 {
        self.next_index
    }
}

#[cfg(test)]
mod tests;
