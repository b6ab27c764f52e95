use super::*;

/// Trapezoid-free reference: E(x) by Simpson integration of e^{−jπt²/2}.
fn simpson(x: f64) -> Complex64 {
    let n = 200_000;
    let h = x / n as f64;
    let f = |t: f64| Complex64::new(0.0, -std::f64::consts::FRAC_PI_2 * t * t).exp();
    let mut s = f(0.0) + f(x);
    for i in 1..n {
        s += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * (h / 3.0)
}

#[test]
fn band_transfer_equals_the_path_response_bit_for_bit() {
    use crate::paths::{Interaction, InteractionKind};
    let mut world = World::shoebox([5.0, 4.0, 3.0], echoslam_worlds::Material::library("concrete").unwrap());
    world.materials = echoslam_worlds::Material::library_all();
    // A rough surface so the roughness terms are not 1.
    world.materials[1].radio.roughness_m = 2e-3;
    let n_materials = world.materials.len() as u16;
    let aperture = FresnelAperture { u_edges_sqrt_m: [-0.7, 2.1], v_edges_sqrt_m: [-3.5, 0.4] };
    let interaction = |kind, material: u16, incidence_rad: f64, inside_material_m: f64, aperture| Interaction {
        kind,
        triangle: 0,
        material,
        incidence_rad,
        point_m: [1.0, 1.0, 1.0],
        inside_material_m,
        aperture,
    };
    let path = |interactions: Vec<Interaction>| Path {
        receiver: 0,
        length_m: 7.3,
        delay_s: 7.3 / 343.0,
        order: interactions.len() as u32,
        departure_local: [1.0, 0.0, 0.0],
        arrival_local: [1.0, 0.0, 0.0],
        interactions,
        diffuse_weight: 0.37,
        divergence: 0.9,
    };
    let paths = vec![
        path(Vec::new()),
        path(vec![
            interaction(InteractionKind::Specular, 0, 0.3, 0.0, Some(aperture)),
            interaction(InteractionKind::Transmission, 2, 0.9, 0.012, None),
            interaction(InteractionKind::Transmission, 2, 0.9, 0.0, None),
            interaction(InteractionKind::Diffuse, 1, 1.2, 0.0, None),
        ]),
        path(vec![interaction(InteractionKind::Specular, 1, 0.1, 0.0, None), interaction(InteractionKind::Specular, 5, 1.4, 0.0, Some(aperture))]),
        path(vec![interaction(InteractionKind::Specular, n_materials, 0.1, 0.0, None)]),
    ];
    for (wave, f_hz) in [
        (WaveKind::Acoustic, (0..16).map(|k| 20e3 + 5.3e3 * k as f64).collect::<Vec<_>>()),
        (WaveKind::Radio, (0..30).map(|k| 4.5e9 + 0.17e9 * k as f64).collect()),
    ] {
        for medium in [Medium::default(), Medium { air_absorption: false, ..Medium::default() }] {
            let table = BandTransfer::new(&world, &medium, wave, &f_hz);
            assert!(table.matches(&world, &medium, wave, &f_hz));
            let mut out = vec![Complex64::new(9.0, 9.0); f_hz.len()];
            for p in &paths {
                table.fill(p, &mut out);
                let response = PathResponse::new(p, &world, &medium, wave);
                for (f, o) in f_hz.iter().zip(&out) {
                    let want = response.at(*f);
                    assert_eq!((o.re.to_bits(), o.im.to_bits()), (want.re.to_bits(), want.im.to_bits()), "{wave:?} {f} Hz: {o} vs {want}");
                }
            }
        }
    }
    let other = BandTransfer::new(&world, &Medium::default(), WaveKind::Radio, &[7e9]);
    assert!(!other.matches(&world, &Medium::default(), WaveKind::Acoustic, &[7e9]));
    world.materials[0].radio.relative_permittivity += 1.0;
    assert!(!other.matches(&world, &Medium::default(), WaveKind::Radio, &[7e9]));
}

#[test]
fn batched_fresnel_integrals_and_apertures_are_the_single_values_bit_for_bit() {
    let same = |a: Complex64, b: Complex64| {
        let bits = |v: f64| if v.is_nan() { u64::MAX } else { v.to_bits() };
        (bits(a.re), bits(a.im)) == (bits(b.re), bits(b.im))
    };
    // Both branches, their switch, the far constant, signs, zero and NaN; lengths that leave remainders.
    let edge = FRESNEL_SMALL_X2.sqrt();
    let mut x: Vec<f64> = (0..3000).map(|i| -60.0 + 0.04 * i as f64).collect();
    x.extend([edge, edge.next_down(), edge.next_up(), -edge, 0.0, -0.0, 36974.0, 36974.5, -4e4, 1e6, f64::NAN]);
    for n in [0, 1, 3, 63, 64, 65, x.len()] {
        let mut out = vec![Complex64::new(7.0, 7.0); n];
        fresnel_e_batch(&x[..n], &mut out);
        for (x, o) in x[..n].iter().zip(&out) {
            assert!(same(*o, fresnel_e(*x)), "E({x}) = {o} batched, {} alone", fresnel_e(*x));
        }
    }
    let scales: Vec<f64> = (0..37).map(|i| (1e9 + 2.5e8 * i as f64 / 3e8f64).sqrt()).collect();
    for a in [
        FresnelAperture { u_edges_sqrt_m: [-12.0, 9.5], v_edges_sqrt_m: [-30.0, 0.4] },
        FresnelAperture { u_edges_sqrt_m: [0.01, 0.3], v_edges_sqrt_m: [-0.2, 0.25] },
    ] {
        let mut out: Vec<Complex64> = (0..scales.len()).map(|i| Complex64::new(1.0 + i as f64, -0.5)).collect();
        let want: Vec<Complex64> = out.iter().zip(&scales).map(|(o, &s)| *o * a.factor_at_scale(s)).collect();
        a.multiply_factors_at_scales(&scales, &mut out);
        for (i, (o, w)) in out.iter().zip(&want).enumerate() {
            assert!(same(*o, *w), "{a:?} at scale {i}: {o} against {w}");
        }
    }
}

#[test]
fn fresnel_integral_on_a_dense_grid_matches_quadrature() {
    // Both branches of the rational approximations and the switch at x² = 2.5625.
    for i in 0..60 {
        let x = -1.3 + 0.21 * i as f64;
        let (e, r) = (fresnel_e(x), simpson(x));
        assert!((e - r).norm() < 1e-9, "E({x}) = {e}, quadrature {r}");
    }
    let edge = 2.5625f64.sqrt();
    // |E′| = 1: the two sides differ by 2e-12 plus the approximations' own errors (~1e-15).
    let jump = (fresnel_e(edge - 1e-12) - fresnel_e(edge + 1e-12)).norm();
    assert!(jump < 3e-12, "continuous at the switch: {jump:.1e}");
}

#[test]
fn fresnel_integral_matches_quadrature_and_limits() {
    for x in [0.1, 0.7, 1.5, 3.0, 3.29, 3.31, 4.5, 6.0, 11.0, -2.5] {
        let e = fresnel_e(x);
        let r = simpson(x);
        assert!((e - r).norm() < 1e-8, "E({x}) = {e}, quadrature {r}");
    }
    // E(∞) = (1 − j)/2.
    let far = fresnel_e(1e4);
    assert!((far - Complex64::new(0.5, -0.5)).norm() < 1e-4);
}

#[test]
fn aperture_tends_to_one_for_large_faces_and_to_plate_for_small() {
    let c = 343.0;
    let f = 40e3;
    let d = 2.0; // monostatic normal incidence at 2 m: q = 2/d in both directions
    let scale = (2.0f64 * 2.0 / d).sqrt();
    let big = FresnelAperture {
        u_edges_sqrt_m: [-50.0 * scale, 50.0 * scale],
        v_edges_sqrt_m: [-50.0 * scale, 50.0 * scale],
    };
    let fb = big.factor(f, c);
    assert!(
        (fb.norm() - 1.0).abs() < 0.01,
        "large face |F| = {}",
        fb.norm()
    );
    let a = 0.002; // 2 mm half-width: far smaller than the Fresnel zone
    let small = FresnelAperture {
        u_edges_sqrt_m: [-a * scale, a * scale],
        v_edges_sqrt_m: [-a * scale, a * scale],
    };
    let area = (2.0 * a) * (2.0 * a);
    let expected = 2.0 * area / ((c / f) * d); // A (1/r1 + 1/r2)/λ with r1 = r2 = d
    let fs = small.factor(f, c);
    assert!(
        (fs.norm() / expected - 1.0).abs() < 1e-3,
        "{} vs {expected}",
        fs.norm()
    );
    assert!(
        fs.re.abs() < 1e-3 * fs.im.abs(),
        "small-plate PO field is in quadrature: {fs}"
    );
}
