//! Build time of every bundled world and of a procedural grid floor (parse + mesh + BVH).

use criterion::{criterion_group, criterion_main, Criterion};
use echoslam_worlds::{bundled_names, generate_grid_floor, GridFloorConfig, World};

fn bench_build(c: &mut Criterion) {
    let mut group = c.benchmark_group("build");
    for name in bundled_names() {
        group.bench_function(*name, |b| b.iter(|| World::bundled(name).expect("bundled worlds build")));
    }
    let cfg = GridFloorConfig { rows: 3, cols: 3, seed: 1, ..GridFloorConfig::default() };
    group.bench_function("grid-floor 3x3", |b| b.iter(|| generate_grid_floor(&cfg).expect("valid config")));
    group.finish();
}

criterion_group!(benches, bench_build);
criterion_main!(benches);
