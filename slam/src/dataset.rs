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
mod stream;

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
pub(crate) struct Sequence {
    next_index: u64,
    last_time_s: Option<f64>,
}

impl Sequence {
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

/// Writes `contents` to `path` atomically: a temporary file in the same directory, fsync, rename,
/// then fsync of the directory (where the platform allows it).
pub(crate) fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), std::io::Error> {
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{file_name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result?;
    if let Some(dir) = path.parent() {
        // Directory fsync makes the rename durable on POSIX; not all platforms can open a directory.
        if let Ok(d) = File::open(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        }) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// The file in a dataset directory that holds the records of `header`'s dataset.
fn frames_file(header: &DatasetHeader) -> &'static str {
    if header.storage.compressed() {
        COMPRESSED_FRAMES_FILE
    } else {
        FRAMES_FILE
    }
}

/// Bytes free to an unprivileged writer on the disk holding `path`, where the platform tells.
fn free_disk_bytes(path: &Path) -> Option<u64> {
    #[cfg(unix)]
    {
        let stat = rustix::fs::statvfs(path).ok()?;
        Some(stat.f_bavail.saturating_mul(stat.f_frsize))
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        None
    }
}

/// Writes a dataset directory frame by frame.
///
/// `create` writes `header.json` atomically and an empty `frames.bin`; each [`append`](Self::append)
/// validates the frame, writes its whole record with one `write_all` and flushes it to the OS, so a
/// crash leaves whole records plus at most one partial record. A compressed dataset (`frames.zst`) is
/// written a whole chunk at a time instead, so a crash loses at most the chunk being filled.
/// [`finish`](Self::finish) writes the last chunk and fsyncs.
#[derive(Debug)]
pub struct DatasetWriter {
    frames_path: PathBuf,
    file: File,
    codec: RecordCodec,
    /// The records of the chunk being filled, for a compressed dataset.
    chunk: Option<ChunkBuffer>,
    sequence: Sequence,
    record: Vec<u8>,
    /// Set when a write failed part-way: later records would be misaligned, so appends are refused.
    poisoned: bool,
    /// CRC-32 of the current chunk's records and of the chunks before it.
    chunk_crc: crc32fast::Hasher,
    crc32: Vec<u32>,
    /// Free disk space an append must leave, bytes, and the setting that asks it (0: not checked).
    disk_reserve: (u64, &'static str),
}

impl DatasetWriter {
    /// Creates a dataset in `dir` (created if missing); refuses a directory that already holds a
    /// `header.json` or `frames.bin`.
    pub fn create(dir: impl AsRef<Path>, header: &DatasetHeader) -> Result<Self, DatasetError> {
        Self::create_impl(dir.as_ref(), header, false)
    }

    /// Like [`create`](Self::create), but replaces an existing dataset in `dir`.
    pub fn create_overwrite(
        dir: impl AsRef<Path>,
        header: &DatasetHeader,
    ) -> Result<Self, DatasetError> {
        Self::create_impl(dir.as_ref(), header, true)
    }

    fn create_impl(
        dir: &Path,
        header: &DatasetHeader,
        overwrite: bool,
    ) -> Result<Self, DatasetError> {
        let header_path = dir.join(HEADER_FILE);
        let frames_path = dir.join(frames_file(header));
        let closed_path = dir.join(CLOSED_FILE);
        let other_frames_path = dir.join(if header.storage.compressed() { FRAMES_FILE } else { COMPRESSED_FRAMES_FILE });
        header.check().map_err(|(field, message)| {
            DatasetError::invalid(&header_path, format!("field `{field}`: {message}"))
        })?;
        let codec = RecordCodec::new(header.clone()).map_err(|(field, message)| {
            DatasetError::invalid(&header_path, format!("field `{field}`: {message}"))
        })?;
        let text = header_to_json(&codec).map_err(|e| {
            DatasetError::invalid(&header_path, format!("cannot serialise header: {e}"))
        })?;
        fs::create_dir_all(dir).map_err(|e| DatasetError::io(dir, e))?;
        if !overwrite {
            for p in [&header_path, &frames_path, &closed_path, &other_frames_path] {
                if p.exists() {
                    return Err(DatasetError::invalid(
                        p,
                        "already exists: the directory holds a dataset (use create_overwrite to replace it)",
                    ));
                }
            }
        } else {
            // Remove the old closing record and records first so a crash never pairs the new header with
            // old records, or new records with the old closing record.
            for p in [&closed_path, &frames_path, &other_frames_path] {
                if p.exists() {
                    fs::remove_file(p).map_err(|e| DatasetError::io(p, e))?;
                }
            }
        }
        write_atomic(&header_path, text.as_bytes())
            .map_err(|e| DatasetError::io(&header_path, e))?;
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&frames_path)
            .map_err(|e| DatasetError::io(&frames_path, e))?;
        let chunk = header.storage.compressed().then(|| ChunkBuffer::new(header.storage.zstd_chunk_frames));
        Ok(Self {
            frames_path,
            file,
            codec,
            chunk,
            sequence: Sequence::default(),
            record: Vec::new(),
            poisoned: false,
            chunk_crc: crc32fast::Hasher::new(),
            crc32: Vec::new(),
            disk_reserve: (0, ""),
        })
    }

    /// Refuses appends that would leave less than `bytes` free on the dataset's disk, naming `setting`
    /// (the config field that asks it) in the error: a run that writes for ever stops before the disk
    /// is full, its frames so far readable. Not checked where free space cannot be read (non-Unix).
    pub fn set_disk_reserve(&mut self, bytes: u64, setting: &'static str) {
        self.disk_reserve = (bytes, setting);
    }

    /// Checks that writing `len` more bytes, the records from frame `first` on, leaves the disk
    /// reserve free.
    fn check_disk_reserve(&self, len: usize, first: u64) -> Result<(), DatasetError> {
        let (reserve, setting) = self.disk_reserve;
        if reserve == 0 || len == 0 {
            return Ok(());
        }
        let Some(free) = free_disk_bytes(&self.frames_path) else { return Ok(()) };
        if free >= reserve.saturating_add(len as u64) {
            return Ok(());
        }
        let gb = |b: u64| b as f64 / 1e9;
        Err(DatasetError::invalid(
            &self.frames_path,
            format!(
                "the disk has {:.2} GB free, less than the {:.2} GB reserve `{setting}` keeps free: frames from {first} on are not written (the {first} before are readable)",
                gb(free),
                gb(reserve),
            ),
        ))
    }

    /// The header being written.
    pub fn header(&self) -> &DatasetHeader {
        &self.codec.header
    }

    /// The record layout being written.
    pub fn layout(&self) -> &RecordLayout {
        &self.codec.layout
    }

    /// Frames written so far.
    pub fn len(&self) -> u64 {
        self.sequence.count()
    }

    /// True before the first frame.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Validates `frame` (shapes, finite values, index = frames written so far, time not decreasing) and
    /// appends its record. An invalid frame writes nothing and the writer stays usable.
    pub fn append(&mut self, frame: &Frame) -> Result<(), DatasetError> {
        if self.poisoned {
            return Err(DatasetError::invalid(
                &self.frames_path,
                "an earlier write failed part-way; no further frames can be appended",
            ));
        }
        self.sequence.check(frame)?;
        self.codec.encode(frame, &mut self.record)?;
        if self.chunk.is_none() {
            self.check_disk_reserve(self.record.len(), self.len())?;
        }
        let written = match &mut self.chunk {
            None => self.file.write_all(&self.record).and_then(|_| self.file.flush()),
            Some(chunk) => match chunk.push(&self.record) {
                Ok(Some(compressed)) => {
                    let first = (self.len() + 1).saturating_sub(self.codec.header.storage.zstd_chunk_frames);
                    if let Err(e) = self.check_disk_reserve(compressed.len(), first) {
                        // The chunk's records are gone with it: later records would leave a gap.
                        self.poisoned = true;
                        return Err(e);
                    }
                    self.file.write_all(&compressed).and_then(|_| self.file.flush())
                }
                Ok(None) => Ok(()),
                Err(e) => Err(e),
            },
        };
        if let Err(e) = written {
            self.poisoned = true;
            return Err(DatasetError::io(&self.frames_path, e));
        }
        self.sequence.advance(frame);
        self.chunk_crc.update(&self.record);
        if self.len() % CHECKSUM_CHUNK_FRAMES == 0 {
            let full = std::mem::replace(&mut self.chunk_crc, crc32fast::Hasher::new());
            self.crc32.push(full.finalize());
        }
        Ok(())
    }

    /// Forces the records written so far to stable storage (fsync).
    pub fn sync(&mut self) -> Result<(), DatasetError> {
        self.file
            .sync_all()
            .map_err(|e| DatasetError::io(&self.frames_path, e))
    }

    /// Syncs the records, then writes `closed.json` (frame count and checksums) atomically; returns the
    /// number of frames written. A writer dropped without it leaves a dataset that readers call unfinished.
    pub fn finish(mut self) -> Result<u64, DatasetError> {
        if self.poisoned {
            return Err(DatasetError::invalid(&self.frames_path, "an earlier write failed part-way; the dataset is left unfinished"));
        }
        if let Some(chunk) = &mut self.chunk {
            let last = chunk.flush().and_then(|compressed| match compressed {
                Some(bytes) => self.file.write_all(&bytes).and_then(|_| self.file.flush()),
                None => Ok(()),
            });
            last.map_err(|e| DatasetError::io(&self.frames_path, e))?;
        }
        self.sync()?;
        let mut crc32 = std::mem::take(&mut self.crc32);
        if self.len() % CHECKSUM_CHUNK_FRAMES != 0 {
            crc32.push(std::mem::replace(&mut self.chunk_crc, crc32fast::Hasher::new()).finalize());
        }
        let closed = ClosedDataset { frames: self.len(), chunk_frames: CHECKSUM_CHUNK_FRAMES, crc32 };
        let path = self.frames_path.with_file_name(CLOSED_FILE);
        let mut text = serde_json::to_string(&closed)
            .map_err(|e| DatasetError::invalid(&path, format!("cannot serialise: {e}")))?;
        text.push('\n');
        write_atomic(&path, text.as_bytes()).map_err(|e| DatasetError::io(&path, e))?;
        Ok(closed.frames)
    }
}

impl Drop for DatasetWriter {
    /// A writer dropped unfinished (its run stopped on an error) still writes the records of the chunk
    /// being filled, so every frame appended is on disk; the dataset stays unclosed. A crash, which runs
    /// no destructor, loses at most that chunk.
    fn drop(&mut self) {
        if self.poisoned {
            return;
        }
        if let Some(chunk) = &mut self.chunk {
            if let Ok(Some(bytes)) = chunk.flush() {
                if self.check_disk_reserve(bytes.len(), 0).is_ok() {
                    let _ = self.file.write_all(&bytes).and_then(|_| self.file.flush());
                }
            }
        }
    }
}

/// Reads a dataset directory; another process may be appending to it at the same time (see
/// [`refresh`](Self::refresh)).
#[derive(Debug)]
pub struct DatasetReader {
    frames_path: PathBuf,
    codec: RecordCodec,
    file: Mutex<File>,
    len: u64,
    truncated_bytes: u64,
    /// The zstd chunks of a compressed dataset, in order (empty for `frames.bin`).
    chunks: Vec<Chunk>,
    /// `closed.json`, when the writer finished (checked against the records at `open`).
    closed: Option<ClosedDataset>,
}

impl DatasetReader {
    /// Opens the dataset in `dir`: parses and validates `header.json` (format, version, every field, and
    /// that `record_layout` matches the sensors and mounts) and counts the whole records of `frames.bin`
    /// (or the whole chunks of `frames.zst`).
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let dir = dir.as_ref();
        let header_path = dir.join(HEADER_FILE);
        let text =
            echoslam_numerics::input::read_to_string(&header_path).map_err(|e| DatasetError::io(&header_path, e))?;
        let codec = header_from_json(&text, &header_path.display().to_string())?;
        let frames_path = dir.join(frames_file(&codec.header));
        let file = File::open(&frames_path).map_err(|e| DatasetError::io(&frames_path, e))?;
        let closed_path = dir.join(CLOSED_FILE);
        let closed = match fs::read_to_string(&closed_path) {
            Ok(text) => Some(
                serde_json::from_str::<ClosedDataset>(&text)
                    .map_err(|e| DatasetError::invalid(&closed_path, format!("not a closing record: {e}")))?,
            ),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(DatasetError::io(&closed_path, e)),
        };
        let mut reader = Self {
            frames_path,
            codec,
            file: Mutex::new(file),
            len: 0,
            truncated_bytes: 0,
            chunks: Vec::new(),
            closed,
        };
        reader.refresh()?;
        if let Some(closed) = &reader.closed {
            let expected_chunks = closed.frames.div_ceil(closed.chunk_frames.max(1));
            if closed.chunk_frames == 0 || closed.crc32.len() as u64 != expected_chunks {
                return Err(DatasetError::invalid(
                    &closed_path,
                    format!(
                        "{} checksums of {} frames each for {} frames: the closing record is damaged",
                        closed.crc32.len(),
                        closed.chunk_frames,
                        closed.frames
                    ),
                ));
            }
            if closed.frames != reader.len || reader.truncated_bytes != 0 {
                return Err(DatasetError::invalid(
                    &reader.frames_path,
                    format!(
                        "holds {} whole frames and {} bytes more, but {CLOSED_FILE} says {} frames were written: \
                         the records changed after the dataset was closed",
                        reader.len, reader.truncated_bytes, closed.frames
                    ),
                ));
            }
        }
        Ok(reader)
    }

    /// The closing record, when the writer finished.
    pub fn closed(&self) -> Option<&ClosedDataset> {
        self.closed.as_ref()
    }

    /// The user-facing note about a dataset its writer never closed (interrupted, or still writing).
    pub fn unfinished_notice(&self) -> Option<String> {
        self.closed.is_none().then(|| {
            format!(
                "dataset was not closed (no {CLOSED_FILE}: its writer was interrupted or is still writing); \
                 its {} whole frames are read unchecked",
                self.len
            )
        })
    }

    /// Re-reads the size of `frames.bin` (a writer may have appended; for `frames.zst`, the chunks after
    /// the last one known) and returns the number of whole records.
    pub fn refresh(&mut self) -> Result<u64, DatasetError> {
        if self.codec.header.storage.compressed() {
            let (offset, first) = self.chunks.last().map_or((0, 0), |c| (c.end(), c.first_record + c.records));
            let file = self.file.get_mut().map_err(|_| DatasetError::invalid(&self.frames_path, "file handle lock poisoned"))?;
            let scan = chunks::scan(
                file,
                &self.frames_path,
                offset,
                first,
                self.codec.record_bytes() as u64,
                self.codec.header.storage.zstd_chunk_frames,
            )?;
            self.chunks.extend(scan.chunks);
            self.len = self.chunks.last().map_or(0, |c| c.first_record + c.records);
            self.truncated_bytes = scan.trailing_bytes;
            return Ok(self.len);
        }
        let size = fs::metadata(&self.frames_path)
            .map_err(|e| DatasetError::io(&self.frames_path, e))?
            .len();
        let record = self.codec.record_bytes() as u64;
        self.len = size / record;
        self.truncated_bytes = size % record;
        Ok(self.len)
    }

    /// The header.
    pub fn header(&self) -> &DatasetHeader {
        &self.codec.header
    }

    /// The record layout.
    pub fn layout(&self) -> &RecordLayout {
        &self.codec.layout
    }

    /// Number of whole records (as of the last `open` / `refresh`).
    pub fn len(&self) -> u64 {
        self.len
    }

    /// True when there is no whole record.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes of a trailing partial record or chunk (an interrupted write), which readers ignore.
    pub fn truncated_bytes(&self) -> u64 {
        self.truncated_bytes
    }

    /// The user-facing note about a trailing partial record, when there is one.
    pub fn truncation_notice(&self) -> Option<String> {
        (self.truncated_bytes > 0).then(|| {
            format!(
                "dataset has {} whole frames; a trailing partial {} of {} bytes (interrupted write) is ignored",
                self.len,
                if self.chunks.is_empty() && !self.codec.header.storage.compressed() { "frame" } else { "chunk" },
                self.truncated_bytes
            )
        })
    }

    /// Frame `i` (0-based), validated. A single frame is not checked against `closed.json` (its checksum
    /// covers 256 records); [`frames`](Self::frames) and [`read_all`](Self::read_all) check every chunk.
    pub fn frame(&self, i: u64) -> Result<Frame, DatasetError> {
        self.frame_through(i, &mut None)
    }

    /// The frames at `indices` (each below [`len`](Self::len)), one at a time and validated like
    /// [`frame`](Self::frame): a chunk is decompressed once for the run of indices that fall in it, so
    /// picking frames spread along a run costs no more than reading their chunks.
    pub fn frames_at<'a>(&'a self, indices: impl IntoIterator<Item = u64> + 'a) -> impl Iterator<Item = Result<Frame, DatasetError>> + 'a {
        let mut last_chunk = None;
        indices.into_iter().map(move |i| self.frame_through(i, &mut last_chunk))
    }

    /// Frame `i`, with the last chunk decompressed (its index and records) kept in `last_chunk`.
    fn frame_through(&self, i: u64, last_chunk: &mut Option<(usize, Vec<u8>)>) -> Result<Frame, DatasetError> {
        if i >= self.len {
            return Err(DatasetError::invalid(
                &self.frames_path,
                format!(
                    "frame {i} requested, but the dataset has {} whole frames",
                    self.len
                ),
            ));
        }
        let record = self.codec.record_bytes();
        let mut file = self
            .file
            .lock()
            .map_err(|_| DatasetError::invalid(&self.frames_path, "file handle lock poisoned"))?;
        if !self.chunks.is_empty() {
            let c = self.chunks.partition_point(|c| c.first_record + c.records <= i);
            let chunk = &self.chunks[c];
            if last_chunk.as_ref().is_none_or(|(held, _)| *held != c) {
                *last_chunk = Some((c, chunks::read_chunk(&mut file, &self.frames_path, chunk, record as u64)?));
            }
            drop(file);
            let records = &last_chunk.as_ref().expect("chunk just read").1;
            let start = (i - chunk.first_record) as usize * record;
            return self.codec.decode(&records[start..start + record], i);
        }
        let mut bytes = vec![0u8; record];
        file.seek(SeekFrom::Start(i * record as u64))
            .and_then(|_| file.read_exact(&mut bytes))
            .map_err(|e| DatasetError::io(&self.frames_path, e))?;
        drop(file);
        self.codec.decode(&bytes, i)
    }

    /// All whole frames in order, read sequentially through a buffer of their own.
    pub fn frames(&self) -> Frames<'_> {
        let compressed = self.codec.header.storage.compressed();
        let file = File::open(&self.frames_path)
            .map(|f| match compressed {
                false => RecordSource::Plain(BufReader::with_capacity(1 << 20, f)),
                true => RecordSource::Chunks { file: f, chunk: 0, records: Vec::new(), position: 0 },
            })
            .map_err(|e| DatasetError::io(&self.frames_path, e));
        Frames {
            reader: self,
            file: Some(file),
            next: 0,
            record: vec![0u8; self.codec.record_bytes()],
            chunk_crc: crc32fast::Hasher::new(),
        }
    }

    /// The whole dataset (all whole frames) in memory.
    pub fn read_all(&self) -> Result<Dataset, DatasetError> {
        let frames = self.frames().collect::<Result<Vec<_>, _>>()?;
        Ok(Dataset {
            header: self.codec.header.clone(),
            frames,
        })
    }
}

/// Iterator over the frames of a [`DatasetReader`]; stops after the first error.
pub struct Frames<'a> {
    reader: &'a DatasetReader,
    file: Option<Result<RecordSource, DatasetError>>,
    next: u64,
    record: Vec<u8>,
    /// CRC-32 of the current chunk's records so far (checked against `closed.json` at its end).
    chunk_crc: crc32fast::Hasher,
}

impl Iterator for Frames<'_> {
    type Item = Result<Frame, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.reader.len {
            return None;
        }
        let file = match self.file.take()? {
            Ok(f) => f,
            Err(e) => return Some(Err(e)),
        };
        let mut file = file;
        if let Err(e) = file.read_record(self.reader, &mut self.record) {
            return Some(Err(e));
        }
        if let Some(closed) = &self.reader.closed {
            self.chunk_crc.update(&self.record);
            let read = self.next + 1;
            if read % closed.chunk_frames == 0 || read == closed.frames {
                let chunk = (self.next / closed.chunk_frames) as usize;
                let found = std::mem::replace(&mut self.chunk_crc, crc32fast::Hasher::new()).finalize();
                if found != closed.crc32[chunk] {
                    let first = chunk as u64 * closed.chunk_frames;
                    return Some(Err(DatasetError::invalid(
                        &self.reader.frames_path,
                        format!(
                            "frames {first}–{}: checksum {found:08x}, {CLOSED_FILE} says {:08x}: the records changed \
                             after they were written",
                            self.next, closed.crc32[chunk]
                        ),
                    )));
                }
            }
        }
        let result = self.reader.codec.decode(&self.record, self.next);
        if result.is_ok() {
            self.file = Some(Ok(file));
            self.next += 1;
        }
        Some(result)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = usize::try_from(self.reader.len.saturating_sub(self.next)).unwrap_or(usize::MAX);
        (0, Some(left))
    }
}

/// Where [`Frames`] reads its records from.
enum RecordSource {
    Plain(BufReader<File>),
    /// The chunks of `frames.zst`: the index of the next chunk, and the current one's records with the
    /// byte position of the next record in them.
    Chunks { file: File, chunk: usize, records: Vec<u8>, position: usize },
}

impl RecordSource {
    /// Reads the next record into `out` (one record long).
    fn read_record(&mut self, reader: &DatasetReader, out: &mut [u8]) -> Result<(), DatasetError> {
        match self {
            RecordSource::Plain(file) => file.read_exact(out).map_err(|e| DatasetError::io(&reader.frames_path, e)),
            RecordSource::Chunks { file, chunk, records, position } => {
                if *position >= records.len() {
                    let next = reader.chunks.get(*chunk).ok_or_else(|| {
                        DatasetError::invalid(&reader.frames_path, "fewer chunks than frames (file changed while reading)")
                    })?;
                    *records = chunks::read_chunk(file, &reader.frames_path, next, out.len() as u64)?;
                    *chunk += 1;
                    *position = 0;
                }
                out.copy_from_slice(&records[*position..*position + out.len()]);
                *position += out.len();
                Ok(())
            }
        }
    }
}

impl Dataset {
    /// Reads the dataset in `dir` (whole frames only; use [`DatasetReader`] to learn of a partial one).
    pub fn load(dir: impl AsRef<Path>) -> Result<Self, DatasetError> {
        DatasetReader::open(dir)?.read_all()
    }

    /// Writes the dataset to `dir`; refuses a directory that already holds a dataset.
    pub fn save(&self, dir: impl AsRef<Path>) -> Result<(), DatasetError> {
        let mut w = DatasetWriter::create(dir, &self.header)?;
        self.frames.iter().try_for_each(|f| w.append(f))?;
        w.finish().map(|_| ())
    }

    /// Writes the dataset to `dir`, replacing a dataset already there.
    pub fn save_overwrite(&self, dir: impl AsRef<Path>) -> Result<(), DatasetError> {
        let mut w = DatasetWriter::create_overwrite(dir, &self.header)?;
        self.frames.iter().try_for_each(|f| w.append(f))?;
        w.finish().map(|_| ())
    }

    /// Ground-truth poses with their times, for the frames that have one.
    pub fn ground_truth(&self) -> Vec<crate::eval::StampedPose2> {
        self.frames
            .iter()
            .filter_map(|f| {
                f.ground_truth.map(|pose| crate::eval::StampedPose2 {
                    time_s: f.time_s,
                    pose,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
