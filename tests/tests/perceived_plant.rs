//! The perceived plant end to end on full perception: a rigid shoot set across the gripper's
//! straight approach to a pepper is seen by the palm cameras (true stem masks stand in for the
//! stem class the shipped model lacks), enters the plant map through depth, and the harvest goes
//! around it; the same scene planned without the map drives the gripper into the shoot.

use std::sync::mpsc::channel;
use std::sync::{Arc, Mutex};

use vader_core::harvest::{Event, Failure, HarvestOptions};
use vader_core::robot::Rig;
use vader_core::robot::rig::WorkspaceConfig;
use vader_drivers::sim::campaign::{PerceptionMode, TrialRecord, TrialSetup, Worker, run_scene};
use vader_drivers::sim::scene::Branch;
use vader_drivers::sim::{Scene, SceneConfig, SimConfig};

fn rig() -> Rig {
    Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/rig.toml")).unwrap()
}

/// One pepper in the middle of the workspace, hanging straight, and an upright 6 mm shoot 3 cm
/// in front of its fruit and 2.5 cm to the side of the straight line from the robot's side to
/// its centre (where the open gripper's fingers pass), 8 cm up and down.
fn shoot_scene() -> Scene {
    let config = SceneConfig {
        peppers: 1,
        region: WorkspaceConfig {
            min: [0.88, 0.22, 0.44],
            max: [0.9, 0.26, 0.46],
        },
        max_tilt: 0.05,
        ..SceneConfig::default()
    };
    let mut scene = Scene::generate(&config, 3).unwrap();
    let fruit = scene.peppers[0].centre();
    let front = fruit.x - scene.peppers[0].shape.a.max(scene.peppers[0].shape.b) - 0.03;
    scene.branches.push(Branch {
        from: [front, fruit.y + 0.025, fruit.z - 0.08],
        to: [front, fruit.y + 0.025, fruit.z + 0.08],
        radius: 0.003,
    });
    scene
}

fn harvest(perceived_plant: bool) -> (TrialRecord, Vec<Event>) {
    let model = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/models/pepper_seg.onnx"
    );
    let setup = TrialSetup::new(
        rig(),
        SceneConfig::default(),
        SimConfig::default(),
        HarvestOptions {
            perceived_plant,
            max_cycles: 2,
            ..HarvestOptions::default()
        },
        PerceptionMode::Full {
            model: model.into(),
            peduncle_model: Some(model.into()),
            truth_stems: true,
        },
    );
    let events = Arc::new(Mutex::new(Vec::new()));
    let log = events.clone();
    let (_commands, receiver) = channel();
    let (record, _) = run_scene(
        &setup,
        0,
        1,
        shoot_scene(),
        &mut Worker::default(),
        receiver,
        move |_| Box::new(move |e: &Event| log.lock().unwrap().push(e.clone())),
    )
    .unwrap();
    let events = events.lock().unwrap().clone();
    (record, events)
}

#[test]
fn a_shoot_across_the_approach_is_seen_and_gone_around_and_hit_without_the_map() {
    let (seeing, events) = harvest(true);
    let cells = events
        .iter()
        .filter_map(|e| match e {
            Event::Plant {
                centres, update, ..
            } => {
                assert!(update.is_ok(), "{update:?}");
                Some(centres.len())
            }
            _ => None,
        })
        .max()
        .unwrap_or(0);
    assert!(cells > 0, "the looks put the plant into the map");
    let pepper = &seeing.peppers[0];
    assert_ne!(
        pepper.failure,
        Some(Failure::Collision),
        "{}",
        pepper.detail
    );
    assert!(pepper.harvested, "{:?}: {}", pepper.failure, pepper.detail);

    let (blind, _) = harvest(false);
    let pepper = &blind.peppers[0];
    assert_eq!(
        pepper.failure,
        Some(Failure::Collision),
        "{}",
        pepper.detail
    );
}
