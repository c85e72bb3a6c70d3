//! The simulated platform: it drives along the row at its speed, the plant row (fruit, peduncles,
//! stems, what the harvest rules and the collision checks see, what the cameras render) moves the
//! other way, and a drive that would be unsafe is refused with nothing moved.

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use vader_core::hal::{ArmFault, CommandRefusal, HalError, ToolKind};
use vader_core::scene::Stem;
use vader_drivers::sim::{CameraRig, PepperState, SimConfigError, SimError, SimWorld, WorldEvent};

const FRUIT: [f64; 3] = [0.9, 0.26, 0.45];

/// The fruit, and a stem 10 cm along the row (+y) from it, clear of the gripper's way in.
fn row_world() -> SimWorld {
    let mut scene = bare_scene(&[FRUIT], bell());
    scene.stems.push(Stem {
        base: [FRUIT[0], FRUIT[1] + 0.1, 0.1],
        height: 0.8,
        radius: 0.01,
    });
    world(scene)
}

fn drive(world: &mut SimWorld, to: f64) {
    world.drive_to(to).unwrap();
    let speed = world.config().platform.speed;
    world.advance((to - world.platform_state().position).abs() / speed + 0.05);
    let state = world.platform_state();
    assert!(!state.moving && (state.position - to).abs() < 1e-12);
}

#[test]
fn the_row_moves_the_other_way_at_the_platform_speed() {
    let mut world = row_world();
    let speed = world.config().platform.speed;
    world.drive_to(0.1).unwrap();
    world.advance(0.25);
    let state = world.platform_state();
    assert!(state.moving);
    assert!(
        (state.position - state.stamp * speed).abs() < 1e-9,
        "{state:?}"
    );
    assert_eq!(state.target, 0.1);
    world.advance(1.0);
    let state = world.platform_state();
    assert!(!state.moving && state.position == 0.1, "{state:?}");

    let moved = |p: [f64; 3]| Point3::new(p[0], p[1] - 0.1, p[2]);
    let fruit = world.pepper_pose(0).translation.vector;
    assert!((Point3::from(fruit) - moved(FRUIT)).norm() < 1e-9);
    let stem = world.scene().stems[0].base;
    assert!((Point3::from(stem) - moved([FRUIT[0], FRUIT[1] + 0.1, 0.1])).norm() < 1e-9);
    let top = world.peduncle(0)[7];
    assert!((top.y - (FRUIT[1] - 0.1)).abs() < 1e-9);
}

#[test]
fn the_gripper_holds_the_fruit_where_the_drive_brought_it() {
    let mut world = row_world();
    drive(&mut world, 0.05);
    let g = world.tool_arm(ToolKind::Gripper);
    let there = Point3::new(FRUIT[0], FRUIT[1] - 0.05, FRUIT[2]);
    let pose = level_tool_pose(there, Vector3::new(1.0, 0.3, 0.0), false);
    approach_to(&mut world, g, &pose, 0.12);
    actuate(&mut world, g, 20.0);
    assert!(
        matches!(world.pepper_states()[0], PepperState::HeldAttached { .. }),
        "{:?}",
        world.events()
    );
}

/// The gripper's tool centre point goes to where the stem stands after a 10 cm drive.
fn into_the_stem_after(drive_by: f64) -> Vec<WorldEvent> {
    let mut world = row_world();
    if drive_by != 0.0 {
        drive(&mut world, drive_by);
    }
    let g = world.tool_arm(ToolKind::Gripper);
    let stem = Point3::new(FRUIT[0], FRUIT[1], 0.6);
    let goal = solve(&world, g, &level_tool_pose(stem, Vector3::x(), false));
    let trajectory = fastest_trajectory(&world, g, &goal);
    world.execute(g, &trajectory).unwrap();
    world.advance(trajectory.duration() + 0.1);
    world
        .events()
        .iter()
        .map(|(_, e)| e.clone())
        .filter(|e| matches!(e, WorldEvent::Collision { .. }))
        .collect()
}

#[test]
fn the_plant_an_arm_can_hit_moves_with_the_row() {
    assert_eq!(
        into_the_stem_after(0.0),
        Vec::new(),
        "the stem is 10 cm away"
    );
    let hits = into_the_stem_after(0.1);
    assert!(
        hits.iter().any(|e| matches!(e,
            WorldEvent::Collision { fault: ArmFault::Collision { with, .. }, .. } if with == "stem 0")),
        "{hits:?}"
    );
}

#[test]
fn an_unsafe_drive_is_refused_and_nothing_moves() {
    let mut world = row_world();
    let travel = world.config().platform.travel;
    for bad in [travel + 0.01, -travel - 0.01, f64::NAN] {
        let refused = world.drive_to(bad);
        assert!(
            matches!(
                &refused,
                Err(HalError::Refused {
                    reason: CommandRefusal::BeyondTravel { .. },
                    ..
                })
            ),
            "{refused:?}"
        );
    }
    // An arm on its way.
    let g = world.tool_arm(ToolKind::Gripper);
    let pose = level_tool_pose(Point3::from(FRUIT), Vector3::x(), false);
    let goal = solve(&world, g, &pose);
    let trajectory = fastest_trajectory(&world, g, &goal);
    world.execute(g, &trajectory).unwrap();
    world.advance(0.2);
    let refused = world.drive_to(0.1);
    assert!(
        matches!(&refused, Err(HalError::Refused { reason: CommandRefusal::ArmMoving(arm), .. }) if arm == "gripper"),
        "{refused:?}"
    );
    world.advance(trajectory.duration());
    // A fruit held but still on the plant.
    let mut world = row_world();
    let pose = level_tool_pose(Point3::from(FRUIT), Vector3::new(1.0, 0.3, 0.0), false);
    approach_to(&mut world, g, &pose, 0.12);
    actuate(&mut world, g, 20.0);
    let refused = world.drive_to(0.1);
    assert!(
        matches!(
            &refused,
            Err(HalError::Refused {
                reason: CommandRefusal::HoldingAttachedFruit,
                ..
            })
        ),
        "{refused:?}"
    );
    world.advance(1.0);
    assert_eq!(world.platform_state().position, 0.0);
    assert!((world.pepper_pose(0).translation.y - FRUIT[1]).abs() < 0.03);
}

#[test]
fn a_stop_brakes_the_platform_where_it_is() {
    let mut world = row_world();
    world.drive_to(-0.2).unwrap();
    world.advance(0.5);
    world.stop_platform();
    let stopped = world.platform_state();
    world.advance(1.0);
    assert_eq!(world.platform_state().position, stopped.position);
    assert!(!world.platform_state().moving);
    assert!(stopped.position < -0.05 && stopped.position > -0.2);
}

/// The platform-frame centroid of the fruit's pixels in the gripper camera's frame at home.
fn fruit_seen(cameras: &mut CameraRig, world: &SimWorld) -> Point3<f64> {
    let g = world.tool_arm(ToolKind::Gripper);
    let f = cameras.capture(world, g).unwrap();
    let truth = f.truth.as_ref().unwrap();
    let width = f.intrinsics.width as usize;
    let points: Vec<Point3<f64>> = truth
        .instance
        .iter()
        .enumerate()
        .filter(|(i, instance)| **instance == 1 && truth.depth[*i] > 0.0)
        .map(|(i, _)| {
            let (u, v) = ((i % width) as f64, (i / width) as f64);
            f.camera_pose * f.intrinsics.back_project(u, v, truth.depth[i] as f64)
        })
        .collect();
    assert!(points.len() > 100, "the fruit is in view");
    Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64)
}

#[test]
fn the_cameras_see_the_row_where_the_drive_left_it() {
    let mut world = row_world();
    let mut cameras = CameraRig::new(&world).unwrap();
    let before = fruit_seen(&mut cameras, &world);
    drive(&mut world, 0.04);
    let after = fruit_seen(&mut cameras, &world);
    let shift = after - before;
    assert!(
        (shift - Vector3::new(0.0, -0.04, 0.0)).norm() < 0.005,
        "{shift:?}"
    );
}

#[test]
fn unusable_platform_settings_are_refused_when_the_world_is_built() {
    use vader_drivers::sim::{PlatformConfig, SimConfig};
    for (speed, travel) in [
        (0.0, 1.0),
        (-0.1, 1.0),
        (f64::NAN, 1.0),
        (0.2, -1.0),
        (0.2, f64::INFINITY),
    ] {
        let config = SimConfig {
            platform: PlatformConfig { speed, travel },
            ..SimConfig::default()
        };
        let built = SimWorld::new(rig(), bare_scene(&[FRUIT], bell()), config);
        let error = built.err();
        assert!(
            matches!(error, Some(SimError::Config(SimConfigError::Platform))),
            "{speed} {travel}: {error:?}"
        );
    }
}
