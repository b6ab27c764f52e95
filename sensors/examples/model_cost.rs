//! What a coarser echo model would save and what it would cost in accuracy: for a preset and a list of
//! variants (fewer synthesis bands, a shorter delay kernel, no finite-face apertures, a lower reflection
//! order), the on-CPU time of a whole pulse (trace and render, cells known, one thread) along the office
//! route, and the variant's echoes compared with a converged synthesis of the preset's model (far more
//! bands, a longer kernel, the signal band to −80 dB), all without noise and ADC. A second table shows
//! how the synthesis converges with the band count, one model component at a time.
//!
//! ```sh
//! cargo run --release -p echoslam-sensors --example model_cost -- [PRESET] [REPS] [DIFFUSE_RAYS] [REFERENCE_ORDER]
//! ```
//! `DIFFUSE_RAYS` overrides the preset's diffuse ray count (512 gives the sonar ≥ 1000 paths a pulse);
//! `REFERENCE_ORDER` traces the converged reference to that many reflections (default: the preset's
//! `max_order`), so that the error of a variant also counts the higher-order paths it leaves out.
//! Errors are energy ratios over every sample of the route's pulses: `error` is Σ(y − y_ref)² / Σ y_ref²,
//! `re noise` is Σ(y − y_ref)² / Σ n² with n the preset's own receiver noise on the same pulses (below
//! 0 dB the approximation is smaller than the noise every recording carries).

use echoslam_sensors::config::{SensorConfig, SensorKind};
use echoslam_sensors::engine::{Echo, EchoEngine, EchoScene, EchoScratch, PathSource};
use echoslam_sensors::paths::Paths;
use echoslam_sensors::Pose3;
use echoslam_worlds::World;
use echoslam_sensors::pattern::PatternConfig;
use echoslam_sensors::receiver::NoiseConfig;
use std::hint::black_box;

mod route;
use route::{office_route, thread_cpu_ns};

type Change = fn(&mut SensorConfig);

fn main() {
    // One thread: the on-CPU time is then all of the work.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("thread pool");
    pool.install(measure);
}

/// The converged model every variant is compared with: many more bands, a long kernel and the signal
/// band down to −80 dB.
fn converged(kind: SensorKind) -> Change {
    match kind {
        SensorKind::Sonar => |c| {
            c.synthesis.bands = 256;
            c.synthesis.kernel_taps = 16;
            c.synthesis.spectrum_floor_db = -80.0;
        },
        SensorKind::Radar => |c| {
            c.synthesis.bands = 40;
            c.synthesis.kernel_taps = 16;
            c.synthesis.spectrum_floor_db = -80.0;
        },
    }
}

/// The variants tried for a sensor kind, the preset first: a label and the change to the preset.
fn variants(kind: SensorKind, preset: &SensorConfig) -> Vec<(String, Change)> {
    let s = &preset.synthesis;
    let mut out: Vec<(String, Change)> = vec![
        (format!("preset ({} bands, {} taps, floor {} dB)", s.bands, s.kernel_taps, s.spectrum_floor_db), |_| {}),
        ("no path floor".into(), |c| c.paths.noise_floor_db = f64::NEG_INFINITY),
        ("path floor −30 dB".into(), |c| c.paths.noise_floor_db = -30.0),
        ("path floor −50 dB".into(), |c| c.paths.noise_floor_db = -50.0),
    ];
    match kind {
        SensorKind::Sonar => {
            out.push(("one arrival per path".into(), |c| c.synthesis.split_arrivals = false));
            out.push(("no noise floor".into(), |c| c.synthesis.noise_floor_db = f64::NEG_INFINITY));
            out.push(("16 bands, floor −40 dB".into(), |c| {
                c.synthesis.bands = 16;
                c.synthesis.spectrum_floor_db = -40.0;
            }));
            out.push(("16 bands, floor −40 dB, one arrival per path".into(), |c| {
                c.synthesis.bands = 16;
                c.synthesis.spectrum_floor_db = -40.0;
                c.synthesis.split_arrivals = false;
            }));
            out.push(("24 bands".into(), |c| c.synthesis.bands = 24));
            out.push(("48 bands, floor −60 dB".into(), |c| {
                c.synthesis.bands = 48;
                c.synthesis.spectrum_floor_db = -60.0;
            }));
            out.push(("kernel 8 taps".into(), |c| c.synthesis.kernel_taps = 8));
            out.push(("no finite apertures".into(), |c| c.paths.finite_aperture = false));
            out.push(("order 2".into(), |c| c.paths.max_order = 2));
            out.push(("order 4".into(), |c| c.paths.max_order = 4));
            out.push(("order 5".into(), |c| c.paths.max_order = 5));
        }
        SensorKind::Radar => {
            out.push(("split arrivals".into(), |c| c.synthesis.split_arrivals = true));
            out.push(("order 4".into(), |c| c.paths.max_order = 4));
            out.push(("6 bands".into(), |c| c.synthesis.bands = 6));
            out.push(("4 bands".into(), |c| c.synthesis.bands = 4));
            out.push(("no finite apertures".into(), |c| c.paths.finite_aperture = false));
            out.push(("order 2".into(), |c| c.paths.max_order = 2));
            out.push(("order 2, 6 bands".into(), |c| {
                c.paths.max_order = 2;
                c.synthesis.bands = 6;
            }));
            out.push(("order 2, 6 bands, no apertures".into(), |c| {
                c.paths.max_order = 2;
                c.synthesis.bands = 6;
                c.paths.finite_aperture = false;
            }));
        }
    }
    out
}

/// A variant ready to run: its engine (noise as configured), a noise-free engine of the same model, and
/// the route's pulses.
struct Variant {
    label: String,
    engine: Renderer,
    clean: Vec<Echo>,
    paths_per_pulse: f64,
    /// Arrivals synthesised per pulse, every channel (coupling included).
    arrivals_per_pulse: f64,
    ms_per_pulse: Vec<f64>,
}

/// An engine with its scene of the route's world and one scratch (the example renders on one thread).
struct Renderer {
    engine: EchoEngine,
    scene: EchoScene,
    scratch: EchoScratch,
}

impl Renderer {
    fn new(config: &SensorConfig, world: &World) -> Renderer {
        let engine = EchoEngine::new(config).expect("variant engine");
        let scene = engine.prepare(world).expect("world");
        let scratch = engine.scratch();
        Renderer { engine, scene, scratch }
    }

    fn render(&mut self, world: &World, emitter: &Pose3, receivers: &[Pose3], pulse: u64) -> Echo {
        let source = PathSource::Trace { world, scene: &self.scene, emitter, receivers };
        self.engine.render(&mut self.scratch, source, pulse).expect("render")
    }
}

/// A variant's echoes without noise and ADC but with the arrivals its noise floor leaves out: the render
/// with noise less the same noise alone (same seed and pulse, no paths, no coupling).
fn clean_renders(config: &SensorConfig, world: &World, poses: &[(Pose3, Vec<Pose3>)]) -> Vec<Echo> {
    let mut noisy = Renderer::new(&SensorConfig { adc: quiet(config).adc, ..config.clone() }, world);
    let mut noise_only = SensorConfig { adc: quiet(config).adc, ..config.clone() };
    noise_only.coupling.enabled = false;
    let mut noise_only = Renderer::new(&noise_only, world);
    let none = Paths { paths: Vec::new() };
    poses
        .iter()
        .enumerate()
        .map(|(k, (e, rx))| {
            let mut echo = noisy.render(world, e, rx, k as u64);
            let source = PathSource::Paths { world, scene: &noise_only.scene, paths: &none, transfers: None };
            let noise = noise_only.engine.render(&mut noise_only.scratch, source, k as u64).expect("render");
            for (c, n) in echo.channels.iter_mut().zip(&noise.channels) {
                c.iter_mut().zip(n).for_each(|(v, n)| *v = (*v as f64 - *n as f64) as f32);
            }
            echo
        })
        .collect()
}

fn quiet(config: &SensorConfig) -> SensorConfig {
    let mut c = config.clone();
    c.noise = NoiseConfig::None;
    c.adc.enabled = false;
    c
}

/// Σ(a − b)² over every pulse, channel and sample.
fn sum_sq_diff(a: &[Echo], b: &[Echo]) -> f64 {
    sum_sq_diff_by_range(a, b).iter().sum()
}

/// Σ(a − b)² in each tenth of the range window, over every pulse and channel.
fn sum_sq_diff_by_range(a: &[Echo], b: &[Echo]) -> [f64; RANGE_PARTS] {
    let mut out = [0.0; RANGE_PARTS];
    for (x, y) in a.iter().zip(b) {
        for (cx, cy) in x.channels.iter().zip(&y.channels) {
            let n = cx.len().min(cy.len());
            for (part, sum) in out.iter_mut().enumerate() {
                let (lo, hi) = (part * n / RANGE_PARTS, (part + 1) * n / RANGE_PARTS);
                *sum += cx[lo..hi].iter().zip(&cy[lo..hi]).map(|(&u, &v)| (u as f64 - v as f64).powi(2)).sum::<f64>();
            }
        }
    }
    out
}

/// The largest error-to-noise ratio over the tenths of the range window: a range-gained front-end
/// sees the late, weak echoes as well as the early ones.
fn worst_by_range(err: &[f64; RANGE_PARTS], noise: &[f64; RANGE_PARTS]) -> f64 {
    err.iter().zip(noise).map(|(e, n)| e / n).fold(0.0, f64::max)
}

const RANGE_PARTS: usize = 10;

fn sum_sq(a: &[Echo]) -> f64 {
    a.iter().flat_map(|x| &x.channels).flatten().map(|&x| (x as f64).powi(2)).sum()
}

fn db(ratio: f64) -> String {
    if ratio > 0.0 {
        format!("{:.1} dB", 10.0 * ratio.log10())
    } else {
        "identical".into()
    }
}

fn measure() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args.first().map(String::as_str).unwrap_or("batslam-sonar");
    let reps: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3).max(1);
    let route::OfficeRoute { world, config: base, poses } = office_route(preset, args.get(2).and_then(|s| s.parse().ok()));
    let render_all = |config: &SensorConfig| -> Vec<Echo> {
        let mut engine = Renderer::new(config, &world);
        poses.iter().enumerate().map(|(k, (e, rx))| engine.render(&world, e, rx, k as u64)).collect()
    };
    let mut variants: Vec<Variant> = variants(base.kind, &base)
        .into_iter()
        .map(|(label, change)| {
            let mut config = base.clone();
            change(&mut config);
            let clean = clean_renders(&config, &world, &poses);
            let mut engine = Renderer::new(&config, &world);
            let (mut paths, mut arrivals) = (0, 0);
            for (e, rx) in &poses {
                let traced = engine.engine.trace(&world, &engine.scene, e, rx).expect("trace");
                paths += traced.paths.len();
                let source = PathSource::Paths { world: &world, scene: &engine.scene, paths: &traced, transfers: None };
                arrivals += engine.engine.synthesis_inputs(&mut engine.scratch, source).expect("inputs").delays_s.iter().map(Vec::len).sum::<usize>();
            }
            let per_pulse = |n: usize| n as f64 / poses.len() as f64;
            Variant { label, engine, clean, paths_per_pulse: per_pulse(paths), arrivals_per_pulse: per_pulse(arrivals), ms_per_pulse: Vec::new() }
        })
        .collect();
    let mut converged_config = quiet(&base);
    converged(base.kind)(&mut converged_config);
    // The band-count table keeps the preset's order: it measures synthesis, not the paths.
    let band_reference = converged_config.clone();
    if let Some(order) = args.get(3).and_then(|s| s.parse().ok()) {
        converged_config.paths.max_order = order;
    }
    let reference = render_all(&converged_config);
    // The preset's own receiver noise on the same pulses: its noisy render less its clean one, same paths.
    let (noise_sq, noise_by_range) = {
        let noisy = render_all(&SensorConfig { adc: quiet(&base).adc, ..base.clone() });
        (sum_sq_diff(&noisy, &variants[0].clean), sum_sq_diff_by_range(&noisy, &variants[0].clean))
    };
    // Timed passes, the variants taking turns so that the machine's drift spreads over all of them.
    for _ in 0..reps {
        for v in &mut variants {
            let start = thread_cpu_ns();
            for (k, (e, rx)) in poses.iter().enumerate() {
                black_box(v.engine.render(&world, e, rx, k as u64));
            }
            if let (Some(a), Some(b)) = (start, thread_cpu_ns()) {
                v.ms_per_pulse.push((b - a) as f64 / 1e6 / poses.len() as f64);
            }
        }
    }
    let (signal_sq, preset_ms) = (sum_sq(&reference), median(&variants[0].ms_per_pulse));
    let s = &converged_config.synthesis;
    let centres = variants[0].engine.engine.band_centres_hz(0);
    let spacing_khz = if centres.len() > 1 { (centres[1] - centres[0]) / 1e3 } else { f64::NAN };
    println!(
        "{preset}, {} poses, {} diffuse rays, median of {reps} passes; receiver noise {} re signal; band spacing {spacing_khz:.2} kHz",
        poses.len(),
        base.paths.diffuse.rays,
        db(noise_sq / signal_sq)
    );
    println!(
        "Errors against the paths to order {} synthesised with {} bands, {} taps, floor {} dB",
        converged_config.paths.max_order, s.bands, s.kernel_taps, s.spectrum_floor_db
    );
    println!("| Variant | Paths per pulse | Arrivals per pulse | ms per pulse (trace + render) | Speed-up | Error re signal | Error re noise | Worst range tenth re noise |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for v in &variants {
        let ms = median(&v.ms_per_pulse);
        let err = sum_sq_diff(&v.clean, &reference);
        let worst = worst_by_range(&sum_sq_diff_by_range(&v.clean, &reference), &noise_by_range);
        println!(
            "| {} | {:.0} | {:.0} | {} | {:.2}× | {} | {} | {} |",
            v.label,
            v.paths_per_pulse,
            v.arrivals_per_pulse,
            if ms.is_nan() { "no on-CPU clock".into() } else { format!("{ms:.3}") },
            preset_ms / ms,
            db(err / signal_sq),
            db(err / noise_sq),
            db(worst)
        );
    }
    convergence(&band_reference, &render_all, noise_sq);
}

/// How the synthesis converges with the band count, model component by component: each row renders the
/// same paths at three band counts and compares them with the converged model's (its floor and kernel).
/// A component whose response, split into arrivals, keeps structure finer than the band spacing (the
/// pinna's notches) converges slowly.
fn convergence(converged: &SensorConfig, render_all: &dyn Fn(&SensorConfig) -> Vec<Echo>, noise_sq: f64) {
    let reference_bands = converged.synthesis.bands;
    let counts = [reference_bands / 8, reference_bands / 4, reference_bands / 2];
    let rows: [(&str, Change); 5] = [
        ("every component", |_| {}),
        ("isotropic receivers", isotropic_receivers),
        ("isotropic emitter", isotropic_emitter),
        ("isotropic emitter and receivers", |c| {
            isotropic_emitter(c);
            isotropic_receivers(c);
        }),
        ("isotropic, no finite apertures", |c| {
            isotropic_emitter(c);
            isotropic_receivers(c);
            c.paths.finite_aperture = false;
        }),
    ];
    println!();
    println!(
        "Convergence with the band count: change against {reference_bands} bands (same paths, floor {} dB, {} taps)",
        converged.synthesis.spectrum_floor_db, converged.synthesis.kernel_taps
    );
    println!("| Model | {} bands | {} bands | {} bands |", counts[0], counts[1], counts[2]);
    println!("|---|---:|---:|---:|");
    for (label, change) in rows {
        let mut config = converged.clone();
        change(&mut config);
        let at = |bands: usize| {
            let mut c = config.clone();
            c.synthesis.bands = bands;
            render_all(&c)
        };
        let reference = at(reference_bands);
        let cells: Vec<String> = counts
            .iter()
            .map(|&b| {
                let err = sum_sq_diff(&at(b), &reference);
                format!("{} ({} re noise)", db(err / sum_sq(&reference)), db(err / noise_sq))
            })
            .collect();
        println!("| {label} | {} |", cells.join(" | "));
    }
}

fn isotropic_emitter(c: &mut SensorConfig) {
    c.emitter.pattern = PatternConfig::Isotropic;
}

fn isotropic_receivers(c: &mut SensorConfig) {
    c.receivers.iter_mut().for_each(|r| r.pattern = PatternConfig::Isotropic);
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}
