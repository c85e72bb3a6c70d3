//! Simulator benchmarks: one palm-camera frame (render, readback, D405 model, truth masks) and
//! one simulated second of both arms moving (physics, collision checks, harvest rules).

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use vader_core::trajectory::JointTrajectory;
use vader_drivers::sim::{CameraRig, Scene, SceneConfig, SimConfig, SimWorld};

fn world() -> SimWorld {
    let rig = vader_testkit::rig();
    let scene = Scene::generate(&SceneConfig::default(), 1).expect("the default scene generates");
    SimWorld::new(rig, scene, SimConfig::default()).expect("the world builds")
}

fn camera(c: &mut Criterion) {
    let world = world();
    let mut cameras = CameraRig::new(&world).expect("a graphics adapter (lavapipe without a GPU)");
    eprintln!("rendering on {}", cameras.adapter_name());
    let pose = world.camera_pose(0).expect("the gripper carries a camera");
    c.bench_function("camera frame 848x480: colour + depth + masks", |b| {
        b.iter(|| cameras.capture(&world, 0).expect("renders"))
    });
    c.bench_function("camera render + readback only", |b| {
        b.iter(|| cameras.render_from(&world, &pose, 1).expect("renders"))
    });
}

/// Both arms on slow joint-space moves longer than a second, started from home.
fn moving_world() -> SimWorld {
    let mut world = world();
    for arm in 0..2 {
        let start = world.joints()[arm];
        let mut goal = start;
        goal[0] += if arm == 0 { -0.5 } else { 0.5 };
        goal[3] -= 0.4;
        let trajectory = JointTrajectory::through_waypoints(&[start, goal], 0.6, 5.0)
            .expect("a valid trajectory");
        assert!(trajectory.duration() > 1.0);
        world.execute(arm, &trajectory).expect("accepted");
    }
    world
}

fn physics(c: &mut Criterion) {
    c.bench_function("simulated second, both arms moving", |b| {
        b.iter_batched(
            moving_world,
            |mut world| {
                world.advance(1.0);
                assert!(world.events().is_empty(), "a free motion");
                world
            },
            BatchSize::LargeInput,
        )
    });
}

criterion_group!(benches, camera, physics);
criterion_main!(benches);
