use super::test_support::*;
use super::*;
use crate::dataset::EchoBlock;

fn sonar_setup() -> (FrontEnd, SensorInfo) {
    let info = sensor("sonar", 500e3, 2, 31_500, vec![0.0, 0.0]);
    let fe = FrontEnd::new(&FrontEndConfig::default(), &header(vec![info.clone()])).unwrap();
    (fe, info)
}

#[test]
fn unknown_sensor_is_a_config_error() {
    let info = sensor("radar", 39e9, 1, 4096, vec![7.3e9]);
    let err = FrontEnd::new(&FrontEndConfig::default(), &header(vec![info]))
        .err()
        .unwrap();
    assert!(
        matches!(&err, SlamError::Config { field, .. } if field == "frontend.sensor"),
        "{err}"
    );
}

#[test]
fn bad_frames_are_rejected_with_frame_and_sensor() {
    let (mut fe, info) = sonar_setup();
    let good = EchoBlock {
        channels: 2,
        samples: info.samples,
        data: vec![0.0; 2 * info.samples],
    };
    assert!(fe.template(&frame(0, vec![good.clone()])).is_ok());
    let mut nan = good.clone();
    nan.data[info.samples + 7] = f32::NAN;
    let wrong_shape = EchoBlock {
        channels: 1,
        samples: info.samples,
        data: vec![0.0; info.samples],
    };
    let empty = EchoBlock::default();
    for (index, block, needle) in [
        (
            3,
            Some(nan),
            "non-finite sample NaN in channel 1 at sample 7",
        ),
        (4, Some(wrong_shape), "the header says 2 channels"),
        (5, Some(empty), "empty echo block"),
        (6, None, "missing echo block"),
    ] {
        let blocks = block.into_iter().collect();
        match fe.template(&frame(index, blocks)) {
            Err(SlamError::BadFrame { index: i, message }) => {
                assert_eq!(i, index);
                assert!(
                    message.contains("\"sonar\"") && message.contains(needle),
                    "{message}"
                );
            }
            other => panic!("expected BadFrame, got {other:?}"),
        }
    }
}

/// Every number of every front-end's configuration at ±1e300, 1e-300, 0, −1 and 1e12 in turn: refused
/// naming a `frontend.` field, or a finite template from a frame of echoes (never a panic or a hang:
/// smoothing widths of 1e12 built kernels of 6σ + 1 taps).
#[test]
fn every_front_end_number_at_an_extreme_is_refused_or_gives_a_finite_template() {
    fn numbers(value: &toml::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
        match value {
            toml::Value::Table(t) => t.iter().for_each(|(k, v)| {
                path.push(k.clone());
                numbers(v, path, out);
                path.pop();
            }),
            toml::Value::Integer(_) | toml::Value::Float(_) => out.push(path.clone()),
            _ => {}
        }
    }
    let sonar = sensor("sonar", 500e3, 2, 31_500, vec![0.0, 0.0]);
    let radar = sensor("radar", 39e9, 3, 2602, vec![6.4e9, 7.3e9, 7.8e9]);
    let header = header(vec![sonar.clone(), radar.clone()]);
    let echoes: Vec<EchoBlock> = [&sonar, &radar]
        .iter()
        .map(|info| EchoBlock {
            channels: info.channels,
            samples: info.samples,
            data: (0..info.channels * info.samples).map(|i| ((i as f32) * 0.37).sin() * 0.01).collect(),
        })
        .collect();
    let frame = frame(0, echoes);
    let mut failures = Vec::new();
    let mut made = 0;
    for config in [
        FrontEndConfig::SonarCochleogram(SonarCochleogramConfig::default()),
        FrontEndConfig::RadarSpectrogram(RadarSpectrogramConfig::default()),
        FrontEndConfig::RawWaveform(RawWaveformConfig::default()),
    ] {
        let base = toml::Value::try_from(&config).expect("serialises");
        let mut paths = Vec::new();
        numbers(&base, &mut Vec::new(), &mut paths);
        for path in &paths {
            for value in [1e300f64, -1e300, 1e-300, 0.0, -1.0, 1e12] {
                let mut edited = base.clone();
                let slot = path.iter().fold(&mut edited, |v, k| &mut v[k.as_str()]);
                *slot = match slot {
                    toml::Value::Integer(_) if value >= 0.0 && value.fract() == 0.0 => toml::Value::Integer(value as i64),
                    toml::Value::Integer(_) => continue,
                    _ => toml::Value::Float(value),
                };
                let case = format!("{} = {value:e}", path.join("."));
                let Ok(edited) = edited.try_into::<FrontEndConfig>() else { continue };
                let result = std::panic::catch_unwind(|| {
                    let mut fe = match edited.validate().and_then(|()| FrontEnd::new(&edited, &header)) {
                        Ok(fe) => fe,
                        Err(SlamError::Config { field, .. }) if field.starts_with("frontend") => return Ok(false),
                        Err(e) => return Err(format!("an error naming no front-end field: {e}")),
                    };
                    let t = fe.template(&frame).map_err(|e| format!("template: {e}"))?;
                    if t.values.iter().all(|v| v.is_finite()) { Ok(true) } else { Err("a non-finite template".to_string()) }
                });
                match result {
                    Ok(Ok(true)) => made += 1,
                    Ok(Ok(false)) => {}
                    Ok(Err(what)) => failures.push(format!("{case}: {what}")),
                    Err(_) => failures.push(format!("{case}: panicked")),
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(made > 20, "only {made} templates made");
}

#[test]
fn config_round_trips_through_toml_and_rejects_unknown_fields() {
    for config in [
        FrontEndConfig::RadarSpectrogram(RadarSpectrogramConfig::default()),
        FrontEndConfig::SonarCochleogram(SonarCochleogramConfig::default()),
        FrontEndConfig::RawWaveform(RawWaveformConfig {
            range_gain: RangeGain::Power {
                exponent: 2.0,
                reference_range_m: 1.0,
            },
            ..RawWaveformConfig::default()
        }),
    ] {
        let text = toml::to_string(&config).unwrap();
        let back: FrontEndConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, config, "{text}");
    }
    assert!(toml::to_string(&FrontEndConfig::default()).unwrap().starts_with("kind = \"sonar_cochleogram\""));
    // The tag's older spelling (the variant's name) is read as well.
    for tag in ["sonar_cochleogram", "SonarCochleogram"] {
        let partial: FrontEndConfig = toml::from_str(&format!("kind = \"{tag}\"\nchannels = 8\n")).unwrap();
        match partial {
            FrontEndConfig::SonarCochleogram(c) => assert_eq!(c.channels, 8),
            other => panic!("{other:?}"),
        }
    }
    assert!(toml::from_str::<FrontEndConfig>("kind = \"sonar_cochleogram\"\nchanels = 8\n").is_err());
}

#[test]
fn invalid_values_name_their_field() {
    let config = FrontEndConfig::SonarCochleogram(SonarCochleogramConfig {
        high_hz: 10e3,
        ..Default::default()
    });
    let err = config.validate().err().unwrap();
    assert!(err.to_string().starts_with("frontend.high_hz"), "{err}");
    // A smoothing wider than its axis (a kernel of 6σ + 1 taps) is refused before it is built.
    let wide = FrontEndConfig::SonarCochleogram(SonarCochleogramConfig {
        smoothing_sigma_channels: 1e300,
        ..Default::default()
    });
    let err = wide.validate().err().unwrap().to_string();
    assert!(err.starts_with("frontend.smoothing_sigma_channels: must be in 0..=16 (frontend.channels)"), "{err}");
    let info = sensor("sonar", 500e3, 2, 1000, vec![0.0, 0.0]);
    let err = FrontEnd::new(&FrontEndConfig::default(), &header(vec![info]))
        .err()
        .unwrap();
    assert!(err.to_string().starts_with("frontend.range_max_m"), "{err}");
    let err = FrontEndConfig::RawWaveform(RawWaveformConfig {
        range_gain: RangeGain::Power {
            exponent: 1.0,
            reference_range_m: 0.0,
        },
        ..Default::default()
    })
    .validate()
    .err()
    .unwrap();
    assert!(
        err.to_string()
            .starts_with("frontend.range_gain.reference_range_m"),
        "{err}"
    );
}

#[test]
fn range_gain_follows_its_law() {
    let power = RangeGain::Power {
        exponent: 2.0,
        reference_range_m: 0.5,
    };
    assert_eq!(power.gain(0.1), 1.0);
    assert!((power.gain(2.0) - 16.0).abs() < 1e-12);
    let db = RangeGain::DecibelsPerMetre { db_per_m: 3.0 };
    assert!((db.gain(20.0 / 3.0) - 10.0).abs() < 1e-9);
}

#[test]
fn normalisations() {
    let mut v = vec![1.0f32, 2.0, 3.0, 6.0];
    Normalisation::ZeroMeanUnitEnergy.apply(&mut v);
    let mean: f32 = v.iter().sum::<f32>() / 4.0;
    let energy: f32 = v.iter().map(|x| x * x).sum();
    assert!(mean.abs() < 1e-6 && (energy - 1.0).abs() < 1e-6);
    let mut z = vec![0.0f32; 3];
    Normalisation::UnitEnergy.apply(&mut z);
    assert_eq!(z, vec![0.0; 3]);
}
