//! The noise perceiver: ground truth with the paper's Gaussian noise, only for peppers still
//! hanging in a camera's view, with the plant's stems and branches.

mod common;

use std::sync::{Arc, Mutex};

use nalgebra::Vector3;
use vader_core::harvest::{Perceiver, Stage};
use vader_drivers::sim::campaign::{NoiseModel, NoisyPerceiver};
use vader_drivers::sim::{Scene, SceneConfig};

/// Per-axis standard deviation of the centre error over many looks.
fn spread(perceiver: &mut NoisyPerceiver, stage: Stage, truth: Vector3<f64>) -> Vector3<f64> {
    let errors: Vec<Vector3<f64>> = (0..400)
        .map(|_| {
            let p = perceiver.perceive(stage).unwrap();
            assert_eq!(p.estimates.len(), 1);
            p.estimates[0].centre.coords - truth
        })
        .collect();
    let mean: Vector3<f64> = errors.iter().sum::<Vector3<f64>>() / errors.len() as f64;
    let var: Vector3<f64> = errors
        .iter()
        .map(|e| (e - mean).component_mul(&(e - mean)))
        .sum::<Vector3<f64>>()
        / errors.len() as f64;
    var.map(f64::sqrt)
}

#[test]
fn estimates_carry_the_configured_noise_per_look() {
    // A pepper the home cameras see (in front of the gripper's palm camera).
    let scene = common::bare_scene(&[[0.9, 0.2, 0.5]], common::bell());
    let truth = scene.peppers[0].pose.translation.vector;
    let world = Arc::new(Mutex::new(common::world(scene)));
    let noise = NoiseModel::default();
    let mut perceiver = NoisyPerceiver::new(world, noise, 3);
    let coarse = spread(&mut perceiver, Stage::Scan, truth);
    let fine = spread(&mut perceiver, Stage::Fine, truth);
    for i in 0..3 {
        assert!(
            (coarse[i] / noise.coarse_position - 1.0).abs() < 0.15,
            "coarse {coarse:?}"
        );
        assert!(
            (fine[i] / noise.fine_position - 1.0).abs() < 0.15,
            "fine {fine:?}"
        );
    }
}

#[test]
fn only_hanging_peppers_in_view_are_reported_with_the_plant() {
    let config = SceneConfig {
        peppers: 3,
        ..SceneConfig::default()
    };
    let scene = Scene::generate(&config, 4).unwrap();
    let (stems, branches) = (scene.stems.len(), scene.branches.len());
    let world = Arc::new(Mutex::new(common::world(scene)));
    let mut perceiver = NoisyPerceiver::new(world.clone(), NoiseModel::default(), 1);
    let seen = perceiver.perceive(Stage::Scan).unwrap();
    assert!(seen.estimates.len() <= 3);
    let plant = seen.obstacles.expect("the plant is reported");
    assert_eq!(plant.len(), stems + branches);
    // Branches come whole, shifted by the look's noise.
    let w = world.lock().unwrap();
    for (branch, reported) in w.scene().branches.iter().zip(&plant[stems..]) {
        let full = (nalgebra::Point3::from(branch.to) - nalgebra::Point3::from(branch.from)).norm();
        let kept = (reported.to - reported.from).norm();
        assert!((full - kept).abs() < 1e-9, "{full} {kept}");
        assert!((nalgebra::Point3::from(branch.to) - reported.to).norm() < 0.06);
    }
    // With no camera (the arms' palm cameras always exist on this rig) nothing far behind the
    // robot is ever seen: every estimate lies within the cameras' 0.5 m range.
    for e in &seen.estimates {
        let near = (0..2).any(|a| {
            w.camera_pose(a)
                .is_some_and(|c| (c.translation.vector - e.centre.coords).norm() < 0.6)
        });
        assert!(near, "{:?}", e.centre);
    }
}
