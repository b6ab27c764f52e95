//! `Slam` (the SLAM core stepped frame by frame), `evaluate` (trajectory errors as in `metrics.json`)
//! and `write_dataset`, with frames as dicts of numpy arrays.

use std::path::PathBuf;

use echoslam_slam::eval::{evaluate_trajectory, StampedPose2, TrajectoryEvalConfig};
use echoslam_slam::{
    DatasetHeader, DatasetWriter, EchoBlock, Frame, Odometry, Pose2, Pose3, Slam, SlamConfig,
};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::{error, from_json, to_json};

/// A dataset header from a dict or JSON text: `Simulation.header`, or `header.json` as read (its
/// `format` and `record_layout` entries, which the header implies, are set aside).
pub(crate) fn header_from(value: &Bound<'_, PyAny>) -> PyResult<DatasetHeader> {
    let mut json = to_json(value)?;
    if let Some(map) = json.as_object_mut() {
        map.remove("format");
        map.remove("record_layout");
    }
    let header: DatasetHeader =
        serde_json::from_value(json).map_err(|e| error(format!("header: {e}")))?;
    header
        .validate()
        .map_err(|e| error(format!("header: {e}")))?;
    Ok(header)
}

/// A frame as a dict: index, time_s, odometry (3,), wheel_ticks (2,) or None, ground_truth (3,) or
/// None, mount_poses (mounts, 7), echoes (one float32 (channels, samples) array per sensor).
pub(crate) fn frame_dict<'py>(py: Python<'py>, frame: &Frame) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("index", frame.index)?;
    d.set_item("time_s", frame.time_s)?;
    let o = frame.odometry;
    d.set_item(
        "odometry",
        Array1::from_vec(vec![o.dx_m, o.dy_m, o.dyaw_rad]).into_pyarray(py),
    )?;
    d.set_item(
        "wheel_ticks",
        frame
            .wheel_ticks
            .map(|t| Array1::from_vec(t.to_vec()).into_pyarray(py)),
    )?;
    d.set_item(
        "ground_truth",
        frame
            .ground_truth
            .map(|g| Array1::from_vec(vec![g.x_m, g.y_m, g.yaw_rad]).into_pyarray(py)),
    )?;
    let mounts: Vec<f64> = frame
        .mount_poses
        .iter()
        .flat_map(|m| m.position_m.into_iter().chain(m.rotation_wxyz))
        .collect();
    d.set_item(
        "mount_poses",
        Array2::from_shape_vec((frame.mount_poses.len(), 7), mounts)
            .map_err(error)?
            .into_pyarray(py),
    )?;
    let echoes = PyList::empty(py);
    for block in &frame.echoes {
        echoes.append(
            Array2::from_shape_vec((block.channels, block.samples), block.data.clone())
                .map_err(error)?
                .into_pyarray(py),
        )?;
    }
    d.set_item("echoes", echoes)?;
    Ok(d)
}

/// Three finite numbers from a sequence or array.
fn triple(value: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; 3]> {
    let v: Vec<f64> = value
        .extract()
        .map_err(|_| error(format!("{what}: expected 3 numbers")))?;
    match v.as_slice() {
        [a, b, c] => Ok([*a, *b, *c]),
        _ => Err(error(format!(
            "{what}: expected 3 numbers, got {}",
            v.len()
        ))),
    }
}

/// Echo blocks from a list of (channels, samples) arrays (or 1-D arrays of one channel).
fn echo_blocks(echoes: &Bound<'_, PyAny>) -> PyResult<Vec<EchoBlock>> {
    let mut blocks = Vec::new();
    for (k, item) in echoes.try_iter()?.enumerate() {
        let item = item?;
        let array: PyReadonlyArray2<f32> = match item.extract() {
            Ok(a) => a,
            Err(_) => {
                let one: PyReadonlyArray1<f32> = item.extract().map_err(|_| {
                    error(format!(
                        "echoes[{k}]: expected a float32 array (channels, samples)"
                    ))
                })?;
                let data = one.as_array().to_vec();
                blocks.push(EchoBlock {
                    channels: 1,
                    samples: data.len(),
                    data,
                });
                continue;
            }
        };
        let a = array.as_array();
        blocks.push(EchoBlock {
            channels: a.nrows(),
            samples: a.ncols(),
            data: a.iter().copied().collect(),
        });
    }
    Ok(blocks)
}

/// A frame from a dict (the keys of [`frame_dict`]; wheel_ticks, ground_truth and mount_poses optional).
pub(crate) fn frame_from(d: &Bound<'_, PyAny>) -> PyResult<Frame> {
    let get = |key: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
        match d.get_item(key) {
            Ok(v) if !v.is_none() => Ok(Some(v)),
            Ok(_) => Ok(None),
            Err(e) if e.is_instance_of::<pyo3::exceptions::PyKeyError>(d.py()) => Ok(None),
            Err(e) => Err(e),
        }
    };
    let required = |key: &str| get(key)?.ok_or_else(|| error(format!("frame: no {key:?}")));
    let index: u64 = required("index")?
        .extract()
        .map_err(|_| error("frame: index: expected an integer ≥ 0"))?;
    let what = |key: &str| format!("frame {index}: {key}");
    let time_s: f64 = required("time_s")?
        .extract()
        .map_err(|_| error(what("time_s")))?;
    let [dx_m, dy_m, dyaw_rad] = triple(&required("odometry")?, &what("odometry"))?;
    let wheel_ticks = match get("wheel_ticks")? {
        Some(t) => {
            let v: Vec<i64> = t
                .extract()
                .map_err(|_| error(what("wheel_ticks: expected 2 integers")))?;
            Some(
                <[i64; 2]>::try_from(v)
                    .map_err(|_| error(what("wheel_ticks: expected 2 integers")))?,
            )
        }
        None => None,
    };
    let ground_truth = match get("ground_truth")? {
        Some(g) => {
            let [x_m, y_m, yaw_rad] = triple(&g, &what("ground_truth"))?;
            Some(Pose2 { x_m, y_m, yaw_rad })
        }
        None => None,
    };
    let mount_poses = match get("mount_poses")? {
        Some(m) => {
            let m: PyReadonlyArray2<f64> = m
                .extract()
                .map_err(|_| error(what("mount_poses: expected (mounts, 7)")))?;
            let m = m.as_array();
            if m.nrows() > 0 && m.ncols() != 7 {
                return Err(error(what(
                    "mount_poses: expected (mounts, 7) x, y, z, qw, qx, qy, qz",
                )));
            }
            m.rows()
                .into_iter()
                .map(|r| Pose3 {
                    position_m: [r[0], r[1], r[2]],
                    rotation_wxyz: [r[3], r[4], r[5], r[6]],
                })
                .collect()
        }
        None => Vec::new(),
    };
    let echoes = match get("echoes")? {
        Some(e) => echo_blocks(&e).map_err(|e| error(format!("frame {index}: {e}")))?,
        None => Vec::new(),
    };
    Ok(Frame {
        index,
        time_s,
        odometry: Odometry {
            dx_m,
            dy_m,
            dyaw_rad,
        },
        wheel_ticks,
        ground_truth,
        mount_poses,
        echoes,
    })
}

/// The SLAM core (front-end, local views, pose cells, experience maps), stepped one frame at a time.
#[pyclass(name = "Slam", module = "echoslam")]
pub struct PySlam {
    inner: Slam,
    header: DatasetHeader,
    next_index: u64,
}

#[pymethods]
impl PySlam {
    /// A pipeline for frames of the sensors in `header` (a dict or JSON text: `Simulation.header`,
    /// `Dataset.header` or a `header.json`), configured by TOML text as `echoslam slam --config`
    /// reads it (empty: the defaults).
    #[new]
    #[pyo3(signature = (header, config = ""))]
    fn new(header: &Bound<'_, PyAny>, config: &str) -> PyResult<PySlam> {
        let header = header_from(header)?;
        let config: SlamConfig =
            toml::from_str(config).map_err(|e| error(format!("config: {e}")))?;
        config
            .validate()
            .map_err(|e| error(format!("config: {e}")))?;
        let inner = Slam::new(&config, &header).map_err(error)?;
        Ok(PySlam {
            inner,
            header,
            next_index: 0,
        })
    }

    /// Restores a pipeline saved with `save`.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PySlam> {
        let inner = Slam::load(&path).map_err(error)?;
        let header = inner.header().cloned().ok_or_else(|| {
            error(format!(
                "{}: the state has no dataset header",
                path.display()
            ))
        })?;
        Ok(PySlam {
            inner,
            header,
            next_index: 0,
        })
    }

    /// Writes the whole state to `path` (versioned JSON, written atomically).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.inner.save(&path).map_err(error)
    }

    /// One frame: the odometry increment since the last frame (dx_m forward, dy_m left, dyaw_rad, in
    /// the last frame's body frame) and one echo array per sensor of the header, in header order.
    /// Returns the estimate as a dict, the same as `echoslam slam --stream` prints. `time_s` defaults to
    /// the frame index, `index` to the next one.
    #[pyo3(signature = (odometry, echoes, time_s = None, index = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        odometry: &Bound<'py, PyAny>,
        echoes: &Bound<'py, PyAny>,
        time_s: Option<f64>,
        index: Option<u64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let index = index.unwrap_or(self.next_index);
        let [dx_m, dy_m, dyaw_rad] = triple(odometry, &format!("frame {index}: odometry"))?;
        let frame = Frame {
            index,
            time_s: time_s.unwrap_or(index as f64),
            odometry: Odometry {
                dx_m,
                dy_m,
                dyaw_rad,
            },
            wheel_ticks: None,
            ground_truth: None,
            mount_poses: Vec::new(),
            echoes: echo_blocks(echoes).map_err(|e| error(format!("frame {index}: {e}")))?,
        };
        self.step_one(py, &frame)
    }

    /// One frame given as a dict (a frame of `simulate` or `Dataset.frames`).
    fn step_frame<'py>(
        &mut self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let frame = frame_from(frame)?;
        self.step_one(py, &frame)
    }

    /// Ends the run: undoes the provisional loop closures no later closure confirmed, so that `map` and
    /// `map_trajectory` give the finished map. Returns the undone closures as a list of event dicts.
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let events = self.inner.finish();
        from_json(py, &serde_json::to_value(&events).map_err(error)?)
    }

    /// Each frame's pose in the final map (its experience's relaxed pose ⊕ odometry since): (frames, 3).
    fn map_trajectory<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let poses = self.inner.map_trajectory();
        let flat: Vec<f64> = poses
            .iter()
            .flat_map(|p| [p.x_m, p.y_m, p.yaw_rad])
            .collect();
        Ok(Array2::from_shape_vec((poses.len(), 3), flat)
            .map_err(error)?
            .into_pyarray(py))
    }

    /// The experience map: nodes (id, pose, view, time), edges and loop closures, as a dict.
    fn map<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, &serde_json::to_value(self.inner.map()).map_err(error)?)
    }

    /// The dataset header the pipeline reads frames of.
    #[getter]
    fn header<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, &serde_json::to_value(&self.header).map_err(error)?)
    }
}

impl PySlam {
    fn step_one<'py>(&mut self, py: Python<'py>, frame: &Frame) -> PyResult<Bound<'py, PyAny>> {
        let inner = &mut self.inner;
        let estimate = py.detach(|| inner.step(frame)).map_err(error)?;
        self.next_index = frame.index + 1;
        from_json(py, &serde_json::to_value(&estimate).map_err(error)?)
    }
}

/// (n, 4) rows of time_s, x_m, y_m, yaw_rad as stamped poses.
fn stamped(array: &PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Vec<StampedPose2>> {
    let a = array.as_array();
    if a.ncols() != 4 {
        return Err(error(format!(
            "{what}: expected (n, 4) time_s, x_m, y_m, yaw_rad, got {:?}",
            a.shape()
        )));
    }
    Ok(a.rows()
        .into_iter()
        .map(|r| StampedPose2 {
            time_s: r[0],
            pose: Pose2 {
                x_m: r[1],
                y_m: r[2],
                yaw_rad: r[3],
            },
        })
        .collect())
}

/// Absolute trajectory errors of `estimate` against `reference` ((n, 4) arrays of time_s, x_m, y_m,
/// yaw_rad), matched by time and rigidly aligned as for `metrics.json`: a dict with the same keys
/// (mean_position_error_m, rmse_position_error_m, ...).
#[pyfunction]
pub fn evaluate<'py>(
    py: Python<'py>,
    estimate: PyReadonlyArray2<'py, f64>,
    reference: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let (estimate, reference) = (
        stamped(&estimate, "estimate")?,
        stamped(&reference, "reference")?,
    );
    let evaluation = evaluate_trajectory(&estimate, &reference, &TrajectoryEvalConfig::default())
        .map_err(error)?;
    from_json(
        py,
        &serde_json::to_value(&evaluation.errors).map_err(error)?,
    )
}

/// Odometry dead reckoning: the increments (n, 3) dx_m, dy_m, dyaw_rad, each in the previous body
/// frame, composed from `start` (x_m, y_m, yaw_rad; default the origin) into (n, 3) poses, exactly as
/// the odometry trajectory of `metrics.json` and `odometry.tum` is made.
#[pyfunction]
#[pyo3(signature = (odometry, start = (0.0, 0.0, 0.0)))]
pub fn dead_reckoning<'py>(
    py: Python<'py>,
    odometry: PyReadonlyArray2<'py, f64>,
    start: (f64, f64, f64),
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let o = odometry.as_array();
    if o.ncols() != 3 {
        return Err(error(format!(
            "odometry: expected (n, 3) dx_m, dy_m, dyaw_rad, got {:?}",
            o.shape()
        )));
    }
    let frames: Vec<Frame> = o
        .rows()
        .into_iter()
        .enumerate()
        .map(|(i, r)| Frame {
            index: i as u64,
            time_s: i as f64,
            odometry: Odometry {
                dx_m: r[0],
                dy_m: r[1],
                dyaw_rad: r[2],
            },
            wheel_ticks: None,
            ground_truth: None,
            mount_poses: Vec::new(),
            echoes: Vec::new(),
        })
        .collect();
    let poses = echoslam_slam::eval::dead_reckoning(
        &frames,
        Pose2 {
            x_m: start.0,
            y_m: start.1,
            yaw_rad: start.2,
        },
    );
    let flat: Vec<f64> = poses
        .iter()
        .flat_map(|p| [p.pose.x_m, p.pose.y_m, p.pose.yaw_rad])
        .collect();
    Ok(Array2::from_shape_vec((poses.len(), 3), flat)
        .map_err(error)?
        .into_pyarray(py))
}

/// Writes a dataset (`header.json` + `frames.bin`) to the new folder `path` from a header (dict or
/// JSON text) and an iterable of frame dicts, each validated against the header; returns the count.
#[pyfunction]
pub fn write_dataset(
    path: PathBuf,
    header: &Bound<'_, PyAny>,
    frames: &Bound<'_, PyAny>,
) -> PyResult<u64> {
    let header = header_from(header)?;
    let mut writer = DatasetWriter::create(&path, &header).map_err(error)?;
    for frame in frames.try_iter()? {
        writer.append(&frame_from(&frame?)?).map_err(error)?;
    }
    writer.finish().map_err(error)
}
