//! Procedural self-similar floors: a grid of identical rooms separated by corridors (BatSLAM 2.0's
//! "indoor floor" idea: 3 × 3 rooms, 1.5 m corridors, deliberately self-similar). Door sides, door
//! offsets and furniture placement come from a seeded ChaCha8 generator, so one seed gives one floor.

use crate::error::{FieldError, WorldError};
use crate::spec::{BoxSpec, RouteGraphSpec, WallSpec, WorldSpec};
use crate::World;
use rand::{Rng, SeedableRng};

/// Parameters of [`generate_grid_floor`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridFloorConfig {
    /// World name.
    pub name: String,
    /// Rooms along y (≥ 1).
    pub rows: u32,
    /// Rooms along x (≥ 1).
    pub cols: u32,
    /// Room side in metres, measured between wall centrelines (≥ 2).
    pub room_size_m: f64,
    /// Clear corridor width in metres between wall faces (≥ 1).
    pub corridor_width_m: f64,
    /// Door width in metres (≥ 0.9 so a route through it keeps 0.45 m clearance).
    pub door_width_m: f64,
    /// Door height in metres.
    pub door_height_m: f64,
    /// Room wall thickness in metres.
    pub wall_thickness_m: f64,
    /// Outer wall thickness in metres.
    pub outer_wall_thickness_m: f64,
    /// Ceiling (and wall) height in metres.
    pub height_m: f64,
    /// Put a desk, a cabinet and sometimes a shelf in each room of at least 3 m.
    pub furnish: bool,
    /// Seed of the layout generator.
    pub seed: u64,
}

impl Default for GridFloorConfig {
    fn default() -> Self {
        GridFloorConfig {
            name: "grid-floor".to_string(),
            rows: 3,
            cols: 3,
            room_size_m: 4.0,
            corridor_width_m: 1.5,
            door_width_m: 1.0,
            door_height_m: 2.1,
            wall_thickness_m: 0.12,
            outer_wall_thickness_m: 0.3,
            height_m: 2.8,
            furnish: true,
            seed: 0,
        }
    }
}

/// Door clearance from a room corner (metres beyond the mitre), keeps jambs away from the corner.
const DOOR_CORNER_MARGIN_M: f64 = 0.3;

impl GridFloorConfig {
    /// Check every parameter; errors name the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        let positive = |field: &str, v: f64, min: f64| {
            if v.is_finite() && v >= min {
                Ok(())
            } else {
                Err(FieldError::new(field, format!("must be a number ≥ {min} (got {v})")))
            }
        };
        if self.rows == 0 || self.rows > 64 {
            return Err(FieldError::new("rows", "must be in 1..=64"));
        }
        if self.cols == 0 || self.cols > 64 {
            return Err(FieldError::new("cols", "must be in 1..=64"));
        }
        positive("room_size_m", self.room_size_m, 2.0)?;
        positive("corridor_width_m", self.corridor_width_m, 1.0)?;
        positive("door_width_m", self.door_width_m, 0.9)?;
        positive("door_height_m", self.door_height_m, 1.0)?;
        positive("wall_thickness_m", self.wall_thickness_m, 0.01)?;
        positive("outer_wall_thickness_m", self.outer_wall_thickness_m, 0.01)?;
        positive("height_m", self.height_m, 1.0)?;
        let usable = self.room_size_m - self.wall_thickness_m - 2.0 * DOOR_CORNER_MARGIN_M;
        if self.door_width_m > usable {
            return Err(FieldError::new(
                "door_width_m",
                format!("{} m does not fit in a {} m room side (at most {usable:.2} m)", self.door_width_m, self.room_size_m),
            ));
        }
        Ok(())
    }

    /// The world as a [`WorldSpec`] (for inspection or saving as TOML).
    pub fn to_spec(&self) -> Result<WorldSpec, FieldError> {
        self.validate()?;
        Ok(layout(self))
    }
}

/// Generate a self-similar grid floor: `rows × cols` rooms, each with one door onto the corridor grid that
/// surrounds every room; the route `ring` (closed) follows the outer corridor, `cross` (open) the middle
/// corridor; the route graph has a junction at every corridor crossing, one in front of each door and one
/// in each room (at mid-depth, in line with its door). Deterministic for a given config (seeded ChaCha8).
pub fn generate_grid_floor(config: &GridFloorConfig) -> Result<World, WorldError> {
    let spec = config.to_spec().map_err(|e| e.in_file("grid floor config"))?;
    spec.build()
}

fn layout(cfg: &GridFloorConfig) -> WorldSpec {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
    let (s, c, t, tt) = (cfg.room_size_m, cfg.corridor_width_m, cfg.wall_thickness_m, cfg.outer_wall_thickness_m);
    let pitch = s + c + t;
    let x0 = tt / 2.0 + c + t / 2.0;
    let width = 2.0 * x0 + (cfg.cols - 1) as f64 * pitch + s;
    let depth = 2.0 * x0 + (cfg.rows - 1) as f64 * pitch + s;
    let corridor = |k: u32| x0 - t / 2.0 - c / 2.0 + k as f64 * pitch;

    let mut spec = WorldSpec::new(&cfg.name, cfg.height_m);
    spec.add_wall(
        WallSpec::ring(&[[0.0, 0.0], [width, 0.0], [width, depth], [0.0, depth]])
            .thickness_m(tt)
            .material("concrete"),
    );
    let mut graph = RouteGraphSpec::default();
    let junction = |i: u32, j: u32| format!("j{i}_{j}");
    for i in 0..=cfg.rows {
        for j in 0..=cfg.cols {
            graph.nodes.push(crate::spec::JunctionSpec { name: junction(i, j), position_m: [corridor(j), corridor(i)] });
        }
    }
    // Door nodes per corridor piece: key (horizontal?, line index, piece index) → (coordinate, name).
    let mut doors_on: std::collections::BTreeMap<(bool, u32, u32), Vec<(f64, String)>> = Default::default();
    for i in 0..cfg.rows {
        for j in 0..cfg.cols {
            let (rx, ry) = (x0 + j as f64 * pitch, x0 + i as f64 * pitch);
            let side: u32 = rng.random_range(0..4);
            let lo = t / 2.0 + DOOR_CORNER_MARGIN_M;
            let hi = s - t / 2.0 - DOOR_CORNER_MARGIN_M - cfg.door_width_m;
            let offset = if hi > lo { rng.random_range(lo..hi) } else { lo };
            // Ring runs counter-clockwise from the south-west corner: side 0 south, 1 east, 2 north, 3 west.
            let corners = [[rx, ry], [rx + s, ry], [rx + s, ry + s], [rx, ry + s]];
            spec.add_wall(
                WallSpec::ring(&corners)
                    .thickness_m(t)
                    .material("plasterboard")
                    .door(side as f64 * s + offset, cfg.door_width_m, cfg.door_height_m),
            );
            // Door centre and outward direction.
            let along = offset + cfg.door_width_m / 2.0;
            let a = corners[side as usize];
            let b = corners[((side + 1) % 4) as usize];
            let dir = [(b[0] - a[0]) / s, (b[1] - a[1]) / s];
            let out = [dir[1], -dir[0]]; // right of a counter-clockwise ring = outside
            let centre = [a[0] + dir[0] * along, a[1] + dir[1] * along];
            let reach = t / 2.0 + c / 2.0;
            let door_node = [centre[0] + out[0] * reach, centre[1] + out[1] * reach];
            // Room node at mid-depth on the door's axis, so the room–door edge passes straight through it.
            let room_node = [centre[0] - out[0] * s / 2.0, centre[1] - out[1] * s / 2.0];
            let (dn, rn) = (format!("door{i}_{j}"), format!("room{i}_{j}"));
            graph.nodes.push(crate::spec::JunctionSpec { name: dn.clone(), position_m: door_node });
            graph.nodes.push(crate::spec::JunctionSpec { name: rn.clone(), position_m: room_node });
            graph.edges.push([rn, dn.clone()]);
            let key = match side {
                0 => (true, i, j),
                2 => (true, i + 1, j),
                3 => (false, j, i),
                _ => (false, j + 1, i),
            };
            let coordinate = if key.0 { door_node[0] } else { door_node[1] };
            doors_on.entry(key).or_default().push((coordinate, dn));
            if cfg.furnish && s >= 3.0 {
                furnish_room(&mut spec, &mut rng, [rx, ry], s, t, side);
            }
        }
    }
    // Corridor edges, split at door nodes.
    for horizontal in [true, false] {
        let (lines, pieces) = if horizontal { (cfg.rows, cfg.cols) } else { (cfg.cols, cfg.rows) };
        for line in 0..=lines {
            for piece in 0..pieces {
                let (a, b) = if horizontal {
                    (junction(line, piece), junction(line, piece + 1))
                } else {
                    (junction(piece, line), junction(piece + 1, line))
                };
                let mut chain = vec![a];
                if let Some(doors) = doors_on.get_mut(&(horizontal, line, piece)) {
                    doors.sort_by(|x, y| x.0.total_cmp(&y.0));
                    chain.extend(doors.iter().map(|d| d.1.clone()));
                }
                chain.push(b);
                for w in chain.windows(2) {
                    graph.edges.push([w[0].clone(), w[1].clone()]);
                }
            }
        }
    }
    spec.route_graph = graph;
    let (e, n) = (corridor(cfg.cols), corridor(cfg.rows));
    let w0 = corridor(0);
    spec.add_route("ring", &[[w0, w0], [e, w0], [e, n], [w0, n]], true);
    let mid = corridor(cfg.rows / 2);
    spec.add_route("cross", &[[w0, mid], [e, mid]], false);
    spec
}

/// A desk against the wall opposite the door, a metal cabinet and sometimes a shelf against the side walls
/// at the desk end, so the room's mid-depth line and the doorway stay free.
fn furnish_room(spec: &mut WorldSpec, rng: &mut rand_chacha::ChaCha8Rng, origin: [f64; 2], s: f64, t: f64, door_side: u32) {
    let inner = s / 2.0 - t / 2.0; // centre to inner wall face
    let centre = [origin[0] + s / 2.0, origin[1] + s / 2.0];
    // Unit vectors from the centre towards each side (0 south, 1 east, 2 north, 3 west).
    let towards = |side: u32| match side % 4 {
        0 => [0.0, -1.0],
        1 => [1.0, 0.0],
        2 => [0.0, 1.0],
        _ => [-1.0, 0.0],
    };
    let place = |side: u32, depth: f64, along: f64| {
        let d = towards(side);
        let off = inner - depth / 2.0 - 0.02;
        [centre[0] + d[0] * off - d[1] * along, centre[1] + d[1] * off + d[0] * along]
    };
    let yaw = |side: u32| if side.is_multiple_of(2) { 0.0 } else { 90.0 };
    let far = (door_side + 2) % 4;
    let shift = rng.random_range(-0.3..0.3);
    let desk = place(far, 0.7, shift);
    spec.add_box(BoxSpec { name: String::new(), centre_m: desk, size_m: [1.4, 0.7, 0.75], yaw_deg: yaw(far), ..BoxSpec::default() });
    // Cabinet against one of the side walls, at the end next to the desk wall.
    let side_wall = if rng.random_bool(0.5) { (door_side + 1) % 4 } else { (door_side + 3) % 4 };
    let f = towards(far);
    let sw = towards(side_wall);
    let along_far = (f[0] * -sw[1] + f[1] * sw[0]) * (inner - 0.45 - 0.1);
    let cabinet = place(side_wall, 0.5, along_far);
    spec.add_box(BoxSpec {
        centre_m: cabinet,
        size_m: [0.9, 0.5, 1.6],
        yaw_deg: yaw(side_wall),
        material: "metal".to_string(),
        ..BoxSpec::default()
    });
    if rng.random_bool(0.5) {
        let other = (side_wall + 2) % 4;
        let o = towards(other);
        let shelf = place(other, 0.35, (f[0] * -o[1] + f[1] * o[0]) * (inner - 0.6 - 0.1));
        spec.add_box(BoxSpec { centre_m: shelf, size_m: [1.2, 0.35, 1.8], yaw_deg: yaw(other), ..BoxSpec::default() });
    }
}
