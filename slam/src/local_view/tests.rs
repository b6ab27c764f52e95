use super::*;
use crate::ids::ViewId;
use crate::frontend::Normalisation;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn template(values: Vec<f32>) -> Template {
    Template { values }
}

/// A smooth unit-energy image of a few Gaussian blobs (rows × cols), like a cochleogram.
fn blobs(rng: &mut ChaCha8Rng, rows: usize, cols: usize) -> Template {
    let mut v = vec![0.0f32; rows * cols];
    for _ in 0..4 {
        let (r0, c0) = (
            rng.random::<f32>() * rows as f32,
            rng.random::<f32>() * cols as f32,
        );
        let (sr, sc) = (
            1.0 + rng.random::<f32>() * 3.0,
            1.0 + rng.random::<f32>() * 3.0,
        );
        let a = 0.5 + rng.random::<f32>();
        for r in 0..rows {
            for c in 0..cols {
                let x = (r as f32 - r0) / sr;
                let y = (c as f32 - c0) / sc;
                v[r * cols + c] += a * (-0.5 * (x * x + y * y)).exp();
            }
        }
    }
    Normalisation::UnitEnergy.apply(&mut v);
    template(v)
}

fn euclidean() -> LocalViewConfig {
    LocalViewConfig::default()
}

#[test]
fn euclidean_identical_template_matches_and_a_different_one_is_new() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut views = LocalViews::new(&euclidean()).unwrap();
    let a = blobs(&mut rng, 16, 64);
    let b = blobs(&mut rng, 16, 64);
    let first = views.observe(&a, None).unwrap();
    assert_eq!(
        (first.view_id, first.is_new, first.distance),
        (ViewId(0), true, f64::INFINITY)
    );
    // One stored template: τ = 0.5·d_1 < d_1, so b is new.
    let second = views.observe(&b, None).unwrap();
    assert!(
        second.is_new && second.view_id == ViewId(1) && second.distance > 0.1,
        "{second:?}"
    );
    let again = views.observe(&a, None).unwrap();
    assert_eq!((again.view_id, again.is_new), (ViewId(0), false));
    assert!(again.distance < 1e-3, "{}", again.distance);
    assert_eq!(again.candidates[0].0, ViewId(0));
    assert_eq!(views.len(), 2);
    assert_eq!(views.template(ViewId(0)), &a.values[..]);
}

#[test]
fn euclidean_threshold_is_half_the_rms_of_all_distances() {
    // Three stored 1-D "templates" (padded internally) and queries at known distances.
    let mut config = euclidean();
    config.coarse_dims = 0;
    let mut views = LocalViews::new(&config).unwrap();
    for x in [[0.0f32, 0.0], [10.0, 0.0], [0.0, 10.0]] {
        views.observe(&template(x.to_vec()), None).unwrap();
    }
    assert_eq!(views.len(), 3, "far apart templates are all new");
    // q = (1, 0): d = 1, 9, √101 → RMS = √((1 + 81 + 101)/3) = 7.81, τ = 3.91 → matches view 0.
    let m = views.observe(&template(vec![1.0, 0.0]), None).unwrap();
    assert_eq!((m.view_id, m.is_new), (ViewId(0), false));
    assert!((m.distance - 1.0).abs() < 1e-6);
    assert_eq!(m.candidates, vec![(ViewId(0), 1.0)]);
    // q = (4, 4): d = √32 = 5.66, √52, √52 → RMS = 6.93, τ = 3.46 < 5.66 → new view 3.
    let m = views.observe(&template(vec![4.0, 4.0]), None).unwrap();
    assert!(
        m.is_new && m.view_id == ViewId(3) && (m.distance - 32f64.sqrt()).abs() < 1e-5,
        "{m:?}"
    );
    assert!(m.candidates.is_empty());
    // The distances for plots.
    let d = views.distances_to(&template(vec![0.0, 0.0]));
    let expected = [0.0, 10.0, 10.0, 32f64.sqrt()];
    assert!(
        d.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-5),
        "{d:?}"
    );
}

fn takeuchi(epsilon: f64, max_distance: f64, k_per_sample: f64) -> LocalViewConfig {
    LocalViewConfig {
        matcher: MatcherConfig::Takeuchi {
            epsilon,
            variance_limit_m2: 0.3,
            max_distance,
            k_per_sample,
            row_length: 0,
        },
        ..Default::default()
    }
}

#[test]
fn takeuchi_e_is_zero_for_identical_signals_and_matches_a_hand_computed_case() {
    let f_i = vec![1.0f32, 2.0, 0.0, -1.0];
    let f_j = vec![2.0f32, 2.0, 1.0, 0.0];
    let mut views = LocalViews::new(&takeuchi(0.05, 0.5, 0.0)).unwrap();
    views
        .observe(&template(f_i.clone()), Some([0.0, 0.0]))
        .unwrap();
    assert_eq!(views.distances_to(&template(f_i.clone())), vec![0.0]);
    // Σ(f_i − f_j)² = 1 + 0 + 1 + 1 = 3; Σf_i² = 6, Σf_j² = 9; E = 3 / 6 = 0.5.
    assert_eq!(views.distances_to(&template(f_j.clone())), vec![0.5]);
    // With w_t = k·(t + 1), k = 2: w = 2, 4, 6, 8; Σ(w f_i)² = 4 + 64 + 0 + 64 = 132,
    // Σ(w f_j)² = 16 + 64 + 36 + 0 = 116, Σ(w (f_i − f_j))² = 4 + 0 + 36 + 64 = 104; E = 104 / 116.
    let mut weighted = LocalViews::new(&takeuchi(0.05, 0.5, 2.0)).unwrap();
    weighted.observe(&template(f_i), None).unwrap();
    let e = weighted.distances_to(&template(f_j))[0];
    assert!((e - 104.0 / 116.0).abs() < 1e-9, "{e}");
}

#[test]
fn takeuchi_variance_check_rejects_candidates_spread_in_space() {
    // A = base + δu and B = base − δu (u ⟂ base, so |A| = |B|); query = base is equally close to both.
    let base = [1.0f32, 1.0, 1.0, 1.0];
    let u = [1.0f32, -1.0, 1.0, -1.0];
    let delta = 0.35f32;
    let a: Vec<f32> = base.iter().zip(u).map(|(b, u)| b + delta * u).collect();
    let b: Vec<f32> = base.iter().zip(u).map(|(b, u)| b - delta * u).collect();
    // E(A, B) = 4·4δ² / (4 + 4δ²) = 0.44 > max_distance 0.3, so B is stored; E(base, A) = 4δ²/4 = 0.1225.
    for (b_position, expect_new) in [([5.0, 0.0], true), ([0.2, 0.0], false)] {
        let mut views = LocalViews::new(&takeuchi(0.05, 0.3, 0.0)).unwrap();
        assert!(
            views
                .observe(&template(a.clone()), Some([0.0, 0.0]))
                .unwrap()
                .is_new
        );
        assert!(
            views
                .observe(&template(b.clone()), Some(b_position))
                .unwrap()
                .is_new
        );
        let m = views
            .observe(&template(base.to_vec()), Some([0.1, 0.0]))
            .unwrap();
        assert_eq!(m.candidates.len(), 2, "{m:?}");
        assert!((m.distance - 0.1225).abs() < 1e-6, "{m:?}");
        // Variance of {(0,0), (5,0)} = 6.25 m² > 0.3 → rejected; of {(0,0), (0.2,0)} = 0.01 m² → accepted.
        assert_eq!(m.is_new, expect_new, "{m:?}");
        if expect_new {
            assert_eq!((m.view_id, views.position(ViewId(2))), (ViewId(2), Some([0.1, 0.0])));
        } else {
            assert_eq!(m.view_id, ViewId(0), "ties go to the lower id");
        }
    }
    assert!((position_variance_m2(&[[0.0, 0.0], [5.0, 0.0]]) - 6.25).abs() < 1e-12);
}

#[test]
fn mad_shift_search_finds_a_shifted_copy() {
    let rows = 4;
    let cols = 40;
    let row_profile =
        |c: isize| -> f32 { (((c * 37) % 23) as f32 / 23.0) + 0.1 * (c as f32).sin() };
    let make = |shift: isize| -> Template {
        template(
            (0..rows * cols)
                .map(|i| row_profile((i % cols) as isize + shift + 5 * (i / cols) as isize))
                .collect(),
        )
    };
    for (max_shift, expect_match) in [(3, true), (0, false)] {
        let config = LocalViewConfig {
            matcher: MatcherConfig::MeanAbsoluteDifference {
                threshold: 0.05,
                max_shift,
                row_length: cols,
            },
            ..Default::default()
        };
        let mut views = LocalViews::new(&config).unwrap();
        views.observe(&make(0), None).unwrap();
        let m = views.observe(&make(2), None).unwrap();
        assert_eq!(!m.is_new, expect_match, "max_shift {max_shift}: {m:?}");
        if expect_match {
            assert!(m.distance < 1e-6, "{m:?}");
        }
    }
}

#[test]
fn bad_templates_are_errors() {
    let mut views = LocalViews::new(&euclidean()).unwrap();
    assert!(views.observe(&template(vec![]), None).is_err());
    let err = views
        .observe(&template(vec![1.0, f32::NAN]), None)
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("non-finite value NaN at index 1"),
        "{err}"
    );
    views.observe(&template(vec![1.0, 2.0]), None).unwrap();
    let err = views
        .observe(&template(vec![1.0, 2.0, 3.0]), None)
        .err()
        .unwrap();
    assert!(err.to_string().starts_with("views.template"), "{err}");
    let bad = LocalViewConfig {
        matcher: MatcherConfig::Euclidean {
            adaptive_threshold: Some(-1.0),
        },
        ..Default::default()
    };
    let err = LocalViews::new(&bad).err().unwrap();
    assert!(
        err.to_string()
            .starts_with("views.matcher.adaptive_threshold"),
        "{err}"
    );
    let mad = LocalViewConfig {
        matcher: MatcherConfig::MeanAbsoluteDifference {
            threshold: 0.1,
            max_shift: 1,
            row_length: 7,
        },
        ..Default::default()
    };
    let err = LocalViews::new(&mad)
        .unwrap()
        .observe(&template(vec![0.0; 10]), None)
        .err()
        .unwrap();
    assert!(
        err.to_string().starts_with("views.matcher.row_length"),
        "{err}"
    );
}

/// A run of templates drifting along a path and revisiting it, as a robot would see.
fn route(rng: &mut ChaCha8Rng, places: usize, visits: usize) -> Vec<Template> {
    noisy_route(rng, places, visits, 0.004)
}

/// [`route`] with uniform noise of width `noise` on every value (0.05: a noise power a fifth of the images').
fn noisy_route(rng: &mut ChaCha8Rng, places: usize, visits: usize, noise: f32) -> Vec<Template> {
    let place_templates: Vec<Template> = (0..places).map(|_| blobs(rng, 16, 64)).collect();
    let mut out = Vec::new();
    for _ in 0..visits {
        for t in &place_templates {
            let mut v = t.values.clone();
            v.iter_mut()
                .for_each(|x| *x += noise * (rng.random::<f32>() - 0.5));
            out.push(template(v));
        }
    }
    out
}

fn run(config: &LocalViewConfig, templates: &[Template]) -> Vec<ViewMatch> {
    let mut views = LocalViews::new(config).unwrap();
    templates
        .iter()
        .enumerate()
        .map(|(i, t)| views.observe(t, Some([i as f64 * 0.1, 0.0])).unwrap())
        .collect()
}

#[test]
fn coarse_index_parallel_scans_and_saved_state_give_identical_results() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let templates = route(&mut rng, 300, 2);
    for matcher in [MatcherConfig::default(), takeuchi(0.05, 0.5, 0.0).matcher] {
        let base = LocalViewConfig {
            matcher,
            coarse_train_templates: 100,
            ..Default::default()
        };
        let reference = run(
            &LocalViewConfig {
                coarse_dims: 0,
                parallel_min_templates: usize::MAX,
                ..base.clone()
            },
            &templates,
        );
        let revisits = reference[300..].iter().filter(|m| !m.is_new).count();
        assert!(revisits > 250, "revisits recognised: {revisits}");
        let exhaustive_distances: Vec<f64> = reference.iter().map(|m| m.distance).collect();
        for config in [
            base.clone(),
            LocalViewConfig {
                parallel_min_templates: 1,
                ..base.clone()
            },
        ] {
            let got = run(&config, &templates);
            let ids: Vec<(ViewId, bool)> = got.iter().map(|m| (m.view_id, m.is_new)).collect();
            let want: Vec<(ViewId, bool)> =
                reference.iter().map(|m| (m.view_id, m.is_new)).collect();
            assert_eq!(ids, want);
            // The candidates too: a distance given up past the search radius never drops one.
            let candidates = |m: &[ViewMatch]| m.iter().map(|m| m.candidates.iter().map(|c| c.0).collect::<Vec<_>>()).collect::<Vec<_>>();
            assert_eq!(candidates(&got), candidates(&reference));
            for (g, w) in got.iter().map(|m| m.distance).zip(&exhaustive_distances) {
                assert!(
                    g == *w || (g - w).abs() <= 1e-5 * w.abs().max(1e-3),
                    "{g} vs {w}"
                );
            }
        }
        // Save half-way, load, continue: same as one run.
        let mut views = LocalViews::new(&base).unwrap();
        for t in &templates[..300] {
            views.observe(t, None).unwrap();
        }
        let text = serde_json::to_string(&views).unwrap();
        let mut loaded: LocalViews = serde_json::from_str(&text).unwrap();
        assert_eq!(loaded.len(), views.len());
        for t in &templates[300..] {
            assert_eq!(
                loaded.observe(t, None).unwrap(),
                views.observe(t, None).unwrap()
            );
        }
    }
    assert!(serde_json::from_str::<LocalViews>(
        "{\"config\":{},\"dim\":2,\"templates\":[1.0],\"positions\":[null]}"
    )
    .is_err());
}

#[test]
fn the_coarse_index_gives_the_exhaustive_results_on_noise_dominated_templates() {
    // Noisy templates leave thousands of candidates past the sorted nearest ones (the radar's case).
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let templates = noisy_route(&mut rng, 400, 2, 0.05);
    for matcher in [MatcherConfig::default(), takeuchi(0.05, 0.5, 0.0).matcher] {
        // Four coarse dimensions: loose bounds, so the nearest often lies past the sorted ones.
        let base = LocalViewConfig { matcher, coarse_dims: 4, coarse_train_templates: 200, ..Default::default() };
        let exhaustive = run(&LocalViewConfig { coarse_dims: 0, ..base.clone() }, &templates);
        let indexed = run(&base, &templates);
        let parallel = run(&LocalViewConfig { parallel_min_templates: 1, ..base.clone() }, &templates);
        let recognised = indexed.iter().filter(|m| !m.is_new).count();
        assert!(recognised > 100, "only {recognised} templates recognised");
        assert_eq!(indexed, parallel);
        let key = |m: &[ViewMatch]| m.iter().map(|m| (m.view_id, m.is_new, m.candidates.iter().map(|c| c.0).collect::<Vec<_>>())).collect::<Vec<_>>();
        assert_eq!(key(&indexed), key(&exhaustive));
        for (g, w) in indexed.iter().zip(&exhaustive) {
            assert!(g.distance == w.distance || (g.distance - w.distance).abs() <= 1e-5 * w.distance.max(1e-3), "{} vs {}", g.distance, w.distance);
        }
    }
}

#[test]
fn a_distance_given_up_past_its_limit_is_beyond_it_and_one_kept_is_bit_for_bit_the_whole() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for len in [16, 128, 144, 256, 768, 1040] {
        for _ in 0..50 {
            let a: Vec<f32> = (0..len).map(|_| rng.random::<f32>() - 0.5).collect();
            let b: Vec<f32> = (0..len).map(|_| rng.random::<f32>() - 0.5).collect();
            let whole = store::sq_dist(&a, &b);
            for fraction in [0.0f32, 0.1, 0.5, 0.9, 0.999, 1.0, 1.001, 2.0] {
                let limit = whole * fraction;
                match store::sq_dist_within(&a, &b, limit) {
                    Some(d) => assert_eq!(d.to_bits(), whole.to_bits(), "length {len}, limit {fraction} × the distance"),
                    None => assert!(whole > limit, "length {len}: given up at limit {limit} though the distance is {whole}"),
                }
            }
            assert_eq!(store::sq_dist_within(&a, &b, whole), Some(whole), "a distance equal to the limit is kept");
            assert_eq!(store::sq_dist_within(&a, &b, f32::INFINITY), Some(whole));
        }
    }
}
