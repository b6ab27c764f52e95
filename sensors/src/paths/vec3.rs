//! The math crate's f64 3-vector for exact path geometry, its conversion from the mesh's f32 vectors
//! (parry3d), and the ray set of the sphere searches.

pub use echoslam_numerics::Vec3;

/// A mesh vector (f32) as an exact f64 vector.
#[inline]
pub fn from_parry(v: parry3d::math::Vector) -> Vec3 {
    Vec3([v.x as f64, v.y as f64, v.z as f64])
}

/// A vector rounded to the mesh's f32 (for queries against parry3d).
#[inline]
#[cfg(test)]
pub fn to_parry(v: Vec3) -> parry3d::math::Vector {
    parry3d::math::Vector::new(v.0[0] as f32, v.0[1] as f32, v.0[2] as f32)
}

/// `n` unit directions of a Fibonacci (golden-angle) sphere: a fixed, nearly uniform ray set, each ray
/// standing for a solid angle of 4π/n.
pub fn fibonacci_sphere(n: usize) -> Vec<Vec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}
