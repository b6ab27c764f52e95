//! Pure pursuit along one of the world's routes: forward laps, reverse laps, then closing forward laps.

use super::*;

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
    pub(super) plan: RoutePlan,
    leg: u64,
    pub(super) line: LegLine,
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
