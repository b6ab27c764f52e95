//! What the examples share: the office route's chassis poses, the sensors' mount poses on the robot, and
//! the calling thread's on-CPU clock.
// Each example and bench that includes this module uses a part of it.
#![allow(dead_code)]

use echoslam_robots::RobotModel;
use echoslam_sensors::config::SensorConfig;
use echoslam_sensors::Pose3;
use echoslam_worlds::World;

/// What the pulse examples run: the bundled office, a sensor preset on the pioneer-p3dx, and the
/// sensor's emitter and receiver poses every 2 m along the office route (each pose in a discovery
/// cell of its own).
pub struct OfficeRoute {
    pub world: World,
    pub config: SensorConfig,
    pub poses: Vec<(Pose3, Vec<Pose3>)>,
}

/// The [`OfficeRoute`] of `preset`, with `diffuse_rays` diffuse rays where given; exits with a message
/// for an unknown preset.
pub fn office_route(preset: &str, diffuse_rays: Option<usize>) -> OfficeRoute {
    let world = World::bundled("office").expect("office");
    let robot = RobotModel::bundled("pioneer-p3dx").expect("robot");
    let Some(mut config) = SensorConfig::preset(preset) else {
        eprintln!("no sensor preset named {preset:?}");
        std::process::exit(2)
    };
    if let Some(rays) = diffuse_rays {
        config.paths.diffuse.rays = rays;
    }
    let poses = route_poses(&world, 2.0)
        .iter()
        .map(|c| (mount(&robot, c, &config.emitter.mount), config.receivers.iter().map(|r| mount(&robot, c, &r.mount)).collect()))
        .collect();
    OfficeRoute { world, config, poses }
}

/// On-CPU time of the calling thread in ns (POSIX thread CPU clock), None where it cannot be read. Not
/// `/proc/thread-self/schedstat`, which some kernels advance only at scheduler ticks (4 ms here).
pub fn thread_cpu_ns() -> Option<u64> {
    #[cfg(unix)]
    {
        let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: `t` is a valid timespec for the call to write into.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
        (rc == 0).then(|| t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// The mount pose of `name` on the robot for a chassis pose.
pub fn mount(robot: &RobotModel, chassis: &Pose3, name: &str) -> Pose3 {
    let frame = robot.mount(name).expect("preset mount on the robot");
    chassis.compose(&Pose3 { position_m: frame.xyz_m, rotation_wxyz: frame.quaternion_wxyz() })
}

/// Chassis poses every `step_m` along the world's first route, heading along it.
pub fn route_poses(world: &World, step_m: f64) -> Vec<Pose3> {
    let route = world.routes.first().expect("bundled world has a route");
    let mut out = Vec::new();
    let mut s0 = 0.0;
    for (a, b) in route.segments() {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let yaw = (b[1] - a[1]).atan2(b[0] - a[0]);
        let mut s = s0;
        while s < len {
            let t = s / len;
            out.push(Pose3::from_position_yaw([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), 0.0], yaw));
            s += step_m;
        }
        s0 = s - len;
    }
    out
}
