use super::*;
use crate::paths::{fresnel_edge_amplitude, Interaction, InteractionKind};

/// The edge amplitude is E(x) less its geometric-optics step, its phase taken out; the table gives it.
#[test]
fn edge_amplitude_is_the_fresnel_integral_less_its_step() {
    for i in 0..2000 {
        let x = (FRESNEL_EDGE_SPLIT_X + i as f64 * 0.0417) * if i % 2 == 0 { 1.0 } else { -1.0 };
        let step = Complex64::new(0.5, -0.5) * x.signum();
        let from_e = (fresnel_e(x) - step) * Complex64::from_polar(1.0, std::f64::consts::FRAC_PI_2 * x * x);
        let r = fresnel_edge_amplitude(x);
        assert!((r - from_e).norm() < 1e-12 + 1e-13 * x * x, "x {x}: {r} vs {from_e}");
        assert!((edge_amplitude_tabulated(x) - r).norm() < 1e-7 * r.norm(), "x {x}");
    }
}

/// The arrivals of a path with finite-face apertures sum to its transfer at every band centre.
#[test]
fn aperture_arrivals_sum_to_the_transfer() {
    let world = World::shoebox([5.0, 4.0, 3.0], echoslam_worlds::Material::library("concrete").unwrap());
    let f_hz: Vec<f64> = (0..16).map(|b| 22e3 + 5.3e3 * b as f64).collect();
    let table = BandTransfer::new(&world, &Medium::default(), WaveKind::Acoustic, &f_hz);
    let interaction = |aperture| Interaction {
        kind: InteractionKind::Specular,
        triangle: 0,
        material: 0,
        incidence_rad: 0.3,
        point_m: [0.0; 3],
        inside_material_m: 0.0,
        aperture: Some(aperture),
    };
    let mut scratch = ApertureScratch::default();
    let mut arrivals = Arrivals::default();
    let c = Medium::default().speed_m_s(WaveKind::Acoustic);
    let edge_delay = |x: f64| x * x / (4.0 * c);
    // (apertures, edge arrivals expected among the offsets, largest error re the peak transfer).
    let cases = [
        // Inside a wall, all four edges resolved: specular, four edges; corners below the floor.
        (vec![FresnelAperture { u_edges_sqrt_m: [-3.0, 5.0], v_edges_sqrt_m: [-2.0, 4.0] }], vec![-3.0, 5.0, -2.0, 4.0], 2e-4),
        // An edge through the specular point (a dihedral corner) stays in the specular term.
        (vec![FresnelAperture { u_edges_sqrt_m: [0.0, 5.0], v_edges_sqrt_m: [-2.0, 4.0] }], vec![5.0, -2.0, 4.0], 2e-4),
        // Beside a small plate along u: no specular term, two edges; along v one edge just resolved at
        // the top bands, its faint corner terms below the floor.
        (vec![FresnelAperture { u_edges_sqrt_m: [0.5, 2.0], v_edges_sqrt_m: [-0.05, 0.1] }], vec![0.5, 2.0], 1e-4),
        // Two faces: the product of both splits.
        (
            vec![
                FresnelAperture { u_edges_sqrt_m: [-3.0, 5.0], v_edges_sqrt_m: [-0.1, 4.0] },
                FresnelAperture { u_edges_sqrt_m: [-1.0, 0.9], v_edges_sqrt_m: [-6.0, 6.0] },
            ],
            vec![-3.0, 5.0, 4.0, -1.0, 0.9],
            1e-3,
        ),
    ];
    for (apertures, edges, tolerance) in cases {
        let path = Path {
            receiver: 0,
            length_m: 4.2,
            delay_s: 4.2 / c,
            order: apertures.len() as u32,
            departure_local: [1.0, 0.0, 0.0],
            arrival_local: [1.0, 0.0, 0.0],
            interactions: apertures.iter().map(|a| interaction(*a)).collect(),
            diffuse_weight: 1.0,
            divergence: 1.0,
        };
        let mut direct = vec![Complex64::new(0.0, 0.0); f_hz.len()];
        table.fill(&path, &mut direct);
        table.fill_arrivals(&path, &mut arrivals, &mut scratch);
        for x in edges {
            assert!((0..arrivals.len()).any(|k| (arrivals.offset_s(k) - edge_delay(x)).abs() < 1e-15), "{apertures:?}: no edge arrival for {x}");
        }
        let peak = direct.iter().map(|v| v.norm()).fold(0.0, f64::max);
        for (i, &f) in f_hz.iter().enumerate() {
            let err = (arrivals.response_at(i, f) - direct[i]).norm();
            assert!(err <= tolerance * peak, "{apertures:?} at {f} Hz: {err:.2e} of {peak:.2e}");
        }
    }
}
