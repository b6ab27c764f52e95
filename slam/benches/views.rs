//! Local view matching cost against 1 k, 10 k, 36 858 (Takeuchi's database) and 50 k stored templates of
//! the default cochleogram size (16 × 64 = 1024 values), synthetic smooth images (Gaussian blobs):
//! a revisit (noisy copy of a stored template, matches), a new place (matches nothing; `recognise`, so
//! the store does not grow), the exhaustive scan for comparison, and the MAD matcher. The exhaustive
//! scans report bytes scanned per second; `memory/copy` gives the machine's copy bandwidth over a buffer
//! as large as the 36 858-template store, the limit a scan is compared with. `euclidean_noisy` stores the
//! same images under white noise of about their own power, as a radar's templates are: distances then
//! spread over every value, no coarse bound rules much out, and a new place is the costly query.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use echoslam_slam::frontend::{Normalisation, Template};
use echoslam_slam::local_view::{LocalViewConfig, LocalViews, MatcherConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ROWS: usize = 16;
const COLS: usize = 64;

fn blobs(rng: &mut ChaCha8Rng) -> Template {
    let mut v = vec![0.0f32; ROWS * COLS];
    for _ in 0..4 {
        let (r0, c0) = (
            rng.random::<f32>() * ROWS as f32,
            rng.random::<f32>() * COLS as f32,
        );
        let (sr, sc) = (
            1.0 + rng.random::<f32>() * 3.0,
            1.0 + rng.random::<f32>() * 3.0,
        );
        let a = 0.5 + rng.random::<f32>();
        for r in 0..ROWS {
            let x = (r as f32 - r0) / sr;
            for c in 0..COLS {
                let y = (c as f32 - c0) / sc;
                v[r * COLS + c] += a * (-0.5 * (x * x + y * y)).exp();
            }
        }
    }
    Normalisation::UnitEnergy.apply(&mut v);
    Template { values: v }
}

fn noisy(rng: &mut ChaCha8Rng, t: &Template) -> Template {
    with_noise(rng, t, 0.004)
}

/// `t` plus uniform noise of width `width` on every value.
fn with_noise(rng: &mut ChaCha8Rng, t: &Template, width: f32) -> Template {
    Template {
        values: t
            .values
            .iter()
            .map(|x| x + width * (rng.random::<f32>() - 0.5))
            .collect(),
    }
}

/// New places among noise-dominated templates (noise power about that of the images).
fn noisy_new_places(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let width = 0.1;
    let sizes = [10_000usize, 36_858];
    let mut noisy_blobs = |count: usize| -> Vec<Template> {
        (0..count)
            .map(|_| {
                let t = blobs(&mut rng);
                with_noise(&mut rng, &t, width)
            })
            .collect()
    };
    let all = noisy_blobs(*sizes.last().unwrap());
    let new_places = noisy_blobs(16);
    let mut group = c.benchmark_group("views");
    group.throughput(Throughput::Elements(1));
    for &n in &sizes {
        let mut views = LocalViews::new(&LocalViewConfig::default()).unwrap();
        for t in &all[..n] {
            views.insert(t, None).unwrap();
        }
        let mut k = 0;
        group.bench_with_input(BenchmarkId::new("euclidean_noisy/new_place", n), &n, |b, _| {
            b.iter(|| {
                k = (k + 1) % new_places.len();
                views.recognise(&new_places[k]).unwrap()
            })
        });
    }
    group.finish();
}

fn bench(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let sizes = [1_000usize, 10_000, 36_858, 50_000];
    let all: Vec<Template> = (0..*sizes.last().unwrap())
        .map(|_| blobs(&mut rng))
        .collect();
    let revisit = noisy(&mut rng, &all[all.len() / 3]);
    let new_places: Vec<Template> = (0..16).map(|_| blobs(&mut rng)).collect();
    let mut group = c.benchmark_group("views");
    // Queries per second, except for the exhaustive scans (bytes scanned per second).
    group.throughput(Throughput::Elements(1));
    for &n in &sizes {
        for (name, config) in [
            ("euclidean", LocalViewConfig::default()),
            (
                "euclidean_exhaustive",
                LocalViewConfig {
                    coarse_dims: 0,
                    ..Default::default()
                },
            ),
            (
                "takeuchi",
                LocalViewConfig {
                    matcher: MatcherConfig::Takeuchi {
                        epsilon: 0.05,
                        variance_limit_m2: 0.3,
                        max_distance: 0.5,
                        k_per_sample: 0.0,
                        row_length: 0,
                    },
                    ..Default::default()
                },
            ),
        ] {
            let mut views = LocalViews::new(&config).unwrap();
            for t in &all[..n] {
                views.insert(t, None).unwrap();
            }
            if name == "euclidean_exhaustive" {
                // Every stored value is read once per query (rows padded to 16 values: none here).
                group.throughput(Throughput::Bytes((n * ROWS * COLS * std::mem::size_of::<f32>()) as u64));
            }
            let hit = views.recognise(&revisit).unwrap();
            if n > all.len() / 3 {
                assert!(
                    !hit.is_new && hit.view_id.index() == all.len() / 3,
                    "{name} {n}: {hit:?}"
                );
            }
            group.bench_with_input(
                BenchmarkId::new(format!("{name}/revisit"), n),
                &n,
                |b, _| b.iter(|| views.recognise(&revisit).unwrap()),
            );
            let mut k = 0;
            group.bench_with_input(
                BenchmarkId::new(format!("{name}/new_place"), n),
                &n,
                |b, _| {
                    b.iter(|| {
                        k = (k + 1) % new_places.len();
                        views.recognise(&new_places[k]).unwrap()
                    })
                },
            );
            group.throughput(Throughput::Elements(1));
        }
        if n <= 10_000 {
            let config = LocalViewConfig {
                matcher: MatcherConfig::MeanAbsoluteDifference {
                    threshold: 0.25,
                    max_shift: 2,
                    row_length: COLS,
                },
                ..Default::default()
            };
            let mut views = LocalViews::new(&config).unwrap();
            for t in &all[..n] {
                views.insert(t, None).unwrap();
            }
            group.bench_with_input(BenchmarkId::new("mad_shift2/revisit", n), &n, |b, _| {
                b.iter(|| views.recognise(&revisit).unwrap())
            });
        }
    }
    group.finish();
}

/// Copy bandwidth of this machine over a buffer the size of a 36 858-template store (151 MB), in bytes
/// copied per second (each byte read once and written once): what a scan that reads every template once
/// is bound by.
fn copy_bandwidth(c: &mut Criterion) {
    let len = 36_858 * ROWS * COLS;
    let src: Vec<f32> = (0..len).map(|i| i as f32).collect();
    let mut dst = vec![0.0f32; len];
    let mut group = c.benchmark_group("memory");
    group.throughput(Throughput::Bytes((len * std::mem::size_of::<f32>()) as u64));
    group.bench_function("copy_151MB", |b| b.iter(|| dst.copy_from_slice(std::hint::black_box(&src))));
    group.finish();
}

criterion_group!(benches, bench, noisy_new_places, copy_bandwidth);
criterion_main!(benches);
