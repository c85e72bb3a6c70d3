//! The hardware-in-the-loop rig: a simulated robot behind its real protocols, and VADER's real
//! drivers on the devices file it writes. A move, a tool stroke and a camera frame through the
//! real drivers show in (and come from) the rig's one world.

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::*;
use vader_core::hal::{Arm, RgbdCamera, Tool, ToolKind};
use vader_drivers::device_config::DevicesConfig;
use vader_drivers::rigging::Rigging;
use vader_drivers::sim::SharedWorld;
use vader_drivers::sim::hil::HilRig;
use vader_testkit::wait::until as wait_until;

#[test]
fn the_real_drivers_drive_the_rigs_world_through_its_protocols() {
    let rig = rig();
    let hil = HilRig::start(world(bare_scene(&[], bell())), "127.0.0.1".parse().unwrap())
        .expect("the rig serves");
    let dir = vader_testkit::scratch("hil-rig");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("devices.toml");
    std::fs::write(&file, hil.devices_toml()).unwrap();
    let config = DevicesConfig::load(&file, &rig).expect("the written file loads");
    assert_eq!(
        (config.arms.len(), config.cameras.len(), config.tools.len()),
        (2, 2, 2)
    );

    // The console's side: the real drivers only, and no simulator at all.
    let real = config
        .all_real(&rig)
        .expect("the rig's file names every device");
    let rigging = Rigging::real(&real, &rig, Duration::from_secs(5));
    assert!(rigging.simulator().is_none());
    let devices = rigging.harvest_devices();
    assert!(
        devices.platform.is_none(),
        "an all-real rig has no platform driver"
    );
    // The wall's clock, from when the rigging opened.
    let now = devices.clock.now();
    assert!((0.0..10.0).contains(&now), "{now}");
    let reports: Vec<String> = rigging
        .reports()
        .iter()
        .map(|r| format!("{}: {}: {:?}", r.device, r.driver, r.state))
        .collect();
    assert!(
        rigging.reports().iter().all(|r| r.state.is_ok()) && reports.len() == 6,
        "{reports:?}"
    );

    // An arm move through the xArm client: the rig's world follows its controller.
    let hil_world = hil.world();
    let mut arm = rigging.arm(0);
    wait_until(
        "the controller's first report",
        Duration::from_secs(5),
        || arm.state().is_ok(),
    );
    let start = arm.state().unwrap().positions;
    let mut goal = start;
    goal[0] += 0.15;
    let trajectory = {
        let w = hil_world.lock().unwrap();
        fastest_trajectory(&w, 0, &goal)
    };
    arm.execute(&trajectory).unwrap();
    wait_until(
        "the rig's world arm at the goal",
        Duration::from_secs(10),
        || (hil_world.lock().unwrap().joints()[0][0] - goal[0]).abs() < 1e-3,
    );
    assert!((arm.state().unwrap().positions - start).amax() > 0.1);

    // The gripper closed through the Dynamixel tool driver: the rig's world gripper closes.
    let gripper_arm = hil_world.lock().unwrap().tool_arm(ToolKind::Gripper);
    let mut gripper = rigging.tool(ToolKind::Gripper);
    gripper.command(0.0).unwrap();
    wait_until("the rig's gripper closed", Duration::from_secs(5), || {
        hil_world
            .lock()
            .unwrap()
            .tool_state(gripper_arm)
            .open_percent
            < 1.0
    });

    // A palm camera frame over the frame stream: rendered by the rig, placed by the arm.
    let mut camera = rigging.camera(0).expect("the streamed camera");
    let frame = camera.capture().unwrap();
    let colours: std::collections::HashSet<&[u8]> = frame.colour.chunks(3).collect();
    assert!(
        colours.len() > 50,
        "{} colours: a blank frame",
        colours.len()
    );
    assert!(frame.depth.iter().any(|&d| d > 0), "no depth at all");
    let placed = rig.arms[0]
        .camera_pose(&arm.state().unwrap().positions)
        .unwrap();
    assert!((frame.camera_pose.translation.vector - placed.translation.vector).norm() < 1e-9);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A rig on one pepper and the real drivers (nothing simulated) on the devices file it writes.
fn rig_on(fruit: [f64; 3]) -> (HilRig, Rigging, SharedWorld, std::path::PathBuf) {
    let rig = rig();
    let hil = HilRig::start(
        world(bare_scene(&[fruit], bell())),
        "127.0.0.1".parse().unwrap(),
    )
    .expect("the rig serves");
    let dir = vader_testkit::scratch(&format!("hil-{}", fruit[1]));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("devices.toml");
    std::fs::write(&file, hil.devices_toml()).unwrap();
    let config = DevicesConfig::load(&file, &rig).unwrap();
    let real = config.all_real(&rig).unwrap();
    let rigging = Rigging::real(&real, &rig, Duration::from_secs(5));
    let hil_world = hil.world();
    // Each xArm client has its first report before anything is asked of it.
    for i in 0..2 {
        let mut arm = rigging.arm(i);
        wait_until(
            "the controller's first report",
            Duration::from_secs(5),
            || arm.state().is_ok(),
        );
    }
    (hil, rigging, hil_world, dir)
}

/// Moves arm `i` to `goal` through its real driver and waits until the rig's world has it there.
fn drive(rigging: &Rigging, world: &SharedWorld, i: usize, goal: &vader_core::robot::Joints) {
    let mut arm = rigging.arm(i);
    wait_until("the controller's report", Duration::from_secs(5), || {
        arm.state().is_ok()
    });
    let trajectory = fastest_trajectory(&world.lock().unwrap(), i, goal);
    arm.execute(&trajectory).unwrap();
    wait_until(
        "the arm there in the rig's world",
        Duration::from_secs(20),
        || (world.lock().unwrap().joints()[i] - goal).amax() < 1e-3,
    );
}

#[test]
fn a_fruit_gripped_through_the_real_drivers_stalls_the_servo_which_reads_holding() {
    const FRUIT: [f64; 3] = [0.9, 0.26, 0.45];
    let (_hil, rigging, hil_world, dir) = rig_on(FRUIT);
    let g = hil_world.lock().unwrap().tool_arm(ToolKind::Gripper);
    // The harvest's approach: a pre-pose 12 cm back along the tool axis, then straight in.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let target = level_tool_pose(
        nalgebra::Point3::from(FRUIT),
        nalgebra::Vector3::new(s, s, 0.0),
        false,
    );
    let back = target * nalgebra::Translation3::new(0.0, 0.0, -0.12);
    let pre = solve(&hil_world.lock().unwrap(), g, &back);
    drive(&rigging, &hil_world, g, &pre);
    let at = solve(&hil_world.lock().unwrap(), g, &target);
    drive(&rigging, &hil_world, g, &at);
    let mut gripper = rigging.tool(ToolKind::Gripper);
    gripper.command(0.0).unwrap();
    wait_until(
        "the rig's world holding the fruit",
        Duration::from_secs(5),
        || hil_world.lock().unwrap().holds_pepper(),
    );
    wait_until(
        "the tool driver reading it held",
        Duration::from_secs(5),
        || gripper.state().is_ok_and(|s| s.holding),
    );
    // Stalled on the fruit, not closed through it.
    let opening = hil_world.lock().unwrap().tool_state(g).open_percent;
    assert!(
        opening > 1.0,
        "closed through the fruit: {opening:.1} % open"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_collision_in_the_rigs_world_is_the_controllers_error_on_the_real_driver() {
    let (hil, rigging, hil_world, dir) = rig_on([0.9, 0.26, 0.45]);
    let mut arm = rigging.arm(0);
    wait_until("the controller's report", Duration::from_secs(5), || {
        arm.state().is_ok()
    });
    // The shoulder swung down through the platform.
    let mut down = arm.state().unwrap().positions;
    down[1] = 2.0;
    down[3] = 0.2;
    let trajectory = fastest_trajectory(&hil_world.lock().unwrap(), 0, &down);
    arm.execute(&trajectory).unwrap();
    wait_until(
        "the controller's collision error",
        Duration::from_secs(20),
        || hil.controller(0).controller().error() != 0,
    );
    assert_eq!(hil.controller(0).controller().error(), 31);
    wait_until("the driver's fault", Duration::from_secs(5), || {
        arm.state().is_ok_and(|s| s.fault.is_some())
    });
    let fault = arm.state().unwrap().fault.unwrap();
    assert_eq!(fault, vader_core::hal::ArmFault::Controller { code: 31 });
    assert!(fault.is_contact());
    // The arm rebounded to where the world last found it free: once the error is cleaned it
    // moves away without touching again.
    arm.clear_fault().unwrap();
    wait_until("the fault cleaned", Duration::from_secs(5), || {
        arm.state().is_ok_and(|s| s.fault.is_none())
    });
    let stopped = arm.state().unwrap().positions;
    let free = hil_world.lock().unwrap().joints()[0];
    assert!(
        (stopped - free).amax() < 1e-3,
        "{stopped} vs the world's {free}"
    );
    let mut up = stopped;
    up[1] -= 0.3;
    drive(&rigging, &hil_world, 0, &up);
    assert_eq!(hil.controller(0).controller().error(), 0);
    assert!(arm.state().unwrap().fault.is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A harvester on `rigging`'s real drivers, told where the fruit is from the rig's world with
/// the campaign's noise, commanded through `commands`, telling `publish` what happens.
fn harvester_on(
    rigging: &Rigging,
    hil_world: &SharedWorld,
    commands: std::sync::mpsc::Receiver<vader_core::harvest::Command>,
    publish: Box<dyn FnMut(&vader_core::harvest::Event) + Send>,
) -> vader_core::harvest::Harvester {
    use vader_core::harvest::{Gates, HarvestOptions, Harvester};
    use vader_drivers::sim::campaign::{NoiseModel, NoisyPerceiver};
    Harvester::new(
        rig(),
        rigging.harvest_devices(),
        Box::new(NoisyPerceiver::new(
            hil_world.clone(),
            NoiseModel::default(),
            3,
        )),
        HarvestOptions {
            gates: Gates::None,
            ..HarvestOptions::default()
        },
        commands,
        publish,
    )
    .unwrap()
}

#[test]
fn the_harvester_on_the_real_drivers_harvests_a_pepper_in_the_rigs_world() {
    use std::sync::mpsc::channel;
    use vader_core::harvest::Event;
    use vader_drivers::sim::PepperState;

    const FRUIT: [f64; 3] = [0.9, 0.26, 0.45];
    let (_hil, rigging, hil_world, dir) = rig_on(FRUIT);
    let (_commands, receiver) = channel();
    let events = Arc::new(Mutex::new(Vec::new()));
    let log = events.clone();
    let harvester = harvester_on(
        &rigging,
        &hil_world,
        receiver,
        Box::new(move |e: &Event| log.lock().unwrap().push(e.clone())),
    );
    let summary = harvester.run();
    let states = hil_world.lock().unwrap().pepper_states().to_vec();
    let cycles: Vec<String> = events
        .lock()
        .unwrap()
        .iter()
        .filter_map(|e| match e {
            Event::Cycle(c) => Some(format!("{:?}", c.outcome)),
            _ => None,
        })
        .collect();
    assert!(
        matches!(states[0], PepperState::Harvested { .. }),
        "{states:?}; cycles {cycles:?}; {}",
        summary.reason
    );
    // On the wall's clock a cycle's phases hold its compute already: counted once, the
    // phases add up to the cycle's span.
    let cycle = summary.cycles.last().unwrap();
    let span = cycle.span.1 - cycle.span.0;
    assert!(cycle.times.perception_planning > 0.0);
    assert!(
        (cycle.times.total() - span).abs() < 1e-6,
        "{:?} add up to {} s, the cycle took {span} s",
        cycle.times,
        cycle.times.total()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_link_dropped_mid_approach_latches_reconnects_on_reset_and_the_pepper_is_retried() {
    use std::sync::mpsc::channel;
    use vader_core::harvest::{Command, Event, Phase};
    use vader_drivers::sim::PepperState;

    const FRUIT: [f64; 3] = [0.9, 0.26, 0.45];
    let (hil, rigging, hil_world, dir) = rig_on(FRUIT);
    let hil = Arc::new(hil);
    let gripper = hil_world.lock().unwrap().tool_arm(ToolKind::Gripper);
    let (commands, receiver) = channel();
    let commands = Arc::new(Mutex::new(Some(commands)));
    let events = Arc::new(Mutex::new(Vec::new()));
    let (log, tx, server, world) = (
        events.clone(),
        commands.clone(),
        hil.clone(),
        hil_world.clone(),
    );
    let (mut dropped, mut reset) = (false, false);
    let publish = Box::new(move |e: &Event| {
        log.lock().unwrap().push(e.clone());
        match e {
            // The gripper's link goes once a joint has turned 0.01 rad into its approach.
            Event::Transition {
                to: Phase::Approach,
                ..
            } if !dropped => {
                dropped = true;
                let (server, world) = (server.clone(), world.clone());
                let from = world.lock().unwrap().joints()[gripper];
                std::thread::spawn(move || {
                    wait_until("the gripper moving in", Duration::from_secs(10), || {
                        (world.lock().unwrap().joints()[gripper] - from).amax() > 0.01
                    });
                    server.controller(gripper).drop_connections();
                });
            }
            // Latched: the operator resets, once (a reconnected arm has its state at once).
            Event::Transition {
                to: Phase::Faulted, ..
            } if !reset => {
                reset = true;
                if let Some(tx) = tx.lock().unwrap().as_ref() {
                    let _ = tx.send(Command::ResetEStop);
                }
            }
            _ => {}
        }
    });
    let harvester = harvester_on(&rigging, &hil_world, receiver, publish);
    let summary = harvester.run();
    commands.lock().unwrap().take();
    let events = events.lock().unwrap();
    let transitions = transitions(&events);
    let latch = transitions
        .iter()
        .position(|t| t.1 == Phase::Faulted)
        .unwrap_or_else(|| panic!("no latch: {transitions:#?}"));
    let latches = transitions.iter().filter(|t| t.1 == Phase::Faulted).count();
    assert_eq!(latches, 1, "{transitions:#?}");
    assert!(
        transitions[latch].2.contains("not connected"),
        "{:?}",
        transitions[latch]
    );
    assert!(
        transitions[latch + 1].2.contains("reconnected"),
        "{:?}",
        transitions[latch + 1]
    );
    // Retried after the reset, and harvested.
    let approaches = transitions
        .iter()
        .filter(|t| t.1 == Phase::Approach)
        .count();
    assert!(approaches >= 2, "{transitions:#?}");
    let states = hil_world.lock().unwrap().pepper_states().to_vec();
    assert!(
        matches!(states[0], PepperState::Harvested { .. }),
        "{states:?}: {}",
        summary.reason
    );
    let _ = std::fs::remove_dir_all(&dir);
}
