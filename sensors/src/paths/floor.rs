//! The level below which a trace leaves paths out, and the bounds that show a path is below it.
//!
//! An echo engine knows its receiver noise and the band its echoes are made from; the tracer knows the
//! geometry. [`PathFloor`] carries the first to the second as an amplitude (re the free field at 1 m,
//! with the patterns' gains) and the patterns: a specular candidate whose upper bound stays below it is
//! dropped before its segments are cast, and any other path before it is kept. Every candidate is bounded
//! on its own, not through the shorter sequence it extends (a finite face's aperture can raise a field by
//! up to [`APERTURE_PEAK`]), so the order a path reaches is set by the noise, with `max_order` an upper
//! limit.
//!
//! The bound of a path's amplitude over the band is the product of:
//! - the emitter's gain towards the path's departure and the receiver's towards its arrival, each at its
//!   largest over the band centres;
//! - spherical spreading 1/L and air absorption at its least absorbing frequency, e^{−a·L};
//! - each specular reflection's largest magnitude over the band at the path's incidence
//!   ([`ReflectionPeaks`]: tabulated on [`ReflectionPeaks::COS_STEPS`] + 1 incidences, the larger of the
//!   two neighbouring entries taken, checked against direct evaluation in the tests);
//! - each finite-face aperture at its largest over the band from the Fresnel integrals' tail bound
//!   ([`PathFloor::aperture_peak`]), at most the longest chord of the Cornu spiral, [`APERTURE_PEAK`];
//! - each radio crossing's interface at its largest over the band at the path's incidence (tabulated as
//!   the reflections are) and its slab at the band's least attenuation; before the crossings are known,
//!   each one the path may make at the largest factor any interface gives;
//! - diffuse weights, scattering shares and divergence as the trace's amplitude check takes them.

use super::prepared::PreparedWorld;
use super::transfer::FresnelAperture;
use super::{InteractionKind, Path};
use crate::pattern::{BandPattern, PatternConfig};
use crate::medium::WaveKind;
use crate::medium::SPEED_OF_LIGHT_M_S;
use crate::surface::{acoustic_reflection, complex_permittivity, fresnel_reflection_cos, radio_crossing, select, slab_exponent_per_m, Polarization};
use echoslam_worlds::World;

/// Largest magnitude of a finite face's aperture factor F = Π_{u,v} [E(ν₂) − E(ν₁)] / (1 − j): the
/// longest chord of the Cornu spiral is 1.3421 × |1 − j| (scipy's Fresnel integrals on a 0.001 grid),
/// so |F| ≤ 1.3422².
pub const APERTURE_PEAK: f64 = 1.3422 * 1.3422;

/// What a trace may leave out: every path whose amplitude bound lies below `amplitude`.
#[derive(Clone, Debug, PartialEq)]
pub struct PathFloor {
    /// Amplitude re the free field at 1 m, with the patterns' gains, below which a path cannot matter.
    amplitude: f64,
    /// The emitter's and receivers' patterns over the band (their gains towards a path's departure and
    /// arrival, at their largest over the band, bound its pattern factor).
    patterns: FloorPatterns,
    /// The frequencies its echoes are made from, Hz (the engine's band centres): surfaces are bounded over these.
    frequencies_hz: Vec<f64>,
    /// Sound or radio: which surface model bounds the reflections.
    wave: WaveKind,
    /// Smallest air attenuation over `frequencies_hz`, Np/m (0 for radio).
    air_np_per_m: f64,
    /// The lowest and highest of `frequencies_hz`, Hz.
    band_ends_hz: (f64, f64),
}

impl PathFloor {
    /// A floor at `amplitude` (re the free field at 1 m, with the patterns' gains) for echoes made from
    /// `frequencies_hz` (not empty) by `wave`, through air that absorbs at least `air_np_per_m`.
    pub fn new(amplitude: f64, patterns: FloorPatterns, frequencies_hz: Vec<f64>, wave: WaveKind, air_np_per_m: f64) -> PathFloor {
        let lo = frequencies_hz.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = frequencies_hz.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        PathFloor { amplitude, patterns, frequencies_hz, wave, air_np_per_m, band_ends_hz: (lo, hi) }
    }

    /// The amplitude below which a path is left out.
    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// The frequencies it bounds surfaces over, Hz.
    pub fn frequencies_hz(&self) -> &[f64] {
        &self.frequencies_hz
    }

    /// Sound or radio.
    pub fn wave(&self) -> WaveKind {
        self.wave
    }

    /// The patterns' largest gains towards a path's departure and arrival.
    pub(crate) fn pattern_peak(&self, r: usize, departure_local: [f64; 3], arrival_local: [f64; 3]) -> f64 {
        self.patterns.peak(r, departure_local, arrival_local)
    }

    /// Whether a trace under this floor holds every path a trace under `other` would: it leaves out
    /// no more (a lower floor, over the same band and surfaces, with no more air absorption assumed).
    pub fn admits_all_of(&self, other: &PathFloor) -> bool {
        self.amplitude <= other.amplitude
            && self.patterns == other.patterns
            && self.frequencies_hz == other.frequencies_hz
            && self.wave == other.wave
            && self.air_np_per_m <= other.air_np_per_m
    }

    /// Spreading and air absorption of a path `length_m` long, at their largest over the band.
    pub(crate) fn spreading(&self, length_m: f64) -> f64 {
        (-self.air_np_per_m * length_m).exp() / length_m.max(1e-9)
    }

    /// The larger magnitude of a radio crossing of `material` at the band's two ends (where no table of
    /// the band's crossings is at hand).
    pub(crate) fn crossing_peak(&self, world: &World, material: u16, incidence_rad: f64, inside_m: f64) -> f64 {
        let Some(m) = world.materials.get(material as usize) else { return 0.0 };
        let (lo, hi) = self.band_ends_hz();
        [lo, hi]
            .iter()
            .map(|&f| radio_crossing(&m.radio, f, incidence_rad, inside_m, Polarization::Mean).norm())
            .fold(0.0, max_keeping_nan)
    }

    /// The largest magnitude of `aperture`'s factor over the band (wave speed `speed_m_s`): per dimension,
    /// |E(ν₂) − E(ν₁)| / √2 is at most the arc between them, |ν₂ − ν₁| (|E′| = 1), largest at the band's
    /// highest frequency, and at most what the Fresnel tails |E(±∞) − E(ν)| ≤ min(1/(π|ν|), 1/√2)
    /// (checked against scipy in the tests) allow, largest at its lowest; never above the spiral's
    /// longest chord, [`APERTURE_PEAK`] for both.
    pub(crate) fn aperture_peak(&self, aperture: &FresnelAperture, speed_m_s: f64) -> f64 {
        let (lo_hz, hi_hz) = self.band_ends_hz();
        let (low, high) = ((lo_hz.max(0.0) / speed_m_s).sqrt(), (hi_hz.max(0.0) / speed_m_s).sqrt());
        let tail = |nu: f64| (1.0 / (std::f64::consts::PI * nu.abs())).min(std::f64::consts::FRAC_1_SQRT_2);
        let one_d = |[a, b]: [f64; 2]| {
            let (x1, x2) = (a.min(b), a.max(b));
            let arc = (x2 - x1) * high;
            let (nu1, nu2) = (x1 * low, x2 * low);
            let tails = if nu1 < 0.0 && nu2 > 0.0 {
                std::f64::consts::SQRT_2 + tail(nu1) + tail(nu2)
            } else {
                tail(nu1) + tail(nu2)
            };
            (arc.min(tails) * std::f64::consts::FRAC_1_SQRT_2).min(APERTURE_PEAK.sqrt())
        };
        one_d(aperture.u_edges_sqrt_m) * one_d(aperture.v_edges_sqrt_m)
    }

    /// The largest diffuse share √(1 − ρ²) of a rough radio face over the band at |cos θ| = `cos_i`
    /// (ρ = e^{−g²/2}, g = 2kσ cos θ, grows with k: taken at the band's highest frequency).
    pub(crate) fn rough_diffuse_peak(&self, roughness_m: f64, cos_i: f64, speed_m_s: f64) -> f64 {
        let k = 2.0 * std::f64::consts::PI * self.band_ends_hz().1 / speed_m_s;
        let g = 2.0 * k * roughness_m.max(0.0) * cos_i;
        let rho = (-0.5 * g * g).exp();
        (1.0 - rho * rho).max(0.0).sqrt()
    }

    fn band_ends_hz(&self) -> (f64, f64) {
        self.band_ends_hz
    }
}

/// A sensor's emitter and receiver patterns at the band centres, for the floor's bound.
#[derive(Clone, Debug)]
pub struct FloorPatterns {
    emitter: BandPattern,
    receivers: Vec<BandPattern>,
    /// What they were made from (emitter first), which tells two sets apart.
    configs: Vec<PatternConfig>,
}

impl PartialEq for FloorPatterns {
    fn eq(&self, other: &Self) -> bool {
        self.configs == other.configs && self.emitter.frequencies_hz() == other.emitter.frequencies_hz()
    }
}

impl FloorPatterns {
    /// The patterns `emitter` and `receivers` at the band centres, made from `configs` (emitter first).
    pub fn new(emitter: BandPattern, receivers: Vec<BandPattern>, configs: Vec<PatternConfig>) -> FloorPatterns {
        FloorPatterns { emitter, receivers, configs }
    }

    /// The largest emitter gain towards `departure_local` times the largest gain of receiver `r` towards
    /// `arrival_local`, each over the band (0 for a receiver it lacks).
    pub(crate) fn peak(&self, r: usize, departure_local: [f64; 3], arrival_local: [f64; 3]) -> f64 {
        let Some(receiver) = self.receivers.get(r) else { return 0.0 };
        // A piston's back, a zero, needs no receiver.
        match self.emitter.peak_towards(departure_local) {
            0.0 => 0.0,
            e => e * receiver.peak_towards(arrival_local),
        }
    }
}

/// Per material, the largest specular reflection magnitude over a band, tabulated in |cos θ|.
pub(crate) struct ReflectionPeaks {
    /// The band they were made for, Hz.
    pub frequencies_hz: Vec<f64>,
    pub wave: WaveKind,
    /// [material][i]: at |cos θ| = i / COS_STEPS.
    table: Vec<[f64; ReflectionPeaks::COS_STEPS + 1]>,
    /// Radio: [material][i], the largest |√(1 − r²)| of one crossing's interface over the band at
    /// |cos θ| = i / COS_STEPS (above 1 for very lossy materials); empty for sound.
    interface: Vec<[f64; ReflectionPeaks::COS_STEPS + 1]>,
    /// Radio: per material, the least attenuation inside a slab over the band, Np/m (|e^{−j k0 (n − 1) d}|
    /// = e^{−k0 |Im n| d}).
    slab_np_per_m: Vec<f64>,
    /// The largest entry of `interface`, at least 1: what a candidate's crossings may add before they
    /// are known.
    crossing_gain: f64,
}

impl ReflectionPeaks {
    /// Incidence steps of the table (|cos θ| from 0 to 1).
    pub const COS_STEPS: usize = 256;

    /// The table of `world`'s materials over `floor`'s band.
    pub fn new(world: &World, floor: &PathFloor) -> ReflectionPeaks {
        let f_hz = &floor.frequencies_hz;
        let table = world
            .materials
            .iter()
            .map(|m| {
                let mut row = [0.0; Self::COS_STEPS + 1];
                match floor.wave {
                    // Sound: √((1 − α)(1 − s)) does not depend on the incidence.
                    WaveKind::Acoustic => {
                        let peak = f_hz.iter().map(|&f| acoustic_reflection(&m.acoustic, f).specular).fold(0.0, max_keeping_nan);
                        row.iter_mut().for_each(|r| *r = peak);
                    }
                    // Radio: the Fresnel coefficient (mean polarisation); roughness only takes away.
                    WaveKind::Radio => {
                        let eps: Vec<_> = f_hz.iter().map(|&f| complex_permittivity(&m.radio, f)).collect();
                        for (i, r) in row.iter_mut().enumerate() {
                            let cos_i = i as f64 / Self::COS_STEPS as f64;
                            *r = eps
                                .iter()
                                .map(|&e| {
                                    let (te, tm) = fresnel_reflection_cos(e, cos_i);
                                    select(te, tm, Polarization::Mean).norm()
                                })
                                .fold(0.0, max_keeping_nan);
                        }
                    }
                }
                row
            })
            .collect();
        let (interface, slab_np_per_m) = match floor.wave {
            WaveKind::Acoustic => (Vec::new(), Vec::new()),
            WaveKind::Radio => world
                .materials
                .iter()
                .map(|m| {
                    let eps: Vec<_> = f_hz.iter().map(|&f| complex_permittivity(&m.radio, f)).collect();
                    let mut row = [0.0; Self::COS_STEPS + 1];
                    for (i, r) in row.iter_mut().enumerate() {
                        let incidence = (i as f64 / Self::COS_STEPS as f64).acos();
                        *r = f_hz
                            .iter()
                            .map(|&f| radio_crossing(&m.radio, f, incidence, 0.0, Polarization::Mean).norm())
                            .fold(0.0, max_keeping_nan);
                    }
                    let slab = eps
                        .iter()
                        .zip(f_hz)
                        .map(|(&e, &f)| -slab_exponent_per_m(e, 2.0 * std::f64::consts::PI * f / SPEED_OF_LIGHT_M_S).re)
                        .fold(f64::INFINITY, f64::min);
                    (row, slab.max(0.0))
                })
                .unzip(),
        };
        let crossing_gain = interface.iter().flatten().copied().fold(1.0, max_keeping_nan);
        ReflectionPeaks { frequencies_hz: f_hz.clone(), wave: floor.wave, table, interface, slab_np_per_m, crossing_gain }
    }

    /// [`Self::crossing_gain`].
    pub fn crossing_gain(&self) -> f64 {
        self.crossing_gain
    }

    /// The largest magnitude of a radio crossing of `material` over the band at |cos θ| = `cos_i`, with
    /// `inside_m` of slab behind it (None for a material the table lacks).
    pub fn crossing(&self, material: u16, cos_i: f64, inside_m: f64) -> Option<f64> {
        let row = self.interface.get(material as usize)?;
        let interface = Self::lookup(row, cos_i);
        Some(if inside_m > 0.0 { interface * (-self.slab_np_per_m[material as usize] * inside_m).exp() } else { interface })
    }

    /// The larger of the two entries of `row` around |cos θ| = `cos_i`.
    fn lookup(row: &[f64; Self::COS_STEPS + 1], cos_i: f64) -> f64 {
        let x = cos_i.clamp(0.0, 1.0) * Self::COS_STEPS as f64;
        let i = (x.floor() as usize).min(Self::COS_STEPS - 1);
        max_keeping_nan(row[i], row[i + 1])
    }

    /// Whether the table was made for `floor`'s band and surfaces.
    pub fn serves(&self, floor: &PathFloor) -> bool {
        self.wave == floor.wave && self.frequencies_hz == floor.frequencies_hz
    }

    /// The largest specular reflection of `material` over the band near |cos θ| = `cos_i`: the larger of
    /// the two table entries around it (1 for a material the table lacks).
    pub fn at(&self, material: u16, cos_i: f64) -> f64 {
        self.table.get(material as usize).map_or(1.0, |row| Self::lookup(row, cos_i))
    }
}

/// The floor's bound of `path`'s amplitude over the band (see the module documentation), reflections
/// from `peaks` (by 1 without a table); what decides whether a trace keeps a path and whether an engine
/// renders one.
pub(crate) fn path_bound(floor: &PathFloor, path: &Path, world: &World, prepared: &PreparedWorld, peaks: Option<&ReflectionPeaks>, speed_m_s: f64) -> f64 {
    let reflection = |material: u16, cos_i: f64| peaks.map_or(1.0, |p| p.at(material, cos_i));
    let mut a = path.diffuse_weight
        * path.divergence
        * floor.spreading(path.length_m)
        * floor.pattern_peak(path.receiver, path.departure_local, path.arrival_local);
    for i in &path.interactions {
        let cos_i = i.incidence_rad.cos().abs();
        a *= match i.kind {
            InteractionKind::Specular => reflection(i.material, cos_i) * i.aperture.map_or(1.0, |ap| floor.aperture_peak(&ap, speed_m_s)),
            InteractionKind::Diffuse => match floor.wave {
                WaveKind::Acoustic => prepared.material_scatter_bound.get(i.material as usize).copied().unwrap_or(1.0),
                // The Fresnel coefficient times the rough share, each at its largest.
                WaveKind::Radio => {
                    let roughness = world.materials.get(i.material as usize).map_or(0.0, |m| m.radio.roughness_m);
                    reflection(i.material, cos_i) * floor.rough_diffuse_peak(roughness, cos_i, speed_m_s)
                }
            },
            InteractionKind::Transmission => peaks
                .and_then(|p| p.crossing(i.material, cos_i, i.inside_material_m))
                .unwrap_or_else(|| floor.crossing_peak(world, i.material, i.incidence_rad, i.inside_material_m)),
        };
    }
    a
}

/// The larger of two bounds, NaN when either is: a coefficient that overflows makes the bound NaN, which
/// keeps the path (its echo then reports the overflow) where `f64::max` would have dropped it.
pub(crate) fn max_keeping_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

impl PreparedWorld {
    /// The reflection table for `floor`, when this preparation holds one made for it.
    pub(crate) fn reflection_peaks_for(&self, floor: &PathFloor) -> Option<&ReflectionPeaks> {
        self.reflection_peaks.as_ref().filter(|p| p.serves(floor))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paths::fresnel_e;
    use crate::pattern::Pattern;
    use crate::surface::radio_reflection;
    use rustfft::num_complex::Complex64;

    /// A floor over `f_hz` with isotropic patterns (one receiver).
    fn floor(wave: WaveKind, f_hz: &[f64]) -> PathFloor {
        let iso = Pattern::isotropic().at_frequencies(f_hz);
        let patterns = FloorPatterns::new(iso.clone(), vec![iso], vec![PatternConfig::Isotropic; 2]);
        PathFloor::new(1e-6, patterns, f_hz.to_vec(), wave, 0.0)
    }

    /// Deterministic values in [0, 1) (a Weyl sequence).
    fn weyl(n: usize, a: f64) -> impl Iterator<Item = f64> {
        (0..n).map(move |i| (0.5 + a * i as f64).fract())
    }

    #[test]
    fn reflection_table_bounds_every_material_at_every_incidence() {
        let world = World::bundled("office").expect("office");
        let radar: Vec<f64> = (0..30).map(|i| 5.5e9 + 1e8 * i as f64).collect();
        let sonar: Vec<f64> = (0..32).map(|i| 6e3 + 3.56e3 * i as f64).collect();
        for (wave, f_hz) in [(WaveKind::Radio, radar), (WaveKind::Acoustic, sonar)] {
            let fl = floor(wave, &f_hz);
            let peaks = ReflectionPeaks::new(&world, &fl);
            assert!(peaks.serves(&fl) && !peaks.serves(&floor(wave, &f_hz[1..])));
            for (m, material) in world.materials.iter().enumerate() {
                for cos_i in weyl(4000, 0.618_033_988_749_895).chain([0.0, 1.0]) {
                    for &f in &f_hz {
                        let actual = match wave {
                            WaveKind::Radio => radio_reflection(&material.radio, f, cos_i.acos(), Polarization::Mean).norm(),
                            WaveKind::Acoustic => acoustic_reflection(&material.acoustic, f).specular,
                        };
                        let bound = peaks.at(m as u16, cos_i);
                        assert!(actual <= bound * (1.0 + 1e-12), "{} {wave:?} at cos {cos_i}, {f} Hz: {actual} > {bound}", material.name);
                        if wave == WaveKind::Radio {
                            // Crossings with 0–30 cm of slab behind them.
                            let inside = 0.3 * (cos_i * 7.31).fract();
                            let crossing = radio_crossing(&material.radio, f, cos_i.acos(), inside, Polarization::Mean).norm();
                            let bound = peaks.crossing(m as u16, cos_i, inside).expect("every material");
                            assert!(crossing <= bound * (1.0 + 1e-12), "{} at cos {cos_i}, {inside} m: crossing {crossing} > {bound}", material.name);
                            assert!(bound <= peaks.crossing_gain(), "{}: {bound}", material.name);
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn fresnel_tails_are_within_their_bound() {
        // |E(∞) − E(ν)| ≤ min(1/(πν), 1/√2) with E(∞) = (1 − j)/2.
        let end = Complex64::new(0.5, -0.5);
        for i in 1..=20_000 {
            let nu = i as f64 * 2.5e-3;
            let tail = (end - fresnel_e(nu)).norm();
            let bound = (1.0 / (std::f64::consts::PI * nu)).min(std::f64::consts::FRAC_1_SQRT_2);
            assert!(tail <= bound * (1.0 + 1e-9), "ν = {nu}: tail {tail} > {bound}");
        }
    }

    #[test]
    fn aperture_peak_bounds_the_factor_over_the_band() {
        let f_hz: Vec<f64> = (0..10).map(|i| 6e9 + 2e8 * i as f64).collect();
        let fl = floor(WaveKind::Radio, &f_hz);
        let c = crate::medium::SPEED_OF_LIGHT_M_S;
        let (mut loose, mut checked) = (0.0f64, 0);
        let draws: Vec<f64> = weyl(4 * 3000, 0.754_877_666_246_692_7).collect();
        for e in draws.chunks(4) {
            // Edges from −2 to 4 √m (face edges across and beside the specular point, small and large).
            let edge = |x: f64| 6.0 * x - 2.0;
            let aperture = FresnelAperture {
                u_edges_sqrt_m: [edge(e[0]).min(edge(e[1])), edge(e[0]).max(edge(e[1]))],
                v_edges_sqrt_m: [edge(e[2]).min(edge(e[3])), edge(e[2]).max(edge(e[3]))],
            };
            let bound = fl.aperture_peak(&aperture, c);
            assert!(bound <= APERTURE_PEAK * (1.0 + 1e-12));
            for &f in &f_hz {
                let actual = aperture.factor(f, c).norm();
                assert!(actual <= bound * (1.0 + 1e-9), "{aperture:?} at {f} Hz: {actual} > {bound}");
                loose = loose.max(bound / actual.max(1e-300));
                checked += 1;
            }
        }
        assert!(checked == 30_000 && loose > 1.0);
    }

    #[test]
    fn a_floor_admits_another_only_when_it_leaves_out_no_more() {
        let f_hz = [7e9, 7.5e9];
        let a = floor(WaveKind::Radio, &f_hz);
        let higher = PathFloor { amplitude: 2e-6, ..a.clone() };
        assert!(a.admits_all_of(&a) && a.admits_all_of(&higher) && !higher.admits_all_of(&a));
        let other_band = floor(WaveKind::Radio, &[7e9, 8e9]);
        assert!(!a.admits_all_of(&other_band));
        let beam = PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: 6.0 };
        let other_patterns = PathFloor {
            patterns: FloorPatterns::new(
                Pattern::new(&beam, 3e8, "p").unwrap().at_frequencies(&f_hz),
                vec![Pattern::isotropic().at_frequencies(&f_hz)],
                vec![beam, PatternConfig::Isotropic],
            ),
            ..a.clone()
        };
        assert!(!a.admits_all_of(&other_patterns) && !other_patterns.admits_all_of(&a));
        let more_air = PathFloor { air_np_per_m: 0.1, ..a.clone() };
        assert!(a.admits_all_of(&more_air) && !more_air.admits_all_of(&a));
    }
}
