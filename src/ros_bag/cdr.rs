//! The ROS 2 messages a bag of ours holds, in CDR (OMG XCDR1, little-endian, as rosbag2 stores them): a
//! 4-byte encapsulation header, then each field aligned to its own size from the end of that header;
//! strings are a u32 length with the terminating NUL counted, sequences a u32 count.

use anyhow::{bail, Result};

/// CDR, little-endian (the encapsulation kind rosbag2 writes).
const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// Builds one message.
pub struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    pub fn new() -> Self {
        Self { buf: CDR_LE.to_vec() }
    }

    fn align(&mut self, n: usize) {
        while (self.buf.len() - 4) % n != 0 {
            self.buf.push(0);
        }
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.u32(v as u32)
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    pub fn f32_sequence(&mut self, values: &[f32]) -> &mut Self {
        self.u32(values.len() as u32);
        values.iter().for_each(|v| self.buf.extend_from_slice(&v.to_le_bytes()));
        self
    }

    pub fn f64_sequence(&mut self, values: &[f64]) -> &mut Self {
        self.u32(values.len() as u32);
        if !values.is_empty() {
            self.align(8);
        }
        values.iter().for_each(|v| self.buf.extend_from_slice(&v.to_le_bytes()));
        self
    }

    pub fn i16_sequence(&mut self, values: &[i16]) -> &mut Self {
        self.u32(values.len() as u32);
        values.iter().for_each(|v| self.buf.extend_from_slice(&v.to_le_bytes()));
        self
    }

    pub fn finish(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.buf)
    }
}

/// Reads one message; every read past its end is an error naming the field.
pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub fn new(data: &'a [u8]) -> Result<Self> {
        match data.get(..4) {
            Some(h) if h == CDR_LE => Ok(Self { data, pos: 4 }),
            Some(h) if h == [0, 0, 0, 0] => bail!("big-endian CDR is not supported (only little-endian, as rosbag2 writes)"),
            _ => bail!("not a CDR message (encapsulation header {:?})", data.get(..4)),
        }
    }

    fn align(&mut self, n: usize) {
        self.pos += (n - (self.pos - 4) % n) % n;
    }

    fn take(&mut self, n: usize, field: &str) -> Result<&'a [u8]> {
        match self.data.get(self.pos..self.pos.saturating_add(n)) {
            Some(bytes) if self.pos.checked_add(n).is_some() => {
                self.pos += n;
                Ok(bytes)
            }
            _ => bail!("message ends inside {field} (byte {} of {})", self.pos, self.data.len()),
        }
    }

    pub fn u32(&mut self, field: &str) -> Result<u32> {
        self.align(4);
        let b = self.take(4, field)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    pub fn i32(&mut self, field: &str) -> Result<i32> {
        Ok(self.u32(field)? as i32)
    }

    pub fn f64(&mut self, field: &str) -> Result<f64> {
        self.align(8);
        let b = self.take(8, field)?;
        Ok(f64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    pub fn string(&mut self, field: &str) -> Result<String> {
        let n = self.u32(field)? as usize;
        let bytes = self.take(n, field)?;
        let text = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        Ok(String::from_utf8_lossy(text).into_owned())
    }

    fn count(&mut self, field: &str, element: usize) -> Result<usize> {
        let n = self.u32(field)? as usize;
        if n.saturating_mul(element) > self.data.len() - self.pos.min(self.data.len()) {
            bail!("{field}: {n} elements do not fit the {} bytes left", self.data.len() - self.pos.min(self.data.len()));
        }
        Ok(n)
    }

    pub fn f32_sequence(&mut self, field: &str) -> Result<Vec<f32>> {
        let n = self.count(field, 4)?;
        Ok(self.take(4 * n, field)?.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    pub fn f64_sequence(&mut self, field: &str) -> Result<Vec<f64>> {
        let n = self.count(field, 8)?;
        if n > 0 {
            self.align(8);
        }
        Ok(self.take(8 * n, field)?.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
    }

    pub fn i16_sequence(&mut self, field: &str) -> Result<Vec<i16>> {
        let n = self.count(field, 2)?;
        Ok(self.take(2 * n, field)?.chunks_exact(2).map(|c| i16::from_le_bytes([c[0], c[1]])).collect())
    }
}

/// A ROS time stamp from seconds.
pub fn stamp(time_s: f64) -> (i32, u32) {
    let ns = (time_s * 1e9).round() as i64;
    (ns.div_euclid(1_000_000_000) as i32, ns.rem_euclid(1_000_000_000) as u32)
}

/// `std_msgs/Header`.
pub fn header(w: &mut Writer, time_s: f64, frame_id: &str) {
    let (sec, nanosec) = stamp(time_s);
    w.i32(sec).u32(nanosec).string(frame_id);
}

/// Reads a `std_msgs/Header`: its time in seconds.
pub fn read_header(r: &mut Reader) -> Result<f64> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    r.string("header.frame_id")?;
    Ok(f64::from(sec) + f64::from(nanosec) * 1e-9)
}

/// Reads a `geometry_msgs/Pose` as x, y and the yaw of its quaternion.
pub fn read_pose(r: &mut Reader, field: &str) -> Result<[f64; 3]> {
    let x = r.f64(field)?;
    let y = r.f64(field)?;
    r.f64(field)?;
    // geometry_msgs/Quaternion is x, y, z, w.
    let (qx, qy, qz, qw) = (r.f64(field)?, r.f64(field)?, r.f64(field)?, r.f64(field)?);
    let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
    Ok([x, y, yaw])
}

/// `nav_msgs/Odometry` with a planar pose (covariances and twist zero).
pub fn odometry(time_s: f64, pose_xyyaw: [f64; 3]) -> Vec<u8> {
    let mut w = Writer::new();
    header(&mut w, time_s, "odom");
    w.string("base_link");
    pose_in_xyzw(&mut w, pose_xyyaw);
    (0..36).for_each(|_| {
        w.f64(0.0);
    });
    (0..6 + 36).for_each(|_| {
        w.f64(0.0);
    });
    w.finish()
}

/// `geometry_msgs/Pose` with the quaternion in ROS order (x, y, z, w).
fn pose_in_xyzw(w: &mut Writer, [x, y, yaw]: [f64; 3]) {
    w.f64(x).f64(y).f64(0.0);
    w.f64(0.0).f64(0.0).f64((0.5 * yaw).sin()).f64((0.5 * yaw).cos());
}

/// Reads a `nav_msgs/Odometry`: its time and planar pose.
pub fn read_odometry(data: &[u8]) -> Result<(f64, [f64; 3])> {
    let mut r = Reader::new(data)?;
    let t = read_header(&mut r)?;
    r.string("child_frame_id")?;
    Ok((t, read_pose(&mut r, "pose.pose")?))
}

/// `geometry_msgs/PoseStamped` with a planar pose.
pub fn pose_stamped(time_s: f64, pose_xyyaw: [f64; 3]) -> Vec<u8> {
    let mut w = Writer::new();
    header(&mut w, time_s, "map");
    pose_in_xyzw(&mut w, pose_xyyaw);
    w.finish()
}

/// Reads a `geometry_msgs/PoseStamped`: its time and planar pose.
pub fn read_pose_stamped(data: &[u8]) -> Result<(f64, [f64; 3])> {
    let mut r = Reader::new(data)?;
    let t = read_header(&mut r)?;
    Ok((t, read_pose(&mut r, "pose")?))
}

/// `std_msgs/MultiArrayLayout` of a `channels × samples` block.
fn layout(w: &mut Writer, channels: usize, samples: usize) {
    w.u32(2);
    w.string("channel").u32(channels as u32).u32((channels * samples) as u32);
    w.string("sample").u32(samples as u32).u32(samples as u32);
    w.u32(0);
}

/// Reads a `std_msgs/MultiArrayLayout`: the sizes of its dimensions.
fn read_layout(r: &mut Reader) -> Result<Vec<usize>> {
    let n = r.u32("layout.dim")? as usize;
    if n > 16 {
        bail!("layout.dim: {n} dimensions (at most 16 read)");
    }
    let mut sizes = Vec::with_capacity(n);
    for _ in 0..n {
        r.string("layout.dim.label")?;
        sizes.push(r.u32("layout.dim.size")? as usize);
        r.u32("layout.dim.stride")?;
    }
    if r.u32("layout.data_offset")? != 0 {
        bail!("layout.data_offset: only 0 is read");
    }
    Ok(sizes)
}

/// `std_msgs/Float32MultiArray`.
pub fn f32_array(channels: usize, samples: usize, data: &[f32]) -> Vec<u8> {
    let mut w = Writer::new();
    layout(&mut w, channels, samples);
    w.f32_sequence(data);
    w.finish()
}

/// `std_msgs/Int16MultiArray`.
pub fn i16_array(channels: usize, samples: usize, data: &[i16]) -> Vec<u8> {
    let mut w = Writer::new();
    layout(&mut w, channels, samples);
    w.i16_sequence(data);
    w.finish()
}

/// `std_msgs/Float64MultiArray` of one dimension.
pub fn f64_array(data: &[f64]) -> Vec<u8> {
    let mut w = Writer::new();
    w.u32(1).string("value").u32(data.len() as u32).u32(data.len() as u32).u32(0);
    w.f64_sequence(data);
    w.finish()
}

/// Reads a message that is one `uint8[]` (`audio_common_msgs/msg/AudioData`).
pub fn read_u8_sequence(data: &[u8]) -> Result<Vec<u8>> {
    let mut r = Reader::new(data)?;
    let n = r.count("data", 1)?;
    Ok(r.take(n, "data")?.to_vec())
}

/// An array message's dimensions and values as float32 (Int16 codes × `scale`).
pub enum ArrayValues {
    F32(Vec<f32>),
    I16(Vec<i16>),
    F64(Vec<f64>),
}

/// Reads a `std_msgs/{Float32,Int16,Float64}MultiArray` named by its schema.
pub fn read_array(schema: &str, data: &[u8]) -> Result<(Vec<usize>, ArrayValues)> {
    let mut r = Reader::new(data)?;
    let dims = read_layout(&mut r)?;
    let values = match schema {
        s if s.ends_with("Float32MultiArray") => ArrayValues::F32(r.f32_sequence("data")?),
        s if s.ends_with("Int16MultiArray") => ArrayValues::I16(r.i16_sequence("data")?),
        s if s.ends_with("Float64MultiArray") => ArrayValues::F64(r.f64_sequence("data")?),
        other => bail!("schema {other}: echoes are read from std_msgs Float32MultiArray, Int16MultiArray or Float64MultiArray"),
    };
    Ok((dims, values))
}
