use super::*;

fn dir_az_el(az_deg: f64, el_deg: f64) -> [f64; 3] {
    let (a, e) = (az_deg.to_radians(), el_deg.to_radians());
    [e.cos() * a.cos(), e.cos() * a.sin(), e.sin()]
}

fn db(x: f64) -> f64 {
    10.0 * x.log10()
}

#[test]
fn bessel_j1_matches_tabulated_values() {
    // A&S table 9.1 / standard values.
    for (x, j) in [
        (0.5, 0.242_268_457_674_873_9),
        (1.0, 0.440_050_585_744_933_5),
        (3.831_705_970_207_512, 0.0),
        (5.0, -0.327_579_137_591_465_2),
        (10.0, 0.043_472_746_168_861_44),
        (15.0, 0.205_104_038_613_522_8),
        (30.0, -0.118_751_062_951_453_7),
    ] {
        assert!((bessel_j1(x) - j).abs() < 1e-9, "J1({x}) = {} expected {j}", bessel_j1(x));
    }
    // Continuity across the series/asymptotic switch.
    assert!((bessel_j1(12.0 - 1e-9) - bessel_j1(12.0 + 1e-9)).abs() < 1e-9);
}

#[test]
fn piston_minus_3db_width_matches_jinc() {
    // 2·J1(x)/x = 1/√2 at x = 1.616340; θ_3dB = asin(1.61634 / ka).
    let c = 343.2;
    let a = 0.019;
    let f = 50e3;
    let p = Pattern::new(&PatternConfig::Piston { radius_m: a }, c, "p").unwrap();
    let ka = 2.0 * std::f64::consts::PI * f * a / c;
    let expected_deg = (1.616_340 / ka).asin().to_degrees();
    let on_axis = p.gain([1.0, 0.0, 0.0], f).norm_sqr();
    // Bisect the half-power angle in the azimuth plane.
    let (mut lo, mut hi) = (0.0, 40.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if p.gain(dir_az_el(mid, 0.0), f).norm_sqr() > 0.5 * on_axis {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    assert!((lo - expected_deg).abs() < 0.01, "half-power angle {lo}° vs {expected_deg}°");
    // Rotational symmetry: same in elevation.
    let g_el = p.gain(dir_az_el(0.0, expected_deg), f).norm_sqr() / on_axis;
    assert!((db(g_el) + 3.0103).abs() < 0.01, "elevation −3 dB {:.4}", db(g_el));
    // Nothing behind the baffle.
    assert_eq!(p.gain([-1.0, 0.0, 0.0], f).norm(), 0.0);
}

#[test]
fn patterns_integrate_to_their_directivity() {
    let c = 343.2;
    let cases: Vec<(PatternConfig, f64)> = vec![
        (PatternConfig::Isotropic, 50e3),
        (PatternConfig::Piston { radius_m: 0.019 }, 20e3),
        (PatternConfig::Piston { radius_m: 0.019 }, 60e3),
        (PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: 6.0 }, 7e9),
        (PatternConfig::Doughnut { elevation_exponent: 2.0 }, 4.3e9),
        (
            PatternConfig::FrequencyScanning {
                centre_hz: 7.3e9,
                scan_rate_deg_per_ghz: 20.0,
                azimuth_beamwidth_deg: 20.0,
                elevation_beamwidth_deg: 60.0,
                gain_dbi: 12.0,
            },
            8.0e9,
        ),
    ];
    for (cfg, f) in cases {
        let p = Pattern::new(&cfg, c, "p").unwrap();
        // Fine grid for the narrow piston lobe (ka ≈ 21 at 60 kHz).
        let mean = p.sphere_mean_power(f, 720);
        assert!(db(mean).abs() < 0.2, "{}: sphere mean {:.3} dB (must be 0 ± 0.2 dB)", cfg.kind_name(), db(mean));
    }
    // Closed forms of the peak: dipole 1.5 (1.76 dBi), beam as configured.
    let dip = Pattern::new(&PatternConfig::Doughnut { elevation_exponent: 2.0 }, c, "p").unwrap();
    assert!((dip.gain_dbi([0.0, 1.0, 0.0], 1e9) - 1.7609).abs() < 0.01);
    let beam = Pattern::new(
        &PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: 6.0 },
        c,
        "p",
    )
    .unwrap();
    assert!((beam.gain_dbi([1.0, 0.0, 0.0], 7e9) - 6.0).abs() < 1e-9);
    let piston = Pattern::new(&PatternConfig::Piston { radius_m: 0.019 }, c, "p").unwrap();
    let ka = 2.0 * std::f64::consts::PI * 60e3 * 0.019 / c;
    assert!((piston.gain([1.0, 0.0, 0.0], 60e3).norm_sqr() - piston_directivity(ka)).abs() < 1e-9);
}

#[test]
fn beam_minus_3db_widths_as_configured() {
    let beam = Pattern::new(
        &PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: 6.0 },
        3e8,
        "p",
    )
    .unwrap();
    let peak = beam.gain([1.0, 0.0, 0.0], 7e9).norm_sqr();
    for (d, name) in [(dir_az_el(32.5, 0.0), "az +"), (dir_az_el(-32.5, 0.0), "az −"), (dir_az_el(0.0, 42.5), "el +"), (dir_az_el(0.0, -42.5), "el −")] {
        let rel = db(beam.gain(d, 7e9).norm_sqr() / peak);
        assert!((rel + 3.0103).abs() < 1e-6, "{name}: {rel} dB at the half width");
    }
    // Narrower inside, weaker outside.
    assert!(db(beam.gain(dir_az_el(30.0, 0.0), 7e9).norm_sqr() / peak) > -3.0);
    assert!(db(beam.gain(dir_az_el(35.0, 0.0), 7e9).norm_sqr() / peak) < -3.02);
}

#[test]
fn frequency_scanning_peak_moves_as_configured() {
    let rate = 15.0;
    let p = Pattern::new(
        &PatternConfig::FrequencyScanning {
            centre_hz: 7.0e9,
            scan_rate_deg_per_ghz: rate,
            azimuth_beamwidth_deg: 20.0,
            elevation_beamwidth_deg: 60.0,
            gain_dbi: 12.0,
        },
        3e8,
        "p",
    )
    .unwrap();
    for f in [6.0e9, 6.5e9, 7.0e9, 7.8e9, 8.5e9] {
        let expected = rate * (f - 7.0e9) / 1e9;
        let best = (-900..=900)
            .map(|i| i as f64 * 0.1)
            .max_by(|a, b| p.gain(dir_az_el(*a, 0.0), f).norm().total_cmp(&p.gain(dir_az_el(*b, 0.0), f).norm()))
            .unwrap();
        assert!((best - expected).abs() <= 1.0, "f = {f}: peak at {best}°, expected {expected}°");
    }
}

#[test]
fn unreachable_beam_gain_is_an_error() {
    let cfg = PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: 15.0 };
    let err = cfg.validate("sensors.radar.emitter.pattern").unwrap_err();
    assert!(err.to_string().contains("sensors.radar.emitter.pattern.gain_dbi"), "{err}");
    let cfg = PatternConfig::Piston { radius_m: f64::NAN };
    assert!(cfg.validate("x").unwrap_err().to_string().starts_with("x.radius_m"));
}

#[test]
fn band_patterns_match_direct_evaluation() {
    let freqs: Vec<f64> = (0..16).map(|i| 15e3 + 6e3 * i as f64).collect();
    let configs = vec![
        PatternConfig::Isotropic,
        PatternConfig::Piston { radius_m: 0.019 },
        PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: 6.0 },
        PatternConfig::Doughnut { elevation_exponent: 2.0 },
        PatternConfig::FrequencyScanning {
            centre_hz: 60e3,
            scan_rate_deg_per_ghz: 1e5,
            azimuth_beamwidth_deg: 20.0,
            elevation_beamwidth_deg: 60.0,
            gain_dbi: 12.0,
        },
        PatternConfig::Pinna(crate::pinna::PinnaConfig::default()),
    ];
    for cfg in configs {
        let p = Pattern::new(&cfg, 343.2, "p").unwrap();
        let band = p.at_frequencies(&freqs);
        let mut out = vec![Complex64::new(0.0, 0.0); freqs.len()];
        for (az, el) in [(0.0, 0.0), (3.0, 1.0), (-20.0, 10.0), (45.0, -30.0), (170.0, 5.0)] {
            let d = dir_az_el(az, el);
            band.gains(d, &mut out);
            for (f, g) in freqs.iter().zip(&out) {
                let direct = p.gain(d, *f);
                assert!((g - direct).norm() < 1e-5 * direct.norm().max(1.0), "{} at ({az}, {el}), {f} Hz: {g} vs {direct}", cfg.kind_name());
            }
        }
    }
}

/// Arrivals sum to the gain at every band centre; an off-axis piston splits into its rim arrivals
/// at ∓a·sinθ/c, with a centre arrival only where ka·sinθ < 2.
#[test]
fn pattern_arrivals_sum_to_the_gains() {
    let c = 343.2;
    use std::f64::consts::PI;
    for freqs in [(0..16).map(|i| 15e3 + 6e3 * i as f64).collect::<Vec<f64>>(), (0..16).map(|i| 1e3 + 7e3 * i as f64).collect::<Vec<f64>>()] {
        for cfg in [PatternConfig::Piston { radius_m: 0.019 }, PatternConfig::Pinna(crate::pinna::PinnaConfig::default()), PatternConfig::Isotropic] {
            let p = Pattern::new(&cfg, c, "p").unwrap();
            let band = p.at_frequencies(&freqs);
            let mut arrivals = Arrivals::default();
            let mut out = vec![Complex64::new(0.0, 0.0); freqs.len()];
            for (az, el) in [(0.0, 0.0), (3.0, 1.0), (-20.0, 10.0), (45.0, -30.0), (89.0, 0.0), (170.0, 5.0)] {
                let d = dir_az_el(az, el);
                band.gains(d, &mut out);
                band.arrivals(d, &mut arrivals);
                let sin_theta = (1.0 - d[0] * d[0]).sqrt();
                let split = matches!(cfg, PatternConfig::Piston { .. }) && d[0] > 0.0 && 0.019 * sin_theta / c * 6e3 > RIM_SPLIT_SPREAD;
                // A centre arrival where some band's x lies below 2 (the rim form fades in from x = 1).
                let x_lowest = 2.0 * PI * freqs[0] * 0.019 * sin_theta / c;
                let expected = if !split { 1 } else if x_lowest < 2.0 { 3 } else { 2 };
                assert_eq!(arrivals.len(), expected, "{} at ({az}, {el})", cfg.kind_name());
                if split {
                    let t = 0.019 * sin_theta / c;
                    let last = arrivals.len() - 1;
                    assert!((arrivals.offset_s(last - 1) + t).abs() < 1e-15 && (arrivals.offset_s(last) - t).abs() < 1e-15);
                }
                for (i, (f, g)) in freqs.iter().zip(&out).enumerate() {
                    // Both tables interpolate to about 1e-5 of the on-axis gain.
                    let sum = arrivals.response_at(i, *f);
                    let on_axis = p.gain([1.0, 0.0, 0.0], *f).norm();
                    assert!((sum - g).norm() < 2e-5 * on_axis, "{} at ({az}, {el}), {f} Hz: {sum} vs {g}", cfg.kind_name());
                }
            }
        }
    }
}

const GRID: &str = "# test grid\nazimuth_deg,elevation_deg,frequency_hz,gain_db\n\
        -10,0,1000,0\n10,0,1000,-6\n-10,10,1000,-2\n10,10,1000,-8\n\
        -10,0,2000,0\n10,0,2000,-12\n-10,10,2000,-2\n10,10,2000,-14\n";

#[test]
fn measured_grid_interpolates_trilinearly() {
    let m = MeasuredPattern::from_csv_str(GRID, FsPath::new("grid.csv"), -40.0).unwrap();
    let amp = |db: f64| 10f64.powf(db / 20.0);
    // Grid point exact.
    let g = m.gain(dir_az_el(10.0, 0.0), 1000.0);
    assert!((g.re - amp(-6.0)).abs() < 1e-12);
    // Centre of the cell, mid frequency: mean of the 8 corner amplitudes.
    let corners = [0.0, -6.0, -2.0, -8.0, 0.0, -12.0, -2.0, -14.0];
    let expected = corners.iter().map(|d| amp(*d)).sum::<f64>() / 8.0;
    let g = m.gain(dir_az_el(0.0, 5.0), 1500.0);
    // Azimuth 0 at elevation 5° is exactly mid-azimuth; elevation exactly mid.
    assert!((g.re - expected).abs() < 1e-12, "{} vs {expected}", g.re);
    // Outside the angular grid.
    assert!((m.gain(dir_az_el(90.0, 0.0), 1000.0).re - amp(-40.0)).abs() < 1e-12);
    // Frequency clamps.
    assert!((m.gain(dir_az_el(10.0, 0.0), 5000.0).re - amp(-12.0)).abs() < 1e-12);
}

#[test]
fn measured_grid_errors_name_row_and_field() {
    let f = FsPath::new("ant.csv");
    let nan = GRID.replace("10,10,1000,-8", "10,10,1000,NaN");
    let e = MeasuredPattern::from_csv_str(&nan, f, -40.0).unwrap_err().to_string();
    assert!(e.contains("ant.csv") && e.contains("row 4") && e.contains("gain_db"), "{e}");
    let missing = GRID.replace("10,10,2000,-14\n", "");
    let e = MeasuredPattern::from_csv_str(&missing, f, -40.0).unwrap_err().to_string();
    assert!(e.contains("frequency_hz 2000"), "{e}");
    let swapped = GRID.replace("-10,0,1000,0\n10,0,1000,-6\n", "10,0,1000,-6\n-10,0,1000,0\n");
    let e = MeasuredPattern::from_csv_str(&swapped, f, -40.0).unwrap_err().to_string();
    assert!(e.contains("row 1") && e.contains("strictly increasing"), "{e}");
    let bad = GRID.replace("gain_db", "gain");
    assert!(MeasuredPattern::from_csv_str(&bad, f, -40.0).unwrap_err().to_string().contains("header"));
    let absurd = GRID.replace("10,10,1000,-8", "10,10,1000,1e300");
    let e = MeasuredPattern::from_csv_str(&absurd, f, -40.0).unwrap_err().to_string();
    assert!(e.contains("row 4") && e.contains("gain_db") && e.contains("100"), "{e}");
}

#[test]
fn absurd_but_finite_gains_are_refused_naming_the_field() {
    let measured = PatternConfig::Measured { file: PathBuf::from("ant.csv"), outside_gain_db: 1e300 };
    let e = measured.validate("sensor.pattern").unwrap_err().to_string();
    assert!(e.contains("sensor.pattern.outside_gain_db") && e.contains("±100"), "{e}");
    let beam = PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: -1e300 };
    let e = beam.validate("sensor.pattern").unwrap_err().to_string();
    assert!(e.contains("sensor.pattern.gain_dbi"), "{e}");
    assert!(PatternConfig::Measured { file: PathBuf::from("ant.csv"), outside_gain_db: -100.0 }.validate("p").is_ok());
}

#[test]
fn pattern_config_reads_from_toml() {
    let cfg: PatternConfig =
        toml::from_str("kind = \"beam\"\nazimuth_beamwidth_deg = 65.0\nelevation_beamwidth_deg = 85.0\ngain_dbi = 6.0").unwrap();
    assert!(matches!(cfg, PatternConfig::Beam { .. }));
    assert!(toml::from_str::<PatternConfig>("kind = \"piston\"\nradius_m = 0.019\nbogus = 1").is_err());
}

#[test]
fn the_beam_floor_solve_sums_the_sphere_mean_bit_for_bit() {
    // The solve's precomputed exponents must give exactly the sphere mean of the lobe (the solved floor
    // and so every beam pattern's gains depend on those bits).
    for (az, el, gain) in [(60.0, 30.0, 12.0), (90.0, 90.0, 5.0), (20.0, 45.0, 16.0)] {
        let shape = BeamShape::new(az, el, gain, "pattern").unwrap();
        let grid = LobeGrid::new(&shape);
        for c in [shape.c, std::f64::consts::LN_2, 0.3] {
            let direct = sphere_mean(180, |d| BeamShape { c, ..shape }.lobe(d));
            assert_eq!(grid.mean(c).to_bits(), direct.to_bits(), "{az}° × {el}°, {gain} dBi, c = {c}");
        }
    }
}

/// `peak_towards` bounds every band's gain in every direction (the path floor's pattern factor), and is
/// the largest of them exactly where the pattern has no notches.
#[test]
fn peak_towards_bounds_every_bands_gain() {
    let sonar: Vec<f64> = (0..32).map(|i| 6e3 + 3.56e3 * i as f64).collect();
    let radar: Vec<f64> = (0..30).map(|i| 5.5e9 + 1e8 * i as f64).collect();
    let beam = PatternConfig::Beam { azimuth_beamwidth_deg: 65.0, elevation_beamwidth_deg: 85.0, gain_dbi: 6.0 };
    let scanning = PatternConfig::FrequencyScanning {
        centre_hz: 7.3e9,
        scan_rate_deg_per_ghz: 20.0,
        azimuth_beamwidth_deg: 30.0,
        elevation_beamwidth_deg: 60.0,
        gain_dbi: 10.0,
    };
    let cases = [
        (PatternConfig::Piston { radius_m: 0.019 }, 343.2, &sonar),
        (PatternConfig::Pinna(crate::pinna::PinnaConfig::default()), 343.2, &sonar),
        (beam, 3e8, &radar),
        (scanning, 3e8, &radar),
        (PatternConfig::Doughnut { elevation_exponent: 2.0 }, 3e8, &radar),
    ];
    for (cfg, c, f_hz) in cases {
        let band = Pattern::new(&cfg, c, "p").unwrap().at_frequencies(f_hz);
        let mut gains = vec![Complex64::new(0.0, 0.0); f_hz.len()];
        for i in 0..2000 {
            let (az, el) = (i as f64 * 0.618_034 % 1.0 * 360.0 - 180.0, (i as f64 * 0.754_878 % 1.0) * 180.0 - 90.0);
            let d = dir_az_el(az, el);
            band.gains(d, &mut gains);
            let largest = gains.iter().map(|g| g.norm()).fold(0.0, f64::max);
            let peak = band.peak_towards(d);
            assert!(largest <= peak * (1.0 + 1e-12), "{cfg:?} at ({az}, {el}): {largest} > {peak}");
            if !matches!(cfg, PatternConfig::Pinna(_)) {
                assert!(peak <= largest * (1.0 + 1e-12), "{cfg:?}: the bound is the largest gain");
            }
        }
    }
}
