//! Fuzz targets: every parser of user input as a function of raw bytes that must return (an error is
//! fine) and never panic, hang or allocate without bound. `fuzz/` runs them under libFuzzer
//! (`cargo +nightly fuzz run NAME`); the tests run each over its seed inputs and deterministic mutations
//! of them on stable ([`mutations`]).

use std::io::Cursor;
use std::path::{Path, PathBuf};

use echoslam_slam::dataset::{
    DatasetHeader, DatasetReader, DatasetWriter, EchoBlock, Frame, FrameDecoder, FrameEncoder, Odometry, SensorInfo, CLOSED_FILE,
    COMPRESSED_FRAMES_FILE, FRAMES_FILE, HEADER_FILE,
};

/// A fuzz target: one parser fed raw bytes; true when it accepted them.
pub type Target = fn(&[u8]) -> bool;

/// Every target by name, with the seed inputs its mutations start from.
pub const TARGETS: &[(&str, Target, fn() -> Vec<Vec<u8>>)] = &[
    ("world_toml", world_toml, seeds::worlds),
    ("scenario_toml", scenario_toml, seeds::scenarios),
    ("sensor_toml", sensor_toml, seeds::sensors),
    ("slam_toml", slam_toml, seeds::slam),
    ("urdf", urdf, seeds::urdf),
    ("obj", obj, seeds::obj),
    ("stl", stl, seeds::stl),
    ("frame_stream", frame_stream, seeds::frame_stream),
    ("dataset_dir", dataset_dir, seeds::dataset_dir),
    ("tum", tum, seeds::tum),
    ("command_csv", command_csv, seeds::command_csv),
];

/// The most frames [`frame_stream`] decodes from one input (each needs a whole record of input bytes,
/// so this only bounds the work).
const MAX_FRAMES: usize = 4096;

/// A folder with nothing in it: relative paths that fuzzed files name resolve there and find nothing.
fn empty_dir() -> &'static Path {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("echoslam-fuzzing-empty-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        dir
    })
}

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// A world file: parsed, validated and built (walls, meshes, the ray-casting structure), its mesh
/// paths resolved beside the bundled worlds (whose `meshes/lathe.obj` the lab imports).
pub fn world_toml(data: &[u8]) -> bool {
    let worlds = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../worlds/data"));
    text(data).is_some_and(|t| echoslam_worlds::World::from_toml_str(t, "fuzz.world.toml", Some(worlds)).is_ok())
}

/// A scenario file: parsed and validated.
pub fn scenario_toml(data: &[u8]) -> bool {
    text(data).is_some_and(|t| echoslam_sim::scenario::Scenario::from_toml_str(t, "fuzz.toml").is_ok())
}

/// A sensor file: parsed, merged onto its preset and validated.
pub fn sensor_toml(data: &[u8]) -> bool {
    text(data).is_some_and(|t| echoslam_sensors::config::SensorConfig::from_toml_str_in(t, Some(empty_dir())).is_ok())
}

/// A SLAM config: parsed and validated.
pub fn slam_toml(data: &[u8]) -> bool {
    text(data)
        .and_then(|t| toml::from_str::<echoslam_slam::SlamConfig>(t).ok())
        .is_some_and(|config| config.validate().is_ok())
}

/// A URDF robot description, read into the drive model.
pub fn urdf(data: &[u8]) -> bool {
    text(data).is_some_and(|t| echoslam_robots::RobotModel::from_urdf_str(t, "fuzz.urdf").is_ok())
}

/// A Wavefront OBJ mesh.
pub fn obj(data: &[u8]) -> bool {
    text(data).is_some_and(|t| echoslam_worlds::import::parse_obj(t).is_ok())
}

/// An STL mesh, binary or ASCII.
pub fn stl(data: &[u8]) -> bool {
    echoslam_worlds::import::parse_stl(data).is_ok()
}

/// A dataset stream (header, then frame records), decoded frame by frame.
pub fn frame_stream(data: &[u8]) -> bool {
    let Ok(mut decoder) = FrameDecoder::new(Cursor::new(data)) else { return false };
    for _ in 0..MAX_FRAMES {
        match decoder.next_frame() {
            Ok(Some(_)) => {}
            Ok(None) => return true,
            Err(_) => return false,
        }
    }
    true
}

/// A dataset folder (`header.json`, `frames.bin` or `frames.zst`, `closed.json`), packed as three
/// length-prefixed parts ([`pack`]): written to a scratch folder (the records under both names, so that
/// a compressed header finds them too), opened (header, record count or zstd chunks, closing record) and
/// read frame by frame (layout, decompression and checksums).
pub fn dataset_dir(data: &[u8]) -> bool {
    let parts = unpack(data);
    let dir = scratch_dir("target");
    let _ = std::fs::create_dir_all(&dir);
    let records = parts[1].clone();
    if std::fs::write(dir.join(COMPRESSED_FRAMES_FILE), &records).is_err() {
        return false;
    }
    for (name, part) in [HEADER_FILE, FRAMES_FILE, CLOSED_FILE].iter().zip(&parts) {
        let path = dir.join(name);
        // An empty closing record stands for none (a dataset whose writer never finished).
        let written = if part.is_empty() && *name == CLOSED_FILE { std::fs::remove_file(&path).or(Ok(())) } else { std::fs::write(&path, part) };
        if written.is_err() {
            return false;
        }
    }
    let Ok(reader) = DatasetReader::open(&dir) else { return false };
    reader.frames().take(MAX_FRAMES).all(|frame| frame.is_ok())
}

/// Parts as `u32` little-endian length, then the bytes, each in turn.
pub fn pack(parts: &[Vec<u8>]) -> Vec<u8> {
    let mut out = Vec::new();
    for part in parts {
        out.extend_from_slice(&(part.len() as u32).to_le_bytes());
        out.extend_from_slice(part);
    }
    out
}

/// [`pack`]'s three parts back, each cut short where the input ends (missing ones empty).
fn unpack(mut data: &[u8]) -> [Vec<u8>; 3] {
    let mut parts: [Vec<u8>; 3] = Default::default();
    for part in &mut parts {
        if data.len() < 4 {
            break;
        }
        let len = (u32::from_le_bytes([data[0], data[1], data[2], data[3]]) as usize).min(data.len() - 4);
        *part = data[4..4 + len].to_vec();
        data = &data[4 + len..];
    }
    parts
}

/// A scratch folder of this process and thread for `purpose`.
fn scratch_dir(purpose: &str) -> PathBuf {
    std::env::temp_dir().join(format!("echoslam-fuzzing-{purpose}-{}-{:?}", std::process::id(), std::thread::current().id()))
}

/// A TUM trajectory file (ground truth or an estimate to score).
pub fn tum(data: &[u8]) -> bool {
    text(data).is_some_and(|t| echoslam_slam::eval::tum::parse_tum(t, "fuzz.tum").is_ok())
}

/// A replayed command file (time, linear and angular velocity per row).
pub fn command_csv(data: &[u8]) -> bool {
    text(data).is_some_and(|t| echoslam_sim::controllers::parse_command_csv(t, "fuzz.csv").is_ok())
}

/// Deterministic mutations of `seed` (xorshift, seeded from `seed_value`): byte flips, cut, repeated and
/// inserted spans, and tokens that parsers meet at their edges (huge, negative and non-finite numbers,
/// unbalanced brackets and quotes).
pub fn mutations(seed: &[u8], count: usize, seed_value: u64) -> impl Iterator<Item = Vec<u8>> + '_ {
    const TOKENS: &[&[u8]] = &[
        b"1e308", b"-1", b"0", b"nan", b"inf", b"-inf", b"1e9", b"18446744073709551616", b"-0.0", b"[", b"]]",
        b"{", b"\"", b"'''", b"=", b"\n[x]\n", b"\0", b"\xff\xfe", b"<", b"/>", b"facet", b"v ", b"f 1 2 3\n",
    ];
    let mut state = seed_value.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    (0..count).map(move |_| {
        let mut data = seed.to_vec();
        for _ in 0..1 + next() % 4 {
            let len = data.len().max(1);
            let at = (next() as usize) % len;
            match next() % 6 {
                0 if !data.is_empty() => data[at] ^= 1 << (next() % 8),
                1 if !data.is_empty() => {
                    let end = (at + 1 + (next() as usize) % 64).min(data.len());
                    data.drain(at..end);
                }
                2 if !data.is_empty() => {
                    let end = (at + 1 + (next() as usize) % 64).min(data.len());
                    let span = data[at..end].to_vec();
                    data.splice(at..at, span);
                }
                3 => {
                    let token = TOKENS[(next() as usize) % TOKENS.len()];
                    let at = at.min(data.len());
                    data.splice(at..at, token.iter().copied());
                }
                4 if !data.is_empty() => {
                    // Replace a number-looking byte run with a token.
                    let token = TOKENS[(next() as usize) % 9];
                    let end = (at + 1 + (next() as usize) % 8).min(data.len());
                    data.splice(at..end, token.iter().copied());
                }
                _ => {
                    let at = at.min(data.len());
                    data.insert(at, next() as u8);
                }
            }
        }
        data
    })
}

/// Seed inputs: the bundled files and small valid examples of each format.
pub mod seeds {
    use super::*;

    pub fn worlds() -> Vec<Vec<u8>> {
        [
            include_str!("../../worlds/data/office.toml"),
            include_str!("../../worlds/data/lab.toml"),
            include_str!("../../worlds/data/corridor-loop.toml"),
            include_str!("../../worlds/data/arena.toml"),
            include_str!("../../worlds/data/hall.toml"),
        ]
        .iter()
        .map(|t| t.as_bytes().to_vec())
        .collect()
    }

    pub fn scenarios() -> Vec<Vec<u8>> {
        echoslam_sim::scenario::bundled_names()
            .iter()
            .filter_map(|n| echoslam_sim::scenario::Scenario::bundled_text(n))
            .map(|t| t.as_bytes().to_vec())
            .collect()
    }

    pub fn sensors() -> Vec<Vec<u8>> {
        let mut out: Vec<Vec<u8>> = echoslam_sensors::config::SensorConfig::preset_names()
            .iter()
            .map(|n| format!("preset = \"{n}\"\n").into_bytes())
            .collect();
        // Every field written out, so mutations reach each one.
        for name in ["x2-radar", "batslam-sonar"] {
            if let Some(config) = echoslam_sensors::config::SensorConfig::preset(name) {
                out.push(toml::to_string(&config).unwrap_or_default().into_bytes());
            }
        }
        out
    }

    pub fn slam() -> Vec<Vec<u8>> {
        vec![toml::to_string(&echoslam_slam::SlamConfig::default()).unwrap_or_default().into_bytes()]
    }

    pub fn urdf() -> Vec<Vec<u8>> {
        echoslam_robots::bundled_names()
            .iter()
            .filter_map(|n| echoslam_robots::RobotModel::bundled_urdf(n))
            .map(|t| t.as_bytes().to_vec())
            .collect()
    }

    pub fn obj() -> Vec<Vec<u8>> {
        vec![include_bytes!("../../worlds/data/meshes/lathe.obj").to_vec(), b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec()]
    }

    pub fn stl() -> Vec<Vec<u8>> {
        let ascii = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let mut binary = vec![0u8; 80];
        binary.extend_from_slice(&1u32.to_le_bytes());
        for v in [[0.0f32, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            for c in v {
                binary.extend_from_slice(&c.to_le_bytes());
            }
        }
        binary.extend_from_slice(&[0, 0]);
        vec![ascii.to_vec(), binary]
    }

    /// A header of one radar of 2 × 3 samples on mount `tx`, and three frames for it.
    fn example() -> (DatasetHeader, Vec<Frame>) {
        let sensor = SensorInfo {
            name: "radar".into(),
            kind: "radar".into(),
            fs_hz: 1e6,
            t0_s: 0.0,
            channels: 2,
            samples: 3,
            channel_labels: vec!["c0".into(), "c1".into()],
            channel_centre_hz: vec![0.0; 2],
            mount: "tx".into(),
            unit: "V".into(),
            adc_step: 0.0,
        };
        let header = DatasetHeader::new(vec![sensor], vec!["tx".into()]);
        let frames = (0..3u64)
            .map(|index| Frame {
                index,
                time_s: index as f64,
                odometry: Odometry { dx_m: 0.1, dy_m: 0.0, dyaw_rad: 0.01 },
                wheel_ticks: None,
                ground_truth: None,
                mount_poses: vec![echoslam_slam::dataset::Pose3 { position_m: [0.0; 3], rotation_wxyz: [1.0, 0.0, 0.0, 0.0] }],
                echoes: vec![EchoBlock { channels: 2, samples: 3, data: vec![0.5; 6] }],
            })
            .collect();
        (header, frames)
    }

    pub fn frame_stream() -> Vec<Vec<u8>> {
        let (header, frames) = example();
        let Ok(mut encoder) = FrameEncoder::new(Vec::new(), &header) else { return Vec::new() };
        for frame in &frames {
            let _ = encoder.encode(frame);
        }
        vec![encoder.into_inner()]
    }

    /// The example written by the dataset writer and closed, packed as [`super::dataset_dir`] reads it:
    /// once in full storage, once compact (int16 codes of 0.5 V, zstd chunks of 2 frames).
    pub fn dataset_dir() -> Vec<Vec<u8>> {
        let (full, frames) = example();
        let mut compact = full.clone();
        compact.sensors[0].adc_step = 0.5;
        compact.storage = echoslam_slam::Storage { adc_codes: true, zstd_chunk_frames: 2 };
        let mut seeds = Vec::new();
        for header in [full, compact] {
            let dir = scratch_dir("seed");
            let _ = std::fs::remove_dir_all(&dir);
            let written = DatasetWriter::create(&dir, &header)
                .and_then(|mut w| frames.iter().try_for_each(|f| w.append(f)).and_then(|_| w.finish()));
            if written.is_err() {
                return Vec::new();
            }
            let read = |name: &str| std::fs::read(dir.join(name)).unwrap_or_default();
            let records = if header.storage.compressed() { read(COMPRESSED_FRAMES_FILE) } else { read(FRAMES_FILE) };
            seeds.push(pack(&[read(HEADER_FILE), records, read(CLOSED_FILE)]));
            let _ = std::fs::remove_dir_all(&dir);
        }
        seeds
    }

    pub fn tum() -> Vec<Vec<u8>> {
        vec![b"# timestamp tx ty tz qx qy qz qw\n0 1.5 2 0 0 0 0 1\n0.5 1.6 2 0 0 0 0.01 0.99995\n".to_vec()]
    }

    pub fn command_csv() -> Vec<Vec<u8>> {
        vec![b"t_s,v_m_s,omega_rad_s\n0,0.3,0\n1,0.3,0.1\n2,0,0\n".to_vec()]
    }
}
