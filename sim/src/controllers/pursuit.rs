//! Polylines and pure pursuit: the steering law every route-driving controller shares.

use super::*;

/// A polyline with cumulative arc length, metres.
#[derive(Clone, Debug)]
pub(super) struct Polyline {
    pub(super) points: Vec<[f64; 2]>,
    pub(super) arc_m: Vec<f64>,
}

impl Polyline {
    pub(super) fn new(points: Vec<[f64; 2]>) -> Self {
        let mut line = Polyline { points: Vec::new(), arc_m: Vec::new() };
        for p in points {
            line.push(p);
        }
        line
    }

    pub(super) fn push(&mut self, p: [f64; 2]) {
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

    pub(super) fn length_m(&self) -> f64 {
        self.arc_m.last().copied().unwrap_or(0.0)
    }

    /// Drops the points before the segment that holds arc length `s`, keeping at least one segment;
    /// done once the dead points are many, so that dropping costs O(1) a point.
    pub(super) fn drop_before(&mut self, s: f64) {
        let dead = self.arc_m[1.min(self.arc_m.len())..].partition_point(|&a| a <= s).min(self.points.len().saturating_sub(2));
        if dead > 0 && (dead >= 64 || 2 * dead >= self.points.len()) {
            self.points.drain(..dead);
            self.arc_m.drain(..dead);
        }
    }

    pub(super) fn point_at(&self, s: f64) -> [f64; 2] {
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
    pub(super) fn project(&self, p: [f64; 2], s_min: f64, s_max: f64) -> f64 {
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
pub(super) struct Pursuit {
    pub(super) speed_m_s: f64,
    pub(super) look_ahead_m: f64,
    pub(super) turn_in_place_rad: f64,
    pub(super) max_yaw_rate_rad_s: f64,
}

impl Pursuit {
    /// Pure pursuit (Coulter 1992): steer on the circle through the robot and the goal point:
    /// κ = 2·sin α / L_d, ω = v·κ, with α the goal's bearing and L_d its distance. Goals more than
    /// `turn_in_place` off the heading are first turned to in place; v drops so that |ω| ≤ ω_max.
    pub(super) fn command(&self, pose: Pose2, goal: [f64; 2]) -> VelocityCommand {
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
