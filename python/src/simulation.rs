//! `Scenario`, `simulate` (an iterator over the frames of a simulated run, made on a background thread
//! as the caller consumes them) and `drift_odometry` (the drift model on odometry arrays).

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Mutex;
use std::thread::JoinHandle;

use echoslam_sim::drift::{reapply_drift, DriftConfig};
use echoslam_sim::runner::{self, Feed, RunSummary};
use echoslam_sim::scenario::{bundled_names, Scenario};
use echoslam_slam::{Dataset, DatasetHeader, Frame, Odometry, Pose2};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::exceptions::PyStopIteration;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::slam::frame_dict;
use crate::{error, from_json};

/// A simulated run: world, robot, controller, stop rule, sampling, drift, sensors, seed.
#[pyclass(frozen, name = "Scenario", module = "echoslam")]
pub struct PyScenario {
    pub(crate) inner: Scenario,
}

#[pymethods]
impl PyScenario {
    /// A scenario file, or a bundled scenario by name where no such file exists (as `echoslam
    /// simulate`); `[[slam]]` tables are allowed and ignored here.
    #[staticmethod]
    fn load(name_or_path: &str) -> PyResult<PyScenario> {
        let path = Path::new(name_or_path);
        if path.exists() {
            let text = std::fs::read_to_string(path)
                .map_err(|e| error(format!("reading {name_or_path}: {e}")))?;
            return Scenario::from_run_file_str(&text, name_or_path, path.parent())
                .map(|(inner, _)| PyScenario { inner })
                .map_err(error);
        }
        match Scenario::bundled_text(name_or_path) {
            Some(text) => {
                Scenario::from_run_file_str(text, &format!("bundled:{name_or_path}"), None)
                    .map(|(inner, _)| PyScenario { inner })
                    .map_err(error)
            }
            None => Err(error(format!(
                "'{name_or_path}' is neither a file nor a bundled scenario ({})",
                bundled_names().join(", ")
            ))),
        }
    }

    /// A scenario from TOML text; relative world, robot and replay paths resolve against `base_dir`.
    #[staticmethod]
    #[pyo3(signature = (text, base_dir = None))]
    fn from_toml(text: &str, base_dir: Option<PathBuf>) -> PyResult<PyScenario> {
        Scenario::from_run_file_str(text, "<string>", base_dir.as_deref())
            .map(|(inner, _)| PyScenario { inner })
            .map_err(error)
    }

    /// Names of the bundled scenarios.
    #[staticmethod]
    fn bundled_names() -> Vec<String> {
        bundled_names().iter().map(|s| s.to_string()).collect()
    }

    /// The TOML text the scenario was read from.
    #[getter]
    fn text(&self) -> String {
        self.inner.text.clone()
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// The drift settings as a dict (see `echoslam config --defaults`, `[drift]`).
    #[getter]
    fn drift<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, &serde_json::to_value(&self.inner.drift).map_err(error)?)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}, world {:?}, seed {})",
            self.inner.source, self.inner.world, self.inner.seed
        )
    }
}

/// What the simulation thread hands over.
enum Fed {
    Header(DatasetHeader),
    Frame(Frame),
}

/// The frames of a run as it is simulated (see `simulate`).
#[pyclass(name = "Simulation", module = "echoslam")]
pub struct PySimulation {
    header: DatasetHeader,
    /// Behind a mutex because Python objects may be shared between threads.
    frames: Mutex<Option<Receiver<Fed>>>,
    run: Option<JoinHandle<Result<RunSummary, String>>>,
    summary: Option<serde_json::Value>,
}

/// Frames a simulation may run ahead of its consumer.
const AHEAD_FRAMES: usize = 64;

/// Simulates a scenario on a background thread and returns an iterator over its frames, each a dict
/// (index, time_s, odometry, wheel_ticks, ground_truth, echoes: one float32 (channels, samples) array
/// per sensor). With `out`, the dataset is also written there, as `echoslam simulate` writes it.
/// Dropping the iterator stops the run.
#[pyfunction]
#[pyo3(signature = (scenario, out = None))]
pub fn simulate(
    py: Python<'_>,
    scenario: &PyScenario,
    out: Option<PathBuf>,
) -> PyResult<PySimulation> {
    let scenario = scenario.inner.clone();
    let (tx, rx) = sync_channel::<Fed>(AHEAD_FRAMES);
    let run = std::thread::spawn(move || -> Result<RunSummary, String> {
        let context = |e: &dyn std::fmt::Display| format!("simulating {}: {e}", scenario.source);
        scenario.validate().map_err(|e| context(&e))?;
        let world = runner::load_world(&scenario).map_err(|e| context(&e))?;
        let robot = runner::load_robot(&scenario).map_err(|e| context(&e))?;
        let mut feed = |fed: Feed| {
            let sent = match fed {
                Feed::Header(header) => tx.send(Fed::Header(header.clone())),
                Feed::Frame(frame) => tx.send(Fed::Frame(frame)),
            };
            if sent.is_ok() {
                ControlFlow::Continue(())
            } else {
                ControlFlow::Break(())
            }
        };
        let mut run = runner::ScenarioRun::new(&scenario).world(&world).robot(&robot);
        if let Some(dir) = out.as_deref() {
            run = run.out_dir(dir);
        }
        run.feed(&mut feed).run().map_err(|e| context(&e))
    });
    let (rx, first) = py.detach(move || {
        let first = rx.recv();
        (rx, first)
    });
    match first {
        Ok(Fed::Header(header)) => Ok(PySimulation {
            header,
            frames: Mutex::new(Some(rx)),
            run: Some(run),
            summary: None,
        }),
        _ => {
            drop(rx);
            let result = run
                .join()
                .map_err(|_| error("the simulation thread panicked"))?;
            Err(error(result.err().unwrap_or_else(|| {
                "the simulation ended before its header".to_string()
            })))
        }
    }
}

impl PySimulation {
    /// Closes the frame channel: the run stops at its next frame.
    fn close(&self) {
        if let Ok(mut frames) = self.frames.lock() {
            *frames = None;
        }
    }

    /// Waits for the run to end; its error, if any, becomes the exception.
    fn finish(&mut self, py: Python<'_>) -> PyResult<()> {
        self.close();
        if let Some(run) = self.run.take() {
            let result = py
                .detach(|| run.join())
                .map_err(|_| error("the simulation thread panicked"))?;
            let summary = result.map_err(error)?;
            self.summary = Some(summary.figures());
        }
        Ok(())
    }
}

#[pymethods]
impl PySimulation {
    /// The dataset header (a dict, as `header.json` without its record layout).
    #[getter]
    fn header<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, &serde_json::to_value(&self.header).map_err(error)?)
    }

    /// The run's summary (frames, distance, stop reason, ...) once every frame has been read; else None.
    #[getter]
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.summary.as_ref().map(|s| from_json(py, s)).transpose()
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let receiver = self
            .frames
            .lock()
            .map_err(|_| error("the frame channel is poisoned"))?
            .take();
        let next = match receiver {
            Some(rx) => {
                let (rx, next) = py.detach(move || {
                    let next = rx.recv().ok();
                    (rx, next)
                });
                *self
                    .frames
                    .lock()
                    .map_err(|_| error("the frame channel is poisoned"))? = Some(rx);
                next
            }
            None => None,
        };
        match next {
            Some(Fed::Frame(frame)) => frame_dict(py, &frame),
            Some(Fed::Header(_)) => Err(error("a second header in the frame stream")),
            None => {
                self.finish(py)?;
                Err(PyStopIteration::new_err(()))
            }
        }
    }
}

impl Drop for PySimulation {
    fn drop(&mut self) {
        // Closing the channel makes the run stop at its next frame; it is not waited for.
        self.close();
    }
}

/// Odometry drifted by the drift model: `odometry` (n, 3) increments dx_m, dy_m, dyaw_rad, or with
/// `wheel_ticks` (n, 2) cumulative encoder ticks, recomputed from them, exactly as `echoslam drift`
/// does for a dataset. `drift` is a dict or TOML text of `[drift]` fields (defaults for the rest);
/// `header` gives the wheel geometry (ticks_per_revolution, wheel_radius_m, track_m). Returns (n, 3).
#[pyfunction]
#[pyo3(signature = (odometry, drift, seed, header, wheel_ticks = None))]
pub fn drift_odometry<'py>(
    py: Python<'py>,
    odometry: PyReadonlyArray2<'py, f64>,
    drift: &Bound<'py, PyAny>,
    seed: u64,
    header: &Bound<'py, PyAny>,
    wheel_ticks: Option<PyReadonlyArray2<'py, i64>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let config: DriftConfig = if let Ok(text) = drift.extract::<String>() {
        toml::from_str(&text).map_err(|e| error(format!("drift: {e}")))?
    } else {
        serde_json::from_value(crate::to_json(drift)?).map_err(|e| error(format!("drift: {e}")))?
    };
    let header = crate::slam::header_from(header)?;
    let odometry = odometry.as_array();
    if odometry.ncols() != 3 {
        return Err(error(format!(
            "odometry: expected (n, 3) dx_m, dy_m, dyaw_rad, got {:?}",
            odometry.shape()
        )));
    }
    let ticks = wheel_ticks.as_ref().map(|t| t.as_array());
    if let Some(t) = &ticks {
        if t.ncols() != 2 || t.nrows() != odometry.nrows() {
            return Err(error(format!(
                "wheel_ticks: expected ({}, 2) cumulative ticks, got {:?}",
                odometry.nrows(),
                t.shape()
            )));
        }
    }
    let frames = (0..odometry.nrows())
        .map(|i| Frame {
            index: i as u64,
            time_s: i as f64,
            odometry: Odometry {
                dx_m: odometry[[i, 0]],
                dy_m: odometry[[i, 1]],
                dyaw_rad: odometry[[i, 2]],
            },
            wheel_ticks: ticks.as_ref().map(|t| [t[[i, 0]], t[[i, 1]]]),
            ground_truth: None::<Pose2>,
            mount_poses: Vec::new(),
            echoes: Vec::new(),
        })
        .collect();
    let motion = Dataset {
        header: DatasetHeader {
            sensors: Vec::new(),
            mounts: Vec::new(),
            ..header
        },
        frames,
    };
    let drifted = py
        .detach(|| reapply_drift(&motion, &config, seed))
        .map_err(error)?;
    let flat: Vec<f64> = drifted
        .frames
        .iter()
        .flat_map(|f| [f.odometry.dx_m, f.odometry.dy_m, f.odometry.dyaw_rad])
        .collect();
    Ok(Array2::from_shape_vec((drifted.frames.len(), 3), flat)
        .map_err(error)?
        .into_pyarray(py))
}
