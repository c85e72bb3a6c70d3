//! The pose estimator on simulated palm-camera frames: with ground-truth masks (a perfect
//! segmenter), so the cloud, fit and pose steps are measured apart from the model; with the
//! shipped model's masks, end to end; and on crowded views, where peppers and peduncles must be
//! told apart.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vader_core::camera::look_at;
use vader_core::hal::{PixelClass, RgbdFrame};
use vader_core::perception::fit::{Cost, FitOptions};
use vader_core::perception::pose::{Observation, PepperEstimate, PoseOptions, estimate};
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE};
use vader_core::perception::yolo::Detection;
use vader_core::perception::{Models, Segmentation, Segmenter};
use vader_core::scene::Pepper;
use vader_drivers::sim::campaign::truth::masks::true_detections;
use vader_drivers::sim::dataset::viewpoint;
use vader_drivers::sim::{CameraRig, Scene, SceneConfig, SimConfig, SimWorld};

/// Where the masks come from.
enum Masks {
    /// The frame's ground truth.
    Truth,
    /// The shipped segmentation model.
    Model(Box<Segmentation>),
}

impl Masks {
    fn model() -> Masks {
        let model = vader_testkit::segmenter("pepper_seg.onnx", 2);
        Masks::Model(Box::new(Segmentation::new(Models::Single(Box::new(model)))))
    }

    /// The shipped pair: the frame model, and the crop stage's own model.
    fn two_stage() -> Masks {
        let load =
            |name: &str| -> Box<dyn Segmenter> { Box::new(vader_testkit::segmenter(name, 2)) };
        Masks::Model(Box::new(Segmentation::new(Models::TwoStage {
            fruit: load("pepper_seg.onnx"),
            peduncle: load("peduncle_seg.onnx"),
        })))
    }

    fn detect(&mut self, frame: &RgbdFrame) -> Vec<Detection> {
        match self {
            Masks::Truth => truth_detections(frame),
            Masks::Model(model) => {
                let k = &frame.intrinsics;
                model.segment(&frame.colour, k.width, k.height).unwrap()
            }
        }
    }
}

use vader_testkit::rig;

/// Estimates from one frame per camera pose.
fn estimates_from(
    frames: &[RgbdFrame],
    masks: &mut Masks,
    options: &PoseOptions,
) -> Vec<PepperEstimate> {
    let detections: Vec<Vec<Detection>> = frames.iter().map(|f| masks.detect(f)).collect();
    let observations: Vec<Observation> = frames
        .iter()
        .zip(&detections)
        .map(|(frame, detections)| Observation {
            frame,
            detections,
            fruit_class: FRUIT,
            peduncle_class: PEDUNCLE,
        })
        .collect();
    estimate(&observations, options)
}

/// Detections straight from the frame's truth: one fruit and one peduncle mask per instance.
fn truth_detections(frame: &RgbdFrame) -> Vec<Detection> {
    [PixelClass::Pepper, PixelClass::Peduncle]
        .into_iter()
        .flat_map(|class| true_detections(frame, class))
        .collect()
}

/// For each scene (one pepper), the pepper and the estimate nearest it (`None` when there is
/// none) from pre-grasp views (20-28 cm in front, 10 cm above, as the harvest looks before
/// grasping).
fn pre_grasp_estimates(
    seeds: std::ops::Range<u64>,
    options: &PoseOptions,
    views: usize,
    masks: &mut Masks,
) -> Vec<(Pepper, Option<PepperEstimate>)> {
    let rig = rig();
    let mut out = Vec::new();
    let mut cameras: Option<CameraRig> = None;
    for seed in seeds {
        let config = SceneConfig {
            peppers: 1,
            leaves_per_plant: 8,
            occlusion: 0.0,
            ..SceneConfig::default()
        };
        let scene = Scene::generate(&config, seed).unwrap();
        let world = SimWorld::new(rig.clone(), scene, SimConfig::default()).unwrap();
        let cameras = match &mut cameras {
            Some(c) => {
                c.reload(&world);
                c
            }
            None => cameras.insert(CameraRig::new(&world).unwrap()),
        };
        let pepper = &world.scene().peppers[0];
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let c = pepper.centre();
        let eye = c + Vector3::new(
            -rng.random_range(0.2..0.28),
            rng.random_range(-0.05..0.05),
            0.1,
        );
        // A second view from the other arm's side of the fruit, 12 cm along the row.
        let eyes = [
            eye,
            eye + Vector3::new(0.0, if eye.y > c.y { -0.12 } else { 0.12 }, 0.0),
        ];
        let frames: Vec<RgbdFrame> = eyes[..views]
            .iter()
            .map(|e| {
                let pose = look_at(e, &(c + Vector3::new(0.0, 0.0, 0.02)), &Vector3::z()).unwrap();
                let raw = cameras.render_from(&world, &pose, seed).unwrap();
                cameras.sensor_frame(&world, raw, pose, seed)
            })
            .collect();
        let best = estimates_from(&frames, masks, options)
            .into_iter()
            .min_by(|a, b| (a.centre - c).norm().total_cmp(&(b.centre - c).norm()));
        out.push((pepper.clone(), best));
    }
    out
}

/// Centre and axis errors of the pre-grasp estimates, and how many peppers had none.
fn errors(
    seeds: std::ops::Range<u64>,
    options: &PoseOptions,
    views: usize,
    masks: &mut Masks,
) -> (Vec<f64>, Vec<f64>, usize) {
    let (mut centre_errors, mut axis_errors, mut missed) = (Vec::new(), Vec::new(), 0);
    for (pepper, best) in pre_grasp_estimates(seeds, options, views, masks) {
        let Some(best) = best else {
            missed += 1;
            continue;
        };
        centre_errors.push((best.centre - pepper.centre()).norm());
        axis_errors.push(best.axis.angle(&(pepper.pose.rotation * Vector3::z())));
    }
    (centre_errors, axis_errors, missed)
}

fn percentile(values: &mut [f64], p: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn poses_from_perfect_masks_meet_the_accuracy_targets() {
    let (mut centre, mut axis, missed) =
        errors(0..24, &PoseOptions::default(), 1, &mut Masks::Truth);
    assert_eq!(missed, 0, "every pepper in view gets an estimate");
    let (median, p90) = (percentile(&mut centre, 0.5), percentile(&mut centre, 0.9));
    let axis_median = percentile(&mut axis, 0.5);
    eprintln!(
        "centre error median {:.1} mm, p90 {:.1} mm; axis error median {:.1} deg",
        median * 1e3,
        p90 * 1e3,
        axis_median.to_degrees()
    );
    assert!(median <= 0.005, "median centre error {median}");
    assert!(p90 <= 0.010, "p90 centre error {p90}");
    assert!(
        axis_median <= 5f64.to_radians(),
        "median axis error {}",
        axis_median.to_degrees()
    );
}

#[test]
fn the_radial_cost_is_more_accurate_than_the_papers_solina_cost() {
    let solina = PoseOptions {
        fit: FitOptions {
            cost: Cost::Solina,
            ..FitOptions::default()
        },
        ..PoseOptions::default()
    };
    let (mut radial_errors, _, _) = errors(0..24, &PoseOptions::default(), 1, &mut Masks::Truth);
    let (mut solina_errors, _, _) = errors(0..24, &solina, 1, &mut Masks::Truth);
    let (radial, paper) = (
        percentile(&mut radial_errors, 0.5),
        percentile(&mut solina_errors, 0.5),
    );
    eprintln!(
        "median centre error: radial {:.1} mm, Solina {:.1} mm",
        radial * 1e3,
        paper * 1e3
    );
    assert!(radial < paper, "radial {radial} vs Solina {paper}");
}

#[test]
fn fusing_both_palm_cameras_is_at_least_as_accurate() {
    let (mut one, _, _) = errors(0..16, &PoseOptions::default(), 1, &mut Masks::Truth);
    let (mut two, mut axis, missed) = errors(0..16, &PoseOptions::default(), 2, &mut Masks::Truth);
    assert_eq!(missed, 0);
    let (single, fused) = (percentile(&mut one, 0.5), percentile(&mut two, 0.5));
    eprintln!(
        "median centre error: one camera {:.1} mm, both fused {:.1} mm; fused axis median {:.1} deg",
        single * 1e3,
        fused * 1e3,
        percentile(&mut axis, 0.5).to_degrees()
    );
    assert!(fused <= single + 5e-4, "fused {fused} vs single {single}");
    assert!(fused <= 0.005);
}

#[test]
fn poses_from_the_shipped_models_masks_meet_the_accuracy_targets() {
    let (mut centre, mut axis, missed) =
        errors(0..24, &PoseOptions::default(), 1, &mut Masks::two_stage());
    let (median, p90) = (percentile(&mut centre, 0.5), percentile(&mut centre, 0.9));
    let axis_median = percentile(&mut axis, 0.5);
    eprintln!(
        "model masks: {missed} of 24 missed; centre error median {:.1} mm, p90 {:.1} mm; axis error median {:.1} deg",
        median * 1e3,
        p90 * 1e3,
        axis_median.to_degrees()
    );
    assert_eq!(
        missed, 0,
        "every pepper in a pre-grasp view gets an estimate"
    );
    assert!(median <= 0.005, "median centre error {median}");
    assert!(p90 <= 0.010, "p90 centre error {p90}");
    assert!(axis_median <= 5f64.to_radians());
}

/// Crowded views (four or five peppers a plant-width apart, leaves, free palm-camera poses):
/// for every pepper with at least `MIN_PIXELS` fruit pixels in view, whether one estimate lies
/// within 2 cm of it, and whether that estimate's peduncle is this pepper's (nearer its stalk than
/// any other pepper's). Returns (peppers in view, found, peduncles seen, peduncles right).
fn crowded(scenes: u64, masks: &mut Masks) -> (usize, usize, usize, usize) {
    const MIN_PIXELS: usize = 1500;
    let rig = rig();
    let mut cameras: Option<CameraRig> = None;
    let mut rng = Pcg64Mcg::seed_from_u64(90_210);
    let (mut in_view, mut found, mut stalks, mut right) = (0, 0, 0, 0);
    for seed in 0..scenes {
        let config = SceneConfig {
            peppers: 5,
            min_separation: 0.1,
            ..SceneConfig::default()
        };
        let scene = Scene::generate(&config, 500 + seed).unwrap();
        let pose = viewpoint(&mut rng, &scene);
        let world = SimWorld::new(rig.clone(), scene, SimConfig::default()).unwrap();
        let cameras = match &mut cameras {
            Some(c) => {
                c.reload(&world);
                c
            }
            None => cameras.insert(CameraRig::new(&world).unwrap()),
        };
        let raw = cameras.render_from(&world, &pose, seed).unwrap();
        let frame = cameras.sensor_frame(&world, raw, pose, seed);
        let estimates =
            estimates_from(std::slice::from_ref(&frame), masks, &PoseOptions::default());
        let truth = frame.truth.as_ref().unwrap();
        let peppers = &world.scene().peppers;
        let stalk_distance = |i: usize, p: &nalgebra::Point3<f64>| {
            peppers[i]
                .peduncle_points()
                .iter()
                .map(|s| (s - p).norm())
                .fold(f64::INFINITY, f64::min)
        };
        for (i, pepper) in peppers.iter().enumerate() {
            let pixels = |class: PixelClass| {
                truth
                    .instance
                    .iter()
                    .zip(&truth.class)
                    .filter(|(n, c)| **n as usize == i + 1 && **c == class as u8)
                    .count()
            };
            let c = pepper.centre();
            let range = (c - nalgebra::Point3::from(pose.translation.vector)).norm();
            if pixels(PixelClass::Pepper) < MIN_PIXELS || !(0.15..=0.45).contains(&range) {
                continue;
            }
            in_view += 1;
            let Some(mine) = estimates.iter().find(|e| (e.centre - c).norm() < 0.02) else {
                continue;
            };
            found += 1;
            if let (Some(stalk), true) = (mine.peduncle, pixels(PixelClass::Peduncle) >= 30) {
                stalks += 1;
                let nearest = (0..peppers.len())
                    .min_by(|&a, &b| {
                        stalk_distance(a, &stalk).total_cmp(&stalk_distance(b, &stalk))
                    })
                    .unwrap();
                right += (nearest == i) as usize;
            }
        }
    }
    (in_view, found, stalks, right)
}

#[test]
fn every_pepper_in_a_crowded_view_gets_its_own_estimate_and_peduncle() {
    let (in_view, found, stalks, right) = crowded(30, &mut Masks::Truth);
    eprintln!(
        "crowded, truth masks: {found}/{in_view} peppers within 2 cm; {right}/{stalks} peduncles on the right pepper"
    );
    assert!(in_view >= 50, "enough peppers in view ({in_view})");
    // Measured 60/65: the misses are fruit seen as a thin crescent past a neighbour, 2-4 cm off.
    assert!(found as f64 >= 0.9 * in_view as f64, "{found}/{in_view}");
    assert!(stalks >= 30);
    assert_eq!(right, stalks, "a neighbour's peduncle was given to a fruit");
}

#[test]
fn crowded_views_with_the_shipped_models_masks() {
    let (in_view, found, stalks, right) = crowded(30, &mut Masks::model());
    eprintln!(
        "crowded, model masks: {found}/{in_view} peppers within 2 cm; {right}/{stalks} peduncles on the right pepper"
    );
    // A regression floor for the shipped model (measured 51/65; it misses fruit, see
    // segmentation_sim), and no peduncle on the wrong fruit.
    assert!(found as f64 >= 0.72 * in_view as f64, "{found}/{in_view}");
    assert_eq!(right, stalks, "a neighbour's peduncle was given to a fruit");
}

/// From the pre-grasp estimates to the simulator's harvest rules: how many peppers the
/// gripper's first candidate would hold, and how many the cutter's first candidate would cut
/// (the paper's main failure was the cutter missing the peduncle by a small offset).
fn tool_outcomes(masks: &mut Masks) -> (usize, usize, usize) {
    use vader_core::grasp::{GraspOptions, ToolRole, candidates};
    use vader_drivers::sim::HarvestConfig;
    use vader_drivers::sim::harvest::{blade_crossing, grasp};
    let rules = HarvestConfig::default();
    let options = GraspOptions::default();
    let (mut held, mut cut, mut total) = (0, 0, 0);
    for (pepper, estimate) in pre_grasp_estimates(0..24, &PoseOptions::default(), 1, masks) {
        total += 1;
        let Some(e) = estimate else {
            continue;
        };
        let first = |role| {
            candidates(&e, role, &options)
                .ok()
                .and_then(|c| c.first().copied())
        };
        if let Some(c) = first(ToolRole::Gripper) {
            held += grasp(&c.target, &pepper.pose, &rules).is_some() as usize;
        }
        // No cutter candidate without a peduncle: that pepper is not cut.
        if let Some(c) = first(ToolRole::Cutter) {
            cut += blade_crossing(&c.target, &pepper.peduncle_points(), &rules).is_ok() as usize;
        }
    }
    (held, cut, total)
}

#[test]
fn pre_grasp_estimates_put_the_tools_where_the_simulator_grasps_and_cuts() {
    let mut outcomes = Vec::new();
    for (name, mut masks) in [
        ("truth", Masks::Truth),
        ("one model", Masks::model()),
        ("two models", Masks::two_stage()),
    ] {
        let (held, cut, total) = tool_outcomes(&mut masks);
        eprintln!("{name}: gripper holds {held}/{total}, cutter cuts {cut}/{total}");
        outcomes.push((held, cut, total));
    }
    let [truth, single, paired] = outcomes[..] else {
        unreachable!()
    };
    assert_eq!(
        (truth.0, truth.1),
        (truth.2, truth.2),
        "perfect masks: every tool placed"
    );
    // Regression floors for the shipped model (measured 23 and 23 of 24 with two models, 23
    // and 20 with one): the crop stage finds the peduncles the whole frame misses.
    assert!(paired.0 >= 22 && paired.1 >= 22, "two models {paired:?}");
    assert!(
        single.0 >= 22 && paired.1 > single.1,
        "one model {single:?}"
    );
}

/// How far each pre-grasp estimate's peduncle top lies from where the true stalk joins its
/// branch, m (peppers without an estimated top are left out).
fn top_errors(seeds: std::ops::Range<u64>, masks: &mut Masks) -> Vec<f64> {
    pre_grasp_estimates(seeds, &PoseOptions::default(), 2, masks)
        .into_iter()
        .filter_map(|(pepper, best)| {
            let top = best?.peduncle_top?;
            let joint = nalgebra::Point3::from(*pepper.peduncle.last()?);
            Some((top - joint).norm())
        })
        .collect()
}

#[test]
fn peduncle_tops_from_the_shipped_models_masks_lie_at_the_branch() {
    // The keep-out round the peduncle and the branch assumed at its top are placed here: a top
    // that strays onto the branch moves both off the junction the cutter must not touch.
    let mut errors = top_errors(0..24, &mut Masks::two_stage());
    let (median, p90) = (percentile(&mut errors, 0.5), percentile(&mut errors, 0.9));
    eprintln!(
        "{} tops: error median {:.1} mm, p90 {:.1} mm",
        errors.len(),
        median * 1e3,
        p90 * 1e3
    );
    // Measured 5.5 mm and 6.4 mm; the farthest stalk point alone gave 6.2 mm and 8.8 mm.
    assert!(errors.len() >= 20, "{} of 24 tops seen", errors.len());
    assert!(median <= 0.006, "median top error {median}");
    assert!(p90 <= 0.0075, "p90 top error {p90}");
}
