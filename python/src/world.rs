//! `World` and `Sensor`: a bundled or file world, and a sensor preset or file.

use std::path::Path;
use std::sync::Arc;

use echoslam_sensors::config::{SensorConfig, SensorKind};
use echoslam_worlds::World;
use numpy::{IntoPyArray, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::error;

/// A world: meshed solids, materials, routes and a floor plan.
#[pyclass(frozen, name = "World", module = "echoslam")]
pub struct PyWorld {
    pub(crate) inner: Arc<World>,
}

/// (k, 2) float64 array of planar points.
fn points<'py>(py: Python<'py>, points: &[[f64; 2]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = points.iter().flatten().copied().collect();
    numpy::ndarray::Array2::from_shape_vec((points.len(), 2), flat)
        .expect("k × 2")
        .into_pyarray(py)
}

#[pymethods]
impl PyWorld {
    /// A bundled world by name (see `World.bundled_names()`), or a world TOML file.
    #[staticmethod]
    fn load(py: Python<'_>, name_or_path: &str) -> PyResult<PyWorld> {
        let name = name_or_path.to_string();
        let world = py.detach(move || {
            let path = Path::new(&name);
            if path.exists() {
                World::load(path).map_err(|e| format!("loading world file {name}: {e}"))
            } else {
                World::bundled(&name).map_err(|e| {
                    format!(
                        "'{name}' is neither a file nor a bundled world ({}): {e}",
                        echoslam_worlds::bundled_names().join(", ")
                    )
                })
            }
        });
        Ok(PyWorld {
            inner: Arc::new(world.map_err(error)?),
        })
    }

    /// Names of the bundled worlds.
    #[staticmethod]
    fn bundled_names() -> Vec<String> {
        echoslam_worlds::bundled_names()
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Axis-aligned bounds (min_x, min_y, max_x, max_y), metres.
    #[getter]
    fn bounds(&self) -> (f64, f64, f64, f64) {
        let b = self.inner.floor_plan.bounds;
        (b[0], b[1], b[2], b[3])
    }

    /// Ceiling height, metres.
    #[getter]
    fn height_m(&self) -> f64 {
        self.inner.height_m
    }

    /// The floor plan: `{"footprints": [(k, 2) arrays], "bounds": (min_x, min_y, max_x, max_y)}`.
    fn floor_plan<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let plan = PyDict::new(py);
        let footprints = PyList::empty(py);
        for footprint in &self.inner.floor_plan.footprints {
            footprints.append(points(py, footprint))?;
        }
        plan.set_item("footprints", footprints)?;
        plan.set_item("bounds", self.bounds())?;
        Ok(plan)
    }

    /// The routes: name → `{"points": (k, 2) array, "closed": bool}`.
    fn routes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let routes = PyDict::new(py);
        for route in &self.inner.routes {
            let entry = PyDict::new(py);
            entry.set_item("points", points(py, &route.points))?;
            entry.set_item("closed", route.closed)?;
            routes.set_item(&route.name, entry)?;
        }
        Ok(routes)
    }

    /// Distance from (x, y) to the nearest solid in the floor plan, metres (≤ 0 inside a solid).
    fn clearance_at(&self, x: f64, y: f64) -> f64 {
        self.inner.clearance_at(x, y)
    }

    fn __repr__(&self) -> String {
        let b = self.inner.floor_plan.bounds;
        format!(
            "World({:?}, {:.1} × {:.1} m)",
            self.inner.name,
            b[2] - b[0],
            b[3] - b[1]
        )
    }
}

/// A sensor: a radar or sonar configuration (emitter, receivers, patterns, pulses, noise).
#[pyclass(frozen, name = "Sensor", module = "echoslam")]
pub struct PySensor {
    pub(crate) config: SensorConfig,
}

#[pymethods]
impl PySensor {
    /// A preset by name (see `Sensor.presets()`).
    #[staticmethod]
    fn preset(name: &str) -> PyResult<PySensor> {
        SensorConfig::preset(name)
            .map(|config| PySensor { config })
            .ok_or_else(|| {
                error(format!(
                    "'{name}' is neither a file nor a sensor preset ({})",
                    SensorConfig::preset_names().join(", ")
                ))
            })
    }

    /// A sensor from TOML text (a preset plus overrides, or every field; see `echoslam config --defaults`).
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<PySensor> {
        SensorConfig::from_toml_str(text)
            .map(|config| PySensor { config })
            .map_err(error)
    }

    /// A sensor file, or a preset name where no such file exists (as `echoslam echo --sensor`).
    #[staticmethod]
    fn load(name_or_path: &str) -> PyResult<PySensor> {
        let path = Path::new(name_or_path);
        if path.exists() {
            let text = std::fs::read_to_string(path)
                .map_err(|e| error(format!("reading {name_or_path}: {e}")))?;
            return SensorConfig::from_toml_str(&text)
                .map(|config| PySensor { config })
                .map_err(|e| error(format!("sensor file {name_or_path}: {e}")));
        }
        Self::preset(name_or_path)
    }

    /// Names of the sensor presets.
    #[staticmethod]
    fn presets() -> Vec<String> {
        SensorConfig::preset_names()
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    #[getter]
    fn name(&self) -> String {
        self.config.name.clone()
    }

    /// "radar" or "sonar".
    #[getter]
    fn kind(&self) -> &'static str {
        match self.config.kind {
            SensorKind::Radar => "radar",
            SensorKind::Sonar => "sonar",
        }
    }

    /// Height a pose without z is rendered at, metres (sonar 0.5, radar 0.4, as `echoslam echo`).
    #[getter]
    fn default_height_m(&self) -> f64 {
        default_height_m(&self.config)
    }

    /// The whole configuration as TOML text.
    fn to_toml(&self) -> PyResult<String> {
        toml::to_string(&self.config).map_err(error)
    }

    fn __repr__(&self) -> String {
        format!("Sensor({:?}, {})", self.config.name, self.kind())
    }
}

pub(crate) fn default_height_m(config: &SensorConfig) -> f64 {
    if config.kind == SensorKind::Sonar {
        0.5
    } else {
        0.4
    }
}
