//! `EchoEngine`: a sensor's echoes in a world, at a batch of poses, rendered in parallel with the GIL
//! released.

use std::sync::Arc;

use echoslam_sensors::config::SensorConfig;
use echoslam_sensors::engine::{EchoEngine, EchoScene, PathSource};
use echoslam_sensors::Pose3;
use echoslam_worlds::World;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

use crate::error;
use crate::world::{default_height_m, PySensor, PyWorld};

/// A sensor ready to render in one world.
#[pyclass(name = "EchoEngine", module = "echoslam")]
pub struct PyEchoEngine {
    world: Arc<World>,
    config: SensorConfig,
    engine: EchoEngine,
    /// The engine's scene of `world`, shared by the rendering threads.
    scene: EchoScene,
}

/// Checks a sensor pose as `echoslam echo` does: finite, inside the world's bounds, not in a solid.
fn sensor_pose(
    world: &World,
    config: &SensorConfig,
    row: &[f64],
    what: &str,
) -> Result<Pose3, String> {
    if !(3..=4).contains(&row.len()) || row.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "{what}: expected finite x_m, y_m, yaw_rad[, z_m], got {row:?}"
        ));
    }
    let (x, y) = (row[0], row[1]);
    let b = world.floor_plan.bounds;
    if !(b[0]..=b[2]).contains(&x) || !(b[1]..=b[3]).contains(&y) {
        return Err(format!(
            "{what}: ({x}, {y}) is outside world {} ({:.1}..{:.1} × {:.1}..{:.1} m)",
            world.name, b[0], b[2], b[1], b[3]
        ));
    }
    let clearance = world.clearance_at(x, y);
    if clearance <= 0.0 {
        return Err(format!(
            "{what}: ({x}, {y}) is inside a solid of world {} (clearance {clearance:.3} m)",
            world.name
        ));
    }
    let z = row
        .get(3)
        .copied()
        .unwrap_or_else(|| default_height_m(config));
    Ok(Pose3::from_position_yaw([x, y, z], row[2]))
}

#[pymethods]
impl PyEchoEngine {
    #[new]
    fn new(world: &PyWorld, sensor: &PySensor) -> PyResult<PyEchoEngine> {
        let engine = EchoEngine::new(&sensor.config)
            .map_err(|e| error(format!("sensor {}: {e}", sensor.config.name)))?;
        // The world's BVH and material transfers, built once for every render of this engine.
        let scene = engine.prepare(&world.inner).map_err(error)?;
        Ok(PyEchoEngine {
            world: world.inner.clone(),
            config: sensor.config.clone(),
            engine,
            scene,
        })
    }

    /// Echoes at each pose: float32 array (poses, channels, samples), sonar in Pa, radar in V.
    ///
    /// `poses` is (n, 3) or (n, 4): x_m, y_m, yaw_rad[, z_m] of the sensor (z defaults to
    /// `Sensor.default_height_m`). Pose i is pulse `first_pulse + i` (the receiver noise depends on
    /// the pulse index). Rendered in parallel on every core, the GIL released; the result is what
    /// `echoslam echo` writes for the same pose and pulse 0, bit for bit.
    #[pyo3(signature = (poses, first_pulse = 0))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        poses: PyReadonlyArray2<'py, f64>,
        first_pulse: u64,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let poses = poses.as_array();
        let rows: Vec<Vec<f64>> = poses.rows().into_iter().map(|r| r.to_vec()).collect();
        let (world, config, engine, scene) = (&*self.world, &self.config, &self.engine, &self.scene);
        let (channels, samples) = (engine.channel_count(), config.output_shape().1);
        let rendered: Result<Vec<f32>, String> = py.detach(|| {
            let placed = rows
                .iter()
                .enumerate()
                .map(|(i, row)| {
                    sensor_pose(world, config, row, &format!("poses[{i}]"))
                        .map(|p| config.placement(&p))
                })
                .collect::<Result<Vec<_>, String>>()?;
            // Each worker renders into its poses' part of the output: one copy, made in parallel.
            let mut flat = vec![0f32; placed.len() * channels * samples];
            flat.par_chunks_mut((channels * samples).max(1))
                .zip(placed.par_iter())
                .enumerate()
                .try_for_each_init(
                    || engine.scratch(),
                    |scratch, (i, (out, (emitter, receivers)))| {
                        let source = PathSource::Trace { world, scene, emitter, receivers };
                        let echo = engine
                            .render(scratch, source, first_pulse + i as u64)
                            .map_err(|e| format!("poses[{i}]: {e}"))?;
                        for (k, channel) in echo.channels.iter().enumerate() {
                            out[k * samples..(k + 1) * samples].copy_from_slice(channel);
                        }
                        Ok::<(), String>(())
                    },
                )?;
            Ok(flat)
        });
        let flat = rendered.map_err(error)?;
        let array = Array3::from_shape_vec((rows.len(), channels, samples), flat).map_err(error)?;
        Ok(array.into_pyarray(py))
    }

    /// The propagation paths at one pose (x_m, y_m, yaw_rad[, z_m]), one entry per path in a dict of
    /// arrays: receiver, length_m, delay_s, order, departure (n, 3) and arrival (n, 3) unit directions
    /// in the emitter's / receiver's frame, diffuse_weight, divergence, interactions (count).
    fn paths<'py>(
        &self,
        py: Python<'py>,
        pose: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let row = pose.as_array().to_vec();
        let pose = sensor_pose(&self.world, &self.config, &row, "pose").map_err(error)?;
        let (emitter, receivers) = self.config.placement(&pose);
        let paths = py
            .detach(|| self.engine.trace(&self.world, &self.scene, &emitter, &receivers))
            .map_err(error)?;
        let paths = &paths.paths;
        let out = PyDict::new(py);
        let column = |f: &dyn Fn(&echoslam_sensors::paths::Path) -> f64| {
            Array1::from_iter(paths.iter().map(f))
        };
        let directions = |f: &dyn Fn(&echoslam_sensors::paths::Path) -> [f64; 3]| {
            Array2::from_shape_vec((paths.len(), 3), paths.iter().flat_map(f).collect())
                .expect("n × 3")
        };
        out.set_item(
            "receiver",
            Array1::from_iter(paths.iter().map(|p| p.receiver as u64)).into_pyarray(py),
        )?;
        out.set_item("length_m", column(&|p| p.length_m).into_pyarray(py))?;
        out.set_item("delay_s", column(&|p| p.delay_s).into_pyarray(py))?;
        out.set_item(
            "order",
            Array1::from_iter(paths.iter().map(|p| p.order)).into_pyarray(py),
        )?;
        out.set_item(
            "departure",
            directions(&|p| p.departure_local).into_pyarray(py),
        )?;
        out.set_item("arrival", directions(&|p| p.arrival_local).into_pyarray(py))?;
        out.set_item(
            "diffuse_weight",
            column(&|p| p.diffuse_weight).into_pyarray(py),
        )?;
        out.set_item("divergence", column(&|p| p.divergence).into_pyarray(py))?;
        out.set_item(
            "interactions",
            Array1::from_iter(paths.iter().map(|p| p.interactions.len() as u64)).into_pyarray(py),
        )?;
        Ok(out)
    }

    /// Sample rate, Hz.
    #[getter]
    fn fs_hz(&self) -> f64 {
        self.config.fs_hz
    }

    /// Time of sample 0 after the emission, seconds.
    #[getter]
    fn t0_s(&self) -> f64 {
        self.config.window_start_s()
    }

    /// (channels, samples) of one pose's echoes.
    #[getter]
    fn shape(&self) -> (usize, usize) {
        (self.engine.channel_count(), self.config.output_shape().1)
    }

    /// One label per channel (`left`, `rx@6.40GHz`, ...).
    #[getter]
    fn channel_labels(&self) -> Vec<String> {
        self.engine.channel_labels().to_vec()
    }
}
