//! Keeps a wall at a set distance on one side with the range sonar ring (the autonomous behaviour of
//! RatSLAM's corridor-loop experiment).

use super::*;

/// Side of the robot a wall is kept on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WallSide {
    Left,
    Right,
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
