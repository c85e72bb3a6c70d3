//! The truth ladder's oracles: each stands the simulator's truth in for its own stage and
//! changes nothing else, and the product path (no oracle) is handed no truth at all.

use std::sync::mpsc::channel;
use std::sync::{Arc, Mutex};

use nalgebra::Vector3;
use vader_core::camera::{Intrinsics, PixelBox};
use vader_core::hal::{HalError, PixelClass, RgbdCamera, RgbdFrame};
use vader_core::harvest::{
    CameraPerceiver, Detector, Event, HarvestOptions, Perceiver, Perception, PerceptionError, Stage,
};
use vader_core::perception::pose::{PepperEstimate, PoseOptions};
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE, STEM};
use vader_core::perception::{Detection, Mask, SegmenterError};
use vader_drivers::sim::campaign::truth::masks::true_detections;
use vader_drivers::sim::campaign::truth::{
    TrueDepth, TruePlant, TruePose, TruthMasks, WithoutTruth,
};
use vader_drivers::sim::campaign::{
    Oracles, PerceptionMode, TrialSetup, Worker, load_segmentation, paper_scene, run_trial,
};
use vader_drivers::sim::{CameraRig, Scene, SharedWorld, SimCameraDevice, SimConfig, SimWorld};

/// A three-pepper plant whose home views show fruit, peduncles and stems.
const SEED: u64 = 3;

fn shared_world() -> SharedWorld {
    let scene = Scene::generate(&paper_scene(3), SEED).unwrap();
    Arc::new(Mutex::new(
        SimWorld::new(vader_testkit::rig(), scene, SimConfig::default()).unwrap(),
    ))
}

/// Both palm cameras' frames with the arms at home.
fn home_frames(world: &SharedWorld) -> Vec<RgbdFrame> {
    let cameras = Arc::new(Mutex::new(CameraRig::new(&world.lock().unwrap()).unwrap()));
    (0..2)
        .map(|arm| {
            SimCameraDevice::new(world.clone(), cameras.clone(), arm)
                .capture()
                .unwrap()
        })
        .collect()
}

/// A camera that delivers one frame, again and again.
struct Replay(RgbdFrame);

impl RgbdCamera for Replay {
    fn name(&self) -> &str {
        "replay"
    }
    fn intrinsics(&self) -> Intrinsics {
        self.0.intrinsics
    }
    fn capture(&mut self) -> Result<RgbdFrame, HalError> {
        Ok(self.0.clone())
    }
}

fn count(frame: &RgbdFrame, class: PixelClass) -> usize {
    let truth = frame.truth.as_ref().unwrap();
    truth.class.iter().filter(|c| **c == class as u8).count()
}

#[test]
fn true_depth_is_the_rendered_depth_in_the_sensors_range_and_nothing_else_changes() {
    let world = shared_world();
    let frame = home_frames(&world).remove(0);
    let camera = vader_testkit::rig().config.camera;
    let mut exact = TrueDepth::new(Box::new(Replay(frame.clone())), &camera);
    let got = exact.capture().unwrap();
    assert_eq!(got.colour, frame.colour);
    assert_eq!(got.truth, frame.truth);
    assert_eq!(got.camera_pose, frame.camera_pose);
    let truth = frame.truth.as_ref().unwrap();
    let (mut read, mut noisy) = (0, 0);
    for (i, &z) in truth.depth.iter().enumerate() {
        let z = z as f64;
        let out = got.depth[i] as f64 * got.depth_scale;
        if z < camera.min_depth || z > camera.max_depth {
            assert_eq!(got.depth[i], 0, "out of range at {i}: {z}");
            continue;
        }
        // Every pixel in range reads, to the stream's unit.
        assert!(
            (out - z).abs() <= got.depth_scale / 2.0 + 1e-6,
            "{out} vs {z}"
        );
        read += 1;
        noisy += (frame.depth[i] != got.depth[i]) as usize;
    }
    assert!(
        read > 1000,
        "the frame shows the plant in range ({read} px)"
    );
    assert!(
        noisy > read / 10,
        "the sensor's own depth differs ({noisy} of {read})"
    );
}

/// A detector that reports one fixed detection of each class, to tell its output from the truth.
struct Fixed;

fn fixed(class: usize) -> Detection {
    let region = PixelBox {
        x0: 10 * class as u32,
        y0: 5,
        x1: 10 * class as u32 + 4,
        y1: 9,
    };
    Detection {
        class,
        score: 0.5,
        bbox: [region.x0 as f32, 5.0, region.x1 as f32, 9.0],
        mask: Mask {
            region,
            data: vec![1; 16],
        },
    }
}

impl Detector for Fixed {
    fn detect(&mut self, _frame: &RgbdFrame) -> Result<Vec<Detection>, SegmenterError> {
        Ok(vec![fixed(FRUIT), fixed(PEDUNCLE), fixed(STEM)])
    }
}

/// With the true masks of `class` (and no other), the detections of that class are the frame's
/// true visible pixels of it, one per pepper (stems one in all), and the other classes are the
/// detector's own.
fn only_masks_of(class: PixelClass, detected: usize) {
    let world = shared_world();
    let frames = home_frames(&world);
    let mut truth = TruthMasks::new(
        Box::new(Fixed),
        class == PixelClass::Pepper,
        class == PixelClass::Peduncle,
        class == PixelClass::Stem,
    );
    let mut seen = 0;
    for frame in &frames {
        let got = truth.detect(frame).unwrap();
        for other in [FRUIT, PEDUNCLE, STEM]
            .into_iter()
            .filter(|c| *c != detected)
        {
            let of: Vec<&Detection> = got.iter().filter(|d| d.class == other).collect();
            assert_eq!(of, vec![&fixed(other)], "class {other} is the detector's");
        }
        let mine: Vec<&Detection> = got.iter().filter(|d| d.class == detected).collect();
        let labels = frame.truth.as_ref().unwrap();
        let w = frame.intrinsics.width;
        let mut covered = 0;
        let mut instances = Vec::new();
        for d in &mine {
            assert_eq!(d.score, 1.0);
            let r = d.mask.region;
            let inside: Vec<usize> = (r.y0..r.y1)
                .flat_map(|y| (r.x0..r.x1).map(move |x| (x, y)))
                .filter(|(x, y)| d.mask.contains(*x, *y))
                .map(|(x, y)| (y * w + x) as usize)
                .collect();
            assert!(inside.iter().all(|i| labels.class[*i] == class as u8));
            let instance = labels.instance[inside[0]];
            assert!(inside.iter().all(|i| labels.instance[*i] == instance));
            instances.push(instance);
            covered += inside.len();
        }
        assert_eq!(covered, count(frame, class), "every pixel of the class");
        let mut distinct = instances.clone();
        distinct.dedup();
        assert_eq!(distinct, instances, "one detection an instance");
        seen += mine.len();
    }
    assert!(seen > 0, "the frames show {class:?}");
}

#[test]
fn true_fruit_masks_replace_the_fruit_detections_only() {
    only_masks_of(PixelClass::Pepper, FRUIT);
}

#[test]
fn true_peduncle_masks_replace_the_peduncle_detections_only() {
    only_masks_of(PixelClass::Peduncle, PEDUNCLE);
}

#[test]
fn true_stem_masks_replace_the_stem_detections_only() {
    only_masks_of(PixelClass::Stem, STEM);
}

/// An estimate 2 cm off pepper 0 with its peduncle seen 6 cm above its centre, and one 30 cm
/// from every pepper; and pepper 0 as it is.
fn off_estimates(world: &SharedWorld) -> (PepperEstimate, Vec<PepperEstimate>) {
    let w = world.lock().unwrap();
    let p = &w.scene().peppers[0];
    let centre = p.centre();
    let axis = nalgebra::Unit::new_normalize(p.pose.rotation * Vector3::z());
    let truth = PepperEstimate::exact(centre, axis, None);
    let shift = Vector3::new(0.012, -0.01, 0.012);
    let mut near = PepperEstimate::exact(centre + shift, Vector3::z_axis(), None);
    near.peduncle = Some(centre + Vector3::new(0.004, 0.0, 0.06));
    near.cut_point = near.peduncle;
    near.peduncle_top = Some(centre + Vector3::new(0.004, 0.0, 0.08));
    let stray = PepperEstimate::exact(centre + Vector3::new(0.0, 0.3, 0.0), axis, None);
    (truth, vec![near, stray])
}

/// A perceiver that reports `estimates` at every look.
struct Reports(Vec<PepperEstimate>);

impl Perceiver for Reports {
    fn perceive(&mut self, _stage: Stage) -> Result<Perception, PerceptionError> {
        Ok(Perception {
            estimates: self.0.clone(),
            obstacles: None,
            views: Vec::new(),
        })
    }
}

/// Which looks `TruePose` made true, with the scan's and the close looks' flags as given.
fn true_pose_on(coarse: bool, fine: bool) {
    let world = shared_world();
    let (truth, reported) = off_estimates(&world);
    let shape = world.lock().unwrap().scene().peppers[0].shape;
    let mut perceiver = TruePose::new(Box::new(Reports(reported.clone())), world, coarse, fine);
    for (stage, on) in [
        (Stage::Scan, coarse),
        (Stage::Fine, fine),
        (Stage::PreCut, fine),
    ] {
        let got = perceiver.perceive(stage).unwrap().estimates;
        assert_eq!(got[1], reported[1], "an estimate of no pepper stays");
        if !on {
            assert_eq!(got, reported, "{stage:?} is left as the look made it");
            continue;
        }
        let e = &got[0];
        assert!((e.centre - truth.centre).norm() < 1e-12);
        assert!(e.axis.angle(&truth.axis) < 1e-12);
        assert_eq!(e.fitted.map(|(s, _)| s), Some(shape));
        // The peduncle is the look's; the cut lies where it meets the true axis.
        let near = &reported[0];
        assert_eq!(
            (e.peduncle, e.peduncle_top),
            (near.peduncle, near.peduncle_top)
        );
        let cut = e.cut_point.unwrap();
        assert!((cut - e.centre).cross(&e.axis).norm() < 1e-9, "on the axis");
        let height = (near.peduncle.unwrap() - e.centre).dot(&e.axis);
        assert!(((cut - e.centre).dot(&e.axis) - height).abs() < 1e-9);
        assert_eq!(
            (e.quality, e.points, e.source),
            (near.quality, 0, near.source)
        );
    }
}

#[test]
fn the_true_coarse_pose_makes_the_scans_estimates_true_only() {
    true_pose_on(true, false);
}

#[test]
fn the_true_fine_pose_makes_the_close_looks_estimates_true_only() {
    true_pose_on(false, true);
}

#[test]
fn the_true_plant_reports_the_scenes_stems_and_changes_no_estimate() {
    let world = shared_world();
    let (_, reported) = off_estimates(&world);
    let plant = world.lock().unwrap().scene().rigid_plant();
    assert!(!plant.is_empty());
    let mut perceiver = TruePlant::new(Box::new(Reports(reported.clone())), world);
    for stage in [Stage::Scan, Stage::Fine, Stage::PreCut] {
        let got = perceiver.perceive(stage).unwrap();
        assert_eq!(got.estimates, reported);
        assert_eq!(got.obstacles.as_ref(), Some(&plant));
    }
}

#[test]
fn the_pipeline_sees_the_same_without_the_frames_labels() {
    let world = shared_world();
    let frames = home_frames(&world);
    let models = vader_testkit::model_file("pepper_seg.onnx");
    let crops = vader_testkit::model_file("peduncle_seg.onnx");
    let segmentation = load_segmentation(&models, Some(&crops)).unwrap();
    let look = |strip: bool| {
        let cameras: Vec<Box<dyn RgbdCamera>> = frames
            .iter()
            .map(|f| {
                let replay = Box::new(Replay(f.clone())) as Box<dyn RgbdCamera>;
                match strip {
                    true => Box::new(WithoutTruth(replay)) as Box<dyn RgbdCamera>,
                    false => replay,
                }
            })
            .collect();
        let mut perceiver =
            CameraPerceiver::new(cameras, segmentation.clone(), PoseOptions::default());
        perceiver.perceive(Stage::Scan).unwrap()
    };
    let (labelled, bare) = (look(false), look(true));
    assert!(!labelled.estimates.is_empty(), "the look found peppers");
    assert_eq!(labelled.estimates, bare.estimates);
    for (a, b) in labelled.views.iter().zip(&bare.views) {
        assert_eq!(a.detections, b.detections);
        assert!(a.frame.truth.is_some() && b.frame.truth.is_none());
    }
}

#[test]
fn a_product_trial_is_handed_frames_without_labels_and_a_mask_rung_with_them() {
    let views_of = |oracles: Oracles| {
        let setup = TrialSetup::new(
            vader_testkit::rig(),
            paper_scene(1),
            SimConfig::default(),
            HarvestOptions {
                help_timeout: Some(0.0),
                ..HarvestOptions::default()
            },
            PerceptionMode::Full {
                model: vader_testkit::model_file("pepper_seg.onnx"),
                peduncle_model: Some(vader_testkit::model_file("peduncle_seg.onnx")),
                oracles,
            },
        );
        let labelled = Arc::new(Mutex::new((0usize, 0usize)));
        let tally = labelled.clone();
        let (_commands, receiver) = channel();
        run_trial(&setup, 0, 7, &mut Worker::default(), receiver, move |_| {
            Box::new(move |event: &Event| {
                if let Event::Perceived { views, .. } = event {
                    let mut t = tally.lock().unwrap();
                    for v in views {
                        t.0 += 1;
                        t.1 += v.frame.truth.is_some() as usize;
                    }
                }
            })
        })
        .unwrap();
        *labelled.lock().unwrap()
    };
    let (views, with_labels) = views_of(Oracles::NONE);
    assert!(views > 0, "the trial looked");
    assert_eq!(
        with_labels, 0,
        "the product never holds the simulator's labels"
    );
    let (views, with_labels) = views_of(Oracles {
        fruit_masks: true,
        ..Oracles::NONE
    });
    assert_eq!(
        with_labels, views,
        "the mask oracle reads them after the camera"
    );
}

#[test]
fn true_detections_of_a_frame_without_labels_are_none() {
    let world = shared_world();
    let mut frame = home_frames(&world).remove(0);
    assert!(!true_detections(&frame, PixelClass::Pepper).is_empty());
    frame.truth = None;
    assert!(true_detections(&frame, PixelClass::Pepper).is_empty());
    assert!(true_detections(&frame, PixelClass::Leaf).is_empty());
}
