//! The pose estimator on simulated palm-camera frames with ground-truth masks (a perfect
//! segmenter), so the cloud, fit and pose steps are measured apart from the model.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vader_core::camera::{PixelBox, look_at};
use vader_core::hal::{PixelClass, RgbdFrame};
use vader_core::perception::fit::{Cost, FitOptions};
use vader_core::perception::pose::{Observation, PoseOptions, estimate};
use vader_core::perception::yolo::{Detection, Mask};
use vader_core::robot::Rig;
use vader_drivers::sim::{CameraRig, Scene, SceneConfig, SimConfig, SimWorld};

/// Detections straight from the frame's truth: one fruit and one peduncle mask per instance.
fn truth_detections(frame: &RgbdFrame) -> Vec<Detection> {
    let truth = frame.truth.as_ref().unwrap();
    let k = &frame.intrinsics;
    let whole = PixelBox {
        x0: 0,
        y0: 0,
        x1: k.width,
        y1: k.height,
    };
    let instances = *truth.instance.iter().max().unwrap_or(&0);
    let mut out = Vec::new();
    for instance in 1..=instances {
        for (class, pixel) in [(0, PixelClass::Pepper), (1, PixelClass::Peduncle)] {
            let data: Vec<u8> = truth
                .instance
                .iter()
                .zip(&truth.class)
                .map(|(i, c)| (*i == instance && *c == pixel as u8) as u8)
                .collect();
            if data.iter().any(|v| *v != 0) {
                out.push(Detection {
                    class,
                    score: 1.0,
                    bbox: [0.0, 0.0, k.width as f32, k.height as f32],
                    mask: Mask {
                        region: whole,
                        data,
                    },
                });
            }
        }
    }
    out
}

/// Centre and axis errors of the estimate nearest each pepper seen from a pre-grasp view
/// (20-28 cm in front, 10 cm above, as the harvest looks before grasping).
fn errors(
    seeds: std::ops::Range<u64>,
    options: &PoseOptions,
    views: usize,
) -> (Vec<f64>, Vec<f64>, usize) {
    let rig = Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/rig.toml")).unwrap();
    let mut centre_errors = Vec::new();
    let mut axis_errors = Vec::new();
    let mut missed = 0;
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
        let detections: Vec<Vec<Detection>> = frames.iter().map(truth_detections).collect();
        let observations: Vec<Observation> = frames
            .iter()
            .zip(&detections)
            .map(|(frame, detections)| Observation {
                frame,
                detections,
                fruit_class: 0,
                peduncle_class: 1,
            })
            .collect();
        let estimates = estimate(&observations, options);
        let Some(best) = estimates
            .iter()
            .min_by(|a, b| (a.centre - c).norm().total_cmp(&(b.centre - c).norm()))
        else {
            missed += 1;
            continue;
        };
        centre_errors.push((best.centre - c).norm());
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
    let (mut centre, mut axis, missed) = errors(0..24, &PoseOptions::default(), 1);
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
    let (mut radial_errors, _, _) = errors(0..24, &PoseOptions::default(), 1);
    let (mut solina_errors, _, _) = errors(0..24, &solina, 1);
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
    let (mut one, _, _) = errors(0..16, &PoseOptions::default(), 1);
    let (mut two, mut axis, missed) = errors(0..16, &PoseOptions::default(), 2);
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
