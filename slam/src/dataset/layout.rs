//! The fixed-size little-endian frame record: its layout (derived from the header alone) and the codec
//! that turns a [`Frame`] into record bytes and back, validating both ways.

use serde::{Deserialize, Serialize};

use super::{DatasetError, DatasetHeader, EchoBlock, Frame, Odometry, Pose2, Pose3};

/// Bit 0 of `flags`: the ground-truth fields hold a pose (otherwise they are NaN).
pub const FLAG_GROUND_TRUTH: u32 = 1 << 0;
/// Bit 1 of `flags`: the wheel-tick fields hold cumulative encoder ticks (otherwise they are 0).
pub const FLAG_WHEEL_TICKS: u32 = 1 << 1;
/// Bit 2 of `flags`: the mount-pose fields hold world poses (otherwise they are NaN).
pub const FLAG_MOUNT_POSES: u32 = 1 << 2;
/// Every flag bit this format version defines; readers refuse records with other bits set.
pub const KNOWN_FLAGS: u32 = FLAG_GROUND_TRUTH | FLAG_WHEEL_TICKS | FLAG_MOUNT_POSES;

/// Bytes of the fixed part of a record (index … ground truth), before the mount poses.
pub const FIXED_RECORD_BYTES: usize = 88;
/// Bytes of one mount pose: position (3 × f64) and quaternion w, x, y, z (4 × f64).
pub const MOUNT_POSE_BYTES: usize = 56;
/// Records are padded to a multiple of this many bytes so every f64 stays 8-byte aligned.
pub const RECORD_ALIGN_BYTES: usize = 8;
/// Largest record this reader accepts (guards against absurd shapes in a corrupt header).
pub const MAX_RECORD_BYTES: usize = 1 << 30;
/// A mount quaternion whose norm differs from 1 by more than this is refused.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-4;

/// One named field of the frame record, in numpy terms.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordField {
    /// Field name, e.g. `time_s`, `mount_pose.radar_tx`, `echo.radar`.
    pub name: String,
    /// numpy dtype string: `<u8`, `<u4`, `<i8`, `<f8`, `<f4`, `<i2` (ADC codes) or `|u1` (padding).
    pub dtype: String,
    /// numpy shape; empty for a scalar.
    pub shape: Vec<usize>,
    /// Byte offset of the field from the start of the record.
    pub offset: usize,
}

impl RecordField {
    fn new(name: impl Into<String>, dtype: &str, shape: Vec<usize>, offset: usize) -> Self {
        Self {
            name: name.into(),
            dtype: dtype.to_string(),
            shape,
            offset,
        }
    }

    /// Bytes this field occupies.
    pub fn bytes(&self) -> usize {
        let element = match self.dtype.as_str() {
            "<u8" | "<i8" | "<f8" => 8,
            "<u4" | "<f4" => 4,
            "<i2" => 2,
            _ => 1,
        };
        element * self.shape.iter().product::<usize>()
    }
}

/// The byte layout of one frame record, as written to `header.json` under `record_layout`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordLayout {
    /// Always `little`.
    pub byte_order: String,
    /// Bytes of one record (numpy `itemsize`).
    pub record_bytes: usize,
    /// The fields in record order, padding included, so `np.dtype([(name, dtype, shape), ...])` matches.
    pub fields: Vec<RecordField>,
}

impl RecordLayout {
    /// The layout that a header implies. Errors name the header field whose shape makes the record too
    /// large.
    pub(crate) fn for_header(header: &DatasetHeader) -> Result<Self, (String, String)> {
        let mut fields = vec![
            RecordField::new("index", "<u8", vec![], 0),
            RecordField::new("time_s", "<f8", vec![], 8),
            RecordField::new("flags", "<u4", vec![], 16),
            RecordField::new("reserved", "<u4", vec![], 20),
            RecordField::new("odometry_dx_m", "<f8", vec![], 24),
            RecordField::new("odometry_dy_m", "<f8", vec![], 32),
            RecordField::new("odometry_dyaw_rad", "<f8", vec![], 40),
            RecordField::new("wheel_ticks", "<i8", vec![2], 48),
            RecordField::new("ground_truth_x_m", "<f8", vec![], 64),
            RecordField::new("ground_truth_y_m", "<f8", vec![], 72),
            RecordField::new("ground_truth_yaw_rad", "<f8", vec![], 80),
        ];
        let mut offset = FIXED_RECORD_BYTES;
        for mount in &header.mounts {
            fields.push(RecordField::new(
                format!("mount_pose.{mount}"),
                "<f8",
                vec![7],
                offset,
            ));
            offset += MOUNT_POSE_BYTES;
        }
        for (i, sensor) in header.sensors.iter().enumerate() {
            let (dtype, sample_bytes) = if stores_codes(header, i) { ("<i2", 2) } else { ("<f4", 4) };
            let bytes = sensor
                .channels
                .checked_mul(sensor.samples)
                .and_then(|n| n.checked_mul(sample_bytes))
                .filter(|&b| b <= MAX_RECORD_BYTES)
                .ok_or_else(|| {
                    (
                        format!("sensors[{i}]"),
                        format!(
                            "{} channels × {} samples make a record larger than {} bytes",
                            sensor.channels, sensor.samples, MAX_RECORD_BYTES
                        ),
                    )
                })?;
            fields.push(RecordField::new(
                format!("echo.{}", sensor.name),
                dtype,
                vec![sensor.channels, sensor.samples],
                offset,
            ));
            offset += bytes;
            if offset > MAX_RECORD_BYTES {
                return Err((
                    format!("sensors[{i}]"),
                    format!("the record grows beyond {MAX_RECORD_BYTES} bytes"),
                ));
            }
        }
        let padding = (RECORD_ALIGN_BYTES - offset % RECORD_ALIGN_BYTES) % RECORD_ALIGN_BYTES;
        if padding > 0 {
            fields.push(RecordField::new(
                "reserved_end",
                "|u1",
                vec![padding],
                offset,
            ));
            offset += padding;
        }
        Ok(Self {
            byte_order: "little".to_string(),
            record_bytes: offset,
            fields,
        })
    }

    /// The field called `name`.
    pub fn field(&self, name: &str) -> Option<&RecordField> {
        self.fields.iter().find(|f| f.name == name)
    }
}

/// True when sensor `i`'s samples are stored as int16 ADC codes.
pub(crate) fn stores_codes(header: &DatasetHeader, i: usize) -> bool {
    header.storage.adc_codes && header.sensors[i].adc_step > 0.0
}

/// The int16 code of `value` on the grid of `step`, when `value` is exactly a code × step (−0 counts as
/// 0), read back as `(code as f64 * step) as f32`.
pub fn adc_code(value: f32, step: f64) -> Option<i16> {
    let code = (value as f64 / step).round();
    if !(f64::from(i16::MIN)..=f64::from(i16::MAX)).contains(&code) {
        return None;
    }
    let code = code as i16;
    (code_value(code, step) == value).then_some(code)
}

/// The sample an int16 code stands for.
pub fn code_value(code: i16, step: f64) -> f32 {
    (f64::from(code) * step) as f32
}

/// Encodes and decodes records of one header; shared by the file writer/reader and the streams.
#[derive(Clone, Debug)]
pub(crate) struct RecordCodec {
    pub header: DatasetHeader,
    pub layout: RecordLayout,
}

fn put_f64(out: &mut [u8], offset: usize, value: f64) {
    out[offset..offset + 8].copy_from_slice(&value.to_le_bytes());
}

fn get_f64(bytes: &[u8], offset: usize) -> f64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&bytes[offset..offset + 8]);
    f64::from_le_bytes(b)
}

fn get_u64(bytes: &[u8], offset: usize) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&bytes[offset..offset + 8]);
    u64::from_le_bytes(b)
}

fn get_i64(bytes: &[u8], offset: usize) -> i64 {
    get_u64(bytes, offset) as i64
}

fn get_u32(bytes: &[u8], offset: usize) -> u32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(&bytes[offset..offset + 4]);
    u32::from_le_bytes(b)
}

impl RecordCodec {
    /// A codec for a header already validated by [`DatasetHeader::validate`].
    pub fn new(header: DatasetHeader) -> Result<Self, (String, String)> {
        let layout = RecordLayout::for_header(&header)?;
        Ok(Self { header, layout })
    }

    pub fn record_bytes(&self) -> usize {
        self.layout.record_bytes
    }

    /// Validates `frame` against the header and writes its record into `out` (resized to one record).
    pub fn encode(&self, frame: &Frame, out: &mut Vec<u8>) -> Result<(), DatasetError> {
        frame.validate(&self.header)?;
        out.clear();
        out.resize(self.layout.record_bytes, 0);
        let mut flags = 0u32;
        if frame.ground_truth.is_some() {
            flags |= FLAG_GROUND_TRUTH;
        }
        if frame.wheel_ticks.is_some() {
            flags |= FLAG_WHEEL_TICKS;
        }
        if !frame.mount_poses.is_empty() {
            flags |= FLAG_MOUNT_POSES;
        }
        out[0..8].copy_from_slice(&frame.index.to_le_bytes());
        put_f64(out, 8, frame.time_s);
        out[16..20].copy_from_slice(&flags.to_le_bytes());
        put_f64(out, 24, frame.odometry.dx_m);
        put_f64(out, 32, frame.odometry.dy_m);
        put_f64(out, 40, frame.odometry.dyaw_rad);
        let ticks = frame.wheel_ticks.unwrap_or([0, 0]);
        out[48..56].copy_from_slice(&ticks[0].to_le_bytes());
        out[56..64].copy_from_slice(&ticks[1].to_le_bytes());
        let gt = frame
            .ground_truth
            .map_or([f64::NAN; 3], |p| [p.x_m, p.y_m, p.yaw_rad]);
        put_f64(out, 64, gt[0]);
        put_f64(out, 72, gt[1]);
        put_f64(out, 80, gt[2]);
        let mut offset = FIXED_RECORD_BYTES;
        for m in 0..self.header.mounts.len() {
            let values = frame.mount_poses.get(m).map_or([f64::NAN; 7], |p| {
                let [x, y, z] = p.position_m;
                let [qw, qx, qy, qz] = p.rotation_wxyz;
                [x, y, z, qw, qx, qy, qz]
            });
            for (k, v) in values.iter().enumerate() {
                put_f64(out, offset + 8 * k, *v);
            }
            offset += MOUNT_POSE_BYTES;
        }
        for (i, block) in frame.echoes.iter().enumerate() {
            if stores_codes(&self.header, i) {
                let sensor = &self.header.sensors[i];
                for (k, v) in block.data.iter().enumerate() {
                    let code = adc_code(*v, sensor.adc_step).ok_or_else(|| DatasetError::BadFrame {
                        index: frame.index,
                        message: format!(
                            "sensor `{}` channel {} sample {}: value {v} is not an int16 code × adc_step {} \
                             (store this sensor as float32: storage.adc_codes = false or adc_step = 0)",
                            sensor.name,
                            k / block.samples,
                            k % block.samples,
                            sensor.adc_step
                        ),
                    })?;
                    out[offset + 2 * k..offset + 2 * k + 2].copy_from_slice(&code.to_le_bytes());
                }
                offset += 2 * block.data.len();
            } else {
                for (k, v) in block.data.iter().enumerate() {
                    out[offset + 4 * k..offset + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
                }
                offset += 4 * block.data.len();
            }
        }
        Ok(())
    }

    /// Decodes the record at `position` (its index must equal `position`), validating its content.
    pub fn decode(&self, bytes: &[u8], position: u64) -> Result<Frame, DatasetError> {
        debug_assert_eq!(
            bytes.len(),
            self.layout.record_bytes,
            "caller passes one whole record"
        );
        let bad = |message: String| DatasetError::BadFrame {
            index: position,
            message,
        };
        let index = get_u64(bytes, 0);
        if index != position {
            return Err(bad(format!(
                "record {position} holds frame index {index} (file corrupt or records out of order)"
            )));
        }
        let flags = get_u32(bytes, 16);
        if flags & !KNOWN_FLAGS != 0 {
            return Err(bad(format!(
                "flags {flags:#x} set bits this format version does not define (known: {KNOWN_FLAGS:#x})"
            )));
        }
        let ground_truth = (flags & FLAG_GROUND_TRUTH != 0).then(|| Pose2 {
            x_m: get_f64(bytes, 64),
            y_m: get_f64(bytes, 72),
            yaw_rad: get_f64(bytes, 80),
        });
        let wheel_ticks =
            (flags & FLAG_WHEEL_TICKS != 0).then(|| [get_i64(bytes, 48), get_i64(bytes, 56)]);
        let mut offset = FIXED_RECORD_BYTES;
        let mut mount_poses = Vec::new();
        for _ in &self.header.mounts {
            if flags & FLAG_MOUNT_POSES != 0 {
                let v: Vec<f64> = (0..7).map(|k| get_f64(bytes, offset + 8 * k)).collect();
                mount_poses.push(Pose3 {
                    position_m: [v[0], v[1], v[2]],
                    rotation_wxyz: [v[3], v[4], v[5], v[6]],
                });
            }
            offset += MOUNT_POSE_BYTES;
        }
        let mut echoes = Vec::with_capacity(self.header.sensors.len());
        for (i, sensor) in self.header.sensors.iter().enumerate() {
            let n = sensor.channels * sensor.samples;
            let data = if stores_codes(&self.header, i) {
                let data = bytes[offset..offset + 2 * n]
                    .chunks_exact(2)
                    .map(|c| code_value(i16::from_le_bytes([c[0], c[1]]), sensor.adc_step))
                    .collect();
                offset += 2 * n;
                data
            } else {
                let data = bytes[offset..offset + 4 * n]
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect();
                offset += 4 * n;
                data
            };
            echoes.push(EchoBlock {
                channels: sensor.channels,
                samples: sensor.samples,
                data,
            });
        }
        let frame = Frame {
            index,
            time_s: get_f64(bytes, 8),
            odometry: Odometry {
                dx_m: get_f64(bytes, 24),
                dy_m: get_f64(bytes, 32),
                dyaw_rad: get_f64(bytes, 40),
            },
            wheel_ticks,
            ground_truth,
            mount_poses,
            echoes,
        };
        frame.validate(&self.header)?;
        Ok(frame)
    }
}
