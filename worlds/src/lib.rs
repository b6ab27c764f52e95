//! Worlds for echoslam: TOML world files (walls, doors, boxes, cylinders, imported meshes) built into one
//! parry3d [`TriMesh`] with a triangle → material map, a material table (acoustic and radio properties),
//! named routes with a junction graph, and a 2-D floor plan for plots.
//!
//! Main types: [`World`], [`Material`], [`Route`], [`RouteGraph`], [`FloorPlan`], [`WorldSpec`] (the file
//! format, also buildable in code). Bundled worlds: [`bundled_names`], [`World::bundled`]; procedural
//! self-similar floors: [`generate_grid_floor`]. This crate must never depend on physics (rapier3d),
//! sensors or SLAM.
//!
//! Conventions: metres, z up, floor at z = 0, ceiling at z = [`World::height_m`]; every triangle's
//! right-hand normal points out of its solid into free space (for the floor: up; the ceiling: down).

mod build;
mod bundled;
mod error;
mod generator;
mod geometry;
pub mod import;
mod material;
mod route;
mod spec;

pub use bundled::bundled_names;
pub use error::{FieldError, WorldError};
pub use generator::{generate_grid_floor, GridFloorConfig};
pub use geometry::signed_distance_to_polygon;
pub use material::{
    radio_at_frequency, AcousticProperties, Material, RadioProperties, LIBRARY_NAMES, RADIO_REFERENCE_FREQUENCY_HZ,
    STANDARD_BAND_CENTRES_HZ,
};
pub use route::{Junction, Route, RouteGraph};
pub use spec::{
    BoxSpec, CylinderSpec, DoorSpec, JunctionSpec, MaterialSpec, MeshSpec, RouteGraphSpec, RouteSpec, SurfaceKind,
    UpAxis, WallSpec, WorldSpec,
};

use parry3d::shape::TriMesh;

/// Index into [`World::materials`].
pub type MaterialId = u16;

/// A 2-D floor plan for plots: filled footprints of every solid, in metres.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FloorPlan {
    /// Closed polygons (x, y) of walls, furniture and pillars as seen from above. Door gaps are left open
    /// (a lintel above a door is not part of the plan).
    pub footprints: Vec<Vec<[f64; 2]>>,
    /// Axis-aligned bounds [min_x, min_y, max_x, max_y] in metres.
    pub bounds: [f64; 4],
}

/// One solid of the world (or the floor / ceiling), as referenced by [`World::triangle_object`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObjectInfo {
    /// Name from the world file, or its field path such as `boxes[3]`.
    pub name: String,
    /// Surface class of all its triangles.
    pub kind: SurfaceKind,
}

/// A built world: one triangle mesh with a material per triangle.
#[derive(Clone, Debug)]
pub struct World {
    pub name: String,
    /// All solid surfaces, triangles wound so normals point out of solids (into free space).
    pub mesh: TriMesh,
    /// Material of each triangle of [`World::mesh`] (same length as its indices).
    pub triangle_material: Vec<MaterialId>,
    /// Surface class of each triangle (so physics can drop floor / ceiling triangles).
    pub triangle_kind: Vec<SurfaceKind>,
    /// Object (index into [`World::objects`]) of each triangle.
    pub triangle_object: Vec<u32>,
    /// The solids: object 0 is the floor, 1 the ceiling, then walls, boxes, cylinders, meshes in file order.
    pub objects: Vec<ObjectInfo>,
    /// Material table: the built-in library in [`LIBRARY_NAMES`] order, then the world's custom materials.
    pub materials: Vec<Material>,
    pub routes: Vec<Route>,
    /// Junction graph for random exploration (may be empty).
    pub route_graph: RouteGraph,
    pub floor_plan: FloorPlan,
    /// Ceiling height in metres.
    pub height_m: f64,
}

impl World {
    /// Material of triangle `triangle` of the mesh.
    pub fn material_of(&self, triangle: u32) -> &Material {
        &self.materials[self.triangle_material[triangle as usize] as usize]
    }

    /// Surface class of triangle `triangle` of the mesh.
    pub fn kind_of(&self, triangle: u32) -> SurfaceKind {
        self.triangle_kind[triangle as usize]
    }

    /// Parse and build a world from TOML `text`; `source` names it in errors and `base_dir` resolves
    /// imported mesh paths (None: the working directory).
    pub fn from_toml_str(text: &str, source: &str, base_dir: Option<&std::path::Path>) -> Result<World, WorldError> {
        let spec = WorldSpec::from_toml_str(text, source)?;
        let loader = build::file_loader(base_dir);
        build::build_world(&spec, source, &loader)
    }

    /// Load a world file; mesh paths are relative to its folder.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<World, WorldError> {
        let path = path.as_ref();
        let source = path.display().to_string();
        let text = echoslam_numerics::input::read_to_string(path).map_err(|e| WorldError::Io { file: source.clone(), source: e })?;
        World::from_toml_str(&text, &source, path.parent())
    }

    /// A bundled world by name (see [`bundled_names`]).
    pub fn bundled(name: &str) -> Result<World, WorldError> {
        bundled::build_bundled(name)
    }

    /// A route by name.
    pub fn route(&self, name: &str) -> Option<&Route> {
        self.routes.iter().find(|r| r.name == name)
    }

    /// An empty [`WorldSpec`] to fill in code (`add_wall`, `add_box`, `add_cylinder`, `add_route`) and
    /// `build()`.
    pub fn builder() -> WorldSpec {
        WorldSpec::default()
    }

    /// A closed rectangular room [0, lx] × [0, ly] × [0, lz] of one material: six planar inner faces of
    /// two triangles each (floor first, then ceiling, then walls x = 0, x = lx, y = 0, y = ly), normals
    /// pointing into the room. Material id 0 is `material`. For image-source tests; sizes that are not
    /// finite and positive are replaced by 1 m.
    pub fn shoebox(size_m: [f64; 3], material: Material) -> World {
        let [lx, ly, lz] = size_m.map(|s| if s.is_finite() && s > 0.0 { s } else { 1.0 });
        let mut mesh = geometry::MeshBuilder::default();
        let c = |x: f64, y: f64, z: f64| [x, y, z];
        type Face = (&'static str, SurfaceKind, [[f64; 3]; 4], [f64; 3]);
        let faces: [Face; 6] = [
            ("floor", SurfaceKind::Floor, [c(0., 0., 0.), c(lx, 0., 0.), c(lx, ly, 0.), c(0., ly, 0.)], [0., 0., 1.]),
            ("ceiling", SurfaceKind::Ceiling, [c(0., 0., lz), c(lx, 0., lz), c(lx, ly, lz), c(0., ly, lz)], [0., 0., -1.]),
            ("wall x=0", SurfaceKind::Wall, [c(0., 0., 0.), c(0., ly, 0.), c(0., ly, lz), c(0., 0., lz)], [1., 0., 0.]),
            ("wall x=lx", SurfaceKind::Wall, [c(lx, 0., 0.), c(lx, ly, 0.), c(lx, ly, lz), c(lx, 0., lz)], [-1., 0., 0.]),
            ("wall y=0", SurfaceKind::Wall, [c(0., 0., 0.), c(lx, 0., 0.), c(lx, 0., lz), c(0., 0., lz)], [0., 1., 0.]),
            ("wall y=ly", SurfaceKind::Wall, [c(0., ly, 0.), c(lx, ly, 0.), c(lx, ly, lz), c(0., ly, lz)], [0., -1., 0.]),
        ];
        let mut objects = Vec::new();
        for (i, (name, kind, quad, inward)) in faces.iter().enumerate() {
            mesh.set_tag(0, *kind, i as u32);
            mesh.quad(*quad, *inward);
            objects.push(ObjectInfo { name: name.to_string(), kind: *kind });
        }
        // The solid around the room, as 0.1 m slabs outside each wall, so clearance queries see the walls.
        let t = 0.1;
        let footprints = vec![
            vec![[-t, -t], [0.0, -t], [0.0, ly + t], [-t, ly + t]],
            vec![[lx, -t], [lx + t, -t], [lx + t, ly + t], [lx, ly + t]],
            vec![[0.0, -t], [lx, -t], [lx, 0.0], [0.0, 0.0]],
            vec![[0.0, ly], [lx, ly], [lx, ly + t], [0.0, ly + t]],
        ];
        let plan = FloorPlan { footprints, bounds: [-t, -t, lx + t, ly + t] };
        build::assemble(
            "shoebox".to_string(),
            lz,
            mesh,
            objects,
            vec![material],
            Vec::new(),
            RouteGraph::default(),
            plan,
            "shoebox",
        )
        .expect("a shoebox has 12 triangles, so the mesh is never empty")
    }

    /// A world from a ready triangle mesh (for tests and tools that mesh geometry themselves). Triangle
    /// kinds are inferred: upward-facing triangles at the lowest z are `Floor`, downward-facing ones at the
    /// highest z are `Ceiling`, all others `Wall`; one object per kind; `height_m` is the mesh's z extent;
    /// no routes and an empty floor plan. `triangle_material` must have one entry per triangle (missing
    /// entries become material 0, extra ones are dropped).
    pub fn from_parts(name: &str, mesh: TriMesh, mut triangle_material: Vec<MaterialId>, materials: Vec<Material>) -> World {
        let n = mesh.indices().len();
        triangle_material.resize(n, 0);
        let aabb = mesh.local_aabb();
        let (z_min, z_max) = (aabb.mins.z, aabb.maxs.z);
        let tolerance = 1e-4 * (1.0 + (z_max - z_min).abs());
        let triangle_kind: Vec<SurfaceKind> = (0..n as u32)
            .map(|t| {
                let tri = mesh.triangle(t);
                let normal = tri.normal().unwrap_or(parry3d::math::Vector::ZERO);
                let flat_at = |z: f32| [tri.a.z, tri.b.z, tri.c.z].iter().all(|v| (v - z).abs() <= tolerance);
                if normal.z > 0.999 && flat_at(z_min) {
                    SurfaceKind::Floor
                } else if normal.z < -0.999 && flat_at(z_max) {
                    SurfaceKind::Ceiling
                } else {
                    SurfaceKind::Wall
                }
            })
            .collect();
        let objects = vec![
            ObjectInfo { name: "floor".to_string(), kind: SurfaceKind::Floor },
            ObjectInfo { name: "ceiling".to_string(), kind: SurfaceKind::Ceiling },
            ObjectInfo { name: "walls".to_string(), kind: SurfaceKind::Wall },
        ];
        let triangle_object = triangle_kind
            .iter()
            .map(|k| match k {
                SurfaceKind::Floor => 0,
                SurfaceKind::Ceiling => 1,
                _ => 2,
            })
            .collect();
        World {
            name: name.to_string(),
            mesh,
            triangle_material,
            triangle_kind,
            triangle_object,
            objects,
            materials,
            routes: Vec::new(),
            route_graph: RouteGraph::default(),
            floor_plan: FloorPlan::default(),
            height_m: (z_max - z_min) as f64,
        }
    }

    /// Why the floor point (x, y) is no place for the robot or a sensor, if it is not: outside the
    /// world's bounds ([`World::outside_bounds`]), or inside one of its solids. One rule for every command
    /// that takes a position.
    pub fn position_problem(&self, x: f64, y: f64) -> Option<String> {
        self.outside_bounds(x, y).or_else(|| {
            let clearance = self.clearance_at(x, y);
            (clearance <= 0.0)
                .then(|| format!("({x}, {y}) is inside a solid of world {} (clearance {clearance:.3} m)", self.name))
        })
    }

    /// Why (x, y) is outside the world's floor-plan bounds, if it is.
    pub fn outside_bounds(&self, x: f64, y: f64) -> Option<String> {
        let b = self.floor_plan.bounds;
        (!(x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3])).then(|| {
            format!("({x}, {y}) is outside world {} ({:.1}..{:.1} × {:.1}..{:.1} m)", self.name, b[0], b[2], b[1], b[3])
        })
    }

    /// Why the height `z_m` is no place for a sensor, if it is not: under the floor or over the ceiling.
    pub fn height_problem(&self, z_m: f64) -> Option<String> {
        (!(z_m > 0.0 && z_m < self.height_m)).then(|| {
            format!(
                "z = {z_m} m, outside world {}'s free height (floor 0 m, ceiling {} m)",
                self.name, self.height_m
            )
        })
    }

    /// Signed horizontal distance in metres from (x, y) to the nearest solid footprint of the floor plan:
    /// negative inside a solid, +∞ in a world without solids. Door lintels do not count (they are above
    /// a ground robot).
    pub fn clearance_at(&self, x: f64, y: f64) -> f64 {
        self.floor_plan
            .footprints
            .iter()
            .map(|p| signed_distance_to_polygon([x, y], p))
            .fold(f64::INFINITY, f64::min)
    }

    /// Number of triangles of the mesh.
    pub fn triangle_count(&self) -> usize {
        self.triangle_material.len()
    }
}

impl WorldSpec {
    /// Parse world-file TOML; errors name `source` and the field path (`walls[3]: unknown field ...`).
    pub fn from_toml_str(text: &str, source: &str) -> Result<WorldSpec, WorldError> {
        spec::parse_world_spec(text).map_err(|f| match f {
            spec::ParseFailure::Syntax(message) => WorldError::Syntax { file: source.to_string(), message },
            spec::ParseFailure::Field(e) => e.in_file(source),
        })
    }

    /// Build this spec into a world; imported mesh paths resolve against the working directory.
    pub fn build(&self) -> Result<World, WorldError> {
        let loader = build::file_loader(None);
        build::build_world(self, &self.name, &loader)
    }

    /// Build this spec, resolving imported mesh paths against `base_dir`.
    pub fn build_in(&self, base_dir: &std::path::Path) -> Result<World, WorldError> {
        let loader = build::file_loader(Some(base_dir));
        build::build_world(self, &self.name, &loader)
    }
}

#[cfg(test)]
mod tests;
