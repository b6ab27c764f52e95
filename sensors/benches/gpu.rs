//! Batch synthesis throughput (pulses/s), GPU against CPU (feature `gpu`): a batch of 64 binaural sonar
//! pulses (batslam-sonar) and of 64 three-pulse radar frames (x2-radar), 1000 hand-made paths each, from
//! gathered synthesis inputs through the receiver chain. The CPU batch runs on the current rayon pool (all
//! cores); the GPU batch does the per-bin path sums on the adapter and the inverse FFTs and receiver chain
//! on that pool.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use echoslam_sensors::config::SensorConfig;
use echoslam_sensors::engine::{EchoEngine, PathSource, SynthesisInputs};
use echoslam_sensors::gpu::plan::DirectPlan;
use echoslam_sensors::gpu::{Backend, BatchRenderer};
use echoslam_sensors::paths::Path;
use rustfft::num_complex::Complex64;
use std::hint::black_box;

const BATCH: usize = 64;
const PATHS: usize = 1000;


fn free_field(path: &Path, _f: &[f64], out: &mut [Complex64]) {
    out.iter_mut().for_each(|o| *o = Complex64::new(1.0 / path.length_m, 0.0));
}

fn bench_batch(c: &mut Criterion) {
    let mut group = c.benchmark_group("batch_synthesis");
    group.sample_size(10);
    group.throughput(Throughput::Elements(BATCH as u64));
    for preset in ["batslam-sonar", "x2-radar"] {
        let config = SensorConfig::preset(preset).expect("preset");
        let engine = EchoEngine::new(&config).expect("engine");
        let mut scratch = engine.scratch();
        let inputs: Vec<SynthesisInputs> = (0..BATCH as u64)
            .map(|s| {
                let source = PathSource::Custom { paths: &config.synthetic_paths(PATHS, s), transfer: &free_field };
                engine.synthesis_inputs(&mut scratch, source).expect("inputs")
            })
            .collect();
        let indices: Vec<u64> = (0..BATCH as u64).collect();
        let id = format!("{preset}/{BATCH}x{PATHS}");
        // Work of the direct sum: one complex term per path, bin and channel.
        let terms: usize = (0..engine.channel_count())
            .map(|ch| {
                let plan = DirectPlan::new(&engine, engine.channel_pulse(ch)).expect("plan");
                let paths: usize = inputs.iter().map(|x| x.delays_s[ch].len()).sum();
                paths * plan.bin_count()
            })
            .sum();
        eprintln!("{id}: {terms} path·bin terms per batch ({:.1} per pulse)", terms as f64 / BATCH as f64);
        let cpu = BatchRenderer::new(engine.clone(), Backend::Cpu).expect("cpu");
        group.bench_function(BenchmarkId::new("cpu", &id), |b| b.iter(|| black_box(cpu.render_inputs(&inputs, &indices).expect("cpu batch"))));
        match BatchRenderer::new(engine, Backend::Gpu) {
            Ok(gpu) => {
                eprintln!("{}", gpu.note().unwrap_or("GPU backend"));
                group.bench_function(BenchmarkId::new("gpu", &id), |b| {
                    b.iter(|| black_box(gpu.render_inputs(&inputs, &indices).expect("gpu batch")))
                });
            }
            Err(e) => eprintln!("SKIPPED gpu/{id}: {e}"),
        }
    }
    group.finish();
}

criterion_group!(benches, bench_batch);
criterion_main!(benches);
