use super::*;
use crate::config::SensorConfig;
use crate::paths::Path;
use crate::receiver::NoiseConfig;
use realfft::RealFftPlanner;

fn free_field(path: &Path, _f: &[f64], out: &mut [Complex64]) {
    out.iter_mut().for_each(|o| *o = Complex64::new(1.0 / path.length_m, 0.0));
}

/// Renders `paths` with the free-field transfer on a fresh scratch.
fn render_free(engine: &EchoEngine, paths: &Paths, pulse: u64) -> Result<Echo, SensorError> {
    engine.render(&mut engine.scratch(), PathSource::Custom { paths, transfer: &free_field }, pulse)
}

/// Traces and renders one pulse in `world` (a scene made for this call).
fn render_traced(engine: &EchoEngine, world: &World, emitter: &Pose3, receivers: &[Pose3], pulse: u64) -> Result<Echo, SensorError> {
    let scene = engine.prepare(world)?;
    engine.render(&mut engine.scratch(), PathSource::Trace { world, scene: &scene, emitter, receivers }, pulse)
}

/// Renders given paths in `world`, with another engine's transfers if given.
fn render_paths(engine: &EchoEngine, paths: &Paths, world: &World, transfers: Option<&PathTransfers>, pulse: u64) -> Result<Echo, SensorError> {
    let scene = engine.prepare(world)?;
    engine.render(&mut engine.scratch(), PathSource::Paths { world, scene: &scene, paths, transfers }, pulse)
}

/// Traces in `world` (a scene made for this call).
fn trace(engine: &EchoEngine, world: &World, emitter: &Pose3, receivers: &[Pose3]) -> Result<Paths, SensorError> {
    engine.trace(world, &engine.prepare(world)?, emitter, receivers)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Single-bounce path emitter → point → receiver `r` (point scatterer), directions from the geometry.
fn point_path(emitter: &Pose3, rx: &Pose3, r: usize, point: [f64; 3], speed: f64) -> Path {
    let out = sub(point, emitter.position_m);
    let back = sub(point, rx.position_m);
    let (d1, d2) = (norm(out), norm(back));
    let length_m = d1 + d2;
    Path {
        receiver: r,
        length_m,
        delay_s: length_m / speed,
        order: 1,
        departure_local: emitter.to_local_direction(out.map(|v| v / d1)),
        arrival_local: rx.to_local_direction(back.map(|v| v / d2)),
        interactions: Vec::new(),
        diffuse_weight: 1.0,
        divergence: 1.0,
    }
}

fn quiet(mut c: SensorConfig) -> SensorConfig {
    c.noise = NoiseConfig::None;
    c.adc.enabled = false;
    c.blanking_s = 0.0;
    c.coupling.enabled = false;
    c
}

#[test]
fn free_field_echo_has_delay_and_one_over_r_amplitude() {
    let cfg = quiet(SensorConfig::preset("batslam-sonar-isotropic-ears").unwrap());
    let cfg = SensorConfig { emitter: crate::config::EmitterConfig { pattern: crate::pattern::PatternConfig::Isotropic, ..cfg.emitter.clone() }, ..cfg };
    let engine = EchoEngine::new(&cfg).unwrap();
    let c = cfg.wave_speed_m_s();
    let (e, rx) = cfg.placement(&Pose3::default());
    let paths = Paths { paths: vec![point_path(&e, &rx[0], 0, [2.0, 0.3, 0.1], c), point_path(&e, &rx[1], 1, [3.1, -1.0, 0.0], c)] };
    let echo = render_free(&engine, &paths, 0).unwrap();
    let (n_ch, n) = cfg.output_shape();
    assert_eq!((echo.channels.len(), echo.channels[0].len()), (n_ch, n));
    let lp = Butterworth::new(&cfg.filters[0], "f").unwrap();
    for (ch, p) in paths.paths.iter().enumerate() {
        // Reference: the chirp delayed by length/c, scaled by 1/length; the 150 kHz filter costs < 0.04 dB
        // in band but adds its group delay, so compare envelopes: RMS and time of the energy centroid.
        let y = &echo.channels[ch];
        let t = |i: usize| echo.t0_s + i as f64 / echo.fs_hz;
        let reference: Vec<f64> = (0..n).map(|i| cfg.pulses[0].value_at(t(i) - p.delay_s) / p.length_m).collect();
        let rms = |v: &mut dyn Iterator<Item = f64>| {
            let (s, k) = v.fold((0.0, 0usize), |(s, k), x| (s + x * x, k + 1));
            (s / k as f64).sqrt()
        };
        let got = rms(&mut y.iter().map(|v| *v as f64));
        let want = rms(&mut reference.iter().copied());
        assert!((got / want - 1.0).abs() < 0.01, "channel {ch}: RMS {got} vs {want}");
        let centroid = |v: &dyn Fn(usize) -> f64| {
            let (mut a, mut b) = (0.0, 0.0);
            for i in 0..n {
                let e = v(i) * v(i);
                a += e * t(i);
                b += e;
            }
            a / b
        };
        let dt = centroid(&|i| y[i] as f64) - centroid(&|i| reference[i]);
        // Butterworth group delay at 60 kHz: −d arg H / dω, a few µs.
        let w = 2.0 * std::f64::consts::PI * 60e3;
        let dw = 2.0 * std::f64::consts::PI * 10.0;
        let gd = -(lp.analog_response((w + dw) / (2.0 * std::f64::consts::PI)).arg() - lp.analog_response((w - dw) / (2.0 * std::f64::consts::PI)).arg()) / (2.0 * dw);
        assert!((dt - gd).abs() < 1.5e-6, "channel {ch}: delay offset {dt:.3e} s vs group delay {gd:.3e} s");
    }
}

/// Fractional-sample lag of `a` relative to `b` by the peak of the band-limited cross-correlation.
fn lag_samples(a: &[f32], b: &[f32]) -> f64 {
    let n = 2 * a.len().next_power_of_two();
    let mut planner = RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(n);
    let spec = |x: &[f32]| {
        let mut input = vec![0.0; n];
        for (i, v) in x.iter().enumerate() {
            input[i] = *v as f64;
        }
        let mut out = fft.make_output_vec();
        fft.process(&mut input, &mut out).unwrap();
        out
    };
    let (sa, sb) = (spec(a), spec(b));
    let cross: Vec<Complex64> = sa.iter().zip(&sb).map(|(x, y)| x * y.conj()).collect();
    let corr = |tau: f64| -> f64 {
        cross.iter().enumerate().map(|(k, c)| (c * Complex64::from_polar(1.0, 2.0 * std::f64::consts::PI * k as f64 * tau / n as f64)).re).sum()
    };
    let coarse = (-300..=300).map(|l| l as f64).max_by(|x, y| corr(*x).total_cmp(&corr(*y))).unwrap();
    let (mut lo, mut hi) = (coarse - 1.0, coarse + 1.0);
    for _ in 0..40 {
        let m1 = lo + (hi - lo) / 3.0;
        let m2 = hi - (hi - lo) / 3.0;
        if corr(m1) < corr(m2) { lo = m1 } else { hi = m2 }
    }
    0.5 * (lo + hi)
}

#[test]
fn reflector_on_the_left_is_earlier_and_louder_in_the_left_ear() {
    let cfg = quiet(SensorConfig::preset("batslam-sonar").unwrap());
    let engine = EchoEngine::new(&cfg).unwrap();
    let c = cfg.wave_speed_m_s();
    let (e, rx) = cfg.placement(&Pose3::from_position_yaw([1.0, 1.0, 0.5], 0.3));
    // A point reflector 45° to the left of the sensor's axis, 2.5 m away.
    let a = 0.3 + std::f64::consts::FRAC_PI_4;
    let point = [1.0 + 2.5 * a.cos(), 1.0 + 2.5 * a.sin(), 0.5];
    let paths = Paths { paths: vec![point_path(&e, &rx[0], 0, point, c), point_path(&e, &rx[1], 1, point, c)] };
    let echo = render_free(&engine, &paths, 0).unwrap();
    let expected_itd = (paths.paths[1].delay_s - paths.paths[0].delay_s) * cfg.fs_hz;
    assert!(expected_itd > 50.0, "geometry: ITD {expected_itd} samples");
    let lag = lag_samples(&echo.channels[1], &echo.channels[0]);
    assert!((lag - expected_itd).abs() < 0.1, "ITD {lag:.3} samples, geometric {expected_itd:.3}");
    let energy = |x: &[f32]| x.iter().map(|v| (*v as f64).powi(2)).sum::<f64>();
    let iid_db = 10.0 * (energy(&echo.channels[0]) / energy(&echo.channels[1])).log10();
    assert!(iid_db > 6.0, "left ear only {iid_db:.1} dB louder");
}

#[test]
fn same_seed_same_bytes_and_pulse_index_changes_noise() {
    let cfg = SensorConfig::preset("batslam-sonar").unwrap();
    let a = EchoEngine::new(&cfg).unwrap();
    let b = a.clone();
    let c = cfg.wave_speed_m_s();
    let (e, rx) = cfg.placement(&Pose3::default());
    let paths = Paths { paths: vec![point_path(&e, &rx[0], 0, [1.5, 0.2, 0.0], c), point_path(&e, &rx[1], 1, [1.5, 0.2, 0.0], c)] };
    let mut scratch = a.scratch();
    let mut render = |pulse| a.render(&mut scratch, PathSource::Custom { paths: &paths, transfer: &free_field }, pulse).unwrap();
    let x = render(7);
    let y = render_free(&b, &paths, 7).unwrap();
    let bytes = |e: &Echo| e.channels.iter().flatten().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>();
    assert_eq!(bytes(&x), bytes(&y));
    let z = render(8);
    assert_ne!(bytes(&x), bytes(&z));
    // A scratch's history does not change a render.
    assert_eq!(bytes(&render(7)), bytes(&x));
    // A fresh engine gives the same bytes again.
    let w = render_free(&EchoEngine::new(&cfg).unwrap(), &paths, 7).unwrap();
    assert_eq!(bytes(&x), bytes(&w));
}

#[test]
fn two_stage_render_equals_render_bit_for_bit() {
    let cfg = SensorConfig::preset("batslam-sonar").unwrap();
    let engine = EchoEngine::new(&cfg).unwrap();
    let c = cfg.wave_speed_m_s();
    let (e, rx) = cfg.placement(&Pose3::default());
    let paths = Paths { paths: vec![point_path(&e, &rx[0], 0, [1.5, 0.2, 0.0], c), point_path(&e, &rx[1], 1, [2.5, -0.4, 0.1], c)] };
    let whole = render_free(&engine, &paths, 3).unwrap();
    let mut scratch = engine.scratch();
    let inputs = engine.synthesis_inputs(&mut scratch, PathSource::Custom { paths: &paths, transfer: &free_field }).unwrap();
    assert_eq!(inputs.delays_s.len(), engine.channel_count());
    assert_eq!(inputs.gains[0].len(), inputs.delays_s[0].len() * engine.synthesizer(0).bands());
    let staged = engine.render_inputs(&mut scratch, &inputs, 3);
    assert_eq!(whole, staged);
}

#[test]
fn noise_rms_and_pulse_integration() {
    let mut cfg = quiet(SensorConfig::preset("batslam-sonar").unwrap());
    cfg.noise = NoiseConfig::Rms { rms: 1e-3 };
    let rms = |e: &Echo| (e.channels[0].iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / e.channels[0].len() as f64).sqrt();
    let one = render_free(&EchoEngine::new(&cfg).unwrap(), &Paths::default(), 0).unwrap();
    // 28 264 samples: standard error of the RMS ≈ 0.4 %; allow 2 %.
    assert!((rms(&one) / 1e-3 - 1.0).abs() < 0.02, "{}", rms(&one));
    cfg.pulses_integrated = 16;
    let sixteen = render_free(&EchoEngine::new(&cfg).unwrap(), &Paths::default(), 0).unwrap();
    assert!((rms(&sixteen) / 0.25e-3 - 1.0).abs() < 0.02, "{}", rms(&sixteen));
}

#[test]
fn adc_and_blanking_in_the_chain() {
    let cfg = SensorConfig { noise: NoiseConfig::None, ..SensorConfig::preset("batslam-sonar").unwrap() };
    let engine = EchoEngine::new(&cfg).unwrap();
    let c = cfg.wave_speed_m_s();
    let (e, rx) = cfg.placement(&Pose3::default());
    // A near reflector whose echo starts inside the blanking window and ends after it.
    let paths = Paths { paths: vec![point_path(&e, &rx[0], 0, [0.4, 0.1, 0.0], c)] };
    let echo = render_free(&engine, &paths, 0).unwrap();
    let step = cfg.adc.step();
    let y = &echo.channels[0];
    assert!(y.iter().all(|v| ((*v as f64) / step - ((*v as f64) / step).round()).abs() < 1e-3), "values on the ADC grid");
    let blank = ((cfg.blanking_s - echo.t0_s) * echo.fs_hz).ceil() as usize;
    assert!(y[..blank].iter().all(|v| *v == 0.0));
    assert!(y[blank..blank + 200].iter().any(|v| *v != 0.0), "echo continues after the blanking window");
    let max = y.iter().fold(0.0f32, |m, v| m.max(v.abs())) as f64;
    assert!(max <= 2.0, "clipped to full scale");
}

#[test]
fn radar_coupling_pulse_and_channels_per_pulse() {
    let mut cfg = SensorConfig::preset("x2-radar").unwrap();
    cfg.noise = NoiseConfig::None;
    let engine = EchoEngine::new(&cfg).unwrap();
    let echo = render_free(&engine, &Paths::default(), 0).unwrap();
    assert_eq!(echo.channel_labels, vec!["rx@6.40GHz", "rx@7.30GHz", "rx@7.80GHz"]);
    let coupling = cfg.coupling.clone();
    for (ch, y) in echo.channels.iter().enumerate() {
        // The coupled pulse is the transmitted pulse scaled and delayed: compare sample by sample.
        let pulse = &cfg.pulses[ch];
        let t = |i: usize| echo.t0_s + i as f64 / echo.fs_hz;
        let err = y
            .iter()
            .enumerate()
            .map(|(i, v)| (*v as f64 - coupling.amplitude * pulse.value_at(t(i) - coupling.delay_s)).abs())
            .fold(0.0, f64::max);
        let peak = 0.2 * coupling.amplitude;
        assert!(err < 2e-3 * peak, "channel {ch}: error {err:.3e} against a peak of {peak}");
    }
}

#[test]
fn radar_direct_path_follows_friis() {
    // Isotropic antennas, one path of 3 m: amplitude of the received pulse = A·λ/(4π·3) at each
    // frequency; for a narrow pulse the envelope peak is A·c/(4π f_c·3) within the spectral spread.
    let mut cfg = quiet(SensorConfig::preset("x2-radar-isotropic").unwrap());
    cfg.pulses = vec![crate::waveform::WaveformConfig::GaussianPulse { centre_hz: 7.3e9, bandwidth_minus10db_hz: 0.3e9, peak_amplitude: 1.0 }];
    let engine = EchoEngine::new(&cfg).unwrap();
    let c = cfg.wave_speed_m_s();
    let path = Path {
        receiver: 0,
        length_m: 3.0,
        delay_s: 3.0 / c,
        order: 0,
        departure_local: [1.0, 0.0, 0.0],
        arrival_local: [1.0, 0.0, 0.0],
        interactions: Vec::new(),
        diffuse_weight: 1.0,
        divergence: 1.0,
    };
    let echo = render_free(&engine, &Paths { paths: vec![path] }, 0).unwrap();
    let peak = echo.channels[0].iter().fold(0.0f32, |m, v| m.max(v.abs())) as f64;
    let expected = c / (4.0 * std::f64::consts::PI * 7.3e9 * 3.0);
    assert!((peak / expected - 1.0).abs() < 0.01, "{peak} vs {expected}");
}

#[test]
fn wall_echo_from_the_tracer_arrives_at_two_d_over_c() {
    let world = World::shoebox([12.0, 12.0, 12.0], echoslam_worlds::Material::library("concrete").unwrap());
    let mut cfg = quiet(SensorConfig::preset("batslam-sonar-isotropic-ears").unwrap());
    // Keep the blanking of the emitter → ear pick-up.
    cfg.blanking_s = 3.2e-3;
    cfg.paths.max_order = 1;
    cfg.paths.diffuse.enabled = false;
    let engine = EchoEngine::new(&cfg).unwrap();
    // 2 m from the wall x = 12, in the middle of the room, facing it.
    let (e, rx) = cfg.placement(&Pose3::from_position_yaw([10.0, 6.0, 6.0], 0.0));
    let scene = engine.prepare(&world).unwrap();
    let paths = engine.trace(&world, &scene, &e, &rx).unwrap();
    let echo = engine.render(&mut engine.scratch(), PathSource::Trace { world: &world, scene: &scene, emitter: &e, receivers: &rx }, 0).unwrap();
    let c = cfg.wave_speed_m_s();
    let wall = paths
        .paths
        .iter()
        .find(|p| p.receiver == 0 && p.order == 1 && p.departure_local[0] > 0.99)
        .expect("wall echo");
    // Bistatic: emitter at the origin, ear 5 cm to the side: length ≈ 2·√(2² + 0.025²).
    let expected_len = 2.0 * (4.0f64 + 0.025 * 0.025).sqrt();
    assert!((wall.length_m - expected_len).abs() < 1e-6, "{} vs {expected_len}", wall.length_m);
    // The strongest echo energy starts at that delay (onset within one chirp duration after it).
    let y = &echo.channels[0];
    let i_max = y.iter().enumerate().fold((0, 0.0f32), |m, (i, v)| if v.abs() > m.1 { (i, v.abs()) } else { m }).0;
    let t_max = echo.t0_s + i_max as f64 / echo.fs_hz;
    assert!(t_max > wall.delay_s && t_max < wall.delay_s + 3e-3, "peak at {t_max:.4e} s, wall delay {:.4e} s", wall.delay_s);
    assert!((wall.delay_s - expected_len / c).abs() < 1e-12);
    // Wrong receiver count is an error naming the sensor.
    assert!(matches!(render_traced(&engine, &world, &e, &rx[..1], 0), Err(SensorError::ReceiverCount { .. })));
}

/// An echo that overflows (here a material built in code past the world file's bounds, ε' = 1e300)
/// is an error naming the sensor, channel and sample, not NaN samples handed on.
#[test]
fn a_non_finite_echo_is_an_error_naming_channel_and_sample() {
    let mut metal = echoslam_worlds::Material::library("concrete").unwrap();
    metal.radio.relative_permittivity = 1e300;
    let world = World::shoebox([6.0, 4.0, 3.0], metal);
    let cfg = SensorConfig::preset("x2-radar").unwrap();
    let engine = EchoEngine::new(&cfg).unwrap();
    let (e, rx) = cfg.placement(&Pose3::from_position_yaw([2.0, 2.0, 1.0], 0.3));
    match render_traced(&engine, &world, &e, &rx, 0) {
        Err(SensorError::NonFiniteEcho { sensor, channel, value, .. }) => {
            assert_eq!(sensor, "x2-radar");
            assert!(cfg.receivers.iter().any(|r| channel.starts_with(&r.label)) && !value.is_finite(), "{channel} {value}");
        }
        other => panic!("expected NonFiniteEcho, got {:?}", other.map(|_| ())),
    }
}

/// A path arriving after every pulse's synthesis range reaches no sample, so the engine does not
/// build it: its trace is the unlimited tracer's less the longer paths, in the same order, and the
/// echoes are the same bit for bit.
#[test]
fn paths_beyond_the_window_are_not_built_and_change_no_sample() {
    let world = World::bundled("office").unwrap();
    let mut cfg = SensorConfig::preset("x2-radar").unwrap();
    cfg.range_window.max_m = 4.0;
    let engine = EchoEngine::new(&cfg).unwrap();
    let limit = engine.tracer().max_built_length_m();
    // Two-way 8 m plus the synthesis margin (kernel and band-weight tails, a few ns).
    assert!(limit > 8.0 && limit < 0.5 * cfg.paths.max_path_length_m, "{limit} m");
    let (e, rx) = cfg.placement(&Pose3::from_position_yaw([13.0, 6.5, 0.45], 0.0));
    let limited = trace(&engine, &world, &e, &rx).unwrap();
    let floor = engine.floor().expect("the radar has a path floor").clone();
    let unlimited =
        PathTracer::new(cfg.paths.clone()).unwrap().leaving_out_below(floor).try_trace(&world, &e, &rx, cfg.wave_speed_m_s()).unwrap();
    let kept: Vec<_> = unlimited.paths.iter().filter(|p| p.length_m <= limit).cloned().collect();
    assert!(kept.len() > 50 && kept.len() < unlimited.paths.len(), "{} of {} paths", kept.len(), unlimited.paths.len());
    assert_eq!(limited.paths, kept);
    let bits = |echo: &Echo| echo.channels.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    let from_all = render_paths(&engine, &unlimited, &world, None, 2).unwrap();
    assert!(from_all.channels.iter().flatten().any(|v| *v != 0.0));
    assert_eq!(bits(&render_paths(&engine, &limited, &world, None, 2).unwrap()), bits(&from_all));
    // A trace serves another sensor only where it reaches as far as that sensor records.
    let longer = EchoEngine::new(&SensorConfig::preset("x2-radar").unwrap()).unwrap();
    assert!(longer.can_trace_for(&engine) && !engine.can_trace_for(&longer));
}

/// Another antenna renders the same paths from one engine's transfers exactly as it would alone;
/// transfers made at other band centres (another radar) are not used but computed.
#[test]
fn shared_path_transfers_render_bit_for_bit() {
    let world = World::bundled("office").unwrap();
    let doughnut = SensorConfig::preset("x2-radar-doughnut").unwrap();
    let mut x2 = EchoEngine::new(&SensorConfig::preset("x2-radar").unwrap()).unwrap();
    let other = EchoEngine::new(&doughnut).unwrap();
    let p4 = EchoEngine::new(&SensorConfig::preset("p4-radar").unwrap()).unwrap();
    // Their floors differ with the antennas: the x2's trace is widened to the doughnut's floor.
    assert!(x2.can_trace_for(&other) && !x2.traces_like(&other) && x2.transfers_like(&other) && !x2.transfers_like(&p4));
    let (e, rx) = doughnut.placement(&Pose3::from_position_yaw([13.0, 6.5, 0.45], 0.0));
    let own = trace(&x2, &world, &e, &rx).unwrap();
    x2.trace_also_above(other.floor());
    assert!(x2.traces_like(&other));
    let paths = trace(&x2, &world, &e, &rx).unwrap();
    // The widened trace holds the x2's own paths and more; each antenna renders from it what it renders alone.
    assert!(paths.paths.len() > own.paths.len() && own.paths.iter().all(|p| paths.paths.contains(p)));
    let bits_of = |echo: Echo| echo.channels.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits_of(render_paths(&x2, &paths, &world, None, 3).unwrap()), bits_of(render_paths(&x2, &own, &world, None, 3).unwrap()));
    let other_own = trace(&other, &world, &e, &rx).unwrap();
    assert_eq!(bits_of(render_paths(&other, &paths, &world, None, 3).unwrap()), bits_of(render_paths(&other, &other_own, &world, None, 3).unwrap()));
    assert!(paths.paths.len() > 100, "{} paths", paths.paths.len());
    let transfers = x2.path_transfers(&world, &x2.prepare(&world).unwrap(), &paths).unwrap();
    let bits = |echo: &Echo| echo.channels.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    let alone = render_paths(&other, &paths, &world, None, 3).unwrap();
    assert!(alone.channels.iter().flatten().any(|v| *v != 0.0));
    assert_eq!(bits(&render_paths(&other, &paths, &world, Some(&transfers), 3).unwrap()), bits(&alone));
    assert_eq!(bits(&render_paths(&x2, &paths, &world, Some(&transfers), 3).unwrap()), bits(&render_paths(&x2, &paths, &world, None, 3).unwrap()));
    // Rows the maker did not fill (outside its windows) are computed by the renderer, never read.
    let mut partial = transfers.clone();
    for arrivals in partial.arrivals.iter_mut().step_by(3) {
        *arrivals = None;
    }
    assert_eq!(bits(&render_paths(&other, &paths, &world, Some(&partial), 3).unwrap()), bits(&alone));
    let p4_alone = render_paths(&p4, &paths, &world, None, 3).unwrap();
    assert_eq!(bits(&render_paths(&p4, &paths, &world, Some(&transfers), 3).unwrap()), bits(&p4_alone));
}

/// One engine and one scene serve every thread: renders on a pool of four workers, each with its own
/// scratch, are bit for bit the renders of one thread in order.
#[test]
fn one_engine_and_scene_render_on_many_threads_as_on_one() {
    let world = World::shoebox([6.0, 4.0, 3.0], echoslam_worlds::Material::library("concrete").unwrap());
    let mut cfg = SensorConfig::preset("batslam-sonar").unwrap();
    cfg.paths.max_order = 2;
    let engine = EchoEngine::new(&cfg).unwrap();
    let scene = engine.prepare(&world).unwrap();
    let poses: Vec<(Pose3, Vec<Pose3>)> =
        (0..8).map(|i| cfg.placement(&Pose3::from_position_yaw([1.2 + 0.5 * i as f64, 1.5 + 0.1 * i as f64, 1.2], 0.7 * i as f64))).collect();
    let render = |scratch: &mut EchoScratch, i: usize| {
        let (emitter, receivers) = &poses[i];
        engine.render(scratch, PathSource::Trace { world: &world, scene: &scene, emitter, receivers }, i as u64).unwrap()
    };
    let mut scratch = engine.scratch();
    let in_order: Vec<Echo> = (0..poses.len()).map(|i| render(&mut scratch, i)).collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
    let in_parallel: Vec<Echo> = pool.install(|| {
        use rayon::prelude::*;
        (0..poses.len()).into_par_iter().rev().map_init(|| engine.scratch(), |scratch, i| render(scratch, i)).collect::<Vec<_>>()
    });
    let in_parallel: Vec<Echo> = in_parallel.into_iter().rev().collect();
    assert_eq!(in_order, in_parallel);
}

/// A scene of another world is refused, not silently rebuilt.
#[test]
fn a_scene_of_another_world_is_refused() {
    let concrete = echoslam_worlds::Material::library("concrete").unwrap();
    let (small, large) = (World::shoebox([6.0, 4.0, 3.0], concrete.clone()), World::shoebox([7.0, 4.0, 3.0], concrete));
    let cfg = SensorConfig::preset("batslam-sonar").unwrap();
    let engine = EchoEngine::new(&cfg).unwrap();
    let scene = engine.prepare(&small).unwrap();
    let (e, rx) = cfg.placement(&Pose3::from_position_yaw([2.0, 2.0, 1.2], 0.0));
    let source = PathSource::Trace { world: &large, scene: &scene, emitter: &e, receivers: &rx };
    assert!(matches!(engine.render(&mut engine.scratch(), source, 0), Err(SensorError::Trace(TraceError::StalePreparation(_)))));
}
