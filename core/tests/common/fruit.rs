//! A known bell pepper and clouds of it, for the fit's tests and benchmark.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use vader_core::superellipsoid::Superellipsoid;

pub fn truth() -> (Superellipsoid, Isometry3<f64>) {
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
    (shape, pose)
}

/// Surface points of the true fruit, with `noise` m of Gaussian noise; with `one_sided`, only the
/// half facing a camera on the robot's side (-x).
pub fn cloud(n: usize, noise: f64, one_sided: bool, seed: u64) -> Vec<Point3<f64>> {
    let (shape, pose) = truth();
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut points = Vec::new();
    while points.len() < n {
        let eta = (rng.random_range(-1.0..1.0f64)).asin();
        let omega = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let normal = pose.rotation * shape.surface_normal(eta, omega);
        if one_sided && normal.x > -0.1 {
            continue;
        }
        let p = pose * shape.surface_point(eta, omega);
        let e = Vector3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal) * noise);
        points.push(p + e);
    }
    points
}

/// A start like the coarse estimate: centre 1 cm off, axis 0.15 rad off.
pub fn coarse_start() -> Isometry3<f64> {
    let (_, pose) = truth();
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(-0.008, 0.005, 0.004)),
        pose.rotation * UnitQuaternion::from_euler_angles(0.1, 0.1, 0.0),
    )
}
