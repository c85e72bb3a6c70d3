//! Perception benchmarks: the superellipsoid fit on a palm camera's one-sided view of a fruit.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use vader_core::perception::fit::{Cost, FitOptions, fit};
use vader_core::superellipsoid::Superellipsoid;

/// 3,000 points on the camera-facing half of a tilted bell pepper, 1 mm of noise.
fn one_sided_cloud() -> (Vec<Point3<f64>>, Isometry3<f64>) {
    let shape = Superellipsoid {
        a: 0.042,
        b: 0.038,
        c: 0.047,
        e1: 0.5,
        e2: 0.8,
    };
    let pose = Isometry3::from_parts(
        Translation3::new(0.93, 0.21, 0.46),
        UnitQuaternion::from_euler_angles(0.25, -0.15, 0.8),
    );
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let mut points = Vec::new();
    while points.len() < 3000 {
        let eta = rng.random_range(-1.0..1.0f64).asin();
        let omega = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        if (pose.rotation * shape.surface_normal(eta, omega)).x > -0.1 {
            continue;
        }
        let noise = Vector3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal) * 0.001);
        points.push(pose * shape.surface_point(eta, omega) + noise);
    }
    let start = Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(-0.008, 0.005, 0.004)),
        pose.rotation,
    );
    (points, start)
}

fn superellipsoid(c: &mut Criterion) {
    let (points, start) = one_sided_cloud();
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
