//! Compact datasets (int16 ADC codes in zstd chunks): read back bit for bit, refused off-grid samples,
//! interrupted and followed writes, and the Python loader.

use super::super::tests::*;
use crate::dataset::*;

#[test]
fn compact_datasets_read_back_every_sample_and_pose_bit_for_bit() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = compact_header(16);
    let layout = h.record_layout().expect("layout");
    // The sonar's 5 samples shrink from float32 to int16: 244 − 10 = 234 bytes, padded to 240.
    assert_eq!(layout.field("echo.sonar").expect("sonar").dtype, "<i2");
    assert_eq!(layout.field("echo.radar").expect("radar").dtype, "<f4");
    assert_eq!(layout.record_bytes, 240);
    let frames = write(dir.path(), &h, 40);
    assert!(dir.path().join(COMPRESSED_FRAMES_FILE).exists() && !dir.path().join(FRAMES_FILE).exists());
    let r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!((r.len(), r.truncated_bytes()), (40, 0));
    assert_eq!(r.header(), &h);
    let read = r.read_all().expect("read").frames;
    for (a, b) in read.iter().zip(&frames) {
        assert_eq!(a, b);
        for (x, y) in a.echoes.iter().flat_map(|e| &e.data).zip(b.echoes.iter().flat_map(|e| &e.data)) {
            assert_eq!(x.to_bits(), y.to_bits(), "frame {}", a.index);
        }
    }
    // Any frame by itself, in every chunk (16 + 16 + 8 records).
    for i in [0, 15, 16, 31, 32, 39] {
        assert_eq!(r.frame(i).expect("frame"), frames[i as usize]);
    }
    assert!(r.frame(40).is_err());

    // frames.zst is a plain run of zstd frames: decompressed, it is the uncompressed dataset's frames.bin.
    let plain = tempfile::tempdir().expect("tempdir");
    let mut h_plain = h.clone();
    h_plain.storage.zstd_chunk_frames = 0;
    write(plain.path(), &h_plain, 40);
    let compressed = fs::read(dir.path().join(COMPRESSED_FRAMES_FILE)).expect("read");
    let decompressed = zstd::stream::decode_all(&compressed[..]).expect("zstd -d");
    assert_eq!(decompressed, fs::read(plain.path().join(FRAMES_FILE)).expect("read"));
    // closed.json holds the same checksums: they cover the records, not their compression.
    assert_eq!(
        fs::read_to_string(dir.path().join(CLOSED_FILE)).expect("closed"),
        fs::read_to_string(plain.path().join(CLOSED_FILE)).expect("closed")
    );
}

#[test]
fn a_sample_off_the_adc_grid_is_refused_naming_it_and_the_writer_goes_on() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = compact_header(4);
    let mut w = DatasetWriter::create(dir.path(), &h).expect("create");
    w.append(&frame(&h, 0)).expect("frame 0");
    let mut off = frame(&h, 1);
    off.echoes[1].data[3] = 0.3;
    let err = w.append(&off).expect_err("0.3 is not a multiple of 0.25").to_string();
    assert!(err.contains("frame 1") && err.contains("sensor `sonar` channel 0 sample 3") && err.contains("adc_step 0.25"), "{err}");
    let mut big = frame(&h, 1);
    big.echoes[1].data[0] = 0.25 * 40000.0;
    let err = w.append(&big).expect_err("code 40000 does not fit int16").to_string();
    assert!(err.contains("sample 0"), "{err}");
    w.append(&frame(&h, 1)).expect("frame 1");
    assert_eq!(w.finish().expect("finish"), 2);
}

/// A compact writer in `dir` (chunks of 4) that has taken frames 0–9 and is not finished.
fn ten_compact_frames(dir: &Path) -> (DatasetHeader, DatasetWriter) {
    let h = compact_header(4);
    let mut w = DatasetWriter::create(dir, &h).expect("create");
    for i in 0..10 {
        w.append(&frame(&h, i)).expect("append");
    }
    (h, w)
}

#[test]
fn an_interrupted_compact_dataset_reads_its_whole_chunks() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (h, w) = ten_compact_frames(dir.path());
    // A crash now (no destructor runs): two chunks of 4 are on disk, the 2 frames of the third are lost.
    std::mem::forget(w);
    let mut r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!((r.len(), r.truncated_bytes()), (8, 0));
    assert!(r.unfinished_notice().expect("notice").contains("its 8 whole frames"));
    // A chunk cut short (a crash inside its write) is ignored and reported.
    let path = dir.path().join(COMPRESSED_FRAMES_FILE);
    let bytes = fs::read(&path).expect("read");
    let first = chunks::scan(&File::open(&path).expect("open"), &path, 0, 0, 240, 4).expect("scan").chunks[0];
    fs::write(&path, &bytes[..(first.compressed_bytes as usize + 7)]).expect("truncate");
    r.refresh().expect("refresh");
    assert_eq!(r.len(), 8, "refresh never forgets chunks already found");
    let r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!((r.len(), r.truncated_bytes()), (4, 7));
    assert!(r.truncation_notice().expect("notice").contains("partial chunk of 7 bytes"));
    assert_eq!(r.read_all().expect("read").frames, (0..4).map(|i| frame(&h, i)).collect::<Vec<_>>());
    // Bytes that are no zstd frame are an error naming the byte.
    let mut garbage = bytes[..first.compressed_bytes as usize].to_vec();
    garbage.extend_from_slice(b"not zstd at all");
    fs::write(&path, &garbage).expect("write");
    let err = DatasetReader::open(dir.path()).expect_err("garbage").to_string();
    assert!(err.contains("frames.zst") && err.contains(&format!("byte {}", first.compressed_bytes)), "{err}");
}

#[test]
fn a_compact_writer_dropped_unfinished_writes_its_last_chunk() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (h, w) = ten_compact_frames(dir.path());
    // A run that stops on an error drops its writer: every frame is on disk, the dataset unclosed.
    drop(w);
    let r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!((r.len(), r.truncated_bytes()), (10, 0));
    assert!(r.unfinished_notice().expect("notice").contains("its 10 whole frames"));
    assert_eq!(r.read_all().expect("read").frames, (0..10).map(|i| frame(&h, i)).collect::<Vec<_>>());
}

#[test]
fn a_reader_follows_a_compact_dataset_chunk_by_chunk_as_it_is_written() {
    let dir = tempfile::tempdir().expect("tempdir");
    let h = compact_header(4);
    let mut w = DatasetWriter::create(dir.path(), &h).expect("create");
    let mut r = DatasetReader::open(dir.path()).expect("open");
    assert_eq!(r.len(), 0);
    for i in 0..6 {
        w.append(&frame(&h, i)).expect("append");
    }
    assert_eq!(r.refresh().expect("refresh"), 4);
    for i in 6..9 {
        w.append(&frame(&h, i)).expect("append");
    }
    assert_eq!(r.refresh().expect("refresh"), 8);
    w.finish().expect("finish");
    assert_eq!(r.refresh().expect("refresh"), 9);
    assert_eq!(r.frame(8).expect("frame 8"), frame(&h, 8));
}

#[test]
fn a_compact_stream_carries_int16_codes_uncompressed() {
    let h = compact_header(16);
    let mut bytes = Vec::new();
    let mut enc = FrameEncoder::new(&mut bytes, &h).expect("encoder");
    for i in 0..3 {
        enc.encode(&frame(&h, i)).expect("encode");
    }
    drop(enc);
    let dec = FrameDecoder::new(&bytes[..]).expect("decoder");
    assert_eq!(dec.header().storage, Storage { adc_codes: true, zstd_chunk_frames: 0 });
    assert_eq!(dec.layout().record_bytes, 240);
    let read: Vec<Frame> = dec.map(|f| f.expect("frame")).collect();
    assert_eq!(read, (0..3).map(|i| frame(&h, i)).collect::<Vec<_>>());
}

#[test]
fn python_loader_reads_a_compact_dataset_bit_for_bit() {
    let require = std::env::var("ECHOSLAM_REQUIRE_PYTHON").is_ok_and(|v| v == "1");
    let probe = std::process::Command::new("python3").args(["-c", "import numpy, zstandard"]).output();
    if !probe.as_ref().is_ok_and(|o| o.status.success()) {
        assert!(!require, "ECHOSLAM_REQUIRE_PYTHON=1 but python3 with numpy and zstandard is unavailable: {probe:?}");
        println!("SKIPPED python_loader_reads_a_compact_dataset_bit_for_bit: python3 with numpy and zstandard is not available");
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let h = compact_header(16);
    let frames = write(dir.path(), &h, 40);
    let script = r#"
import json, sys, os
sys.path.insert(0, sys.argv[1])
import numpy as np
from dataset import load_dataset, echoes, Dataset
header, frames, partial = load_dataset(sys.argv[2])
d = Dataset.open(sys.argv[2])
assert d.frame(17)["echoes"][1].tolist() == echoes(frames, "sonar", header)[17].tolist()
out = {"n": len(frames), "partial": partial, "dtype": str(frames["echo.sonar"].dtype),
       "sonar_bits": echoes(frames, "sonar", header).view(np.uint32).tolist(),
       "radar_bits": echoes(frames, "radar", header).view(np.uint32).tolist(),
       "time_s": frames["time_s"].tolist()}
try:
    echoes(frames, "sonar")
    out["unscaled"] = "accepted"
except ValueError as e:
    out["unscaled"] = str(e)
# Cut the last chunk short: its frames are left out and its bytes counted as partial.
path = os.path.join(sys.argv[2], "frames.zst")
data = open(path, "rb").read()
open(path, "wb").write(data[:-5])
os.remove(os.path.join(sys.argv[2], "closed.json"))
import warnings
with warnings.catch_warnings(record=True):
    warnings.simplefilter("always")
    _, cut, cut_partial = load_dataset(sys.argv[2])
out["cut_n"] = len(cut)
out["cut_partial_positive"] = cut_partial > 0
print(json.dumps(out))
"#;
    let v = python_json(script, dir.path());
    assert_eq!((v["n"].as_u64(), v["partial"].as_u64(), v["dtype"].as_str()), (Some(40), Some(0), Some("int16")));
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(v["time_s"][i].as_f64(), Some(f.time_s));
        for (sensor, block) in [("sonar_bits", &f.echoes[1]), ("radar_bits", &f.echoes[0])] {
            let bits: Vec<u32> = block.data.iter().map(|x| x.to_bits()).collect();
            assert_eq!(v[sensor][i].as_array().map(|c| c.iter().flat_map(|row| row.as_array().cloned().unwrap_or_default()).filter_map(|b| b.as_u64()).map(|b| b as u32).collect::<Vec<_>>()), Some(bits), "frame {i} {sensor}");
        }
    }
    assert!(v["unscaled"].as_str().is_some_and(|m| m.contains("int16 ADC codes")), "{}", v["unscaled"]);
    assert_eq!((v["cut_n"].as_u64(), v["cut_partial_positive"].as_bool()), (Some(32), Some(true)));
}
