//! From a validated [`WorldSpec`] to a [`World`]: material table, solids, floor and ceiling, one TriMesh.

use crate::error::{FieldError, WorldError};
use crate::geometry::{rectangle, regular_polygon, wall_slab, convex_hull, MeshBuilder, WallGeometry};
use crate::import::{parse_obj, parse_stl};
use crate::material::{Material, STANDARD_BAND_CENTRES_HZ};
use crate::MaterialId;
use crate::route::{Junction, Route, RouteGraph};
use crate::spec::{MaterialSpec, SurfaceKind, UpAxis, WorldSpec};
use crate::{FloorPlan, ObjectInfo, World};
use parry3d::math::Vector;
use parry3d::shape::TriMesh;

/// Where imported mesh files come from: returns (resolved path for messages, bytes) or a message.
pub(crate) type MeshLoader<'a> = &'a dyn Fn(&str) -> Result<(String, Vec<u8>), (String, String)>;

/// Loader that reads files relative to `base_dir` (or the working directory).
pub(crate) fn file_loader(base_dir: Option<&std::path::Path>) -> impl Fn(&str) -> Result<(String, Vec<u8>), (String, String)> + '_ {
    move |path: &str| {
        let full = match base_dir {
            Some(dir) => dir.join(path),
            None => std::path::PathBuf::from(path),
        };
        let shown = full.display().to_string();
        echoslam_numerics::input::read(&full).map(|b| (shown.clone(), b)).map_err(|e| (shown, e.to_string()))
    }
}

/// Build the material table: the built-in library (ids 0..12) then the custom entries.
fn material_table(custom: &[MaterialSpec]) -> Result<Vec<Material>, FieldError> {
    let mut table = Material::library_all();
    for (i, m) in custom.iter().enumerate() {
        if table.iter().any(|t| t.name == m.name) {
            return Err(FieldError::new(format!("materials[{i}].name"), format!("duplicate material `{}`", m.name)));
        }
        let base = m.like.as_deref().and_then(Material::library);
        let bands = m
            .band_centres_hz
            .clone()
            .or_else(|| base.as_ref().map(|b| b.acoustic.band_centres_hz.clone()))
            .unwrap_or_else(|| STANDARD_BAND_CENTRES_HZ.to_vec());
        let per_band = |given: &Option<Vec<f64>>, fallback: Option<&Vec<f64>>| -> Vec<f64> {
            match given {
                Some(v) if v.len() == 1 => vec![v[0]; bands.len()],
                Some(v) => v.clone(),
                None => fallback.cloned().unwrap_or_default(),
            }
        };
        let acoustic = crate::material::AcousticProperties {
            absorption: per_band(&m.absorption, base.as_ref().map(|b| &b.acoustic.absorption)),
            scattering: per_band(&m.scattering, base.as_ref().map(|b| &b.acoustic.scattering)),
            band_centres_hz: bands.clone(),
        };
        let radio = crate::material::RadioProperties {
            relative_permittivity: m
                .relative_permittivity
                .or(base.as_ref().map(|b| b.radio.relative_permittivity))
                .unwrap_or(1.0),
            conductivity_s_per_m: m
                .conductivity_s_per_m
                .or(base.as_ref().map(|b| b.radio.conductivity_s_per_m))
                .unwrap_or(0.0),
            roughness_m: m.roughness_m.or(base.as_ref().map(|b| b.radio.roughness_m)).unwrap_or(0.0),
        };
        table.push(Material { name: m.name.clone(), acoustic, radio });
    }
    Ok(table)
}

/// Id of material `name` (aliases of built-ins accepted), or an error naming `field`.
fn material_id(table: &[Material], field: &str, name: &str) -> Result<MaterialId, FieldError> {
    let canonical = Material::library(name).map_or_else(|| name.to_string(), |m| m.name);
    table.iter().position(|m| m.name == canonical).map(|i| i as MaterialId).ok_or_else(|| {
        let known: Vec<&str> = table.iter().map(|m| m.name.as_str()).collect();
        FieldError::new(field, format!("unknown material `{name}` (known: {})", known.join(", ")))
    })
}

fn object_name(given: &str, default: String) -> String {
    if given.trim().is_empty() {
        default
    } else {
        given.to_string()
    }
}

/// Build `spec` (from file `source`) into a world, loading meshes through `loader`.
pub(crate) fn build_world(spec: &WorldSpec, source: &str, loader: MeshLoader) -> Result<World, WorldError> {
    spec.validate().map_err(|e| e.in_file(source))?;
    let fe = |e: FieldError| e.in_file(source);
    let materials = material_table(&spec.materials).map_err(fe)?;
    let floor_mat = material_id(&materials, "floor_material", &spec.floor_material).map_err(fe)?;
    let ceiling_mat = material_id(&materials, "ceiling_material", &spec.ceiling_material).map_err(fe)?;
    let ceiling = spec.height_m;

    let mut mesh = MeshBuilder::default();
    let mut objects = vec![
        ObjectInfo { name: "floor".to_string(), kind: SurfaceKind::Floor },
        ObjectInfo { name: "ceiling".to_string(), kind: SurfaceKind::Ceiling },
    ];
    let mut footprints: Vec<Vec<[f64; 2]>> = Vec::new();
    let new_object = |objects: &mut Vec<ObjectInfo>, name: String, kind: SurfaceKind| -> u32 {
        objects.push(ObjectInfo { name, kind });
        (objects.len() - 1) as u32
    };

    for (i, w) in spec.walls.iter().enumerate() {
        let field = format!("walls[{i}]");
        let mat = material_id(&materials, &format!("{field}.material"), &w.material).map_err(fe)?;
        let obj = new_object(&mut objects, object_name(&w.name, field.clone()), SurfaceKind::Wall);
        mesh.set_tag(mat, SurfaceKind::Wall, obj);
        let geometry = WallGeometry {
            field: &field,
            points: &w.points,
            closed: w.closed,
            height_m: w.height_m.unwrap_or(ceiling),
            thickness_m: w.thickness_m,
            doors: w
                .doors
                .iter()
                .enumerate()
                .map(|(j, d)| (format!("{field}.doors[{j}]"), d.distance_m, d.width_m, d.height_m))
                .collect(),
        };
        footprints.extend(wall_slab(&mut mesh, &geometry).map_err(fe)?);
    }
    for (i, b) in spec.boxes.iter().enumerate() {
        let field = format!("boxes[{i}]");
        let mat = material_id(&materials, &format!("{field}.material"), &b.material).map_err(fe)?;
        let obj = new_object(&mut objects, object_name(&b.name, field), b.kind);
        mesh.set_tag(mat, b.kind, obj);
        let fp = rectangle(b.centre_m, b.size_m[0], b.size_m[1], b.yaw_deg.to_radians());
        let top = b.base_m + b.size_m[2];
        mesh.prism(&fp, b.base_m, top, b.base_m > 0.0, top < ceiling - 1e-9);
        footprints.push(fp);
    }
    for (i, c) in spec.cylinders.iter().enumerate() {
        let field = format!("cylinders[{i}]");
        let mat = material_id(&materials, &format!("{field}.material"), &c.material).map_err(fe)?;
        let obj = new_object(&mut objects, object_name(&c.name, field), c.kind);
        mesh.set_tag(mat, c.kind, obj);
        let fp = regular_polygon(c.centre_m, c.radius_m, c.segments);
        let top = c.height_m.map_or(ceiling, |h| c.base_m + h);
        mesh.prism(&fp, c.base_m, top, c.base_m > 0.0, top < ceiling - 1e-9);
        footprints.push(fp);
    }
    for (i, m) in spec.meshes.iter().enumerate() {
        let field = format!("meshes[{i}]");
        let mat = material_id(&materials, &format!("{field}.material"), &m.material).map_err(fe)?;
        let lower = m.path.to_ascii_lowercase();
        let mesh_err = |path: String, message: String| WorldError::Mesh {
            file: source.to_string(),
            field: format!("{field}.path"),
            path,
            message,
        };
        if !lower.ends_with(".obj") && !lower.ends_with(".stl") {
            return Err(mesh_err(m.path.clone(), "extension must be .obj or .stl".to_string()));
        }
        let (shown, bytes) = loader(&m.path).map_err(|(p, msg)| mesh_err(p, msg))?;
        let imported = if lower.ends_with(".obj") {
            let text = String::from_utf8(bytes).map_err(|e| mesh_err(shown.clone(), format!("not UTF-8 text: {e}")))?;
            parse_obj(&text)
        } else {
            parse_stl(&bytes)
        }
        .map_err(|msg| mesh_err(shown.clone(), msg))?;
        let obj = new_object(&mut objects, object_name(&m.name, field), SurfaceKind::Imported);
        mesh.set_tag(mat, SurfaceKind::Imported, obj);
        let (s, co) = m.yaw_deg.to_radians().sin_cos();
        let placed: Vec<[f64; 3]> = imported
            .vertices
            .iter()
            .map(|v| {
                let v = match m.up_axis {
                    UpAxis::Z => *v,
                    UpAxis::Y => [v[0], -v[2], v[1]],
                };
                let (x, y, z) = (v[0] * m.scale, v[1] * m.scale, v[2] * m.scale);
                [co * x - s * y + m.translation_m[0], s * x + co * y + m.translation_m[1], z + m.translation_m[2]]
            })
            .collect();
        for t in &imported.triangles {
            mesh.raw_triangle(placed[t[0] as usize], placed[t[1] as usize], placed[t[2] as usize]);
        }
        footprints.push(convex_hull(&placed.iter().map(|p| [p[0], p[1]]).collect::<Vec<_>>()));
    }

    // Floor and ceiling over the given bounds, or over everything that was placed (solids and routes).
    let mut bounds = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    let mut grow = |p: [f64; 2]| {
        bounds = [bounds[0].min(p[0]), bounds[1].min(p[1]), bounds[2].max(p[0]), bounds[3].max(p[1])];
    };
    footprints.iter().flatten().for_each(|p| grow(*p));
    spec.routes.iter().flat_map(|r| &r.points).for_each(|p| grow(*p));
    let extent = spec.bounds_m.unwrap_or(bounds);
    if !(extent[2] > extent[0] && extent[3] > extent[1]) {
        return Err(WorldError::Geometry {
            file: source.to_string(),
            message: "no solids with an area to put a floor under; add walls or set `bounds_m`".to_string(),
        });
    }
    let floor_quad = |z: f64| {
        [[extent[0], extent[1], z], [extent[2], extent[1], z], [extent[2], extent[3], z], [extent[0], extent[3], z]]
    };
    let mut all = MeshBuilder::default();
    all.set_tag(floor_mat, SurfaceKind::Floor, 0);
    all.quad(floor_quad(0.0), [0.0, 0.0, 1.0]);
    all.set_tag(ceiling_mat, SurfaceKind::Ceiling, 1);
    all.quad(floor_quad(ceiling), [0.0, 0.0, -1.0]);
    let offset = all.vertices.len() as u32;
    all.vertices.extend(mesh.vertices);
    all.indices.extend(mesh.indices.iter().map(|t| t.map(|i| i + offset)));
    all.material.extend(mesh.material);
    all.kind.extend(mesh.kind);
    all.object.extend(mesh.object);

    let routes = spec
        .routes
        .iter()
        .map(|r| Route { name: r.name.clone(), points: r.points.clone(), closed: r.closed })
        .collect();
    let graph = &spec.route_graph;
    let route_graph = RouteGraph {
        nodes: graph.nodes.iter().map(|n| Junction { name: n.name.clone(), position: n.position_m }).collect(),
        edges: graph
            .edges
            .iter()
            .map(|[a, b]| {
                let find = |name: &str| graph.nodes.iter().position(|n| n.name == name).map(|i| i as u32);
                [find(a).expect("validated: edge ends exist"), find(b).expect("validated: edge ends exist")]
            })
            .collect(),
    };
    let mut plan_bounds = extent;
    for p in footprints.iter().flatten() {
        plan_bounds = [plan_bounds[0].min(p[0]), plan_bounds[1].min(p[1]), plan_bounds[2].max(p[0]), plan_bounds[3].max(p[1])];
    }
    let floor_plan = FloorPlan { footprints, bounds: plan_bounds };
    assemble(spec.name.clone(), spec.height_m, all, objects, materials, routes, route_graph, floor_plan, source)
}

/// Turn the assembled triangles into a [`World`] (the TriMesh keeps triangle order: no flags are set).
#[allow(clippy::too_many_arguments)]
pub(crate) fn assemble(
    name: String,
    height_m: f64,
    mesh: MeshBuilder,
    objects: Vec<ObjectInfo>,
    materials: Vec<Material>,
    routes: Vec<Route>,
    route_graph: RouteGraph,
    floor_plan: FloorPlan,
    source: &str,
) -> Result<World, WorldError> {
    let vertices: Vec<Vector> =
        mesh.vertices.iter().map(|v| Vector::new(v[0] as f32, v[1] as f32, v[2] as f32)).collect();
    let trimesh = TriMesh::new(vertices, mesh.indices)
        .map_err(|e| WorldError::Geometry { file: source.to_string(), message: e.to_string() })?;
    Ok(World {
        name,
        mesh: trimesh,
        triangle_material: mesh.material,
        triangle_kind: mesh.kind,
        triangle_object: mesh.object,
        objects,
        materials,
        routes,
        route_graph,
        floor_plan,
        height_m,
    })
}
