//! Every number a sensor file sets, set in turn to values far outside any sensible range (±1e300, 1e-300,
//! 0, −1, 1e12): the configuration is refused with an error naming a field, or it renders a finite echo
//! in a room. Never a panic, an out-of-memory abort or a NaN sample: each defect of that kind found so far
//! was one such value on one field.

use echoslam_sensors::config::SensorConfig;
use echoslam_sensors::engine::{EchoEngine, PathSource};
use echoslam_sensors::Pose3;
use echoslam_worlds::World;
use std::panic::{catch_unwind, AssertUnwindSafe};

const VALUES: [f64; 6] = [1e300, -1e300, 1e-300, 0.0, -1.0, 1e12];

/// A 6 × 4 × 3 m room of the bundled materials, as a user would write it.
const ROOM: &str = r#"
name = "room"
height_m = 3.0
floor_material = "concrete"
ceiling_material = "plaster"
bounds_m = [-1.0, -1.0, 7.0, 5.0]

[[walls]]
points = [[0.0, 0.0], [6.0, 0.0], [6.0, 4.0], [0.0, 4.0]]
closed = true
thickness_m = 0.2
material = "concrete"

[[boxes]]
centre_m = [4.5, 1.5]
size_m = [0.6, 0.6, 0.8]
material = "metal"
"#;

/// One step of a path into a TOML value.
#[derive(Clone, Debug)]
enum Step {
    Key(String),
    Index(usize),
}

/// Paths of every number under `value` (seeds excepted: any value is a valid seed).
fn numbers(value: &toml::Value, path: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    match value {
        toml::Value::Table(t) => {
            for (k, v) in t {
                if k != "seed" {
                    path.push(Step::Key(k.clone()));
                    numbers(v, path, out);
                    path.pop();
                }
            }
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                path.push(Step::Index(i));
                numbers(v, path, out);
                path.pop();
            }
        }
        toml::Value::Integer(_) | toml::Value::Float(_) => out.push(path.clone()),
        _ => {}
    }
}

fn at<'a>(value: &'a mut toml::Value, path: &[Step]) -> &'a mut toml::Value {
    path.iter().fold(value, |v, step| match step {
        Step::Key(k) => &mut v[k.as_str()],
        Step::Index(i) => &mut v[*i],
    })
}

fn name(path: &[Step]) -> String {
    path.iter()
        .map(|s| match s {
            Step::Key(k) => format!(".{k}"),
            Step::Index(i) => format!("[{i}]"),
        })
        .collect::<String>()
        .trim_start_matches('.')
        .to_string()
}

/// What the sensor file `text` gives: Ok(None) refused with a named field, Ok(Some(samples)) rendered,
/// Err(what went wrong).
fn outcome(text: &str, world: &World) -> Result<Option<usize>, String> {
    let config = match SensorConfig::from_toml_str(text).and_then(|c| c.validate().map(|()| c)) {
        Ok(config) => config,
        Err(e) if !e.field.is_empty() && !e.message.is_empty() => return Ok(None),
        Err(e) => return Err(format!("an error that names no field: {e}")),
    };
    let engine = match EchoEngine::new(&config) {
        Ok(engine) => engine,
        Err(e) if !e.to_string().is_empty() => return Ok(None),
        Err(_) => return Err("an empty error".to_string()),
    };
    let yaw = 0.3f64;
    let pose = Pose3 { position_m: [2.0, 2.0, 1.0], rotation_wxyz: [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()] };
    let (emitter, receivers) = config.placement(&pose);
    let rendered = engine.prepare(world).and_then(|scene| {
        engine.render(&mut engine.scratch(), PathSource::Trace { world, scene: &scene, emitter: &emitter, receivers: &receivers }, 0)
    });
    match rendered {
        Err(_) => Ok(None),
        Ok(echo) => {
            let samples: usize = echo.channels.iter().map(|c| c.len()).sum();
            match echo.channels.iter().flatten().position(|v| !v.is_finite()) {
                Some(i) => Err(format!("sample {i} of the echo is {}", echo.channels.concat()[i])),
                None => Ok(Some(samples)),
            }
        }
    }
}

#[test]
fn every_sensor_number_at_an_extreme_is_refused_or_renders_a_finite_echo() {
    // The only test in this binary: a small memory budget keeps accepted extremes quick to render.
    std::env::set_var("ECHOSLAM_MAX_MEMORY", "256M");
    let world = World::from_toml_str(ROOM, "room.toml", None).expect("the room is valid");
    let mut failures = Vec::new();
    let (mut refused, mut rendered) = (0, 0);
    for preset in ["x2-radar", "batslam-sonar"] {
        let base = toml::Value::try_from(SensorConfig::preset(preset).expect("preset")).expect("serialises");
        let mut paths = Vec::new();
        numbers(&base, &mut Vec::new(), &mut paths);
        assert!(paths.len() > 40, "{preset}: {} numbers", paths.len());
        for path in &paths {
            for value in VALUES {
                let mut edited = base.clone();
                let slot = at(&mut edited, path);
                *slot = match slot {
                    toml::Value::Integer(_) if value.fract() == 0.0 && value.abs() < 9e18 => toml::Value::Integer(value as i64),
                    toml::Value::Integer(_) => continue,
                    _ => toml::Value::Float(value),
                };
                let text = toml::to_string(&edited).expect("serialises");
                let field = name(path);
                match catch_unwind(AssertUnwindSafe(|| outcome(&text, &world))) {
                    Ok(Ok(None)) => refused += 1,
                    Ok(Ok(Some(_))) => rendered += 1,
                    Ok(Err(what)) => failures.push(format!("{preset} {field} = {value:e}: {what}")),
                    Err(_) => failures.push(format!("{preset} {field} = {value:e}: panicked")),
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} of {} cases failed:\n{}", failures.len(), refused + rendered + failures.len(), failures.join("\n"));
    assert!(refused > 100 && rendered > 100, "refused {refused}, rendered {rendered}");
}
