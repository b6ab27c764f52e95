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
use crate::paths::{ApertureScratch, BandTransfer, FloorPatterns, PathFloor, PathTracer, Paths, PreparedWorld, TraceError};
use crate::pattern::{BandPattern, Pattern, PatternError};
use crate::Pose3;
use crate::receiver::{add_noise, Butterworth};
use crate::synthesis::{SynthesisScratch, Synthesizer};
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

/// A sensor ready to render: patterns built, FFTs planned. Immutable once built, so one engine serves
/// every thread (`&EchoEngine` or `Arc<EchoEngine>`); each thread brings its own [`EchoScratch`], and
/// each world its [`EchoScene`].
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
    /// The level a path must reach to be rendered (`paths.noise_floor_db` below the receiver noise); its
    /// tracer keeps at least the paths that reach it.
    floor: Option<PathFloor>,
}

/// The working memory of one thread's renders, reused between them ([`EchoEngine::scratch`]). A scratch
/// made for one engine may serve another; its buffers are resized where they do not fit.
#[derive(Clone, Debug, Default)]
pub struct EchoScratch {
    /// Per channel: delays and gains (B per path).
    delays: Vec<Vec<f64>>,
    gains: Vec<Vec<Complex64>>,
    samples: Vec<f64>,
    /// Per path of the paths gathered: whether it reaches the engine's floor.
    kept: Vec<bool>,
    /// One per pulse.
    synthesis: Vec<SynthesisScratch>,
}

/// What an engine needs of one world, built once per world ([`EchoEngine::prepare`]) and shared by every
/// thread: the tracer's preparation of the world (with its discovery cells) and the path-transfer
/// tables of the world's materials at the engine's band centres. Traces and renders refuse a scene of
/// another world.
#[derive(Clone)]
pub struct EchoScene {
    prepared: std::sync::Arc<PreparedWorld>,
    transfer: std::sync::Arc<BandTransfer>,
}

/// Where a render's paths come from, and their transfers.
pub enum PathSource<'a> {
    /// Traced now from `emitter` to `receivers` (one pose per configured receiver) in `world`.
    Trace { world: &'a World, scene: &'a EchoScene, emitter: &'a Pose3, receivers: &'a [Pose3] },
    /// Paths traced in `world` (by this engine or another one, [`EchoEngine::traces_like`]) or hand-made,
    /// with the transfers another engine computed for them ([`EchoEngine::path_transfers`]) if any. Paths
    /// below the engine's floor ([`EchoEngine::floor`]) are left out, as its own trace leaves them out,
    /// so a wider trace renders the same echo.
    Paths { world: &'a World, scene: &'a EchoScene, paths: &'a Paths, transfers: Option<&'a PathTransfers> },
    /// Paths with a caller-supplied transfer: `transfer(path, f_hz, out)` writes the path's complex
    /// transfer (without patterns and delay) at each frequency of `f_hz` into `out`. Every path is
    /// rendered (there is no world to bound it with).
    Custom { paths: &'a Paths, transfer: &'a dyn Fn(&crate::paths::Path, &[f64], &mut [Complex64]) },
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
            floor,
        })
    }

    /// Working memory for this engine's renders (one per thread).
    pub fn scratch(&self) -> EchoScratch {
        let mut scratch = EchoScratch::default();
        self.fit(&mut scratch);
        scratch
    }

    /// Sizes `scratch` for this engine.
    fn fit(&self, scratch: &mut EchoScratch) {
        let n_channels = self.channels.len();
        scratch.delays.resize_with(n_channels, Vec::new);
        scratch.gains.resize_with(n_channels, Vec::new);
        scratch.samples.resize(self.config.samples_per_channel(), 0.0);
        if scratch.synthesis.len() != self.synthesizers.len() {
            scratch.synthesis = self.synthesizers.iter().map(Synthesizer::scratch).collect();
        }
    }

    /// Builds what rendering in `world` needs (see [`EchoScene`]); once per world, shared by every thread.
    pub fn prepare(&self, world: &World) -> Result<EchoScene, SensorError> {
        let prepared = self.tracer.prepare(world).map_err(TraceError::from)?;
        let transfer = BandTransfer::new(world, &self.config.medium, self.wave, &self.all_band_centres_hz);
        Ok(EchoScene { prepared: std::sync::Arc::new(prepared), transfer: std::sync::Arc::new(transfer) })
    }

    /// The scene's transfer tables, when they were made for `world`'s materials at this engine's band
    /// centres.
    fn tables<'s>(&self, scene: &'s EchoScene, world: &World) -> Result<&'s BandTransfer, SensorError> {
        if scene.transfer.matches(world, &self.config.medium, self.wave, &self.all_band_centres_hz) {
            Ok(&scene.transfer)
        } else {
            Err(TraceError::StalePreparation(world.name.clone()).into())
        }
    }

    /// Refuses a scene whose preparation was made from another mesh than `world`'s (O(vertices)).
    fn check_scene(&self, scene: &EchoScene, world: &World) -> Result<(), SensorError> {
        if scene.prepared.matches(world) {
            Ok(())
        } else {
            Err(TraceError::StalePreparation(world.name.clone()).into())
        }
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

    /// The paths from `emitter` to `receivers` (one pose per configured receiver) in `world`, for renders
    /// that share one trace ([`EchoEngine::traces_like`], [`PathSource::Paths`]).
    pub fn trace(&self, world: &World, scene: &EchoScene, emitter: &Pose3, receivers: &[Pose3]) -> Result<Paths, SensorError> {
        self.check_receiver_count(receivers.len())?;
        self.check_scene(scene, world)?;
        Ok(self.tracer.trace_prepared(&scene.prepared, world, emitter, receivers, self.speed_m_s)?)
    }

    /// Renders one pulse from `source`; `pulse_index` selects the noise realisation (with the config's
    /// seed). The result does not depend on the scratch's history.
    pub fn render(&self, scratch: &mut EchoScratch, source: PathSource<'_>, pulse_index: u64) -> Result<Echo, SensorError> {
        self.gather_source(scratch, source)?;
        self.synthesise_gathered(scratch, pulse_index)
    }

    /// Traces (if `source` asks for it), marks the paths this engine renders and gathers their delays and
    /// band gains into `scratch`.
    fn gather_source(&self, scratch: &mut EchoScratch, source: PathSource<'_>) -> Result<(), SensorError> {
        self.fit(scratch);
        match source {
            PathSource::Trace { world, scene, emitter, receivers } => {
                let paths = self.trace(world, scene, emitter, receivers)?;
                // A trace under this engine's own floor alone holds only paths that reach it: none to check.
                let own_floor_only = match (self.tracer.floors(), &self.floor) {
                    (Some([held]), Some(own)) => held == own,
                    (None, None) => true,
                    _ => false,
                };
                if own_floor_only {
                    scratch.kept.clear();
                } else {
                    self.mark_kept(scratch, scene, &paths, world)?;
                }
                let tables = self.tables(scene, world)?;
                self.gather(scratch, &paths, table_transfer(tables, self.config.synthesis.split_arrivals))
            }
            PathSource::Paths { world, scene, paths, transfers } => {
                let tables = self.tables(scene, world)?;
                self.mark_kept(scratch, scene, paths, world)?;
                let mut fill = table_transfer(tables, self.config.synthesis.split_arrivals);
                match transfers.filter(|t| self.can_use(t, paths, world)) {
                    Some(t) => self.gather(scratch, paths, |index, path, f_hz, out| match &t.arrivals[index] {
                        Some(a) => out.clone_from(a),
                        None => fill(index, path, f_hz, out),
                    }),
                    None => self.gather(scratch, paths, fill),
                }
            }
            PathSource::Custom { paths, transfer } => {
                scratch.kept.clear();
                self.gather(scratch, paths, |_, path, f_hz, out| {
                    out.reset(f_hz.len());
                    transfer(path, f_hz, out.single())
                })
            }
        }
    }

    /// Whether `transfers` were made for `paths` with this engine's band centres, medium and wave (bit for
    /// bit what this engine would compute); others are not used but computed.
    fn can_use(&self, transfers: &PathTransfers, paths: &Paths, world: &World) -> bool {
        transfers.arrivals.len() == paths.paths.len()
            && transfers.split == self.config.synthesis.split_arrivals
            && transfers.tables.matches(world, &self.config.medium, self.wave, &self.all_band_centres_hz)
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

    /// Marks in `scratch.kept` which of `paths` reach this engine's floor (all without one).
    fn mark_kept(&self, scratch: &mut EchoScratch, scene: &EchoScene, paths: &Paths, world: &World) -> Result<(), SensorError> {
        scratch.kept.clear();
        match &self.floor {
            None => scratch.kept.resize(paths.paths.len(), true),
            Some(floor) => {
                self.check_scene(scene, world)?;
                self.tracer.paths_reaching(&scene.prepared, world, &paths.paths, floor, self.speed_m_s, &mut scratch.kept)?
            }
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

    /// The transfers of `paths` in `world` at this engine's band centres, for other engines to render the
    /// same paths from ([`PathSource::Paths`]): the transfer does not depend on patterns, pinnae or noise.
    pub fn path_transfers(&self, world: &World, scene: &EchoScene, paths: &Paths) -> Result<PathTransfers, SensorError> {
        let tables = self.tables(scene, world)?;
        let split = self.config.synthesis.split_arrivals;
        let mut fill = table_transfer(tables, split);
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
        Ok(PathTransfers { tables: scene.transfer.clone(), split, arrivals })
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
    fn synthesise_gathered(&self, scratch: &mut EchoScratch, pulse_index: u64) -> Result<Echo, SensorError> {
        let EchoScratch { delays, gains, samples, synthesis, .. } = scratch;
        let echo = self.receiver_chain(samples, pulse_index, |ch, out| {
            let pulse = self.channels[ch].pulse;
            self.synthesizers[pulse].synthesise(&mut synthesis[pulse], &delays[ch], &gains[ch], out)
        });
        for (channel, label) in echo.channels.iter().zip(&self.labels) {
            if let Some(sample) = channel.iter().position(|v| !v.is_finite()) {
                return Err(SensorError::NonFiniteEcho {
                    sensor: self.config.name.clone(),
                    channel: label.clone(),
                    sample,
                    value: f64::from(channel[sample]),
                });
            }
        }
        Ok(echo)
    }

    /// Collects per channel the delays and band gains (emitter × receiver pattern × transfer) of `paths`.
    fn gather(
        &self,
        scratch: &mut EchoScratch,
        paths: &Paths,
        mut transfer: impl FnMut(usize, &crate::paths::Path, &[f64], &mut Arrivals),
    ) -> Result<(), SensorError> {
        let EchoScratch { delays, gains, kept, .. } = scratch;
        delays.iter_mut().for_each(Vec::clear);
        gains.iter_mut().for_each(Vec::clear);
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
            if !self.reaches_a_window(path) || !kept.get(index).copied().unwrap_or(true) {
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
                        let gains = &mut gains[channel];
                        let start = gains.len();
                        gains.extend(p.iter().zip(h).map(|(p, h)| p * h));
                        // An arrival this far below the noise is left out (see `synthesis.noise_floor_db`).
                        if gains[start..].iter().all(|g| g.norm_sqr() < floor) {
                            gains.truncate(start);
                            continue;
                        }
                        delays[channel].push(path.delay_s + band_transfer.offset_s(k) + patterns.offset_s(q));
                    }
                }
            }
        }
        if self.config.coupling.enabled {
            let c = &self.config.coupling;
            for (ch, channel) in self.channels.iter().enumerate() {
                let bands = self.synthesizers[channel.pulse].bands();
                delays[ch].push(c.delay_s);
                gains[ch].extend(std::iter::repeat_n(Complex64::new(c.amplitude, 0.0), bands));
            }
        }
        Ok(())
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
/// chain: (a) [`EchoEngine::synthesis_inputs`], (b) a synthesis of each channel followed by
/// [`EchoEngine::receiver_chain_with`] ([`EchoEngine::render_inputs`] on the CPU).
impl EchoEngine {
    /// Stage (a): the synthesis inputs of `source`, as [`EchoEngine::render`] gathers them.
    pub fn synthesis_inputs(&self, scratch: &mut EchoScratch, source: PathSource<'_>) -> Result<SynthesisInputs, SensorError> {
        self.gather_source(scratch, source)?;
        Ok(SynthesisInputs { delays_s: scratch.delays.clone(), gains: scratch.gains.clone() })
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
    /// equals [`EchoEngine::render`] of the same source, bit for bit.
    pub fn render_inputs(&self, scratch: &mut EchoScratch, inputs: &SynthesisInputs, pulse_index: u64) -> Echo {
        self.fit(scratch);
        let EchoScratch { samples, synthesis, .. } = scratch;
        self.receiver_chain(samples, pulse_index, |ch, out| {
            let pulse = self.channels[ch].pulse;
            self.synthesizers[pulse].synthesise(&mut synthesis[pulse], &inputs.delays_s[ch], &inputs.gains[ch], out)
        })
    }

    /// Stage (b)'s receiver chain: `synthesise(channel, out)` writes the clean signal of each channel (in
    /// channel order, `out` holds [`SensorConfig::samples_per_channel`] samples); noise (pulse
    /// `pulse_index`'s realisation), ADC and blanking follow exactly as in [`EchoEngine::render`].
    pub fn receiver_chain_with(&self, scratch: &mut EchoScratch, pulse_index: u64, synthesise: impl FnMut(usize, &mut [f64])) -> Echo {
        self.fit(scratch);
        self.receiver_chain(&mut scratch.samples, pulse_index, synthesise)
    }

    fn receiver_chain(&self, samples: &mut [f64], pulse_index: u64, mut synthesise: impl FnMut(usize, &mut [f64])) -> Echo {
        let cfg = &self.config;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        rng.set_stream(pulse_index);
        let noise_rms = cfg.noise.rms() / (cfg.pulses_integrated as f64).sqrt();
        let fs = cfg.fs_hz;
        let t0 = cfg.window_start_s();
        let blank_until = ((cfg.blanking_s - t0) * fs).ceil().clamp(0.0, samples.len() as f64) as usize;
        let mut out = Vec::with_capacity(self.channels.len());
        for ch in 0..self.channels.len() {
            synthesise(ch, samples);
            add_noise(samples, noise_rms, &mut rng);
            if cfg.adc.enabled {
                cfg.adc.quantise(samples);
            }
            samples[..blank_until].iter_mut().for_each(|v| *v = 0.0);
            out.push(samples.iter().map(|v| *v as f32).collect());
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

mod floor;
mod transfers;

use floor::path_floor;
use transfers::table_transfer;
pub use transfers::PathTransfers;

#[cfg(test)]
mod tests;
