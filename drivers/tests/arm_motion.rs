//! Simulated arm motion: trajectories and servo streams obey the joint limits in simulated time,
//! state comes at 100 Hz or more, and motion into a collision is stopped and reported.

mod common;

use common::*;
use vader_core::hal::{Arm, ArmFault, ArmMotion, CommandRefusal, HalError};
use vader_core::robot::{Joints, joints_from_degrees};
use vader_core::trajectory::{JointTrajectory, Knot, TrajectoryError};
use vader_drivers::sim::{SimArmDevice, SimWorld, WorldEvent};

/// Steps the world one physics step at a time for `seconds`, recording (time, positions,
/// velocities) of arm `arm` after each.
fn record(world: &mut SimWorld, arm: usize, seconds: f64) -> Vec<(f64, Joints, Joints)> {
    let mut samples = Vec::new();
    let end = world.time() + seconds;
    while world.time() < end {
        world.step();
        let s = world.arm_state(arm);
        samples.push((s.stamp, s.positions, s.velocities));
    }
    samples
}

/// Largest speed and largest finite-difference acceleration in a recording.
fn peaks(samples: &[(f64, Joints, Joints)]) -> (f64, f64) {
    let speed = samples.iter().map(|s| s.2.amax()).fold(0.0, f64::max);
    let accel = samples
        .windows(2)
        .map(|w| ((w[1].2 - w[0].2) / (w[1].0 - w[0].0)).amax())
        .fold(0.0, f64::max);
    (speed, accel)
}

fn empty_world() -> SimWorld {
    world(bare_scene(&[], bell()))
}

/// A reachable configuration well away from home, joint 1 swung towards the row.
fn elsewhere(world: &SimWorld, arm: usize) -> Joints {
    let mut q = world.rig().arms[arm].home;
    q[0] += if arm == 0 { -0.6 } else { 0.6 };
    q[3] -= 0.4;
    q
}

#[test]
fn a_trajectory_is_followed_within_the_limits_and_ends_on_its_goal() {
    let mut world = empty_world();
    let motion = world.rig().config.motion;
    let goal = elsewhere(&world, 0);
    let trajectory = fastest_trajectory(&world, 0, &goal);
    world.execute(0, &trajectory).unwrap();
    assert_eq!(world.arm_state(0).motion, ArmMotion::Executing);
    let samples = record(&mut world, 0, trajectory.duration() + 0.1);
    let (speed, accel) = peaks(&samples);
    assert!(
        speed <= motion.max_joint_velocity + 1e-9,
        "peak speed {speed}"
    );
    assert!(
        accel <= motion.max_joint_acceleration * 1.01,
        "peak acceleration {accel}"
    );
    assert!(
        speed > 0.9 * motion.max_joint_velocity || accel > 0.9 * motion.max_joint_acceleration,
        "the timing uses the limits"
    );
    assert!((world.joints()[0] - goal).amax() < 1e-12);
    assert_eq!(world.arm_state(0).motion, ArmMotion::Ready);
    // State is reported at every 4 ms physics step: 250 Hz.
    let period = samples[1].0 - samples[0].0;
    assert!(period <= 0.01, "state period {period}");
}

#[test]
fn a_trajectory_that_breaks_a_limit_is_refused_and_nothing_moves() {
    let mut world = empty_world();
    let start = world.joints()[0];
    let goal = elsewhere(&world, 0);
    let too_fast = JointTrajectory::new(vec![
        Knot {
            time: 0.0,
            positions: start,
            velocities: Joints::zeros(),
        },
        Knot {
            time: 0.1,
            positions: goal,
            velocities: Joints::zeros(),
        },
    ])
    .unwrap();
    let err = world.execute(0, &too_fast).unwrap_err();
    assert!(
        matches!(
            err,
            HalError::Trajectory {
                error: TrajectoryError::Velocity { .. },
                ..
            }
        ),
        "{err}"
    );

    let mut outside = goal;
    outside[1] = 2.5; // joint 2 stops at 2.0944
    let out_of_range = JointTrajectory::through_waypoints(&[start, outside], 2.0, 20.0).unwrap();
    let err = world.execute(0, &out_of_range).unwrap_err();
    assert!(
        matches!(
            err,
            HalError::Trajectory {
                error: TrajectoryError::Position { joint: 1, .. },
                ..
            }
        ),
        "{err}"
    );

    let elsewhere_start = JointTrajectory::through_waypoints(&[goal, start], 2.0, 20.0).unwrap();
    let err = world.execute(0, &elsewhere_start).unwrap_err();
    assert!(
        matches!(
            err,
            HalError::Refused {
                reason: CommandRefusal::StartsAway { gap, .. },
                ..
            } if gap > 0.1
        ),
        "{err}"
    );

    world.advance(1.0);
    assert_eq!(world.joints()[0], start);
    assert_eq!(world.arm_state(0).motion, ArmMotion::Ready);
}

#[test]
fn servo_targets_are_tracked_under_the_limits_without_overshoot() {
    let mut world = empty_world();
    let motion = world.rig().config.motion;
    let start = world.joints()[1];
    let target = elsewhere(&world, 1);
    world.servo(1, &target).unwrap();
    let samples = record(&mut world, 1, 2.0);
    let (speed, accel) = peaks(&samples);
    assert!(
        speed <= motion.max_joint_velocity + 1e-9,
        "peak speed {speed}"
    );
    assert!(
        accel <= motion.max_joint_acceleration * 1.01,
        "peak acceleration {accel}"
    );
    assert!((world.joints()[1] - target).amax() < 1e-9, "arrived");
    for j in 0..7 {
        let (lo, hi) = (start[j].min(target[j]), start[j].max(target[j]));
        let worst = samples
            .iter()
            .map(|s| (lo - s.1[j]).max(s.1[j] - hi))
            .fold(f64::MIN, f64::max);
        assert!(worst <= 1e-9, "joint {} overshot by {worst}", j + 1);
    }
    assert_eq!(world.arm_state(1).motion, ArmMotion::Servoing);
}

#[test]
fn a_servo_stream_at_100_hz_follows_a_moving_target() {
    let mut world = empty_world();
    let start = world.joints()[0];
    for tick in 1..=100 {
        let mut target = start;
        target[0] += 0.004 * tick as f64; // 0.4 rad/s
        world.servo(0, &target).unwrap();
        world.advance(0.01);
    }
    let lag = start[0] + 0.4 - world.joints()[0][0];
    assert!(
        lag.abs() < 0.01,
        "the arm keeps up with a 0.4 rad/s stream (lag {lag})"
    );
}

#[test]
fn out_of_range_or_non_finite_servo_targets_are_refused() {
    let mut world = empty_world();
    let mut bad = world.joints()[0];
    bad[3] = 4.5; // joint 4 stops at 3.927
    assert!(matches!(
        world.servo(0, &bad),
        Err(HalError::Refused {
            reason: CommandRefusal::TargetOutOfLimits { joint: 4, value },
            ..
        }) if value == 4.5
    ));
    bad[3] = f64::NAN;
    assert!(world.servo(0, &bad).is_err());
    assert_eq!(world.arm_state(0).motion, ArmMotion::Ready);
}

#[test]
fn stop_brakes_at_the_acceleration_limit() {
    let mut world = empty_world();
    let motion = world.rig().config.motion;
    let goal = elsewhere(&world, 0);
    let trajectory = fastest_trajectory(&world, 0, &goal);
    world.execute(0, &trajectory).unwrap();
    world.advance(trajectory.duration() / 2.0);
    let moving = world.arm_state(0).velocities.amax();
    assert!(moving > 0.5);
    world.stop(0);
    let samples = record(&mut world, 0, 0.5);
    let (_, accel) = peaks(&samples);
    assert!(
        accel <= motion.max_joint_acceleration * 1.01,
        "braking at {accel}"
    );
    let stopped_after = samples
        .iter()
        .find(|s| s.2.amax() == 0.0)
        .expect("it stops")
        .0
        - samples[0].0;
    assert!(stopped_after <= moving / motion.max_joint_acceleration + 0.01);
    assert_eq!(world.arm_state(0).motion, ArmMotion::Ready);
}

#[test]
fn moving_into_the_ground_stops_the_arm_with_a_collision_fault() {
    let mut world = empty_world();
    let start = world.joints()[0];
    // Joint 2 folds the arm down into the ground.
    let into_ground = joints_from_degrees([58.3, 40.0, -0.6, 54.0, 25.3, 40.6, 94.4]);
    let trajectory = JointTrajectory::through_waypoints(&[start, into_ground], 1.0, 10.0).unwrap();
    world.execute(0, &trajectory).unwrap();
    world.advance(trajectory.duration() + 0.5);

    let state = world.arm_state(0);
    assert_eq!(state.motion, ArmMotion::Stopped);
    let Some(ArmFault::Collision { with, .. }) = &state.fault else {
        panic!("{:?}", state.fault)
    };
    assert!(
        world
            .events()
            .iter()
            .any(|(_, e)| matches!(e, WorldEvent::Collision { arm: 0, .. }))
    );
    assert!(!with.is_empty());
    // Stopped where it was last free, short of the goal, and clear of everything.
    assert!((state.positions - into_ground).amax() > 0.1);
    assert!(vader_core::collision::CollisionWorld::new(world.rig()).is_free(&world.joints()));

    // Faulted: commands are refused until the fault is cleared, then the arm backs out.
    let back = JointTrajectory::through_waypoints(&[state.positions, start], 1.0, 10.0).unwrap();
    assert!(matches!(
        world.execute(0, &back),
        Err(HalError::Faulted { .. })
    ));
    world.clear_fault(0);
    world.execute(0, &back).unwrap();
    world.advance(back.duration() + 0.1);
    assert!((world.joints()[0] - start).amax() < 1e-12);
}

#[test]
fn the_arm_device_speaks_the_hal_trait() {
    let world = std::sync::Arc::new(std::sync::Mutex::new(empty_world()));
    let mut arm = SimArmDevice::new(world.clone(), 1);
    assert_eq!(arm.name(), "cutter");
    let before = arm.state().unwrap();
    let target = elsewhere(&world.lock().unwrap(), 1);
    arm.servo(&target).unwrap();
    world.lock().unwrap().advance(0.5);
    let after = arm.state().unwrap();
    assert!(after.stamp > before.stamp);
    assert!((after.positions - before.positions).amax() > 0.1);
    arm.stop().unwrap();
    world.lock().unwrap().advance(0.5);
    assert_eq!(arm.state().unwrap().motion, ArmMotion::Ready);
}

#[test]
fn an_observer_sees_the_world_at_a_steady_rate_of_simulated_time() {
    let mut world = empty_world();
    let goal = elsewhere(&world, 0);
    let trajectory = fastest_trajectory(&world, 0, &goal);
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let into = seen.clone();
    world.observe(0.05, move |w| {
        into.lock()
            .unwrap()
            .push((w.time(), w.arm_state(0).positions))
    });
    world.execute(0, &trajectory).unwrap();
    world.advance(trajectory.duration() + 0.2);
    let seen = seen.lock().unwrap();
    let expected = ((trajectory.duration() + 0.2) / 0.05).floor() as usize;
    assert!(
        seen.len().abs_diff(expected) <= 1,
        "{} of {expected}",
        seen.len()
    );
    let step = world.config().physics_step;
    for pair in seen.windows(2) {
        assert!(
            ((pair[1].0 - pair[0].0) - 0.05).abs() <= step + 1e-9,
            "{pair:?}"
        );
    }
    // In between, the arm is seen on its way, not only at the ends.
    let on_the_way = seen
        .iter()
        .filter(|(_, q)| (q - trajectory.start()).amax() > 0.01 && (q - goal).amax() > 0.01)
        .count();
    assert!(on_the_way >= 3, "{on_the_way} samples on the way");
    assert!((seen.last().unwrap().1 - goal).amax() < 1e-9);
}
