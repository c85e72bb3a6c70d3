//! Planning benchmarks: the gripper from home to pre-grasp with a ball in its straight-line way
//! (RRT* to the first solution, and the full 200 ms improvement budget), and the open case that
//! the straight-segment check answers. `vader plan-report` gives the figures over 100 peppers.

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::shape::SharedShape;
use vader_core::collision::CollisionWorld;
use vader_core::grasp::{GraspOptions, ToolRole, candidates, choose};
use vader_core::perception::pose::PepperEstimate;
use vader_core::planning::{ArmSpace, Budget, PlannerOptions, plan};

fn planning(c: &mut Criterion) {
    let rig = common::rig();
    let homes = rig.homes();
    let centre = Point3::new(0.95, 0.35, 0.3);
    let axis = Vector3::z_axis();
    let pepper = PepperEstimate::exact(centre, axis, None);
    let mut world = CollisionWorld::new(&rig);
    let options = GraspOptions::default();
    let all = candidates(&pepper, ToolRole::Gripper, &options).expect("candidates");
    let goal = choose(
        &rig,
        &world,
        0,
        &homes,
        &all,
        &options,
        &common::deterministic(),
    )
    .expect("a feasible pre-grasp")
    .pre_grasp;
    {
        let space = ArmSpace::new(&rig, &world, 0, &homes, 0.0).expect("the gripper");
        c.bench_function("planning/home_to_pre_grasp_open", |b| {
            b.iter(|| plan(&space, &homes[0], &goal, &PlannerOptions::default()).expect("a path"))
        });
    }
    let halfway = rig.arms[0].tcp_pose(&((homes[0] + goal) / 2.0));
    world.add_obstacle(
        "ball",
        SharedShape::ball(0.04),
        Isometry3::from_parts(halfway.translation, UnitQuaternion::identity()),
    );
    let space = ArmSpace::new(&rig, &world, 0, &homes, 0.0).expect("the gripper");
    let first = PlannerOptions {
        budget: Budget {
            iterations: 5000,
            time: None,
            give_up: None,
            first_solution: true,
        },
        ..PlannerOptions::default()
    };
    c.bench_function(
        "planning/home_to_pre_grasp_obstructed_first_solution",
        |b| b.iter(|| plan(&space, &homes[0], &goal, &first).expect("a path")),
    );
}

criterion_group!(benches, planning);
criterion_main!(benches);
