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

use echoslam_robots::RobotModel;
use echoslam_slam::Pose2;
use echoslam_worlds::{Route, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use echoslam_numerics::wrap_angle_rad;

mod route_plan;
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

// ---------------------------------------------------------------------------------------------------
// Polylines and pure pursuit
// ---------------------------------------------------------------------------------------------------

/// A polyline with cumulative arc length, metres.
#[derive(Clone, Debug)]
struct Polyline {
    points: Vec<[f64; 2]>,
    arc_m: Vec<f64>,
}

impl Polyline {
    fn new(points: Vec<[f64; 2]>) -> Self {
        let mut line = Polyline { points: Vec::new(), arc_m: Vec::new() };
        for p in points {
            line.push(p);
        }
        line
    }

    fn push(&mut self, p: [f64; 2]) {
        match self.points.last() {
            None => {
                self.points.push(p);
                self.arc_m.push(0.0);
            }
            Some(last) => {
                let d = (p[0] - last[0]).hypot(p[1] - last[1]);
                if d > 1e-9 {
                    let s = self.arc_m[self.arc_m.len() - 1] + d;
                    self.points.push(p);
                    self.arc_m.push(s);
                }
            }
        }
    }

    fn length_m(&self) -> f64 {
        self.arc_m.last().copied().unwrap_or(0.0)
    }

    /// Drops the points before the segment that holds arc length `s`, keeping at least one segment;
    /// done once the dead points are many, so that dropping costs O(1) a point.
    fn drop_before(&mut self, s: f64) {
        let dead = self.arc_m[1.min(self.arc_m.len())..].partition_point(|&a| a <= s).min(self.points.len().saturating_sub(2));
        if dead > 0 && (dead >= 64 || 2 * dead >= self.points.len()) {
            self.points.drain(..dead);
            self.arc_m.drain(..dead);
        }
    }

    fn point_at(&self, s: f64) -> [f64; 2] {
        if self.points.len() < 2 {
            return self.points.first().copied().unwrap_or([0.0, 0.0]);
        }
        let s = s.clamp(self.arc_m[0], self.length_m());
        let i = match self.arc_m.binary_search_by(|a| a.total_cmp(&s)) {
            Ok(i) => return self.points[i],
            Err(i) => i.clamp(1, self.points.len() - 1),
        };
        let (a, b) = (self.points[i - 1], self.points[i]);
        let t = (s - self.arc_m[i - 1]) / (self.arc_m[i] - self.arc_m[i - 1]);
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
    }

    /// Arc length of the point nearest to `p` among arc lengths in [s_min, s_max]; ties go to the
    /// smaller arc length, so a path that doubles back is not skipped ahead.
    fn project(&self, p: [f64; 2], s_min: f64, s_max: f64) -> f64 {
        let mut best = (f64::INFINITY, s_min);
        for i in 1..self.points.len() {
            let (s0, s1) = (self.arc_m[i - 1], self.arc_m[i]);
            if s1 < s_min || s0 > s_max {
                continue;
            }
            let (a, b) = (self.points[i - 1], self.points[i]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = dx * dx + dy * dy;
            let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0);
            let s = (s0 + t * (s1 - s0)).clamp(s_min, s_max);
            let q = self.point_at(s);
            let d = (p[0] - q[0]).hypot(p[1] - q[1]);
            if d < best.0 - 1e-9 {
                best = (d, s);
            }
        }
        best.1
    }
}

/// Pure-pursuit settings shared by the route follower and the explorer.
#[derive(Clone, Copy, Debug)]
struct Pursuit {
    speed_m_s: f64,
    look_ahead_m: f64,
    turn_in_place_rad: f64,
    max_yaw_rate_rad_s: f64,
}

impl Pursuit {
    /// Pure pursuit (Coulter 1992): steer on the circle through the robot and the goal point:
    /// κ = 2·sin α / L_d, ω = v·κ, with α the goal's bearing and L_d its distance. Goals more than
    /// `turn_in_place` off the heading are first turned to in place; v drops so that |ω| ≤ ω_max.
    fn command(&self, pose: Pose2, goal: [f64; 2]) -> VelocityCommand {
        let (dx, dy) = (goal[0] - pose.x_m, goal[1] - pose.y_m);
        let distance = dx.hypot(dy);
        if distance < 1e-6 {
            return VelocityCommand::default();
        }
        let alpha = wrap_angle_rad(dy.atan2(dx) - pose.yaw_rad);
        if alpha.abs() > self.turn_in_place_rad {
            return VelocityCommand { v_m_s: 0.0, omega_rad_s: self.max_yaw_rate_rad_s * alpha.signum() };
        }
        let curvature = 2.0 * alpha.sin() / distance;
        let mut v = self.speed_m_s;
        if (v * curvature).abs() > self.max_yaw_rate_rad_s {
            v = self.max_yaw_rate_rad_s / curvature.abs();
        }
        VelocityCommand { v_m_s: v, omega_rad_s: v * curvature }
    }
}

// ---------------------------------------------------------------------------------------------------
// Route follower
// ---------------------------------------------------------------------------------------------------

/// Route-follower settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RouteFollowerConfig {
    /// Name of the world route to follow; empty = the world's first route.
    pub route: String,
    /// Laps driven in the route's own direction (a lap of an open route is one traversal), count.
    pub laps: u32,
    /// Laps driven in the opposite direction after the forward laps, count.
    pub reverse_laps: u32,
    /// Laps driven in the route's own direction again after the reverse laps, count (e.g. laps 2,
    /// reverse_laps 2, closing_laps 2: the second reverse lap revisits the first and the closing laps
    /// close the map of the reverse laps onto that of the first ones). On an open route they are more
    /// forward traversals, in the alternating order.
    pub closing_laps: u32,
    /// Cruise speed, m/s.
    pub speed_m_s: f64,
    /// Pure-pursuit look-ahead distance along the route, metres.
    pub look_ahead_m: f64,
    /// Distance from a leg's end at which it counts as reached, metres.
    pub goal_tolerance_m: f64,
    /// Heading error above which the robot stops and turns in place, degrees.
    pub turn_in_place_deg: f64,
}

impl Default for RouteFollowerConfig {
    fn default() -> Self {
        RouteFollowerConfig {
            route: String::new(),
            laps: 2,
            reverse_laps: 1,
            closing_laps: 0,
            speed_m_s: 0.4,
            look_ahead_m: 0.6,
            goal_tolerance_m: 0.15,
            turn_in_place_deg: 60.0,
        }
    }
}

impl RouteFollowerConfig {
    pub fn validate(&self, prefix: &str) -> Result<(), ControllerError> {
        positive(prefix, "speed_m_s", self.speed_m_s)?;
        positive(prefix, "look_ahead_m", self.look_ahead_m)?;
        positive(prefix, "goal_tolerance_m", self.goal_tolerance_m)?;
        angle_0_180(prefix, "turn_in_place_deg", self.turn_in_place_deg)?;
        if self.laps == 0 && self.reverse_laps == 0 && self.closing_laps == 0 {
            return Err(config_error(
                &format!("{prefix}.laps"),
                "laps, reverse_laps and closing_laps are all 0: nothing to drive",
            ));
        }
        Ok(())
    }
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

/// Finds a route by name ("" = the first route); `field` names the config field for errors.
pub fn find_route<'a>(world: &'a World, name: &str, field: &str) -> Result<&'a Route, ControllerError> {
    let found = if name.is_empty() { world.routes.first() } else { world.routes.iter().find(|r| r.name == name) };
    let route = found.ok_or_else(|| {
        let known: Vec<&str> = world.routes.iter().map(|r| r.name.as_str()).collect();
        if name.is_empty() {
            config_error(field, format!("world {} has no routes", world.name))
        } else {
            config_error(field, format!("world {} has no route {name:?} (known: {})", world.name, known.join(", ")))
        }
    })?;
    if route.points.len() < 2 || route.points.iter().flatten().any(|c| !c.is_finite()) {
        return Err(config_error(field, format!("route {:?} needs at least 2 finite points", route.name)));
    }
    Ok(route)
}

/// The pose a run on `route` starts from: its first point, facing its second.
pub fn route_start(route: &Route) -> Pose2 {
    let (a, b) = (route.points[0], route.points[1]);
    Pose2 { x_m: a[0], y_m: a[1], yaw_rad: (b[1] - a[1]).atan2(b[0] - a[0]) }
}

/// Pure pursuit along a route: forward laps, then reverse laps, then closing (forward) laps. The plan
/// is made as it is driven ([`route_plan`]), so any lap count takes the same memory.
#[derive(Debug)]
pub struct RouteFollower {
    route: Route,
    plan: RoutePlan,
    leg: u64,
    line: LegLine,
    leg_laps: f64,
    s_m: f64,
    laps_before_leg: f64,
    lap_length_m: f64,
    pursuit: Pursuit,
    goal_tolerance_m: f64,
    done: bool,
}

impl RouteFollower {
    pub fn new(config: &RouteFollowerConfig, limits: &MotionLimits, route: &Route) -> Result<Self, ControllerError> {
        config.validate("controller.route")?;
        let plan = RoutePlan::new(route.closed, config.laps, config.reverse_laps, config.closing_laps);
        let first = plan.leg(0).expect("a validated plan has a leg");
        let line = LegLine::new(&route.points, route.closed, first);
        if line.traversal_m() <= 0.0 {
            return Err(config_error("controller.route.route", format!("route {:?} has no length: its points coincide", route.name)));
        }
        let mut follower = RouteFollower {
            route: route.clone(),
            plan,
            leg: 0,
            leg_laps: first.laps,
            lap_length_m: line.traversal_m(),
            line,
            s_m: 0.0,
            laps_before_leg: 0.0,
            pursuit: Pursuit {
                speed_m_s: config.speed_m_s,
                look_ahead_m: config.look_ahead_m,
                turn_in_place_rad: config.turn_in_place_deg.to_radians(),
                max_yaw_rate_rad_s: limits.max_yaw_rate_deg_s.to_radians(),
            },
            goal_tolerance_m: config.goal_tolerance_m,
            done: false,
        };
        follower.hold_line();
        Ok(follower)
    }

    /// Total laps in the plan (forward + reverse + closing).
    pub fn planned_laps(&self) -> f64 {
        self.plan.total_laps()
    }

    /// Length of one lap, metres.
    pub fn lap_length_m(&self) -> f64 {
        self.lap_length_m
    }

    /// Holds the current leg from half a lap behind the robot (where a kidnap re-localises) to beyond
    /// what the pursuit looks at ahead, and far enough to know whether the leg's end is reached.
    fn hold_line(&mut self) {
        let half_lap = self.line.traversal_m() / 2.0;
        let ahead = 2.0 * self.pursuit.look_ahead_m + 0.5 + self.goal_tolerance_m;
        self.line.hold(self.s_m - half_lap, self.s_m + ahead.max(half_lap));
    }
}

impl Controller for RouteFollower {
    fn command(&mut self, obs: &Observation) -> VelocityCommand {
        if self.done {
            return VelocityCommand::default();
        }
        let p = [obs.pose.x_m, obs.pose.y_m];
        loop {
            self.hold_line();
            let length = self.line.length_when_complete_m();
            let search = self.pursuit.look_ahead_m + 0.5;
            self.s_m = self.s_m.max(self.line.project(p, self.s_m, self.s_m + search));
            let end = self.line.end();
            let near_end = (p[0] - end[0]).hypot(p[1] - end[1]) < self.goal_tolerance_m;
            if self.s_m >= length - self.goal_tolerance_m && near_end {
                self.laps_before_leg += self.leg_laps;
                let Some(next) = self.plan.leg(self.leg + 1) else {
                    self.done = true;
                    return VelocityCommand::default();
                };
                self.leg += 1;
                self.line = LegLine::new(&self.route.points, self.route.closed, next);
                self.leg_laps = next.laps;
                self.s_m = 0.0;
                continue;
            }
            let goal = self.line.point_at(self.s_m + self.pursuit.look_ahead_m);
            return self.pursuit.command(obs.pose, goal);
        }
    }

    fn laps_done(&self) -> f64 {
        if self.done {
            return self.laps_before_leg;
        }
        let within =
            if self.leg_laps > 0.0 { (self.s_m / self.line.planned_length_m()).min(1.0) * self.leg_laps } else { 0.0 };
        self.laps_before_leg + within
    }

    fn finished(&self) -> bool {
        self.done
    }

    fn fraction_done(&self) -> Option<f64> {
        let laps = self.plan.total_laps();
        (laps > 0.0).then(|| (self.laps_done() / laps).min(1.0))
    }

    /// A loop's laps look alike, so the robot re-localises within half a lap of where it was (its lap
    /// count kept); a single traversal re-localises anywhere along it.
    fn teleported(&mut self, pose: Pose2) {
        if self.done {
            return;
        }
        let half_lap = self.line.traversal_m() / 2.0;
        let (from, to) = if self.line.repeats_route() {
            ((self.s_m - half_lap).max(0.0), self.s_m + half_lap)
        } else {
            (0.0, f64::INFINITY)
        };
        self.line.hold(self.s_m - half_lap, to);
        self.s_m = self.line.project([pose.x_m, pose.y_m], from, to.min(self.line.length_when_complete_m()));
        self.hold_line();
    }
}

// ---------------------------------------------------------------------------------------------------
// Wall follower
// ---------------------------------------------------------------------------------------------------

/// Side of the robot a wall is kept on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WallSide {
    Left,
    Right,
}

fn default_ring() -> Vec<String> {
    (0..8).map(|i| format!("range_sonar_{i}")).collect()
}

/// Wall-follower settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WallFollowerConfig {
    /// Side the wall is kept on: "left" or "right".
    pub side: WallSide,
    /// Wall distance to hold, metres (from the sonar, i.e. from the robot's side).
    pub distance_m: f64,
    /// Cruise speed, m/s.
    pub speed_m_s: f64,
    /// Steering gain, rad/s of yaw rate per metre of distance error.
    pub gain_rad_s_per_m: f64,
    /// Steering gain on the wall's angle, rad/s per rad (damps oscillation).
    pub angle_gain_rad_s_per_rad: f64,
    /// A wall ahead closer than this makes the robot turn away in place, metres.
    pub front_stop_m: f64,
    /// Range sonar mounts used (their yaw on the robot says where they look).
    pub range_mounts: Vec<String>,
}

impl Default for WallFollowerConfig {
    fn default() -> Self {
        WallFollowerConfig {
            side: WallSide::Left,
            distance_m: 0.7,
            speed_m_s: 0.35,
            gain_rad_s_per_m: 1.5,
            angle_gain_rad_s_per_rad: 1.0,
            front_stop_m: 0.7,
            range_mounts: default_ring(),
        }
    }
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

/// Follows a wall on one side with the range sonars: a PD law on the side distance and wall angle,
/// turning away in place from walls ahead.
#[derive(Debug)]
pub struct WallFollower {
    config: WallFollowerConfig,
    yaws_rad: Vec<f64>,
    max_yaw_rate_rad_s: f64,
}

impl WallFollower {
    pub fn new(
        config: &WallFollowerConfig,
        limits: &MotionLimits,
        robot: &RobotModel,
    ) -> Result<Self, ControllerError> {
        let p = "controller.wall_follower";
        positive(p, "distance_m", config.distance_m)?;
        positive(p, "speed_m_s", config.speed_m_s)?;
        positive(p, "gain_rad_s_per_m", config.gain_rad_s_per_m)?;
        if !(config.angle_gain_rad_s_per_rad >= 0.0 && config.angle_gain_rad_s_per_rad.is_finite()) {
            return Err(config_error(&format!("{p}.angle_gain_rad_s_per_rad"), "must be ≥ 0"));
        }
        positive(p, "front_stop_m", config.front_stop_m)?;
        let yaws_rad = mount_yaws(robot, &config.range_mounts, &format!("{p}.range_mounts"))?;
        Ok(WallFollower {
            config: config.clone(),
            yaws_rad,
            max_yaw_rate_rad_s: limits.max_yaw_rate_deg_s.to_radians(),
        })
    }
}

impl Controller for WallFollower {
    fn command(&mut self, obs: &Observation) -> VelocityCommand {
        let c = &self.config;
        let side = if c.side == WallSide::Left { 1.0 } else { -1.0 };
        // Perpendicular distance seen by each side-looking sonar (wall parallel to the robot), and the
        // nearest obstacle ahead.
        let mut side_distance = f64::INFINITY;
        let mut front = f64::INFINITY;
        let mut beam = (f64::INFINITY, f64::INFINITY); // (range at 90°, range at the most forward side beam)
        for (&yaw, &range) in self.yaws_rad.iter().zip(obs.ranges_m) {
            let lateral = yaw * side;
            if lateral > 20f64.to_radians() {
                side_distance = side_distance.min(range * lateral.sin());
                if (lateral - std::f64::consts::FRAC_PI_2).abs() < 0.2 {
                    beam.0 = range;
                } else if lateral < 1.2 && lateral > 0.6 {
                    beam.1 = range;
                }
            }
            if yaw.abs() < 35f64.to_radians() {
                front = front.min(range * yaw.cos());
            }
        }
        if front < c.front_stop_m {
            return VelocityCommand { v_m_s: 0.0, omega_rad_s: -side * self.max_yaw_rate_rad_s * 0.7 };
        }
        let slow = ((front - c.front_stop_m) / c.front_stop_m).clamp(0.3, 1.0);
        if !side_distance.is_finite() || side_distance > 2.5 * c.distance_m {
            // No wall in reach: arc towards the wall side.
            return VelocityCommand { v_m_s: c.speed_m_s * slow, omega_rad_s: side * 0.5 * c.speed_m_s / c.distance_m };
        }
        // Wall angle from the 90° beam and a ≈50° beam (positive: wall converges ahead).
        let mut angle = 0.0;
        if beam.0.is_finite() && beam.1.is_finite() {
            let a = 50f64.to_radians();
            let (px, py) = (beam.1 * a.cos(), beam.1 * a.sin());
            angle = (beam.0 - py).atan2(px);
        }
        let error = side_distance - c.distance_m;
        let omega = side * (c.gain_rad_s_per_m * error - c.angle_gain_rad_s_per_rad * angle);
        let omega = omega.clamp(-self.max_yaw_rate_rad_s, self.max_yaw_rate_rad_s);
        VelocityCommand { v_m_s: c.speed_m_s * slow, omega_rad_s: omega }
    }

    fn range_mounts(&self) -> &[String] {
        &self.config.range_mounts
    }
}

// ---------------------------------------------------------------------------------------------------
// Explorer over the route graph
// ---------------------------------------------------------------------------------------------------

/// Random-exploration settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplorerConfig {
    /// Cruise speed, m/s.
    pub speed_m_s: f64,
    /// Pure-pursuit look-ahead distance, metres.
    pub look_ahead_m: f64,
    /// Route waypoints closer than this are one graph node (a junction when routes meet), metres.
    pub merge_distance_m: f64,
    /// Heading error above which the robot stops and turns in place, degrees.
    pub turn_in_place_deg: f64,
    /// Probability of turning back at a node that is not a dead end (0 = never), dimensionless.
    pub turn_back_probability: f64,
}

impl Default for ExplorerConfig {
    fn default() -> Self {
        ExplorerConfig {
            speed_m_s: 0.4,
            look_ahead_m: 0.6,
            merge_distance_m: 0.05,
            turn_in_place_deg: 60.0,
            turn_back_probability: 0.0,
        }
    }
}

/// The route graph: nodes (merged waypoints of every route) and undirected edges along the routes.
#[derive(Clone, Debug, Default)]
pub struct RouteGraph {
    pub nodes: Vec<[f64; 2]>,
    pub neighbours: Vec<Vec<usize>>,
}

impl RouteGraph {
    /// Builds the graph of all routes of `world`, merging waypoints closer than `merge_distance_m`.
    pub fn from_routes(routes: &[Route], merge_distance_m: f64) -> Self {
        let mut g = RouteGraph::default();
        for route in routes {
            let ids: Vec<usize> = route.points.iter().map(|&p| g.node(p, merge_distance_m)).collect();
            for w in ids.windows(2) {
                g.link(w[0], w[1]);
            }
            if route.closed && ids.len() > 2 {
                g.link(ids[ids.len() - 1], ids[0]);
            }
        }
        g
    }

    fn node(&mut self, p: [f64; 2], merge: f64) -> usize {
        if let Some(i) = self.nodes.iter().position(|q| (q[0] - p[0]).hypot(q[1] - p[1]) <= merge) {
            return i;
        }
        self.nodes.push(p);
        self.neighbours.push(Vec::new());
        self.nodes.len() - 1
    }

    fn link(&mut self, a: usize, b: usize) {
        if a != b && !self.neighbours[a].contains(&b) {
            self.neighbours[a].push(b);
            self.neighbours[b].push(a);
        }
    }

    /// Nodes with three or more edges.
    pub fn junctions(&self) -> Vec<usize> {
        (0..self.nodes.len()).filter(|&i| self.neighbours[i].len() >= 3).collect()
    }
}

/// Drives a random walk over the route graph: at each node a uniformly random edge other than the one it
/// came from (turning back only at dead ends, or with `turn_back_probability`).
#[derive(Debug)]
pub struct Explorer {
    graph: RouteGraph,
    path: Polyline,
    /// Last two nodes of the planned path (previous, current end).
    tail: (usize, usize),
    s_m: f64,
    pursuit: Pursuit,
    turn_back_probability: f64,
    rng: ChaCha8Rng,
}

impl Explorer {
    pub fn new(
        config: &ExplorerConfig,
        limits: &MotionLimits,
        world: &World,
        start: Pose2,
        seed: u64,
    ) -> Result<Self, ControllerError> {
        let p = "controller.explorer";
        positive(p, "speed_m_s", config.speed_m_s)?;
        positive(p, "look_ahead_m", config.look_ahead_m)?;
        positive(p, "merge_distance_m", config.merge_distance_m)?;
        angle_0_180(p, "turn_in_place_deg", config.turn_in_place_deg)?;
        if !(0.0..=1.0).contains(&config.turn_back_probability) {
            return Err(config_error(&format!("{p}.turn_back_probability"), "must be in [0, 1]"));
        }
        let graph = RouteGraph::from_routes(&world.routes, config.merge_distance_m);
        if graph.nodes.len() < 2 {
            return Err(config_error(
                "controller.kind",
                format!("explorer: world {} has no route graph (no routes)", world.name),
            ));
        }
        let here = [start.x_m, start.y_m];
        let nearest = (0..graph.nodes.len())
            .min_by(|&a, &b| dist(graph.nodes[a], here).total_cmp(&dist(graph.nodes[b], here)))
            .expect("graph has nodes");
        // First edge: the neighbour best aligned with the start heading.
        let heading = [start.yaw_rad.cos(), start.yaw_rad.sin()];
        let next = graph.neighbours[nearest]
            .iter()
            .copied()
            .max_by(|&a, &b| {
                let score = |n: usize| {
                    let d = [graph.nodes[n][0] - graph.nodes[nearest][0], graph.nodes[n][1] - graph.nodes[nearest][1]];
                    (d[0] * heading[0] + d[1] * heading[1]) / d[0].hypot(d[1]).max(1e-9)
                };
                score(a).total_cmp(&score(b))
            })
            .ok_or_else(|| config_error("controller.kind", "explorer: the start node has no edges"))?;
        let path = Polyline::new(vec![graph.nodes[nearest], graph.nodes[next]]);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(3);
        Ok(Explorer {
            graph,
            path,
            tail: (nearest, next),
            s_m: 0.0,
            pursuit: Pursuit {
                speed_m_s: config.speed_m_s,
                look_ahead_m: config.look_ahead_m,
                turn_in_place_rad: config.turn_in_place_deg.to_radians(),
                max_yaw_rate_rad_s: limits.max_yaw_rate_deg_s.to_radians(),
            },
            turn_back_probability: config.turn_back_probability,
            rng,
        })
    }

    /// Appends the next node chosen at random at the path's end.
    fn extend(&mut self) {
        let (prev, cur) = self.tail;
        let options: Vec<usize> = self.graph.neighbours[cur].iter().copied().filter(|&n| n != prev).collect();
        let turn_back = self.turn_back_probability > 0.0 && self.rng.random::<f64>() < self.turn_back_probability;
        let next =
            if options.is_empty() || turn_back { prev } else { options[self.rng.random_range(0..options.len())] };
        self.path.push(self.graph.nodes[next]);
        self.tail = (cur, next);
    }

    /// Graph nodes visited or planned so far (for tests and plots).
    pub fn planned_points(&self) -> &[[f64; 2]] {
        &self.path.points
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl Controller for Explorer {
    fn command(&mut self, obs: &Observation) -> VelocityCommand {
        let p = [obs.pose.x_m, obs.pose.y_m];
        while self.path.length_m() < self.s_m + 2.0 * self.pursuit.look_ahead_m + 1.0 {
            self.extend();
        }
        let search = self.pursuit.look_ahead_m + 0.5;
        self.s_m = self.s_m.max(self.path.project(p, self.s_m, self.s_m + search));
        let goal = self.path.point_at(self.s_m + self.pursuit.look_ahead_m);
        self.pursuit.command(obs.pose, goal)
    }

    fn teleported(&mut self, pose: Pose2) {
        // Re-plan from the node nearest the new pose.
        let here = [pose.x_m, pose.y_m];
        let g = &self.graph;
        let nearest = (0..g.nodes.len()).min_by(|&a, &b| dist(g.nodes[a], here).total_cmp(&dist(g.nodes[b], here)));
        if let Some(n) = nearest {
            let prev = g.neighbours[n].first().copied().unwrap_or(n);
            self.path = Polyline::new(vec![g.nodes[n]]);
            self.tail = (prev, n);
            self.s_m = 0.0;
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// Meander
// ---------------------------------------------------------------------------------------------------

/// Meandering-motion settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeanderConfig {
    /// Cruise speed, m/s.
    pub speed_m_s: f64,
    /// Standard deviation of the random yaw rate, degrees per second (stationary value of the process).
    pub yaw_rate_sigma_deg_s: f64,
    /// Correlation time of the random yaw rate, seconds (larger = smoother, longer bends).
    pub yaw_rate_time_constant_s: f64,
    /// Obstacles closer than this (any sonar, along its beam) bend the path away, metres.
    pub avoid_distance_m: f64,
    /// Obstacles ahead closer than this stop the robot, which turns in place towards open space, metres.
    pub stop_distance_m: f64,
    /// Range sonar mounts used for obstacle avoidance.
    pub range_mounts: Vec<String>,
}

impl Default for MeanderConfig {
    fn default() -> Self {
        MeanderConfig {
            speed_m_s: 0.3,
            yaw_rate_sigma_deg_s: 20.0,
            yaw_rate_time_constant_s: 3.0,
            avoid_distance_m: 1.0,
            stop_distance_m: 0.5,
            range_mounts: default_ring(),
        }
    }
}

/// Meandering: the yaw rate is an Ornstein–Uhlenbeck process (dω = −ω/τ·dt + σ·√(2/τ)·dW, stationary
/// standard deviation σ), bent away from obstacles the sonars see and replaced by a turn in place towards
/// the more open side when something is right ahead.
#[derive(Debug)]
pub struct Meander {
    config: MeanderConfig,
    yaws_rad: Vec<f64>,
    omega_random_rad_s: f64,
    last_time_s: Option<f64>,
    turning: Option<f64>,
    max_yaw_rate_rad_s: f64,
    rng: ChaCha8Rng,
}

impl Meander {
    pub fn new(
        config: &MeanderConfig,
        limits: &MotionLimits,
        robot: &RobotModel,
        seed: u64,
    ) -> Result<Self, ControllerError> {
        let p = "controller.meander";
        positive(p, "speed_m_s", config.speed_m_s)?;
        if !(config.yaw_rate_sigma_deg_s >= 0.0 && config.yaw_rate_sigma_deg_s.is_finite()) {
            return Err(config_error(&format!("{p}.yaw_rate_sigma_deg_s"), "must be ≥ 0"));
        }
        positive(p, "yaw_rate_time_constant_s", config.yaw_rate_time_constant_s)?;
        positive(p, "avoid_distance_m", config.avoid_distance_m)?;
        positive(p, "stop_distance_m", config.stop_distance_m)?;
        if config.stop_distance_m >= config.avoid_distance_m {
            return Err(config_error(&format!("{p}.stop_distance_m"), "must be < avoid_distance_m"));
        }
        let yaws_rad = mount_yaws(robot, &config.range_mounts, &format!("{p}.range_mounts"))?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(4);
        Ok(Meander {
            config: config.clone(),
            yaws_rad,
            omega_random_rad_s: 0.0,
            last_time_s: None,
            turning: None,
            max_yaw_rate_rad_s: limits.max_yaw_rate_deg_s.to_radians(),
            rng,
        })
    }
}

impl Controller for Meander {
    fn command(&mut self, obs: &Observation) -> VelocityCommand {
        let c = &self.config;
        let dt = self.last_time_s.map_or(0.0, |t| (obs.time_s - t).max(0.0));
        self.last_time_s = Some(obs.time_s);
        // Exact OU update over dt.
        let tau = c.yaw_rate_time_constant_s;
        let sigma = c.yaw_rate_sigma_deg_s.to_radians();
        let decay = (-dt / tau).exp();
        let n: f64 = self.rng.sample(StandardNormal);
        self.omega_random_rad_s = self.omega_random_rad_s * decay + sigma * (1.0 - decay * decay).sqrt() * n;

        // Repulsion: each beam closer than avoid_distance pushes the heading away from its side.
        let mut front = f64::INFINITY;
        let (mut left_space, mut right_space) = (0.0, 0.0);
        let mut push = 0.0;
        for (&yaw, &range) in self.yaws_rad.iter().zip(obs.ranges_m) {
            if yaw.abs() < 35f64.to_radians() {
                front = front.min(range);
            }
            if yaw > 0.0 {
                left_space += range;
            } else {
                right_space += range;
            }
            if range < c.avoid_distance_m {
                let closeness = (c.avoid_distance_m - range) / (c.avoid_distance_m - c.stop_distance_m);
                push -= yaw.signum() * closeness.min(1.5) * yaw.cos().max(0.2);
            }
        }
        if let Some(direction) = self.turning {
            if front > c.avoid_distance_m {
                self.turning = None;
            } else {
                return VelocityCommand { v_m_s: 0.0, omega_rad_s: direction * self.max_yaw_rate_rad_s * 0.6 };
            }
        }
        if front < c.stop_distance_m {
            let direction = if left_space >= right_space { 1.0 } else { -1.0 };
            self.turning = Some(direction);
            self.omega_random_rad_s = 0.0;
            return VelocityCommand { v_m_s: 0.0, omega_rad_s: direction * self.max_yaw_rate_rad_s * 0.6 };
        }
        let slow = ((front - c.stop_distance_m) / (c.avoid_distance_m - c.stop_distance_m)).clamp(0.3, 1.0);
        let omega = (self.omega_random_rad_s + push * 0.6 * self.max_yaw_rate_rad_s)
            .clamp(-self.max_yaw_rate_rad_s, self.max_yaw_rate_rad_s);
        VelocityCommand { v_m_s: c.speed_m_s * slow, omega_rad_s: omega }
    }

    fn teleported(&mut self, _pose: Pose2) {
        self.turning = None;
    }

    fn range_mounts(&self) -> &[String] {
        &self.config.range_mounts
    }
}

// ---------------------------------------------------------------------------------------------------
// Replay
// ---------------------------------------------------------------------------------------------------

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

#[cfg(test)]
mod tests;
