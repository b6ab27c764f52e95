//! Benchmarks of dataset storage: writing and reading 64 frames shaped like the default office run's
//! (radar 3 × 2602 float32, binaural sonar 2 × 28 263 12-bit ADC codes with noise), full against compact.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use echoslam_slam::dataset::Pose3;
use echoslam_slam::{DatasetHeader, DatasetReader, DatasetWriter, EchoBlock, Frame, Odometry, SensorInfo, Storage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FRAMES: u64 = 64;
/// The sonar's ADC step: 12 bits over ±2 Pa.
const SONAR_STEP: f64 = 4.0 / 4096.0;

fn sensor(name: &str, channels: usize, samples: usize, adc_step: f64) -> SensorInfo {
    SensorInfo {
        name: name.into(),
        kind: name.into(),
        fs_hz: 1e6,
        t0_s: 0.0,
        channels,
        samples,
        channel_labels: (0..channels).map(|c| format!("c{c}")).collect(),
        channel_centre_hz: vec![0.0; channels],
        mount: "base".into(),
        unit: "V".into(),
        adc_step,
    }
}

fn header(storage: Storage) -> DatasetHeader {
    let mut h = DatasetHeader::new(
        vec![sensor("radar", 3, 2602, 0.0), sensor("sonar", 2, 28_263, SONAR_STEP)],
        vec!["base".into()],
    );
    h.storage = storage;
    h
}

/// Frames with the default run's statistics: radar noise in float32, sonar echoes of some hundred codes'
/// spread (the default run's sonar codes have a standard deviation of 264) with blanked starts.
fn frames() -> Vec<Frame> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    (0..FRAMES)
        .map(|index| {
            let radar = (0..3 * 2602).map(|_| rng.random_range(-0.01f32..0.01)).collect();
            let sonar = (0..2 * 28_263)
                .map(|k| if k % 28_263 < 726 { 0.0 } else { (rng.random_range(-300.0f64..300.0).round() * SONAR_STEP) as f32 })
                .collect();
            Frame {
                index,
                time_s: index as f64 * 0.35,
                odometry: Odometry { dx_m: 0.14, dy_m: 0.0, dyaw_rad: 0.001 },
                wheel_ticks: Some([index as i64 * 100, index as i64 * 101]),
                ground_truth: None,
                mount_poses: vec![Pose3::IDENTITY],
                echoes: vec![
                    EchoBlock { channels: 3, samples: 2602, data: radar },
                    EchoBlock { channels: 2, samples: 28_263, data: sonar },
                ],
            }
        })
        .collect()
}

fn storage(c: &mut Criterion) {
    let frames = frames();
    let mut group = c.benchmark_group("dataset");
    group.sample_size(10);
    group.throughput(Throughput::Elements(FRAMES));
    for (name, storage) in [("full", Storage::FULL), ("compact", Storage::COMPACT)] {
        let h = header(storage);
        group.bench_function(format!("write_64_office_frames_{name}"), |b| {
            b.iter_batched(
                || tempfile::tempdir().expect("tempdir"),
                |dir| {
                    let mut w = DatasetWriter::create(dir.path(), &h).expect("create");
                    frames.iter().for_each(|f| w.append(f).expect("append"));
                    w.finish().expect("finish");
                    dir
                },
                BatchSize::PerIteration,
            )
        });
        let dir = tempfile::tempdir().expect("tempdir");
        let mut w = DatasetWriter::create(dir.path(), &h).expect("create");
        frames.iter().for_each(|f| w.append(f).expect("append"));
        w.finish().expect("finish");
        group.bench_function(format!("read_64_office_frames_{name}"), |b| {
            b.iter(|| {
                let r = DatasetReader::open(dir.path()).expect("open");
                r.frames().map(|f| f.expect("frame").index).sum::<u64>()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, storage);
criterion_main!(benches);
