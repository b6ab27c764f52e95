//! The physics checks `echoslam validate` runs: every model against its closed form, and the image
//! sources of shoebox rooms against pyroomacoustics (when `python3` can import it).
//!
//! Each [`Check`] is one row of the table: the quantity, the reference value, ours, the tolerance and
//! whether it passed. A check that cannot run here says so (`pass: None`) instead of passing.

use echoslam_sensors::medium::{Medium, WaveKind, SPEED_OF_LIGHT_M_S};
use echoslam_sensors::paths::{path_transfer, DiffuseConfig, FloorPatterns, PathFloor, PathTracer, PathTracerConfig, Paths};
use echoslam_sensors::pattern::{Pattern, PatternConfig};
use echoslam_sensors::receiver::{Butterworth, FilterConfig};
use echoslam_sensors::surface::{fresnel_reflection, Polarization};
use echoslam_sensors::synthesis::{SynthesisConfig, Synthesizer};
use echoslam_sensors::waveform::{WaveformConfig, Window};
use echoslam_sensors::Pose3;
use echoslam_worlds::{AcousticProperties, Material, RadioProperties, World};
use realfft::num_complex::Complex64;
use std::f64::consts::PI;

/// One row of the validation table.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Check {
    /// What is checked (model and case).
    pub quantity: String,
    /// The closed form's or the peer's value.
    pub reference: String,
    /// Our value.
    pub ours: String,
    /// The bound the difference must stay within.
    pub tolerance: String,
    /// Passed, failed, or None when it could not run here (the reason is in `ours`).
    pub pass: Option<bool>,
}

impl Check {
    fn new(quantity: impl Into<String>, reference: impl Into<String>, ours: impl Into<String>, tolerance: impl Into<String>, pass: bool) -> Check {
        Check { quantity: quantity.into(), reference: reference.into(), ours: ours.into(), tolerance: tolerance.into(), pass: Some(pass) }
    }
}

/// Sonar sample rate the delay errors are counted in (BatSLAM's receiver), Hz.
const SONAR_FS_HZ: f64 = 500e3;
/// Radar sample rate of the UWB presets, Hz.
const RADAR_FS_HZ: f64 = 39e9;
/// Energy absorption of the shoebox walls (frequency independent; no scattering).
const SHOEBOX_ABSORPTION: f64 = 0.1;
/// Shoebox size, m.
const SHOEBOX_M: [f64; 3] = [6.0, 4.0, 3.0];
/// Highest reflection order of the image-source checks.
const SHOEBOX_ORDER: i64 = 3;

/// A shoebox case: name, source and receiver positions (m).
pub struct ShoeboxCase {
    pub name: &'static str,
    pub source_m: [f64; 3],
    pub receiver_m: [f64; 3],
}

/// Oblique and axis-aligned poses: the square and diagonal ones put reflection points on shared edges.
pub const SHOEBOX_CASES: [ShoeboxCase; 4] = [
    ShoeboxCase { name: "oblique", source_m: [1.3, 1.1, 1.2], receiver_m: [4.2, 2.7, 1.7] },
    ShoeboxCase { name: "square to the walls", source_m: [1.3, 2.0, 1.2], receiver_m: [1.3, 2.1, 1.2] },
    ShoeboxCase { name: "on a corner's diagonal", source_m: [1.0, 1.0, 1.5], receiver_m: [2.0, 2.0, 1.5] },
    ShoeboxCase { name: "monostatic", source_m: [2.3, 1.7, 1.1], receiver_m: [2.3, 1.7, 1.1] },
];

/// Every check, in table order; `pyroomacoustics` is the peer's image sources per case (None: it
/// could not run, with the reason).
pub fn run_all(pyroomacoustics: Result<Vec<Vec<(f64, i64, f64)>>, String>) -> Vec<Check> {
    let mut checks = Vec::new();
    checks.extend(image_sources(&pyroomacoustics));
    checks.push(noise_bounded_order());
    checks.extend(spreading());
    checks.extend(air_absorption());
    checks.extend(radar_targets());
    checks.extend(patterns());
    checks.extend(fresnel());
    checks.extend(fractional_delay());
    checks.extend(butterworth());
    checks
}

fn db(x: f64) -> f64 {
    20.0 * x.log10()
}

fn shoebox_material() -> Material {
    Material {
        name: "flat absorber".into(),
        acoustic: AcousticProperties {
            band_centres_hz: vec![20e3, 40e3, 80e3, 160e3],
            absorption: vec![SHOEBOX_ABSORPTION; 4],
            scattering: vec![0.0; 4],
        },
        radio: RadioProperties { relative_permittivity: 4.0, conductivity_s_per_m: 0.0, roughness_m: 0.0 },
    }
}

/// The image-source model's assumptions: specular only, no finite-face aperture, nothing dropped.
fn image_source_tracer(max_order: u32) -> PathTracer {
    PathTracer::new(PathTracerConfig {
        max_order,
        min_relative_amplitude: 0.0,
        finite_aperture: false,
        diffuse: DiffuseConfig { enabled: false, ..DiffuseConfig::default() },
        ..PathTracerConfig::default()
    })
    .expect("a valid tracer config")
}

fn trace(world: &World, tracer: &PathTracer, s: [f64; 3], r: [f64; 3], speed: f64) -> Paths {
    tracer.trace(world, &Pose3::from_position_yaw(s, 0.0), &[Pose3::from_position_yaw(r, 0.0)], speed)
}

/// Allen–Berkley images of the shoebox: (distance to the receiver, order), more than 1 mm away.
pub fn allen_berkley(l: [f64; 3], s: [f64; 3], r: [f64; 3], max_order: i64) -> Vec<(f64, i64)> {
    let mut out = Vec::new();
    let range = -(max_order + 1)..=(max_order + 1);
    for nx in range.clone() {
        for ny in range.clone() {
            for nz in range.clone() {
                for p in 0..8 {
                    let (n, p) = ([nx, ny, nz], [p & 1, (p >> 1) & 1, (p >> 2) & 1]);
                    let order: i64 = (0..3).map(|a| (2 * n[a] - p[a]).abs()).sum();
                    if order > max_order {
                        continue;
                    }
                    let image: Vec<f64> =
                        (0..3).map(|a| (1 - 2 * p[a]) as f64 * s[a] + 2.0 * n[a] as f64 * l[a]).collect();
                    let dist = (0..3).map(|a| (image[a] - r[a]).powi(2)).sum::<f64>().sqrt();
                    if dist > 1e-3 {
                        out.push((dist, order));
                    }
                }
            }
        }
    }
    out
}

/// Pairs two path lists (length, order, amplitude) by (length to 1 nm, order); None when their sizes or
/// orders differ. Returns the largest delay difference (samples at `fs`) and amplitude difference (dB).
fn compare_paths(ours: &[(f64, i64, f64)], reference: &[(f64, i64, f64)], speed: f64, fs: f64) -> Option<(f64, f64)> {
    let key = |p: &(f64, i64, f64)| ((p.0 * 1e9).round() as i64, p.1);
    let (mut a, mut b) = (ours.to_vec(), reference.to_vec());
    a.sort_by_key(key);
    b.sort_by_key(key);
    if a.len() != b.len() || a.iter().zip(&b).any(|(x, y)| x.1 != y.1) {
        return None;
    }
    let delay = a.iter().zip(&b).map(|(x, y)| (x.0 - y.0).abs() / speed * fs).fold(0.0, f64::max);
    let amplitude = a.iter().zip(&b).map(|(x, y)| (db(x.2) - db(y.2)).abs()).fold(0.0, f64::max);
    Some((delay, amplitude))
}

fn image_sources(peer: &Result<Vec<Vec<(f64, i64, f64)>>, String>) -> Vec<Check> {
    let world = World::shoebox(SHOEBOX_M, shoebox_material());
    let medium = Medium { air_absorption: false, ..Medium::default() };
    let c = medium.speed_of_sound_m_s();
    let tracer = image_source_tracer(SHOEBOX_ORDER as u32);
    let reflection = (1.0 - SHOEBOX_ABSORPTION).sqrt();
    let mut checks = Vec::new();
    for (i, case) in SHOEBOX_CASES.iter().enumerate() {
        let paths = trace(&world, &tracer, case.source_m, case.receiver_m, c);
        let ours: Vec<(f64, i64, f64)> = paths
            .paths
            .iter()
            .map(|p| (p.length_m, p.order as i64, path_transfer(p, &world, &medium, WaveKind::Acoustic, 40e3).norm()))
            .collect();
        let closed: Vec<(f64, i64, f64)> =
            allen_berkley(SHOEBOX_M, case.source_m, case.receiver_m, SHOEBOX_ORDER)
                .into_iter()
                .map(|(d, order)| (d, order, reflection.powi(order as i32) / d))
                .collect();
        let what = format!("shoebox {}, order ≤ 3", case.name);
        let mut push = |reference: &str, against: &[(f64, i64, f64)]| {
            checks.push(Check::new(
                format!("{what}: image sources found ({reference})"),
                against.len().to_string(),
                ours.len().to_string(),
                "equal, each once",
                ours.len() == against.len(),
            ));
            match compare_paths(&ours, against, c, SONAR_FS_HZ) {
                Some((delay, amplitude)) => {
                    checks.push(Check::new(
                        format!("{what}: delay, largest error ({reference})"),
                        "exact",
                        format!("{delay:.2e} samples at 500 kHz"),
                        "≤ 0.01 sample",
                        delay <= 0.01,
                    ));
                    checks.push(Check::new(
                        format!("{what}: amplitude √(1−α)^order / d, largest error ({reference})"),
                        "exact",
                        format!("{amplitude:.2e} dB"),
                        "≤ 0.01 dB",
                        amplitude <= 0.01,
                    ));
                }
                None => checks.push(Check::new(
                    format!("{what}: paths pair with the images by length and order ({reference})"),
                    "all pair",
                    "not all pair",
                    "all pair",
                    false,
                )),
            }
        };
        push("Allen–Berkley", &closed);
        match peer {
            Ok(cases) => {
                // pyroomacoustics' damping is Π√(1−α); its 1/(4π d) is our 1/d re 1 m.
                let images: Vec<(f64, i64, f64)> =
                    cases[i].iter().filter(|(d, _, _)| *d > 1e-3).map(|&(d, o, damping)| (d, o, damping / d)).collect();
                push("pyroomacoustics", &images);
            }
            Err(why) => checks.push(Check {
                quantity: format!("{what}: image sources (pyroomacoustics)"),
                reference: "pyroomacoustics".into(),
                ours: format!("not run: {why}"),
                tolerance: "-".into(),
                pass: None,
            }),
        }
    }
    checks
}

/// The path floor in the shoebox (walls α = 0.1, isotropic patterns, no apertures, still air), where
/// its bound of an image source of order n at distance d is exactly √(1−α)ⁿ / d: a trace to order 5
/// under a floor keeps exactly the Allen–Berkley images at or above it, and leaves out the others.
fn noise_bounded_order() -> Check {
    const ORDER: i64 = 5;
    const FLOOR: f64 = 1.0 / 11.0;
    let world = World::shoebox(SHOEBOX_M, shoebox_material());
    let f_hz = vec![40e3, 60e3];
    let isotropic = Pattern::isotropic().at_frequencies(&f_hz);
    let patterns = FloorPatterns::new(isotropic.clone(), vec![isotropic], vec![PatternConfig::Isotropic; 2]);
    let floor = PathFloor::new(FLOOR, patterns, f_hz, WaveKind::Acoustic, 0.0);
    let tracer = image_source_tracer(ORDER as u32).leaving_out_below(floor);
    let case = &SHOEBOX_CASES[0];
    let c = Medium::default().speed_of_sound_m_s();
    let kept = trace(&world, &tracer, case.source_m, case.receiver_m, c);
    let reflection = (1.0 - SHOEBOX_ABSORPTION).sqrt();
    let images = allen_berkley(SHOEBOX_M, case.source_m, case.receiver_m, ORDER);
    let mut above: Vec<(f64, i64)> = images.iter().copied().filter(|&(d, n)| reflection.powi(n as i32) / d >= FLOOR).collect();
    above.sort_by(|a, b| a.0.total_cmp(&b.0));
    let same = kept.paths.len() == above.len()
        && kept.paths.iter().zip(&above).all(|(p, (d, n))| (p.length_m - d).abs() < 1e-6 && p.order as i64 == *n);
    let highest = above.iter().map(|a| a.1).max().unwrap_or(0);
    Check::new(
        format!("shoebox oblique, order ≤ {ORDER}, path floor {FLOOR:.4} (√(1−α)ⁿ/d): image sources kept"),
        format!("{} of {} Allen–Berkley images (to order {highest})", above.len(), images.len()),
        format!("{}{}", kept.paths.len(), if same { ", the same" } else { ", not the same" }),
        "the same",
        same,
    )
}

fn spreading() -> Vec<Check> {
    // A 100 m room: the direct path alone (order 0), free of the walls.
    let world = World::shoebox([100.0, 100.0, 100.0], shoebox_material());
    let medium = Medium { air_absorption: false, ..Medium::default() };
    let c = medium.speed_of_sound_m_s();
    let tracer = image_source_tracer(0);
    let mut worst_db: f64 = 0.0;
    let mut worst_delay: f64 = 0.0;
    for d in [0.5, 1.0, 2.0, 4.0, 8.0, 16.0] {
        let paths = trace(&world, &tracer, [40.0, 50.0, 50.0], [40.0 + d, 50.0, 50.0], c);
        let Some(p) = paths.paths.first() else { return vec![Check::new("free field: direct path", "1 path", "none", "-", false)] };
        worst_db = worst_db.max((db(path_transfer(p, &world, &medium, WaveKind::Acoustic, 40e3).norm()) - db(1.0 / d)).abs());
        worst_delay = worst_delay.max((p.delay_s - d / c).abs() * SONAR_FS_HZ);
    }
    vec![
        Check::new("free field 0.5–16 m: amplitude 1/d (spherical spreading)", "1/d", format!("{worst_db:.1e} dB off"), "≤ 1e-9 dB", worst_db <= 1e-9),
        Check::new("free field 0.5–16 m: delay d/c", "d/c", format!("{worst_delay:.1e} samples off"), "≤ 1e-6 sample", worst_delay <= 1e-6),
    ]
}

fn air_absorption() -> Vec<Check> {
    // ISO 9613-1 (1993), 20 °C, 50 % relative humidity, 101.325 kPa: pure-tone attenuation, dB/m.
    let air = Medium::default();
    [(20e3, 0.52), (40e3, 1.32), (100e3, 3.28), (150e3, 5.39)]
        .into_iter()
        .map(|(f, reference)| {
            let ours = air.absorption_db_per_m(f);
            Check::new(
                format!("ISO 9613-1 air absorption at {:.0} kHz (20 °C, 50 % RH)", f / 1e3),
                format!("{reference:.2} dB/m"),
                format!("{ours:.3} dB/m"),
                "≤ 2 % (table rounding)",
                (ours - reference).abs() <= 0.02 * reference,
            )
        })
        .collect()
}

/// Metal plate and sphere echoes against the radar equation |H|² = σ / (4π R⁴).
fn radar_targets() -> Vec<Check> {
    let metal = Material {
        name: "steel".into(),
        acoustic: AcousticProperties { band_centres_hz: vec![40e3], absorption: vec![0.02], scattering: vec![0.0] },
        radio: RadioProperties { relative_permittivity: 1.0, conductivity_s_per_m: 1e7, roughness_m: 0.0 },
    };
    let f = 7.3e9;
    let lambda = SPEED_OF_LIGHT_M_S / f;
    let medium = Medium::default();
    let tracer = PathTracer::new(PathTracerConfig {
        max_order: 1,
        diffuse: DiffuseConfig { enabled: false, ..DiffuseConfig::default() },
        ..PathTracerConfig::default()
    })
    .expect("a valid tracer config");
    let mut checks = Vec::new();
    // A 0.3 m square plate, 2 mm thick, facing the radar (far field beyond 2D²/λ = 4.4 m).
    let side = 0.3;
    let plate = echoslam_worlds::World::from_parts(
        "plate",
        plate_mesh(side),
        vec![0; 12],
        vec![metal.clone()],
    );
    let sigma = 4.0 * PI * side.powi(4) / (lambda * lambda);
    let mut worst: f64 = 0.0;
    for range in [6.0, 9.0, 12.0] {
        let pose = [-range, 0.0, 0.0];
        let paths = trace(&plate, &tracer, pose, pose, SPEED_OF_LIGHT_M_S);
        let h = paths.paths.first().map_or(0.0, |p| path_transfer(p, &plate, &medium, WaveKind::Radio, f).norm());
        worst = worst.max((db(h) - db((sigma / (4.0 * PI)).sqrt() / (range * range))).abs());
    }
    checks.push(Check::new(
        "radar equation, 0.3 m metal plate at 6–12 m, 7.3 GHz: σ = 4πA²/λ²",
        format!("{:.1} dBsm", 10.0 * sigma.log10()),
        format!("{worst:.2} dB off"),
        "≤ 0.5 dB",
        worst <= 0.5,
    ));
    // A metal sphere of radius 0.2 m (tessellated, reflected analytically): σ = πa², specular point at
    // R − a.
    let a = 0.2;
    let (vertices, indices) = sphere_mesh(a);
    let n = indices.len();
    let sphere = World::from_parts(
        "sphere",
        parry3d::shape::TriMesh::new(vertices, indices).expect("a sphere mesh"),
        vec![0; n],
        vec![metal],
    );
    let sigma = PI * a * a;
    let (mut worst_db, mut worst_m): (f64, f64) = (0.0, 0.0);
    for range in [3.0, 6.0, 12.0] {
        let pose = [-range, 0.0, 0.0];
        let paths = trace(&sphere, &tracer, pose, pose, SPEED_OF_LIGHT_M_S);
        let Some(p) = paths.paths.first() else {
            worst_db = f64::INFINITY;
            continue;
        };
        let h = path_transfer(p, &sphere, &medium, WaveKind::Radio, f).norm();
        // Geometric optics of a spherical wave: |H| = a / (2 d R), d = R − a from the surface, which tends
        // to the far-field radar equation √(σ/4π)/R² with σ = πa².
        let d = range - a;
        worst_db = worst_db.max((db(h) - db(a / (2.0 * d * range))).abs());
        worst_m = worst_m.max((p.length_m - 2.0 * (range - a)).abs());
    }
    checks.push(Check::new(
        "metal sphere a = 0.2 m at 3–12 m: |H| = a/(2(R − a)R), σ → πa² far away",
        format!("σ = {:.1} dBsm", 10.0 * sigma.log10()),
        format!("{worst_db:.1e} dB off"),
        "≤ 0.01 dB",
        worst_db <= 0.01,
    ));
    checks.push(Check::new(
        "metal sphere: path length 2(R − a)",
        "exact",
        format!("{worst_m:.1e} m off"),
        "≤ 1e-6 m",
        worst_m <= 1e-6,
    ));
    checks
}

/// A UV sphere at the origin, 48 × 24 facets, outward triangles.
fn sphere_mesh(radius: f64) -> (Vec<parry3d::math::Vector>, Vec<[u32; 3]>) {
    let (n_lon, n_lat) = (48u32, 24u32);
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let point = |i: u32, j: u32| {
        let theta = PI * j as f64 / n_lat as f64;
        let phi = 2.0 * PI * i as f64 / n_lon as f64;
        let p = [radius * theta.sin() * phi.cos(), radius * theta.sin() * phi.sin(), radius * theta.cos()];
        parry3d::math::Vector::new(p[0] as f32, p[1] as f32, p[2] as f32)
    };
    for j in 0..n_lat {
        for i in 0..n_lon {
            let base = vertices.len() as u32;
            vertices.extend([point(i, j), point(i, j + 1), point(i + 1, j + 1), point(i + 1, j)]);
            let (ia, ib, ic, id) = (base, base + 1, base + 2, base + 3);
            if j > 0 {
                indices.push([ia, ib, id]);
            }
            if j + 1 < n_lat {
                indices.push([ib, ic, id]);
            }
        }
    }
    (vertices, indices)
}

/// A square plate x ∈ [0, 0.002], y, z ∈ [−side/2, side/2] as 12 outward triangles.
fn plate_mesh(side: f64) -> parry3d::shape::TriMesh {
    let (h, t) = (side as f32 / 2.0, 0.002f32);
    let v = |x: f32, y: f32, z: f32| parry3d::math::Vector::new(x, y, z);
    let vertices = vec![
        v(0.0, -h, -h), v(0.0, h, -h), v(0.0, h, h), v(0.0, -h, h),
        v(t, -h, -h), v(t, h, -h), v(t, h, h), v(t, -h, h),
    ];
    let quads = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [3, 7, 6, 2], [0, 4, 7, 3], [1, 2, 6, 5]];
    let indices = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
    parry3d::shape::TriMesh::new(vertices, indices).expect("a plate mesh")
}

/// J1 by its integral (1/π)∫₀^π cos(τ − x sin τ) dτ, Simpson's rule: independent of the series in the
/// pattern module.
fn bessel_j1_integral(x: f64) -> f64 {
    let n = 2000;
    let h = PI / n as f64;
    let f = |t: f64| (t - x * t.sin()).cos();
    let sum: f64 = (0..=n).map(|i| f(i as f64 * h) * if i == 0 || i == n { 1.0 } else if i % 2 == 1 { 4.0 } else { 2.0 }).sum();
    sum * h / 3.0 / PI
}

fn patterns() -> Vec<Check> {
    let mut checks = Vec::new();
    let c = Medium::default().speed_of_sound_m_s();
    let (a, f) = (0.0095, 50e3);
    let piston = Pattern::new(&PatternConfig::Piston { radius_m: a }, c, "piston").expect("a valid piston");
    let ka = 2.0 * PI * f * a / c;
    let on_axis = piston.gain([1.0, 0.0, 0.0], f).norm();
    let mut worst: f64 = 0.0;
    for theta_deg in [5.0f64, 10.0, 20.0, 30.0] {
        let t = theta_deg.to_radians();
        let x = ka * t.sin();
        let reference = (2.0 * bessel_j1_integral(x) / x).abs();
        let ours = piston.gain([t.cos(), t.sin(), 0.0], f).norm() / on_axis;
        worst = worst.max((ours - reference).abs());
    }
    checks.push(Check::new(
        format!("baffled piston a = 9.5 mm at 50 kHz (ka = {ka:.2}): 2J1(ka sinθ)/(ka sinθ), θ = 5–30°"),
        "J1 by its integral",
        format!("{worst:.1e} off"),
        "≤ 1e-6 (amplitude re axis)",
        worst <= 1e-6,
    ));
    // Directivity of a baffled piston: D = (ka)² / (1 − J1(2ka)/ka).
    let directivity = ka * ka / (1.0 - bessel_j1_integral(2.0 * ka) / ka);
    let ours = on_axis * on_axis;
    checks.push(Check::new(
        "baffled piston: on-axis power gain D = (ka)²/(1 − J1(2ka)/ka)",
        format!("{:.3} dBi", 10.0 * directivity.log10()),
        format!("{:.3} dBi", 10.0 * ours.log10()),
        "≤ 0.01 dB",
        (10.0 * (ours / directivity).log10()).abs() <= 0.01,
    ));
    let beam = Pattern::new(
        &PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: 6.0 },
        SPEED_OF_LIGHT_M_S,
        "beam",
    )
    .expect("a valid beam");
    let peak = beam.gain_dbi([1.0, 0.0, 0.0], 7.3e9);
    let (az, el) = (32.5f64.to_radians(), 42.5f64.to_radians());
    let az_drop = peak - beam.gain_dbi([az.cos(), az.sin(), 0.0], 7.3e9);
    let el_drop = peak - beam.gain_dbi([el.cos(), 0.0, el.sin()], 7.3e9);
    checks.push(Check::new(
        "sinuous beam 65° × 85°: drop at half the beamwidth (azimuth, elevation)",
        "3.010 / 3.010 dB",
        format!("{az_drop:.3} / {el_drop:.3} dB"),
        "≤ 0.01 dB",
        (az_drop - 3.0103).abs() <= 0.01 && (el_drop - 3.0103).abs() <= 0.01,
    ));
    let mean = beam.sphere_mean_power(7.3e9, 360);
    let directivity_dbi = peak - 10.0 * mean.log10();
    checks.push(Check::new(
        "sinuous beam: peak over sphere-mean power (directivity)",
        "6.00 dBi",
        format!("{directivity_dbi:.3} dBi"),
        "≤ 0.05 dB",
        (directivity_dbi - 6.0).abs() <= 0.05,
    ));
    checks
}

fn fresnel() -> Vec<Check> {
    let eps = Complex64::new(4.0, 0.0);
    let (te, tm) = fresnel_reflection(eps, 0.0);
    let normal = (1.0 - 2.0) / (1.0 + 2.0);
    let brewster = (eps.re.sqrt()).atan();
    let (_, tm_brewster) = fresnel_reflection(eps, brewster);
    let (te_45, _) = fresnel_reflection(eps, 45f64.to_radians());
    let c45 = 45f64.to_radians().cos();
    let te_45_reference = (c45 - (4.0 - 0.5f64).sqrt()) / (c45 + (4.0 - 0.5f64).sqrt());
    vec![
        Check::new(
            "Fresnel, ε = 4 at normal incidence: r = (1 − √ε)/(1 + √ε) (TE, TM)",
            format!("{normal:.6}"),
            format!("{:.6} / {:.6}", te.re, tm.re),
            "≤ 1e-12",
            (te.re - normal).abs() <= 1e-12 && (tm.re - normal).abs() <= 1e-12 && te.im.abs() <= 1e-12,
        ),
        Check::new(
            format!("Fresnel, ε = 4 at Brewster's angle {:.2}°: magnitude of r_TM", brewster.to_degrees()),
            "0",
            format!("{:.1e}", tm_brewster.norm()),
            "≤ 1e-12",
            tm_brewster.norm() <= 1e-12,
        ),
        slab_transmission(),
        Check::new(
            "Fresnel, ε = 4 at 45°: r_TE = (cos θ − √(ε − sin²θ))/(cos θ + √(ε − sin²θ))",
            format!("{te_45_reference:.6}"),
            format!("{:.6}", te_45.re),
            "≤ 1e-12",
            (te_45.re - te_45_reference).abs() <= 1e-12,
        ),
    ]
}

/// A 10 cm lossy slab (ε' = 4, σ = 0.05 S/m) at normal incidence, 7.3 GHz: two crossings t·t' = 1 − r²
/// (Stokes) and the in-slab exp(−j k0 (n − 1) d), n = √ε, r = (1 − n)/(1 + n) (single pass: the model
/// neglects internal reflections).
fn slab_transmission() -> Check {
    let (f, d) = (7.3e9, 0.1);
    let radio = RadioProperties { relative_permittivity: 4.0, conductivity_s_per_m: 0.05, roughness_m: 0.0 };
    let eps = Complex64::new(4.0, -0.05 / (2.0 * PI * f * 8.8541878128e-12));
    let n = eps.sqrt();
    let n = if n.im > 0.0 { n.conj() } else { n };
    let r = (1.0 - n) / (1.0 + n);
    let k0 = 2.0 * PI * f / SPEED_OF_LIGHT_M_S;
    let reference = (1.0 - r * r) * (Complex64::new(0.0, -k0 * d) * (n - 1.0)).exp();
    let ours = echoslam_sensors::surface::radio_slab_transmission(&radio, f, 0.0, d, Polarization::Te);
    let error = (ours - reference).norm() / reference.norm();
    Check::new(
        "Fresnel transmission, 10 cm slab ε' = 4, σ = 0.05 S/m, 7.3 GHz: (1 − r²)·exp(−j k0 (n − 1) d)",
        format!("{:.4} dB, {:.2}°", db(reference.norm()), reference.arg().to_degrees()),
        format!("{:.4} dB, {:.2}°", db(ours.norm()), ours.arg().to_degrees()),
        "≤ 1e-9 relative",
        error <= 1e-9,
    )
}

/// The synthesis of paths at sub-sample delays against direct evaluation of the analytic waveform.
fn fractional_delay() -> Vec<Check> {
    let cases = [
        (
            "radar Gaussian pulse 7.3 GHz at 39 GS/s",
            WaveformConfig::GaussianPulse { centre_hz: 7.3e9, bandwidth_minus10db_hz: 3e9, peak_amplitude: 1.0 },
            RADAR_FS_HZ,
            1e-9,
            1200,
        ),
        (
            "sonar chirp 100→20 kHz at 500 kS/s",
            WaveformConfig::HyperbolicChirp { start_hz: 100e3, end_hz: 20e3, duration_s: 3e-3, window: Window::Hann, peak_amplitude: 1.0 },
            SONAR_FS_HZ,
            2e-3,
            6000,
        ),
    ];
    cases
        .into_iter()
        .map(|(name, waveform, fs, t0, n)| {
            let bands = 12;
            let synthesizer = match Synthesizer::new(
                &waveform.sample(fs),
                t0,
                n,
                &SynthesisConfig { bands, ..SynthesisConfig::default() },
                &|_| Complex64::new(1.0, 0.0),
                0.0,
                "validate",
            ) {
                Ok(s) => s,
                Err(e) => return Check::new(format!("fractional delay, {name}"), "-", format!("error: {e}"), "-", false),
            };
            let span = n as f64 / fs;
            let paths: Vec<(f64, f64)> =
                (0..7).map(|i| (t0 + span * (0.1 + 0.11 * i as f64) + 0.37 / fs * i as f64, 1.0 / (1.0 + i as f64))).collect();
            let delays: Vec<f64> = paths.iter().map(|p| p.0).collect();
            let gains: Vec<Complex64> = paths.iter().flat_map(|p| std::iter::repeat_n(Complex64::new(p.1, 0.0), bands)).collect();
            let mut out = vec![0.0; n];
            synthesizer.synthesise(&mut synthesizer.scratch(), &delays, &gains, &mut out);
            let reference: Vec<f64> =
                (0..n).map(|i| paths.iter().map(|(tau, a)| a * waveform.value_at(t0 + i as f64 / fs - tau)).sum()).collect();
            let peak = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let error = out.iter().zip(&reference).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            let level = db(error / peak);
            Check::new(
                format!("fractional delay, {name}: 7 paths at sub-sample delays vs Σ a·s(t − τ)"),
                "exact",
                format!("{level:.1} dB re peak"),
                "≤ −50 dB",
                level <= -50.0,
            )
        })
        .collect()
}

fn butterworth() -> Vec<Check> {
    let config = FilterConfig::default();
    let filter = match Butterworth::new(&config, "validate") {
        Ok(f) => f,
        Err(e) => return vec![Check::new("Butterworth", "-", format!("error: {e}"), "-", false)],
    };
    let n = config.order as i32;
    let fc = config.cutoff_hz;
    let at = |f: f64| 10.0 * filter.analog_response(f).norm_sqr().log10();
    let reference_2fc = -10.0 * (1.0 + 4f64.powi(n)).log10();
    let digital = filter.digital(SONAR_FS_HZ, "validate").map(|d| 10.0 * d.response(fc).norm_sqr().log10());
    vec![
        Check::new(
            format!("Butterworth low-pass, order {n}, fc {:.0} kHz: |H|² at fc, 2fc = 1/(1 + (f/fc)^2n)", fc / 1e3),
            format!("-3.0103 / {reference_2fc:.4} dB"),
            format!("{:.4} / {:.4} dB", at(fc), at(2.0 * fc)),
            "≤ 1e-9 dB",
            (at(fc) + 10.0 * 2f64.log10()).abs() <= 1e-9 && (at(2.0 * fc) - reference_2fc).abs() <= 1e-9,
        ),
        match digital {
            Ok(level) => Check::new(
                "Butterworth, bilinear at 500 kS/s (prewarped): |H|² at fc",
                "-3.0103 dB",
                format!("{level:.4} dB"),
                "≤ 1e-6 dB",
                (level + 10.0 * 2f64.log10()).abs() <= 1e-6,
            ),
            Err(e) => Check::new("Butterworth, bilinear", "-", format!("error: {e}"), "-", false),
        },
    ]
}

/// The pyroomacoustics script: reads the cases as JSON on stdin, prints per case its image sources as
/// [distance, order, damping] lists (JSON on stdout).
pub const PYROOMACOUSTICS_SCRIPT: &str = r#"
import json, sys
import numpy as np
import pyroomacoustics as pra
spec = json.load(sys.stdin)
out = []
for case in spec["cases"]:
    room = pra.ShoeBox(spec["size_m"], fs=spec["fs_hz"], max_order=spec["max_order"],
                       materials=pra.Material(energy_absorption=spec["absorption"]),
                       air_absorption=False, ray_tracing=False)
    room.add_source(case["source_m"])
    mic = np.array(case["receiver_m"], dtype=float).reshape(3, 1)
    room.add_microphone(mic)
    room.image_source_model()
    src = room.sources[0]
    d = np.linalg.norm(src.images - mic, axis=0)
    out.append([[float(d[i]), int(src.orders[i]), float(src.damping[0, i])] for i in range(d.size)])
json.dump(out, sys.stdout)
"#;

/// The JSON the script reads.
pub fn pyroomacoustics_input() -> serde_json::Value {
    serde_json::json!({
        "size_m": SHOEBOX_M,
        "fs_hz": SONAR_FS_HZ,
        "max_order": SHOEBOX_ORDER,
        "absorption": SHOEBOX_ABSORPTION,
        "cases": SHOEBOX_CASES.iter().map(|c| serde_json::json!({"source_m": c.source_m, "receiver_m": c.receiver_m})).collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_closed_form_check_passes() {
        let checks = run_all(Err("not asked for in this test".into()));
        let failed: Vec<&Check> = checks.iter().filter(|c| c.pass == Some(false)).collect();
        assert!(failed.is_empty(), "failed: {failed:#?}");
        assert!(checks.iter().filter(|c| c.pass == Some(true)).count() >= 30, "{} checks", checks.len());
    }

    #[test]
    fn a_wrong_image_set_fails() {
        // One image left out, and one amplitude off by 0.1 dB: both must show.
        let full: Vec<(f64, i64, f64)> = allen_berkley(SHOEBOX_M, [1.3, 1.1, 1.2], [4.2, 2.7, 1.7], 2)
            .into_iter()
            .map(|(d, o)| (d, o, 1.0 / d))
            .collect();
        assert!(compare_paths(&full[1..], &full, 343.0, SONAR_FS_HZ).is_none());
        let mut off = full.clone();
        off[3].2 *= 10f64.powf(0.1 / 20.0);
        let (delay, amplitude) = compare_paths(&off, &full, 343.0, SONAR_FS_HZ).expect("pairs");
        assert_eq!(delay, 0.0);
        assert!((amplitude - 0.1).abs() < 1e-9);
    }
}
