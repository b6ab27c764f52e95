//! The world file format (TOML) as plain data, its validation, and parsing with field paths.
//!
//! Every length is in metres, every angle in degrees; the floor is z = 0 and z points up. A
//! [`WorldSpec`] can also be built in code (`add_wall`, `add_box`, ...) and turned into a
//! [`crate::World`] with [`WorldSpec::build`].
//!
//! ```toml
//! name = "example"
//! height_m = 3.0                      # ceiling; the floor (z = 0) and ceiling are meshed automatically
//! floor_material = "vinyl"
//! ceiling_material = "ceiling_board"
//! # bounds_m = [0.0, 0.0, 10.0, 6.0]  # floor extent; default: bounds of all solids and routes
//!
//! [[materials]]                       # custom entries after the built-in library
//! name = "felt"
//! like = "fabric"                     # start from a built-in, replace some values
//! absorption = [0.95]                 # one value for all bands, or one per band
//!
//! [[walls]]                           # a slab centred on the polyline; mitred joints
//! points = [[0.0, 0.0], [10.0, 0.0], [10.0, 6.0], [0.0, 6.0]]
//! closed = true
//! thickness_m = 0.2
//! material = "concrete"
//! doors = [{ distance_m = 2.0, width_m = 1.0, height_m = 2.1 }]  # near edge 2 m along the polyline
//!
//! [[boxes]]
//! centre_m = [3.0, 2.0]
//! size_m = [1.6, 0.8, 0.75]
//! yaw_deg = 15.0
//! material = "wood"                   # kind = "furniture" (default), "pillar" or "wall"
//!
//! [[cylinders]]
//! centre_m = [7.0, 3.0]
//! radius_m = 0.3                      # height_m defaults to floor-to-ceiling
//! segments = 24
//!
//! [[meshes]]
//! path = "meshes/machine.obj"         # .obj or .stl, relative to this file
//! translation_m = [8.0, 1.0, 0.0]
//! yaw_deg = 90.0
//! scale = 1.0
//! up_axis = "z"                       # or "y"
//! material = "metal"
//!
//! [[routes]]
//! name = "loop"
//! closed = true
//! points = [[1.0, 1.0], [9.0, 1.0], [9.0, 5.0], [1.0, 5.0]]
//!
//! [route_graph]
//! nodes = [{ name = "a", position_m = [1.0, 1.0] }, { name = "b", position_m = [9.0, 1.0] }]
//! edges = [["a", "b"]]
//! ```

use crate::error::FieldError;
use crate::material::STANDARD_BAND_CENTRES_HZ;
use serde::{Deserialize, Serialize};

/// What a surface belongs to, so physics and echo models can treat classes differently.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SurfaceKind {
    /// The floor plane z = 0.
    Floor,
    /// The ceiling plane z = height_m.
    Ceiling,
    /// Walls and partitions.
    Wall,
    /// Desks, cabinets, shelves, benches, machines.
    #[default]
    Furniture,
    /// Pillars and columns.
    Pillar,
    /// Imported OBJ / STL meshes.
    Imported,
}

/// A whole world file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldSpec {
    /// World name (used in reports).
    pub name: String,
    /// Ceiling height in metres (floor at 0).
    pub height_m: f64,
    /// Material of the floor (built-in or from `materials`).
    pub floor_material: String,
    /// Material of the ceiling.
    pub ceiling_material: String,
    /// Floor / ceiling extent [min_x, min_y, max_x, max_y] in metres; default: bounds of all solids.
    pub bounds_m: Option<[f64; 4]>,
    /// Custom materials added to the built-in library.
    pub materials: Vec<MaterialSpec>,
    /// Wall polylines.
    pub walls: Vec<WallSpec>,
    /// Boxes (desks, cabinets, shelves, benches, machines).
    pub boxes: Vec<BoxSpec>,
    /// Vertical cylinders (pillars, tanks, bins).
    pub cylinders: Vec<CylinderSpec>,
    /// Imported OBJ / STL meshes.
    pub meshes: Vec<MeshSpec>,
    /// Named routes.
    pub routes: Vec<RouteSpec>,
    /// Junction graph for random exploration.
    pub route_graph: RouteGraphSpec,
}

impl Default for WorldSpec {
    fn default() -> Self {
        WorldSpec {
            name: "unnamed".to_string(),
            height_m: 3.0,
            floor_material: "vinyl".to_string(),
            ceiling_material: "ceiling_board".to_string(),
            bounds_m: None,
            materials: Vec::new(),
            walls: Vec::new(),
            boxes: Vec::new(),
            cylinders: Vec::new(),
            meshes: Vec::new(),
            routes: Vec::new(),
            route_graph: RouteGraphSpec::default(),
        }
    }
}

/// Largest relative permittivity ε' a material may state.
pub const MAX_RELATIVE_PERMITTIVITY: f64 = 1e9;
/// Largest conductivity a material may state, S/m.
pub const MAX_CONDUCTIVITY_S_PER_M: f64 = 1e12;

/// A custom material: either complete, or `like` a built-in one with some values replaced.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialSpec {
    /// Name (must not be a built-in name).
    pub name: String,
    /// Built-in material to start from (optional).
    pub like: Option<String>,
    /// Band centres in Hz (default: the standard 20–160 kHz bands).
    pub band_centres_hz: Option<Vec<f64>>,
    /// Absorption α per band (0..=1), or one value for all bands.
    pub absorption: Option<Vec<f64>>,
    /// Scattering s per band (0..=1), or one value for all bands.
    pub scattering: Option<Vec<f64>>,
    /// Real relative permittivity ε' (≥ 1).
    pub relative_permittivity: Option<f64>,
    /// Conductivity σ in S/m (≥ 0).
    pub conductivity_s_per_m: Option<f64>,
    /// RMS surface roughness in metres (≥ 0).
    pub roughness_m: Option<f64>,
}

/// A wall: a slab of `thickness_m` centred on a polyline, standing on the floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WallSpec {
    /// Optional name (default `walls[i]`).
    pub name: String,
    /// Centreline points (x, y) in metres, at least 2.
    pub points: Vec<[f64; 2]>,
    /// True when the last point joins the first (a closed ring of wall).
    pub closed: bool,
    /// Height in metres (default: the ceiling height).
    pub height_m: Option<f64>,
    /// Thickness in metres (> 0).
    pub thickness_m: f64,
    /// Material name.
    pub material: String,
    /// Door gaps cut through the slab.
    pub doors: Vec<DoorSpec>,
}

impl Default for WallSpec {
    fn default() -> Self {
        WallSpec {
            name: String::new(),
            points: Vec::new(),
            closed: false,
            height_m: None,
            thickness_m: 0.12,
            material: "plasterboard".to_string(),
            doors: Vec::new(),
        }
    }
}

impl WallSpec {
    /// An open wall along `points` with the default thickness and material.
    pub fn new(points: &[[f64; 2]]) -> Self {
        WallSpec { points: points.to_vec(), ..Default::default() }
    }

    /// A closed ring of wall through `points`.
    pub fn ring(points: &[[f64; 2]]) -> Self {
        WallSpec { points: points.to_vec(), closed: true, ..Default::default() }
    }

    /// Set the thickness in metres.
    pub fn thickness_m(mut self, thickness_m: f64) -> Self {
        self.thickness_m = thickness_m;
        self
    }

    /// Set the material name.
    pub fn material(mut self, material: &str) -> Self {
        self.material = material.to_string();
        self
    }

    /// Set the height in metres.
    pub fn height_m(mut self, height_m: f64) -> Self {
        self.height_m = Some(height_m);
        self
    }

    /// Add a door gap whose near edge is `distance_m` along the polyline.
    pub fn door(mut self, distance_m: f64, width_m: f64, height_m: f64) -> Self {
        self.doors.push(DoorSpec { distance_m, width_m, height_m });
        self
    }
}

/// A door: a gap through a wall from the floor to `height_m`, leaving a lintel above.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DoorSpec {
    /// Distance in metres along the wall polyline from its first point to the near edge of the gap.
    pub distance_m: f64,
    /// Gap width in metres along the wall.
    pub width_m: f64,
    /// Gap height in metres (≥ the wall height: no lintel).
    pub height_m: f64,
}

impl Default for DoorSpec {
    fn default() -> Self {
        DoorSpec { distance_m: 0.0, width_m: 0.9, height_m: 2.1 }
    }
}

/// A box standing on (or raised above) the floor, rotated by `yaw_deg` about its vertical axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxSpec {
    /// Optional name (default `boxes[i]`).
    pub name: String,
    /// Centre of the footprint (x, y) in metres.
    pub centre_m: [f64; 2],
    /// Height of the bottom face above the floor in metres.
    pub base_m: f64,
    /// Size (x, y, z) in metres before rotation, all > 0.
    pub size_m: [f64; 3],
    /// Rotation about z in degrees (counter-clockwise seen from above).
    pub yaw_deg: f64,
    /// Material name.
    pub material: String,
    /// Surface class (`furniture`, `pillar`, `wall` or `imported`).
    pub kind: SurfaceKind,
}

impl Default for BoxSpec {
    fn default() -> Self {
        BoxSpec {
            name: String::new(),
            centre_m: [0.0, 0.0],
            base_m: 0.0,
            size_m: [1.0, 1.0, 1.0],
            yaw_deg: 0.0,
            material: "wood".to_string(),
            kind: SurfaceKind::Furniture,
        }
    }
}

impl BoxSpec {
    /// A wooden furniture box of `size_m` centred at `centre_m`.
    pub fn new(centre_m: [f64; 2], size_m: [f64; 3]) -> Self {
        BoxSpec { centre_m, size_m, ..Default::default() }
    }

    /// Set the material name.
    pub fn material(mut self, material: &str) -> Self {
        self.material = material.to_string();
        self
    }

    /// Set the yaw in degrees.
    pub fn yaw_deg(mut self, yaw_deg: f64) -> Self {
        self.yaw_deg = yaw_deg;
        self
    }
}

/// A vertical cylinder (pillar, column, tank), approximated by a prism of `segments` sides.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CylinderSpec {
    /// Optional name (default `cylinders[i]`).
    pub name: String,
    /// Axis position (x, y) in metres.
    pub centre_m: [f64; 2],
    /// Height of the bottom above the floor in metres.
    pub base_m: f64,
    /// Radius in metres (> 0); the prism's vertices lie on this circle.
    pub radius_m: f64,
    /// Height in metres (default: from the base up to the ceiling).
    pub height_m: Option<f64>,
    /// Material name.
    pub material: String,
    /// Number of sides, 3..=128 (16–32 recommended).
    pub segments: u32,
    /// Surface class (`pillar`, `furniture`, ...).
    pub kind: SurfaceKind,
}

impl Default for CylinderSpec {
    fn default() -> Self {
        CylinderSpec {
            name: String::new(),
            centre_m: [0.0, 0.0],
            base_m: 0.0,
            radius_m: 0.2,
            height_m: None,
            material: "concrete".to_string(),
            segments: 24,
            kind: SurfaceKind::Pillar,
        }
    }
}

impl CylinderSpec {
    /// A floor-to-ceiling concrete pillar of `radius_m` at `centre_m`.
    pub fn new(centre_m: [f64; 2], radius_m: f64) -> Self {
        CylinderSpec { centre_m, radius_m, ..Default::default() }
    }
}

/// Which axis of an imported mesh points up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// z up (as this world).
    #[default]
    Z,
    /// y up (common in OBJ exports); rotated by +90° about x on import.
    Y,
}

/// An imported triangle mesh (OBJ or STL, chosen by extension), transformed scale → yaw → translation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeshSpec {
    /// Optional name (default `meshes[i]`).
    pub name: String,
    /// File path, relative to the world file's folder.
    pub path: String,
    /// Translation (x, y, z) in metres.
    pub translation_m: [f64; 3],
    /// Rotation about z in degrees.
    pub yaw_deg: f64,
    /// Uniform scale (> 0), e.g. 0.001 for files in millimetres.
    pub scale: f64,
    /// Material name.
    pub material: String,
    /// Up axis of the file.
    pub up_axis: UpAxis,
}

impl Default for MeshSpec {
    fn default() -> Self {
        MeshSpec {
            name: String::new(),
            path: String::new(),
            translation_m: [0.0; 3],
            yaw_deg: 0.0,
            scale: 1.0,
            material: "plastic".to_string(),
            up_axis: UpAxis::Z,
        }
    }
}

/// A named route (polyline or loop) in free space.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RouteSpec {
    /// Unique name.
    pub name: String,
    /// Waypoints (x, y) in metres.
    pub points: Vec<[f64; 2]>,
    /// True when the route returns from the last point to the first.
    pub closed: bool,
}

/// Junction graph: named nodes and undirected edges between them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RouteGraphSpec {
    /// Junctions.
    pub nodes: Vec<JunctionSpec>,
    /// Edges as pairs of node names.
    pub edges: Vec<[String; 2]>,
}

/// One junction of the route graph.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JunctionSpec {
    /// Unique name.
    pub name: String,
    /// Position (x, y) in metres.
    pub position_m: [f64; 2],
}

impl WorldSpec {
    /// An empty world `name` with ceiling height `height_m`.
    pub fn new(name: &str, height_m: f64) -> Self {
        WorldSpec { name: name.to_string(), height_m, ..Default::default() }
    }

    /// Set the name.
    pub fn name(&mut self, name: &str) -> &mut Self {
        self.name = name.to_string();
        self
    }

    /// Set the ceiling height in metres.
    pub fn height_m(&mut self, height_m: f64) -> &mut Self {
        self.height_m = height_m;
        self
    }

    /// Add a custom material.
    pub fn add_material(&mut self, material: MaterialSpec) -> &mut Self {
        self.materials.push(material);
        self
    }

    /// Add a wall.
    pub fn add_wall(&mut self, wall: WallSpec) -> &mut Self {
        self.walls.push(wall);
        self
    }

    /// Add a box.
    pub fn add_box(&mut self, b: BoxSpec) -> &mut Self {
        self.boxes.push(b);
        self
    }

    /// Add a cylinder.
    pub fn add_cylinder(&mut self, cylinder: CylinderSpec) -> &mut Self {
        self.cylinders.push(cylinder);
        self
    }

    /// Add an imported mesh.
    pub fn add_mesh(&mut self, mesh: MeshSpec) -> &mut Self {
        self.meshes.push(mesh);
        self
    }

    /// Add a route.
    pub fn add_route(&mut self, name: &str, points: &[[f64; 2]], closed: bool) -> &mut Self {
        self.routes.push(RouteSpec { name: name.to_string(), points: points.to_vec(), closed });
        self
    }

    /// Add a junction to the route graph.
    pub fn add_junction(&mut self, name: &str, position_m: [f64; 2]) -> &mut Self {
        self.route_graph.nodes.push(JunctionSpec { name: name.to_string(), position_m });
        self
    }

    /// Link two junctions of the route graph.
    pub fn add_link(&mut self, from: &str, to: &str) -> &mut Self {
        self.route_graph.edges.push([from.to_string(), to.to_string()]);
        self
    }

    /// Set the floor / ceiling extent [min_x, min_y, max_x, max_y] in metres.
    pub fn bounds_m(&mut self, bounds_m: [f64; 4]) -> &mut Self {
        self.bounds_m = Some(bounds_m);
        self
    }

    /// Check every value that does not need the material table or mesh files.
    pub fn validate(&self) -> Result<(), FieldError> {
        positive("height_m", self.height_m)?;
        if let Some(b) = self.bounds_m {
            for (i, v) in b.iter().enumerate() {
                finite(&format!("bounds_m[{i}]"), *v)?;
            }
            if b[2] <= b[0] || b[3] <= b[1] {
                return Err(FieldError::new("bounds_m", "needs min_x < max_x and min_y < max_y"));
            }
        }
        for (i, m) in self.materials.iter().enumerate() {
            m.validate(&format!("materials[{i}]"))?;
        }
        for (i, w) in self.walls.iter().enumerate() {
            let p = format!("walls[{i}]");
            points(&format!("{p}.points"), &w.points, if w.closed { 3 } else { 2 })?;
            positive(&format!("{p}.thickness_m"), w.thickness_m)?;
            if let Some(h) = w.height_m {
                positive(&format!("{p}.height_m"), h)?;
                if h > self.height_m + 1e-9 {
                    return Err(FieldError::new(
                        format!("{p}.height_m"),
                        format!("{h} m is above the ceiling ({} m)", self.height_m),
                    ));
                }
            }
            for (j, d) in w.doors.iter().enumerate() {
                let q = format!("{p}.doors[{j}]");
                non_negative(&format!("{q}.distance_m"), d.distance_m)?;
                positive(&format!("{q}.width_m"), d.width_m)?;
                positive(&format!("{q}.height_m"), d.height_m)?;
            }
        }
        for (i, b) in self.boxes.iter().enumerate() {
            let p = format!("boxes[{i}]");
            finite(&format!("{p}.centre_m[0]"), b.centre_m[0])?;
            finite(&format!("{p}.centre_m[1]"), b.centre_m[1])?;
            non_negative(&format!("{p}.base_m"), b.base_m)?;
            for (k, s) in b.size_m.iter().enumerate() {
                positive(&format!("{p}.size_m[{k}]"), *s)?;
            }
            finite(&format!("{p}.yaw_deg"), b.yaw_deg)?;
            solid_kind(&format!("{p}.kind"), b.kind)?;
            if b.base_m + b.size_m[2] > self.height_m + 1e-9 {
                return Err(FieldError::new(format!("{p}.size_m[2]"), "box reaches above the ceiling"));
            }
        }
        for (i, c) in self.cylinders.iter().enumerate() {
            let p = format!("cylinders[{i}]");
            finite(&format!("{p}.centre_m[0]"), c.centre_m[0])?;
            finite(&format!("{p}.centre_m[1]"), c.centre_m[1])?;
            non_negative(&format!("{p}.base_m"), c.base_m)?;
            positive(&format!("{p}.radius_m"), c.radius_m)?;
            if let Some(h) = c.height_m {
                positive(&format!("{p}.height_m"), h)?;
            }
            if c.base_m + c.height_m.unwrap_or(0.0) > self.height_m + 1e-9 || c.base_m >= self.height_m {
                return Err(FieldError::new(format!("{p}.height_m"), "cylinder reaches above the ceiling"));
            }
            if !(3..=128).contains(&c.segments) {
                return Err(FieldError::new(format!("{p}.segments"), "must be in 3..=128"));
            }
            solid_kind(&format!("{p}.kind"), c.kind)?;
        }
        for (i, m) in self.meshes.iter().enumerate() {
            let p = format!("meshes[{i}]");
            if m.path.trim().is_empty() {
                return Err(FieldError::new(format!("{p}.path"), "must name an .obj or .stl file"));
            }
            for (k, t) in m.translation_m.iter().enumerate() {
                finite(&format!("{p}.translation_m[{k}]"), *t)?;
            }
            finite(&format!("{p}.yaw_deg"), m.yaw_deg)?;
            positive(&format!("{p}.scale"), m.scale)?;
        }
        let mut route_names = std::collections::HashSet::new();
        for (i, r) in self.routes.iter().enumerate() {
            let p = format!("routes[{i}]");
            if r.name.trim().is_empty() {
                return Err(FieldError::new(format!("{p}.name"), "must not be empty"));
            }
            if !route_names.insert(r.name.as_str()) {
                return Err(FieldError::new(format!("{p}.name"), format!("duplicate route `{}`", r.name)));
            }
            points(&format!("{p}.points"), &r.points, if r.closed { 3 } else { 2 })?;
        }
        let mut node_names = std::collections::HashSet::new();
        for (i, n) in self.route_graph.nodes.iter().enumerate() {
            let p = format!("route_graph.nodes[{i}]");
            if n.name.trim().is_empty() || !node_names.insert(n.name.as_str()) {
                return Err(FieldError::new(format!("{p}.name"), format!("empty or duplicate name `{}`", n.name)));
            }
            finite(&format!("{p}.position_m[0]"), n.position_m[0])?;
            finite(&format!("{p}.position_m[1]"), n.position_m[1])?;
        }
        let mut edges = std::collections::HashSet::new();
        for (i, [a, b]) in self.route_graph.edges.iter().enumerate() {
            let p = format!("route_graph.edges[{i}]");
            for name in [a, b] {
                if !node_names.contains(name.as_str()) {
                    return Err(FieldError::new(p, format!("unknown junction `{name}`")));
                }
            }
            if a == b {
                return Err(FieldError::new(p, format!("links `{a}` to itself")));
            }
            let key = if a < b { (a, b) } else { (b, a) };
            if !edges.insert(key) {
                return Err(FieldError::new(p, format!("duplicate edge `{a}`–`{b}`")));
            }
        }
        Ok(())
    }
}

impl MaterialSpec {
    fn validate(&self, p: &str) -> Result<(), FieldError> {
        if self.name.trim().is_empty() {
            return Err(FieldError::new(format!("{p}.name"), "must not be empty"));
        }
        if crate::material::Material::library(&self.name).is_some() {
            return Err(FieldError::new(
                format!("{p}.name"),
                format!("`{}` is a built-in material; pick another name (use `like` to start from it)", self.name),
            ));
        }
        if let Some(like) = &self.like {
            if crate::material::Material::library(like).is_none() {
                return Err(FieldError::new(
                    format!("{p}.like"),
                    format!("unknown built-in material `{like}` (built in: {})", crate::material::LIBRARY_NAMES.join(", ")),
                ));
            }
        } else {
            for (field, missing) in [
                ("absorption", self.absorption.is_none()),
                ("scattering", self.scattering.is_none()),
                ("relative_permittivity", self.relative_permittivity.is_none()),
                ("conductivity_s_per_m", self.conductivity_s_per_m.is_none()),
            ] {
                if missing {
                    return Err(FieldError::new(format!("{p}.{field}"), "required when `like` is not given"));
                }
            }
        }
        let bands = self.band_centres_hz.as_ref().map_or(STANDARD_BAND_CENTRES_HZ.len(), Vec::len);
        if let Some(c) = &self.band_centres_hz {
            if c.is_empty() {
                return Err(FieldError::new(format!("{p}.band_centres_hz"), "must not be empty"));
            }
            for (i, v) in c.iter().enumerate() {
                positive(&format!("{p}.band_centres_hz[{i}]"), *v)?;
                if i > 0 && *v <= c[i - 1] {
                    return Err(FieldError::new(format!("{p}.band_centres_hz"), "must be strictly increasing"));
                }
            }
            if self.like.is_some() && (self.absorption.is_none() || self.scattering.is_none()) {
                return Err(FieldError::new(
                    format!("{p}.band_centres_hz"),
                    "custom bands need both `absorption` and `scattering`",
                ));
            }
        }
        for (field, values) in [("absorption", &self.absorption), ("scattering", &self.scattering)] {
            if let Some(v) = values {
                if v.len() != 1 && v.len() != bands {
                    return Err(FieldError::new(
                        format!("{p}.{field}"),
                        format!("has {} values; needs 1 or {bands} (one per band)", v.len()),
                    ));
                }
                for (i, x) in v.iter().enumerate() {
                    if !x.is_finite() || !(0.0..=1.0).contains(x) {
                        return Err(FieldError::new(format!("{p}.{field}[{i}]"), format!("{x} is not in 0..=1")));
                    }
                }
            }
        }
        // Bounds far beyond any material (water ε' ≈ 80, silver σ ≈ 6.3e7 S/m) and far below where the
        // Fresnel terms overflow into NaN echoes (about 1e150).
        if let Some(e) = self.relative_permittivity {
            if !e.is_finite() || !(1.0..=MAX_RELATIVE_PERMITTIVITY).contains(&e) {
                return Err(FieldError::new(
                    format!("{p}.relative_permittivity"),
                    format!("{e} must be in 1..={MAX_RELATIVE_PERMITTIVITY:e}"),
                ));
            }
        }
        if let Some(s) = self.conductivity_s_per_m {
            non_negative(&format!("{p}.conductivity_s_per_m"), s)?;
            if s > MAX_CONDUCTIVITY_S_PER_M {
                return Err(FieldError::new(
                    format!("{p}.conductivity_s_per_m"),
                    format!("{s} S/m must be ≤ {MAX_CONDUCTIVITY_S_PER_M:e} S/m"),
                ));
            }
        }
        if let Some(r) = self.roughness_m {
            non_negative(&format!("{p}.roughness_m"), r)?;
        }
        Ok(())
    }
}

fn finite(field: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("{v} is not a finite number")))
    }
}

fn positive(field: &str, v: f64) -> Result<(), FieldError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("must be > 0 (got {v})")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), FieldError> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("must be ≥ 0 (got {v})")))
    }
}

fn solid_kind(field: &str, kind: SurfaceKind) -> Result<(), FieldError> {
    match kind {
        SurfaceKind::Floor | SurfaceKind::Ceiling => {
            Err(FieldError::new(field, "floor and ceiling are made by the builder; use furniture, pillar or wall"))
        }
        _ => Ok(()),
    }
}

fn points(field: &str, pts: &[[f64; 2]], min: usize) -> Result<(), FieldError> {
    if pts.len() < min {
        return Err(FieldError::new(field, format!("needs at least {min} points (got {})", pts.len())));
    }
    for (i, p) in pts.iter().enumerate() {
        finite(&format!("{field}[{i}][0]"), p[0])?;
        finite(&format!("{field}[{i}][1]"), p[1])?;
    }
    Ok(())
}

/// Top-level keys of a world file, with a parser for each, so errors carry `walls[3]`-style paths.
const TOP_LEVEL_KEYS: [&str; 12] = [
    "name",
    "height_m",
    "floor_material",
    "ceiling_material",
    "bounds_m",
    "materials",
    "walls",
    "boxes",
    "cylinders",
    "meshes",
    "routes",
    "route_graph",
];

/// Deserialize one value, naming `field` on failure.
fn value_at<T: serde::de::DeserializeOwned>(field: &str, value: toml::Value) -> Result<T, FieldError> {
    value.try_into::<T>().map_err(|e| FieldError::new(field, e.message().trim().to_string()))
}

/// Deserialize an array of tables element by element, naming `field[i]` on failure.
fn array_at<T: serde::de::DeserializeOwned>(field: &str, value: toml::Value) -> Result<Vec<T>, FieldError> {
    match value {
        toml::Value::Array(items) => items
            .into_iter()
            .enumerate()
            .map(|(i, item)| value_at(&format!("{field}[{i}]"), item))
            .collect(),
        other => Err(FieldError::new(field, format!("expected an array of tables, found {}", other.type_str()))),
    }
}

/// Parse world-file text into a [`WorldSpec`], element by element so failures carry `walls[3]`-style paths.
pub(crate) fn parse_world_spec(text: &str) -> Result<WorldSpec, ParseFailure> {
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| ParseFailure::Syntax(e.to_string()))?;
    let mut spec = WorldSpec::default();
    for (key, value) in table {
        let r: Result<(), FieldError> = (|| {
            match key.as_str() {
                "name" => spec.name = value_at(&key, value)?,
                "height_m" => spec.height_m = value_at(&key, value)?,
                "floor_material" => spec.floor_material = value_at(&key, value)?,
                "ceiling_material" => spec.ceiling_material = value_at(&key, value)?,
                "bounds_m" => spec.bounds_m = Some(value_at(&key, value)?),
                "materials" => spec.materials = array_at(&key, value)?,
                "walls" => spec.walls = array_at(&key, value)?,
                "boxes" => spec.boxes = array_at(&key, value)?,
                "cylinders" => spec.cylinders = array_at(&key, value)?,
                "meshes" => spec.meshes = array_at(&key, value)?,
                "routes" => spec.routes = array_at(&key, value)?,
                "route_graph" => spec.route_graph = parse_route_graph(value)?,
                _ => {
                    return Err(FieldError::new(
                        key.as_str(),
                        format!("unknown key; expected one of {}", TOP_LEVEL_KEYS.join(", ")),
                    ))
                }
            }
            Ok(())
        })();
        r.map_err(ParseFailure::Field)?;
    }
    Ok(spec)
}

fn parse_route_graph(value: toml::Value) -> Result<RouteGraphSpec, FieldError> {
    let toml::Value::Table(table) = value else {
        return Err(FieldError::new("route_graph", "expected a table with `nodes` and `edges`"));
    };
    let mut graph = RouteGraphSpec::default();
    for (key, value) in table {
        match key.as_str() {
            "nodes" => graph.nodes = array_at("route_graph.nodes", value)?,
            "edges" => graph.edges = value_at("route_graph.edges", value)?,
            _ => {
                return Err(FieldError::new(format!("route_graph.{key}"), "unknown key; expected nodes, edges"))
            }
        }
    }
    Ok(graph)
}

/// Why parsing failed.
pub(crate) enum ParseFailure {
    /// Not TOML.
    Syntax(String),
    /// A field failed to deserialize.
    Field(FieldError),
}
