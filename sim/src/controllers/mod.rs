//! Controllers: what the robot is told to do. Each turns an [`Observation`] (time, ground-truth pose,
//! distance driven, range sonar readings) into a [`VelocityCommand`] (v, ω); a [`DriveLimiter`] then
//! applies acceleration and speed limits and converts (v, ω) into wheel speeds.
//!
//! - [`RouteFollower`]: pure pursuit along one of the world's routes: forward laps, reverse laps, then
//!   closing forward laps.
//! - [`WallFollower`]: keeps a wall at a set distance on one side with the range sonar ring (the
//!   autonomous behaviour of RatSLAM's corridor-loop experiment).
//! - [`Explorer`]: random walk over the route graph, a random branch at every junction (RatSLAM's
//!   "random path at intersections").
//! - [`Meander`]: smooth random heading changes with obstacle avoidance (Takeuchi et al.'s meandering
//!   mapping phase, which multiplies path crossings).
//! - [`Replay`]: a recorded velocity-command file (CSV `t_s,v_m_s,omega_rad_s`).
//!
//! One file per controller; the pure pursuit they steer by (`pursuit`) and the route plans (`route_plan`)
//! are shared.

use echoslam_robots::RobotModel;
use echoslam_slam::Pose2;
use echoslam_worlds::{Route, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use echoslam_numerics::wrap_angle_rad;

mod pursuit;
mod route_follower;
mod wall_follower;
mod explorer;
mod meander;
mod replay;
mod route_plan;

pub use explorer::{Explorer, ExplorerConfig, WaypointGraph};
pub use meander::{Meander, MeanderConfig};
pub use replay::{parse_command_csv, Replay, TimedCommand};
pub use route_follower::{find_route, route_start, RouteFollower, RouteFollowerConfig};
pub use wall_follower::{WallFollower, WallFollowerConfig, WallSide};
use pursuit::{Polyline, Pursuit};
use route_plan::{LegLine, RoutePlan};

/// A body-frame velocity command: forward speed (m/s) and yaw rate (rad/s, counter-clockwise positive).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VelocityCommand {
    pub v_m_s: f64,
    pub omega_rad_s: f64,
}

/// What a controller sees at one control tick.
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a> {
    /// Simulated time in seconds.
    pub time_s: f64,
    /// Ground-truth chassis pose (navigation uses it as a localised robot would use its map).
    pub pose: Pose2,
    /// Distance driven so far, metres (ground truth).
    pub distance_m: f64,
    /// Range readings in metres of the mounts named by [`Controller::range_mounts`], in that order.
    pub ranges_m: &'a [f64],
}

/// A controller: called at the control rate with an observation, returns a velocity command.
pub trait Controller: Send {
    fn command(&mut self, observation: &Observation) -> VelocityCommand;
    /// Laps of the route completed so far (fractional); 0 for controllers without a route.
    fn laps_done(&self) -> f64 {
        0.0
    }
    /// True once the controller has nothing left to do (route completed, command file ended).
    fn finished(&self) -> bool {
        false
    }
    /// Fraction of the controller's whole task done, 0..=1, where it knows its length (a route's laps).
    fn fraction_done(&self) -> Option<f64> {
        None
    }
    /// The robot was moved (kidnapped) to `pose`; controllers that track progress re-localise.
    fn teleported(&mut self, _pose: Pose2) {}
    /// Range sonar mounts whose readings the controller needs.
    fn range_mounts(&self) -> &[String] {
        &[]
    }
}

/// Errors building a controller, naming the field at fault.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    #[error("{field}: {message}")]
    Config { field: String, message: String },
    #[error("{path}:{line}: {message}")]
    CommandFile { path: String, line: usize, message: String },
    #[error("{path}: {message}")]
    CommandFileIo { path: String, message: String },
}

fn config_error(field: &str, message: impl Into<String>) -> ControllerError {
    ControllerError::Config { field: field.to_string(), message: message.into() }
}

fn positive(prefix: &str, field: &str, value: f64) -> Result<(), ControllerError> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(config_error(&format!("{prefix}.{field}"), format!("must be > 0, got {value}")))
    }
}

fn angle_0_180(prefix: &str, field: &str, value: f64) -> Result<(), ControllerError> {
    if value > 0.0 && value <= 180.0 {
        Ok(())
    } else {
        Err(config_error(&format!("{prefix}.{field}"), format!("must be in (0, 180] degrees, got {value}")))
    }
}

fn default_ring() -> Vec<String> {
    (0..8).map(|i| format!("range_sonar_{i}")).collect()
}

/// Yaw of each named mount on the robot; `field` names the config list for errors.
fn mount_yaws(robot: &RobotModel, names: &[String], field: &str) -> Result<Vec<f64>, ControllerError> {
    if names.is_empty() {
        return Err(config_error(field, "needs at least one range sonar mount"));
    }
    names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            robot.mounts.get(n).map(|m| m.rpy_rad[2]).ok_or_else(|| {
                config_error(
                    &format!("{field}[{i}]"),
                    format!(
                        "robot {} has no mount {n:?} (known: {})",
                        robot.name,
                        robot.mounts.keys().cloned().collect::<Vec<_>>().join(", ")
                    ),
                )
            })
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------------
// Limits and wheel speeds
// ---------------------------------------------------------------------------------------------------

/// Speed and acceleration limits applied to every controller's commands.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionLimits {
    /// Maximum forward speed, m/s (P3-DX top speed ≈ 1.2 m/s; RatSLAM drove at 0–0.5 m/s).
    pub max_speed_m_s: f64,
    /// Maximum yaw rate, degrees per second (RatSLAM: 40°/s wall following, 90°/s driven).
    pub max_yaw_rate_deg_s: f64,
    /// Maximum forward acceleration and deceleration, m/s².
    pub max_accel_m_s2: f64,
    /// Maximum yaw acceleration, degrees per second².
    pub max_yaw_accel_deg_s2: f64,
    /// Rate at which the controller is asked for a new command and the range sonars are read, Hz
    /// (the P3-DX sonar ring fires at ≈ 25 Hz).
    pub control_hz: f64,
}

impl Default for MotionLimits {
    fn default() -> Self {
        MotionLimits {
            max_speed_m_s: 0.75,
            max_yaw_rate_deg_s: 90.0,
            max_accel_m_s2: 0.5,
            max_yaw_accel_deg_s2: 180.0,
            control_hz: 25.0,
        }
    }
}

impl MotionLimits {
    pub fn validate(&self, prefix: &str) -> Result<(), ControllerError> {
        let checks = [
            ("max_speed_m_s", self.max_speed_m_s, 10.0),
            ("max_yaw_rate_deg_s", self.max_yaw_rate_deg_s, 3600.0),
            ("max_accel_m_s2", self.max_accel_m_s2, 100.0),
            ("max_yaw_accel_deg_s2", self.max_yaw_accel_deg_s2, 36000.0),
            ("control_hz", self.control_hz, 1000.0),
        ];
        for (field, value, max) in checks {
            if !(value > 0.0 && value <= max) {
                return Err(config_error(&format!("{prefix}.{field}"), format!("must be in (0, {max}], got {value}")));
            }
        }
        Ok(())
    }
}

/// Rate-limits velocity commands and turns them into wheel speeds of a differential drive.
#[derive(Clone, Debug)]
pub struct DriveLimiter {
    limits: MotionLimits,
    wheel_radius_m: f64,
    track_m: f64,
    max_wheel_speed_rad_s: f64,
    current: VelocityCommand,
}

impl DriveLimiter {
    pub fn new(limits: &MotionLimits, robot: &RobotModel) -> Self {
        DriveLimiter {
            limits: limits.clone(),
            wheel_radius_m: robot.wheel_radius_m,
            track_m: robot.track_m,
            max_wheel_speed_rad_s: robot.max_wheel_speed_rad_s,
            current: VelocityCommand::default(),
        }
    }

    /// The limited command currently applied.
    pub fn current(&self) -> VelocityCommand {
        self.current
    }

    /// Stops at once (after a kidnap the robot is put down at rest).
    pub fn reset(&mut self) {
        self.current = VelocityCommand::default();
    }

    /// Moves the applied command towards `target` within the acceleration limits over `dt_s`, clamps it
    /// to the speed limits and returns wheel speeds (left, right) in rad/s:
    /// ω_L = (v − ω·b/2)/r, ω_R = (v + ω·b/2)/r, both scaled down together (same curvature) if one
    /// exceeds the motor limit.
    pub fn wheel_speeds(&mut self, target: VelocityCommand, dt_s: f64) -> (f64, f64) {
        let l = &self.limits;
        let clean = |x: f64| if x.is_finite() { x } else { 0.0 };
        let max_w = l.max_yaw_rate_deg_s.to_radians();
        let v_target = clean(target.v_m_s).clamp(-l.max_speed_m_s, l.max_speed_m_s);
        let w_target = clean(target.omega_rad_s).clamp(-max_w, max_w);
        let dv = l.max_accel_m_s2 * dt_s;
        let dw = l.max_yaw_accel_deg_s2.to_radians() * dt_s;
        self.current.v_m_s += (v_target - self.current.v_m_s).clamp(-dv, dv);
        self.current.omega_rad_s += (w_target - self.current.omega_rad_s).clamp(-dw, dw);
        let half = 0.5 * self.track_m;
        let left = (self.current.v_m_s - self.current.omega_rad_s * half) / self.wheel_radius_m;
        let right = (self.current.v_m_s + self.current.omega_rad_s * half) / self.wheel_radius_m;
        let peak = left.abs().max(right.abs());
        if peak > self.max_wheel_speed_rad_s {
            let k = self.max_wheel_speed_rad_s / peak;
            self.current.v_m_s *= k;
            self.current.omega_rad_s *= k;
            return (left * k, right * k);
        }
        (left, right)
    }
}

#[cfg(test)]
mod tests;

