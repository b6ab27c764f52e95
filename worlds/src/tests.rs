//! Whole-crate tests: bundled worlds, clearance of routes, normals, triangle order, errors, generator,
//! mesh import.

use super::*;
use parry3d::math::Vector;
use parry3d::query::{PointQuery, Ray, RayCast};

/// Robot centre to obstacle clearance every route must keep (a Pioneer is about 0.5 m wide).
const ROUTE_CLEARANCE_M: f64 = 0.45;

fn triangle_normal(world: &World, t: usize) -> [f64; 3] {
    let n = world.mesh.triangle(t as u32).normal().expect("no degenerate triangles");
    [n.x as f64, n.y as f64, n.z as f64]
}

fn triangle_centroid(world: &World, t: usize) -> [f64; 3] {
    let tri = world.mesh.triangle(t as u32);
    let c = (tri.a + tri.b + tri.c) / 3.0;
    [c.x as f64, c.y as f64, c.z as f64]
}

/// A TriMesh of everything but floor and ceiling, for 3-D clearance queries.
fn obstacle_mesh(world: &World) -> TriMesh {
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    for (t, tri) in world.mesh.indices().iter().enumerate() {
        if matches!(world.triangle_kind[t], SurfaceKind::Floor | SurfaceKind::Ceiling) {
            continue;
        }
        let base = vertices.len() as u32;
        for &i in tri {
            vertices.push(world.mesh.vertices()[i as usize]);
        }
        indices.push([base, base + 1, base + 2]);
    }
    TriMesh::new(vertices, indices).expect("worlds have obstacles")
}

/// Check every point every 5 cm along `points` (a polyline) against the floor plan and, at robot heights,
/// against the obstacle mesh (parry point projection). Returns the smallest clearance found.
fn check_clearance(world: &World, obstacles: &TriMesh, what: &str, route: &Route) -> f64 {
    let mut smallest = f64::INFINITY;
    for p in route.sample(0.05) {
        let plan = world.clearance_at(p[0], p[1]);
        assert!(plan >= ROUTE_CLEARANCE_M, "{}: {what} at ({:.2}, {:.2}): floor-plan clearance {plan:.3} m", world.name, p[0], p[1]);
        for z in [0.05, 0.3, 0.6, 1.0] {
            let q = Vector::new(p[0] as f32, p[1] as f32, z);
            let d = obstacles.distance_to_local_point(q, false) as f64;
            assert!(d >= ROUTE_CLEARANCE_M - 1e-4, "{}: {what} at ({:.2}, {:.2}, {z}): mesh clearance {d:.3} m", world.name, p[0], p[1]);
            smallest = smallest.min(d);
        }
        let floor_hit = world.mesh.cast_local_ray(&Ray::new(Vector::new(p[0] as f32, p[1] as f32, 0.5), Vector::new(0.0, 0.0, -1.0)), 10.0, false);
        assert!(floor_hit.is_some_and(|t| (t - 0.5).abs() < 1e-4), "{}: {what}: no floor below ({:.2}, {:.2})", world.name, p[0], p[1]);
        smallest = smallest.min(plan);
    }
    smallest
}

fn check_world_routes(world: &World) {
    assert!(!world.routes.is_empty(), "{} has no routes", world.name);
    assert!(world.routes.iter().any(|r| r.closed), "{} has no loop", world.name);
    assert!(world.routes.iter().any(|r| !r.closed), "{} has no open route", world.name);
    let obstacles = obstacle_mesh(world);
    for r in &world.routes {
        check_clearance(world, &obstacles, &format!("route {}", r.name), r);
    }
    for (e, &[a, b]) in world.route_graph.edges.iter().enumerate() {
        let edge = world.route_graph.to_route(&format!("edge {e}"), &[a, b]);
        let what = format!("edge {} – {}", world.route_graph.nodes[a as usize].name, world.route_graph.nodes[b as usize].name);
        check_clearance(world, &obstacles, &what, &edge);
    }
}

fn check_consistency(world: &World) {
    let n = world.mesh.indices().len();
    assert_eq!(world.triangle_material.len(), n);
    assert_eq!(world.triangle_kind.len(), n);
    assert_eq!(world.triangle_object.len(), n);
    for t in 0..n {
        assert!((world.triangle_material[t] as usize) < world.materials.len());
        let obj = &world.objects[world.triangle_object[t] as usize];
        assert_eq!(obj.kind, world.triangle_kind[t], "triangle {t}");
        let normal = triangle_normal(world, t);
        match world.triangle_kind[t] {
            SurfaceKind::Floor => assert!(normal[2] > 0.999),
            SurfaceKind::Ceiling => assert!(normal[2] < -0.999),
            _ => {}
        }
    }
}

#[test]
fn every_bundled_world_builds_with_routes_in_free_space() {
    for name in bundled_names() {
        let world = World::bundled(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(world.name, *name);
        check_consistency(&world);
        check_world_routes(&world);
        assert!(world.triangle_count() > 50 && world.triangle_count() < 100_000, "{name}: {}", world.triangle_count());
        assert!(world.objects.len() >= 8, "{name} is not furnished");
        let b = world.floor_plan.bounds;
        println!(
            "{name}: {} triangles, {} objects, {:.1} × {:.1} m, routes {:?}",
            world.triangle_count(),
            world.objects.len(),
            b[2] - b[0],
            b[3] - b[1],
            world.routes.iter().map(|r| format!("{} {:.1} m", r.name, r.length_m())).collect::<Vec<_>>()
        );
    }
}

#[test]
fn bundled_worlds_have_the_promised_sizes() {
    let office = World::bundled("office").expect("bundled");
    let b = office.floor_plan.bounds;
    assert!(b[2] - b[0] >= 40.0 && b[3] - b[1] >= 12.0, "office bounds {b:?}");
    let main = office.route("main_loop").expect("main loop").length_m();
    assert!((90.0..=115.0).contains(&main), "office main loop {main} m");
    let corridor = World::bundled("corridor-loop").expect("bundled").route("loop").expect("loop").length_m();
    assert!((65.0..=75.0).contains(&corridor), "corridor loop {corridor} m");
    let hall = World::bundled("hall").expect("bundled").floor_plan.bounds;
    assert!(((hall[2] - hall[0]) - 16.3).abs() < 1e-9 && ((hall[3] - hall[1]) - 10.3).abs() < 1e-9);
    let arena = World::bundled("arena").expect("bundled");
    let inner = arena.objects.iter().filter(|o| o.kind == SurfaceKind::Furniture).count();
    assert!(inner >= 4);
    let lab = World::bundled("lab").expect("bundled");
    let metal = lab.materials.iter().position(|m| m.name == "metal").expect("metal") as MaterialId;
    let metal_share = lab.triangle_material.iter().filter(|&&m| m == metal).count() as f64 / lab.triangle_count() as f64;
    assert!(metal_share > 0.5, "lab metal share {metal_share}");
    assert!(lab.objects.iter().any(|o| o.kind == SurfaceKind::Imported));
    assert!(matches!(World::bundled("moon"), Err(WorldError::UnknownBundled { .. })));
}

#[test]
fn trimesh_keeps_triangle_order() {
    let spec = {
        let mut s = World::builder();
        s.add_wall(WallSpec::new(&[[0.0, 0.0], [5.0, 0.0], [5.0, 4.0]]).door(1.0, 1.0, 2.0))
            .add_box(BoxSpec::new([2.0, 2.0], [1.0, 0.5, 0.7]).yaw_deg(20.0))
            .add_cylinder(CylinderSpec::new([4.0, 2.0], 0.3));
        s
    };
    let world = spec.build().expect("valid");
    // Rebuild the raw triangle list independently and compare with what the TriMesh holds.
    let mut expected = Vec::new();
    for tri in world.mesh.indices() {
        expected.push(tri.map(|i| world.mesh.vertices()[i as usize]));
    }
    let mut mb = geometry::MeshBuilder::default();
    for tri in &expected {
        let v = tri.map(|p| [p.x as f64, p.y as f64, p.z as f64]);
        mb.raw_triangle(v[0], v[1], v[2]);
    }
    let indices = mb.indices.clone();
    let w2 = build::assemble("t".into(), 3.0, mb, vec![], vec![], vec![], RouteGraph::default(), FloorPlan::default(), "t")
        .expect("non-empty");
    assert_eq!(w2.mesh.indices(), &indices[..]);
    // And the kinds line up with geometry: floor first, ceiling second, then the wall's triangles.
    assert_eq!(&world.triangle_kind[..4], &[SurfaceKind::Floor, SurfaceKind::Floor, SurfaceKind::Ceiling, SurfaceKind::Ceiling]);
    assert_eq!(world.triangle_kind[4], SurfaceKind::Wall);
}

#[test]
fn shoebox_faces_are_planar_pairs_with_inward_normals() {
    let (lx, ly, lz) = (5.0, 4.0, 3.0);
    let world = World::shoebox([lx, ly, lz], Material::library("concrete").expect("built in"));
    assert_eq!(world.triangle_count(), 12);
    assert_eq!(world.materials.len(), 1);
    let centre = [lx / 2.0, ly / 2.0, lz / 2.0];
    let expected: [[f64; 3]; 6] = [[0., 0., 1.], [0., 0., -1.], [1., 0., 0.], [-1., 0., 0.], [0., 1., 0.], [0., -1., 0.]];
    for t in 0..12 {
        let n = triangle_normal(&world, t);
        let e = expected[t / 2];
        assert!((n[0] - e[0]).abs() + (n[1] - e[1]).abs() + (n[2] - e[2]).abs() < 1e-6, "triangle {t}: {n:?}");
        let c = triangle_centroid(&world, t);
        assert!((centre[0] - c[0]) * n[0] + (centre[1] - c[1]) * n[1] + (centre[2] - c[2]) * n[2] > 0.0);
        // Both triangles of a face lie in its plane: distance of every vertex to the plane is zero.
        let tri = world.mesh.triangle(t as u32);
        let plane = [c[0] * e[0] + c[1] * e[1] + c[2] * e[2]];
        for v in [tri.a, tri.b, tri.c] {
            let d = v.x as f64 * e[0] + v.y as f64 * e[1] + v.z as f64 * e[2] - plane[0];
            assert!(d.abs() < 1e-6);
        }
    }
    // Rays from the centre hit each face at the half size, on a triangle of the right face.
    let origin = Vector::new(centre[0] as f32, centre[1] as f32, centre[2] as f32);
    for (face, dir) in expected.iter().enumerate() {
        let d = Vector::new(-dir[0] as f32, -dir[1] as f32, -dir[2] as f32);
        let hit = world.mesh.cast_local_ray_and_get_normal(&Ray::new(origin, d), 100.0, false).expect("closed room");
        let want = [lz / 2.0, lz / 2.0, lx / 2.0, lx / 2.0, ly / 2.0, ly / 2.0][face];
        assert!((hit.time_of_impact as f64 - want).abs() < 1e-5, "face {face}");
        // parry reports the triangle index as the hit's sub-shape (the hit normal faces the ray).
        let tri = hit.subshape as usize;
        assert_eq!(tri / 2, face);
        let n = triangle_normal(&world, tri);
        assert!(n[0] * (d.x as f64) + n[1] * (d.y as f64) + n[2] * (d.z as f64) < -0.999, "face {face} must face into the room");
    }
    assert!(world.clearance_at(2.5, 2.0) > 1.99 && world.clearance_at(2.5, 2.0) < 2.01);
}

#[test]
fn box_normals_point_outward_and_floor_up() {
    let mut spec = World::builder();
    spec.add_wall(WallSpec::ring(&[[0.0, 0.0], [6.0, 0.0], [6.0, 6.0], [0.0, 6.0]]))
        .add_box(BoxSpec::new([3.0, 3.0], [1.0, 2.0, 0.8]).yaw_deg(37.0));
    let world = spec.build().expect("valid");
    check_consistency(&world);
    let box_obj = world.objects.iter().position(|o| o.name == "boxes[0]").expect("box") as u32;
    let mut count = 0;
    for t in 0..world.triangle_count() {
        if world.triangle_object[t] != box_obj {
            continue;
        }
        count += 1;
        let n = triangle_normal(&world, t);
        let c = triangle_centroid(&world, t);
        assert!((c[0] - 3.0) * n[0] + (c[1] - 3.0) * n[1] + (c[2] - 0.4) * n[2] > 0.0, "box triangle {t} faces inward");
    }
    assert_eq!(count, 10, "4 sides + top; no bottom on the floor");
    // Closed wall ring: every wall triangle's normal points away from the wall centreline.
    for t in 0..world.triangle_count() {
        if world.triangle_kind[t] == SurfaceKind::Wall {
            let n = triangle_normal(&world, t);
            let c = triangle_centroid(&world, t);
            let lateral = [c[0].min(6.0 - c[0]), c[1].min(6.0 - c[1])];
            if n[2].abs() > 0.5 {
                assert!(n[2] > 0.0, "wall tops face up");
            } else if lateral[0] < lateral[1] {
                let outward_of_centreline = if c[0] < 3.0 { c[0] - 0.0 } else { c[0] - 6.0 };
                assert!(outward_of_centreline * n[0] > 0.0, "triangle {t}");
            } else {
                let outward_of_centreline = if c[1] < 3.0 { c[1] - 0.0 } else { c[1] - 6.0 };
                assert!(outward_of_centreline * n[1] > 0.0, "triangle {t}");
            }
        }
    }
    let c = world.clearance_at(3.0, 3.0);
    assert!(c < 0.0, "inside the box");
    // 1 m along +x from the centre of an unrotated... the rotated box: check a point 2 m away is free.
    assert!(world.clearance_at(3.0, 5.0) > 0.3);
}

#[test]
fn rays_enter_and_leave_wall_slabs_and_pass_doors() {
    let mut spec = World::builder();
    spec.add_wall(WallSpec::new(&[[0.0, 0.0], [6.0, 0.0]]).thickness_m(0.2).door(2.0, 1.0, 2.0)).bounds_m([-1.0, -2.0, 7.0, 2.0]);
    let world = spec.build().expect("valid");
    check_consistency(&world);
    let up = Vector::new(0.0, 1.0, 0.0);
    let cast = |x: f32, y: f32, z: f32| world.mesh.cast_local_ray_and_get_normal(&Ray::new(Vector::new(x, y, z), up), 10.0, false);
    // Entering at y = -0.1 through the front face (normal −y), leaving at y = +0.1 through the back (+y).
    let enter = cast(1.0, -1.0, 1.0).expect("hits wall");
    assert!((enter.time_of_impact - 0.9).abs() < 1e-5);
    assert!(triangle_normal(&world, enter.subshape as usize)[1] < -0.999, "the near face points out of the slab (−y)");
    let leave = cast(1.0, -0.05, 1.0).expect("hits back face");
    assert!((leave.time_of_impact - 0.15).abs() < 1e-5);
    let t = leave.subshape as usize;
    assert!(triangle_normal(&world, t)[1] > 0.999, "the far face points out of the slab (+y)");
    // Through the door gap at 1 m: nothing until the ceiling is out of reach; above it the lintel.
    assert!(cast(2.5, -1.0, 1.0).is_none());
    let lintel = cast(2.5, -1.0, 2.5).expect("lintel");
    assert!((lintel.time_of_impact - 0.9).abs() < 1e-5);
    // Looking along the wall into the gap from inside the door: the jamb at x = 3 faces −x.
    let jamb = world
        .mesh
        .cast_local_ray_and_get_normal(&Ray::new(Vector::new(2.5, 0.0, 1.0), Vector::new(1.0, 0.0, 0.0)), 10.0, false)
        .expect("jamb");
    assert!((jamb.time_of_impact - 0.5).abs() < 1e-5 && triangle_normal(&world, jamb.subshape as usize)[0] < -0.999);
    // The floor plan leaves the door open.
    assert!(world.clearance_at(2.5, 0.0) > 0.49);
}

fn field_of(result: Result<World, WorldError>) -> (String, String) {
    match result {
        Err(WorldError::Field { field, message, .. }) => (field, message),
        Err(WorldError::Mesh { field, message, .. }) => (field, message),
        Err(e) => panic!("unexpected error kind: {e}"),
        Ok(_) => panic!("expected an error"),
    }
}

const BASE: &str = "name = \"t\"\nheight_m = 3.0\n";

fn parse(extra: &str) -> Result<World, WorldError> {
    World::from_toml_str(&format!("{BASE}{extra}"), "test.toml", None)
}

#[test]
fn bad_inputs_name_the_field() {
    let wall = "[[walls]]\npoints = [[0.0, 0.0], [4.0, 0.0]]\n";
    assert_eq!(parse(&format!("{wall}[[walls]]\npoints = [[0.0, 1.0], [4.0, 1.0]]\nthickness_m = -0.1\n")).map(|_| ()).err().map(|e| e.to_string()),
        Some("test.toml: walls[1].thickness_m: must be > 0 (got -0.1)".to_string()));
    let (f, m) = field_of(parse(&format!("{wall}material = \"cheese\"\n")));
    assert_eq!(f, "walls[0].material");
    assert!(m.contains("unknown material `cheese`"));
    let (f, m) = field_of(parse(&format!("{wall}thicknes_m = 0.2\n")));
    assert_eq!(f, "walls[0]");
    assert!(m.contains("unknown field `thicknes_m`"), "{m}");
    let (f, m) = field_of(parse("colour = \"red\"\n"));
    assert_eq!(f, "colour");
    assert!(m.contains("unknown key"));
    let (f, _) = field_of(parse(&format!("{wall}[[boxes]]\ncentre_m = [1.0, 1.0]\nsize_m = [nan, 1.0, 1.0]\n")));
    assert_eq!(f, "boxes[0].size_m[0]");
    let (f, _) = field_of(parse(&format!("{wall}[[boxes]]\ncentre_m = [inf, 1.0]\n")));
    assert_eq!(f, "boxes[0].centre_m[0]");
    let (f, m) = field_of(parse(&format!("{wall}doors = [{{ distance_m = 3.5, width_m = 1.0 }}]\n")));
    assert_eq!(f, "walls[0].doors[0]");
    assert!(m.contains("does not fit"), "{m}");
    let (f, m) = field_of(parse(&format!("{wall}doors = [{{ distance_m = 0.5, width_m = 0.9 }}, {{ distance_m = 1.0, width_m = 0.9 }}]\n")));
    assert_eq!(f, "walls[0].doors");
    assert!(m.contains("overlap"));
    let (f, _) = field_of(parse(&format!("{wall}doors = [{{ distance_m = 1.0, width_m = \"wide\" }}]\n")));
    assert_eq!(f, "walls[0]");
    let (f, _) = field_of(parse("[[walls]]\npoints = [[0.0, 0.0]]\n"));
    assert_eq!(f, "walls[0].points");
    let (f, _) = field_of(parse("[[walls]]\npoints = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]\n"));
    assert_eq!(f, "walls[0].points[1]", "a 180° turn is rejected");
    let (f, _) = field_of(parse(&format!("{wall}[[routes]]\nname = \"a\"\npoints = [[1.0, 1.0]]\n")));
    assert_eq!(f, "routes[0].points");
    let (f, _) = field_of(parse(&format!("{wall}[route_graph]\nnodes = [{{ name = \"a\", position_m = [1.0, 1.0] }}]\nedges = [[\"a\", \"b\"]]\n")));
    assert_eq!(f, "route_graph.edges[0]");
    let (f, _) = field_of(parse(&format!("{wall}[[materials]]\nname = \"concrete\"\nlike = \"brick\"\n")));
    assert_eq!(f, "materials[0].name");
    let (f, _) = field_of(parse(&format!("{wall}[[materials]]\nname = \"x\"\nlike = \"brick\"\nabsorption = [0.1, 0.2]\n")));
    assert_eq!(f, "materials[0].absorption");
    // Radio properties beyond any material, which would overflow the Fresnel terms into NaN echoes.
    let (f, m) = field_of(parse(&format!("{wall}[[materials]]\nname = \"x\"\nlike = \"wood\"\nrelative_permittivity = 1e300\n")));
    assert_eq!(f, "materials[0].relative_permittivity");
    assert!(m.contains("must be in 1..=1e9"), "{m}");
    let (f, m) = field_of(parse(&format!("{wall}[[materials]]\nname = \"x\"\nlike = \"wood\"\nconductivity_s_per_m = 1e200\n")));
    assert_eq!(f, "materials[0].conductivity_s_per_m");
    assert!(m.contains("must be ≤ 1e12 S/m"), "{m}");
    let (f, _) = field_of(parse(&format!("{wall}[[cylinders]]\ncentre_m = [1.0, 1.0]\nsegments = 2\n")));
    assert_eq!(f, "cylinders[0].segments");
    let (f, _) = field_of(parse(&format!("{wall}height_m = 4.0\n")));
    assert_eq!(f, "walls[0].height_m");
    assert!(matches!(parse("height_m = ["), Err(WorldError::Syntax { .. })));
    assert!(matches!(parse(""), Err(WorldError::Geometry { .. })));
    let missing = World::load("/nonexistent/world.toml");
    assert!(matches!(missing, Err(WorldError::Io { .. })));
}

#[test]
fn mesh_file_errors_name_the_entry() {
    let dir = tempfile::tempdir().expect("temp dir");
    let wall = "[[walls]]\npoints = [[0.0, 0.0], [4.0, 0.0]]\n";
    let text = format!("{BASE}{wall}[[meshes]]\npath = \"missing.obj\"\n");
    let (f, m) = field_of(World::from_toml_str(&text, "t.toml", Some(dir.path())));
    assert_eq!(f, "meshes[0].path");
    assert!(!m.is_empty());
    std::fs::write(dir.path().join("bad.obj"), "v 0 0 0\nv 1 0 0\nf 1 2 3\n").expect("write");
    let text = format!("{BASE}{wall}[[meshes]]\npath = \"bad.obj\"\n");
    let err = World::from_toml_str(&text, "t.toml", Some(dir.path())).expect_err("malformed").to_string();
    assert!(err.contains("meshes[0].path") && err.contains("line 3") && err.contains("out of range"), "{err}");
    let text = format!("{BASE}{wall}[[meshes]]\npath = \"model.ply\"\n");
    let (f, m) = field_of(World::from_toml_str(&text, "t.toml", Some(dir.path())));
    assert_eq!(f, "meshes[0].path");
    assert!(m.contains(".obj or .stl"));
    // A mesh name that leads to a device that never ends is an error, not a read for ever.
    #[cfg(unix)]
    if std::path::Path::new("/dev/zero").exists() {
        std::os::unix::fs::symlink("/dev/zero", dir.path().join("endless.obj")).expect("symlink");
        let text = format!("{BASE}{wall}[[meshes]]\npath = \"endless.obj\"\n");
        let (f, m) = field_of(World::from_toml_str(&text, "t.toml", Some(dir.path())));
        assert_eq!(f, "meshes[0].path");
        assert!(m.contains("not a regular file"), "{m}");
    } else {
        eprintln!("SKIPPED: the endless-mesh case needs /dev/zero");
    }
}

#[test]
fn obj_and_stl_import_round_trip_in_a_world() {
    let dir = tempfile::tempdir().expect("temp dir");
    // A unit cube, outward winding, as OBJ quads and as binary STL triangles.
    let cube = import::ImportedMesh {
        vertices: vec![
            [0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.],
            [0., 0., 1.], [1., 0., 1.], [1., 1., 1.], [0., 1., 1.],
        ],
        triangles: vec![
            [0, 3, 2], [0, 2, 1], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
            [3, 7, 6], [3, 6, 2], [0, 4, 7], [0, 7, 3], [1, 2, 6], [1, 6, 5],
        ],
    };
    std::fs::write(dir.path().join("cube.obj"), import::write_obj(&cube)).expect("write");
    std::fs::write(dir.path().join("cube.stl"), import::write_stl_binary(&cube)).expect("write");
    let text = format!(
        "{BASE}[[walls]]\npoints = [[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]]\nclosed = true\n\
         [[meshes]]\npath = \"cube.obj\"\ntranslation_m = [1.0, 2.0, 0.0]\nyaw_deg = 90.0\nscale = 0.5\nmaterial = \"metal\"\n\
         [[meshes]]\npath = \"cube.stl\"\ntranslation_m = [-3.0, -3.0, 0.5]\n"
    );
    let file = dir.path().join("w.toml");
    std::fs::write(&file, &text).expect("write");
    let world = World::load(&file).expect("valid");
    check_consistency(&world);
    let metal = world.materials.iter().position(|m| m.name == "metal").expect("metal") as MaterialId;
    for (k, name) in ["meshes[0]", "meshes[1]"].iter().enumerate() {
        let obj = world.objects.iter().position(|o| o.name == *name).expect("object") as u32;
        let tris: Vec<usize> = (0..world.triangle_count()).filter(|&t| world.triangle_object[t] == obj).collect();
        assert_eq!(tris.len(), 12);
        assert!(tris.iter().all(|&t| world.triangle_kind[t] == SurfaceKind::Imported));
        if k == 0 {
            assert!(tris.iter().all(|&t| world.triangle_material[t] == metal));
        }
        // Outward normals survive the transform: each points away from the cube's centre.
        let centre = if k == 0 { [0.75, 2.25, 0.25] } else { [-2.5, -2.5, 1.0] };
        for &t in &tris {
            let n = triangle_normal(&world, t);
            let c = triangle_centroid(&world, t);
            assert!((c[0] - centre[0]) * n[0] + (c[1] - centre[1]) * n[1] + (c[2] - centre[2]) * n[2] > 0.0);
        }
    }
    // yaw 90° maps (x, y) → (−y, x): the scaled cube spans x ∈ [0.5, 1], y ∈ [2, 2.5].
    let fp = world.floor_plan.footprints.iter().find(|p| p.iter().any(|v| (v[0] - 0.5).abs() < 1e-9 && (v[1] - 2.5).abs() < 1e-9));
    assert!(fp.is_some_and(|p| p.len() == 4), "hull of the rotated cube");
    assert!(world.clearance_at(0.75, 2.25) < 0.0);
}

#[test]
fn custom_materials_extend_the_library() {
    let text = format!(
        "{BASE}floor_material = \"drywall\"\n[[materials]]\nname = \"felt\"\nlike = \"fabric\"\nabsorption = [0.95]\n\
         [[materials]]\nname = \"mystery\"\nabsorption = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]\nscattering = [0.2]\n\
         relative_permittivity = 4.0\nconductivity_s_per_m = 0.01\n\
         [[walls]]\npoints = [[0.0, 0.0], [4.0, 0.0]]\nmaterial = \"felt\"\n"
    );
    let world = World::from_toml_str(&text, "m.toml", None).expect("valid");
    assert_eq!(world.materials.len(), LIBRARY_NAMES.len() + 2);
    let felt = &world.materials[LIBRARY_NAMES.len()];
    assert_eq!(felt.name, "felt");
    assert_eq!(felt.acoustic.absorption, vec![0.95; 8]);
    assert_eq!(felt.acoustic.scattering, Material::library("fabric").expect("built in").acoustic.scattering);
    assert_eq!(world.materials[LIBRARY_NAMES.len() + 1].radio.relative_permittivity, 4.0);
    let wall_tri = world.triangle_kind.iter().position(|k| *k == SurfaceKind::Wall).expect("wall");
    assert_eq!(world.material_of(wall_tri as u32).name, "felt");
    assert_eq!(world.material_of(0).name, "plasterboard", "floor via alias drywall");
}

#[test]
fn grid_floor_is_deterministic_and_seed_dependent() {
    let cfg = GridFloorConfig { rows: 2, cols: 3, seed: 11, ..GridFloorConfig::default() };
    let a = cfg.to_spec().expect("valid");
    let b = cfg.to_spec().expect("valid");
    assert_eq!(a, b);
    let other = GridFloorConfig { seed: 12, ..cfg.clone() }.to_spec().expect("valid");
    assert_ne!(a, other);
    let wa = generate_grid_floor(&cfg).expect("valid");
    let wb = generate_grid_floor(&cfg).expect("valid");
    assert_eq!(wa.mesh.vertices(), wb.mesh.vertices());
    assert_eq!(wa.triangle_material, wb.triangle_material);
    check_consistency(&wa);
    // Junctions: (rows+1)(cols+1) crossings + a door and a room node per room.
    assert_eq!(wa.route_graph.nodes.len(), 3 * 4 + 2 * 6);
    // Graph is connected.
    let mut seen = vec![false; wa.route_graph.nodes.len()];
    let mut stack = vec![0u32];
    while let Some(n) = stack.pop() {
        if !std::mem::replace(&mut seen[n as usize], true) {
            stack.extend(wa.route_graph.neighbours(n));
        }
    }
    assert!(seen.iter().all(|s| *s));
    let ring = wa.route("ring").expect("ring");
    // Ring length: 2 (W + D) − 8 · (T/2 + c/2) around the corridor centreline; W = 2·x0 + 2·pitch + s.
    let (s, c, t, tt) = (4.0, 1.5, 0.12, 0.3);
    let pitch: f64 = s + c + t;
    let x0: f64 = tt / 2.0 + c + t / 2.0;
    let inset = tt / 2.0 + c / 2.0;
    let expected = 2.0 * ((2.0 * x0 + 2.0 * pitch + s - 2.0 * inset) + (2.0 * x0 + pitch + s - 2.0 * inset));
    assert!((ring.length_m() - expected).abs() < 1e-9, "{} vs {expected}", ring.length_m());
}

#[test]
fn generated_floors_keep_routes_clear() {
    for seed in 0..4 {
        let cfg = GridFloorConfig { rows: 3, cols: 3, seed, ..GridFloorConfig::default() };
        let world = generate_grid_floor(&cfg).expect("valid");
        check_world_routes(&world);
    }
}

#[test]
fn grid_floor_config_errors_name_the_field() {
    let bad = GridFloorConfig { rows: 0, ..GridFloorConfig::default() };
    assert!(matches!(generate_grid_floor(&bad), Err(WorldError::Field { field, .. }) if field == "rows"));
    let bad = GridFloorConfig { door_width_m: 3.9, ..GridFloorConfig::default() };
    assert_eq!(bad.validate().map_err(|e| e.field), Err("door_width_m".to_string()));
    let bad = GridFloorConfig { corridor_width_m: f64::NAN, ..GridFloorConfig::default() };
    assert_eq!(bad.validate().map_err(|e| e.field), Err("corridor_width_m".to_string()));
}

#[test]
fn world_spec_round_trips_through_toml() {
    let spec = GridFloorConfig { rows: 1, cols: 2, ..GridFloorConfig::default() }.to_spec().expect("valid");
    let text = toml::to_string(&spec).expect("serialisable");
    let back = WorldSpec::from_toml_str(&text, "round trip").expect("parses");
    assert_eq!(back, spec);
}

#[test]
fn from_parts_infers_floor_and_ceiling() {
    let shoebox = World::shoebox([4.0, 3.0, 2.5], Material::library("plaster").expect("alias"));
    let rebuilt = World::from_parts("copy", shoebox.mesh.clone(), vec![0; 12], shoebox.materials.clone());
    assert_eq!(rebuilt.triangle_kind, shoebox.triangle_kind);
    assert!((rebuilt.height_m - 2.5).abs() < 1e-6);
    check_consistency(&rebuilt);
}
