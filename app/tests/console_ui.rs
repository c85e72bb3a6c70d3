//! The console driven as an operator would, through egui_kittest on the wgpu renderer
//! (lavapipe here): controls found by their labels, clicked, and the pipeline's state read back
//! from what it published.

use std::time::Duration;

use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use foxglove::messages::{FrameTransforms, JointStates, PointCloud, SceneUpdate};
use prost::Message as _;
use vader_app::console::review;
use vader_app::console::teleop::random_token;
use vader_app::console::{ConsoleApp, SessionConfig, TeleopConfig};
use vader_core::hal::ArmMotion;
use vader_core::harvest::{Event, Failure, Gates, HarvestOptions, Outcome, Phase};
use vader_core::record::channels;
use vader_core::record::messages::{
    CommandMessage, DeviceStateMessage, TeleopMessage, TeleopTickMessage, TransitionMessage,
};
use vader_core::teleop::Engagement;
use vader_record::Recording;
use vader_ui::flow::{RunStatus, Update};
use vader_ui::model::{ConsoleModel, PepperStatus};

mod fast_session;

use fast_session::{config, wait_for};
use vader_testkit::rig;

fn console(config: SessionConfig) -> Harness<'static, ConsoleApp> {
    Harness::builder()
        .with_size([1400.0, 900.0])
        .wgpu()
        .build_eframe(move |cc| ConsoleApp::new(cc, config, None))
}

fn click(harness: &mut Harness<'_, ConsoleApp>, label: &str) {
    harness.get_by_label(label).click();
    harness.step();
}

fn disabled(harness: &Harness<'_, ConsoleApp>, label: &str) -> bool {
    harness.get_by_label(label).accesskit_node().is_disabled()
}

/// Every line of the console's log.
fn log_texts(harness: &Harness<'_, ConsoleApp>) -> Vec<String> {
    let log = &harness.state().model().log;
    log.iter().map(|e| e.text.clone()).collect()
}

fn phase(model: &ConsoleModel) -> Phase {
    model.phase.0
}

#[test]
fn approve_abort_take_over_and_the_e_stop_reach_the_harvester() {
    let mut h = console(config(3, 5, Gates::Targets));
    h.step();
    // Before the start only the start (and the e-stop) apply.
    assert_eq!(h.state().model().run, RunStatus::Ready);
    for label in ["Approve", "Abort", "Take over", "Pause"] {
        assert!(disabled(&h, label), "{label} before the start");
    }
    assert!(!disabled(&h, "E-STOP"));

    click(&mut h, "Start");
    wait_for(&mut h, "the target gate", 60.0, |m| {
        phase(m) == Phase::AwaitingApproval
    });
    assert!(!disabled(&h, "Approve"));
    assert!(
        disabled(&h, "Pause"),
        "nothing moves while awaiting approval"
    );
    click(&mut h, "Approve");
    wait_for(&mut h, "the approved target's pre-grasp", 60.0, |m| {
        m.has_target && phase(m) == Phase::PreGrasp
    });

    // Abort gives the target up as the operator's doing.
    click(&mut h, "Abort");
    wait_for(&mut h, "the aborted cycle's record", 60.0, |m| {
        !m.cycles.is_empty()
    });
    let m = h.state().model();
    assert!(matches!(
        &m.cycles[0].outcome,
        Outcome::Failed {
            failure: Failure::Operator,
            ..
        }
    ));
    assert!(
        m.queue
            .iter()
            .any(|p| matches!(p.status, PepperStatus::Failed(Failure::Operator, _)))
    );

    // Take over: the harvester hands the arms over; jogging moves joint 1 of the chosen arm.
    wait_for(&mut h, "the next target gate", 60.0, |m| {
        phase(m) == Phase::AwaitingApproval
    });
    click(&mut h, "Take over");
    wait_for(&mut h, "teleop", 30.0, |m| phase(m) == Phase::TakenOver);
    // The jog steps from where the arm is: read it once a sample shows the arms at rest
    // (the takeover stops them; a sample from before may have caught them moving).
    wait_for(&mut h, "the arms at rest in teleop", 30.0, |m| {
        m.live
            .as_ref()
            .is_some_and(|l| l.arms.iter().all(|a| a.motion == ArmMotion::Ready))
    });
    click(&mut h, "Teleop");
    let before = h.state().model().live.as_ref().unwrap().arms[0].joints[0];
    let plus = h.get_all_by_label("+").next().expect("a + button");
    assert!(!plus.accesskit_node().is_disabled(), "jog is on in teleop");
    plus.click();
    wait_for(&mut h, "the jogged joint", 30.0, |m| {
        let now = m.live.as_ref().unwrap().arms[0].joints[0];
        (now - before - 2f64.to_radians()).abs() < 1e-3
            || m.log.iter().any(|e| e.text.starts_with("jog refused"))
    });
    let log = log_texts(&h);
    assert!(
        !log.iter().any(|l| l.starts_with("jog refused")),
        "{:?}",
        log.iter().rev().take(4).collect::<Vec<_>>()
    );
    click(&mut h, "Release");
    wait_for(&mut h, "autonomy again", 30.0, |m| {
        phase(m) != Phase::TakenOver
    });

    // The e-stop latches, every arm stands still, and only its reset is taken.
    click(&mut h, "E-STOP");
    wait_for(&mut h, "the e-stop", 30.0, |m| phase(m) == Phase::EStopped);
    wait_for(&mut h, "the arms at rest", 30.0, |m| {
        m.live
            .as_ref()
            .is_some_and(|l| l.arms.iter().all(|a| a.motion != ArmMotion::Executing))
    });
    assert!(disabled(&h, "Approve") && disabled(&h, "Take over"));
    click(&mut h, "Reset e-stop");
    wait_for(&mut h, "the reset", 30.0, |m| phase(m) != Phase::EStopped);
    let log = log_texts(&h);
    for taken in [
        "approve: taken",
        "abort: taken",
        "take over: taken",
        "e-stop: taken",
    ] {
        assert!(log.iter().any(|l| l == taken), "{taken} is in the log");
    }
}

#[test]
fn the_escape_key_presses_the_e_stop_and_pause_resume_toggle() {
    let mut h = console(config(1, 2, Gates::None));
    h.step();
    click(&mut h, "Start");
    wait_for(&mut h, "a motion", 60.0, |m| {
        matches!(phase(m), Phase::Scan | Phase::PreGrasp)
    });
    click(&mut h, "Pause");
    wait_for(&mut h, "the pause", 30.0, |m| phase(m) == Phase::Paused);
    assert!(
        h.query_by_label("Pause").is_none(),
        "the button reads Resume"
    );
    click(&mut h, "Resume");
    wait_for(&mut h, "the resume", 30.0, |m| phase(m) != Phase::Paused);
    h.key_press(eframe::egui::Key::Escape);
    wait_for(&mut h, "the e-stop from the keyboard", 30.0, |m| {
        phase(m) == Phase::EStopped
    });
}

#[test]
fn a_gate_chosen_in_the_settings_stops_the_harvester_at_the_next_target() {
    let mut h = console(config(1, 2, Gates::None));
    h.step();
    click(&mut h, "Settings");
    click(&mut h, "approval gates");
    h.run_steps(2);
    click(&mut h, "each target");
    assert_eq!(h.state().model().settings.gates, Gates::Targets);
    click(&mut h, "Start");
    wait_for(
        &mut h,
        "the target gate chosen in the settings",
        60.0,
        |m| phase(m) == Phase::AwaitingApproval,
    );
    click(&mut h, "Reject");
    wait_for(&mut h, "the rejected target given up", 60.0, |m| {
        m.queue.iter().any(|p| {
            matches!(
                &p.status,
                PepperStatus::Skipped(Failure::Operator, _)
                    | PepperStatus::Failed(Failure::Operator, _)
            )
        })
    });
}

#[test]
fn next_row_starts_a_fresh_session_once_the_harvest_is_over() {
    let mut h = console(config(1, 4, Gates::None));
    h.step();
    assert!(
        disabled(&h, "Next row"),
        "not while the row is being harvested"
    );
    click(&mut h, "Start");
    wait_for(&mut h, "the end of the row", 120.0, |m| {
        matches!(m.run, RunStatus::Finished(_))
    });
    let seed = h.state().model().scene.as_ref().map(|s| s.seed);
    click(&mut h, "Next row");
    wait_for(&mut h, "the next row's scene", 30.0, |m| {
        m.scene.as_ref().map(|s| s.seed) != seed && m.run == RunStatus::Ready
    });
    let m = h.state().model();
    assert!(m.queue.is_empty() && m.cycles.is_empty());
    click(&mut h, "Start");
    wait_for(&mut h, "the next row's harvest", 30.0, |m| {
        m.run == RunStatus::Running
    });
}

#[test]
fn a_gello_leader_drives_the_arms_once_taken_over_and_hands_them_back_all_recorded() {
    let sessions = vader_testkit::scratch("sessions");
    let mut config = config(3, 5, Gates::Targets);
    config.teleop = Some(TeleopConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        token: random_token(),
        simulated_station: true,
    });
    config.record = Some(sessions.clone());
    config.feed_hz = 2.0;
    let mut h = console(config);
    click(&mut h, "Start");
    wait_for(&mut h, "the target gate", 60.0, |m| {
        phase(m) == Phase::AwaitingApproval
    });
    wait_for(&mut h, "the simulated station in control", 30.0, |m| {
        m.teleop
            .as_ref()
            .is_some_and(|t| t.link.controller() == Some("simulated GELLO"))
    });
    // Autonomy has the arms: the follower is off.
    assert!(!h.state().model().teleop.as_ref().unwrap().enabled);

    click(&mut h, "Take over");
    wait_for(&mut h, "both arms following their leaders", 60.0, |m| {
        phase(m) == Phase::TakenOver
            && m.teleop.as_ref().is_some_and(|t| {
                t.enabled
                    && t.arms.len() == 2
                    && t.arms.iter().all(|a| a.engagement == Engagement::Engaged)
            })
    });
    click(&mut h, "Teleop");
    // (A leader's sample may come late on a busy machine: the panel says so until the next.)
    wait_for(
        &mut h,
        "the panel showing the gripper arm following",
        30.0,
        |m| {
            m.teleop
                .as_ref()
                .is_some_and(|t| t.arms[0].engagement == Engagement::Engaged)
        },
    );
    h.get_by_label("gripper arm: following the leader");
    // The leader waves joint 1: the follower moves with it, and jog is off meanwhile.
    let start = h.state().model().live.as_ref().unwrap().arms[0].joints[0];
    let engaged_at = h.state().model().teleop.as_ref().unwrap().ticks;
    // Long enough (20 ticks, 0.2 s at 100 Hz) for the recording to hold a run of ticks.
    wait_for(&mut h, "the follower moving with the leader", 30.0, |m| {
        let teleop = m.teleop.as_ref().unwrap();
        (m.live.as_ref().unwrap().arms[0].joints[0] - start).abs() > 0.03
            && teleop.ticks >= engaged_at + 20
            && teleop.following()
    });
    assert!(
        disabled(&h, "Open tool"),
        "jog is off while a leader drives"
    );
    h.get_by_label("a GELLO leader drives the arms: jog is off");

    click(&mut h, "Release");
    wait_for(&mut h, "autonomy again, the follower off", 30.0, |m| {
        phase(m) != Phase::TakenOver && m.teleop.as_ref().is_some_and(|t| !t.enabled)
    });
    let log = log_texts(&h);
    assert!(
        log.iter()
            .any(|l| l == "GELLO station simulated GELLO has control"),
        "{log:?}"
    );
    assert!(
        log.iter().any(|l| l == "gripper arm: following the leader"),
        "{log:?}"
    );
    // Closing the console closes the session's file; it holds the session as it happened.
    drop(h);
    let files: Vec<_> = std::fs::read_dir(&sessions).unwrap().flatten().collect();
    assert_eq!(files.len(), 1, "one file per session");
    let recording = Recording::open(&files[0].path()).unwrap();
    assert!(recording.warnings.is_empty(), "{:?}", recording.warnings);
    let (transitions, _) = recording.decode::<TransitionMessage>(&channels::TRANSITIONS);
    assert!(transitions.iter().any(|(_, t)| t.to == Phase::TakenOver));
    assert!(transitions.iter().any(|(_, t)| t.from == Phase::TakenOver));
    let (commands, _) = recording.decode::<CommandMessage>(&channels::COMMANDS);
    assert!(
        commands
            .iter()
            .any(|(_, c)| c.command == "take over" && c.taken),
        "{commands:?}"
    );
    let (teleop, _) = recording.decode::<TeleopMessage>(&channels::TELEOP);
    assert!(teleop.iter().any(|(_, t)| {
        t.enabled
            && t.arms
                .iter()
                .all(|a| a.engagement == "following the leader")
    }));
    // The follower's every tick while the leader drove: its joints, and the targets sent.
    let (ticks, bad) = recording.decode::<TeleopTickMessage>(&channels::TELEOP_TICKS);
    assert_eq!(bad, None);
    assert!(ticks.len() > 10, "{} ticks", ticks.len());
    assert!(ticks.windows(2).all(|w| w[0].0 <= w[1].0));
    assert!(ticks.iter().any(|(_, t)| {
        t.leader.len() == 2 && t.leader_seq.is_some() && t.targets.iter().all(Option::is_some)
    }));
    let (devices, _) = recording.decode::<DeviceStateMessage>(&channels::DEVICES);
    assert!(devices.len() > 10 && devices.iter().all(|(_, d)| d.arms.len() == 2));
    assert!(recording.count(&channels::LOG) > 0);
    // Every channel against the updates it was made from: one image pair, camera frame and
    // (where the segmenter found something) point cloud per frame, one set of frames per device
    // sample, one scene update per look, candidate set and plan.
    let (updates, bad) = recording.decode::<Update>(&channels::UPDATES);
    assert_eq!(bad, None);
    let views: Vec<_> = updates.iter().flat_map(|(_, u)| u.views()).collect();
    assert!(!views.is_empty());
    assert_eq!(recording.count(&channels::DEVICES), devices.len());
    let images = |spec: &channels::ChannelSpec| {
        recording
            .messages
            .iter()
            .filter(|m| spec.matches(&m.topic))
            .count()
    };
    assert_eq!(images(&channels::COLOUR), views.len());
    assert_eq!(images(&channels::DEPTH), views.len());
    assert!(images(&channels::POINTS) <= views.len());
    assert_eq!(
        recording.count(&channels::TRANSFORMS),
        devices.len() + views.len()
    );
    let (frames, bad) = recording.decode_foxglove::<FrameTransforms>(&channels::TRANSFORMS);
    assert_eq!(bad, None);
    // A device sample places every link of both arms, so Foxglove draws the arms moving.
    let the_rig = rig();
    let links: usize = the_rig.arms.iter().map(|a| a.model.links().len()).sum();
    assert!(frames.iter().any(|(_, f)| {
        let has = |frame: &str| f.transforms.iter().any(|t| t.child_frame_id == frame);
        f.transforms.len() == 1 + links + 2 * the_rig.arms.len()
            && has("gripper/tcp")
            && has("cutter/link4")
    }));
    // The links drawn, locked to those frames; each arm's joints on a channel of its own.
    let (robots, _) = recording.decode_foxglove::<SceneUpdate>(&channels::ROBOT);
    let shapes =
        |e: &foxglove::messages::SceneEntity| e.cylinders.len() + e.spheres.len() + e.cubes.len();
    assert!(!robots.is_empty());
    assert!(robots.iter().all(|(_, r)| {
        r.entities
            .iter()
            .all(|e| e.frame_locked && e.frame_id == e.id && shapes(e) > 0)
    }));
    for arm in &the_rig.arms {
        let topic = channels::JOINTS.topic_for(&arm.name);
        let joints: Vec<_> = recording
            .messages
            .iter()
            .filter(|m| *m.topic == *topic)
            .map(|m| JointStates::decode(recording.data(m)).unwrap())
            .collect();
        assert_eq!(joints.len(), devices.len());
        assert!(
            joints
                .iter()
                .all(|j| j.joints.len() == 7 && j.joints[6].name == "joint7")
        );
    }
    let scene_events = updates
        .iter()
        .filter(|(_, u)| {
            matches!(
                u,
                Update::Harvest(
                    Event::Perceived { .. }
                        | Event::Plant { .. }
                        | Event::Branches { .. }
                        | Event::Candidates { .. }
                        | Event::Planned { .. }
                        | Event::Cycle(_)
                )
            )
        })
        .count();
    assert!(scene_events > 0);
    assert_eq!(recording.count(&channels::SCENE), scene_events);
    let (scenes, bad) = recording.decode_foxglove::<SceneUpdate>(&channels::SCENE);
    assert_eq!(bad, None);
    // Stable ids, each at most once an update: entities are replaced, not duplicated.
    let ids = [
        "estimates",
        "candidates/gripper",
        "candidates/cutter",
        "wall",
        "plan",
        "perceived plant",
        "assumed branches",
    ];
    for (_, scene) in &scenes {
        assert!(!scene.entities.is_empty() || !scene.deletions.is_empty());
        for (i, e) in scene.entities.iter().enumerate() {
            assert!(ids.contains(&e.id.as_str()), "{}", e.id);
            assert!(scene.entities[..i].iter().all(|o| o.id != e.id));
            assert!(e.metadata.iter().any(|kv| kv.key == "kind"));
        }
    }
    // A cycle's end deletes what belonged to it.
    let ended = updates
        .iter()
        .filter(|(_, u)| matches!(u, Update::Harvest(Event::Cycle(_))))
        .count();
    let deleted = scenes
        .iter()
        .filter(|(_, s)| s.deletions.iter().any(|d| d.id == "plan"))
        .count();
    assert_eq!(deleted, ended);
    // Every perceived plant published (a perceiver without a plant of its own) is its own
    // entity, replaced look by look, a box per cell.
    let plants: Vec<_> = updates
        .iter()
        .filter_map(|(_, u)| match u {
            Update::Harvest(Event::Plant { centres, .. }) => Some(centres.len()),
            _ => None,
        })
        .collect();
    let plant_scenes: Vec<_> = scenes
        .iter()
        .flat_map(|(_, s)| &s.entities)
        .filter(|e| e.id == "perceived plant")
        .map(|e| e.cubes.len())
        .collect();
    assert_eq!(plant_scenes, plants);
    let cycles = updates
        .iter()
        .filter(|(_, u)| matches!(u, Update::Harvest(Event::Cycle(_))))
        .count();
    assert_eq!(recording.count(&channels::CYCLES), cycles);
    for m in recording
        .messages
        .iter()
        .filter(|m| channels::POINTS.matches(&m.topic))
    {
        let cloud = PointCloud::decode(recording.data(m)).unwrap();
        assert_eq!(cloud.point_stride, 13);
        assert!(!cloud.data.is_empty() && cloud.data.len().is_multiple_of(13));
        // Points in front of the platform, where the plants are.
        let x = f32::from_le_bytes(cloud.data[0..4].try_into().unwrap());
        assert!((0.2..2.0).contains(&x), "{x}");
    }

    // Review: the console on the file shows the session at the cursor.
    let replay = review::load(&files[0].path()).unwrap();
    assert!(replay.warnings.is_empty(), "{:?}", replay.warnings);
    let taken_over = replay
        .updates
        .iter()
        .find_map(|(t, u)| match u {
            Update::Harvest(Event::Transition {
                to: Phase::TakenOver,
                ..
            }) => Some(*t),
            _ => None,
        })
        .expect("the takeover was recorded");
    // The frame the first camera showed then: the last one recorded before.
    let camera = format!("{} camera", rig().arms[0].name);
    let shown_then = replay
        .updates
        .iter()
        .take_while(|(t, _)| *t <= taken_over + 0.01)
        .flat_map(|(_, u)| u.views())
        .filter(|v| v.camera == camera)
        .last()
        .map(|v| v.frame.stamp)
        .expect("a frame before the takeover");
    let mut r = Harness::builder()
        .with_size([1400.0, 900.0])
        .wgpu()
        .build_eframe(move |cc| ConsoleApp::review(cc, rig(), &HarvestOptions::default(), replay));
    let seek = |r: &mut Harness<'_, ConsoleApp>, t: f64| {
        r.state_mut().playback().unwrap().seek(t);
        r.step();
        // The frames at the cursor are read from the file off the window's thread.
        assert!(
            r.state_mut()
                .playback()
                .unwrap()
                .frames()
                .settle(Duration::from_secs(10))
        );
        r.step();
        r.step();
    };
    seek(&mut r, taken_over + 0.01);
    // Review reads as review: the file and the cursor, and none of the live controls.
    assert!(r.query_by_label("E-STOP").is_none() && r.query_by_label("E-STOPPED").is_none());
    for live in [
        "Take over",
        "Release",
        "Pause",
        "Start",
        "Next row",
        "Teleop",
    ] {
        assert!(r.query_by_label(live).is_none(), "{live} in review");
    }
    assert!(
        r.query_by_label_contains("close this window and run `vader`")
            .is_some()
    );
    assert!(r.query_by_label_contains(".mcap").is_some(), "which file");
    assert!(r.query_by_label_contains("at ").is_some());
    let m = r.state().model();
    assert_eq!(m.phase.0, Phase::TakenOver);
    let frame = m.feeds[0].as_ref().expect("a recorded frame at the cursor");
    assert_eq!(frame.view.frame.stamp, shown_then, "the frame shown then");
    assert!(
        frame.view.frame.colour.iter().any(|&c| c > 0),
        "its pixels are back"
    );
    // Back to the start: nothing has happened yet; to the end: all of it.
    seek(&mut r, 0.0);
    let m = r.state().model();
    assert!(m.phase.0 != Phase::TakenOver && m.teleop.as_ref().is_none_or(|t| !t.enabled));
    let end = r.state_mut().playback().unwrap().end();
    seek(&mut r, end);
    let log = log_texts(&r);
    assert!(
        log.iter().any(|l| l == "gripper arm: following the leader"),
        "{log:?}"
    );
    assert_ne!(
        r.state().model().phase.0,
        Phase::TakenOver,
        "released by the end"
    );
    // The jumps go from event to event.
    seek(&mut r, 0.0);
    click(&mut r, "Next event");
    r.step();
    let first = r.state_mut().playback().unwrap().time();
    let marks = r.state_mut().playback().unwrap().marks().to_vec();
    let next = marks
        .iter()
        .find(|m| m.at > 0.0)
        .expect("events after the start");
    assert_eq!(first, next.at, "the cursor is on the next event");
    let _ = std::fs::remove_dir_all(&sessions);
}

#[test]
fn the_console_watches_and_drives_an_xarm_named_in_the_devices_file() {
    use vader_core::hal::Arm;
    use vader_drivers::device_config::{ArmDriver, DevicesConfig};
    use vader_drivers::xarm::client::{XArm, XArmAddress};
    use vader_drivers::xarm::controller::Controller;
    use vader_drivers::xarm::server::ControllerServer;

    let rig = rig();
    let arm = &rig.arms[0];
    let limits = arm.joint_limits(&rig.config.motion);
    let any = "127.0.0.1:0".parse().unwrap();
    let controller = ControllerServer::start(
        Controller::new(arm.model.clone(), arm.home, limits),
        any,
        any,
    )
    .unwrap();
    let nobody = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let loopback = "127.0.0.1".parse().unwrap();
    let mut config = config(1, 3, Gates::None);
    config.devices = Some(DevicesConfig {
        arms: [
            (
                arm.name.clone(),
                ArmDriver::Xarm {
                    address: loopback,
                    command_port: controller.command_addr().port(),
                    report_port: controller.report_addr().port(),
                },
            ),
            (
                rig.arms[1].name.clone(),
                ArmDriver::Xarm {
                    address: loopback,
                    command_port: nobody,
                    report_port: nobody,
                },
            ),
        ]
        .into(),
        ..DevicesConfig::default()
    });
    let mut h = console(config);
    // Each real driver's state is under Devices: one connected, one not answering (in the log
    // too), and the console is up all the same.
    click(&mut h, "Devices");
    // Two arms on their xArm drivers; both cameras, both tools, the clock, the platform and
    // the row simulated: a mixed rig, which says so.
    wait_for(&mut h, "the device report", 10.0, |m| m.devices.len() == 9);
    let lines = &h.state().model().devices;
    assert!(lines[0].driver.starts_with("xarm at 127.0.0.1") && lines[0].state.is_ok());
    assert!(lines[1].state.is_err(), "{lines:?}");
    assert!(lines[2..].iter().all(|l| l.driver == "sim"), "{lines:?}");
    h.get_by_label(&format!("arm {} driver", arm.name));
    let log = log_texts(&h);
    assert!(
        log.iter()
            .any(|l| l.starts_with(&format!("arm {}: xarm", rig.arms[1].name))),
        "{log:?}"
    );
    let mixed = "a mixed rig: the simulator runs camera gripper, camera cutter, tool gripper";
    assert!(log.iter().any(|l| l.starts_with(mixed)), "{log:?}");
    // The console shows the controller's arm: moved by another client, it moves on screen.
    let mut other = XArm::connect(
        "test client",
        XArmAddress {
            command: controller.command_addr(),
            report: controller.report_addr(),
            timeout: Duration::from_secs(2),
        },
        arm.joint_limits(&rig.config.motion),
    )
    .unwrap();
    let start = arm.home;
    let mut goal = start;
    goal[0] += 0.15;
    let motion = rig.config.motion;
    let trajectory = vader_core::trajectory::JointTrajectory::through_waypoints(
        &[start, goal],
        motion.max_joint_velocity,
        motion.max_joint_acceleration,
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(200));
    other.execute(&trajectory).unwrap();
    wait_for(&mut h, "the xArm's move on screen", 20.0, |m| {
        m.live
            .as_ref()
            .is_some_and(|l| (l.arms[0].joints[0] - goal[0]).abs() < 1e-3)
    });
    // The arm with no controller shows why.
    let live = h.state().model().live.clone().unwrap();
    assert!(
        live.arms[1]
            .fault
            .as_ref()
            .is_some_and(|f| f.contains("not connected")),
        "{:?}",
        live.arms[1]
    );
    // A harvest on an arm that is not there latches at once, saying why, and nothing hangs.
    click(&mut h, "Start");
    wait_for(
        &mut h,
        "the harvest latched on the missing arm",
        30.0,
        |m| m.phase.0 == Phase::Faulted,
    );
    let log = log_texts(&h);
    assert!(
        log.iter()
            .any(|l| l.contains("not connected") && l.contains("reset to reconnect")),
        "{log:?}"
    );
    // A lost device is no e-stop: the console offers the reconnect, and a reconnect that
    // cannot reach the arm latches again, saying so.
    assert!(h.query_by_label("E-STOPPED").is_none() && h.query_by_label("Reset e-stop").is_none());
    assert!(!disabled(&h, "Reconnect"));
    click(&mut h, "Reconnect");
    wait_for(
        &mut h,
        "the reconnect refused by the missing arm",
        30.0,
        |m| {
            m.log
                .iter()
                .filter(|e| e.text.contains("reset to reconnect"))
                .count()
                >= 2
        },
    );
    assert_eq!(h.state().model().phase.0, Phase::Faulted);
}

/// The console on a HIL rig standing at the console's row, reaching it only through the
/// devices file the rig writes: its arms, tools and the cameras it perceives with are the rig's.
/// (Row 1's pepper, which the in-process console harvests too: on rows 2, 3 and 4 both fail
/// alike.)
fn console_on_the_hil_rig(
    scratch: &str,
) -> (
    Harness<'static, ConsoleApp>,
    vader_drivers::sim::hil::HilRig,
    std::path::PathBuf,
) {
    use vader_drivers::device_config::DevicesConfig;
    use vader_drivers::sim::SimWorld;
    use vader_drivers::sim::campaign::PerceptionMode;
    use vader_drivers::sim::hil::HilRig;

    let mut config = config(1, 1, Gates::None);
    config.rate = 1.0;
    config.start = true;
    config.perception = PerceptionMode::Full {
        model: vader_testkit::model_file("pepper_seg.onnx"),
        peduncle_model: None,
        oracles: vader_drivers::sim::campaign::Oracles::NONE,
    };
    let world =
        SimWorld::new(config.rig.clone(), config.scene.clone(), config.sim.clone()).unwrap();
    let hil = HilRig::start(world, "127.0.0.1".parse().unwrap()).unwrap();
    let dir = vader_testkit::scratch(scratch);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("devices.toml");
    std::fs::write(&file, hil.devices_toml()).unwrap();
    config.devices = Some(DevicesConfig::load(&file, &config.rig).unwrap());
    (console(config), hil, dir)
}

/// Whether the rig's world has a pepper in the bin.
fn harvested_on(hil: &vader_drivers::sim::hil::HilRig) -> bool {
    use vader_drivers::sim::PepperState;
    (hil.world().lock().unwrap().pepper_states().iter())
        .any(|p| matches!(p, PepperState::Harvested { .. }))
}

#[test]
fn the_console_on_the_hil_rig_harvests_a_pepper_through_the_real_drivers() {
    let (mut h, hil, dir) = console_on_the_hil_rig("console-hil");
    // Six devices on their real drivers, the wall's clock, and no platform.
    wait_for(&mut h, "the devices", 20.0, |m| m.devices.len() == 8);
    let devices = h.state().model().devices.clone();
    assert!(devices.iter().all(|d| d.state.is_ok()), "{devices:?}");
    assert!(devices.iter().all(|d| d.driver != "sim"), "{devices:?}");
    let platform = devices.iter().find(|d| d.device == "platform").unwrap();
    assert_eq!(platform.driver, "none");
    wait_for(&mut h, "a pepper harvested", 300.0, |m| {
        m.cycles.iter().any(|c| c.outcome == Outcome::Completed)
    });
    // The console drew what the robot believes: no simulated row or pepper reached it.
    let model = h.state().model();
    assert!(
        model.scene.is_none(),
        "the simulated row reached an all-real console"
    );
    assert!(model.live.as_ref().unwrap().peppers.is_empty());
    assert!(
        harvested_on(&hil),
        "the console says so, the rig's world does not"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_console_on_the_hil_rig_reconnects_a_link_dropped_mid_approach_and_retries() {
    use vader_core::hal::ToolKind;
    let (mut h, hil, dir) = console_on_the_hil_rig("console-hil-drop");
    let world = hil.world();
    let gripper = world.lock().unwrap().tool_arm(ToolKind::Gripper);
    wait_for(&mut h, "the gripper's approach", 300.0, |m| {
        m.phase.0 == Phase::Approach
    });
    // The gripper arm's link goes once a joint has turned 0.01 rad into its approach.
    let from = world.lock().unwrap().joints()[gripper];
    wait_for(&mut h, "the gripper moving in", 20.0, |_| {
        (world.lock().unwrap().joints()[gripper] - from).amax() > 0.01
    });
    hil.controller(gripper).drop_connections();
    wait_for(&mut h, "the latch", 20.0, |m| m.phase.0 == Phase::Faulted);
    let said = h
        .state()
        .model()
        .log
        .iter()
        .any(|l| l.text.contains("not connected"));
    assert!(said, "the log does not say the link is lost");
    // The operator's reset reconnects, and the pepper is tried again.
    click(&mut h, "Reconnect");
    wait_for(&mut h, "a pepper harvested", 300.0, |m| {
        m.cycles.iter().any(|c| c.outcome == Outcome::Completed)
    });
    let cycles = &h.state().model().cycles;
    assert!(
        matches!(
            cycles[0].outcome,
            Outcome::Failed {
                failure: Failure::Device,
                ..
            }
        ),
        "{:?}",
        cycles[0].outcome
    );
    assert!(harvested_on(&hil));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn noise_perception_on_an_all_real_rig_is_refused_before_anything_starts() {
    use vader_app::console::Session;
    use vader_app::console::session::SessionError;

    // A file naming a real driver for every device (none of them answers: nothing is opened).
    let mut config = config(1, 1, Gates::None);
    let devices = vader_testkit::devices::all_real_unanswering(&config.rig, 9);
    config.devices = Some(devices);
    let folder = vader_testkit::scratch("all-real-noise");
    config.record = Some(folder.clone());
    let seen = std::sync::Arc::new(std::sync::Mutex::new(0usize));
    let count = seen.clone();
    let sink: vader_ui::flow::Sink = std::sync::Arc::new(move |_| *count.lock().unwrap() += 1);
    let refused = Session::new(config, sink).err().expect("refused");
    assert!(matches!(refused, SessionError::NoTruth), "{refused}");
    assert!(
        refused.to_string().contains("use full perception"),
        "{refused}"
    );
    // Nothing started: no update, no recording.
    assert_eq!(*seen.lock().unwrap(), 0);
    assert!(!folder.exists() || std::fs::read_dir(&folder).unwrap().next().is_none());
}
