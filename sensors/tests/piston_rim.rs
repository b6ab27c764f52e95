//! The piston's off-axis echo against its closed form: the impulse response of a baffled piston of
//! radius a at angle θ is the half-ellipse h(t) = (2/(πT))·√(1 − (t/T)²), |t| < T = a·sinθ/c, whose
//! spectrum is 2·J1(x)/x, x = 2πfT. Synthesised as its two rim arrivals (∓T, gains A(x) and conj A(x)) the
//! echo must match the transmitted pulse convolved with h(t), evaluated by quadrature, at every angle;
//! one arrival with the jinc interpolated between band centres must not.

use echoslam_sensors::pattern::jinc;
use echoslam_sensors::pattern::piston_rim::rim_amplitude;
use echoslam_sensors::synthesis::{SynthesisConfig, Synthesizer};
use echoslam_sensors::waveform::{WaveformConfig, Window};
use rustfft::num_complex::Complex64;
use std::f64::consts::PI;

const FS: f64 = 500e3;
const C: f64 = 343.0;
const RADIUS: f64 = 0.019;

fn chirp() -> WaveformConfig {
    WaveformConfig::HyperbolicChirp { start_hz: 100e3, end_hz: 20e3, duration_s: 3e-3, window: Window::Hann, peak_amplitude: 1.0 }
}

/// (x ∗ h)(t − τ) by Gauss–Chebyshev quadrature of the second kind (exact weight √(1 − u²)).
fn half_ellipse_echo(w: &WaveformConfig, t: f64, tau: f64, half_width: f64) -> f64 {
    let n = 400;
    let mut sum = 0.0;
    for i in 1..=n {
        let angle = i as f64 * PI / (n + 1) as f64;
        let u = angle.cos();
        let weight = PI / (n + 1) as f64 * angle.sin().powi(2);
        sum += weight * w.value_at(t - tau - u * half_width);
    }
    // h(t) dt = (2/(πT)) √(1 − u²) T du.
    sum * 2.0 / PI
}

/// Error energy of the synthesised echo re the closed form's, rim arrivals and one arrival.
fn errors(theta_deg: f64, bands: usize) -> (f64, f64) {
    let w = chirp();
    let (t0, n) = (2e-3, 5000);
    let config = SynthesisConfig { bands, spectrum_floor_db: -60.0, kernel_taps: 16, ..SynthesisConfig::default() };
    let synth = Synthesizer::new(&w.sample(FS), t0, n, &config, &|_| Complex64::new(1.0, 0.0), 0.0, "t").unwrap();
    let half_width = RADIUS * theta_deg.to_radians().sin() / C;
    let tau = 4.1e-3 + 0.37 / FS;
    let x: Vec<f64> = synth.band_centres_hz().iter().map(|f| 2.0 * PI * f * half_width).collect();
    let early: Vec<Complex64> = x.iter().map(|&x| rim_amplitude(x)).collect();
    let late: Vec<Complex64> = early.iter().map(|a| a.conj()).collect();
    let mut rims = vec![0.0; n];
    synth.synthesise(&mut synth.scratch(), &[tau - half_width, tau + half_width], &[early, late].concat(), &mut rims);
    let lumped_gains: Vec<Complex64> = x.iter().map(|&x| Complex64::new(jinc(x), 0.0)).collect();
    let mut lumped = vec![0.0; n];
    synth.synthesise(&mut synth.scratch(), &[tau], &lumped_gains, &mut lumped);
    let reference: Vec<f64> = (0..n).map(|i| half_ellipse_echo(&w, t0 + i as f64 / FS, tau, half_width)).collect();
    let energy: f64 = reference.iter().map(|v| v * v).sum();
    let err = |y: &[f64]| y.iter().zip(&reference).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / energy;
    (err(&rims), err(&lumped))
}

#[test]
fn rim_arrivals_match_the_half_ellipse_at_every_angle() {
    for theta in [20.0, 45.0, 70.0, 90.0] {
        let (rims, lumped) = errors(theta, 16);
        let db = |e: f64| 10.0 * e.log10();
        // 16 bands, the −60 dB spectrum floor and the kernel bound the match near −55 dB (−54 to −56).
        assert!(db(rims) < -50.0, "θ {theta}°: rim arrivals {:.1} dB", db(rims));
        assert!(theta < 45.0 || db(lumped) > db(rims) + 10.0, "θ {theta}°: one arrival {:.1} dB, rims {:.1} dB", db(lumped), db(rims));
    }
}
