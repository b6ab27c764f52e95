//! Smooth random heading changes with obstacle avoidance (Takeuchi et al.'s meandering mapping phase,
//! which multiplies path crossings).

use super::*;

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
