//! Front-end cost per frame, on synthetic echoes:
//! - binaural sonar pulse: 2 ears × 63 ms (3 ms call + 60 ms of echoes) at 500 kS/s → cochleogram;
//! - 3-band radar frame: 3 pulses × 2700 samples at 39 GS/s (~10 m) → spectrogram and raw envelope.

use criterion::{criterion_group, criterion_main, Criterion};
use echoslam_slam::frontend::{
    FrontEnd, FrontEndConfig, RadarSpectrogramConfig, RawWaveformConfig, Template,
};
use echoslam_slam::{DatasetHeader, EchoBlock, Frame, Odometry, SensorInfo};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

fn sensor(
    name: &str,
    fs_hz: f64,
    channels: usize,
    samples: usize,
    centres_hz: Vec<f64>,
) -> SensorInfo {
    SensorInfo {
        name: name.into(),
        kind: name.into(),
        fs_hz,
        t0_s: 0.0,
        channels,
        samples,
        channel_labels: (0..channels).map(|c| format!("ch{c}")).collect(),
        channel_centre_hz: centres_hz,
        mount: name.into(),
        unit: "V".into(),
        adc_step: 0.0,
    }
}

fn header(sensors: Vec<SensorInfo>) -> DatasetHeader {
    DatasetHeader {
        format_version: 1,
        sensors,
        mounts: vec![],
        ticks_per_revolution: 0,
        wheel_radius_m: 0.0,
        track_m: 0.0,
        provenance: serde_json::Value::Null,
        storage: Default::default(),
    }
}

fn frame(blocks: Vec<EchoBlock>) -> Frame {
    Frame {
        index: 0,
        time_s: 0.0,
        odometry: Odometry::default(),
        wheel_ticks: None,
        ground_truth: None,
        mount_poses: vec![],
        echoes: blocks,
    }
}

/// `pulse` added at 40 random delays with random gains per channel, plus a little noise.
fn echoes(rng: &mut ChaCha8Rng, channels: usize, samples: usize, pulse: &[f32]) -> EchoBlock {
    let mut data = vec![0.0f32; channels * samples];
    for ch in 0..channels {
        let row = &mut data[ch * samples..(ch + 1) * samples];
        for _ in 0..40 {
            let delay = rng.random_range(0..samples - pulse.len());
            let gain: f32 = rng.random::<f32>() * 0.5;
            for (i, &p) in pulse.iter().enumerate() {
                row[delay + i] += gain * p;
            }
        }
        row.iter_mut()
            .for_each(|x| *x += 1e-3 * (rng.random::<f32>() - 0.5));
    }
    EchoBlock {
        channels,
        samples,
        data,
    }
}

fn sonar_call(fs: f64) -> Vec<f32> {
    let len = (3e-3 * fs) as usize;
    let (f0, f1, d) = (100e3, 20e3, 3e-3);
    let k = (f0 - f1) / (f0 * f1 * d);
    (0..len)
        .map(|n| {
            let t = n as f64 / fs;
            let w = 0.54 - 0.46 * (2.0 * PI * n as f64 / (len - 1) as f64).cos();
            (w * (2.0 * PI * (1.0 + k * f0 * t).ln() / k).sin()) as f32
        })
        .collect()
}

fn radar_pulse(fs: f64, centre_hz: f64) -> Vec<f32> {
    (0..200)
        .map(|n| {
            let x = (n as f64 - 100.0) / 25.0;
            ((-0.5 * x * x).exp() * (2.0 * PI * centre_hz * n as f64 / fs).cos()) as f32
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let fs = 500e3;
    let samples = 31_500;
    let sonar = sensor("sonar", fs, 2, samples, vec![0.0, 0.0]);
    let sonar_frame = frame(vec![echoes(&mut rng, 2, samples, &sonar_call(fs))]);
    let mut fe = FrontEnd::new(&FrontEndConfig::default(), &header(vec![sonar])).unwrap();
    let mut out = Template::default();
    c.bench_function("frontend/sonar_cochleogram_2x31500_16ch", |b| {
        b.iter(|| fe.template_into(&sonar_frame, &mut out).unwrap())
    });

    let fs = 39e9;
    let samples = 2700;
    let centres = vec![6.4e9, 7.3e9, 7.8e9];
    let radar = sensor("radar", fs, 3, samples, centres.clone());
    let mut block = echoes(&mut rng, 3, samples, &radar_pulse(fs, 7.3e9));
    let _ = &mut block;
    let radar_frame = frame(vec![block]);
    let h = header(vec![radar]);
    let mut spectrogram = FrontEnd::new(
        &FrontEndConfig::RadarSpectrogram(RadarSpectrogramConfig::default()),
        &h,
    )
    .unwrap();
    c.bench_function("frontend/radar_spectrogram_3x2700", |b| {
        b.iter(|| spectrogram.template_into(&radar_frame, &mut out).unwrap())
    });
    let mut raw = FrontEnd::new(
        &FrontEndConfig::RawWaveform(RawWaveformConfig::default()),
        &h,
    )
    .unwrap();
    c.bench_function("frontend/radar_raw_envelope_3x2700", |b| {
        b.iter(|| raw.template_into(&radar_frame, &mut out).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
