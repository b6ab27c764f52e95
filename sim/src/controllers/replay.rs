//! A recorded velocity-command file (CSV `t_s,v_m_s,omega_rad_s`).

use super::*;

/// One row of a velocity-command file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimedCommand {
    pub t_s: f64,
    pub command: VelocityCommand,
}

/// Parses a velocity-command CSV: an optional header line `t_s,v_m_s,omega_rad_s`, then one row per
/// command with three finite numbers; times must be ≥ 0 and strictly increasing. Blank lines and lines
/// starting with `#` are skipped. `path` names the file in errors (with 1-based line numbers).
pub fn parse_command_csv(text: &str, path: &str) -> Result<Vec<TimedCommand>, ControllerError> {
    let mut rows: Vec<TimedCommand> = Vec::new();
    let err = |line: usize, message: String| ControllerError::CommandFile { path: path.to_string(), line, message };
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if rows.is_empty() && fields.first().is_some_and(|f| f.parse::<f64>().is_err()) {
            if fields == ["t_s", "v_m_s", "omega_rad_s"] {
                continue;
            }
            return Err(err(line_no, format!("expected the header `t_s,v_m_s,omega_rad_s` or a number, got {line:?}")));
        }
        if fields.len() != 3 {
            return Err(err(
                line_no,
                format!("expected 3 comma-separated fields (t_s,v_m_s,omega_rad_s), got {}", fields.len()),
            ));
        }
        let mut values = [0.0; 3];
        for (k, (name, field)) in ["t_s", "v_m_s", "omega_rad_s"].iter().zip(&fields).enumerate() {
            values[k] = field
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(line_no, format!("{name}: {field:?} is not a finite number")))?;
        }
        let [t, v, w] = values;
        if t < 0.0 {
            return Err(err(line_no, format!("t_s: must be ≥ 0, got {t}")));
        }
        if let Some(prev) = rows.last() {
            if t <= prev.t_s {
                return Err(err(line_no, format!("t_s: {t} does not increase (previous row: {})", prev.t_s)));
            }
        }
        rows.push(TimedCommand { t_s: t, command: VelocityCommand { v_m_s: v, omega_rad_s: w } });
    }
    if rows.is_empty() {
        return Err(err(0, "no commands".to_string()));
    }
    Ok(rows)
}

/// Replays timed commands: each row's command holds from its time until the next row's; the replay ends
/// at the last row's time (so end a file with a row such as `60.0,0,0`). Before the first row the robot
/// stands still.
#[derive(Debug)]
pub struct Replay {
    rows: Vec<TimedCommand>,
    cursor: usize,
    done: bool,
}

impl Replay {
    pub fn new(rows: Vec<TimedCommand>) -> Self {
        Replay { rows, cursor: 0, done: false }
    }
}

impl Controller for Replay {
    fn command(&mut self, obs: &Observation) -> VelocityCommand {
        let Some(last) = self.rows.last() else {
            self.done = true;
            return VelocityCommand::default();
        };
        if obs.time_s >= last.t_s {
            self.done = true;
            return VelocityCommand::default();
        }
        while self.cursor + 1 < self.rows.len() && self.rows[self.cursor + 1].t_s <= obs.time_s {
            self.cursor += 1;
        }
        let row = self.rows[self.cursor];
        if obs.time_s < row.t_s {
            VelocityCommand::default()
        } else {
            row.command
        }
    }

    fn finished(&self) -> bool {
        self.done
    }
}
