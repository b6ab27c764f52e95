//! Small worlds and a robot built in code from primitives, for tests, benchmarks and as a fallback while
//! no bundled world or robot of that name exists. Boxes are meshed as closed solids (12 triangles each,
//! normals pointing out of the solid); the floor is a separate upward-facing quad at z = 0.

use std::collections::BTreeMap;

use echoslam_robots::{Inertial, MountFrame, RobotModel};
use echoslam_worlds::{AcousticProperties, FloorPlan, Material, RadioProperties, Route, World};
use parry3d::math::Vector;
use parry3d::shape::TriMesh;

/// Accumulates boxes and a floor into one triangle soup.
#[derive(Default)]
pub struct BoxWorldBuilder {
    vertices: Vec<Vector>,
    indices: Vec<[u32; 3]>,
    footprints: Vec<Vec<[f64; 2]>>,
    routes: Vec<Route>,
    bounds: [f64; 4],
}

impl BoxWorldBuilder {
    pub fn new() -> Self {
        BoxWorldBuilder { bounds: [f64::MAX, f64::MAX, f64::MIN, f64::MIN], ..Default::default() }
    }

    /// An axis-aligned solid box from `min_m` to `max_m` (metres).
    pub fn solid_box(mut self, min_m: [f64; 3], max_m: [f64; 3]) -> Self {
        let base = self.vertices.len() as u32;
        for i in 0..8u32 {
            let x = if i & 1 == 0 { min_m[0] } else { max_m[0] };
            let y = if i & 2 == 0 { min_m[1] } else { max_m[1] };
            let z = if i & 4 == 0 { min_m[2] } else { max_m[2] };
            self.vertices.push(Vector::new(x as f32, y as f32, z as f32));
        }
        // Each face as two counter-clockwise triangles seen from outside.
        const FACES: [[u32; 4]; 6] = [
            [0, 2, 3, 1], // bottom (-z)
            [4, 5, 7, 6], // top (+z)
            [0, 1, 5, 4], // -y
            [2, 6, 7, 3], // +y
            [0, 4, 6, 2], // -x
            [1, 3, 7, 5], // +x
        ];
        for [a, b, c, d] in FACES {
            self.indices.push([base + a, base + b, base + c]);
            self.indices.push([base + a, base + c, base + d]);
        }
        self.footprints.push(vec![
            [min_m[0], min_m[1]],
            [max_m[0], min_m[1]],
            [max_m[0], max_m[1]],
            [min_m[0], max_m[1]],
        ]);
        self.grow_bounds(min_m[0], min_m[1]);
        self.grow_bounds(max_m[0], max_m[1]);
        self
    }

    /// An upward-facing floor rectangle at z = 0 from (x0, y0) to (x1, y1).
    pub fn floor(mut self, x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        let base = self.vertices.len() as u32;
        for (x, y) in [(x0, y0), (x1, y0), (x1, y1), (x0, y1)] {
            self.vertices.push(Vector::new(x as f32, y as f32, 0.0));
        }
        self.indices.push([base, base + 1, base + 2]);
        self.indices.push([base, base + 2, base + 3]);
        self.grow_bounds(x0, y0);
        self.grow_bounds(x1, y1);
        self
    }

    /// A named route through `points` (metres).
    pub fn route(mut self, name: &str, points: Vec<[f64; 2]>, closed: bool) -> Self {
        self.routes.push(Route { name: name.to_string(), points, closed });
        self
    }

    fn grow_bounds(&mut self, x: f64, y: f64) {
        self.bounds = [self.bounds[0].min(x), self.bounds[1].min(y), self.bounds[2].max(x), self.bounds[3].max(y)];
    }

    pub fn build(self, name: &str) -> World {
        let triangles = self.indices.len();
        let mesh = TriMesh::new(self.vertices, self.indices).expect("fixture boxes form a valid mesh");
        World {
            name: name.to_string(),
            mesh,
            triangle_material: vec![0; triangles],
            materials: vec![plaster()],
            routes: self.routes,
            floor_plan: FloorPlan { footprints: self.footprints, bounds: self.bounds },
        }
    }
}

fn plaster() -> Material {
    Material {
        name: "plaster".to_string(),
        acoustic: AcousticProperties {
            band_centres_hz: vec![20e3, 40e3, 80e3, 160e3],
            absorption: vec![0.05, 0.07, 0.1, 0.15],
            scattering: vec![0.1, 0.1, 0.15, 0.2],
        },
        radio: RadioProperties { relative_permittivity: 2.9, conductivity_s_per_m: 0.02, roughness_m: 0.0 },
    }
}

/// A rectangular room of inner size `width_m` × `depth_m` with 0.1 m thick, 2.5 m high walls.
fn room(builder: BoxWorldBuilder, width_m: f64, depth_m: f64) -> BoxWorldBuilder {
    let (t, h) = (0.1, 2.5);
    builder
        .floor(-t, -t, width_m + t, depth_m + t)
        .solid_box([-t, -t, 0.0], [width_m + t, 0.0, h])
        .solid_box([-t, depth_m, 0.0], [width_m + t, depth_m + t, h])
        .solid_box([-t, 0.0, 0.0], [0.0, depth_m, h])
        .solid_box([width_m, 0.0, 0.0], [width_m + t, depth_m, h])
}

/// An office-like corridor loop: a 20 m × 12 m room around a 14 m × 6 m central block of offices, with a
/// few boxes (cabinets) along the corridor, and a closed 52 m route along the corridor's centre line
/// ("corridor", counter-clockwise from (1.5, 1.5)).
pub fn corridor_office() -> World {
    room(BoxWorldBuilder::new(), 20.0, 12.0)
        .solid_box([3.0, 3.0, 0.0], [17.0, 9.0, 2.5])
        .solid_box([6.0, 0.0, 0.0], [6.8, 0.5, 1.2])
        .solid_box([12.0, 11.4, 0.0], [13.5, 12.0, 0.9])
        .solid_box([19.5, 5.0, 0.0], [20.0, 6.0, 1.8])
        .route("corridor", vec![[1.5, 1.5], [18.5, 1.5], [18.5, 10.5], [1.5, 10.5]], true)
        .build("corridor-office")
}

/// An empty 12 m × 10 m room (floor and walls only) with a closed 20 m route: a 6 m × 4 m rectangle
/// ("loop20", counter-clockwise from (3, 3)).
pub fn open_room() -> World {
    room(BoxWorldBuilder::new(), 12.0, 10.0)
        .route("loop20", vec![[3.0, 3.0], [9.0, 3.0], [9.0, 7.0], [3.0, 7.0]], true)
        .build("open-room")
}

/// A Pioneer P3-DX-like robot (REFERENCES.md "Robots": wheel radius 0.0975 m, track 0.33 m, caster
/// 0.19 m behind the axle, 9 kg), with an 8-sonar front ring `range_sonar_0..7` at 90°, 50°, 30°, 10°,
/// −10°, −30°, −50°, −90° and echo sensor mounts `radar_tx`, `radar_rx_left`, `radar_rx_right`,
/// `sonar_emitter`, `ear_left`, `ear_right`.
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
    mounts.insert("radar_tx".into(), mount(0.10, 0.0, 0.50));
    mounts.insert("radar_rx_left".into(), mount(0.10, 0.08, 0.50));
    mounts.insert("radar_rx_right".into(), mount(0.10, -0.08, 0.50));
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
