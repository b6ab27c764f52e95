//! Worlds for echoslam: TOML world files (walls, doors, boxes, cylinders, imported meshes) built into one
//! parry3d [`TriMesh`] with a triangle → material map, a material table (acoustic and radio properties),
//! named routes with a junction graph, and a 2-D floor plan for plots.
//!
//! Main types: [`World`], [`Material`], [`Route`], [`FloorPlan`]. This crate must never depend on physics
//! (rapier3d), sensors or SLAM.

use parry3d::shape::TriMesh;

/// Index into [`World::materials`].
pub type MaterialId = u16;

/// Acoustic surface properties per frequency band (energy coefficients, 0..=1).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AcousticProperties {
    /// Band centre frequencies in Hz, strictly increasing (covering 20–160 kHz for bat sonar).
    pub band_centres_hz: Vec<f64>,
    /// Energy absorption coefficient α per band (reflected energy is 1 − α).
    pub absorption: Vec<f64>,
    /// Scattering coefficient s per band: share of reflected energy sent diffusely instead of specularly.
    pub scattering: Vec<f64>,
}

/// Radio properties of a material (ITU-R P.2040 style: ε' and σ, so Fresnel coefficients can be computed).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RadioProperties {
    /// Real relative permittivity ε'.
    pub relative_permittivity: f64,
    /// Conductivity σ in S/m (complex permittivity ε = ε' − j σ/(ω ε0)). Metals: use ≥ 1e6 ("perfect").
    pub conductivity_s_per_m: f64,
    /// RMS surface roughness in metres (diffuse share for radio), 0 for smooth.
    pub roughness_m: f64,
}

/// One material of the world's material table.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    pub name: String,
    pub acoustic: AcousticProperties,
    pub radio: RadioProperties,
}

/// A named route: a polyline (open) or loop (closed) on the floor, in world metres.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Route {
    pub name: String,
    /// Waypoints (x, y) in metres.
    pub points: Vec<[f64; 2]>,
    /// True when the last point connects back to the first.
    pub closed: bool,
}

/// A 2-D floor plan for plots: filled footprints of every solid, in metres.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FloorPlan {
    /// Closed polygons (x, y) of walls, furniture and pillars as seen from above.
    pub footprints: Vec<Vec<[f64; 2]>>,
    /// Axis-aligned bounds [min_x, min_y, max_x, max_y] in metres.
    pub bounds: [f64; 4],
}

/// A built world: one triangle mesh with a material per triangle.
pub struct World {
    pub name: String,
    /// All solid surfaces, triangles wound so normals point out of solids (into free space).
    pub mesh: TriMesh,
    /// Material of each triangle of [`World::mesh`] (same length as its indices).
    pub triangle_material: Vec<MaterialId>,
    pub materials: Vec<Material>,
    pub routes: Vec<Route>,
    pub floor_plan: FloorPlan,
}

impl World {
    /// Material of triangle `triangle` of the mesh.
    pub fn material_of(&self, triangle: u32) -> &Material {
        &self.materials[self.triangle_material[triangle as usize] as usize]
    }
}
