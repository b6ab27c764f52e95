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
use crate::arrivals::Arrivals;
use crate::paths::{ApertureScratch, BandTransfer, FloorPatterns, PathFloor, PathTracer, Paths, TraceError};
use crate::pattern::{BandPattern, Pattern, PatternError};
use crate::Pose3;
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
    #[error("sensor `{sensor}`: channel {channel} sample {sample} of the echo is {value}: the sensor's amplitudes, patterns and noise or the world's materials give no finite echo")]
    NonFiniteEcho { sensor: String, channel: String, sample: usize, value: f64 },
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
    /// Index of the channel's pulse (its receiver is implied by the channel order).
    pulse: usize,
}

/// A sensor ready to render: patterns built, FFTs planned, buffers allocated once. Clone one per thread.
#[derive(Clone)]
pub struct EchoEngine {
    config: SensorConfig,
    tracer: PathTracer,
    wave: WaveKind,
    speed_m_s: f64,
    /// Emitter pattern at each pulse's band centres.
    emitter: Vec<BandPattern>,
    /// Receiver patterns at each pulse's band centres: [pulse][receiver].
    receivers: Vec<Vec<BandPattern>>,
    /// Per pulse and band: the factor applied on top of the patterns and transfer (radar: Friis λ/(4π)).
    band_factors: Vec<Vec<f64>>,
    /// Per pulse: the largest |gain|² an arrival may have and still be left out (`synthesis.noise_floor_db`
    /// below the receiver noise power; 0 without noise).
    arrival_floor: Vec<f64>,
    /// One per pulse.
    synthesizers: Vec<Synthesizer>,
    /// Every pulse's band centres in one list (Hz), so that each path's transfer is evaluated once, and
    /// where each pulse's part of it starts.
    all_band_centres_hz: Vec<f64>,
    band_offsets: Vec<usize>,
    channels: Vec<Channel>,
    labels: Vec<String>,
    centres_hz: Vec<f64>,
    /// Per channel: delays and gains (B per path), reused between renders.
    delays: Vec<Vec<f64>>,
    gains: Vec<Vec<Complex64>>,
    samples: Vec<f64>,
    /// Path transfers tabulated at every pulse's band centres for the last world's materials.
    band_transfer: Option<std::sync::Arc<BandTransfer>>,
    /// The level a path must reach to be rendered (`paths.noise_floor_db` below the receiver noise); its
    /// tracer keeps at least the paths that reach it.
    floor: Option<PathFloor>,
    /// Per path of the last paths gathered: whether it reaches `floor` (reused between renders).
    kept: Vec<bool>,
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
        // A path arriving after every pulse's synthesis range reaches no sample: it is not built. The
        // margin keeps every path whose delay (length / speed) lies in the range.
        let recorded_s = synthesizers.iter().map(|s| s.delay_range_s().1).fold(f64::NEG_INFINITY, f64::max);
        let tracer = PathTracer::new(config.paths.clone())
            .map_err(|e| ConfigError::new(format!("paths.{}", e.field.trim_start_matches("paths.")), e.message))?
            .recording_up_to(recorded_s * speed_m_s * (1.0 + 1e-9));
        let mut channels = Vec::new();
        let mut labels = Vec::new();
        let mut centres_hz = Vec::new();
        for (pi, p) in config.pulses.iter().enumerate() {
            for r in &config.receivers {
                channels.push(Channel { pulse: pi });
                let fc = p.centre_hz();
                labels.push(if config.pulses.len() == 1 { r.label.clone() } else { format!("{}@{}", r.label, frequency_label(fc)) });
                centres_hz.push(fc);
            }
        }
        let n_channels = channels.len();
        let wave = config.kind.wave();
        let emitter_bands = synthesizers.iter().map(|s| emitter.at_frequencies(s.band_centres_hz())).collect();
        let receiver_bands =
            synthesizers.iter().map(|s| receivers.iter().map(|r| r.at_frequencies(s.band_centres_hz())).collect()).collect();
        let band_factors: Vec<Vec<f64>> = synthesizers
            .iter()
            .map(|s| {
                s.band_centres_hz()
                    .iter()
                    .map(|f| match wave {
                        // Friis: received amplitude = √(G_t G_r) · λ/(4π r); the transfer holds 1/r.
                        WaveKind::Radio => speed_m_s / (4.0 * std::f64::consts::PI * f),
                        WaveKind::Acoustic => 1.0,
                    })
                    .collect()
            })
            .collect();
        let noise_power = (config.noise.rms() / (config.pulses_integrated as f64).sqrt()).powi(2);
        let floor = 10f64.powf(config.synthesis.noise_floor_db / 10.0);
        let arrival_floor = synthesizers.iter().map(|s| floor * noise_power / s.pulse_power()).collect();
        let floor = path_floor(config, &emitter, &receivers, &synthesizers, &band_factors, noise_power);
        let tracer = match &floor {
            Some(floor) => tracer.leaving_out_below(floor.clone()),
            None => tracer,
        };
        let band_offsets = synthesizers
            .iter()
            .scan(0, |start, s| {
                let offset = *start;
                *start += s.band_centres_hz().len();
                Some(offset)
            })
            .collect();
        let all_band_centres_hz = synthesizers.iter().flat_map(|s| s.band_centres_hz().iter().copied()).collect();
        Ok(EchoEngine {
            config: config.clone(),
            tracer,
            wave,
            speed_m_s,
            emitter: emitter_bands,
            receivers: receiver_bands,
            band_factors,
            arrival_floor,
            synthesizers,
            all_band_centres_hz,
            band_offsets,
            channels,
            labels,
            centres_hz,
            delays: vec![Vec::new(); n_channels],
            gains: vec![Vec::new(); n_channels],
            samples: vec![0.0; n_out],
            band_transfer: None,
            floor,
            kept: Vec::new(),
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
    pub fn render(&mut self, world: &World, emitter: &Pose3, receivers: &[Pose3], pulse_index: u64) -> Result<Echo, SensorError> {
        Ok(self.render_with_paths(world, emitter, receivers, pulse_index)?.0)
    }

    /// [`EchoEngine::render`], also returning the traced paths.
    pub fn render_with_paths(
        &mut self,
        world: &World,
        emitter: &Pose3,
        receivers: &[Pose3],
        pulse_index: u64,
    ) -> Result<(Echo, Paths), SensorError> {
        let paths = self.trace(world, emitter, receivers)?;
        // A trace under this engine's own floor alone holds only paths that reach it: none to check.
        let own_floor_only = match (self.tracer.floors(), &self.floor) {
            (Some([held]), Some(own)) => held == own,
            (None, None) => true,
            _ => false,
        };
        if own_floor_only {
            self.kept.clear();
        } else {
            self.mark_kept(&paths, world)?;
        }
        self.gather_band(&paths, world)?;
        let echo = self.synthesise_gathered(pulse_index)?;
        Ok((echo, paths))
    }

    /// The paths from `emitter` to `receivers` (one pose per configured receiver) in `world`: the first
    /// half of [`EchoEngine::render`], for renders that share one trace ([`EchoEngine::traces_like`]).
    pub fn trace(&self, world: &World, emitter: &Pose3, receivers: &[Pose3]) -> Result<Paths, SensorError> {
        self.check_receiver_count(receivers.len())?;
        Ok(self.tracer.try_trace(world, emitter, receivers, self.speed_m_s)?)
    }

    /// Whether `other` can render from this engine's trace of the same poses (same tracer settings, wave
    /// speed and receiver count, and this trace builds every path `other` can record). Without a path
    /// floor the trace does not depend on patterns, pinnae or noise, so sensors that differ only in those
    /// can render from one trace; under a floor ([`PathFloor`]) the patterns, band and noise set which
    /// paths are left out, and this engine's floor must leave out no more than `other`'s. The pulses and
    /// window only bound the length of the paths built ([`PathTracer::recording_up_to`]).
    pub fn traces_like(&self, other: &EchoEngine) -> bool {
        self.can_trace_for(other) && self.tracer.keeps_all_above(other.floor.as_ref())
    }

    /// Whether this engine's tracer can be made to trace for `other` ([`EchoEngine::trace_also_above`]):
    /// everything [`EchoEngine::traces_like`] asks but the floors.
    pub fn can_trace_for(&self, other: &EchoEngine) -> bool {
        let unfloored = |c: &crate::paths::PathTracerConfig| crate::paths::PathTracerConfig { noise_floor_db: 0.0, ..c.clone() };
        unfloored(&self.config.paths) == unfloored(&other.config.paths)
            && self.speed_m_s.to_bits() == other.speed_m_s.to_bits()
            && self.config.receivers.len() == other.config.receivers.len()
            && self.tracer.max_built_length_m() >= other.tracer.max_built_length_m()
    }

    /// Widens this engine's trace to hold every path that reaches `floor` (another engine's
    /// [`EchoEngine::floor`]; None: every path), so that the other engine can render from it: afterwards
    /// [`EchoEngine::traces_like`] holds where [`EchoEngine::can_trace_for`] did. Every engine renders only
    /// the paths that reach its own floor, so each engine's echoes stay what it renders alone.
    pub fn trace_also_above(&mut self, floor: Option<&PathFloor>) {
        self.tracer.also_keep_above(floor);
    }

    /// The level a path must reach to be rendered, if the engine has one ([`PathFloor`]).
    pub fn floor(&self) -> Option<&PathFloor> {
        self.floor.as_ref()
    }

    /// Marks in `self.kept` which of `paths` reach this engine's floor (all without one).
    fn mark_kept(&mut self, paths: &Paths, world: &World) -> Result<(), SensorError> {
        self.kept.clear();
        match &self.floor {
            None => self.kept.resize(paths.paths.len(), true),
            Some(floor) => self.tracer.paths_reaching(world, &paths.paths, floor, self.speed_m_s, &mut self.kept)?,
        }
        Ok(())
    }

    fn check_receiver_count(&self, got: usize) -> Result<(), SensorError> {
        let expected = self.config.receivers.len();
        if got != expected {
            return Err(SensorError::ReceiverCount { sensor: self.config.name.clone(), expected, got });
        }
        Ok(())
    }

    /// Renders one pulse from given paths (traced or hand-made); `world` supplies the materials of their
    /// interactions, the transfer is [`crate::paths::PathResponse`] (spreading, surfaces, air, diffuse weight).
    /// Paths below the engine's floor ([`EchoEngine::floor`]) are left out, as its own trace leaves them
    /// out, so a wider trace renders the same echo.
    pub fn render_paths(&mut self, paths: &Paths, world: &World, pulse_index: u64) -> Result<Echo, SensorError> {
        self.mark_kept(paths, world)?;
        self.gather_band(paths, world)?;
        self.synthesise_gathered(pulse_index)
    }

    /// Gathers the kept `paths` with their transfers from `world`'s band tables.
    fn gather_band(&mut self, paths: &Paths, world: &World) -> Result<(), SensorError> {
        let table = self.band_transfer(world);
        self.gather(paths, table_transfer(&table, self.config.synthesis.split_arrivals))
    }

    /// Builds what rendering in `world` needs once (the tracer's preparation of the world, the
    /// band-transfer tables), so that the clones of this engine made afterwards share it.
    pub fn prepare_for(&mut self, world: &World) -> Result<(), SensorError> {
        self.tracer.warm(world)?;
        self.band_transfer(world);
        Ok(())
    }

    /// The path-transfer tables of `world` at all pulses' band centres (in [`EchoEngine::gather`]'s
    /// order), rebuilt when the world's materials change.
    fn band_transfer(&mut self, world: &World) -> std::sync::Arc<BandTransfer> {
        let centres = &self.all_band_centres_hz;
        match &self.band_transfer {
            Some(t) if t.matches(world, &self.config.medium, self.wave, centres) => t.clone(),
            _ => {
                let t = std::sync::Arc::new(BandTransfer::new(world, &self.config.medium, self.wave, centres));
                self.band_transfer = Some(t.clone());
                t
            }
        }
    }

    /// Renders one pulse from `paths` with a caller-supplied transfer: `transfer(path, f_hz, out)` writes
    /// the path's complex transfer (without patterns and delay) at each frequency of `f_hz` into `out`.
    /// Every path is rendered (there is no world to bound it with).
    pub fn render_paths_with_transfer(
        &mut self,
        paths: &Paths,
        pulse_index: u64,
        mut transfer: impl FnMut(&crate::paths::Path, &[f64], &mut [Complex64]),
    ) -> Result<Echo, SensorError> {
        self.kept.clear();
        self.gather(paths, |_, path, f_hz, out| {
            out.reset(f_hz.len());
            transfer(path, f_hz, out.single())
        })?;
        self.synthesise_gathered(pulse_index)
    }

    /// The transfers of `paths` in `world` at this engine's band centres, for other engines to render the
    /// same paths from ([`EchoEngine::render_paths_with_transfers`]): the transfer does not depend on
    /// patterns, pinnae or noise.
    pub fn path_transfers(&mut self, paths: &Paths, world: &World) -> PathTransfers {
        let table = self.band_transfer(world);
        let split = self.config.synthesis.split_arrivals;
        let mut fill = table_transfer(&table, split);
        let arrivals: Vec<Option<Arrivals>> = paths
            .paths
            .iter()
            .enumerate()
            .map(|(index, path)| {
                // The paths this engine's rendering evaluates; another engine's windows may take more.
                self.reaches_a_window(path).then(|| {
                    let mut a = Arrivals::default();
                    fill(index, path, &self.all_band_centres_hz, &mut a);
                    a
                })
            })
            .collect();
        drop(fill);
        PathTransfers { tables: table, split, arrivals }
    }

    /// [`EchoEngine::render_paths`] with the paths' transfers given, bit for bit the same echo when they
    /// were made by an engine with the same band centres, medium and wave ([`EchoEngine::path_transfers`]);
    /// transfers made for anything else are not used but computed here.
    pub fn render_paths_with_transfers(
        &mut self,
        paths: &Paths,
        world: &World,
        transfers: &PathTransfers,
        pulse_index: u64,
    ) -> Result<Echo, SensorError> {
        let usable = transfers.arrivals.len() == paths.paths.len()
            && transfers.split == self.config.synthesis.split_arrivals
            && transfers.tables.matches(world, &self.config.medium, self.wave, &self.all_band_centres_hz);
        if !usable {
            return self.render_paths(paths, world, pulse_index);
        }
        self.mark_kept(paths, world)?;
        let table = self.band_transfer(world);
        let mut fill = table_transfer(&table, self.config.synthesis.split_arrivals);
        self.gather(paths, |index, path, f_hz, out| match &transfers.arrivals[index] {
            Some(a) => out.clone_from(a),
            None => fill(index, path, f_hz, out),
        })?;
        self.synthesise_gathered(pulse_index)
    }

    /// Whether `other` computes the same path transfers as this engine (same wave, medium and band
    /// centres), so that one's [`EchoEngine::path_transfers`] serve the other's renders.
    pub fn transfers_like(&self, other: &EchoEngine) -> bool {
        self.wave == other.wave
            && self.config.medium == other.config.medium
            && self.all_band_centres_hz == other.all_band_centres_hz
            && self.config.synthesis.split_arrivals == other.config.synthesis.split_arrivals
    }

    /// Whether a path's delay falls in some pulse's synthesis range (otherwise it reaches no output).
    fn reaches_a_window(&self, path: &crate::paths::Path) -> bool {
        self.synthesizers.iter().any(|s| {
            let (lo, hi) = s.delay_range_s();
            path.delay_s >= lo && path.delay_s <= hi
        })
    }

    /// Synthesis, noise, ADC and blanking of every channel from the gathered delays and gains.
    fn synthesise_gathered(&mut self, pulse_index: u64) -> Result<Echo, SensorError> {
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
            if cfg.adc.enabled {
                cfg.adc.quantise(&mut self.samples);
            }
            self.samples[..blank_until].iter_mut().for_each(|v| *v = 0.0);
            let channel: Vec<f32> = self.samples.iter().map(|v| *v as f32).collect();
            if let Some(sample) = channel.iter().position(|v| !v.is_finite()) {
                return Err(SensorError::NonFiniteEcho {
                    sensor: cfg.name.clone(),
                    channel: self.labels[ch].clone(),
                    sample,
                    value: f64::from(channel[sample]),
                });
            }
            out.push(channel);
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
        mut transfer: impl FnMut(usize, &crate::paths::Path, &[f64], &mut Arrivals),
    ) -> Result<(), SensorError> {
        for d in &mut self.delays {
            d.clear();
        }
        for g in &mut self.gains {
            g.clear();
        }
        let n_receivers = self.config.receivers.len();
        let (all_centres, offsets) = (&self.all_band_centres_hz, &self.band_offsets);
        let mut band_transfer = Arrivals::new(all_centres.len());
        let (mut tx, mut rx, mut patterns) = (Arrivals::default(), Arrivals::default(), Arrivals::default());
        let split = self.config.synthesis.split_arrivals;
        // A pattern that is the same at every frequency is the same for every pulse (one emitter and one
        // set of receivers serve them all): evaluated once per path, not once per pulse.
        let emitter_constant = self.emitter.iter().all(BandPattern::is_constant);
        let receivers_constant = self.receivers.iter().flatten().all(BandPattern::is_constant);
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
            if !self.reaches_a_window(path) || !self.kept.get(index).copied().unwrap_or(true) {
                continue;
            }
            transfer(index, path, all_centres, &mut band_transfer);
            let tx_gain = emitter_constant.then(|| self.emitter[0].constant_gain(path.departure_local)).flatten();
            let rx_gain = receivers_constant.then(|| self.receivers[0][path.receiver].constant_gain(path.arrival_local)).flatten();
            for (pulse, synth) in self.synthesizers.iter().enumerate() {
                let (lo, hi) = synth.delay_range_s();
                if path.delay_s < lo || path.delay_s > hi {
                    continue;
                }
                let bands = synth.bands();
                pattern_arrivals(&self.emitter[pulse], tx_gain, path.departure_local, bands, split, &mut tx);
                pattern_arrivals(&self.receivers[pulse][path.receiver], rx_gain, path.arrival_local, bands, split, &mut rx);
                let channel = pulse * n_receivers + path.receiver;
                let factors = &self.band_factors[pulse];
                // Emitter × receiver × band factor per pair of pattern arrivals, then × each transfer arrival.
                patterns.reset(bands);
                for e in 0..tx.len() {
                    for r in 0..rx.len() {
                        let (t, g) = (tx.gains(e), rx.gains(r));
                        let row = patterns.push(tx.offset_s(e) + rx.offset_s(r));
                        row.iter_mut().enumerate().for_each(|(b, o)| *o = t[b] * g[b] * factors[b]);
                    }
                }
                let floor = self.arrival_floor[pulse];
                for k in 0..band_transfer.len() {
                    let h = &band_transfer.gains(k)[offsets[pulse]..offsets[pulse] + bands];
                    for q in 0..patterns.len() {
                        let p = patterns.gains(q);
                        let gains = &mut self.gains[channel];
                        let start = gains.len();
                        gains.extend(p.iter().zip(h).map(|(p, h)| p * h));
                        // An arrival this far below the noise is left out (see `synthesis.noise_floor_db`).
                        if gains[start..].iter().all(|g| g.norm_sqr() < floor) {
                            gains.truncate(start);
                            continue;
                        }
                        self.delays[channel].push(path.delay_s + band_transfer.offset_s(k) + patterns.offset_s(q));
                    }
                }
            }
        }
        if self.config.coupling.enabled {
            let c = &self.config.coupling;
            for (ch, channel) in self.channels.iter().enumerate() {
                let bands = self.synthesizers[channel.pulse].bands();
                self.delays[ch].push(c.delay_s);
                self.gains[ch].extend(std::iter::repeat_n(Complex64::new(c.amplitude, 0.0), bands));
            }
        }
        Ok(())
    }
}

/// Largest factor by which Keys' cubic interpolation between band centres (Σ|w| of its four weights,
/// boundary bands included) can raise a path's response above its largest band-centre value.
const INTERPOLATION_PEAK: f64 = 1.25;

/// The floor below which a path's echo cannot matter (`paths.noise_floor_db` below the receiver noise
/// power, in every pulse), as an amplitude re the free field at 1 m with the patterns' gains: the echo's
/// mean power over the received pulse is at most (patterns' gains × band factor × transfer bound ×
/// [`INTERPOLATION_PEAK`])² × the pulse power, each factor at its largest over the band. None without
/// noise or with the floor at −∞.
fn path_floor(
    config: &SensorConfig,
    emitter: &Pattern,
    receivers: &[Pattern],
    synthesizers: &[Synthesizer],
    band_factors: &[Vec<f64>],
    noise_power: f64,
) -> Option<PathFloor> {
    let fraction = 10f64.powf(config.paths.noise_floor_db / 10.0);
    if !(fraction > 0.0 && noise_power > 0.0) {
        return None;
    }
    let frequencies_hz: Vec<f64> = synthesizers.iter().flat_map(|s| s.band_centres_hz().iter().copied()).collect();
    let amplitude = synthesizers
        .iter()
        .zip(band_factors)
        .map(|(s, factors)| {
            let factor = factors.iter().copied().fold(0.0, f64::max);
            (fraction * noise_power / s.pulse_power()).sqrt() / (factor * INTERPOLATION_PEAK)
        })
        .fold(f64::INFINITY, f64::min);
    let configs = std::iter::once(&config.emitter.pattern).chain(config.receivers.iter().map(|r| &r.pattern)).cloned().collect();
    let patterns = FloorPatterns::new(
        emitter.at_frequencies(&frequencies_hz),
        receivers.iter().map(|r| r.at_frequencies(&frequencies_hz)).collect(),
        configs,
    );
    let wave = config.kind.wave();
    let air = config.medium.air();
    let air_np_per_m = match wave {
        WaveKind::Acoustic => frequencies_hz.iter().map(|&f| air.db_per_m(f)).fold(f64::INFINITY, f64::min) * (std::f64::consts::LN_10 / 20.0),
        WaveKind::Radio => 0.0,
    };
    (amplitude.is_finite() && amplitude > 0.0).then(|| PathFloor::new(amplitude, patterns, frequencies_hz, wave, air_np_per_m.max(0.0)))
}

/// The transfers of one frame's paths at an engine's band centres ([`EchoEngine::path_transfers`]).
#[derive(Clone, Debug)]
pub struct PathTransfers {
    /// The tables they were computed with (world materials, medium, wave and band centres).
    tables: std::sync::Arc<BandTransfer>,
    /// Whether the transfers were split into arrivals (`synthesis.split_arrivals`).
    split: bool,
    /// Per path, its arrivals at every band centre; None where the maker did not compute them (paths
    /// outside its windows).
    arrivals: Vec<Option<Arrivals>>,
}

/// The transfer of a path from `table`: split into arrivals, or one arrival.
fn table_transfer(table: &BandTransfer, split: bool) -> impl FnMut(usize, &crate::paths::Path, &[f64], &mut Arrivals) + '_ {
    let mut scratch = ApertureScratch::default();
    move |_, path, f_hz, out| {
        if split {
            table.fill_arrivals(path, out, &mut scratch);
        } else {
            out.reset(f_hz.len());
            table.fill(path, out.single());
        }
    }
}

/// A pattern's gains towards `direction` over `bands` band centres as arrivals: `constant` when the
/// pattern is the same at every frequency, its rim arrivals when `split` (see [`BandPattern::arrivals`]).
fn pattern_arrivals(pattern: &BandPattern, constant: Option<Complex64>, direction: [f64; 3], bands: usize, split: bool, out: &mut Arrivals) {
    match constant {
        Some(g) => {
            out.reset(bands);
            out.single().fill(g);
        }
        None if split => pattern.arrivals(direction, out),
        None => {
            out.reset(bands);
            pattern.gains(direction, out.single());
        }
    }
}

/// The synthesis inputs of one pulse, stage (a) of a render: per channel the delay (s) of every path that
/// reaches the output window and its B complex band gains (emitter × receiver pattern × transfer × band
/// factor, path-major: `gains[ch][p·B + b]`, B = bands of the channel's pulse), coupling included.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SynthesisInputs {
    /// Per channel: path delays, s.
    pub delays_s: Vec<Vec<f64>>,
    /// Per channel: B gains per path at the band centres [`EchoEngine::band_centres_hz`].
    pub gains: Vec<Vec<Complex64>>,
}

/// Render split in two stages so other synthesis backends reuse the path gathering and the receiver
/// chain: (a) [`EchoEngine::trace_inputs`] / [`EchoEngine::synthesis_inputs`], (b) a synthesis of each
/// channel followed by [`EchoEngine::receiver_chain_with`].
impl EchoEngine {
    /// Stage (a): traces the paths from `emitter` to `receivers` in `world` and gathers their synthesis
    /// inputs.
    pub fn trace_inputs(&mut self, world: &World, emitter: &Pose3, receivers: &[Pose3]) -> Result<SynthesisInputs, SensorError> {
        self.check_receiver_count(receivers.len())?;
        let paths = self.tracer.try_trace(world, emitter, receivers, self.speed_m_s)?;
        self.synthesis_inputs(&paths, world)
    }

    /// Stage (a) for given paths, with the transfer of [`EchoEngine::render_paths`].
    pub fn synthesis_inputs(&mut self, paths: &Paths, world: &World) -> Result<SynthesisInputs, SensorError> {
        self.mark_kept(paths, world)?;
        self.gather_band(paths, world)?;
        Ok(SynthesisInputs { delays_s: self.delays.clone(), gains: self.gains.clone() })
    }

    /// Stage (a) with a caller-supplied transfer (see [`EchoEngine::render_paths_with_transfer`]).
    pub fn synthesis_inputs_with_transfer(
        &mut self,
        paths: &Paths,
        mut transfer: impl FnMut(&crate::paths::Path, &[f64], &mut [Complex64]),
    ) -> Result<SynthesisInputs, SensorError> {
        self.kept.clear();
        self.gather(paths, |_, path, f_hz, out| {
            out.reset(f_hz.len());
            transfer(path, f_hz, out.single())
        })?;
        Ok(SynthesisInputs { delays_s: self.delays.clone(), gains: self.gains.clone() })
    }

    /// One label per output channel, as in [`Echo::channel_labels`].
    pub fn channel_labels(&self) -> &[String] {
        &self.labels
    }

    /// Number of output channels (pulses × receivers).
    pub fn channel_count(&self) -> usize {
        self.channels.len()
    }

    /// Index of the pulse (into the config's `pulses`) that channel `channel` records.
    pub fn channel_pulse(&self, channel: usize) -> usize {
        self.channels[channel].pulse
    }

    /// The CPU synthesiser of pulse `pulse` (plan: grid, bands, delay range).
    pub fn synthesizer(&self, pulse: usize) -> &Synthesizer {
        &self.synthesizers[pulse]
    }

    /// Analog response of the receiver filters (cascade of the configured Butterworths) at `f_hz`.
    pub fn receiver_response(&self) -> Result<impl Fn(f64) -> Complex64, SensorError> {
        let filters = self
            .config
            .filters
            .iter()
            .enumerate()
            .map(|(i, f)| Butterworth::new(f, &format!("filters[{i}]")))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(move |f_hz: f64| filters.iter().fold(Complex64::new(1.0, 0.0), |h, flt| h * flt.analog_response(f_hz)))
    }

    /// Stage (b) on the CPU reference: synthesises every channel of `inputs` and runs the receiver chain;
    /// equals [`EchoEngine::render_paths_with_transfer`] for the same paths, bit for bit.
    pub fn render_inputs(&mut self, inputs: &SynthesisInputs, pulse_index: u64) -> Echo {
        let mut synthesizers = std::mem::take(&mut self.synthesizers);
        let pulses: Vec<usize> = self.channels.iter().map(|c| c.pulse).collect();
        let echo = self.receiver_chain_with(pulse_index, |ch, out| {
            synthesizers[pulses[ch]].synthesise(&inputs.delays_s[ch], &inputs.gains[ch], out)
        });
        self.synthesizers = synthesizers;
        echo
    }

    /// Stage (b)'s receiver chain: `synthesise(channel, out)` writes the clean signal of each channel (in
    /// channel order, `out` holds [`SensorConfig::samples_per_channel`] samples); noise (pulse
    /// `pulse_index`'s realisation), ADC and blanking follow exactly as in [`EchoEngine::render`].
    pub fn receiver_chain_with(&mut self, pulse_index: u64, mut synthesise: impl FnMut(usize, &mut [f64])) -> Echo {
        let cfg = &self.config;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(pulse_index);
        let noise_rms = cfg.noise.rms() / (cfg.pulses_integrated as f64).sqrt();
        let fs = cfg.fs_hz;
        let t0 = cfg.window_start_s();
        let blank_until = ((cfg.blanking_s - t0) * fs).ceil().clamp(0.0, self.samples.len() as f64) as usize;
        let mut out = Vec::with_capacity(self.channels.len());
        for ch in 0..self.channels.len() {
            synthesise(ch, &mut self.samples);
            add_noise(&mut self.samples, noise_rms, &mut rng);
            if cfg.adc.enabled {
                cfg.adc.quantise(&mut self.samples);
            }
            self.samples[..blank_until].iter_mut().for_each(|v| *v = 0.0);
            out.push(self.samples.iter().map(|v| *v as f32).collect());
        }
        Echo { fs_hz: fs, t0_s: t0, channels: out, channel_labels: self.labels.clone(), channel_centre_hz: self.centres_hz.clone() }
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

#[cfg(test)]
mod tests;
