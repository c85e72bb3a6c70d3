//! Snapshot images of the console's main views, from a scripted, deterministic stream: the
//! simulated row, both palm cameras' frames segmented by the shipped model, the real pose
//! pipeline's estimates, a target and a plan awaiting approval. A change in how any view draws
//! shows up as a failed comparison (regenerate with UPDATE_SNAPSHOTS=1 after checking it).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use vader_app::console::ConsoleApp;
use vader_app::console::model::{RunStatus, Update};
use vader_app::console::session::{load_segmentation, sample};
use vader_core::hal::RgbdCamera;
use vader_core::harvest::{
    Approval, CameraPerceiver, Event, HarvestOptions, Perceiver, Phase, Stage,
};
use vader_core::perception::pose::PoseOptions;
use vader_core::planning::{Motion, Schedule};
use vader_core::robot::Rig;
use vader_core::trajectory::JointTrajectory;
use vader_drivers::sim::campaign::paper_scene;
use vader_drivers::sim::{CameraRig, Scene, SimCameraDevice, SimConfig, SimWorld};

fn model_path() -> std::path::PathBuf {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/models/pepper_seg.onnx").into()
}

/// Every update of one scripted moment: the scan looked, a target is chosen, and both arms'
/// motion to it waits for approval.
fn script(rig: &Rig) -> Vec<Update> {
    let scene = Scene::generate(&paper_scene(3), 4).unwrap();
    let world = SimWorld::new(rig.clone(), scene.clone(), SimConfig::default()).unwrap();
    let live = sample(&world);
    let world = Arc::new(Mutex::new(world));
    let cameras = Arc::new(Mutex::new(CameraRig::new(&world.lock().unwrap()).unwrap()));
    let devices: Vec<Box<dyn RgbdCamera>> = (0..rig.arms.len())
        .map(|arm| {
            Box::new(SimCameraDevice::new(world.clone(), cameras.clone(), arm))
                as Box<dyn RgbdCamera>
        })
        .collect();
    let model = model_path();
    let segmentation = load_segmentation(&model, Some(&model)).unwrap();
    let mut perceiver = CameraPerceiver::new(devices, segmentation, PoseOptions::default());
    let look = perceiver.perceive(Stage::Scan).unwrap();
    assert!(!look.estimates.is_empty(), "the scan sees a pepper");
    let target = look.estimates[0].clone();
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
                trajectory: JointTrajectory::through_waypoints(&[arm.home, to], 1.0, 2.0)
                    .unwrap(),
            }
        })
        .collect();
    let transition = |from, to, reason: &str| {
        Update::Harvest(Event::Transition {
            at: 0.0,
            from,
            to,
            spent: 0.0,
            reason: reason.into(),
        })
    };
    vec![
        Update::Scene(Arc::new(scene)),
        Update::Live(live),
        Update::Run(RunStatus::Running),
        transition(Phase::Home, Phase::Scan, "look from home"),
        Update::Harvest(Event::Perceived {
            at: 0.0,
            stage: Stage::Scan,
            estimates: look.estimates.clone(),
            views: look.views.clone(),
            compute: Duration::from_millis(40),
        }),
        transition(Phase::Scan, Phase::Select, "peppers in view"),
        Update::Harvest(Event::Target {
            at: 0.0,
            estimate: Box::new(target),
            reason: "closest to the workspace centre".into(),
        }),
        transition(Phase::Select, Phase::PreGrasp, "target selected"),
        Update::Harvest(Event::Planned {
            at: 0.0,
            what: "both arms to pre-grasp".into(),
            schedule: Schedule { motions },
            compute: Duration::from_millis(12),
        }),
        transition(Phase::PreGrasp, Phase::AwaitingApproval, "Plan gate"),
        Update::Harvest(Event::AwaitingApproval {
            at: 0.0,
            what: Approval::Plan,
        }),
    ]
}

#[test]
fn the_main_views_look_as_recorded() {
    let rig = Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/rig.toml")).unwrap();
    let updates = script(&rig);
    let mut h = Harness::builder()
        .with_size([1400.0, 900.0])
        .wgpu()
        .build_eframe(move |cc| {
            let (app, sink) = ConsoleApp::offline(cc, rig, &HarvestOptions::default());
            for update in updates {
                sink(update);
            }
            app
        });
    h.run_steps(4);
    let m = h.state().model();
    assert_eq!(m.phase.0, Phase::AwaitingApproval);
    assert!(m.plan.is_some() && m.target.is_some());
    // Without a session the approval is offered (the state allows it) but has nowhere to go.
    h.snapshot("console_overview");

    h.get_by_label("Timing").click();
    h.run_steps(3);
    h.snapshot("console_timing");
    h.get_by_label("Log").click();
    h.run_steps(3);
    h.snapshot("console_log");
}
