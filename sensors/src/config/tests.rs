use super::*;

#[test]
fn every_preset_validates_and_has_a_fixed_shape() {
    for name in SensorConfig::preset_names() {
        let c = SensorConfig::preset(name).unwrap();
        c.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(c.name, *name);
        let (ch, n) = c.output_shape();
        assert!(ch >= 1 && n > 100, "{name}: {ch} × {n}");
    }
    assert!(SensorConfig::preset("nope").is_none());
    assert_eq!(SensorConfig::preset("x2-radar").unwrap().output_shape(), (3, 2602));
    assert_eq!(SensorConfig::preset("batslam-sonar").unwrap().output_shape().0, 2);
    assert_eq!(SensorConfig::preset("batslam-sonar-monaural").unwrap().output_shape().0, 1);
}

/// Values whose echoes would overflow into NaN, or whose pulses would not fit in memory, are refused
/// naming the field (each was a NaN echo, a panic or an out-of-memory abort from `echo`).
#[test]
fn absurd_amplitudes_widths_and_lengths_are_refused_naming_the_field() {
    let cases = [
        ("preset = \"x2-radar\"\npulses = [{ kind = \"gaussian_pulse\", centre_hz = 7.3e9, bandwidth_minus10db_hz = 1e-300, peak_amplitude = 0.2 }]", "pulses[0].bandwidth_minus10db_hz", "memory budget"),
        ("preset = \"x2-radar\"\npulses = [{ kind = \"gaussian_pulse\", centre_hz = 7.3e9, bandwidth_minus10db_hz = 3e9, peak_amplitude = 1e300 }]", "pulses[0].peak_amplitude", "≤ 1e9"),
        ("preset = \"batslam-sonar\"\npulses = [{ kind = \"hyperbolic_chirp\", start_hz = 100e3, end_hz = 20e3, duration_s = 1e12, peak_amplitude = 10, window = \"hamming\" }]", "pulses[0].duration_s", "memory budget"),
        ("preset = \"batslam-sonar\"\nemitter = { pattern = { kind = \"piston\", radius_m = 1e12 } }", "emitter.pattern.radius_m", "≤ 1 m"),
        ("preset = \"x2-radar\"\nemitter = { pattern = { kind = \"beam\", azimuth_beamwidth_deg = 1e-300, elevation_beamwidth_deg = 85, gain_dbi = 6 } }", "emitter.pattern.azimuth_beamwidth_deg", "[0.1, 360)"),
        ("preset = \"x2-radar\"\nnoise = { kind = \"thermal\", temperature_k = 1e300, noise_figure_db = 6, bandwidth_hz = 3e9, impedance_ohm = 50 }", "noise", "gives a noise RMS of 2.87"),
        ("preset = \"x2-radar\"\ncoupling = { enabled = true, amplitude = -1e300, delay_s = 2.5e-10 }", "coupling.amplitude", "±1e9"),
    ];
    for (text, field, reason) in cases {
        let e = SensorConfig::from_toml_str(text).and_then(|c| c.validate().map(|_| c)).expect_err(field).to_string();
        assert!(e.starts_with(&format!("{field}:")) && e.contains(reason), "{field}: {e}");
    }
}

#[test]
fn bad_configs_give_field_paths() {
    let mut c = SensorConfig::preset("batslam-sonar").unwrap();
    c.fs_hz = 150e3;
    let e = c.validate_at("sensors.sonar").unwrap_err().to_string();
    assert!(e.starts_with("sensors.sonar.fs_hz") && e.contains("Nyquist"), "{e}");

    let mut c = SensorConfig::preset("x2-radar").unwrap();
    c.range_window = RangeWindow { min_m: 5.0, max_m: 2.0 };
    assert!(c.validate().unwrap_err().to_string().starts_with("range_window.max_m"));

    let mut c = SensorConfig::preset("x2-radar").unwrap();
    c.pulses.clear();
    assert!(c.validate().unwrap_err().to_string().starts_with("pulses"));

    let mut c = SensorConfig::preset("x2-radar").unwrap();
    c.receivers[0].pattern = PatternConfig::Beam { azimuth_beamwidth_deg: f64::NAN, elevation_beamwidth_deg: 85.0, gain_dbi: 6.0 };
    let e = c.validate().unwrap_err().to_string();
    assert!(e.starts_with("receivers[0].pattern.azimuth_beamwidth_deg"), "{e}");

    let mut c = SensorConfig::preset("batslam-sonar").unwrap();
    c.medium.temperature_c = f64::NAN;
    assert!(c.validate().unwrap_err().to_string().starts_with("medium.temperature_c"));
}

#[test]
fn measured_pattern_must_cover_the_band() {
    let dir = std::env::temp_dir().join(format!("echoslam-sensors-grid-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("sinuous.csv");
    let mut text = String::from("azimuth_deg,elevation_deg,frequency_hz,gain_db\n");
    for f in [6.0e9, 8.5e9] {
        for el in [-45.0, 45.0] {
            for az in [-90.0, 0.0, 90.0] {
                text.push_str(&format!("{az},{el},{f},{}\n", if az == 0.0 { 6.0 } else { -4.0 }));
            }
        }
    }
    std::fs::write(&file, text).unwrap();
    let mut c = SensorConfig::preset("x2-radar").unwrap();
    c.emitter.pattern = PatternConfig::Measured { file: file.clone(), outside_gain_db: -20.0 };
    let e = c.validate().unwrap_err().to_string();
    assert!(e.starts_with("emitter.pattern.file") && e.contains("missing frequencies"), "{e}");
    // A narrow pulse inside the grid's band is fine.
    c.pulses = vec![WaveformConfig::GaussianPulse { centre_hz: 7.3e9, bandwidth_minus10db_hz: 1.0e9, peak_amplitude: 1.0 }];
    c.validate().unwrap();
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_measured_pattern_file_is_found_beside_the_sensor_file() {
    let dir = std::env::temp_dir().join(format!("echoslam-sensors-beside-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut text = String::from("azimuth_deg,elevation_deg,frequency_hz,gain_db\n");
    for f in [4.0e9, 10.0e9] {
        for el in [-45.0, 45.0] {
            for az in [-90.0, 0.0, 90.0] {
                text.push_str(&format!("{az},{el},{f},{}\n", if az == 0.0 { 6.0 } else { -4.0 }));
            }
        }
    }
    std::fs::write(dir.join("grid.csv"), text).unwrap();
    // The preset's beam is replaced whole by a measured grid (no beam fields left to refuse it).
    let sensor = "preset = \"x2-radar\"\n[emitter.pattern]\nkind = \"measured\"\nfile = \"grid.csv\"\noutside_gain_db = -30.0\n";
    let c = SensorConfig::from_toml_str_in(sensor, Some(&dir)).unwrap();
    assert_eq!(c.emitter.pattern, PatternConfig::Measured { file: dir.join("grid.csv"), outside_gain_db: -30.0 });
    // Read as if from the working directory, the same text cannot find the grid and says where it looked.
    let e = SensorConfig::from_toml_str(sensor).unwrap_err().to_string();
    assert!(e.starts_with("emitter.pattern.file") && e.contains("grid.csv"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Files that tag patterns, pulses and noise with `type` (its name before every variant table was
/// tagged `kind`) read the same; a table with both tags names the unknown field.
#[test]
fn the_legacy_type_tag_reads_as_kind() {
    let new = "preset = \"x2-radar\"\nnoise = { kind = \"rms\", rms = 1e-5 }\npulses = [{ kind = \"gaussian_pulse\", centre_hz = 7.3e9, bandwidth_minus10db_hz = 1.4e9, peak_amplitude = 1.0 }]\n[emitter.pattern]\nkind = \"piston\"\nradius_m = 0.01\n";
    let old = new.replace("kind = ", "type = ");
    assert_eq!(SensorConfig::from_toml_str(&old).unwrap(), SensorConfig::from_toml_str(new).unwrap());
    let mut merged = toml::Table::try_from(SensorConfig::preset("x2-radar").unwrap()).unwrap();
    merge_overrides(&mut merged, &toml::from_str("noise = { type = \"rms\", rms = 1e-5 }").unwrap());
    assert_eq!(toml::Value::Table(merged).try_into::<SensorConfig>().unwrap().noise, NoiseConfig::Rms { rms: 1e-5 });
    let both = "preset = \"x2-radar\"\nnoise = { kind = \"rms\", type = \"rms\", rms = 1e-5 }\n";
    let e = SensorConfig::from_toml_str(both).unwrap_err().to_string();
    assert!(e.contains("type"), "{e}");
}

#[test]
fn toml_overrides_a_preset() {
    let c = SensorConfig::from_toml_str(
        "preset = \"x2-radar\"\nseed = 42\n[range_window]\nmax_m = 5.0\n[noise]\nkind = \"rms\"\nrms = 1e-5\n",
    )
    .unwrap();
    assert_eq!(c.seed, 42);
    assert_eq!(c.range_window.max_m, 5.0);
    assert_eq!(c.range_window.min_m, 0.0);
    assert_eq!(c.fs_hz, 39e9);
    assert_eq!(c.noise, NoiseConfig::Rms { rms: 1e-5 });
    // Round trip of every preset through TOML.
    for name in SensorConfig::preset_names() {
        let c = SensorConfig::preset(name).unwrap();
        let text = toml::to_string(&c).unwrap();
        let back = SensorConfig::from_toml_str(&text).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
        assert_eq!(back, c, "{name}");
    }
    assert!(SensorConfig::from_toml_str("fs_hz = 1e6\nbogus = 1").unwrap_err().to_string().contains("bogus"));
    assert!(SensorConfig::from_toml_str("preset = \"nope\"").unwrap_err().to_string().starts_with("preset"));
}

#[test]
fn placement_turns_the_ears() {
    let c = SensorConfig::preset("batslam-sonar").unwrap();
    let sensor = Pose3::from_position_yaw([1.0, 2.0, 0.5], std::f64::consts::FRAC_PI_2);
    let (e, rx) = c.placement(&sensor);
    assert_eq!(e, sensor);
    // Left ear: 5 cm to the sensor's left (world −x when facing +y), axis turned 40° further left.
    assert!((rx[0].position_m[0] - 0.95).abs() < 1e-12 && (rx[0].position_m[1] - 2.0).abs() < 1e-12);
    let axis = rx[0].to_world_direction([1.0, 0.0, 0.0]);
    let yaw = axis[1].atan2(axis[0]).to_degrees();
    assert!((yaw - 130.0).abs() < 1e-9, "{yaw}");
    let axis = rx[1].to_world_direction([1.0, 0.0, 0.0]);
    assert!((axis[1].atan2(axis[0]).to_degrees() - 50.0).abs() < 1e-9);
}
