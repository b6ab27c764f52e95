//! SOFA files (AES69) as measured patterns: an ear's HRIR/ERTF or an antenna's directivity, read as a
//! [`MeasuredPattern`] and interpolated between the measured directions like any measured grid.
//!
//! Read: `SimpleFreeFieldHRIR` (and any convention with `Data.IR` and `Data.SamplingRate`: each impulse
//! response becomes its DFT at the bins k·fs/N, with `Data.Delay` samples as a linear phase) and
//! `SimpleFreeFieldHRTF` (`Data.Real`, `Data.Imag` at the frequencies `N`, Hz). The directions are
//! `SourcePosition` (spherical: azimuth, elevation in degrees; or cartesian), one receiver's column of the
//! data (`receiver`: 0 the left ear of a binaural file). An antenna or loudspeaker in
//! `FreeFieldDirectivityTF` has its directions in `ReceiverPosition` (the microphones around it) and
//! `receiver` picks the measurement (M) instead. The directions must form an azimuth × elevation grid; the
//! poles may hold one direction each (it then stands for every azimuth there), and a grid that goes round
//! in azimuth is closed across ±180°. The file is read through the input budget (`numerics::input`).

use std::path::Path as FsPath;

use rustfft::num_complex::Complex64;

use super::{MeasuredPattern, PatternError};

/// Directions closer than this in azimuth or elevation are one grid line, degrees.
const GRID_TOLERANCE_DEG: f64 = 1e-6;

/// Reads receiver `receiver` of the SOFA file `file` as a measured pattern.
pub fn read(file: &FsPath, receiver: usize, outside_gain_db: f64) -> Result<MeasuredPattern, PatternError> {
    let bytes = echoslam_numerics::input::read(file).map_err(|source| PatternError::Io { file: file.to_path_buf(), source })?;
    // The HDF5 reader is another crate's parser of user bytes: should it panic on a damaged file, that is
    // this file's error, not the program's end.
    std::panic::catch_unwind(|| read_bytes(file, bytes, receiver, outside_gain_db)).unwrap_or_else(|_| {
        Err(PatternError::GridShape { file: file.to_path_buf(), message: "not a readable SOFA (HDF5) file (malformed)".into() })
    })
}

fn read_bytes(file: &FsPath, bytes: Vec<u8>, receiver: usize, outside_gain_db: f64) -> Result<MeasuredPattern, PatternError> {
    let shape_error = |message: String| PatternError::GridShape { file: file.to_path_buf(), message };
    let h5 = hdf5_reader::Hdf5File::from_vec(bytes).map_err(|e| shape_error(format!("not a SOFA (HDF5) file: {e}")))?;
    let array = |name: &str| -> Result<(Vec<usize>, Vec<f64>), PatternError> {
        let dataset = h5.dataset(name).map_err(|e| shape_error(format!("no variable `{name}`: {e}")))?;
        let shape = dataset.shape().iter().map(|&n| n as usize).collect();
        let values = dataset.read_array::<f64>().map_err(|e| shape_error(format!("`{name}`: {e}")))?;
        Ok((shape, values.iter().copied().collect()))
    };
    let convention = h5.root_group().ok().and_then(|g| g.attribute("SOFAConventions").ok()).and_then(|a| a.read_string().ok());
    let directivity = convention.as_deref() == Some("FreeFieldDirectivityTF");
    let position_name = if directivity { "ReceiverPosition" } else { "SourcePosition" };
    let (position_shape, positions) = array(position_name)?;
    if position_shape.len() < 2 || position_shape[1] != 3 || position_shape[2..].iter().any(|&n| n != 1) {
        return Err(shape_error(format!("`{position_name}` is {position_shape:?}, expected [directions, 3]")));
    }
    let cartesian = h5
        .dataset(position_name)
        .ok()
        .and_then(|d| d.attribute("Type").ok())
        .and_then(|a| a.read_string().ok())
        .is_some_and(|t| t.eq_ignore_ascii_case("cartesian"));
    let directions: Vec<(f64, f64)> = positions
        .chunks_exact(3)
        .map(|p| match cartesian {
            true => (p[1].atan2(p[0]).to_degrees(), p[2].atan2(p[0].hypot(p[1])).to_degrees()),
            false => (p[0], p[1]),
        })
        .collect();
    let m = directions.len();

    // Each direction's complex response at the grid frequencies.
    let (frequencies, responses): (Vec<f64>, Vec<Vec<Complex64>>) = if h5.dataset("Data.IR").is_ok() {
        let (shape, ir) = array("Data.IR")?;
        let (_, rates) = array("Data.SamplingRate")?;
        let fs = rates.first().copied().filter(|f| f.is_finite() && *f > 0.0 && rates.iter().all(|r| r == f));
        let fs = fs.ok_or_else(|| shape_error(format!("`Data.SamplingRate` {rates:?}: one rate > 0 expected")))?;
        let (r, n) = data_shape(&shape, m, receiver, "Data.IR").map_err(shape_error)?;
        let delays = h5.dataset("Data.Delay").is_ok().then(|| array("Data.Delay")).transpose()?;
        let delay = |i: usize| -> f64 {
            let Some((shape, d)) = &delays else { return 0.0 };
            let rows = shape.first().copied().unwrap_or(1);
            let cols = shape.get(1).copied().unwrap_or(1);
            let row = if rows == m { i } else { 0 };
            let col = if cols == r { receiver } else { 0 };
            d.get(row * cols + col).copied().unwrap_or(0.0)
        };
        let mut planner = realfft::RealFftPlanner::<f64>::new();
        let fft = planner.plan_fft_forward(n);
        let bins = n / 2 + 1;
        let frequencies = (0..bins).map(|k| k as f64 * fs / n as f64).collect();
        let mut responses = Vec::with_capacity(m);
        for i in 0..m {
            let start = (i * r + receiver) * n;
            let mut input = ir[start..start + n].to_vec();
            let mut spectrum = fft.make_output_vec();
            fft.process(&mut input, &mut spectrum).map_err(|e| shape_error(format!("`Data.IR`: {e}")))?;
            let d = delay(i);
            responses.push(
                spectrum
                    .iter()
                    .enumerate()
                    .map(|(k, s)| s * Complex64::from_polar(1.0, -std::f64::consts::TAU * k as f64 * d / n as f64))
                    .collect(),
            );
        }
        (frequencies, responses)
    } else if h5.dataset("Data.Real").is_ok() {
        let (shape, re) = array("Data.Real")?;
        let (_, im) = array("Data.Imag")?;
        let (_, frequencies) = array("N")?;
        let n = *shape.last().unwrap_or(&0);
        if im.len() != re.len() || frequencies.len() != n {
            return Err(shape_error(format!("`Data.Imag` or `N` does not match `Data.Real` {shape:?}")));
        }
        let at = |k: usize, index: usize| Complex64::new(re[index * n + k], im[index * n + k]);
        let responses = if directivity {
            // [M, R, N]: measurement `receiver`, one direction per receiver.
            let [measurements, r, _] = shape[..] else { return Err(shape_error(format!("`Data.Real` is {shape:?}, expected [M, R, N]"))) };
            if r != m {
                return Err(shape_error(format!("`Data.Real` is {shape:?}, for {m} receiver positions")));
            }
            if receiver >= measurements {
                return Err(shape_error(format!("measurement {receiver} asked for, the file has {measurements}")));
            }
            (0..m).map(|i| (0..n).map(|k| at(k, receiver * r + i)).collect()).collect()
        } else {
            let (r, _) = data_shape(&shape, m, receiver, "Data.Real").map_err(shape_error)?;
            (0..m).map(|i| (0..n).map(|k| at(k, i * r + receiver)).collect()).collect()
        };
        (frequencies, responses)
    } else {
        return Err(shape_error("neither `Data.IR` (impulse responses) nor `Data.Real`/`Data.Imag` (transfer functions)".into()));
    };
    if frequencies.windows(2).any(|w| !(w[1] > w[0])) || frequencies.iter().any(|f| !f.is_finite()) {
        return Err(shape_error("the frequencies must increase strictly".into()));
    }
    if responses.iter().flatten().any(|v| !(v.re.is_finite() && v.im.is_finite())) {
        return Err(shape_error("the data hold a value that is not finite".into()));
    }
    grid(file, &directions, &frequencies, &responses, outside_gain_db)
}

/// Receivers and samples (or frequencies) of data shaped [M, R, N], checking `receiver`.
fn data_shape(shape: &[usize], m: usize, receiver: usize, name: &str) -> Result<(usize, usize), String> {
    let [rows, r, n] = shape else { return Err(format!("`{name}` is {shape:?}, expected [M, R, N]")) };
    if *rows != m || *n == 0 {
        return Err(format!("`{name}` is {shape:?}, for {m} source positions"));
    }
    if receiver >= *r {
        return Err(format!("receiver {receiver} asked for, the file has {r} (0 … {})", r - 1));
    }
    Ok((*r, *n))
}

/// The distinct values of `values`, sorted (values within [`GRID_TOLERANCE_DEG`] are one).
fn grid_lines(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() <= GRID_TOLERANCE_DEG);
    v
}

/// Places the measured directions on their azimuth × elevation grid.
fn grid(
    file: &FsPath,
    directions: &[(f64, f64)],
    frequencies: &[f64],
    responses: &[Vec<Complex64>],
    outside_gain_db: f64,
) -> Result<MeasuredPattern, PatternError> {
    let shape_error = |message: String| PatternError::GridShape { file: file.to_path_buf(), message };
    let wrap = |az: f64| (az + 180.0).rem_euclid(360.0) - 180.0;
    let is_pole = |el: f64| (el.abs() - 90.0).abs() <= GRID_TOLERANCE_DEG;
    if let Some(&(_, el)) = directions.iter().find(|(az, el)| !(az.is_finite() && el.is_finite() && el.abs() <= 90.0 + GRID_TOLERANCE_DEG)) {
        return Err(shape_error(format!("a source position has elevation {el}° (must be within ±90°)")));
    }
    let mut azimuths = grid_lines(directions.iter().filter(|(_, el)| !is_pole(*el)).map(|(az, _)| wrap(*az)));
    let elevations = grid_lines(directions.iter().map(|(_, el)| *el));
    if azimuths.is_empty() {
        azimuths = vec![0.0];
    }
    let (na, ne, nf) = (azimuths.len(), elevations.len(), frequencies.len());
    let line = |lines: &[f64], x: f64| lines.iter().position(|l| (l - x).abs() <= GRID_TOLERANCE_DEG);
    let mut cells: Vec<Option<Vec<Complex64>>> = vec![None; na * ne];
    let mut pole_sums: Vec<(usize, Vec<Complex64>)> = vec![(0, vec![Complex64::new(0.0, 0.0); nf]); ne];
    for ((az, el), response) in directions.iter().zip(responses) {
        let e = line(&elevations, *el).expect("every elevation is a grid line");
        if is_pole(*el) {
            pole_sums[e].0 += 1;
            pole_sums[e].1.iter_mut().zip(response).for_each(|(s, v)| *s += v);
            continue;
        }
        let a = line(&azimuths, wrap(*az)).expect("every azimuth is a grid line");
        if cells[e * na + a].replace(response.clone()).is_some() {
            return Err(shape_error(format!("direction ({az}°, {el}°) is measured twice")));
        }
    }
    for (e, (count, sum)) in pole_sums.iter().enumerate() {
        if *count > 0 {
            let mean: Vec<Complex64> = sum.iter().map(|s| s / *count as f64).collect();
            (0..na).for_each(|a| cells[e * na + a] = Some(mean.clone()));
        }
    }
    if let Some(missing) = cells.iter().position(Option::is_none) {
        return Err(shape_error(format!(
            "the source positions are not an azimuth × elevation grid: ({}°, {}°) is missing ({na} azimuths × {ne} elevations); \
             resample the file onto a grid",
            azimuths[missing % na],
            elevations[missing / na]
        )));
    }
    // A grid that goes round in azimuth (its gap across ±180° no wider than its widest inner step) is
    // closed there, so that directions between its last and first azimuth interpolate.
    let widest = azimuths.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    let closes = na > 1 && azimuths[0] + 360.0 - azimuths[na - 1] <= widest + GRID_TOLERANCE_DEG;
    let columns: Vec<(f64, usize)> = match closes {
        true => std::iter::once((azimuths[na - 1] - 360.0, na - 1))
            .chain(azimuths.iter().copied().zip(0..na))
            .chain(std::iter::once((azimuths[0] + 360.0, 0)))
            .collect(),
        false => azimuths.iter().copied().zip(0..na).collect(),
    };
    let mut values = Vec::with_capacity(columns.len() * ne * nf);
    for f in 0..nf {
        for e in 0..ne {
            for &(_, a) in &columns {
                values.push(cells[e * na + a].as_ref().expect("filled above")[f]);
            }
        }
    }
    let azimuth_deg = columns.iter().map(|c| c.0).collect();
    Ok(MeasuredPattern::from_grid(azimuth_deg, elevations, frequencies.to_vec(), values, outside_gain_db))
}
