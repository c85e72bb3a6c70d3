//! Collision benchmarks: a full dual-arm check, contacts, minimum distance and continuous
//! joint-space segment checks.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::RngExt;
use vader_core::collision::CollisionWorld;
use vader_core::robot::Joints;

fn collision(c: &mut Criterion) {
    let rig = common::rig();
    let mut world = CollisionWorld::new(&rig);
    world.set_wall(Some(0.25));
    let homes = rig.homes();
    let mut rng = common::rng(3);
    // Configurations scattered around home, as a planner samples them near the rig.
    let configs: Vec<Vec<Joints>> = (0..256)
        .map(|_| {
            homes
                .iter()
                .map(|h| h + Joints::from_fn(|_, _| rng.random_range(-0.5..0.5)))
                .collect()
        })
        .collect();
    let mut i = 0;
    c.bench_function("collision/dual_arm_is_free_home", |b| {
        b.iter(|| black_box(world.is_free(black_box(&homes))))
    });
    c.bench_function("collision/dual_arm_is_free_scattered", |b| {
        b.iter(|| {
            i = (i + 1) % configs.len();
            black_box(world.is_free(black_box(&configs[i])))
        })
    });
    c.bench_function("collision/min_distance_home", |b| {
        b.iter(|| black_box(world.min_distance(black_box(&homes))))
    });
    let mut storage = homes.clone();
    storage[0] = rig.arms[0].storage.expect("storage pose");
    world.set_wall(None);
    c.bench_function("collision/segment_home_to_storage", |b| {
        b.iter(|| black_box(world.check_motion(black_box(&homes), black_box(&storage), 0.0)))
    });
    let segments: Vec<(Vec<Joints>, Vec<Joints>)> = (0..64)
        .map(|_| {
            let from = configs[rng.random_range(0..configs.len())].clone();
            let to = from
                .iter()
                .map(|q| q + Joints::from_fn(|_, _| rng.random_range(-0.2..0.2)))
                .collect();
            (from, to)
        })
        .collect();
    let mut k = 0;
    c.bench_function("collision/segment_short_dual_arm", |b| {
        b.iter(|| {
            k = (k + 1) % segments.len();
            let (from, to) = &segments[k];
            black_box(world.check_motion(from, to, 0.0))
        })
    });
}

criterion_group!(benches, collision);
criterion_main!(benches);
