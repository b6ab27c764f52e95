//! BatSLAM 2.0's dataset layout as a MATLAB v7 `.mat` file, both ways, for the binaural sonar.
//!
//! BatSLAM 2.0 (`sim/generate_dataset.m`, read by `batslam/dataset.py` with `scipy.io.loadmat`) stores
//! N pulses as: `gt_pose` [N × 3] (x, y, θ rad), `gt_delta` and `odom_delta` [N−1 × 3] (body-frame
//! increments, true and as odometry reports them), `t` [N], `lap` [N] (1-based route segment),
//! `echo_left` / `echo_right` [N × L] int16 with `echo_scale` [N] (sample = code × scale), a
//! `reflectors` struct and a `meta` struct (fs, speed_of_sound, call, max_range, odometry noise and
//! bias, lap_names, ...).
//!
//! Export writes every field its loader reads (no reflectors: our worlds are meshes, so that struct is
//! empty), with each row's scale the smallest power of two that holds its largest sample in int16: echoes
//! of an ADC of up to 16 bits with a power-of-two step are then stored exactly (the default sonar's
//! 12-bit codes are), and any loss is reported. An `echoslam` struct carries what the layout has no
//! place for (the header, the first frame's odometry, wheel ticks, mount poses), so that our dataset →
//! `.mat` → our dataset gives back the sonar's frames bit for bit. Import reads BatSLAM 2.0's files
//! (compressed or not) and ours.

use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use echoslam_slam::{Dataset, DatasetHeader, EchoBlock, Frame, Odometry, Pose2, Pose3, SensorInfo};
use indexmap::IndexMap;
use matrw::{MatFile, MatVariable, MatlabType, NumericArray, Structure};

/// What an export did to the echoes.
pub struct ExportReport {
    pub frames: usize,
    /// The sonar exported (its name in our header).
    pub sensor: String,
    /// Largest |stored − original| over every sample (0: exact).
    pub max_abs_error: f64,
}

// --- Building MATLAB variables --------------------------------------------------------------------

/// A rows × cols matrix from row-major values (MATLAB stores column-major).
fn matrix<T: Copy>(rows: usize, cols: usize, row_major: &[T], wrap: fn(Vec<T>) -> MatlabType) -> Result<MatVariable> {
    let mut column_major = Vec::with_capacity(rows * cols);
    for c in 0..cols {
        for r in 0..rows {
            column_major.push(row_major[r * cols + c]);
        }
    }
    Ok(MatVariable::NumericArray(
        NumericArray::new(vec![rows, cols], wrap(column_major), None).map_err(|e| anyhow!("{e:?}"))?,
    ))
}

fn column(values: &[f64]) -> Result<MatVariable> {
    matrix(values.len(), 1, values, MatlabType::F64)
}

fn scalar(value: f64) -> Result<MatVariable> {
    column(&[value])
}

/// A char row. Non-ASCII characters become `?`: the MAT-file writer sizes text by characters but
/// stores UTF-8 bytes. JSON goes through [`ascii_json`] instead, which keeps every character.
fn text(value: &str) -> Result<MatVariable> {
    let chars: Vec<char> = value.chars().map(|c| if c.is_ascii() { c } else { '?' }).collect();
    Ok(MatVariable::NumericArray(
        NumericArray::new(vec![1, chars.len()], MatlabType::UTF8(chars), None).map_err(|e| anyhow!("{e:?}"))?,
    ))
}

/// JSON with every non-ASCII character written as `\\uXXXX` escapes (UTF-16 surrogate pairs above
/// the BMP), which JSON readers turn back into the same text.
fn ascii_json(value: &impl serde::Serialize) -> Result<String> {
    let json = serde_json::to_string(value)?;
    let mut out = String::with_capacity(json.len());
    for c in json.chars() {
        if c.is_ascii() {
            out.push(c);
        } else {
            let mut units = [0u16; 2];
            for unit in c.encode_utf16(&mut units) {
                out.push_str(&format!("\\u{unit:04x}"));
            }
        }
    }
    Ok(out)
}

fn structure(fields: Vec<(&str, MatVariable)>) -> MatVariable {
    let map: IndexMap<String, MatVariable> = fields.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
    MatVariable::Structure(Structure::new(map))
}

// --- Reading MATLAB variables ----------------------------------------------------------------------

/// Dimensions and column-major values of a numeric variable, as f64.
fn numbers(var: &MatVariable, what: &str) -> Result<(Vec<usize>, Vec<f64>)> {
    let MatVariable::NumericArray(array) = var else { bail!("{what}: expected a numeric array") };
    let values: Vec<f64> = match array.numeric_type() {
        MatlabType::U8(v) => v.iter().map(|&x| x as f64).collect(),
        MatlabType::I8(v) => v.iter().map(|&x| x as f64).collect(),
        MatlabType::U16(v) => v.iter().map(|&x| x as f64).collect(),
        MatlabType::I16(v) => v.iter().map(|&x| x as f64).collect(),
        MatlabType::U32(v) => v.iter().map(|&x| x as f64).collect(),
        MatlabType::I32(v) => v.iter().map(|&x| x as f64).collect(),
        MatlabType::U64(v) => v.iter().map(|&x| x as f64).collect(),
        MatlabType::I64(v) => v.iter().map(|&x| x as f64).collect(),
        MatlabType::F32(v) => v.iter().map(|&x| x as f64).collect(),
        MatlabType::F64(v) => v.clone(),
        MatlabType::BOOL(v) => v.iter().map(|&x| f64::from(u8::from(x))).collect(),
        MatlabType::UTF8(_) | MatlabType::UTF16(_) => bail!("{what}: expected numbers, found text"),
    };
    Ok((array.dim.clone(), values))
}

/// An n × 3 matrix as rows (a vector of 3 values counts as one row).
fn triples(var: &MatVariable, what: &str) -> Result<Vec<[f64; 3]>> {
    let (dim, values) = numbers(var, what)?;
    let rows = values.len() / 3;
    if dim.len() != 2 || values.len() != rows * 3 || !(dim[1] == 3 || (dim[0] == 3 && dim[1] == 1)) {
        bail!("{what}: expected [n × 3], got {dim:?}");
    }
    Ok((0..rows).map(|r| std::array::from_fn(|c| values[c * rows + r])).collect())
}

/// A vector (either orientation).
fn vector(var: &MatVariable, what: &str) -> Result<Vec<f64>> {
    let (dim, values) = numbers(var, what)?;
    if dim.iter().filter(|&&d| d > 1).count() > 1 {
        bail!("{what}: expected a vector, got {dim:?}");
    }
    Ok(values)
}

/// A scalar struct's fields (a 1 × 1 struct array counts).
fn fields<'a>(var: &'a MatVariable, what: &str) -> Result<&'a IndexMap<String, MatVariable>> {
    match var {
        MatVariable::Structure(s) => Ok(&s.value),
        MatVariable::StructureArray(a) if a.value.len() == 1 => fields(&a.value[0], what),
        MatVariable::Compressed(c) => fields(&c.value, what),
        _ => bail!("{what}: expected a struct"),
    }
}

fn uncompressed(var: &MatVariable) -> &MatVariable {
    match var {
        MatVariable::Compressed(c) => uncompressed(&c.value),
        other => other,
    }
}

fn text_of(var: &MatVariable) -> Option<String> {
    match uncompressed(var) {
        MatVariable::NumericArray(a) => match a.numeric_type() {
            MatlabType::UTF8(c) | MatlabType::UTF16(c) => {
                // A char matrix is column-major: read it row by row.
                let (rows, cols) = (a.dim.first().copied().unwrap_or(1).max(1), c.len() / a.dim.first().copied().unwrap_or(1).max(1));
                Some((0..rows).map(|r| (0..cols).map(|k| c[k * rows + r]).collect::<String>()).collect::<Vec<_>>().join("\n"))
            }
            _ => None,
        },
        _ => None,
    }
}

// --- Export -----------------------------------------------------------------------------------------

/// The index of the sonar to export: `name`, or the first sonar with two channels.
fn pick_sonar(header: &DatasetHeader, name: Option<&str>) -> Result<usize> {
    let index = match name {
        Some(n) => header.sensors.iter().position(|s| s.name == n).ok_or_else(|| {
            anyhow!("--sensor {n}: the dataset has sensors {:?}", header.sensors.iter().map(|s| &s.name).collect::<Vec<_>>())
        })?,
        None => header.sensors.iter().position(|s| s.kind == "sonar" && s.channels == 2).ok_or_else(|| {
            anyhow!("BatSLAM 2.0's layout holds a binaural sonar (2 channels); the dataset has none (name one with --sensor)")
        })?,
    };
    let s = &header.sensors[index];
    if s.channels != 2 {
        bail!("sensor {}: BatSLAM 2.0's layout holds two channels (left, right), it has {}", s.name, s.channels);
    }
    Ok(index)
}

/// int16 codes and the scale of one echo row: the scale is the smallest power of two with
/// max|x| / scale ≤ 32767, so that samples on a power-of-two grid are stored exactly.
fn quantise(row: &[f32]) -> (Vec<i16>, f64, f64) {
    let peak = row.iter().fold(0.0f64, |m, &x| m.max(f64::from(x).abs()));
    if peak == 0.0 {
        return (vec![0; row.len()], 1.0, 0.0);
    }
    let scale = 2f64.powi((peak / 32767.0).log2().ceil() as i32);
    let mut error = 0.0f64;
    let codes = row
        .iter()
        .map(|&x| {
            let code = (f64::from(x) / scale).round().clamp(-32768.0, 32767.0);
            error = error.max((code * scale - f64::from(x)).abs());
            code as i16
        })
        .collect();
    (codes, scale, error)
}

/// Body-frame increment from pose `a` to pose `b`.
fn delta(a: &Pose2, b: &Pose2) -> [f64; 3] {
    let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
    let (s, c) = a.yaw_rad.sin_cos();
    let dyaw = (b.yaw_rad - a.yaw_rad + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    [c * dx + s * dy, -s * dx + c * dy, dyaw]
}

/// The sensor's call and the medium's speed, from the scenario the dataset was simulated from (none
/// for other datasets).
fn call_and_speed(header: &DatasetHeader, sensor: &str) -> Option<(Vec<f64>, f64)> {
    let text = header.provenance.get("scenario_toml")?.as_str()?;
    let (scenario, _) = echoslam_sim::scenario::Scenario::from_run_file_str(text, "provenance", None).ok()?;
    let i = (0..scenario.sensors.len()).find(|&i| scenario.sensor_name(i) == sensor)?;
    let config = echoslam_sim::runner::sensor_config(&scenario, i).ok()?;
    let call = config.pulses.first()?.sample(config.fs_hz).samples;
    Some((call, config.wave_speed_m_s()))
}

/// Writes `dataset`'s binaural sonar as BatSLAM 2.0's `.mat` (MATLAB v7, compressed) to `path`,
/// atomically: written beside it, read back and checked, then renamed over it.
pub fn export(dataset: &Dataset, sensor: Option<&str>, path: &Path) -> Result<ExportReport> {
    let header = &dataset.header;
    let k = pick_sonar(header, sensor)?;
    let info = &header.sensors[k];
    let n = dataset.frames.len();
    if n < 2 {
        bail!("the dataset has {n} frames: BatSLAM 2.0's layout needs at least 2 (it stores N − 1 increments)");
    }
    let truth: Vec<Pose2> = dataset
        .frames
        .iter()
        .map(|f| f.ground_truth.ok_or_else(|| anyhow!("frame {}: no ground truth (BatSLAM 2.0's layout needs gt_pose in every frame)", f.index)))
        .collect::<Result<_>>()?;
    let samples = info.samples;
    let (mut left, mut right, mut scales) = (Vec::with_capacity(n * samples), Vec::with_capacity(n * samples), Vec::with_capacity(n));
    let mut max_abs_error = 0.0f64;
    // int16 has no −0: the sign bits of zero samples go into the extras, one bit a sample.
    let mut negative_zeros = vec![0u8; (n * 2 * samples).div_ceil(8)];
    let mut any_negative_zero = false;
    for (i, f) in dataset.frames.iter().enumerate() {
        let block = &f.echoes[k];
        for (j, x) in block.data.iter().enumerate() {
            if *x == 0.0 && x.is_sign_negative() {
                let bit = i * 2 * samples + j;
                negative_zeros[bit / 8] |= 1 << (bit % 8);
                any_negative_zero = true;
            }
        }
        let (l, r) = block.data.split_at(samples);
        // One scale per pulse for both ears, as BatSLAM 2.0 stores it.
        let both: Vec<f32> = l.iter().chain(r).copied().collect();
        let (codes, scale, error) = quantise(&both);
        max_abs_error = max_abs_error.max(error);
        left.extend_from_slice(&codes[..samples]);
        right.extend_from_slice(&codes[samples..]);
        scales.push(scale);
    }
    let flat = |rows: &[[f64; 3]]| rows.iter().flatten().copied().collect::<Vec<f64>>();
    let gt_pose: Vec<[f64; 3]> = truth.iter().map(|p| [p.x_m, p.y_m, p.yaw_rad]).collect();
    let gt_delta: Vec<[f64; 3]> = truth.windows(2).map(|w| delta(&w[0], &w[1])).collect();
    let odom_delta: Vec<[f64; 3]> = dataset.frames[1..].iter().map(|f| [f.odometry.dx_m, f.odometry.dy_m, f.odometry.dyaw_rad]).collect();
    let times: Vec<f64> = dataset.frames.iter().map(|f| f.time_s).collect();

    let drift = header.provenance.get("drift");
    let drift_value = |key: &str| drift.and_then(|d| d.get(key)).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let b = drift_value("bias_factor");
    let (call, speed) = call_and_speed(header, &info.name).unwrap_or((Vec::new(), f64::NAN));
    let world = header.provenance.get("world").and_then(|v| v.as_str()).unwrap_or("");
    let meta = structure(vec![
        ("species", text("echoslam-sim")?),
        ("scene", text(world)?),
        ("fs", scalar(info.fs_hz)?),
        ("speed_of_sound", scalar(speed)?),
        ("max_range", scalar(if speed.is_finite() { 0.5 * speed * (info.t0_s + samples as f64 / info.fs_hz) } else { f64::NAN })?),
        ("call", matrix(1, call.len(), &call, MatlabType::F64)?),
        ("odom_sigma", matrix(1, 3, &[drift_value("forward_sigma_m_per_sqrt_m"), drift_value("lateral_sigma_m_per_sqrt_m"), drift_value("heading_sigma_deg_per_sqrt_m").to_radians()], MatlabType::F64)?),
        ("odom_bias_rot", scalar(b * drift_value("heading_bias_deg_per_m").to_radians())?),
        ("odom_bias_scale", scalar(b * drift_value("forward_scale_error"))?),
        ("seed", scalar(header.provenance.get("seed").and_then(|v| v.as_f64()).unwrap_or(f64::NAN))?),
        ("lap_names", text("run")?),
        ("t0", scalar(info.t0_s)?),
    ]);
    let empty3 = matrix(0, 3, &[] as &[f64], MatlabType::F64)?;
    let reflectors = structure(vec![
        ("position", empty3.clone()),
        ("type", text("")?),
        ("radius", column(&[])?),
        ("endpoint1", empty3.clone()),
        ("endpoint2", empty3),
        ("reflectivity", column(&[])?),
        ("has_signature", column(&[])?),
    ]);
    // What the layout has no place for, so that the round trip is exact.
    let sonar_only = DatasetHeader { sensors: vec![info.clone()], ..header.clone() };
    let ticks: Vec<i64> = dataset.frames.iter().flat_map(|f| f.wheel_ticks.unwrap_or([0, 0])).collect();
    let has_ticks: Vec<f64> = dataset.frames.iter().map(|f| f64::from(u8::from(f.wheel_ticks.is_some()))).collect();
    let mounts = header.mounts.len();
    let mount_poses: Vec<f64> = dataset
        .frames
        .iter()
        .flat_map(|f| {
            let mut row: Vec<f64> = f.mount_poses.iter().flat_map(|m| m.position_m.into_iter().chain(m.rotation_wxyz)).collect();
            row.resize(7 * mounts, f64::NAN);
            row
        })
        .collect();
    let has_mounts: Vec<f64> = dataset.frames.iter().map(|f| f64::from(u8::from(!f.mount_poses.is_empty()))).collect();
    let first = dataset.frames[0].odometry;
    let extras = structure(vec![
        ("header_json", text(&ascii_json(&sonar_only)?)?),
        ("first_odometry", matrix(1, 3, &[first.dx_m, first.dy_m, first.dyaw_rad], MatlabType::F64)?),
        ("first_index", scalar(dataset.frames[0].index as f64)?),
        ("wheel_ticks", matrix(n, 2, &ticks, MatlabType::I64)?),
        ("has_wheel_ticks", column(&has_ticks)?),
        ("mount_poses", matrix(n, 7 * mounts, &mount_poses, MatlabType::F64)?),
        ("has_mount_poses", column(&has_mounts)?),
        ("negative_zero_bits", if any_negative_zero { matrix(negative_zeros.len(), 1, &negative_zeros, MatlabType::U8)? } else { column(&[])? }),
    ]);
    let mut mat = MatFile::new();
    mat.insert("gt_pose", matrix(n, 3, &flat(&gt_pose), MatlabType::F64)?);
    mat.insert("gt_delta", matrix(n - 1, 3, &flat(&gt_delta), MatlabType::F64)?);
    mat.insert("odom_delta", matrix(n - 1, 3, &flat(&odom_delta), MatlabType::F64)?);
    mat.insert("t", column(&times)?);
    mat.insert("lap", column(&vec![1.0; n])?);
    mat.insert("echo_left", matrix(n, samples, &left, MatlabType::I16)?);
    mat.insert("echo_right", matrix(n, samples, &right, MatlabType::I16)?);
    mat.insert("echo_scale", column(&scales)?);
    mat.insert("reflectors", reflectors);
    mat.insert("meta", meta);
    mat.insert("echoslam", extras);

    let file_name = path.file_name().ok_or_else(|| anyhow!("{}: not a file path", path.display()))?;
    let tmp = path.with_file_name(format!(".{}.tmp-{}", file_name.to_string_lossy(), std::process::id()));
    let tmp_text = tmp.to_str().ok_or_else(|| anyhow!("{}: not a UTF-8 path", tmp.display()))?;
    let written = matrw::save_matfile_v7(tmp_text, mat, false)
        .map_err(|e| anyhow!("{e:?}"))
        .and_then(|()| compress_variables(&tmp))
        .and_then(|()| import(&tmp).map(|_| ()))
        .and_then(|()| std::fs::File::open(&tmp)?.sync_all().map_err(Into::into))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(Into::into));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e.context(format!("writing {}", path.display())));
    }
    Ok(ExportReport { frames: n, sensor: info.name.clone(), max_abs_error })
}

/// Rewrites an uncompressed MAT-file with every top-level variable zlib-compressed, as MATLAB's `-v7`
/// does (an miCOMPRESSED element around each miMATRIX element), the variables in parallel at zlib's
/// default level (the MAT-file writer's own compression is level 9, ten times slower for 1 % less).
fn compress_variables(path: &Path) -> Result<()> {
    use flate2::write::ZlibEncoder;
    use rayon::prelude::*;
    use std::io::Write as _;
    const MI_COMPRESSED: u32 = 15;
    let bytes = std::fs::read(path)?;
    if bytes.len() < 128 {
        bail!("{}: shorter than a MAT-file header", path.display());
    }
    let mut elements = Vec::new();
    let mut at = 128;
    while at + 8 <= bytes.len() {
        let size = u32::from_le_bytes(bytes[at + 4..at + 8].try_into().expect("4 bytes")) as usize;
        let end = at + 8 + size.div_ceil(8) * 8;
        if end > bytes.len() {
            bail!("{}: element at byte {at} runs past the end", path.display());
        }
        elements.push(&bytes[at..end.min(at + 8 + size)]);
        at = end;
    }
    let compressed: Vec<Vec<u8>> = elements
        .par_iter()
        .map(|element| -> std::io::Result<Vec<u8>> {
            let mut zlib = ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            zlib.write_all(element)?;
            zlib.finish()
        })
        .collect::<std::io::Result<_>>()?;
    let mut out = Vec::with_capacity(128 + compressed.iter().map(|c| c.len() + 8).sum::<usize>());
    out.extend_from_slice(&bytes[..128]);
    for data in &compressed {
        let size = u32::try_from(data.len()).map_err(|_| anyhow!("a compressed variable exceeds 4 GB"))?;
        out.extend_from_slice(&MI_COMPRESSED.to_le_bytes());
        out.extend_from_slice(&size.to_le_bytes());
        out.extend_from_slice(data);
    }
    std::fs::write(path, out)?;
    Ok(())
}

// --- Import -----------------------------------------------------------------------------------------

/// Makes a MAT-file header readable by the MAT-file reader, without changing what it says: the text
/// field is informational (scipy writes `MATLAB 5.0 MAT-file Platform: ...`, MATLAB `MATLAB 5.0
/// MAT-file, Platform: ...`, and the reader wants the comma), and a subsystem offset of all spaces
/// means none (the reader takes it for an offset).
fn normalise_header(bytes: &mut [u8]) {
    const TEXT: &[u8] = b"MATLAB 5.0 MAT-file";
    if bytes.len() >= 128 && bytes.starts_with(TEXT) && &bytes[TEXT.len()..TEXT.len() + 2] != b", " {
        bytes[TEXT.len()..TEXT.len() + 2].copy_from_slice(b", ");
    }
    if bytes.len() >= 128 && bytes[116..124].iter().all(|&b| b == b' ') {
        bytes[116..124].fill(0);
    }
}

/// Reads a BatSLAM 2.0 `.mat` dataset (or one exported here) as our dataset: one sonar (left, right),
/// ground truth, odometry (frame 0's increment zero unless the file carries ours), echoes = code × scale.
pub fn import(path: &Path) -> Result<Dataset> {
    // The reader can panic on malformed input: that is an error about the file, not a crash (and its
    // panic message is not printed).
    let mut bytes = echoslam_numerics::input::read(path).with_context(|| format!("reading {}", path.display()))?;
    normalise_header(&mut bytes);
    let quiet = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let loaded = std::panic::catch_unwind(|| matrw::load_matfile_from_u8(&bytes));
    std::panic::set_hook(quiet);
    let mat = loaded
        .map_err(|_| anyhow!("{}: not a readable MAT-file (malformed)", path.display()))?
        .map_err(|e| anyhow!("{}: not a readable MAT-file: {e:?}", path.display()))?;
    let var = |name: &str| -> Result<&MatVariable> {
        let v = mat.iter().find(|(k, _)| k.as_str() == name).map(|(_, v)| v);
        v.map(uncompressed).ok_or_else(|| anyhow!("{}: no variable {name:?} (BatSLAM 2.0's layout)", path.display()))
    };
    let at = |what: &str| format!("{}: {what}", path.display());
    let gt = triples(var("gt_pose")?, &at("gt_pose"))?;
    let n = gt.len();
    let odom = triples(var("odom_delta")?, &at("odom_delta"))?;
    if odom.len() + 1 != n {
        bail!("{}: odom_delta has {} rows, gt_pose {n}: expected N − 1", path.display(), odom.len());
    }
    let times = vector(var("t")?, &at("t"))?;
    if times.len() != n {
        bail!("{}: t has {} values, gt_pose {n} rows", path.display(), times.len());
    }
    let scales = vector(var("echo_scale")?, &at("echo_scale"))?;
    let ears: Vec<(Vec<usize>, Vec<f64>)> = ["echo_left", "echo_right"].iter().map(|e| numbers(var(e)?, &at(e))).collect::<Result<_>>()?;
    let samples = ears[0].0.get(1).copied().unwrap_or(0);
    for ((dim, _), name) in ears.iter().zip(["echo_left", "echo_right"]) {
        if dim.len() != 2 || dim[0] != n || dim[1] != samples || samples == 0 {
            bail!("{}: {name} is {dim:?}, expected [{n} × L] with L the same for both ears", path.display());
        }
    }
    if scales.len() != n || scales.iter().any(|s| !s.is_finite()) {
        bail!("{}: echo_scale: expected {n} finite values", path.display());
    }
    let meta = fields(var("meta")?, &at("meta"))?;
    let meta_number = |key: &str| meta.get(key).and_then(|v| vector(uncompressed(v), key).ok()).and_then(|v| v.first().copied());
    let fs_hz = meta_number("fs").ok_or_else(|| anyhow!("{}: meta.fs: no sample rate", path.display()))?;
    if !(fs_hz.is_finite() && fs_hz > 0.0) {
        bail!("{}: meta.fs: expected a sample rate > 0, got {fs_hz}", path.display());
    }
    let extras = var("echoslam").ok().map(|v| fields(v, "echoslam")).transpose()?;
    let header = match extras.and_then(|e| e.get("header_json")).and_then(text_of) {
        Some(json) => serde_json::from_str::<DatasetHeader>(&json).with_context(|| at("echoslam.header_json"))?,
        None => {
            let mut h = DatasetHeader::new(
                vec![SensorInfo {
                    name: "sonar".to_string(),
                    kind: "sonar".to_string(),
                    fs_hz,
                    t0_s: meta_number("t0").unwrap_or(0.0),
                    channels: 2,
                    samples,
                    channel_labels: vec!["left".to_string(), "right".to_string()],
                    channel_centre_hz: vec![0.0, 0.0],
                    mount: String::new(),
                    unit: "relative (BatSLAM 2.0 echo units)".to_string(),
                    adc_step: 0.0,
                }],
                Vec::new(),
            );
            h.provenance = serde_json::json!({
                "converted_from": path.display().to_string(),
                "format": "BatSLAM 2.0 .mat",
                "speed_of_sound": meta_number("speed_of_sound"),
                "seed": meta_number("seed"),
            });
            h
        }
    };
    header.validate().with_context(|| at("header"))?;
    if header.sensors.len() != 1 || header.sensors[0].samples != samples || header.sensors[0].channels != 2 {
        bail!("{}: echoslam.header_json does not describe the file's two ears of {samples} samples", path.display());
    }
    let extra = |key: &str| extras.and_then(|e| e.get(key)).map(uncompressed);
    let first_odometry = match extra("first_odometry") {
        Some(v) => triples(v, "echoslam.first_odometry")?.first().copied().unwrap_or([0.0; 3]),
        None => [0.0; 3],
    };
    let first_index = extra("first_index").and_then(|v| vector(v, "first_index").ok()).and_then(|v| v.first().copied()).unwrap_or(0.0) as u64;
    let ticks = match (extra("wheel_ticks"), extra("has_wheel_ticks")) {
        (Some(MatVariable::NumericArray(a)), Some(has)) => match a.numeric_type() {
            MatlabType::I64(v) if v.len() == 2 * n => {
                let has = vector(has, "has_wheel_ticks")?;
                (0..n).map(|i| (has.get(i) == Some(&1.0)).then(|| [v[i], v[n + i]])).collect()
            }
            _ => vec![None; n],
        },
        _ => vec![None; n],
    };
    let mounts = header.mounts.len();
    let mount_poses: Vec<Vec<Pose3>> = match (extra("mount_poses"), extra("has_mount_poses")) {
        (Some(v), Some(has)) if mounts > 0 => {
            let (_, values) = numbers(v, "mount_poses")?;
            let has = vector(has, "has_mount_poses")?;
            (0..n)
                .map(|i| {
                    if has.get(i) != Some(&1.0) {
                        return Vec::new();
                    }
                    let get = |c: usize| values[c * n + i];
                    (0..mounts)
                        .map(|m| Pose3 {
                            position_m: [get(7 * m), get(7 * m + 1), get(7 * m + 2)],
                            rotation_wxyz: [get(7 * m + 3), get(7 * m + 4), get(7 * m + 5), get(7 * m + 6)],
                        })
                        .collect()
                })
                .collect()
        }
        _ => vec![Vec::new(); n],
    };
    let negative_zeros: Vec<u8> = match extra("negative_zero_bits") {
        Some(MatVariable::NumericArray(a)) => match a.numeric_type() {
            MatlabType::U8(bits) if bits.len() == (n * 2 * samples).div_ceil(8) => bits.clone(),
            _ => Vec::new(),
        },
        _ => Vec::new(),
    };
    let negative = |bit: usize| negative_zeros.get(bit / 8).is_some_and(|b| b & (1 << (bit % 8)) != 0);
    let (left, right) = (&ears[0].1, &ears[1].1);
    let frames = (0..n)
        .map(|i| {
            let o = if i == 0 { first_odometry } else { odom[i - 1] };
            let mut data = Vec::with_capacity(2 * samples);
            // Column-major [N × L]: sample j of row i at j·N + i.
            data.extend((0..samples).map(|j| (left[j * n + i] * scales[i]) as f32));
            data.extend((0..samples).map(|j| (right[j * n + i] * scales[i]) as f32));
            if !negative_zeros.is_empty() {
                for (j, x) in data.iter_mut().enumerate() {
                    if *x == 0.0 && negative(i * 2 * samples + j) {
                        *x = -0.0;
                    }
                }
            }
            Frame {
                index: first_index + i as u64,
                time_s: times[i],
                odometry: Odometry { dx_m: o[0], dy_m: o[1], dyaw_rad: o[2] },
                wheel_ticks: ticks[i],
                ground_truth: Some(Pose2 { x_m: gt[i][0], y_m: gt[i][1], yaw_rad: gt[i][2] }),
                mount_poses: mount_poses[i].clone(),
                echoes: vec![EchoBlock { channels: 2, samples, data }],
            }
        })
        .collect();
    Ok(Dataset { header, frames })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn power_of_two_scales_store_adc_codes_exactly() {
        // 12-bit codes on a 2^-10 grid, as the default sonar's ADC makes them.
        let row: Vec<f32> = (-2048..2048).step_by(7).map(|c| c as f32 * 2f32.powi(-10)).collect();
        let (codes, scale, error) = quantise(&row);
        assert_eq!(error, 0.0);
        assert!(codes.iter().zip(&row).all(|(&c, &x)| (f64::from(c) * scale) as f32 == x));
        // Values off the grid are rounded, and the loss is reported.
        let (_, _, error) = quantise(&[0.1, -0.3, 1.0 / 3.0]);
        assert!(error > 0.0 && error < 1e-5, "{error}");
        assert_eq!(quantise(&[0.0; 4]).2, 0.0);
    }

    #[test]
    fn deltas_are_body_frame_increments() {
        let a = Pose2 { x_m: 1.0, y_m: 2.0, yaw_rad: std::f64::consts::FRAC_PI_2 };
        let b = Pose2 { x_m: 1.0, y_m: 3.0, yaw_rad: std::f64::consts::PI };
        let d = delta(&a, &b);
        assert!((d[0] - 1.0).abs() < 1e-12 && d[1].abs() < 1e-12 && (d[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
