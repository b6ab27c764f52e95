//! Measured patterns: gains on an azimuth × elevation × frequency grid read from CSV, interpolated
//! trilinearly in the complex amplitude.

use super::*;

/// A measured pattern on an azimuth × elevation × frequency grid, interpolated trilinearly in the complex
/// amplitude. Measured gains are used as given (not renormalised): a grid in dBi keeps its absolute level.
#[derive(Clone, Debug)]
pub struct MeasuredPattern {
    azimuth_deg: Vec<f64>,
    elevation_deg: Vec<f64>,
    frequency_hz: Vec<f64>,
    /// Complex gains, index ((f · n_el) + e) · n_az + a.
    values: Vec<Complex64>,
    /// Amplitude gain for directions outside the angular grid.
    outside_gain: f64,
}

impl MeasuredPattern {
    /// Reads a grid file (see [`MeasuredPattern::from_csv_str`]).
    pub fn from_csv_file(file: &FsPath, outside_gain_db: f64) -> Result<MeasuredPattern, PatternError> {
        let text = echoslam_numerics::input::read_to_string(file).map_err(|source| PatternError::Io { file: file.to_path_buf(), source })?;
        MeasuredPattern::from_csv_str(&text, file, outside_gain_db)
    }

    /// Parses a measured grid from CSV text; `file` names the source in errors.
    ///
    /// Format: lines starting with `#` and blank lines are ignored. The first other line is a header,
    /// either `azimuth_deg,elevation_deg,frequency_hz,gain_db` (optionally followed by `,phase_deg`) for
    /// amplitude gain in dB (power dBi), or `azimuth_deg,elevation_deg,frequency_hz,re,im` for a complex
    /// amplitude gain. Angles are in the device frame (azimuth from +x towards +y, elevation towards +z).
    /// Every (azimuth, elevation, frequency) combination must appear exactly once, rows ordered by
    /// frequency, then elevation, then azimuth (azimuth varying fastest), each axis strictly increasing.
    /// Frequencies outside the grid clamp to the nearest grid frequency; directions outside the angular
    /// range get `outside_gain_db`.
    pub fn from_csv_str(text: &str, file: &FsPath, outside_gain_db: f64) -> Result<MeasuredPattern, PatternError> {
        let file_buf = file.to_path_buf();
        let grid_err = |row: usize, line: usize, field: &str, message: String| PatternError::Grid {
            file: file_buf.clone(),
            row,
            line,
            field: field.to_string(),
            message,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let (header_line, header) = lines
            .next()
            .ok_or_else(|| PatternError::GridShape { file: file_buf.clone(), message: "no header line".into() })?;
        let columns: Vec<&str> = header.split(',').map(|c| c.trim()).collect();
        let complex = match columns.as_slice() {
            ["azimuth_deg", "elevation_deg", "frequency_hz", "gain_db"] => false,
            ["azimuth_deg", "elevation_deg", "frequency_hz", "gain_db", "phase_deg"] => false,
            ["azimuth_deg", "elevation_deg", "frequency_hz", "re", "im"] => true,
            _ => {
                return Err(PatternError::GridShape {
                    file: file_buf.clone(),
                    message: format!(
                        "line {header_line}: header must be `azimuth_deg,elevation_deg,frequency_hz,gain_db[,phase_deg]` \
                         or `azimuth_deg,elevation_deg,frequency_hz,re,im`, got `{header}`"
                    ),
                })
            }
        };
        struct Row {
            line: usize,
            az: f64,
            el: f64,
            f: f64,
            value: Complex64,
        }
        let mut rows = Vec::new();
        for (row_index, (line, text)) in lines.enumerate() {
            let row = row_index + 1;
            let fields: Vec<&str> = text.split(',').map(|c| c.trim()).collect();
            if fields.len() != columns.len() {
                return Err(grid_err(row, line, "*", format!("expected {} fields, found {}", columns.len(), fields.len())));
            }
            let mut numbers = Vec::with_capacity(fields.len());
            for (name, value) in columns.iter().zip(&fields) {
                let v: f64 =
                    value.parse().map_err(|_| grid_err(row, line, name, format!("`{value}` is not a number")))?;
                if !v.is_finite() {
                    return Err(grid_err(row, line, name, format!("value {v} is not finite")));
                }
                numbers.push(v);
            }
            if numbers[2] <= 0.0 {
                return Err(grid_err(row, line, "frequency_hz", format!("must be > 0, got {}", numbers[2])));
            }
            let value = if complex {
                let value = Complex64::new(numbers[3], numbers[4]);
                let limit = 10f64.powf(MAX_GAIN_DB / 20.0);
                if value.norm() > limit {
                    return Err(grid_err(row, line, "re", format!("amplitude {} exceeds {limit} (±{MAX_GAIN_DB} dB)", value.norm())));
                }
                value
            } else {
                if numbers[3].abs() > MAX_GAIN_DB {
                    return Err(grid_err(row, line, "gain_db", format!("{} dB is beyond ±{MAX_GAIN_DB} dB", numbers[3])));
                }
                let amplitude = 10f64.powf(numbers[3] / 20.0);
                let phase = numbers.get(4).copied().unwrap_or(0.0).to_radians();
                Complex64::from_polar(amplitude, phase)
            };
            rows.push(Row { line, az: numbers[0], el: numbers[1], f: numbers[2], value });
        }
        if rows.is_empty() {
            return Err(PatternError::GridShape { file: file_buf, message: "no data rows".into() });
        }
        let axis = |get: &dyn Fn(&Row) -> f64| -> Vec<f64> {
            let mut v: Vec<f64> = rows.iter().map(get).collect();
            v.sort_by(|a, b| a.total_cmp(b));
            v.dedup();
            v
        };
        let azimuth_deg = axis(&|r| r.az);
        let elevation_deg = axis(&|r| r.el);
        let frequency_hz = axis(&|r| r.f);
        let (na, ne, nf) = (azimuth_deg.len(), elevation_deg.len(), frequency_hz.len());
        for (i, r) in rows.iter().enumerate() {
            if i >= na * ne * nf {
                return Err(grid_err(i + 1, r.line, "*", format!("grid has {na} × {ne} × {nf} points but more rows follow")));
            }
            let (a, e, f) = (i % na, (i / na) % ne, i / (na * ne));
            let (ea, ee, ef) = (azimuth_deg[a], elevation_deg[e], frequency_hz[f]);
            if r.az != ea || r.el != ee || r.f != ef {
                return Err(grid_err(
                    i + 1,
                    r.line,
                    "*",
                    format!(
                        "expected azimuth_deg {ea}, elevation_deg {ee}, frequency_hz {ef} here, found {}, {}, {} \
                         (a missing grid point or rows not ordered frequency > elevation > azimuth, each strictly increasing)",
                        r.az, r.el, r.f
                    ),
                ));
            }
        }
        if rows.len() != na * ne * nf {
            let i = rows.len();
            return Err(PatternError::GridShape {
                file: file_buf,
                message: format!(
                    "grid needs {} rows ({na} azimuths × {ne} elevations × {nf} frequencies), found {i}: missing from \
                     azimuth_deg {}, elevation_deg {}, frequency_hz {}",
                    na * ne * nf,
                    azimuth_deg[i % na],
                    elevation_deg[(i / na) % ne],
                    frequency_hz[i / (na * ne)]
                ),
            });
        }
        Ok(MeasuredPattern::from_grid(azimuth_deg, elevation_deg, frequency_hz, rows.into_iter().map(|r| r.value).collect(), outside_gain_db))
    }

    /// A grid from its axes (each strictly increasing) and complex gains, index ((f · n_el) + e) · n_az + a.
    pub(crate) fn from_grid(
        azimuth_deg: Vec<f64>,
        elevation_deg: Vec<f64>,
        frequency_hz: Vec<f64>,
        values: Vec<Complex64>,
        outside_gain_db: f64,
    ) -> MeasuredPattern {
        debug_assert_eq!(values.len(), azimuth_deg.len() * elevation_deg.len() * frequency_hz.len());
        MeasuredPattern { azimuth_deg, elevation_deg, frequency_hz, values, outside_gain: 10f64.powf(outside_gain_db / 20.0) }
    }

    /// Grid frequencies, Hz (increasing).
    pub fn frequencies_hz(&self) -> &[f64] {
        &self.frequency_hz
    }

    /// Trilinear interpolation of the complex gain; outside the angular range: `outside_gain_db`.
    pub fn gain(&self, d: [f64; 3], f_hz: f64) -> Complex64 {
        let az = d[1].atan2(d[0]).to_degrees();
        let el = d[2].clamp(-1.0, 1.0).asin().to_degrees();
        let (Some((a0, ta)), Some((e0, te))) = (bracket(&self.azimuth_deg, az, false), bracket(&self.elevation_deg, el, false))
        else {
            return Complex64::new(self.outside_gain, 0.0);
        };
        let (f0, tf) = bracket(&self.frequency_hz, f_hz, true).expect("clamped bracket always exists");
        let (na, ne) = (self.azimuth_deg.len(), self.elevation_deg.len());
        let at = |a: usize, e: usize, f: usize| {
            let a = a.min(na - 1);
            let e = e.min(ne - 1);
            let f = f.min(self.frequency_hz.len() - 1);
            self.values[(f * ne + e) * na + a]
        };
        let mut sum = Complex64::new(0.0, 0.0);
        for (df, wf) in [(0, 1.0 - tf), (1, tf)] {
            for (de, we) in [(0, 1.0 - te), (1, te)] {
                for (da, wa) in [(0, 1.0 - ta), (1, ta)] {
                    let w = wf * we * wa;
                    if w != 0.0 {
                        sum += at(a0 + da, e0 + de, f0 + df) * w;
                    }
                }
            }
        }
        sum
    }
}

/// Index i and fraction t with axis[i] + t·(axis[i+1] − axis[i]) = x. Outside the axis: `None`, or the
/// clamped end when `clamp`. A single-point axis always maps to (0, 0).
pub(super) fn bracket(axis: &[f64], x: f64, clamp: bool) -> Option<(usize, f64)> {
    let n = axis.len();
    if n == 1 {
        return if clamp || x == axis[0] { Some((0, 0.0)) } else { None };
    }
    if x <= axis[0] {
        return if clamp || x == axis[0] { Some((0, 0.0)) } else { None };
    }
    if x >= axis[n - 1] {
        return if clamp || x == axis[n - 1] { Some((n - 2, 1.0)) } else { None };
    }
    let i = axis.partition_point(|&v| v <= x) - 1;
    Some((i, (x - axis[i]) / (axis[i + 1] - axis[i])))
}
