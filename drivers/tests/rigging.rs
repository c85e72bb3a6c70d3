//! The rigging: each configured device opened once, real drivers against their protocol-level
//! simulators (an xArm controller on loopback, Dynamixel servos on a pseudo-terminal), shared by
//! the harvester's and the follower's handles; a device that does not answer is reported and
//! refuses everything, quickly.

mod common;

use std::collections::BTreeMap;
use std::convert::Infallible;
use std::net::IpAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use vader_core::hal::{HalError, ToolKind};
use vader_core::robot::RigArm;
use vader_core::trajectory::JointLimits;
use vader_drivers::device_config::{ArmDriver, DevicesConfig, ToolDriver};
use vader_drivers::dynamixel::{SimBus, SimPort};
use vader_drivers::rigging::{Rigging, SimBacking};
use vader_drivers::sim::{Pacing, SharedWorld};
use vader_drivers::xarm::controller::Controller;
use vader_drivers::xarm::server::ControllerServer;
use vader_testkit::wait::until as wait_until;

const LOOPBACK: &str = "127.0.0.1";

fn shared_world() -> SharedWorld {
    Arc::new(Mutex::new(world(bare_scene(&[], bell()))))
}

/// The devices `config` names, the rest simulated on `world` (unpaced).
fn mixed(config: &DevicesConfig, world: &SharedWorld, timeout: Duration) -> Rigging {
    let rig = world.lock().unwrap().rig().clone();
    let backing = SimBacking {
        world: world.clone(),
        pacing: Pacing::Unpaced,
    };
    Rigging::open(config, &rig, timeout, || Ok::<_, Infallible>(backing))
        .unwrap_or_else(|never| match never {})
}

/// A simulated xArm controller of `arm` under `limits`, on free loopback ports.
fn served(arm: &RigArm, limits: JointLimits) -> ControllerServer {
    let any = "127.0.0.1:0".parse().unwrap();
    ControllerServer::start(
        Controller::new(arm.model.clone(), arm.home, limits),
        any,
        any,
    )
    .unwrap()
}

/// The devices file's driver of the xArm `server` serves.
fn xarm_at(server: &ControllerServer) -> ArmDriver {
    ArmDriver::Xarm {
        address: LOOPBACK.parse::<IpAddr>().unwrap(),
        command_port: server.command_addr().port(),
        report_port: server.report_addr().port(),
    }
}

#[test]
fn configured_devices_are_opened_once_and_shared_by_every_user() {
    let rig = rig();
    let world = shared_world();
    let (gripper_arm, cutter_arm) = {
        let w = world.lock().unwrap();
        (w.tool_arm(ToolKind::Gripper), w.tool_arm(ToolKind::Cutter))
    };
    let arm = &rig.arms[gripper_arm];
    let limits = JointLimits {
        max_velocity: 2.0,
        max_acceleration: 10.0,
        ..arm.joint_limits(&rig.config.motion)
    };
    let controller = served(arm, limits);
    let servos = Arc::new(Mutex::new(SimBus::new([3])));
    let bus = SimPort::spawn(servos.clone()).unwrap();
    let cutter_name = rig.arms[cutter_arm].name.clone();
    let config = DevicesConfig {
        arms: BTreeMap::from([(arm.name.clone(), xarm_at(&controller))]),
        cameras: BTreeMap::new(),
        tools: BTreeMap::from([(
            cutter_name.clone(),
            ToolDriver::Dynamixel {
                port: bus.path().into(),
                id: 3,
                baud: 57_600,
                servo: Default::default(),
            },
        )]),
    };
    let rigging = mixed(&config, &world, Duration::from_secs(2));
    let states: Vec<String> = rigging
        .reports()
        .iter()
        .map(|r| format!("{}: {}: {:?}", r.device, r.driver, r.state))
        .collect();
    assert!(
        rigging.reports().iter().all(|r| r.state.is_ok()),
        "{states:?}"
    );
    assert!(
        states.iter().any(|s| s.contains("xarm at 127.0.0.1")),
        "{states:?}"
    );
    assert!(states.iter().any(|s| s.contains("dynamixel")), "{states:?}");

    // The harvester's handle and the follower's are one xArm: a move sent through one shows in
    // the other's state; the simulated arm stays where it was.
    let mut harvest = rigging.harvest_devices();
    let mut follower = rigging.follower_rig(&rig);
    let mut goal = arm.home;
    goal[0] += 0.2;
    let trajectory = {
        let w = world.lock().unwrap();
        fastest_trajectory(&w, gripper_arm, &goal)
    };
    wait_until(
        "the controller's first report",
        Duration::from_secs(5),
        || harvest.arms[gripper_arm].state().is_ok(),
    );
    harvest.arms[gripper_arm].execute(&trajectory).unwrap();
    wait_until(
        "the follower's handle to see the move",
        Duration::from_secs(10),
        || {
            let q = follower.arms[gripper_arm].state().unwrap().positions;
            (q[0] - goal[0]).abs() < 1e-3
        },
    );
    assert_eq!(world.lock().unwrap().joints()[gripper_arm], arm.home);

    // The cutter on its servo, through both handles; the simulated cutter is not touched.
    harvest.cutter.command(0.0).unwrap();
    wait_until("the cutter closed", Duration::from_secs(3), || {
        follower.tools[cutter_arm]
            .as_mut()
            .unwrap()
            .state()
            .is_ok_and(|s| s.open_percent < 0.5)
    });
    let simulated = world.lock().unwrap().tool_state(cutter_arm);
    assert_eq!(simulated.target_percent, 100.0);
    // The gripper stayed simulated.
    harvest.gripper.command(40.0).unwrap();
    let simulated = world.lock().unwrap().tool_state(gripper_arm);
    assert_eq!(simulated.target_percent, 40.0);
}

#[test]
fn a_device_that_does_not_answer_is_reported_and_refuses_everything_quickly() {
    let rig = rig();
    let world = shared_world();
    let nobody = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let config = DevicesConfig {
        arms: BTreeMap::from([(
            rig.arms[1].name.clone(),
            ArmDriver::Xarm {
                address: LOOPBACK.parse::<IpAddr>().unwrap(),
                command_port: nobody,
                report_port: nobody,
            },
        )]),
        cameras: BTreeMap::new(),
        tools: BTreeMap::from([(
            rig.arms[0].name.clone(),
            ToolDriver::Dynamixel {
                port: "/dev/vader-no-such-port".into(),
                id: 1,
                baud: 57_600,
                servo: Default::default(),
            },
        )]),
    };
    let start = Instant::now();
    let rigging = mixed(&config, &world, Duration::from_millis(300));
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
    let failed: Vec<_> = rigging
        .reports()
        .iter()
        .filter(|r| r.state.is_err())
        .collect();
    assert_eq!(failed.len(), 2, "{:?}", rigging.reports());
    let tool = failed
        .iter()
        .find(|r| r.device.starts_with("tool"))
        .unwrap();
    assert!(
        tool.state
            .as_ref()
            .unwrap_err()
            .contains("/dev/vader-no-such-port"),
        "{tool:?}"
    );
    // Every command to them fails at once, saying why.
    let mut harvest = rigging.harvest_devices();
    let arm = harvest.arms[1].stop().unwrap_err();
    assert!(matches!(arm, HalError::Disconnected { .. }), "{arm}");
    let gripper_kind = world.lock().unwrap().tool_arm(ToolKind::Gripper);
    let tool = if gripper_kind == 0 {
        harvest.gripper.command(0.0)
    } else {
        harvest.cutter.command(0.0)
    };
    assert!(
        matches!(tool, Err(HalError::Disconnected { .. })),
        "{tool:?}"
    );
    // The simulated arm is still there.
    assert!(harvest.arms[0].state().is_ok());
}

#[test]
fn a_realsense_camera_in_a_build_without_the_driver_is_offline_and_says_how_to_get_it() {
    use vader_core::hal::RgbdCamera;
    use vader_drivers::device_config::CameraDriver;

    let rig = rig();
    let world = shared_world();
    let config = DevicesConfig {
        cameras: BTreeMap::from([(
            rig.arms[0].name.clone(),
            CameraDriver::Realsense {
                serial: "130322271234".into(),
            },
        )]),
        ..DevicesConfig::default()
    };
    let rigging = mixed(&config, &world, Duration::from_millis(300));
    let report = rigging
        .reports()
        .iter()
        .find(|r| r.device == format!("camera {}", rig.arms[0].name))
        .expect("the camera is reported");
    assert_eq!(report.driver, "realsense 130322271234");
    assert!(cfg!(feature = "realsense") || report.state.is_err());
    let mut camera = rigging
        .camera(0)
        .expect("the named camera stands in the rigging");
    assert_eq!(camera.name(), format!("{} camera", rig.arms[0].name));
    assert_eq!(camera.intrinsics().width, rig.config.camera.width);
    if !cfg!(feature = "realsense") {
        let e = camera.capture().unwrap_err().to_string();
        assert!(e.contains("--features realsense"), "{e}");
    }
    // The other arm's camera is left to the simulator.
    assert!(rigging.camera(1).is_none());
}

#[test]
fn a_link_lost_mid_motion_latches_the_harvester_until_a_reset_reconnects() {
    use std::sync::mpsc::channel;
    use vader_core::hal::Arm;
    use vader_core::harvest::{Command, Event, Gates, HarvestOptions, Harvester, Phase};
    use vader_drivers::sim::campaign::{NoiseModel, NoisyPerceiver};

    let rig = rig();
    let world = shared_world();
    let arm = &rig.arms[0];
    let limits = arm.joint_limits(&rig.config.motion);
    let controller = Arc::new(served(arm, limits));
    let config = DevicesConfig {
        arms: BTreeMap::from([(arm.name.clone(), xarm_at(&controller))]),
        ..DevicesConfig::default()
    };
    let rigging = mixed(&config, &world, Duration::from_secs(2));
    assert!(
        rigging.reports()[0].state.is_ok(),
        "{:?}",
        rigging.reports()
    );
    // Give the client its first report.
    let mut watch = rigging.arm(0);
    wait_until("the first report", Duration::from_secs(5), || {
        watch.state().is_ok()
    });

    let (commands, receiver) = channel();
    let commands = Arc::new(Mutex::new(Some(commands)));
    let events = Arc::new(Mutex::new(Vec::new()));
    let (log, tx, server) = (events.clone(), commands.clone(), controller.clone());
    let mut dropped = false;
    let publish = Box::new(move |e: &Event| {
        log.lock().unwrap().push(e.clone());
        match e {
            // The survey's first move: the xArm's link goes while it runs.
            Event::Transition {
                to: Phase::Scan, ..
            } if !dropped => {
                dropped = true;
                let server = server.clone();
                std::thread::spawn(move || {
                    std::thread::sleep(Duration::from_millis(30));
                    server.drop_connections();
                });
            }
            // Latched: the operator resets a moment later (the controller is back by then).
            Event::Transition {
                to: Phase::Faulted, ..
            } => {
                let tx = tx.lock().unwrap().clone();
                std::thread::spawn(move || {
                    std::thread::sleep(Duration::from_millis(300));
                    if let Some(tx) = tx {
                        let _ = tx.send(Command::ResetEStop);
                    }
                });
            }
            // Parked again after the reconnect: the test is over, the operator leaves.
            Event::Transition {
                from: Phase::Aborting,
                ..
            } => {
                tx.lock().unwrap().take();
            }
            _ => {}
        }
    });
    let harvester = Harvester::new(
        rig.clone(),
        rigging.harvest_devices(),
        Box::new(NoisyPerceiver::new(world.clone(), NoiseModel::default(), 3)),
        HarvestOptions {
            gates: Gates::None,
            ..HarvestOptions::default()
        },
        receiver,
        publish,
    )
    .unwrap();
    let summary = harvester.run();
    let events = events.lock().unwrap();
    let transitions = transitions(&events);
    let latch = transitions
        .iter()
        .position(|t| t.1 == Phase::Faulted)
        .unwrap_or_else(|| panic!("no latch: {transitions:#?}"));
    assert!(
        transitions[latch].2.contains("not connected")
            && transitions[latch].2.contains("reset to reconnect"),
        "{:?}",
        transitions[latch]
    );
    // Nothing moved on while latched; after the reset it reconnected and parked the arms.
    assert_eq!(transitions[latch + 1].0, Phase::Faulted);
    assert_eq!(
        transitions[latch + 1].1,
        Phase::Aborting,
        "{transitions:#?}"
    );
    assert!(transitions[latch + 1].2.contains("reconnected"));
    assert!(
        events.iter().any(|e| matches!(
            e,
            Event::Command {
                command: Command::ResetEStop,
                result: Ok(()),
                ..
            }
        )),
        "the reset was taken"
    );
    assert!(
        watch.state().is_ok(),
        "the link is back: {}",
        summary.reason
    );
}

#[test]
fn devices_that_do_not_answer_cost_one_timeout_in_all() {
    // A listener that never accepts: each xArm connects, then waits for replies in vain.
    let silent = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = silent.local_addr().unwrap().port();
    let rig = rig();
    let world = shared_world();
    let driver = ArmDriver::Xarm {
        address: LOOPBACK.parse::<IpAddr>().unwrap(),
        command_port: port,
        report_port: port,
    };
    let config = DevicesConfig {
        arms: rig
            .arms
            .iter()
            .map(|a| (a.name.clone(), driver.clone()))
            .collect(),
        ..DevicesConfig::default()
    };
    let timeout = Duration::from_millis(700);
    let start = Instant::now();
    let rigging = mixed(&config, &world, timeout);
    let took = start.elapsed();
    assert!(
        rigging.reports()[..2].iter().all(|r| r.state.is_err()),
        "{:?}",
        rigging.reports()
    );
    // Opened side by side: about one timeout, not one per arm.
    assert!(
        took >= timeout && took < timeout * 2 - Duration::from_millis(100),
        "{took:?}"
    );
}

/// A camera of flat grey frames with a fixed depth, counting its frames in the stamp.
struct Flat {
    frames: u32,
}

impl vader_core::hal::RgbdCamera for Flat {
    fn name(&self) -> &str {
        "gripper camera"
    }

    fn intrinsics(&self) -> vader_core::camera::Intrinsics {
        vader_core::camera::Intrinsics {
            width: 16,
            height: 12,
            fx: 20.0,
            fy: 20.0,
            cx: 8.0,
            cy: 6.0,
        }
    }

    fn capture(&mut self) -> Result<vader_core::hal::RgbdFrame, HalError> {
        self.frames += 1;
        Ok(vader_core::hal::RgbdFrame {
            stamp: f64::from(self.frames),
            intrinsics: self.intrinsics(),
            colour: vec![128; 16 * 12 * 3],
            depth: vec![3000; 16 * 12],
            depth_scale: 1e-4,
            // A served frame's pose is the receiver's business: this one must not reach it.
            camera_pose: nalgebra::Isometry3::translation(9.0, 9.0, 9.0),
            truth: None,
        })
    }
}

#[test]
fn a_streamed_camera_is_opened_and_placed_by_its_arms_reported_joints() {
    use vader_core::hal::{Arm, RgbdCamera};
    use vader_drivers::device_config::CameraDriver;
    use vader_drivers::framestream::FrameServer;

    let rig = rig();
    let world = shared_world();
    let arm = &rig.arms[0];
    let controller = served(arm, arm.joint_limits(&rig.config.motion));
    let camera = FrameServer::start(
        Box::new(Flat { frames: 0 }),
        1e-4,
        "127.0.0.1:0".parse().unwrap(),
    )
    .unwrap();
    let config = DevicesConfig {
        arms: BTreeMap::from([(arm.name.clone(), xarm_at(&controller))]),
        cameras: BTreeMap::from([(
            arm.name.clone(),
            CameraDriver::Stream {
                address: camera.addr(),
            },
        )]),
        ..DevicesConfig::default()
    };
    let rigging = mixed(&config, &world, Duration::from_secs(2));
    let reports: Vec<String> = rigging
        .reports()
        .iter()
        .map(|r| format!("{}: {}: {:?}", r.device, r.driver, r.state))
        .collect();
    assert!(
        reports
            .iter()
            .any(|r| r.contains("stream at 127.0.0.1") && r.contains("Ok")),
        "{reports:?}"
    );
    let mut watch = rigging.arm(0);
    wait_until("the first report", Duration::from_secs(5), || {
        watch.state().is_ok()
    });
    let mut palm = rigging.camera(0).expect("the streamed camera");
    assert_eq!(palm.intrinsics().width, 16);
    let frame = palm.capture().unwrap();
    let q = watch.state().unwrap().positions;
    let expected = arm.camera_pose(&q).unwrap();
    assert!(
        (frame.camera_pose.translation.vector - expected.translation.vector).norm() < 1e-9,
        "placed at {:?}, the arm says {:?}",
        frame.camera_pose.translation,
        expected.translation
    );
    assert_eq!((frame.stamp, frame.depth[0]), (1.0, 3000));
    // The rig going away: the camera is lost, and says so.
    drop(camera);
    assert!(matches!(palm.capture(), Err(HalError::Disconnected { .. })));
}

#[test]
fn an_all_real_file_never_builds_the_simulator_and_runs_on_the_wall_clock() {
    let rig = rig();
    let nobody = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let config = vader_testkit::devices::all_real_unanswering(&rig, nobody);
    assert_eq!(config.left_to_simulator(&rig), Vec::<String>::new());
    let rigging = Rigging::open(&config, &rig, Duration::from_millis(300), || {
        Err("the simulator was asked for")
    })
    .expect("an all-real file does not ask for the simulator");
    assert!(rigging.simulator().is_none());
    // Every device is offline (nothing answers), none of them simulated.
    assert_eq!(rigging.reports().len(), 6);
    assert!(
        rigging
            .reports()
            .iter()
            .all(|r| r.driver != "sim" && r.state.is_err()),
        "{:?}",
        rigging.reports()
    );
    let devices = rigging.harvest_devices();
    assert!(devices.platform.is_none());
    let t0 = devices.clock.now();
    wait_until(
        "the wall's clock moving by itself",
        Duration::from_secs(5),
        || devices.clock.now() - t0 >= 0.03,
    );

    // One device left to the simulator: a mixed rig, which says what is simulated.
    let mut mixed_file = config.clone();
    mixed_file.cameras.remove(&rig.arms[1].name);
    let left = mixed_file.left_to_simulator(&rig);
    assert_eq!(left, vec![format!("camera {}", rig.arms[1].name)]);
    let refused = mixed_file.all_real(&rig).unwrap_err();
    assert_eq!(
        refused.to_string(),
        format!(
            "the devices file leaves camera {} to the simulator",
            rig.arms[1].name
        )
    );
    let world = shared_world();
    let built = std::cell::Cell::new(false);
    let rigging = Rigging::open(&mixed_file, &rig, Duration::from_millis(300), || {
        built.set(true);
        Ok::<_, Infallible>(SimBacking {
            world: world.clone(),
            pacing: Pacing::Unpaced,
        })
    })
    .unwrap_or_else(|never| match never {});
    assert!(built.get() && rigging.simulator().is_some());
    assert!(rigging.harvest_devices().platform.is_some());
}
