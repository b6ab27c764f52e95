//! ROS 2 bags in MCAP, both ways.
//!
//! **Export** writes what Foxglove and `ros2 bag` users look at: `/odom` (`nav_msgs/msg/Odometry`, the
//! dead-reckoned pose from the recorded increments), `/ground_truth` (`geometry_msgs/msg/PoseStamped`),
//! and each sensor's echoes on `/echoslam/<sensor>` (`std_msgs/msg/Float32MultiArray`, or
//! `Int16MultiArray` codes for a sensor on an ADC grid), `channel × sample`. `/echoslam/frame`
//! (`Float64MultiArray`) and a metadata record `echoslam` (the header) carry what ROS messages have no
//! place for, so that our dataset → MCAP → our dataset is bit for bit.
//!
//! **Import** reads those bags back exactly, and other bags through a topic mapping ([`TopicMap`], a
//! TOML file): frames are made at each message of the first echo topic; every other echo topic (another
//! sensor, or another channel group of the same one) adds its message within `max_skew_s` of it, the
//! latest before or the first after; odometry and ground truth are interpolated at the frame's time
//! between their messages (linear in position, shortest arc in heading), so sensors and odometry may run
//! at any rates. Times are the messages' log times. The bag is read as a stream (a frame waits only for
//! its partners within the skew and the odometry message after it).

mod cdr;

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::ops::ControlFlow;
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use echoslam_slam::dataset::{adc_code, code_value, Pose3};
use echoslam_slam::{DatasetHeader, DatasetReader, DatasetWriter, EchoBlock, Frame, Odometry, Pose2, SensorInfo, Storage};
use serde::Deserialize;

const ODOMETRY_TOPIC: &str = "/odom";
const GROUND_TRUTH_TOPIC: &str = "/ground_truth";
const FRAME_TOPIC: &str = "/echoslam/frame";
const METADATA_NAME: &str = "echoslam";

const ODOMETRY_SCHEMA: &str = "nav_msgs/msg/Odometry";
const POSE_STAMPED_SCHEMA: &str = "geometry_msgs/msg/PoseStamped";
const F32_ARRAY_SCHEMA: &str = "std_msgs/msg/Float32MultiArray";
const I16_ARRAY_SCHEMA: &str = "std_msgs/msg/Int16MultiArray";
const F64_ARRAY_SCHEMA: &str = "std_msgs/msg/Float64MultiArray";

/// Bytes read from a bag at a time.
const READ_BYTES: usize = 1 << 20;

const SEPARATOR: &str = "================================================================================\n";

/// The `ros2msg` definition of `name` with every type it uses, as rosbag2 stores it.
fn schema_text(name: &str) -> String {
    let header = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
    let time = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
    let pose = "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n";
    let point = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n";
    let quaternion = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
    let layout = "MSG: std_msgs/MultiArrayLayout\nMultiArrayDimension[] dim\nuint32 data_offset\n";
    let dimension = "MSG: std_msgs/MultiArrayDimension\nstring label\nuint32 size\nuint32 stride\n";
    let (main, parts): (&str, Vec<&str>) = match name {
        ODOMETRY_SCHEMA => (
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
            vec![
                header,
                time,
                "MSG: geometry_msgs/PoseWithCovariance\nPose pose\nfloat64[36] covariance\n",
                pose,
                point,
                quaternion,
                "MSG: geometry_msgs/TwistWithCovariance\nTwist twist\nfloat64[36] covariance\n",
                "MSG: geometry_msgs/Twist\nVector3 linear\nVector3 angular\n",
                "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n",
            ],
        ),
        POSE_STAMPED_SCHEMA => ("std_msgs/Header header\nPose pose\n", vec![header, time, pose, point, quaternion]),
        F32_ARRAY_SCHEMA => ("MultiArrayLayout layout\nfloat32[] data\n", vec![layout, dimension]),
        I16_ARRAY_SCHEMA => ("MultiArrayLayout layout\nint16[] data\n", vec![layout, dimension]),
        _ => ("MultiArrayLayout layout\nfloat64[] data\n", vec![layout, dimension]),
    };
    let mut text = main.to_string();
    for part in parts {
        text.push_str(SEPARATOR);
        text.push_str(part);
    }
    text
}

/// Nanoseconds of a frame time (frames start at 0 s; a bag's times must not be negative).
fn nanoseconds(time_s: f64) -> u64 {
    (time_s * 1e9).round().max(0.0) as u64
}

/// What an export wrote.
pub struct ExportReport {
    pub frames: u64,
    pub topics: Vec<String>,
}

/// The exact frame record: index, time, odometry, ticks, ground truth and mount poses, each optional
/// part after a 0/1 presence flag.
fn frame_record(frame: &Frame) -> Vec<f64> {
    let o = &frame.odometry;
    let mut v = vec![frame.index as f64, frame.time_s, o.dx_m, o.dy_m, o.dyaw_rad];
    match frame.wheel_ticks {
        Some([l, r]) => v.extend([1.0, l as f64, r as f64]),
        None => v.extend([0.0, 0.0, 0.0]),
    }
    match frame.ground_truth {
        Some(p) => v.extend([1.0, p.x_m, p.y_m, p.yaw_rad]),
        None => v.extend([0.0, 0.0, 0.0, 0.0]),
    }
    v.push(frame.mount_poses.len() as f64);
    for p in &frame.mount_poses {
        v.extend(p.position_m);
        v.extend(p.rotation_wxyz);
    }
    v
}

fn frame_from_record(v: &[f64], echoes: Vec<EchoBlock>) -> Result<Frame> {
    let bad = || anyhow!("{FRAME_TOPIC}: a record of {} values is not a frame", v.len());
    if v.len() < 13 {
        return Err(bad());
    }
    let mounts = v[12] as usize;
    if v.len() != 13 + 7 * mounts {
        return Err(bad());
    }
    Ok(Frame {
        index: v[0] as u64,
        time_s: v[1],
        odometry: Odometry { dx_m: v[2], dy_m: v[3], dyaw_rad: v[4] },
        wheel_ticks: (v[5] == 1.0).then(|| [v[6] as i64, v[7] as i64]),
        ground_truth: (v[8] == 1.0).then(|| Pose2 { x_m: v[9], y_m: v[10], yaw_rad: v[11] }),
        mount_poses: (0..mounts)
            .map(|m| {
                let p = &v[13 + 7 * m..20 + 7 * m];
                Pose3 { position_m: [p[0], p[1], p[2]], rotation_wxyz: [p[3], p[4], p[5], p[6]] }
            })
            .collect(),
        echoes,
    })
}

/// Writes `reader`'s dataset to the MCAP file `path` (through a temporary file, renamed when complete).
pub fn export(reader: &DatasetReader, path: &Path) -> Result<ExportReport> {
    let header = reader.header();
    let tmp = temporary_path(path);
    let result = (|| -> Result<ExportReport> {
        let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("echoslam ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))?;
        let header_json = serde_json::to_string(header)?;
        w.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.to_string(),
            metadata: BTreeMap::from([("header_json".to_string(), header_json)]),
        })?;
        let mut schemas = HashMap::new();
        let mut channel = |w: &mut mcap::Writer<BufWriter<File>>, topic: &str, schema: &'static str| -> Result<u16> {
            let id = match schemas.get(schema) {
                Some(&id) => id,
                None => {
                    let id = w.add_schema(schema, "ros2msg", schema_text(schema).as_bytes())?;
                    schemas.insert(schema, id);
                    id
                }
            };
            Ok(w.add_channel(id, topic, "cdr", &BTreeMap::new())?)
        };
        let odometry = channel(&mut w, ODOMETRY_TOPIC, ODOMETRY_SCHEMA)?;
        let ground_truth = channel(&mut w, GROUND_TRUTH_TOPIC, POSE_STAMPED_SCHEMA)?;
        let frame_channel = channel(&mut w, FRAME_TOPIC, F64_ARRAY_SCHEMA)?;
        let sensors: Vec<(u16, Option<f64>)> = header
            .sensors
            .iter()
            .map(|s| {
                let schema = if s.adc_step > 0.0 { I16_ARRAY_SCHEMA } else { F32_ARRAY_SCHEMA };
                Ok((channel(&mut w, &format!("/echoslam/{}", s.name), schema)?, (s.adc_step > 0.0).then_some(s.adc_step)))
            })
            .collect::<Result<_>>()?;
        let mut topics = vec![ODOMETRY_TOPIC.to_string(), GROUND_TRUTH_TOPIC.to_string(), FRAME_TOPIC.to_string()];
        topics.extend(header.sensors.iter().map(|s| format!("/echoslam/{}", s.name)));
        let mut pose = Pose2::default();
        let mut frames = 0u64;
        for frame in reader.frames() {
            let frame = frame?;
            let o = &frame.odometry;
            // Dead reckoning as the evaluation does it (`eval::dead_reckoning`).
            pose = pose.moved_by(o);
            let t = nanoseconds(frame.time_s);
            let message = |channel_id: u16| mcap::records::MessageHeader { channel_id, sequence: frame.index as u32, log_time: t, publish_time: t };
            w.write_to_known_channel(&message(frame_channel), &cdr::f64_array(&frame_record(&frame)))?;
            w.write_to_known_channel(&message(odometry), &cdr::odometry(frame.time_s, [pose.x_m, pose.y_m, pose.yaw_rad]))?;
            if let Some(gt) = frame.ground_truth {
                w.write_to_known_channel(&message(ground_truth), &cdr::pose_stamped(frame.time_s, [gt.x_m, gt.y_m, gt.yaw_rad]))?;
            }
            for ((id, step), block) in sensors.iter().zip(&frame.echoes) {
                let codes = step.and_then(|step| block.data.iter().map(|&v| adc_code(v, step)).collect::<Option<Vec<i16>>>());
                let data = match codes {
                    Some(codes) => cdr::i16_array(block.channels, block.samples, &codes),
                    None if step.is_some() => bail!("frame {}: a sample is off its sensor's ADC grid", frame.index),
                    None => cdr::f32_array(block.channels, block.samples, &block.data),
                };
                w.write_to_known_channel(&message(*id), &data)?;
            }
            frames += 1;
        }
        w.finish()?;
        drop(w);
        Ok(ExportReport { frames, topics })
    })();
    match result {
        Ok(report) => {
            std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
            Ok(report)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn temporary_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// How the topics of a bag that is not ours become a dataset (`--topics FILE`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicMap {
    /// Odometry topic (`nav_msgs/msg/Odometry`).
    #[serde(default = "default_odometry")]
    pub odometry: String,
    /// Ground-truth topic (`geometry_msgs/msg/PoseStamped` or `nav_msgs/msg/Odometry`); "" for none.
    #[serde(default)]
    pub ground_truth: String,
    /// Largest age of another sensor's latest message for it to join a frame, s.
    #[serde(default = "default_skew")]
    pub max_skew_s: f64,
    /// The echo topics; frames are made at the first one's messages.
    pub sensors: Vec<SensorTopic>,
}

fn default_odometry() -> String {
    ODOMETRY_TOPIC.to_string()
}

fn default_skew() -> f64 {
    0.05
}

/// One sensor's topic, or one topic per channel group (`std_msgs/msg/Float32MultiArray`,
/// `Int16MultiArray` or `Float64MultiArray`, `channels × samples` from the layout or flat; or
/// `audio_common_msgs/msg/AudioData`, S16LE samples interleaved over `channels`). A message is one pulse.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorTopic {
    /// Sensor name in the dataset.
    pub name: String,
    /// The sensor's topic (or give `topics`).
    #[serde(default)]
    pub topic: String,
    /// One topic per channel group, in channel order (e.g. `["/sonar/left", "/sonar/right"]`), paired
    /// like different sensors' messages.
    #[serde(default)]
    pub topics: Vec<String>,
    /// `radar`, `sonar` or another kind.
    pub kind: String,
    /// Sample rate, Hz.
    pub fs_hz: f64,
    /// Time of the first sample after emission, s.
    #[serde(default)]
    pub t0_s: f64,
    /// Sample unit.
    #[serde(default = "default_unit")]
    pub unit: String,
    /// Channels of a flat message or of interleaved audio, per topic (a layout's first dimension wins);
    /// default 1.
    #[serde(default)]
    pub channels: Option<usize>,
    /// Value of one int16 code in `unit` (required for Int16MultiArray and AudioData; sample = code × scale).
    #[serde(default)]
    pub code_scale: Option<f64>,
}

fn default_unit() -> String {
    "V".to_string()
}

impl TopicMap {
    /// Every echo topic with its sensor's index, in sensor then channel order.
    fn streams(&self) -> Vec<(usize, String)> {
        let topics = |s: &SensorTopic| if s.topics.is_empty() { vec![s.topic.clone()] } else { s.topics.clone() };
        self.sensors.iter().enumerate().flat_map(|(i, s)| topics(s).into_iter().map(move |t| (i, t))).collect()
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = echoslam_numerics::input::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let map: TopicMap = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        let at = |field: String, message: String| anyhow!("{}: {field}: {message}", path.display());
        if map.sensors.is_empty() {
            return Err(at("sensors".into(), "name at least one echo topic".into()));
        }
        if !(map.max_skew_s.is_finite() && map.max_skew_s >= 0.0) {
            return Err(at("max_skew_s".into(), format!("must be ≥ 0 s, got {}", map.max_skew_s)));
        }
        for (i, s) in map.sensors.iter().enumerate() {
            if !(s.fs_hz.is_finite() && s.fs_hz > 0.0) {
                return Err(at(format!("sensors[{i}].fs_hz"), format!("must be > 0 Hz, got {}", s.fs_hz)));
            }
            if s.code_scale.is_some_and(|c| !(c.is_finite() && c > 0.0)) {
                return Err(at(format!("sensors[{i}].code_scale"), "must be > 0".into()));
            }
            if s.topic.is_empty() == s.topics.is_empty() {
                return Err(at(format!("sensors[{i}]"), "give `topic` or `topics` (one per channel group), not both".into()));
            }
            if map.sensors[..i].iter().any(|o| o.name == s.name) {
                return Err(at(format!("sensors[{i}].name"), format!("`{}` given twice", s.name)));
            }
        }
        let streams = map.streams();
        for (k, (_, topic)) in streams.iter().enumerate() {
            if streams[..k].iter().any(|(_, t)| t == topic) || [&map.odometry, &map.ground_truth].contains(&topic) {
                return Err(at("sensors".into(), format!("topic `{topic}` is named twice")));
            }
        }
        Ok(map)
    }
}

/// What an import read.
pub struct ImportReport {
    pub frames: u64,
    /// First-sensor messages that made no frame (a sensor's message missing, or no odometry around it).
    pub skipped: u64,
    /// True when the bag was one of ours (read back exactly).
    pub exact: bool,
}

/// One record of the bag, as read.
enum BagRecord {
    Schema { id: u16, name: String },
    Channel { id: u16, schema_id: u16, topic: String },
    Metadata { name: String, metadata: BTreeMap<String, String> },
    Message { channel_id: u16, sequence: u32, log_time: u64, data: Vec<u8> },
}

/// Reads `path`'s records in file order (chunks decompressed), a buffer at a time, until `each` breaks.
fn read_bag(path: &Path, mut each: impl FnMut(BagRecord) -> Result<ControlFlow<()>>) -> Result<()> {
    let mut file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut reader = mcap::sans_io::LinearReader::new();
    while let Some(event) = reader.next_event() {
        match event.with_context(|| format!("{}: not a readable MCAP file", path.display()))? {
            mcap::sans_io::LinearReadEvent::ReadRequest(n) => {
                // The request is a record's stated length: bounded here, so that a damaged length reads
                // to the end of the file and fails there instead of allocating what it claims.
                let buf = reader.insert(n.min(READ_BYTES));
                let read = file.read(buf).with_context(|| format!("reading {}", path.display()))?;
                reader.notify_read(read);
            }
            mcap::sans_io::LinearReadEvent::Record { data, opcode } => {
                let record = mcap::parse_record(opcode, data).with_context(|| format!("{}: a damaged record", path.display()))?;
                let record = match record {
                    mcap::records::Record::Schema { header, .. } => BagRecord::Schema { id: header.id, name: header.name },
                    mcap::records::Record::Channel(c) => BagRecord::Channel { id: c.id, schema_id: c.schema_id, topic: c.topic },
                    mcap::records::Record::Metadata(m) => BagRecord::Metadata { name: m.name, metadata: m.metadata },
                    mcap::records::Record::Message { header, data } => BagRecord::Message {
                        channel_id: header.channel_id,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        data: data.into_owned(),
                    },
                    _ => continue,
                };
                if each(record)?.is_break() {
                    return Ok(());
                }
            }
        }
    }
    Ok(())
}

/// Reads the MCAP bag `path` into the new dataset folder `out`: exactly when it is one of ours, else
/// through `topics` (required then).
pub fn import(path: &Path, topics: Option<&TopicMap>, out: &Path) -> Result<ImportReport> {
    // What comes before the first message: the header of one of our bags (a metadata record), and the
    // topics, `topic (schema)`, for the message about a bag that is not ours.
    let mut ours: Option<DatasetHeader> = None;
    let mut schemas = HashMap::new();
    let mut listed = Vec::new();
    read_bag(path, |record| {
        match record {
            BagRecord::Metadata { name, metadata } if name == METADATA_NAME => {
                let json = metadata.get("header_json").ok_or_else(|| anyhow!("metadata `echoslam` has no header_json"))?;
                ours = Some(serde_json::from_str(json).context("metadata `echoslam`: header_json")?);
            }
            BagRecord::Schema { id, name } => {
                schemas.insert(id, name);
            }
            BagRecord::Channel { schema_id, topic, .. } => {
                listed.push(format!("{topic} ({})", schemas.get(&schema_id).cloned().unwrap_or_default()));
            }
            BagRecord::Message { .. } => return Ok(ControlFlow::Break(())),
            _ => {}
        }
        Ok(ControlFlow::Continue(()))
    })?;
    match (ours, topics) {
        (Some(header), None) => import_ours(path, header, out),
        (_, Some(map)) => import_mapped(path, map, out),
        (None, None) => bail!(
            "{}: not a bag written by echoslam: give --topics FILE to say which topics are odometry and echoes (its topics: {})",
            path.display(),
            listed.join(", ")
        ),
    }
}

/// Our own bag: frames from `/echoslam/frame` and the sensors' topics, matched by sequence number.
fn import_ours(path: &Path, header: DatasetHeader, out: &Path) -> Result<ImportReport> {
    let mut writer = DatasetWriter::create(out, &header).with_context(|| format!("creating {}", out.display()))?;
    let mut topic_of = HashMap::new();
    let sensor_topics: Vec<String> = header.sensors.iter().map(|s| format!("/echoslam/{}", s.name)).collect();
    // Frames waiting for some of their parts, by index: the record and one block per sensor.
    let mut pending: BTreeMap<u64, (Option<Vec<f64>>, Vec<Option<EchoBlock>>)> = BTreeMap::new();
    let mut next = 0u64;
    read_bag(path, |record| {
        match record {
            BagRecord::Channel { id, topic, .. } => {
                topic_of.insert(id, topic);
            }
            BagRecord::Message { channel_id, sequence, data, .. } => {
                let Some(topic) = topic_of.get(&channel_id) else { return Ok(ControlFlow::Continue(())) };
                let index = u64::from(sequence);
                if index < next {
                    bail!("{topic}: message for frame {index} after that frame was complete");
                }
                let entry = pending.entry(index).or_insert_with(|| (None, vec![None; header.sensors.len()]));
                if topic == FRAME_TOPIC {
                    let (_, values) = cdr::read_array(F64_ARRAY_SCHEMA, &data).with_context(|| format!("{topic}, frame {index}"))?;
                    let cdr::ArrayValues::F64(values) = values else { unreachable!("read as Float64MultiArray") };
                    entry.0 = Some(values);
                } else if let Some(s) = sensor_topics.iter().position(|t| t == topic) {
                    let info = &header.sensors[s];
                    let schema = if info.adc_step > 0.0 { I16_ARRAY_SCHEMA } else { F32_ARRAY_SCHEMA };
                    let (_, values) = cdr::read_array(schema, &data).with_context(|| format!("{topic}, frame {index}"))?;
                    let data = match values {
                        cdr::ArrayValues::F32(v) => v,
                        cdr::ArrayValues::I16(v) => v.iter().map(|&c| code_value(c, info.adc_step)).collect(),
                        cdr::ArrayValues::F64(_) => unreachable!("read as float32 or int16"),
                    };
                    entry.1[s] = Some(EchoBlock { channels: info.channels, samples: info.samples, data });
                }
                // Frames are written in order, as soon as each is whole.
                while let Some(mut whole) = pending.first_entry().filter(|e| *e.key() == next && e.get().0.is_some() && e.get().1.iter().all(Option::is_some)) {
                    let (record, blocks) = std::mem::take(whole.get_mut());
                    whole.remove();
                    let frame = frame_from_record(&record.unwrap_or_default(), blocks.into_iter().flatten().collect())?;
                    writer.append(&frame)?;
                    next += 1;
                }
            }
            _ => {}
        }
        Ok(ControlFlow::Continue(()))
    })?;
    if let Some((&index, _)) = pending.first_key_value() {
        bail!("{}: frame {index} lacks a sensor's message or its {FRAME_TOPIC} record", path.display());
    }
    let frames = writer.finish()?;
    Ok(ImportReport { frames, skipped: 0, exact: true })
}

/// A pose at a time, for interpolation.
#[derive(Clone, Copy)]
struct Timed {
    time_ns: u64,
    pose: Pose2,
}

/// The pose at `t` between the two of `track` around it (none when `t` is outside them).
fn interpolate(track: &VecDeque<Timed>, t: u64) -> Option<Pose2> {
    let after = track.iter().position(|p| p.time_ns >= t)?;
    let b = track[after];
    if b.time_ns == t {
        return Some(b.pose);
    }
    let a = track.get(after.checked_sub(1)?)?;
    let f = (t - a.time_ns) as f64 / (b.time_ns - a.time_ns) as f64;
    let (p, q) = (a.pose, b.pose);
    let turn = echoslam_numerics::wrap_angle_rad(q.yaw_rad - p.yaw_rad);
    Some(Pose2 { x_m: p.x_m + f * (q.x_m - p.x_m), y_m: p.y_m + f * (q.y_m - p.y_m), yaw_rad: echoslam_numerics::wrap_angle_rad(p.yaw_rad + f * turn) })
}

/// One message of an echo topic as a block of channels × samples.
fn echo_block(schema: &str, data: &[u8], sensor: &SensorTopic) -> Result<EchoBlock> {
    let scale = || sensor.code_scale.ok_or_else(|| anyhow!("int16 samples need code_scale in the topic map"));
    let mut channels = sensor.channels.unwrap_or(1);
    let values: Vec<f32> = if schema.ends_with("AudioData") {
        // Interleaved S16LE frames of `channels` samples, made channel-major.
        let bytes = cdr::read_u8_sequence(data)?;
        let scale = scale()?;
        if channels == 0 || bytes.len() % (2 * channels) != 0 {
            bail!("{} bytes of audio are not whole S16LE frames of {channels} channels", bytes.len());
        }
        let per_channel = bytes.len() / (2 * channels);
        let code = |i: usize| i16::from_le_bytes([bytes[2 * i], bytes[2 * i + 1]]);
        (0..channels).flat_map(|c| (0..per_channel).map(move |n| code_value(code(n * channels + c), scale))).collect()
    } else {
        let (dims, values) = cdr::read_array(schema, data)?;
        if dims.len() == 2 {
            channels = dims[0];
        }
        match values {
            cdr::ArrayValues::F32(v) => v,
            cdr::ArrayValues::F64(v) => v.iter().map(|&x| x as f32).collect(),
            cdr::ArrayValues::I16(v) => {
                let scale = scale()?;
                v.iter().map(|&c| code_value(c, scale)).collect()
            }
        }
    };
    if channels == 0 || values.is_empty() || values.len() % channels != 0 {
        bail!("{} values are not {channels} channels", values.len());
    }
    if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
        bail!("a sample is not finite ({bad})");
    }
    Ok(EchoBlock { channels, samples: values.len() / channels, data: values })
}

/// Each sensor's block from the blocks of its topics (channel groups side by side).
fn join_channels(streams: &[(usize, String)], blocks: &[&EchoBlock]) -> Result<Vec<EchoBlock>> {
    let mut joined: Vec<EchoBlock> = Vec::new();
    for ((sensor, topic), block) in streams.iter().zip(blocks) {
        match joined.get_mut(*sensor) {
            Some(j) => {
                if j.samples != block.samples {
                    bail!("{topic}: {} samples, the sensor's other topics {}", block.samples, j.samples);
                }
                j.channels += block.channels;
                j.data.extend_from_slice(&block.data);
            }
            None => joined.push((*block).clone()),
        }
    }
    Ok(joined)
}

/// A frame waiting for the odometry (and ground truth) after its time.
struct PendingFrame {
    time_ns: u64,
    /// Each echo topic's message, once one within the skew has come.
    blocks: Vec<Option<EchoBlock>>,
    /// A topic's message came later than the skew allows while its block was missing: no frame.
    dead: bool,
}

/// A bag that is not ours, through `map`.
fn import_mapped(path: &Path, map: &TopicMap, out: &Path) -> Result<ImportReport> {
    let mut schema_of = HashMap::new();
    let mut channel_of: HashMap<u16, (String, String)> = HashMap::new();
    let mut odometry: VecDeque<Timed> = VecDeque::new();
    let mut truth: VecDeque<Timed> = VecDeque::new();
    let streams = map.streams();
    let mut latest: Vec<Option<(u64, EchoBlock)>> = vec![None; streams.len()];
    let mut shapes: Vec<Option<(usize, usize)>> = vec![None; streams.len()];
    // Whether each echo topic carries int16 codes (then its sensor's samples lie on code_scale's grid).
    let mut integer: Vec<bool> = vec![true; streams.len()];
    let mut pending: VecDeque<PendingFrame> = VecDeque::new();
    let mut writer: Option<DatasetWriter> = None;
    let mut previous: Option<Pose2> = None;
    let (mut start_ns, mut frames, mut without_odometry, mut unpaired) = (None::<u64>, 0u64, 0u64, 0u64);
    let use_truth = !map.ground_truth.is_empty();

    let mut emit = |pending: &mut VecDeque<PendingFrame>, odometry: &VecDeque<Timed>, truth: &VecDeque<Timed>, integer: &[bool], done: bool| -> Result<()> {
        while let Some(front) = pending.front() {
            let whole = front.blocks.iter().all(Option::is_some);
            if front.dead || (done && !whole) {
                pending.pop_front();
                unpaired += 1;
                continue;
            }
            let odometry_past = odometry.back().is_some_and(|p| p.time_ns >= front.time_ns);
            let truth_past = !use_truth || truth.back().is_some_and(|p| p.time_ns >= front.time_ns);
            if !(whole && odometry_past && truth_past) && !done {
                return Ok(());
            }
            let frame = pending.pop_front().expect("front exists");
            let Some(pose) = interpolate(odometry, frame.time_ns) else {
                without_odometry += 1;
                continue;
            };
            let blocks: Vec<&EchoBlock> = frame.blocks.iter().flatten().collect();
            let echoes = join_channels(&streams, &blocks).with_context(|| format!("the frame at {:.9} s", frame.time_ns as f64 * 1e-9))?;
            if writer.is_none() {
                let sensors = map
                    .sensors
                    .iter()
                    .zip(&echoes)
                    .enumerate()
                    .map(|(i, (s, block))| {
                        let (channels, samples) = (block.channels, block.samples);
                        let codes = streams.iter().zip(integer).filter(|((sensor, _), _)| *sensor == i).all(|(_, &int)| int);
                        SensorInfo {
                            name: s.name.clone(),
                            kind: s.kind.clone(),
                            fs_hz: s.fs_hz,
                            t0_s: s.t0_s,
                            channels,
                            samples,
                            channel_labels: (0..channels).map(|c| format!("ch{c}")).collect(),
                            channel_centre_hz: vec![0.0; channels],
                            mount: String::new(),
                            unit: s.unit.clone(),
                            adc_step: if codes { s.code_scale.unwrap_or(0.0) } else { 0.0 },
                        }
                    })
                    .collect();
                let mut header = DatasetHeader::new(sensors, Vec::new());
                header.storage = Storage::COMPACT;
                header.provenance = serde_json::json!({ "converted_from": path.display().to_string(), "format": "ROS 2 bag (MCAP)" });
                writer = Some(DatasetWriter::create(out, &header).with_context(|| format!("creating {}", out.display()))?);
                start_ns = Some(frame.time_ns);
            }
            let odometry = previous.map_or_else(Odometry::default, |p| {
                let step = p.between(&pose);
                Odometry { dx_m: step.x_m, dy_m: step.y_m, dyaw_rad: step.yaw_rad }
            });
            previous = Some(pose);
            let ground_truth = if use_truth { interpolate(truth, frame.time_ns) } else { None };
            let t0 = start_ns.unwrap_or(frame.time_ns);
            let out_frame = Frame {
                index: frames,
                time_s: (frame.time_ns.saturating_sub(t0)) as f64 * 1e-9,
                odometry,
                wheel_ticks: None,
                ground_truth,
                mount_poses: Vec::new(),
                echoes,
            };
            writer.as_mut().expect("created above").append(&out_frame)?;
            frames += 1;
        }
        Ok(())
    };

    read_bag(path, |record| {
        match record {
            BagRecord::Schema { id, name } => {
                schema_of.insert(id, name);
            }
            BagRecord::Channel { id, schema_id, topic } => {
                channel_of.insert(id, (topic, schema_of.get(&schema_id).cloned().unwrap_or_default()));
            }
            BagRecord::Message { channel_id, log_time, data, .. } => {
                let Some((topic, schema)) = channel_of.get(&channel_id) else { return Ok(ControlFlow::Continue(())) };
                let at = || format!("{topic} at {:.9} s", log_time as f64 * 1e-9);
                if *topic == map.odometry || (use_truth && *topic == map.ground_truth) {
                    let (_, pose) = match schema.as_str() {
                        s if s.ends_with("Odometry") => cdr::read_odometry(&data),
                        s if s.ends_with("PoseStamped") => cdr::read_pose_stamped(&data),
                        other => bail!("{topic}: schema {other} is not nav_msgs/msg/Odometry or geometry_msgs/msg/PoseStamped"),
                    }
                    .with_context(at)?;
                    if pose.iter().any(|v| !v.is_finite()) {
                        bail!("{}: a pose is not finite: {pose:?}", at());
                    }
                    let pose = Pose2 { x_m: pose[0], y_m: pose[1], yaw_rad: pose[2] };
                    let track = if *topic == map.odometry { &mut odometry } else { &mut truth };
                    if track.back().is_some_and(|p| p.time_ns > log_time) {
                        bail!("{}: before the topic's previous message (messages out of time order)", at());
                    }
                    track.push_back(Timed { time_ns: log_time, pose });
                    // Keep only what the frames still waiting (and the next one) can need.
                    let oldest = pending.front().map_or(log_time, |f| f.time_ns);
                    while track.len() > 2 && track[1].time_ns <= oldest {
                        track.pop_front();
                    }
                } else if let Some(k) = streams.iter().position(|(_, t)| t == topic) {
                    let sensor = &map.sensors[streams[k].0];
                    let block = echo_block(schema, &data, sensor).with_context(at)?;
                    let shape = (block.channels, block.samples);
                    if shapes[k].is_some_and(|known| known != shape) {
                        bail!("{}: {} × {} samples, earlier messages had {:?}", at(), shape.0, shape.1, shapes[k]);
                    }
                    shapes[k] = Some(shape);
                    integer[k] &= schema.ends_with("Int16MultiArray") || schema.ends_with("AudioData");
                    let skew = (map.max_skew_s * 1e9) as u64;
                    if k == 0 {
                        // A frame: every other topic's latest message within the skew, or its next one.
                        let mut blocks: Vec<Option<EchoBlock>> =
                            latest.iter().map(|m| m.as_ref().filter(|(t, _)| log_time.saturating_sub(*t) <= skew).map(|(_, b)| b.clone())).collect();
                        blocks[0] = Some(block.clone());
                        pending.push_back(PendingFrame { time_ns: log_time, blocks, dead: false });
                    } else {
                        for frame in pending.iter_mut().filter(|f| f.blocks[k].is_none()) {
                            if log_time.abs_diff(frame.time_ns) <= skew {
                                frame.blocks[k] = Some(block.clone());
                            } else if log_time > frame.time_ns {
                                frame.dead = true;
                            }
                        }
                    }
                    latest[k] = Some((log_time, block));
                }
                emit(&mut pending, &odometry, &truth, &integer, false)?;
            }
            _ => {}
        }
        Ok(ControlFlow::Continue(()))
    })?;
    emit(&mut pending, &odometry, &truth, &integer, true)?;
    let Some(writer) = writer else {
        bail!("{}: no frame could be made (no message of {} with odometry around it)", path.display(), streams[0].1);
    };
    let frames = writer.finish()?;
    Ok(ImportReport { frames, skipped: without_odometry + unpaired, exact: false })
}
