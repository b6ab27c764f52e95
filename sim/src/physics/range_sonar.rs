//! The range sonar ring: each reading the first hit of a fan of rays across the mount's cone.

use super::*;

impl RobotPhysics {
    /// Range readings in metres of the named mounts, each the shortest hit of a fan of rays across the
    /// mount's cone in its horizontal plane (like the Pioneer sonar ring's first echo), capped at
    /// `physics.range_max_m`.
    pub fn range_scan(&self, mounts: &[String]) -> Result<Vec<f64>, PhysicsError> {
        let max = self.config.range_max_m;
        let half = self.config.range_cone_half_angle_deg.to_radians();
        let rays = self.config.range_rays.max(1);
        let mut out = Vec::with_capacity(mounts.len());
        for name in mounts {
            let pose = self.mount_pose(name)?;
            let Some(solids) = &self.solids else {
                out.push(max);
                continue;
            };
            let [w, x, y, z] = pose.rotation_wxyz;
            let q = DQuat::from_xyzw(x, y, z, w);
            let origin = DVec3::from_array(pose.position_m).as_vec3();
            let mut best = max;
            for k in 0..rays {
                let a = if rays == 1 { 0.0 } else { -half + 2.0 * half * k as f64 / (rays - 1) as f64 };
                let dir = (q * DVec3::new(a.cos(), a.sin(), 0.0)).as_vec3();
                if let Some(toi) = solids.cast_ray(&IsoPose::IDENTITY, &Ray::new(origin, dir), max as f32, true) {
                    best = best.min(toi as f64);
                }
            }
            out.push(best);
        }
        Ok(out)
    }
}
