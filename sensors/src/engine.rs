//! The echo engine: traces paths, applies the emitter and receiver patterns (ERTF, BatSLAM eq. 3–4) and the
//! path transfers, synthesises every channel, and runs the receiver chain (noise, ADC, blanking).
//!
//! Units of the channels: sonar in pascal at the microphone (the pulse's `peak_amplitude` is the pressure at
//! 1 m on the emitter's axis of a 0 dBi emitter); radar in volts at the receiver port for a transmitter port
//! amplitude `peak_amplitude`, matched loads: each path carries the Friis factor λ/(4π) on top of the
//! transfer (1/r re 1 m) and the antenna amplitude gains, so a direct path gives √(G_t G_r)·λ/(4πr).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rustfft::num_complex::Complex64;

use crate::config::{ConfigError, SensorConfig};
use crate::medium::WaveKind;
use crate::paths::{PathResponse, PathTracer, Paths, TraceError};
use crate::pattern::{Pattern, PatternError};
use crate::pose::Pose;
use crate::receiver::{add_noise, Butterworth};
use crate::synthesis::Synthesizer;
use echoslam_worlds::World;

/// Why the engine could not be built or could not render.
#[derive(Debug, thiserror::Error)]
pub enum SensorError {
    #[error("sensor config: {0}")]
    Config(#[from] ConfigError),
    #[error("sensor pattern: {0}")]
    Pattern(#[from] PatternError),
    #[error("path tracing: {0}")]
    Trace(#[from] TraceError),
    #[error("sensor `{sensor}` has {expected} receivers but {got} receiver poses were given")]
    ReceiverCount { sensor: String, expected: usize, got: usize },
    #[error("path {path}: receiver index {receiver} out of range (sensor has {receivers} receivers)")]
    PathReceiver { path: usize, receiver: usize, receivers: usize },
    #[error("path {path}: field `{field}` is not finite")]
    NonFinitePath { path: usize, field: &'static str },
}

/// The recorded waveforms of one pulse (all channels of one sensor).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Echo {
    /// Sample rate, Hz.
    pub fs_hz: f64,
    /// Time of sample 0 after the emission reference, s.
    pub t0_s: f64,
    /// channels × samples (fixed per config: [`SensorConfig::output_shape`]); sonar Pa, radar V.
    pub channels: Vec<Vec<f32>>,
    /// One label per channel (`left`, `rx@6.40GHz`, ...).
    pub channel_labels: Vec<String>,
    /// Centre frequency of each channel's pulse, Hz.
    pub channel_centre_hz: Vec<f64>,
}

#[derive(Clone, Debug)]
struct Channel {
    pulse: usize,
    receiver: usize,
}

/// A sensor ready to render: patterns built, FFTs planned, buffers allocated once. Clone one per thread.
#[derive(Clone)]
pub struct EchoEngine {
    config: SensorConfig,
    tracer: PathTracer,
    wave: WaveKind,
    speed_m_s: f64,
    emitter: Pattern,
    receivers: Vec<Pattern>,
    /// One per pulse.
    synthesizers: Vec<Synthesizer>,
    channels: Vec<Channel>,
    labels: Vec<String>,
    centres_hz: Vec<f64>,
    /// Per channel: delays and gains (B per path), reused between renders.
    delays: Vec<Vec<f64>>,
    gains: Vec<Vec<Complex64>>,
    samples: Vec<f64>,
}

impl EchoEngine {
    /// Validates `config`, builds the patterns and plans the synthesis of every pulse.
    pub fn new(config: &SensorConfig) -> Result<EchoEngine, SensorError> {
        config.validate()?;
        let speed_m_s = config.wave_speed_m_s();
        let emitter = Pattern::new(&config.emitter.pattern, speed_m_s, "emitter.pattern")?;
        let receivers = config
            .receivers
            .iter()
            .enumerate()
            .map(|(i, r)| Pattern::new(&r.pattern, speed_m_s, &format!("receivers[{i}].pattern")))
            .collect::<Result<Vec<_>, _>>()?;
        let filters = config
            .filters
            .iter()
            .enumerate()
            .map(|(i, f)| Butterworth::new(f, &format!("filters[{i}]")))
            .collect::<Result<Vec<_>, _>>()?;
        // Filter ring-down: about order / (π · cutoff) per filter, high-pass limited to the window length.
        let window_s = config.samples_per_channel() as f64 / config.fs_hz;
        let tail_s: f64 = filters.iter().map(|f| (4.0 * f.order as f64 / (std::f64::consts::PI * f.cutoff_hz)).min(window_s)).sum();
        let response = |f_hz: f64| filters.iter().fold(Complex64::new(1.0, 0.0), |h, flt| h * flt.analog_response(f_hz));
        let window_start_s = config.window_start_s();
        let n_out = config.samples_per_channel();
        let synthesizers = config
            .pulses
            .iter()
            .enumerate()
            .map(|(i, p)| {
                Synthesizer::new(&p.sample(config.fs_hz), window_start_s, n_out, &config.synthesis, &response, tail_s, &format!("pulses[{i}]"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let tracer = PathTracer::new(config.paths.clone()).map_err(|e| ConfigError::new(format!("paths.{}", e.field.trim_start_matches("paths.")), e.message))?;
        let mut channels = Vec::new();
        let mut labels = Vec::new();
        let mut centres_hz = Vec::new();
        for (pi, p) in config.pulses.iter().enumerate() {
            for (ri, r) in config.receivers.iter().enumerate() {
                channels.push(Channel { pulse: pi, receiver: ri });
                let fc = p.centre_hz();
                labels.push(if config.pulses.len() == 1 { r.label.clone() } else { format!("{}@{}", r.label, frequency_label(fc)) });
                centres_hz.push(fc);
            }
        }
        let n_channels = channels.len();
        Ok(EchoEngine {
            config: config.clone(),
            tracer,
            wave: config.kind.wave(),
            speed_m_s,
            emitter,
            receivers,
            synthesizers,
            channels,
            labels,
            centres_hz,
            delays: vec![Vec::new(); n_channels],
            gains: vec![Vec::new(); n_channels],
            samples: vec![0.0; n_out],
        })
    }

    /// The configuration the engine was built from.
    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// The path tracer.
    pub fn tracer(&self) -> &PathTracer {
        &self.tracer
    }

    /// Band centres (Hz) at which path responses are evaluated for pulse `pulse`.
    pub fn band_centres_hz(&self, pulse: usize) -> &[f64] {
        self.synthesizers[pulse].band_centres_hz()
    }

    /// Traces the paths from `emitter` to `receivers` (one pose per configured receiver) in `world` and
    /// renders one pulse. `pulse_index` selects the noise realisation (with the config's seed).
    pub fn render(&mut self, world: &World, emitter: &Pose, receivers: &[Pose], pulse_index: u64) -> Result<Echo, SensorError> {
        Ok(self.render_with_paths(world, emitter, receivers, pulse_index)?.0)
    }

    /// [`EchoEngine::render`], also returning the traced paths.
    pub fn render_with_paths(
        &mut self,
        world: &World,
        emitter: &Pose,
        receivers: &[Pose],
        pulse_index: u64,
    ) -> Result<(Echo, Paths), SensorError> {
        self.check_receiver_count(receivers.len())?;
        let paths = self.tracer.try_trace(world, emitter, receivers, self.speed_m_s)?;
        let echo = self.render_paths(&paths, world, pulse_index)?;
        Ok((echo, paths))
    }

    fn check_receiver_count(&self, got: usize) -> Result<(), SensorError> {
        if got != self.receivers.len() {
            return Err(SensorError::ReceiverCount { sensor: self.config.name.clone(), expected: self.receivers.len(), got });
        }
        Ok(())
    }

    /// Renders one pulse from given paths (traced or hand-made); `world` supplies the materials of their
    /// interactions, the transfer is [`PathResponse`] (spreading, surfaces, air, diffuse weight).
    pub fn render_paths(&mut self, paths: &Paths, world: &World, pulse_index: u64) -> Result<Echo, SensorError> {
        let medium = self.config.medium.clone();
        let wave = self.wave;
        self.render_paths_with_transfer(paths, pulse_index, |path, f_hz, out| {
            PathResponse::new(path, world, &medium, wave).fill(f_hz, out)
        })
    }

    /// Renders one pulse from `paths` with a caller-supplied transfer: `transfer(path, f_hz, out)` writes
    /// the path's complex transfer (without patterns and delay) at each frequency of `f_hz` into `out`.
    pub fn render_paths_with_transfer(
        &mut self,
        paths: &Paths,
        pulse_index: u64,
        transfer: impl FnMut(&crate::paths::Path, &[f64], &mut [Complex64]),
    ) -> Result<Echo, SensorError> {
        self.gather(paths, transfer)?;
        let cfg = &self.config;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(pulse_index);
        let noise_rms = cfg.noise.rms() / (cfg.pulses_integrated as f64).sqrt();
        let fs = cfg.fs_hz;
        let t0 = cfg.window_start_s();
        let blank_until = ((cfg.blanking_s - t0) * fs).ceil().clamp(0.0, self.samples.len() as f64) as usize;
        let mut out = Vec::with_capacity(self.channels.len());
        for (ch, channel) in self.channels.iter().enumerate() {
            let synth = &mut self.synthesizers[channel.pulse];
            synth.synthesise(&self.delays[ch], &self.gains[ch], &mut self.samples);
            add_noise(&mut self.samples, noise_rms, &mut rng);
            if let Some(adc) = &cfg.adc {
                adc.quantise(&mut self.samples);
            }
            self.samples[..blank_until].iter_mut().for_each(|v| *v = 0.0);
            out.push(self.samples.iter().map(|v| *v as f32).collect());
        }
        Ok(Echo {
            fs_hz: fs,
            t0_s: t0,
            channels: out,
            channel_labels: self.labels.clone(),
            channel_centre_hz: self.centres_hz.clone(),
        })
    }

    /// Collects per channel the delays and band gains (emitter × receiver pattern × transfer) of `paths`.
    fn gather(
        &mut self,
        paths: &Paths,
        mut transfer: impl FnMut(&crate::paths::Path, &[f64], &mut [Complex64]),
    ) -> Result<(), SensorError> {
        for d in &mut self.delays {
            d.clear();
        }
        for g in &mut self.gains {
            g.clear();
        }
        let n_receivers = self.receivers.len();
        // All pulses' band centres in one list so each path's transfer is prepared once.
        let mut all_centres = Vec::new();
        let mut offsets = Vec::with_capacity(self.synthesizers.len());
        for s in &self.synthesizers {
            offsets.push(all_centres.len());
            all_centres.extend_from_slice(s.band_centres_hz());
        }
        let mut band_transfer = vec![Complex64::new(0.0, 0.0); all_centres.len()];
        for (index, path) in paths.paths.iter().enumerate() {
            if path.receiver >= n_receivers {
                return Err(SensorError::PathReceiver { path: index, receiver: path.receiver, receivers: n_receivers });
            }
            if !path.delay_s.is_finite() {
                return Err(SensorError::NonFinitePath { path: index, field: "delay_s" });
            }
            if !path.departure_local.iter().chain(&path.arrival_local).all(|v| v.is_finite()) {
                return Err(SensorError::NonFinitePath { path: index, field: "departure_local/arrival_local" });
            }
            let in_any = self.synthesizers.iter().any(|s| {
                let (lo, hi) = s.delay_range_s();
                path.delay_s >= lo && path.delay_s <= hi
            });
            if !in_any {
                continue;
            }
            transfer(path, &all_centres, &mut band_transfer);
            let rx = &self.receivers[path.receiver];
            for (pulse, synth) in self.synthesizers.iter().enumerate() {
                let (lo, hi) = synth.delay_range_s();
                if path.delay_s < lo || path.delay_s > hi {
                    continue;
                }
                let centres = synth.band_centres_hz();
                let h = &band_transfer[offsets[pulse]..offsets[pulse] + centres.len()];
                let channel = pulse * n_receivers + path.receiver;
                let gains = &mut self.gains[channel];
                for (f_hz, h) in centres.iter().zip(h) {
                    let mut g = self.emitter.gain(path.departure_local, *f_hz) * rx.gain(path.arrival_local, *f_hz) * h;
                    if self.wave == WaveKind::Radio {
                        // Friis: received amplitude = √(G_t G_r) · λ/(4π r); the transfer holds 1/r.
                        g *= self.speed_m_s / (4.0 * std::f64::consts::PI * f_hz);
                    }
                    gains.push(g);
                }
                self.delays[channel].push(path.delay_s);
            }
        }
        if let Some(c) = &self.config.coupling {
            for (ch, channel) in self.channels.iter().enumerate() {
                let bands = self.synthesizers[channel.pulse].bands();
                self.delays[ch].push(c.delay_s);
                self.gains[ch].extend(std::iter::repeat_n(Complex64::new(c.amplitude, 0.0), bands));
            }
        }
        Ok(())
    }
}

fn frequency_label(f_hz: f64) -> String {
    if f_hz >= 1e9 {
        format!("{:.2}GHz", f_hz / 1e9)
    } else if f_hz >= 1e6 {
        format!("{:.2}MHz", f_hz / 1e6)
    } else {
        format!("{:.1}kHz", f_hz / 1e3)
    }
}
