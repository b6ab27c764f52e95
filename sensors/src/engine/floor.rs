//! The path floor of an engine: the level below which a path's echo cannot reach the receiver noise
//! (`paths.noise_floor_db`), from the patterns, band factors and pulse powers.

use super::*;

/// Largest factor by which Keys' cubic interpolation between band centres (Σ|w| of its four weights,
/// boundary bands included) can raise a path's response above its largest band-centre value.
const INTERPOLATION_PEAK: f64 = 1.25;

/// The floor below which a path's echo cannot matter (`paths.noise_floor_db` below the receiver noise
/// power, in every pulse), as an amplitude re the free field at 1 m with the patterns' gains: the echo's
/// mean power over the received pulse is at most (patterns' gains × band factor × transfer bound ×
/// [`INTERPOLATION_PEAK`])² × the pulse power, each factor at its largest over the band. None without
/// noise or with the floor at −∞.
pub(super) fn path_floor(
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
