//! Perception benchmarks: the superellipsoid fit on a palm camera's one-sided view of a fruit.

#[path = "../tests/common/mod.rs"]
mod common;

use common::fruit;
use criterion::{Criterion, criterion_group, criterion_main};
use vader_core::perception::fit::{Cost, FitOptions, fit};

fn superellipsoid(c: &mut Criterion) {
    // 3,000 points on the camera-facing half of a tilted bell pepper, 1 mm of noise.
    let (points, start) = (fruit::cloud(3000, 0.001, true, 3), fruit::coarse_start());
    for (name, cost) in [("radial", Cost::Radial), ("solina", Cost::Solina)] {
        let options = FitOptions {
            cost,
            ..FitOptions::default()
        };
        c.bench_function(
            &format!("superellipsoid fit, 3000 points, {name} cost"),
            |b| b.iter(|| fit(&points, &start, &options).expect("fits")),
        );
    }
}

criterion_group!(benches, superellipsoid);
criterion_main!(benches);
