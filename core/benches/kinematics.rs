//! Kinematics benchmarks: FK of every link, the TCP alone, the Jacobian, and IK over targets
//! in the harvest workspace (criterion's estimate plus a printed median / p99 latency).

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Isometry3;
use vader_core::collision::CollisionWorld;
use vader_core::robot::{IkOptions, IkTarget, Joints};

fn kinematics(c: &mut Criterion) {
    let rig = common::rig();
    let arm = &rig.arms[0];
    let mut rng = common::rng(1);
    let configs: Vec<Joints> = (0..256)
        .map(|_| common::random_joints(arm, &mut rng))
        .collect();
    let mut poses = vec![Isometry3::identity(); arm.model.links().len()];
    let mut i = 0;
    c.bench_function("fk/all_links", |b| {
        b.iter(|| {
            i = (i + 1) % configs.len();
            arm.model
                .link_poses_into(black_box(&configs[i]), &mut poses);
            black_box(&poses);
        })
    });
    c.bench_function("fk/tcp", |b| {
        b.iter(|| {
            i = (i + 1) % configs.len();
            black_box(arm.model.tcp_pose(black_box(&configs[i])))
        })
    });
    c.bench_function("jacobian/tcp", |b| {
        b.iter(|| {
            i = (i + 1) % configs.len();
            black_box(arm.model.jacobian(black_box(&configs[i])))
        })
    });

    // IK: harvest-workspace targets for the arm on their side of the wall, seeded from home.
    let world = CollisionWorld::new(&rig);
    let targets: Vec<(usize, IkTarget)> = (0..1000)
        .map(|_| {
            let pose = common::harvest_pose(&rig, &mut rng);
            (
                common::arm_for(&rig, pose.translation.y),
                IkTarget::Pose(pose),
            )
        })
        .collect();
    let options = IkOptions::default();
    let solve = |k: usize| {
        let (index, target) = &targets[k];
        let arm = &rig.arms[*index];
        arm.solve_ik(target, &arm.home, &options, |_| true)
    };
    let solve_free = |k: usize| {
        let (index, target) = &targets[k];
        let arm = &rig.arms[*index];
        let mut q = rig.homes();
        arm.solve_ik(target, &arm.home, &options, |s| {
            q[*index] = *s;
            world.is_free(&q)
        })
    };
    print_latency("ik (pose, no collision check)", targets.len(), &solve);
    print_latency("ik (pose, collision-checked)", targets.len(), &solve_free);
    let mut k = 0;
    c.bench_function("ik/harvest_pose", |b| {
        b.iter(|| {
            k = (k + 1) % targets.len();
            black_box(solve(k)).ok()
        })
    });
    c.bench_function("ik/harvest_pose_collision_checked", |b| {
        b.iter(|| {
            k = (k + 1) % targets.len();
            black_box(solve_free(k)).ok()
        })
    });
}

/// Times each of `n` solves once and prints the median, p99 and success count.
fn print_latency<T, E>(name: &str, n: usize, solve: &dyn Fn(usize) -> Result<T, E>) {
    let mut times = Vec::with_capacity(n);
    let mut solved = 0;
    for k in 0..n {
        let started = Instant::now();
        solved += usize::from(black_box(solve(k)).is_ok());
        times.push(started.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{name}: median {:.1} us, p99 {:.1} us, max {:.1} us, solved {solved}/{n}",
        times[n / 2],
        times[n * 99 / 100],
        times[n - 1]
    );
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
