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
fn batched_fresnel_integrals_are_the_single_values_bit_for_bit() {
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
