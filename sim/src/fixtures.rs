//! Small worlds and a robot built in code, for tests and benchmarks: worlds from the worlds crate's
//! builder (axis-aligned boxes), a robot with the bundled Pioneer's geometry written out in code.

use std::collections::BTreeMap;

use echoslam_robots::{Inertial, MountFrame, RobotModel};
use echoslam_worlds::{BoxSpec, SurfaceKind, World, WorldSpec};

/// Adds an axis-aligned box from `min_m` to `max_m` (metres) of surface class `kind`.
pub fn add_box(spec: &mut WorldSpec, min_m: [f64; 3], max_m: [f64; 3], kind: SurfaceKind) {
    let mut b = BoxSpec::new(
        [0.5 * (min_m[0] + max_m[0]), 0.5 * (min_m[1] + max_m[1])],
        [max_m[0] - min_m[0], max_m[1] - min_m[1], max_m[2] - min_m[2]],
    );
    b.base_m = min_m[2];
    b.kind = kind;
    if kind == SurfaceKind::Wall {
        b.material = "plasterboard".to_string();
    }
    spec.add_box(b);
}

/// A rectangular room of inner size `width_m` × `depth_m` with 0.1 m thick walls of the full height.
pub fn room(name: &str, width_m: f64, depth_m: f64, height_m: f64) -> WorldSpec {
    let t = 0.1;
    let mut spec = World::builder();
    spec.name(name).height_m(height_m);
    add_box(&mut spec, [-t, -t, 0.0], [width_m + t, 0.0, height_m], SurfaceKind::Wall);
    add_box(&mut spec, [-t, depth_m, 0.0], [width_m + t, depth_m + t, height_m], SurfaceKind::Wall);
    add_box(&mut spec, [-t, 0.0, 0.0], [0.0, depth_m, height_m], SurfaceKind::Wall);
    add_box(&mut spec, [width_m, 0.0, 0.0], [width_m + t, depth_m, height_m], SurfaceKind::Wall);
    spec
}

/// An office-like corridor loop: a 20 m × 12 m room around a 14 m × 6 m central block of offices, with a
/// few cabinets along the corridor, and a closed 52 m route along the corridor's centre line
/// ("corridor", counter-clockwise from (1.5, 1.5)).
pub fn corridor_office() -> World {
    let mut spec = room("corridor-office", 20.0, 12.0, 2.5);
    add_box(&mut spec, [3.0, 3.0, 0.0], [17.0, 9.0, 2.5], SurfaceKind::Wall);
    add_box(&mut spec, [6.0, 0.0, 0.0], [6.8, 0.5, 1.2], SurfaceKind::Furniture);
    add_box(&mut spec, [12.0, 11.4, 0.0], [13.5, 12.0, 0.9], SurfaceKind::Furniture);
    add_box(&mut spec, [19.5, 5.0, 0.0], [20.0, 6.0, 1.8], SurfaceKind::Furniture);
    spec.add_route("corridor", &[[1.5, 1.5], [18.5, 1.5], [18.5, 10.5], [1.5, 10.5]], true);
    spec.build().expect("the fixture world is valid")
}

/// An empty 12 m × 10 m room (floor, ceiling and walls only) with a closed 20 m route: a 6 m × 4 m
/// rectangle ("loop20", counter-clockwise from (3, 3)).
pub fn open_room() -> World {
    let mut spec = room("open-room", 12.0, 10.0, 2.5);
    spec.add_route("loop20", &[[3.0, 3.0], [9.0, 3.0], [9.0, 7.0], [3.0, 7.0]], true);
    spec.build().expect("the fixture world is valid")
}

/// A Pioneer P3-DX-like robot (REFERENCES.md "Robots": wheel radius 0.0975 m, track 0.33 m, caster
/// 0.19 m behind the axle, 9 kg), with an 8-sonar front ring `range_sonar_0..7` at 90°, 50°, 30°, 10°,
/// −10°, −30°, −50°, −90° and echo sensor mounts `radar_tx`, `radar_rx`, `sonar_emitter`,
///, `ear_left`, `ear_right`.
pub fn pioneer_like() -> RobotModel {
    let mut mounts = BTreeMap::new();
    let ring_deg = [90.0f64, 50.0, 30.0, 10.0, -10.0, -30.0, -50.0, -90.0];
    let ring_xy = [
        [0.069, 0.136],
        [0.114, 0.119],
        [0.148, 0.078],
        [0.166, 0.027],
        [0.166, -0.027],
        [0.148, -0.078],
        [0.114, -0.119],
        [0.069, -0.136],
    ];
    for (i, (yaw_deg, xy)) in ring_deg.iter().zip(ring_xy).enumerate() {
        mounts.insert(
            format!("range_sonar_{i}"),
            MountFrame { xyz_m: [xy[0], xy[1], 0.21], rpy_rad: [0.0, 0.0, yaw_deg.to_radians()] },
        );
    }
    let mount = |x: f64, y: f64, z: f64| MountFrame { xyz_m: [x, y, z], rpy_rad: [0.0; 3] };
    mounts.insert("radar_tx".into(), mount(0.10, 0.03, 0.50));
    mounts.insert("radar_rx".into(), mount(0.10, -0.03, 0.50));
    mounts.insert("sonar_emitter".into(), mount(0.15, 0.0, 0.50));
    mounts.insert("ear_left".into(), mount(0.14, 0.03, 0.52));
    mounts.insert("ear_right".into(), mount(0.14, -0.03, 0.52));
    RobotModel {
        name: "pioneer-like".to_string(),
        wheel_radius_m: 0.0975,
        wheel_width_m: 0.047,
        track_m: 0.33,
        axle_height_m: 0.0975,
        chassis_half_extents_m: [0.2, 0.13, 0.1],
        chassis_offset_m: [-0.04, 0.0, 0.19],
        chassis: Inertial { mass_kg: 9.0, inertia_diag_kg_m2: [0.11, 0.15, 0.21] },
        wheel: Inertial { mass_kg: 0.5, inertia_diag_kg_m2: [0.0013, 0.0024, 0.0013] },
        caster_radius_m: 0.0375,
        caster_xy_m: [-0.19, 0.0],
        max_wheel_torque_nm: 4.0,
        max_wheel_speed_rad_s: 12.3,
        mounts,
    }
}
