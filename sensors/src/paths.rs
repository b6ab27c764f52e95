//! Propagation paths from one transmitter to each receiver over a world mesh.

/// How a path interacted with one surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum InteractionKind {
    /// Mirror reflection (image-source exact delay for planar faces).
    Specular,
    /// Diffuse scattering (lobe model with the material's scattering coefficient).
    Diffuse,
    /// Transmission through a surface (radar through drywall, wood).
    Transmission,
}

/// One surface interaction along a path.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Interaction {
    pub kind: InteractionKind,
    /// Triangle index in the world mesh.
    pub triangle: u32,
    /// Material index into `World::materials`.
    pub material: u16,
    /// Angle between the incoming ray and the surface normal, radians (0 = normal incidence).
    pub incidence_rad: f64,
    /// Interaction point in world metres.
    pub point_m: [f64; 3],
}

/// One propagation path from the transmitter to one receiver.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Path {
    /// Receiver index (into the receivers passed to the tracer).
    pub receiver: usize,
    /// Total unfolded path length in metres.
    pub length_m: f64,
    /// Propagation delay in seconds (length / propagation speed).
    pub delay_s: f64,
    /// Number of reflections/scatterings (0 = direct path; transmissions are not counted).
    pub order: u32,
    /// Unit direction of departure in the emitter's local frame.
    pub departure_local: [f64; 3],
    /// Unit direction the wave arrives FROM, in the receiver's local frame.
    pub arrival_local: [f64; 3],
    pub interactions: Vec<Interaction>,
    /// Geometric weight for diffuse paths (solid-angle / scattering-lobe weight so that a diffuse
    /// path's energy sums correctly over the rays that found it); 1 for specular and direct paths.
    pub diffuse_weight: f64,
}

/// All paths of one pulse.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Paths {
    pub paths: Vec<Path>,
}
