//! The perceived plant end to end: a rigid shoot set before a pepper's fruit is seen by both palm
//! cameras (rendered frames; true stem masks stand in for the stem class the shipped model
//! lacks) and enters the plant map through depth. In the gripper's way, the harvester leaves the
//! pepper without touching the plant, where the same scene planned without the map drives the
//! gripper mount into the shoot; beside the way, the map leaves room and the pepper is harvested.

use std::sync::mpsc::channel;
use std::sync::{Arc, Mutex};

use vader_core::hal::RgbdCamera;
use vader_core::harvest::{
    Event, Failure, HarvestOptions, Harvester, Perceiver, Perception, PerceptionError, Stage, View,
};
use vader_core::robot::rig::WorkspaceConfig;
use vader_core::scene::Branch;
use vader_drivers::sim::campaign::truth::true_stem_detection;
use vader_drivers::sim::campaign::{NoiseModel, NoisyPerceiver, PepperResult, judge};
use vader_drivers::sim::{
    CameraRig, Pacing, Scene, SceneConfig, SharedWorld, SimCameraDevice, SimConfig, SimWorld,
    harvest_devices,
};

use vader_testkit::rig;

/// One pepper in the middle of the workspace, gently tilted, and an upright 6 mm shoot 3 cm in
/// front of its fruit, `aside` m along the row from the straight line from the robot's side to
/// its centre, from 8 cm below the centre to 1 cm above (clear of the peduncle, which the cutter
/// must reach).
fn shoot_scene(aside: f64) -> Scene {
    let config = SceneConfig {
        peppers: 1,
        region: WorkspaceConfig {
            min: [0.84, 0.12, 0.38],
            max: [0.94, 0.38, 0.52],
        },
        max_tilt: 0.2,
        ..SceneConfig::default()
    };
    let mut scene = Scene::generate(&config, 1).unwrap();
    let fruit = scene.peppers[0].centre();
    let front = fruit.x - scene.peppers[0].shape.a.max(scene.peppers[0].shape.b) - 0.03;
    scene.branches.push(Branch {
        from: [front, fruit.y + aside, fruit.z - 0.08],
        to: [front, fruit.y + aside, fruit.z + 0.01],
        radius: 0.003,
    });
    scene
}

/// The pepper estimates from the truth with the paper's noise (so the test is about the plant,
/// not the fruit segmenter), and both palm cameras' frames with their true stem masks for the
/// perceived plant: no plant obstacles are handed over.
struct SeeingPlant {
    fruit: NoisyPerceiver,
    cameras: Vec<SimCameraDevice>,
}

impl Perceiver for SeeingPlant {
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError> {
        let mut perception = self.fruit.perceive(stage)?;
        assert!(
            perception.obstacles.is_none(),
            "no truth reaches the planner"
        );
        for camera in &mut self.cameras {
            let mut view = View {
                camera: camera.name().to_string(),
                frame: camera.capture()?,
                detections: Vec::new(),
            };
            view.detections.extend(true_stem_detection(&view));
            perception.views.push(Arc::new(view));
        }
        Ok(perception)
    }
}

fn harvest(aside: f64, perceived_plant: bool) -> (Vec<PepperResult>, Vec<Event>) {
    let rig = rig();
    let world: SharedWorld = Arc::new(Mutex::new(
        SimWorld::new(rig.clone(), shoot_scene(aside), SimConfig::default()).unwrap(),
    ));
    let renderer = Arc::new(Mutex::new(CameraRig::new(&world.lock().unwrap()).unwrap()));
    let cameras = (0..rig.arms.len())
        .map(|arm| SimCameraDevice::new(world.clone(), renderer.clone(), arm))
        .collect();
    let noise = NoiseModel {
        plant: false,
        ..NoiseModel::default()
    };
    let perceiver = Box::new(SeeingPlant {
        fruit: NoisyPerceiver::new(world.clone(), noise, 7),
        cameras,
    });
    // One attempt: what a look shows (or its absence does) is measured on the first approach,
    // not on a retry that comes in from another side.
    let options = HarvestOptions {
        perceived_plant,
        max_cycles: 2,
        retries: 0,
        help_timeout: Some(0.0),
        ..HarvestOptions::default()
    };
    let events = Arc::new(Mutex::new(Vec::new()));
    let log = events.clone();
    let (_commands, receiver) = channel();
    let summary = Harvester::new(
        rig,
        harvest_devices(&world, Pacing::Unpaced),
        perceiver,
        options.clone(),
        receiver,
        Box::new(move |e: &Event| log.lock().unwrap().push(e.clone())),
    )
    .unwrap()
    .run();
    let peppers = judge(&world.lock().unwrap(), &summary, options.same_pepper);
    let events = events.lock().unwrap().clone();
    (peppers, events)
}

/// The largest number of cells any look left in the map.
fn most_cells(events: &[Event]) -> usize {
    events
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
        .unwrap_or(0)
}

#[test]
fn a_shoot_in_the_approach_is_seen_and_never_touched_and_is_hit_without_the_map() {
    // 1 cm aside: the grasp the harvester takes without the map passes through it.
    let (blind, _) = harvest(0.01, false);
    assert_eq!(
        blind[0].failure,
        Some(Failure::Collision),
        "{}",
        blind[0].detail
    );
    assert!(blind[0].detail.contains("branch"), "{}", blind[0].detail);
    let (seeing, events) = harvest(0.01, true);
    assert!(
        most_cells(&events) > 0,
        "the looks put the shoot into the map"
    );
    // Harvested from a side the shoot leaves free, or left alone: never through the shoot.
    let pepper = &seeing[0];
    assert!(
        pepper
            .failure
            .is_none_or(|f| f.is_planning() || f == Failure::Unreachable),
        "the plan goes around the plant or gives up: {:?}: {}",
        pepper.failure,
        pepper.detail
    );
}

#[test]
fn a_shoot_beside_the_approach_leaves_room_for_the_harvest() {
    // 2.5 cm aside: the gripper passes it with the map in the world.
    let (seeing, events) = harvest(0.025, true);
    assert!(most_cells(&events) > 0);
    assert!(
        seeing[0].harvested,
        "{:?}: {}",
        seeing[0].failure, seeing[0].detail
    );
    // The branch at the peduncle's top (bridged to the shoot seen, or assumed) is published
    // where the planner holds it (at the estimated top, within the estimate's noise of the true
    // one) and withdrawn once the pepper is in the bin.
    let junction = nalgebra::Point3::from(*shoot_scene(0.025).peppers[0].peduncle.last().unwrap());
    let published: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            Event::Branches {
                assumed, bridged, ..
            } => Some([assumed.as_slice(), bridged.as_slice()].concat()),
            _ => None,
        })
        .collect();
    let rods: Vec<_> = published.iter().flatten().collect();
    assert!(!rods.is_empty(), "a branch was put at the pepper");
    assert!(
        rods.iter().all(|r| (r.from - junction).norm() < 0.02),
        "{rods:?} against the junction at {junction:?}"
    );
    assert!(
        published.last().is_some_and(Vec::is_empty),
        "no branch is left after the harvest: {published:?}"
    );
}
