//! Perception replaced by the simulator's ground truth plus Gaussian noise (the paper's
//! simulation: coarse position sigma 1 cm, orientation sigma 0.01 rad), for campaigns that
//! measure grasping, cutting and planning apart from the segmenter.
//!
//! A pepper is seen when its centre lies in front of a palm camera, inside the image and the
//! D405's depth range (leaves do not hide it); the pre-cut look sees a pepper when its cut
//! point lies there. Each estimate is the true pepper moved rigidly by
//! the noise: the centre, the cut point (the middle of the peduncle's centreline) and the
//! peduncle's top shift together, the axis turns by a small random rotation, and the true shape
//! stands for the fit. Stems and branches are reported too, whole, each shifted by noise of the
//! same size. What the real pipeline can lack can be taken away: the plant, and (at a chosen
//! rate) the peduncle.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use vader_core::harvest::{Perceiver, Perception, PerceptionError, PlantObstacle, Stage};
use vader_core::perception::pose::PepperEstimate;
use vader_core::superellipsoid::Superellipsoid;

use crate::sim::{PepperState, SharedWorld};

/// The noise of each look.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseModel {
    /// Position sigma of the scan's estimates, per axis, m (the paper: 0.01).
    pub coarse_position: f64,
    /// Rotation sigma of the scan's estimates, per axis, rad (the paper: 0.01).
    pub coarse_rotation: f64,
    /// Position sigma of the pre-grasp estimates, per axis, m. The paper gives none; 2 mm is
    /// what the real pipeline reaches at pre-grasp on simulated frames (median centre error
    /// 1.5 mm in tests/tests/pose_accuracy.rs), and `--perception full` measures the real thing.
    pub fine_position: f64,
    /// Rotation sigma of the pre-grasp estimates, per axis, rad.
    pub fine_rotation: f64,
    /// Whether stems and branches are reported (the real segmenter has no class for them).
    pub plant: bool,
    /// The share of looks that miss a pepper's peduncle, 0..1: its estimate has no cut point.
    pub peduncle_miss_rate: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            coarse_position: 0.01,
            coarse_rotation: 0.01,
            fine_position: 0.002,
            fine_rotation: 0.02,
            plant: true,
            peduncle_miss_rate: 0.0,
        }
    }
}

/// What the noise is added to: a pepper as it hangs.
struct Truth {
    pose: Isometry3<f64>,
    shape: Superellipsoid,
    cut: Point3<f64>,
    top: Point3<f64>,
}

/// Ground truth with noise, behind the [`Perceiver`] trait.
pub struct NoisyPerceiver {
    world: SharedWorld,
    noise: NoiseModel,
    rng: Pcg64Mcg,
}

impl NoisyPerceiver {
    /// A perceiver reading `world`, drawing noise from `seed`.
    pub fn new(world: SharedWorld, noise: NoiseModel, seed: u64) -> Self {
        NoisyPerceiver {
            world,
            noise,
            rng: Pcg64Mcg::seed_from_u64(seed),
        }
    }

    fn gaussian(&mut self, sigma: f64) -> Vector3<f64> {
        match Normal::new(0.0, sigma) {
            Ok(n) => Vector3::from_fn(|_, _| n.sample(&mut self.rng)),
            Err(_) => Vector3::zeros(),
        }
    }
}

impl Perceiver for NoisyPerceiver {
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError> {
        let (sigma_p, sigma_r) = match stage {
            Stage::Scan => (self.noise.coarse_position, self.noise.coarse_rotation),
            Stage::Fine | Stage::PreCut => (self.noise.fine_position, self.noise.fine_rotation),
        };
        let (mut plant, truths): (Vec<PlantObstacle>, Vec<Truth>) = {
            let world = self.world.lock().unwrap_or_else(|p| p.into_inner());
            let camera = &world.rig().config.camera;
            let k = vader_core::camera::Intrinsics::from(camera);
            let eyes: Vec<_> = (0..world.rig().arms.len())
                .filter_map(|arm| world.camera_pose(arm))
                .collect();
            let seen = |p: &Point3<f64>| {
                eyes.iter().any(|eye| {
                    let local = eye.inverse_transform_point(p);
                    local.z >= camera.min_depth
                        && local.z <= camera.max_depth
                        && k.project(&local).is_some_and(|px| {
                            (0.0..k.width as f64).contains(&px.x)
                                && (0.0..k.height as f64).contains(&px.y)
                        })
                })
            };
            let truths = world
                .scene()
                .peppers
                .iter()
                .zip(world.pepper_states())
                // On the plant: hanging, or held for the cut.
                .filter(|(_, state)| {
                    matches!(
                        state,
                        PepperState::Hanging | PepperState::HeldAttached { .. }
                    )
                })
                .filter_map(|(p, _)| {
                    // The middle of the centreline (between its two middle samples).
                    let stalk = p.peduncle_points();
                    let n = stalk.len();
                    let cut = Point3::from((stalk[(n - 1) / 2].coords + stalk[n / 2].coords) / 2.0);
                    // The pre-cut look is aimed at the peduncle, the others at the fruit.
                    let looked_at = match stage {
                        Stage::PreCut => cut,
                        Stage::Scan | Stage::Fine => p.centre(),
                    };
                    seen(&looked_at).then(|| Truth {
                        pose: p.pose,
                        shape: p.shape,
                        cut,
                        top: stalk[n - 1],
                    })
                })
                .collect();
            (world.scene().rigid_plant(), truths)
        };
        let estimates = truths
            .into_iter()
            .map(|truth| {
                let shift = self.gaussian(sigma_p);
                let turn = UnitQuaternion::from_scaled_axis(self.gaussian(sigma_r));
                let centre = Point3::from(truth.pose.translation.vector);
                let axis =
                    nalgebra::Unit::new_normalize(turn * (truth.pose.rotation * Vector3::z()));
                // Turning the axis about the centre carries the peduncle with it.
                let moved = |p: Point3<f64>| centre + shift + turn * (p - centre);
                // (No draw when nothing is missed, so the noise stream stays as it was.)
                let rate = self.noise.peduncle_miss_rate;
                let seen = rate <= 0.0 || self.rng.random::<f64>() >= rate;
                let mut e =
                    PepperEstimate::exact(centre + shift, axis, seen.then(|| moved(truth.cut)));
                e.peduncle_top = seen.then(|| moved(truth.top));
                let fitted = Isometry3::from_parts(
                    Translation3::from(e.centre.coords),
                    turn * truth.pose.rotation,
                );
                e.fitted = Some((truth.shape, fitted));
                e
            })
            .collect();
        for o in &mut plant {
            let shift = self.gaussian(sigma_p);
            o.from += shift;
            o.to += shift;
        }
        Ok(Perception {
            estimates,
            obstacles: self.noise.plant.then_some(plant),
            views: Vec::new(),
        })
    }
}
