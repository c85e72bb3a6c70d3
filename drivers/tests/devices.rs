//! The simulator through the hal traits: tools take their actuation time, the clock advances the
//! world, and the camera device captures from the arm's pose at capture time.

mod common;

use std::sync::{Arc, Mutex};

use common::*;
use vader_core::hal::{Arm, ArmMotion, Clock, RgbdCamera, Tool, ToolKind};
use vader_drivers::sim::{
    CameraRig, Pacing, SimArmDevice, SimCameraDevice, SimClock, SimToolDevice,
};

fn shared() -> vader_drivers::sim::SharedWorld {
    Arc::new(Mutex::new(world(bare_scene(&[[0.9, 0.25, 0.45]], bell()))))
}

#[test]
fn tools_move_at_their_actuation_speed() {
    let world = shared();
    let clock = SimClock::new(world.clone(), Pacing::Unpaced);
    let mut gripper = SimToolDevice::new(world.clone(), ToolKind::Gripper);
    let mut cutter = SimToolDevice::new(world.clone(), ToolKind::Cutter);
    assert_eq!(gripper.kind(), ToolKind::Gripper);
    assert_eq!(gripper.state().unwrap().open_percent, 100.0);
    gripper.command(0.0).unwrap();
    cutter.command(0.0).unwrap();
    clock.sleep(0.2);
    // Full strokes: gripper 1.0 s, cutter 0.4 s.
    assert!((gripper.state().unwrap().open_percent - 80.0).abs() < 1.0);
    assert!((cutter.state().unwrap().open_percent - 50.0).abs() < 1.0);
    clock.sleep(0.3);
    assert!(cutter.state().unwrap().settled());
    assert!(!gripper.state().unwrap().settled());
    clock.sleep(0.6);
    let state = gripper.state().unwrap();
    assert!(state.settled() && state.open_percent == 0.0);
    assert!(
        gripper.command(120.0).is_err(),
        "openings beyond 100 % are refused"
    );
    assert_eq!(
        gripper.state().unwrap().target_percent,
        0.0,
        "and change nothing"
    );
}

#[test]
fn sleeping_on_the_clock_runs_the_world() {
    let world = shared();
    let clock = SimClock::new(world.clone(), Pacing::Unpaced);
    let mut arm = SimArmDevice::new(world.clone(), 0);
    let mut target = arm.state().unwrap().positions;
    target[0] -= 0.5;
    arm.servo(&target).unwrap();
    assert_eq!(clock.now(), 0.0);
    clock.sleep(1.5);
    assert!((clock.now() - 1.5).abs() < 0.005);
    let state = arm.state().unwrap();
    assert!(
        (state.positions - target).amax() < 1e-9,
        "1.5 simulated seconds were enough to get there"
    );
    assert_eq!(state.motion, ArmMotion::Servoing);

    // A paced clock ends up at the same simulated time (pacing only adds wall time).
    let paced = SimClock::new(world.clone(), Pacing::RealTime(20.0));
    paced.sleep(0.2);
    assert!((paced.now() - 1.7).abs() < 0.005);
}

#[test]
fn the_camera_device_captures_from_where_the_arm_is_now() {
    let world = shared();
    let cameras = Arc::new(Mutex::new(CameraRig::new(&world.lock().unwrap()).unwrap()));
    let mut camera = SimCameraDevice::new(world.clone(), cameras, 1);
    assert_eq!(camera.name(), "cutter camera");
    assert_eq!(camera.intrinsics().width, 848);
    let before = camera.capture().unwrap();
    let mut arm = SimArmDevice::new(world.clone(), 1);
    let mut target = arm.state().unwrap().positions;
    target[6] += 0.8;
    arm.servo(&target).unwrap();
    world.lock().unwrap().advance(1.0);
    let after = camera.capture().unwrap();
    assert!(after.stamp > before.stamp);
    assert_eq!(
        after.camera_pose,
        world.lock().unwrap().camera_pose(1).unwrap()
    );
    let turned = (before.camera_pose.rotation.inverse() * after.camera_pose.rotation).angle();
    assert!(
        (turned - 0.8).abs() < 1e-6,
        "the camera rolled with joint 7 ({turned} rad)"
    );
    assert_ne!(before.colour, after.colour);
}

#[test]
fn a_paced_sleep_to_a_time_between_physics_steps_ends_at_the_nearest_step() {
    // Physics steps are 4 ms and never split: 70 ms cannot be hit exactly.
    let world = shared();
    let (done, finished) = std::sync::mpsc::channel();
    let clock_world = world.clone();
    std::thread::spawn(move || {
        let paced = SimClock::new(clock_world, Pacing::RealTime(50.0));
        let reached: Vec<f64> = [0.01, 0.03, 0.07, 0.0999]
            .iter()
            .map(|&t| {
                paced.sleep_until(t);
                paced.now()
            })
            .collect();
        let _ = done.send(reached);
    });
    let reached = finished
        .recv_timeout(std::time::Duration::from_secs(20))
        .expect("every paced sleep returned");
    for (t, now) in [0.01, 0.03, 0.07, 0.0999].iter().zip(reached) {
        assert!(
            (now - t).abs() <= 0.002 + 1e-9,
            "asked {t} s, reached {now} s"
        );
    }
}
