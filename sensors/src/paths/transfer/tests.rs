use super::*;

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
fn batched_aperture_factors_are_the_single_values_bit_for_bit() {
    let same = |a: Complex64, b: Complex64| {
        let bits = |v: f64| if v.is_nan() { u64::MAX } else { v.to_bits() };
        (bits(a.re), bits(a.im)) == (bits(b.re), bits(b.im))
    };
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
