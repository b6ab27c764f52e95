//! Synthesis cost per pulse with hand-made paths: one binaural sonar pulse (batslam-sonar) and one
//! three-pulse radar frame (x2-radar), 1000 and 5000 paths, full chain (patterns, transfer, synthesis,
//! noise, ADC) and the synthesis step alone.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use echoslam_sensors::config::SensorConfig;
use echoslam_sensors::engine::{EchoEngine, PathSource};
use echoslam_sensors::paths::Path;
use echoslam_sensors::synthesis::Synthesizer;
use rustfft::num_complex::Complex64;
use std::hint::black_box;


fn free_field(path: &Path, _f: &[f64], out: &mut [Complex64]) {
    out.iter_mut().for_each(|o| *o = Complex64::new(1.0 / path.length_m, 0.0));
}

fn bench_render(c: &mut Criterion) {
    let mut group = c.benchmark_group("render_pulse");
    for preset in ["batslam-sonar", "x2-radar"] {
        let config = SensorConfig::preset(preset).expect("preset");
        let engine = EchoEngine::new(&config).expect("engine");
        let mut scratch = engine.scratch();
        for n in [1000usize, 5000] {
            let paths = config.synthetic_paths(n, 1);
            group.bench_with_input(BenchmarkId::new(preset, n), &paths, |b, paths| {
                let mut pulse = 0u64;
                b.iter(|| {
                    pulse += 1;
                    let source = PathSource::Custom { paths, transfer: &free_field };
                    black_box(engine.render(&mut scratch, source, pulse).expect("render"))
                })
            });
        }
    }
    group.finish();
}

fn bench_synthesis_only(c: &mut Criterion) {
    let mut group = c.benchmark_group("synthesise_channel");
    for preset in ["batslam-sonar", "x2-radar"] {
        let config = SensorConfig::preset(preset).expect("preset");
        let synth = first_pulse_synthesizer(&config);
        let mut scratch = synth.scratch();
        let bands = synth.bands();
        for n in [1000usize, 5000] {
            let paths = config.synthetic_paths(n, 2);
            let delays: Vec<f64> = paths.paths.iter().map(|p| p.delay_s).collect();
            let gains: Vec<Complex64> = (0..n * bands).map(|i| Complex64::from_polar(1e-2, i as f64 * 0.7)).collect();
            let mut out = vec![0.0; synth.output_len()];
            group.bench_function(BenchmarkId::new(preset, n), |b| {
                b.iter(|| {
                    synth.synthesise(&mut scratch, &delays, &gains, &mut out);
                    black_box(out[0])
                })
            });
        }
    }
    group.finish();
}

/// The synthesizer of the config's first pulse, as the engine builds it (without receiver filters).
fn first_pulse_synthesizer(config: &SensorConfig) -> Synthesizer {
    Synthesizer::new(
        &config.pulses[0].sample(config.fs_hz),
        config.window_start_s(),
        config.samples_per_channel(),
        &config.synthesis,
        &|_| Complex64::new(1.0, 0.0),
        0.0,
        "bench",
    )
    .expect("synthesizer")
}

criterion_group!(benches, bench_render, bench_synthesis_only);
criterion_main!(benches);
