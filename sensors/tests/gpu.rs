//! GPU batch synthesis against the CPU engine (feature `gpu`).
//!
//! Tolerance: relative RMS difference ≤ 1·10⁻³ (−60 dB) between the GPU and CPU channels; the CPU's
//! fractional-delay kernel alone is specified below −60 dB; against the same direct sum evaluated in f64
//! the GPU's f32 arithmetic stays ≤ 1·10⁻⁵.
//! Where no adapter opens the tests print why and pass, unless `ECHOSLAM_REQUIRE_GPU=1` (set in CI, which
//! installs Mesa's software Vulkan), where they fail.
#![cfg(feature = "gpu")]

use echoslam_sensors::config::SensorConfig;
use echoslam_sensors::engine::{Echo, EchoEngine, PathSource, SynthesisInputs};
use echoslam_sensors::gpu::plan::DirectPlan;
use echoslam_sensors::gpu::{Backend, BatchError, BatchRenderer, PulseRequest};
use echoslam_sensors::paths::{Path, Paths};
use echoslam_sensors::receiver::NoiseConfig;
use echoslam_sensors::waveform::{WaveformConfig, Window};
use echoslam_sensors::Pose3;
use echoslam_worlds::{Material, World};
use rustfft::num_complex::{Complex32, Complex64};
use std::io::Write;

/// Relative RMS difference of GPU and CPU output allowed (−60 dB).
const TOLERANCE: f64 = 1e-3;
/// Relative RMS difference allowed between the GPU and the same direct sum in f64 (f32 arithmetic only).
const F32_TOLERANCE: f64 = 1e-5;

/// A GPU renderer for `engine`, or `None` (after saying why) where no adapter opens and none is required.
fn gpu_renderer(engine: &EchoEngine) -> Option<BatchRenderer> {
    match BatchRenderer::new(engine.clone(), Backend::Gpu) {
        Ok(r) => {
            eprintln!("{}", r.note().unwrap_or("GPU backend"));
            Some(r)
        }
        Err(BatchError::Unavailable(why)) => {
            if std::env::var("ECHOSLAM_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("ECHOSLAM_REQUIRE_GPU=1 but the GPU backend is unavailable: {why}");
            }
            // Written past the test harness's capture so that the skip shows in a plain `cargo test`.
            let _ = writeln!(std::io::stderr(), "SKIPPED GPU test: no GPU adapter ({why}); set ECHOSLAM_REQUIRE_GPU=1 to make this a failure");
            None
        }
        Err(e) => panic!("GPU backend failed: {e}"),
    }
}

fn quiet(mut c: SensorConfig) -> SensorConfig {
    c.noise = NoiseConfig::None;
    c.adc.enabled = false;
    c.blanking_s = 0.0;
    c
}


/// 1/r spreading with a frequency-dependent phase and tilt (exercises the band interpolation).
fn dispersive(path: &Path, f_hz: &[f64], out: &mut [Complex64]) {
    let f0 = f_hz[0].max(1.0);
    for (o, f) in out.iter_mut().zip(f_hz) {
        *o = Complex64::from_polar((f0 / f).sqrt() / path.length_m, 0.3 * (f / f0) + path.length_m);
    }
}

fn rel_rms(a: &[f32], b: &[f32]) -> f64 {
    let e: f64 = a.iter().zip(b).map(|(x, y)| (*x as f64 - *y as f64).powi(2)).sum();
    let r: f64 = b.iter().map(|y| (*y as f64).powi(2)).sum();
    (e / r).sqrt()
}

/// Worst relative RMS difference over all channels of all echoes (CPU as reference).
fn worst_difference(gpu: &[Echo], cpu: &[Echo]) -> f64 {
    assert_eq!(gpu.len(), cpu.len());
    let mut worst: f64 = 0.0;
    for (g, c) in gpu.iter().zip(cpu) {
        assert_eq!((g.channels.len(), &g.channel_labels, g.fs_hz, g.t0_s), (c.channels.len(), &c.channel_labels, c.fs_hz, c.t0_s));
        for (x, y) in g.channels.iter().zip(&c.channels) {
            assert_eq!(x.len(), y.len());
            assert!(y.iter().any(|v| *v != 0.0), "reference channel is silent");
            worst = worst.max(rel_rms(x, y));
        }
    }
    worst
}

/// Stage (a) of `paths` with a hand-made transfer.
fn inputs_with(engine: &EchoEngine, paths: &Paths, transfer: fn(&Path, &[f64], &mut [Complex64])) -> SynthesisInputs {
    engine.synthesis_inputs(&mut engine.scratch(), PathSource::Custom { paths, transfer: &transfer }).unwrap()
}

fn compare_hand_made(preset: &str, paths_per_pulse: usize, full_chain: bool) {
    let base = SensorConfig::preset(preset).unwrap();
    let cfg = if full_chain { base } else { quiet(base) };
    let engine = EchoEngine::new(&cfg).unwrap();
    let Some(gpu) = gpu_renderer(&engine) else { return };
    let inputs: Vec<SynthesisInputs> =
        (0..4).map(|s| inputs_with(&engine, &cfg.synthetic_paths(paths_per_pulse, s), dispersive)).collect();
    let indices = [0, 1, 7, 30];
    let on_gpu = gpu.render_inputs(&inputs, &indices).unwrap();
    let on_cpu = BatchRenderer::new(engine.clone(), Backend::Cpu).unwrap().render_inputs(&inputs, &indices).unwrap();
    let worst = worst_difference(&on_gpu, &on_cpu);
    eprintln!("{preset} ({paths_per_pulse} paths, full chain {full_chain}): worst relative RMS difference {worst:.2e}");
    assert!(worst <= TOLERANCE, "{preset}: relative RMS difference {worst:.2e} > {TOLERANCE:.0e}");
    if !full_chain {
        // Against the same direct sum in f64: what remains is the GPU's f32 arithmetic alone.
        let mut worst_f32: f64 = 0.0;
        for ch in 0..engine.channel_count() {
            let plan = DirectPlan::new(&engine, engine.channel_pulse(ch)).unwrap();
            let band: Vec<Complex32> = plan
                .spectrum_f64(&inputs[0].delays_s[ch], &inputs[0].gains[ch])
                .iter()
                .map(|c| Complex32::new(c.re as f32, c.im as f32))
                .collect();
            let mut direct = vec![0.0; cfg.samples_per_channel()];
            plan.to_time(&band, &mut Vec::new(), &mut Vec::new(), &mut direct);
            let direct: Vec<f32> = direct.iter().map(|v| *v as f32).collect();
            worst_f32 = worst_f32.max(rel_rms(&on_gpu[0].channels[ch], &direct));
        }
        eprintln!("{preset}: GPU against the f64 direct sum: relative RMS difference {worst_f32:.2e}");
        assert!(worst_f32 <= F32_TOLERANCE, "{preset}: f32 error {worst_f32:.2e} > {F32_TOLERANCE:.0e}");
    }
}

#[test]
fn sonar_binaural_batch_matches_the_cpu() {
    compare_hand_made("batslam-sonar", 600, false);
}

#[test]
fn radar_three_band_batch_matches_the_cpu() {
    compare_hand_made("x2-radar", 400, false);
}

#[test]
fn full_receiver_chain_is_shared_noise_adc_and_blanking() {
    // Same noise realisation, ADC and blanking on both backends: the difference stays the synthesis one.
    compare_hand_made("batslam-sonar", 300, true);
}

#[test]
fn traced_office_like_room_matches_the_cpu() {
    // Paths from the tracer (specular up to order 2 and diffuse scattering) in a concrete shoebox, four poses.
    let world = World::shoebox([6.0, 4.0, 3.0], Material::library("concrete").unwrap());
    let mut cfg = quiet(SensorConfig::preset("batslam-sonar").unwrap());
    cfg.paths.max_order = 2;
    let engine = EchoEngine::new(&cfg).unwrap();
    let Some(gpu) = gpu_renderer(&engine) else { return };
    let requests: Vec<PulseRequest> = (0..4)
        .map(|i| {
            let (emitter, receivers) = cfg.placement(&Pose3::from_position_yaw([1.5 + 0.7 * i as f64, 1.8, 1.2], 0.4 * i as f64));
            PulseRequest { emitter, receivers, pulse_index: i }
        })
        .collect();
    let scene = engine.prepare(&world).unwrap();
    let on_gpu = gpu.render(&world, &scene, &requests).unwrap();
    let mut scratch = engine.scratch();
    let on_cpu: Vec<Echo> = requests
        .iter()
        .map(|r| {
            let source = PathSource::Trace { world: &world, scene: &scene, emitter: &r.emitter, receivers: &r.receivers };
            engine.render(&mut scratch, source, r.pulse_index).unwrap()
        })
        .collect();
    let first = PathSource::Trace { world: &world, scene: &scene, emitter: &requests[0].emitter, receivers: &requests[0].receivers };
    let paths = engine.synthesis_inputs(&mut scratch, first).unwrap();
    let n_paths: usize = paths.delays_s.iter().map(Vec::len).sum();
    let worst = worst_difference(&on_gpu, &on_cpu);
    eprintln!("traced room: {n_paths} paths in pulse 0, worst relative RMS difference {worst:.2e}");
    assert!(n_paths >= 100, "only {n_paths} paths traced");
    assert!(worst <= TOLERANCE, "traced room: relative RMS difference {worst:.2e}");
}

#[test]
fn single_radar_path_is_centred_on_its_exact_delay() {
    // Isotropic antennas, no filters, one path at a fractional sample: the received Gaussian pulse has a
    // real, positive spectrum times e^{−j2πfτ}, so it is symmetric about τ; y² is band-limited below fs, so
    // the sampled energy centroid equals the continuous one, τ.
    let mut cfg = quiet(SensorConfig::preset("x2-radar-isotropic").unwrap());
    cfg.coupling.enabled = false;
    cfg.filters.clear();
    cfg.pulses = vec![WaveformConfig::GaussianPulse { centre_hz: 7.3e9, bandwidth_minus10db_hz: 0.3e9, peak_amplitude: 1.0 }];
    let engine = EchoEngine::new(&cfg).unwrap();
    let Some(gpu) = gpu_renderer(&engine) else { return };
    let (c, fs, t0) = (cfg.wave_speed_m_s(), cfg.fs_hz, cfg.window_start_s());
    for frac in [0.0, 0.3, 0.71] {
        let delay_s = t0 + (700.0 + frac) / fs;
        let inputs = inputs_with(&engine, &Paths { paths: vec![one_path(delay_s, c)] }, free_field);
        let y = &gpu.render_inputs(&[inputs], &[0]).unwrap()[0].channels[0];
        let (mut moment, mut energy) = (0.0, 0.0);
        for (i, v) in y.iter().enumerate() {
            let e = (*v as f64).powi(2);
            moment += e * i as f64;
            energy += e;
        }
        let centroid = moment / energy;
        assert!((centroid - (700.0 + frac)).abs() < 0.01, "frac {frac}: energy centroid at sample {centroid:.4}");
    }
}

#[test]
fn single_sonar_path_is_the_delayed_pulse_over_r() {
    // Isotropic emitter and ears, no filters: the channel is x(t − τ)/r sample by sample (a Hann-windowed
    // chirp, whose spectrum the band at −80 dB holds to 10⁻³ of the peak).
    let mut cfg = quiet(SensorConfig::preset("batslam-sonar-isotropic-ears").unwrap());
    cfg.emitter.pattern = echoslam_sensors::pattern::PatternConfig::Isotropic;
    cfg.coupling.enabled = false;
    cfg.filters.clear();
    cfg.synthesis.spectrum_floor_db = -80.0;
    let pulse = WaveformConfig::HyperbolicChirp { start_hz: 100e3, end_hz: 20e3, duration_s: 3e-3, window: Window::Hann, peak_amplitude: 1.0 };
    cfg.pulses = vec![pulse.clone()];
    let engine = EchoEngine::new(&cfg).unwrap();
    let Some(gpu) = gpu_renderer(&engine) else { return };
    let (c, fs, t0) = (cfg.wave_speed_m_s(), cfg.fs_hz, cfg.window_start_s());
    for frac in [0.0, 0.37] {
        let delay_s = t0 + (3000.0 + frac) / fs;
        let path = one_path(delay_s, c);
        let r = path.length_m;
        let inputs = inputs_with(&engine, &Paths { paths: vec![path] }, free_field);
        let y = &gpu.render_inputs(&[inputs], &[0]).unwrap()[0].channels[0];
        let reference: Vec<f64> = (0..y.len()).map(|i| pulse.value_at(t0 + i as f64 / fs - delay_s) / r).collect();
        let peak = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = y.iter().zip(&reference).map(|(a, b)| (*a as f64 - b).abs()).fold(0.0, f64::max);
        assert!(err < 3e-3 * peak, "frac {frac}: max error {:.2e} of the peak", err / peak);
    }
}

fn one_path(delay_s: f64, speed_m_s: f64) -> Path {
    Path {
        receiver: 0,
        length_m: delay_s * speed_m_s,
        delay_s,
        order: 0,
        departure_local: [1.0, 0.0, 0.0],
        arrival_local: [1.0, 0.0, 0.0],
        interactions: Vec::new(),
        diffuse_weight: 1.0,
        divergence: 1.0,
    }
}

fn free_field(path: &Path, _f: &[f64], out: &mut [Complex64]) {
    out.iter_mut().for_each(|o| *o = Complex64::new(1.0 / path.length_m, 0.0));
}

#[test]
fn auto_picks_the_gpu_where_one_opens() {
    let engine = EchoEngine::new(&SensorConfig::preset("batslam-sonar").unwrap()).unwrap();
    let Some(_) = gpu_renderer(&engine) else { return };
    let auto = BatchRenderer::new(engine, Backend::Auto).unwrap();
    assert_eq!(auto.backend(), Backend::Gpu);
    assert!(auto.note().is_some_and(|n| n.starts_with("GPU backend on")), "{:?}", auto.note());
}
