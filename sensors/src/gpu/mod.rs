//! Batch rendering of many pulses (poses or frames) at once, on the CPU engine or on a GPU.
//!
//! Both backends share the engine's stage (a), path tracing and gathering each path's delay and band gains
//! ([`EchoEngine::synthesis_inputs`]), and its receiver chain (noise, ADC, blanking:
//! [`EchoEngine::receiver_chain_with`]). They differ in the synthesis only: the CPU runs the engine's
//! [`crate::synthesis::Synthesizer`] (fractional-delay kernel, error below −60 dB); the GPU (feature
//! `gpu`, wgpu on Vulkan) evaluates the same band-interpolated model as an exact sum over paths per
//! frequency bin in f32 ([`plan`]), followed by the inverse real FFT on the CPU.
//!
//! Requests are rendered in parallel on the current rayon pool; every echo depends only on its request,
//! so results are the same on any number of threads.

use std::fmt;
use std::str::FromStr;

use rayon::prelude::*;

use crate::engine::{Echo, EchoEngine, EchoScene, PathSource, SensorError, SynthesisInputs};
use crate::Pose3;
use echoslam_worlds::World;

#[cfg(feature = "gpu")]
mod device;
pub mod plan;

/// Which synthesis backend renders a batch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The CPU engine (the reference).
    #[default]
    Cpu,
    /// A GPU through wgpu (feature `gpu`); an error where there is none.
    Gpu,
    /// The GPU where an adapter exists, else the CPU (with a note saying why).
    Auto,
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
            Backend::Auto => "auto",
        })
    }
}

impl FromStr for Backend {
    type Err = String;

    fn from_str(s: &str) -> Result<Backend, String> {
        match s.to_ascii_lowercase().as_str() {
            "cpu" => Ok(Backend::Cpu),
            "gpu" => Ok(Backend::Gpu),
            "auto" => Ok(Backend::Auto),
            other => Err(format!("unknown backend `{other}`: expected cpu, gpu or auto")),
        }
    }
}

/// True when this build has the GPU backend (feature `gpu`).
pub const GPU_COMPILED: bool = cfg!(feature = "gpu");

/// One pulse of a batch: the sensor's emitter and receiver poses (one per configured receiver) and the
/// pulse index that selects its noise realisation.
#[derive(Clone, Debug, PartialEq)]
pub struct PulseRequest {
    /// Emitter pose (world frame).
    pub emitter: Pose3,
    /// Receiver poses, one per configured receiver.
    pub receivers: Vec<Pose3>,
    /// Noise realisation (frame index).
    pub pulse_index: u64,
}

/// Why a batch could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("batch request {request}: {source}")]
    Sensor { request: usize, source: SensorError },
    #[error("GPU backend unavailable: {0}")]
    Unavailable(String),
    #[error("GPU backend: {0}")]
    Gpu(String),
    #[error("batch inputs: {0}")]
    Inputs(String),
}

/// Renders batches of pulses of one sensor on the backend chosen at construction.
pub struct BatchRenderer {
    engine: EchoEngine,
    used: Backend,
    note: Option<String>,
    #[cfg(feature = "gpu")]
    gpu: Option<GpuSynthesis>,
}

#[cfg(feature = "gpu")]
struct GpuSynthesis {
    plans: Vec<plan::DirectPlan>,
    device: device::GpuDevice,
}

impl BatchRenderer {
    /// Prepares `engine` for batch rendering on `backend`. `Gpu` fails where the build lacks the `gpu`
    /// feature or no adapter opens; `Auto` then falls back to the CPU and records why
    /// ([`BatchRenderer::note`]).
    pub fn new(engine: EchoEngine, backend: Backend) -> Result<BatchRenderer, BatchError> {
        let mut renderer = BatchRenderer {
            engine,
            used: Backend::Cpu,
            note: None,
            #[cfg(feature = "gpu")]
            gpu: None,
        };
        let opened = if backend == Backend::Cpu { None } else { Some(renderer.open_gpu()) };
        let (used, note) = choose(backend, opened)?;
        renderer.used = used;
        renderer.note = note;
        Ok(renderer)
    }

    #[cfg(feature = "gpu")]
    fn open_gpu(&mut self) -> Result<String, BatchError> {
        let plans = (0..self.engine.config().pulses.len())
            .map(|q| plan::DirectPlan::new(&self.engine, q))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| BatchError::Gpu(e.to_string()))?;
        let device = device::GpuDevice::new(&plans).map_err(BatchError::Unavailable)?;
        let description = device.description();
        self.gpu = Some(GpuSynthesis { plans, device });
        Ok(description)
    }

    #[cfg(not(feature = "gpu"))]
    fn open_gpu(&mut self) -> Result<String, BatchError> {
        Err(BatchError::Unavailable(NO_GPU_FEATURE.into()))
    }

    /// The backend that renders: `Cpu` or `Gpu` (never `Auto`).
    pub fn backend(&self) -> Backend {
        self.used
    }

    /// Which device renders, or why `Auto` fell back to the CPU; `None` for an explicit `Cpu`.
    pub fn note(&self) -> Option<&str> {
        self.note.as_deref()
    }

    /// The engine (config, tracer, plans).
    pub fn engine(&self) -> &EchoEngine {
        &self.engine
    }

    /// Traces and renders every request in `world` (`scene`: the engine's [`EchoEngine::prepare`] of
    /// it); echoes in request order.
    pub fn render(&self, world: &World, scene: &EchoScene, requests: &[PulseRequest]) -> Result<Vec<Echo>, BatchError> {
        let engine = &self.engine;
        let inputs: Vec<SynthesisInputs> = requests
            .par_iter()
            .enumerate()
            .map_init(
                || engine.scratch(),
                |scratch, (i, r)| {
                    let source = PathSource::Trace { world, scene, emitter: &r.emitter, receivers: &r.receivers };
                    engine.synthesis_inputs(scratch, source).map_err(|source| BatchError::Sensor { request: i, source })
                },
            )
            .collect::<Result<_, _>>()?;
        let indices: Vec<u64> = requests.iter().map(|r| r.pulse_index).collect();
        self.render_inputs(&inputs, &indices)
    }

    /// Renders pulses from their gathered synthesis inputs (stage (a) done by the caller, e.g. with
    /// [`EchoEngine::synthesis_inputs`]); `pulse_indices[i]` selects request i's noise.
    pub fn render_inputs(&self, inputs: &[SynthesisInputs], pulse_indices: &[u64]) -> Result<Vec<Echo>, BatchError> {
        if inputs.len() != pulse_indices.len() {
            return Err(BatchError::Inputs(format!("{} inputs but {} pulse indices", inputs.len(), pulse_indices.len())));
        }
        let channels = self.engine.channel_count();
        if let Some((request, got)) = inputs.iter().enumerate().map(|(i, x)| (i, x.delays_s.len())).find(|(_, n)| *n != channels) {
            return Err(BatchError::Inputs(format!("request {request}: {got} channels of inputs, the sensor has {channels}")));
        }
        #[cfg(feature = "gpu")]
        if let Some(gpu) = &self.gpu {
            return render_on_gpu(&self.engine, gpu, inputs, pulse_indices);
        }
        Ok(inputs
            .par_iter()
            .zip(pulse_indices)
            .map_init(|| self.engine.scratch(), |scratch, (x, &index)| self.engine.render_inputs(scratch, x, index))
            .collect())
    }
}

/// Why `Gpu` fails in a build without the `gpu` feature.
pub const NO_GPU_FEATURE: &str = "this build lacks the `gpu` feature (build with `--features gpu`)";

/// The backend that renders and its note, from the requested `backend` and the outcome of opening the GPU
/// (`None` when not tried): `Auto` falls back to the CPU when no GPU is available, `Gpu` fails.
fn choose(backend: Backend, opened: Option<Result<String, BatchError>>) -> Result<(Backend, Option<String>), BatchError> {
    match (backend, opened) {
        (Backend::Cpu, _) | (_, None) => Ok((Backend::Cpu, None)),
        (_, Some(Ok(description))) => Ok((Backend::Gpu, Some(format!("GPU backend on {description}")))),
        (Backend::Auto, Some(Err(BatchError::Unavailable(why)))) => {
            Ok((Backend::Cpu, Some(format!("GPU backend unavailable ({why}); rendering on the CPU"))))
        }
        (_, Some(Err(e))) => Err(e),
    }
}

#[cfg(feature = "gpu")]
fn render_on_gpu(engine: &EchoEngine, gpu: &GpuSynthesis, inputs: &[SynthesisInputs], pulse_indices: &[u64]) -> Result<Vec<Echo>, BatchError> {
    let channels = engine.channel_count();
    let mut jobs = Vec::with_capacity(inputs.len() * channels);
    for x in inputs {
        for ch in 0..channels {
            let plan = engine.channel_pulse(ch);
            if x.gains[ch].len() != x.delays_s[ch].len() * gpu.plans[plan].bands() {
                return Err(BatchError::Inputs(format!("channel {ch}: gains do not hold B values per path")));
            }
            jobs.push(device::ChannelJob { plan, delays_s: &x.delays_s[ch], gains: &x.gains[ch] });
        }
    }
    let spectra = gpu.device.synthesise(&gpu.plans, &jobs).map_err(BatchError::Gpu)?;
    let per_request: Vec<&[Vec<rustfft::num_complex::Complex32>]> = spectra.chunks(channels).collect();
    let plans: Vec<&plan::DirectPlan> = (0..channels).map(|ch| &gpu.plans[engine.channel_pulse(ch)]).collect();
    Ok(per_request
        .par_iter()
        .zip(pulse_indices)
        .map_init(
            || (engine.scratch(), Vec::new(), Vec::new()),
            |(scratch, spectrum, time), (bands, &index)| {
                engine.receiver_chain_with(scratch, index, |ch, out| plans[ch].to_time(&bands[ch], spectrum, time, out))
            },
        )
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::SensorConfig;
    use crate::paths::Path;
    use rustfft::num_complex::{Complex32, Complex64};

    #[test]
    fn renderer_is_shareable_across_threads() {
        // The simulation renders sensors from rayon workers: the renderer (GPU device included) is Sync.
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<BatchRenderer>();
    }

    #[test]
    fn backend_parses_and_round_trips() {
        for b in [Backend::Cpu, Backend::Gpu, Backend::Auto] {
            assert_eq!(b.to_string().parse::<Backend>().unwrap(), b);
            let json = format!("\"{b}\"");
            assert_eq!(serde_json_like(&json), b);
        }
        assert_eq!("GPU".parse::<Backend>().unwrap(), Backend::Gpu);
        let e = "cuda".parse::<Backend>().unwrap_err();
        assert!(e.contains("cuda") && e.contains("cpu, gpu or auto"), "{e}");
    }

    /// Deserialises a backend from a TOML string value (serde names).
    fn serde_json_like(quoted: &str) -> Backend {
        #[derive(serde::Deserialize)]
        struct W {
            b: Backend,
        }
        toml::from_str::<W>(&format!("b = {quoted}")).unwrap().b
    }

    #[test]
    fn auto_falls_back_gpu_fails_and_explicit_cpu_never_opens() {
        let unavailable = || Some(Err(BatchError::Unavailable(NO_GPU_FEATURE.into())));
        let (used, note) = choose(Backend::Auto, unavailable()).unwrap();
        assert_eq!(used, Backend::Cpu);
        assert!(note.unwrap().contains("`gpu` feature"));
        let e = choose(Backend::Gpu, unavailable()).unwrap_err();
        assert!(e.to_string().contains("GPU backend unavailable") && e.to_string().contains("`gpu` feature"), "{e}");
        assert_eq!(choose(Backend::Cpu, None).unwrap(), (Backend::Cpu, None));
        let (used, note) = choose(Backend::Auto, Some(Ok("llvmpipe".into()))).unwrap();
        assert_eq!((used, note.as_deref()), (Backend::Gpu, Some("GPU backend on llvmpipe")));
        // A GPU that opens but fails otherwise is an error even for Auto (it is a defect, not an absence).
        assert!(matches!(choose(Backend::Auto, Some(Err(BatchError::Gpu("plan".into())))), Err(BatchError::Gpu(_))));
        if !GPU_COMPILED {
            let engine = EchoEngine::new(&SensorConfig::preset("batslam-sonar").unwrap()).unwrap();
            let e = BatchRenderer::new(engine, Backend::Gpu).err().expect("Gpu without the feature must fail");
            assert!(e.to_string().contains(NO_GPU_FEATURE), "{e}");
        }
    }

    fn free_field(path: &Path, _f: &[f64], out: &mut [Complex64]) {
        out.iter_mut().for_each(|o| *o = Complex64::new(1.0 / path.length_m, 0.0));
    }

    fn rel_rms(a: &[f64], b: &[f64]) -> f64 {
        let e: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
        let r: f64 = b.iter().map(|y| y * y).sum();
        (e / r).sqrt()
    }

    /// The direct plan, evaluated in f64 on the CPU, reproduces the kernel synthesiser within its error
    /// budget (−60 dB): the formulation the GPU evaluates is the CPU's model, whatever the adapter.
    #[test]
    fn direct_plan_matches_the_kernel_synthesiser() {
        for preset in ["batslam-sonar", "x2-radar"] {
            let mut cfg = SensorConfig::preset(preset).unwrap();
            cfg.noise = crate::receiver::NoiseConfig::None;
            cfg.adc.enabled = false;
            let engine = EchoEngine::new(&cfg).unwrap();
            let paths = cfg.synthetic_paths(40, 5);
            let source = PathSource::Custom { paths: &paths, transfer: &free_field };
            let inputs = engine.synthesis_inputs(&mut engine.scratch(), source).unwrap();
            for ch in 0..engine.channel_count() {
                let q = engine.channel_pulse(ch);
                let plan = plan::DirectPlan::new(&engine, q).unwrap();
                let band = plan.spectrum_f64(&inputs.delays_s[ch], &inputs.gains[ch]);
                let band32: Vec<Complex32> = band.iter().map(|c| Complex32::new(c.re as f32, c.im as f32)).collect();
                let n_out = cfg.samples_per_channel();
                let (mut spec, mut time, mut direct) = (Vec::new(), Vec::new(), vec![0.0; n_out]);
                plan.to_time(&band32, &mut spec, &mut time, &mut direct);
                let mut kernel = vec![0.0; n_out];
                let synth = engine.synthesizer(q);
                synth.synthesise(&mut synth.scratch(), &inputs.delays_s[ch], &inputs.gains[ch], &mut kernel);
                let err = rel_rms(&direct, &kernel);
                assert!(err < 1e-3, "{preset} channel {ch}: relative RMS difference {err:.2e}");
            }
        }
    }

    #[test]
    fn phase_step_is_the_delay_in_cycles_per_bin() {
        let engine = EchoEngine::new(&SensorConfig::preset("x2-radar").unwrap()).unwrap();
        let plan = plan::DirectPlan::new(&engine, 0).unwrap();
        let synth = engine.synthesizer(0);
        let (lo, hi) = synth.delay_range_s();
        // Two delays one sample apart differ by 1/N cycle per bin: 2³²/N fixed-point units.
        let tau = 0.5 * (lo + hi);
        let d = plan.phase_step(tau + 1.0 / synth.fs_hz()).wrapping_sub(plan.phase_step(tau)) as f64;
        let expected = 4_294_967_296.0 / plan.fft_len() as f64;
        assert!((d - expected).abs() <= 1.0, "{d} vs {expected}");
    }

    #[test]
    fn cpu_batch_equals_single_renders() {
        let cfg = SensorConfig::preset("batslam-sonar").unwrap();
        let engine = EchoEngine::new(&cfg).unwrap();
        let mut scratch = engine.scratch();
        let inputs: Vec<SynthesisInputs> = (0..3)
            .map(|s| engine.synthesis_inputs(&mut scratch, PathSource::Custom { paths: &cfg.synthetic_paths(30, s), transfer: &free_field }).unwrap())
            .collect();
        let indices = [4, 9, 2];
        let batch = BatchRenderer::new(engine.clone(), Backend::Cpu).unwrap();
        assert_eq!(batch.backend(), Backend::Cpu);
        assert!(batch.note().is_none());
        let echoes = batch.render_inputs(&inputs, &indices).unwrap();
        for (s, echo) in echoes.iter().enumerate() {
            let source = PathSource::Custom { paths: &cfg.synthetic_paths(30, s as u64), transfer: &free_field };
            let single = engine.render(&mut scratch, source, indices[s]).unwrap();
            assert_eq!(echo, &single, "request {s}");
        }
        assert!(matches!(batch.render_inputs(&inputs, &indices[..2]), Err(BatchError::Inputs(_))));
    }
}
