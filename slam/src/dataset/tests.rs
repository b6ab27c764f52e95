use super::*;

pub(super) fn sensor(name: &str, channels: usize, samples: usize, mount: &str) -> SensorInfo {
    SensorInfo {
        name: name.to_string(),
        kind: name.to_string(),
        fs_hz: 1.0e6,
        t0_s: 1.0e-4,
        channels,
        samples,
        channel_labels: (0..channels).map(|c| format!("ch{c}")).collect(),
        channel_centre_hz: (0..channels).map(|c| 1000.0 * c as f64).collect(),
        mount: mount.to_string(),
        unit: "V".to_string(),
        adc_step: 0.0,
    }
}

/// Two mounts; radar 2 × 3 samples, sonar 1 × 5 samples: 88 + 2·56 + 4·(6 + 5) = 244 bytes, padded to 248.
pub(super) fn header() -> DatasetHeader {
    let mut h = DatasetHeader::new(
        vec![
            sensor("radar", 2, 3, "radar_tx"),
            sensor("sonar", 1, 5, "ear_left"),
        ],
        vec!["radar_tx".to_string(), "ear_left".to_string()],
    );
    h.ticks_per_revolution = 1024;
    h.wheel_radius_m = 0.05;
    h.track_m = 0.3;
    h.provenance = serde_json::json!({"seed": 7, "world": "corridor"});
    h
}

pub(super) fn frame(h: &DatasetHeader, index: u64) -> Frame {
    let i = index as f64;
    let echoes = h
        .sensors
        .iter()
        .enumerate()
        .map(|(s, info)| EchoBlock {
            channels: info.channels,
            samples: info.samples,
            data: (0..info.channels * info.samples)
                .map(|k| (s * 100 + k) as f32 * 0.25 - i as f32)
                .collect(),
        })
        .collect();
    let half = 0.1 * i;
    Frame {
        index,
        time_s: 0.5 * i,
        odometry: Odometry {
            dx_m: 0.01 * i,
            dy_m: -0.002,
            dyaw_rad: 0.003 * i,
        },
        wheel_ticks: index
            .is_multiple_of(2)
            .then_some([index as i64 * 10, -(index as i64) * 11]),
        ground_truth: (index % 3 != 1).then_some(Pose2 {
            x_m: i,
            y_m: -2.0 * i,
            yaw_rad: 0.1 * i,
        }),
        mount_poses: if index % 4 == 3 {
            Vec::new()
        } else {
            vec![
                Pose3 {
                    position_m: [i, 1.0, 0.2],
                    rotation_wxyz: [half.cos(), 0.0, 0.0, half.sin()],
                },
                Pose3::IDENTITY,
            ]
        },
        echoes,
    }
}

pub(super) fn write(dir: &Path, h: &DatasetHeader, n: u64) -> Vec<Frame> {
    let mut w = DatasetWriter::create(dir, h).expect("create");
    let frames: Vec<Frame> = (0..n).map(|i| frame(h, i)).collect();
    for f in &frames {
        w.append(f).expect("append");
    }
    assert_eq!(w.finish().expect("finish"), n);
    frames
}

#[test]
fn layout_offsets_match_the_documented_table() {
    let layout = header().record_layout().expect("layout");
    assert_eq!(layout.record_bytes, 248);
    let offset = |name: &str| layout.field(name).expect(name).offset;
    assert_eq!(offset("time_s"), 8);
    assert_eq!(offset("flags"), 16);
    assert_eq!(offset("odometry_dx_m"), 24);
    assert_eq!(offset("wheel_ticks"), 48);
    assert_eq!(offset("ground_truth_x_m"), 64);
    assert_eq!(offset("mount_pose.radar_tx"), 88);
    assert_eq!(offset("mount_pose.ear_left"), 144);
    assert_eq!(offset("echo.radar"), 200);
    assert_eq!(offset("echo.sonar"), 224);
    assert_eq!(offset("reserved_end"), 244);
    // Fields tile the record without gaps or overlaps.
    let mut end = 0;
    for f in &layout.fields {
        assert_eq!(f.offset, end, "{}", f.name);
        end += f.bytes();
    }
    assert_eq!(end, layout.record_bytes);
}

#[test]
fn round_trip_write_then_read_gives_equal_frames() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    let frames = write(dir.path(), &h, 9);
    let r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!(r.header(), &h);
    assert_eq!(r.len(), 9);
    assert_eq!(r.truncated_bytes(), 0);
    assert_eq!(r.truncation_notice(), None);
    assert_eq!(r.frame(4).expect("frame 4"), frames[4]);
    let all = r.read_all().expect("read_all");
    assert_eq!(all.frames, frames);
    // Absent optional values come back absent.
    assert_eq!(all.frames[1].ground_truth, None);
    assert_eq!(all.frames[1].wheel_ticks, None);
    assert!(all.frames[3].mount_poses.is_empty());
    let size = fs::metadata(dir.path().join(FRAMES_FILE))
        .expect("size")
        .len();
    assert_eq!(size, 9 * 248);
    // Dataset::save / load.
    let dir2 = tempfile::tempdir().expect("tempdir");
    all.save(dir2.path()).expect("save");
    assert_eq!(Dataset::load(dir2.path()).expect("load"), all);
}

#[test]
fn create_refuses_an_existing_dataset_unless_overwriting() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    write(dir.path(), &h, 2);
    let err = DatasetWriter::create(dir.path(), &h).expect_err("must refuse");
    assert!(err.to_string().contains("already exists"), "{err}");
    let w = DatasetWriter::create_overwrite(dir.path(), &h).expect("overwrite");
    assert_eq!(w.finish().expect("finish"), 0);
    assert_eq!(DatasetReader::open(dir.path()).expect("open").len(), 0);
}

#[test]
fn truncated_file_reads_the_whole_prefix_and_reports_the_partial_record() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    let frames = write(dir.path(), &h, 5);
    // An interrupted writer: no closing record, a partial last record.
    fs::remove_file(dir.path().join(CLOSED_FILE)).expect("remove closed.json");
    let path = dir.path().join(FRAMES_FILE);
    let f = OpenOptions::new().write(true).open(&path).expect("open");
    f.set_len(3 * 248 + 17).expect("truncate");
    drop(f);
    let r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!(r.len(), 3);
    assert_eq!(r.truncated_bytes(), 17);
    assert_eq!(
        r.truncation_notice().as_deref(),
        Some("dataset has 3 whole frames; a trailing partial frame of 17 bytes (interrupted write) is ignored")
    );
    assert_eq!(r.read_all().expect("read").frames, frames[..3]);
    assert!(r.frame(3).is_err());
}

#[test]
fn reader_sees_frames_appended_after_it_opened() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    let mut w = DatasetWriter::create(dir.path(), &h).expect("create");
    w.append(&frame(&h, 0)).expect("append");
    let mut r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!(r.len(), 1);
    w.append(&frame(&h, 1)).expect("append");
    w.append(&frame(&h, 2)).expect("append");
    assert_eq!(r.len(), 1, "len is fixed until refresh");
    assert_eq!(r.refresh().expect("refresh"), 3);
    assert_eq!(r.frame(2).expect("frame"), frame(&h, 2));
}

pub(super) fn header_text(dir: &Path) -> String {
    fs::read_to_string(dir.join(HEADER_FILE)).expect("read header")
}

pub(super) fn open_error_after_edit(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let dir = tempfile::tempdir().expect("tempdir");
    write(dir.path(), &header(), 1);
    let mut v: serde_json::Value = serde_json::from_str(&header_text(dir.path())).expect("json");
    edit(&mut v);
    fs::write(dir.path().join(HEADER_FILE), v.to_string()).expect("write");
    let err = DatasetReader::open(dir.path())
        .expect_err("must fail")
        .to_string();
    assert!(err.contains(HEADER_FILE), "error must name the file: {err}");
    err
}

#[test]
fn corrupt_headers_give_errors_naming_file_and_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    write(dir.path(), &header(), 1);
    let text = header_text(dir.path());
    fs::write(dir.path().join(HEADER_FILE), &text[..text.len() / 2]).expect("write");
    let err = DatasetReader::open(dir.path())
        .expect_err("bad json")
        .to_string();
    assert!(
        err.contains("header.json") && err.contains("not valid JSON"),
        "{err}"
    );

    let err = open_error_after_edit(|v| v["format_version"] = 3.into());
    assert!(
        err.contains("`format_version`") && err.contains("version 3 is not supported"),
        "{err}"
    );
    let err = open_error_after_edit(|v| {
        v["format_version"] = 1.into();
        v["sensors"][1]["adc_step"] = 0.5.into();
    });
    assert!(err.contains("`sensors[1].adc_step`") && err.contains("needs format_version 2"), "{err}");

    let err = open_error_after_edit(|v| {
        v["sensors"][1]["channel_labels"] = serde_json::json!(["a", "b"])
    });
    assert!(
        err.contains("`sensors[1].channel_labels`") && err.contains("2 labels for 1 channels"),
        "{err}"
    );

    let err = open_error_after_edit(|v| {
        v.as_object_mut().expect("object").remove("mounts");
    });
    assert!(err.contains("field `mounts`: missing"), "{err}");

    let err = open_error_after_edit(|v| {
        v["sensors"][0]
            .as_object_mut()
            .expect("object")
            .remove("fs_hz");
    });
    assert!(
        err.contains("`sensors[0]`") && err.contains("fs_hz"),
        "{err}"
    );

    let err = open_error_after_edit(|v| v["sensors"][0]["samples"] = 4.into());
    assert!(
        err.contains("`record_layout`") && err.contains("echo.radar"),
        "{err}"
    );

    let err = open_error_after_edit(|v| v["sensors"][0]["mount"] = "nowhere".into());
    assert!(err.contains("`sensors[0].mount`"), "{err}");

    let err = open_error_after_edit(|v| v["colour"] = "blue".into());
    assert!(
        err.contains("`colour`") && err.contains("unknown field"),
        "{err}"
    );

    let err = open_error_after_edit(|v| v["format"] = "something-else".into());
    assert!(err.contains("`format`"), "{err}");
}

#[test]
fn invalid_frames_are_refused_with_frame_sensor_and_sample() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    let mut w = DatasetWriter::create(dir.path(), &h).expect("create");
    w.append(&frame(&h, 0)).expect("append");

    let mut f = frame(&h, 1);
    f.echoes[1] = EchoBlock::zeros(1, 4);
    let err = w.append(&f).expect_err("shape");
    assert!(
        matches!(err, DatasetError::BadFrame { index: 1, .. }),
        "{err:?}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("frame 1") && msg.contains("sensor `sonar`") && msg.contains("1 × 5"),
        "{msg}"
    );

    let mut f = frame(&h, 1);
    f.echoes[0].data[5] = f32::NAN;
    let msg = w.append(&f).expect_err("nan").to_string();
    assert!(
        msg.contains("frame 1: sensor `radar` channel 1 sample 2"),
        "{msg}"
    );

    let mut f = frame(&h, 1);
    f.odometry.dyaw_rad = f64::NAN;
    let msg = w.append(&f).expect_err("nan odometry").to_string();
    assert!(
        msg.contains("frame 1") && msg.contains("odometry.dyaw_rad"),
        "{msg}"
    );

    let mut f = frame(&h, 1);
    f.echoes.pop();
    let msg = w.append(&f).expect_err("missing block").to_string();
    assert!(
        msg.contains("1 echo blocks") && msg.contains("2 sensors"),
        "{msg}"
    );

    let msg = w.append(&frame(&h, 2)).expect_err("gap").to_string();
    assert!(
        msg.contains("frame 2") && msg.contains("expected frame 1"),
        "{msg}"
    );

    let mut f = frame(&h, 1);
    f.time_s = -1.0;
    assert!(w
        .append(&f)
        .expect_err("time")
        .to_string()
        .contains("before the previous"));

    let mut f = frame(&h, 1);
    f.mount_poses[0].rotation_wxyz = [2.0, 0.0, 0.0, 0.0];
    assert!(w
        .append(&f)
        .expect_err("quaternion")
        .to_string()
        .contains("quaternion norm"));

    // Refused frames wrote nothing; the writer is still usable.
    w.append(&frame(&h, 1)).expect("append");
    assert_eq!(w.finish().expect("finish"), 2);
    assert_eq!(
        DatasetReader::open(dir.path())
            .expect("open")
            .read_all()
            .expect("read")
            .frames
            .len(),
        2
    );
}

#[test]
fn corrupt_record_is_reported_with_its_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    write(dir.path(), &h, 3);
    let path = dir.path().join(FRAMES_FILE);
    let mut bytes = fs::read(&path).expect("read");
    bytes[248..256].copy_from_slice(&7u64.to_le_bytes()); // index of record 1
    bytes[2 * 248 + 200..2 * 248 + 204].copy_from_slice(&f32::NAN.to_le_bytes()); // radar sample 0 of record 2
    fs::write(&path, &bytes).expect("write");
    let r = DatasetReader::open(dir.path()).expect("open");
    assert!(r.frame(0).is_ok());
    let msg = r.frame(1).expect_err("index").to_string();
    assert!(
        msg.contains("frame 1") && msg.contains("holds frame index 7"),
        "{msg}"
    );
    let msg = r.frame(2).expect_err("nan").to_string();
    assert!(
        msg.contains("frame 2: sensor `radar` channel 0 sample 0"),
        "{msg}"
    );
    let collected: Vec<_> = r.frames().collect();
    assert_eq!(
        collected.len(),
        2,
        "the iterator stops after the first error"
    );
}

#[test]
fn bad_headers_are_refused_before_writing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut h = header();
    h.sensors[1].name = "radar".to_string();
    let msg = DatasetWriter::create(dir.path(), &h)
        .expect_err("duplicate")
        .to_string();
    assert!(
        msg.contains("`sensors[1].name`") && msg.contains("duplicate"),
        "{msg}"
    );
    let mut h = header();
    h.sensors[0].fs_hz = 0.0;
    assert!(h
        .validate()
        .expect_err("fs")
        .to_string()
        .contains("`sensors[0].fs_hz`"));
    assert!(!dir.path().join(HEADER_FILE).exists());
}

#[test]
fn stream_round_trip_and_truncated_stream() {
    let h = header();
    let frames: Vec<Frame> = (0..4).map(|i| frame(&h, i)).collect();
    let mut enc = FrameEncoder::new(Vec::new(), &h).expect("encoder");
    for f in &frames {
        enc.encode(f).expect("encode");
    }
    let bytes = enc.into_inner();
    let dec = FrameDecoder::new(bytes.as_slice()).expect("decoder");
    assert_eq!(dec.header(), &h);
    let decoded: Vec<Frame> = dec.collect::<Result<_, _>>().expect("decode");
    assert_eq!(decoded, frames);

    // The records after the stream header are byte for byte those of frames.bin.
    let dir = tempfile::tempdir().expect("tempdir");
    write(dir.path(), &h, 4);
    let file_bytes = fs::read(dir.path().join(FRAMES_FILE)).expect("read");
    assert_eq!(
        &bytes[bytes.len() - file_bytes.len()..],
        file_bytes.as_slice()
    );

    let cut = &bytes[..bytes.len() - 100];
    let mut dec = FrameDecoder::new(cut).expect("decoder");
    for _ in 0..3 {
        assert!(dec.next_frame().expect("whole frame").is_some());
    }
    let msg = dec.next_frame().expect_err("partial").to_string();
    assert!(
        msg.contains("frame 3") && msg.contains("148 bytes into a 248-byte record"),
        "{msg}"
    );

    let msg = FrameDecoder::new(&b"NOTASTREAM......"[..])
        .expect_err("magic")
        .to_string();
    assert!(msg.contains("magic"), "{msg}");
}

/// Runs `python/echoslam/dataset.py` (numpy + json only) on a written dataset and compares values.
/// Skips with a message when python3 or numpy is missing, unless `ECHOSLAM_REQUIRE_PYTHON=1`.
/// Runs `script` with python3 (argv: the loader's folder, `dir`) and parses what it prints as JSON.
pub(super) fn python_json(script: &str, dir: &Path) -> serde_json::Value {
    let loader_dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../python/echoslam");
    let out = std::process::Command::new("python3")
        .args(["-c", script, loader_dir, &dir.display().to_string()])
        .output()
        .expect("run python3");
    assert!(out.status.success(), "python failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("python output is JSON")
}

#[test]
fn python_loader_reads_the_written_dataset() {
    let require = std::env::var("ECHOSLAM_REQUIRE_PYTHON").is_ok_and(|v| v == "1");
    let probe = std::process::Command::new("python3")
        .args(["-c", "import numpy"])
        .output();
    if !probe.as_ref().is_ok_and(|o| o.status.success()) {
        assert!(
            !require,
            "ECHOSLAM_REQUIRE_PYTHON=1 but python3 with numpy is unavailable: {probe:?}"
        );
        println!(
            "SKIPPED python_loader_reads_the_written_dataset: python3 with numpy is not available"
        );
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    let frames = write(dir.path(), &h, 6);
    // Append a partial record, as an interrupted writer leaves one (without a closing record), to check
    // that the loader ignores it too.
    fs::remove_file(dir.path().join(CLOSED_FILE)).expect("remove closed.json");
    let mut f = OpenOptions::new()
        .append(true)
        .open(dir.path().join(FRAMES_FILE))
        .expect("open");
    f.write_all(&[0u8; 30]).expect("write");
    drop(f);
    // The same frames as a live stream, saved to a file.
    let mut enc = FrameEncoder::new(Vec::new(), &h).expect("encoder");
    frames.iter().for_each(|f| enc.encode(f).expect("encode"));
    fs::write(dir.path().join("stream.bin"), enc.into_inner()).expect("write stream");
    let script = r#"
import json, sys
sys.path.insert(0, sys.argv[1])
import numpy as np
from dataset import load_dataset, echoes, ground_truth, read_stream
header, frames, partial = load_dataset(sys.argv[2])
with open(sys.argv[2] + "/stream.bin", "rb") as f:
    stream_header, stream_frames, stream_partial = read_stream(f)
assert stream_header == header and stream_partial == 0
assert stream_frames.tobytes() == frames.tobytes()
gt = ground_truth(frames)
out = {
    "n": int(len(frames)), "partial": int(partial), "itemsize": int(frames.dtype.itemsize),
    "index": frames["index"].tolist(), "time_s": frames["time_s"].tolist(),
    "dx": frames["odometry_dx_m"].tolist(), "dyaw": frames["odometry_dyaw_rad"].tolist(),
    "ticks": frames["wheel_ticks"].tolist(), "flags": frames["flags"].tolist(),
    "gt_x": [None if np.isnan(v) else float(v) for v in gt[:, 0]],
    "mount0": frames["mount_pose.radar_tx"][0].tolist(),
    "radar": echoes(frames, "radar").tolist(), "sonar_shape": list(echoes(frames, "sonar").shape),
    "sonar": echoes(frames, "sonar").tolist(), "seed": header["provenance"]["seed"],
}
print(json.dumps(out))
"#;
    let v = python_json(script, dir.path());
    assert_eq!(v["n"], 6);
    assert_eq!(v["partial"], 30);
    assert_eq!(v["itemsize"], 248);
    assert_eq!(v["seed"], 7);
    assert_eq!(v["sonar_shape"], serde_json::json!([6, 1, 5]));
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(v["index"][i], f.index);
        assert_eq!(v["time_s"][i].as_f64(), Some(f.time_s));
        assert_eq!(v["dx"][i].as_f64(), Some(f.odometry.dx_m));
        assert_eq!(v["dyaw"][i].as_f64(), Some(f.odometry.dyaw_rad));
        assert_eq!(v["gt_x"][i].as_f64(), f.ground_truth.map(|p| p.x_m));
        let ticks = f.wheel_ticks.unwrap_or([0, 0]);
        assert_eq!(v["ticks"][i], serde_json::json!(ticks));
        for c in 0..2 {
            for s in 0..3 {
                let want = f64::from(f.echoes[0].data[c * 3 + s]);
                assert_eq!(
                    v["radar"][i][c][s].as_f64(),
                    Some(want),
                    "frame {i} radar[{c}][{s}]"
                );
            }
        }
        for s in 0..5 {
            assert_eq!(
                v["sonar"][i][0][s].as_f64(),
                Some(f64::from(f.echoes[1].data[s]))
            );
        }
    }
    assert_eq!(
        v["flags"][0],
        FLAG_GROUND_TRUTH | FLAG_WHEEL_TICKS | FLAG_MOUNT_POSES
    );
    assert_eq!(v["flags"][1], FLAG_MOUNT_POSES);
    let m = &frames[0].mount_poses[0];
    let want: Vec<f64> = m
        .position_m
        .iter()
        .chain(&m.rotation_wxyz)
        .copied()
        .collect();
    assert_eq!(v["mount0"], serde_json::json!(want));
}

/// The example `header.json` in slam/README.md is a valid header whose layout the code agrees with.
#[test]
fn readme_example_header_is_valid() {
    let readme = include_str!("../../README.md");
    let start = readme.find("```json\n").expect("README has a json block") + "```json\n".len();
    let end = start + readme[start..].find("```").expect("block ends");
    let codec = header_from_json(&readme[start..end], "README.md").expect("README example header");
    assert_eq!(codec.layout.record_bytes, 8336);
    assert_eq!(codec.header.sensors[0].channels, 2);
}

#[test]
fn a_finished_dataset_is_closed_with_its_frame_count_and_checksums() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    let frames = write(dir.path(), &h, 600);
    let r = DatasetReader::open(dir.path()).expect("open");
    let closed = r.closed().expect("closed.json");
    assert_eq!(closed.frames, 600);
    assert_eq!(closed.chunk_frames, CHECKSUM_CHUNK_FRAMES);
    // 256 + 256 + 88 frames: the CRC-32 of each chunk's records.
    let bytes = fs::read(dir.path().join(FRAMES_FILE)).expect("read");
    let expected: Vec<u32> = bytes.chunks(256 * 248).map(crc32fast::hash).collect();
    assert_eq!(closed.crc32, expected);
    assert_eq!(r.unfinished_notice(), None);
    assert_eq!(r.read_all().expect("read").frames, frames);
}

#[test]
fn a_dataset_its_writer_never_closed_reads_with_a_notice() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    let mut w = DatasetWriter::create(dir.path(), &h).expect("create");
    for i in 0..3 {
        w.append(&frame(&h, i)).expect("append");
    }
    drop(w);
    let r = DatasetReader::open(dir.path()).expect("open");
    assert!(r.closed().is_none());
    let notice = r.unfinished_notice().expect("a notice");
    assert!(notice.contains("was not closed") && notice.contains("its 3 whole frames"), "{notice}");
    assert_eq!(r.read_all().expect("read").frames.len(), 3);
}

#[test]
fn records_changed_after_closing_fail_naming_the_frames() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    write(dir.path(), &h, 600);
    let path = dir.path().join(FRAMES_FILE);
    let clean = fs::read(&path).expect("read");
    // One bit of a radar sample of frame 300: still a valid record, so only the checksum can tell.
    let mut bytes = clean.clone();
    bytes[300 * 248 + 200] ^= 1;
    fs::write(&path, &bytes).expect("write");
    let r = DatasetReader::open(dir.path()).expect("open");
    assert!(r.frame(300).is_ok(), "the record itself is valid");
    let err = r.read_all().expect_err("checksum").to_string();
    assert!(err.contains("frames 256–511: checksum") && err.contains("changed after they were written"), "{err}");
    // Frames cut off or added after closing: refused at open, naming both counts.
    fs::write(&path, &clean[..599 * 248]).expect("write");
    let err = DatasetReader::open(dir.path()).expect_err("count").to_string();
    assert!(err.contains("holds 599 whole frames") && err.contains("says 600 frames"), "{err}");
    // A damaged closing record is named as such.
    fs::write(&path, &clean).expect("write");
    fs::write(dir.path().join(CLOSED_FILE), "{\"frames\": 600}").expect("write");
    let err = DatasetReader::open(dir.path()).expect_err("closed.json").to_string();
    assert!(err.contains("closed.json: not a closing record"), "{err}");
}

#[test]
fn overwriting_a_dataset_removes_its_old_closing_record_first() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = header();
    write(dir.path(), &h, 4);
    let mut w = DatasetWriter::create_overwrite(dir.path(), &h).expect("overwrite");
    assert!(!dir.path().join(CLOSED_FILE).exists(), "the old closing record must go before new records come");
    w.append(&frame(&h, 0)).expect("append");
    assert_eq!(w.finish().expect("finish"), 1);
    assert_eq!(DatasetReader::open(dir.path()).expect("open").closed().map(|c| c.frames), Some(1));
}

#[test]
fn version_1_datasets_still_read_and_write() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut h = header();
    h.format_version = 1;
    let frames = write(dir.path(), &h, 5);
    let text = header_text(dir.path());
    assert!(text.contains("\"format_version\": 1") && !text.contains("storage") && !text.contains("adc_step"));
    let r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!(r.header().format_version, 1);
    assert_eq!(r.read_all().expect("read").frames, frames);
    let mut compact = compact_header(4);
    compact.format_version = 1;
    let err = DatasetWriter::create(tempfile::tempdir().expect("tempdir").path(), &compact).expect_err("v1").to_string();
    assert!(err.contains("needs format_version 2"), "{err}");
}

#[test]
#[cfg(unix)]
pub(super) fn a_writer_stops_before_the_disk_reserve_and_leaves_its_frames_readable() {
    let dir = tempfile::tempdir().expect("tempdir");
    assert!(super::writer::free_disk_bytes(dir.path()).expect("statvfs") > 0);
    // No disk keeps an exabyte free: every record is refused, naming the setting, and nothing is lost.
    let h = header();
    let mut w = DatasetWriter::create(dir.path(), &h).expect("create");
    w.append(&frame(&h, 0)).expect("frame 0");
    w.set_disk_reserve(1 << 60, "dataset.disk_reserve_gb");
    let err = w.append(&frame(&h, 1)).expect_err("reserve").to_string();
    assert!(err.contains("less than the 1152921504.61 GB reserve `dataset.disk_reserve_gb`") && err.contains("frames from 1 on"), "{err}");
    w.set_disk_reserve(0, "");
    w.append(&frame(&h, 1)).expect("the full writer goes on");
    assert_eq!(w.finish().expect("finish"), 2);
    // A compact writer finds out when a chunk is full: its records are not written, the chunks before are.
    let dir = tempfile::tempdir().expect("tempdir");
    let h = compact_header(4);
    let mut w = DatasetWriter::create(dir.path(), &h).expect("create");
    for i in 0..6 {
        w.append(&frame(&h, i)).expect("append");
    }
    w.set_disk_reserve(1 << 60, "dataset.disk_reserve_gb");
    w.append(&frame(&h, 6)).expect("buffered in the chunk");
    let err = w.append(&frame(&h, 7)).expect_err("reserve").to_string();
    assert!(err.contains("frames from 4 on are not written (the 4 before are readable)"), "{err}");
    assert!(w.append(&frame(&h, 8)).is_err(), "a writer with a lost chunk takes no more frames");
    drop(w);
    let r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!(r.read_all().expect("read").frames, (0..4).map(|i| frame(&h, i)).collect::<Vec<_>>());
}

/// [`header`] with the sonar on an ADC grid of 1/4 (the samples [`frame`] makes are multiples of 0.25),
/// stored compact with chunks of `chunk_frames`.
pub(super) fn compact_header(chunk_frames: u64) -> DatasetHeader {
    let mut h = header();
    h.sensors[1].adc_step = 0.25;
    h.storage = Storage { adc_codes: true, zstd_chunk_frames: chunk_frames };
    h
}
