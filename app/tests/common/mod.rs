//! What the console tests and benchmarks share: the rig, and one scripted, deterministic moment
//! of a harvest (the row, both palm cameras' frames segmented by the shipped model, the real
//! pose pipeline's estimates, the perceived plant, a target and a plan awaiting approval).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use egui_kittest::Harness;
use vader_app::console::ConsoleApp;
use vader_app::console::session::world_sample;
use vader_core::collision::CollisionWorld;
use vader_core::grasp::{self, GraspOptions, ToolRole};
use vader_core::hal::RgbdCamera;
use vader_core::harvest::{
    Approval, CameraPerceiver, CycleRecord, Event, HarvestOptions, Outcome, Perceiver, Perception,
    Phase, PhaseTimes, Stage, View, integrate_views,
};
use vader_core::perception::Detection;
use vader_core::perception::pose::PepperEstimate;
use vader_core::perception::pose::PoseOptions;
use vader_core::planning::{Motion, Schedule};
use vader_core::plant::{PlantMap, PlantOptions};
use vader_core::robot::Rig;
use vader_core::trajectory::JointTrajectory;
use vader_drivers::sim::campaign::truth::true_stem_detection;
use vader_drivers::sim::campaign::{load_segmentation, paper_scene};
use vader_drivers::sim::{CameraRig, Scene, SimCameraDevice, SimConfig, SimWorld};
use vader_ui::flow::{RunStatus, Sink, Update};

/// The console without a pipeline at `size` points, shown `updates`, and the sink that feeds it
/// more.
pub fn offline(
    rig: &Rig,
    updates: Vec<Update>,
    size: [f32; 2],
) -> (Harness<'static, ConsoleApp>, Sink) {
    let mut sink: Option<Sink> = None;
    let rig = rig.clone();
    let harness = Harness::builder()
        .with_size(size)
        .wgpu()
        .build_eframe(|cc| {
            let (app, s) = ConsoleApp::offline(cc, rig, &HarvestOptions::default());
            for update in updates {
                s(update);
            }
            sink = Some(s);
            app
        });
    (harness, sink.expect("made by the builder"))
}

pub use vader_testkit::rig;

/// The shipped models: on the frame, and on the crops round each fruit.
fn model_paths() -> (std::path::PathBuf, std::path::PathBuf) {
    let path = |name: &str| {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../assets/models")
            .join(name)
    };
    (path("pepper_seg.onnx"), path("peduncle_seg.onnx"))
}

/// The scripted look's model output, as the shipped model gave it on the machine that made the
/// snapshots: the masks and the fitted estimates. ONNX Runtime picks its kernels by processor
/// (AVX-512 on one, AVX2 on another), and the last bits of its scores move mask edges by a pixel
/// and a fit with them; the snapshots compare the console's drawing, so they draw this.
const LOOK_FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/snapshots/scripted_look.json"
);

/// What [`LOOK_FIXTURE`] holds: each camera's detections, and the estimates made from them.
#[derive(serde::Serialize, serde::Deserialize)]
struct LookFixture {
    detections: Vec<Vec<Detection>>,
    estimates: Vec<PepperEstimate>,
}

/// The scan's look from `cameras`: the frames rendered now, the detections and estimates from
/// [`LOOK_FIXTURE`]. With `UPDATE_SNAPSHOTS` set (or no fixture yet) the shipped model and the
/// pose pipeline run for real and the fixture is written anew.
fn scripted_look(cameras: Vec<Box<dyn RgbdCamera>>) -> Perception {
    let update = std::env::var_os("UPDATE_SNAPSHOTS").is_some_and(|v| v != "0" && v != "false");
    let stored = std::fs::read_to_string(LOOK_FIXTURE)
        .ok()
        .filter(|_| !update);
    let Some(stored) = stored else {
        let (frame, crops) = model_paths();
        let segmentation = load_segmentation(&frame, Some(&crops)).unwrap();
        let mut perceiver = CameraPerceiver::new(cameras, segmentation, PoseOptions::default());
        let look = perceiver.perceive(Stage::Scan).unwrap();
        let fixture = LookFixture {
            detections: look.views.iter().map(|v| v.detections.clone()).collect(),
            estimates: look.estimates.clone(),
        };
        std::fs::write(LOOK_FIXTURE, serde_json::to_string(&fixture).unwrap()).unwrap();
        return look;
    };
    let fixture: LookFixture = serde_json::from_str(&stored).expect("the look fixture parses");
    assert_eq!(
        fixture.detections.len(),
        cameras.len(),
        "one entry per camera"
    );
    let views = cameras
        .into_iter()
        .zip(fixture.detections)
        .map(|(mut camera, detections)| {
            Arc::new(View {
                camera: camera.name().to_string(),
                frame: camera.capture().unwrap(),
                detections,
            })
        })
        .collect();
    Perception {
        estimates: fixture.estimates,
        obstacles: None,
        views,
    }
}

/// The perceived plant after `look`, from the frames' true stem pixels (the shipped model has no
/// stem class), with the arms at home filtered out, as the harvester publishes it.
fn perceived_plant(rig: &Rig, look: &Perception, at: f64) -> Update {
    let world = CollisionWorld::new(rig);
    let home: Vec<_> = rig.arms.iter().map(|a| a.home).collect();
    let views: Vec<Arc<View>> = look
        .views
        .iter()
        .map(|v| {
            let mut with = View::clone(v);
            with.detections.extend(true_stem_detection(v));
            Arc::new(with)
        })
        .collect();
    let mut map = PlantMap::new(PlantOptions::default()).unwrap();
    let update = integrate_views(&mut map, &views, at, |p, within| {
        world.near_robot(&home, p, within)
    });
    Update::Harvest(Event::plant(at, &map, update))
}

/// Every update of one scripted moment: the scan looked, a target is chosen, and both arms'
/// motion to it waits for approval.
pub fn script(rig: &Rig) -> Vec<Update> {
    let scene = Scene::generate(&paper_scene(3), 4).unwrap();
    let world = SimWorld::new(rig.clone(), scene.clone(), SimConfig::default()).unwrap();
    let mut live = world_sample(&world);
    live.time = 30.0;
    let world = Arc::new(Mutex::new(world));
    let cameras = Arc::new(Mutex::new(CameraRig::new(&world.lock().unwrap()).unwrap()));
    let devices: Vec<Box<dyn RgbdCamera>> = (0..rig.arms.len())
        .map(|arm| {
            Box::new(SimCameraDevice::new(world.clone(), cameras.clone(), arm))
                as Box<dyn RgbdCamera>
        })
        .collect();
    let look = scripted_look(devices);
    let target = look
        .estimates
        .iter()
        .find(|e| e.cut_point.is_some())
        .expect("a pepper with its peduncle seen")
        .clone();
    let motions = rig
        .arms
        .iter()
        .enumerate()
        .map(|(i, arm)| {
            let mut to = arm.home;
            to[0] += 0.4;
            to[1] += 0.3;
            Motion {
                arm: i,
                start: 0.0,
                trajectory: JointTrajectory::through_waypoints(&[arm.home, to], 1.0, 2.0).unwrap(),
            }
        })
        .collect();
    let candidates = |role| {
        let all = grasp::candidates(&target, role, &GraspOptions::default()).unwrap();
        Update::Harvest(Event::Candidates {
            at: 26.2,
            role,
            candidates: all,
            first: 0,
            from: rig.arms.iter().map(|a| a.home).collect(),
            wall: Some(target.centre.y),
            chosen: Some(1),
        })
    };
    let transition = |at, from, to, reason: &str| {
        Update::Harvest(Event::Transition {
            at,
            from,
            to,
            spent: 0.0,
            reason: reason.into(),
        })
    };
    // A first cycle that harvested its pepper, then the second cycle up to its plan's gate.
    let first = [
        (0.0, Phase::Home, "start of a cycle"),
        (1.0, Phase::Scan, "survey"),
        (4.0, Phase::Select, "peppers in view"),
        (4.2, Phase::PreGrasp, "target selected"),
        (6.0, Phase::FineEstimate, "at pre-grasp"),
        (6.5, Phase::PlanHarvest, "fine estimate kept"),
        (7.0, Phase::Approach, "grasp and cut planned"),
        (10.0, Phase::Grasp, "at the fruit"),
        (11.0, Phase::CutterApproach, "fruit held"),
        (14.0, Phase::Cut, "at the peduncle"),
        (15.0, Phase::Retract, "cut"),
        (17.0, Phase::Store, "retracted"),
    ];
    let mut updates = vec![
        Update::Scene(Arc::new(scene)),
        Update::Run(RunStatus::Running),
    ];
    let mut from = Phase::Home;
    for (at, to, reason) in first {
        updates.push(transition(at, from, to, reason));
        from = to;
    }
    let mut harvested = target.clone();
    harvested.centre.y -= 0.2;
    updates.push(Update::Harvest(Event::Cycle(Box::new(CycleRecord {
        index: 0,
        target: harvested,
        fine: None,
        span: (0.0, 22.0),
        times: PhaseTimes {
            perception_planning: 0.7,
            scan: 4.0,
            approach: 6.0,
            cut: 6.0,
            storage: 5.3,
        },
        outcome: Outcome::Completed,
        last_phase: Phase::Store,
        row: 0.0,
        attempt: 1,
        looks: 1,
        corrected: false,
    }))));
    updates.extend([
        transition(22.0, Phase::Store, Phase::Home, "start of a cycle"),
        transition(23.0, Phase::Home, Phase::Scan, "look from home"),
        Update::Harvest(Event::Perceived {
            at: 24.0,
            stage: Stage::Scan,
            estimates: look.estimates.clone(),
            views: look.views.clone(),
            compute: Duration::from_millis(40),
        }),
        perceived_plant(rig, &look, 24.0),
        transition(26.0, Phase::Scan, Phase::Select, "peppers in view"),
        Update::Harvest(Event::Target {
            at: 26.0,
            estimate: Box::new(target.clone()),
            reason: "closest to the workspace centre".into(),
        }),
        transition(26.2, Phase::Select, Phase::PreGrasp, "target selected"),
        candidates(ToolRole::Gripper),
        candidates(ToolRole::Cutter),
        Update::Harvest(Event::Planned {
            at: 26.2,
            what: "both arms to pre-grasp".into(),
            schedule: Schedule { motions },
            compute: Duration::from_millis(12),
        }),
        transition(26.2, Phase::PreGrasp, Phase::AwaitingApproval, "Plan gate"),
        Update::Harvest(Event::AwaitingApproval {
            at: 26.2,
            what: Approval::Plan,
        }),
        Update::Live(live),
    ]);
    updates
}
