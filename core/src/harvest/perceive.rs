//! Where the harvester's pepper estimates come from: a [`Perceiver`]. [`CameraPerceiver`] is the
//! real pipeline (palm-camera frames, segmentation, pose estimation); the simulator adds one that
//! reads the ground truth and adds the paper's noise, for campaigns that measure everything but
//! perception.

use std::sync::{Arc, Mutex};

use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::hal::{HalError, RgbdCamera, RgbdFrame};
use crate::perception::pose::{Observation, PepperEstimate, PoseOptions, estimate};
use crate::perception::segmentation::{FRUIT, PEDUNCLE};
use crate::perception::{Detection, Segmentation, SegmenterError};

/// Which look the harvester takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Stage {
    /// From home: every pepper in view, coarsely.
    Scan,
    /// From the pre-grasp poses, close to one target; every such look at one target is fused
    /// with the ones before it (until the next scan).
    Fine,
    /// From the cutter's pre-cut pose, a hand's breadth from the peduncle, with the fruit held:
    /// only this look's frames count, as the cut is aimed at what they see.
    PreCut,
}

/// One camera's frame and what was found on it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct View {
    /// The camera's name.
    pub camera: String,
    /// The colour and depth frame the look saw.
    pub frame: RgbdFrame,
    /// Fruit and peduncle detections on it.
    pub detections: Vec<Detection>,
}

/// A rigid part of the plant the arms must not touch (a stem or a branch), as a capsule in the
/// platform frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantObstacle {
    /// One end of its axis, m.
    pub from: Point3<f64>,
    /// The other end, m.
    pub to: Point3<f64>,
    /// Its radius, m.
    pub radius: f64,
}

/// How thick the branch assumed at a peduncle's top is, and how far back into the row, m.
const ASSUMED_BRANCH_RADIUS: f64 = 0.007;
const ASSUMED_BRANCH_LENGTH: f64 = 0.04;

/// Where the branch `target`'s peduncle hangs from must be, when nothing saw it: joining the
/// peduncle's top and leading back into the row (+x, towards the stems) for 4 cm, as thick as a
/// side shoot gets (7 mm). `None` when the peduncle's top is unknown.
pub fn assumed_branch(target: &PepperEstimate) -> Option<PlantObstacle> {
    let top = target.peduncle_top?;
    Some(PlantObstacle {
        from: top,
        to: top + nalgebra::Vector3::x() * ASSUMED_BRANCH_LENGTH,
        radius: ASSUMED_BRANCH_RADIUS,
    })
}

/// One look's result.
#[derive(Debug, Clone, Default)]
pub struct Perception {
    /// Every pepper estimated, platform frame.
    pub estimates: Vec<PepperEstimate>,
    /// Stems and branches seen, when the perceiver reports them (the planner avoids them).
    pub obstacles: Option<Vec<PlantObstacle>>,
    /// The frames behind them (empty for perceivers without cameras).
    pub views: Vec<Arc<View>>,
}

/// Why perception failed.
#[derive(Debug, Error)]
pub enum PerceptionError {
    /// A camera did not deliver.
    #[error("camera: {0}")]
    Camera(#[from] HalError),
    /// The segmenter failed.
    #[error("segmentation: {0}")]
    Segmentation(#[from] SegmenterError),
}

/// A source of pepper estimates.
pub trait Perceiver: Send {
    /// Looks now and estimates every pepper in view.
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError>;
}

/// What finds fruit, peduncles and stems on one frame, in [`Segmentation`]'s classes: the
/// segmentation models in the product. It sees the whole frame (not only its colour) so that a
/// campaign's measuring aids can stand in for it from a simulated frame's labels.
pub trait Detector: Send {
    /// The detections on `frame`.
    fn detect(&mut self, frame: &RgbdFrame) -> Result<Vec<Detection>, SegmenterError>;
}

/// The models, shared (one loaded set serves many runs), on each frame's colour.
impl Detector for Arc<Mutex<Segmentation>> {
    fn detect(&mut self, frame: &RgbdFrame) -> Result<Vec<Detection>, SegmenterError> {
        let k = frame.intrinsics;
        self.lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .segment(&frame.colour, k.width, k.height)
    }
}

/// The fine looks at one target fused at most: each brings two frames, and the estimate's
/// clustering and fit grow with the points.
const MAX_FUSED_LOOKS: usize = 4;

/// The real pipeline: every palm camera captures, the detector (the segmentation models)
/// finds fruit and peduncles, and the pose estimator fuses both cameras' clouds into pepper
/// estimates. The fine looks since the last scan are fused too (the frames carry their camera
/// poses, so their clouds meet in the platform frame): a look again from another viewpoint adds
/// what the first one missed.
pub struct CameraPerceiver {
    cameras: Vec<Box<dyn RgbdCamera>>,
    detector: Box<dyn Detector>,
    options: PoseOptions,
    /// The views of the fine looks since the last scan, oldest first.
    fine_views: Vec<Arc<View>>,
}

impl CameraPerceiver {
    /// Perception on `cameras` with `detector` (the shared models,
    /// `Arc<Mutex<Segmentation>>`, in the product) and the pose estimator's `options`.
    pub fn new(
        cameras: Vec<Box<dyn RgbdCamera>>,
        detector: impl Detector + 'static,
        options: PoseOptions,
    ) -> Self {
        CameraPerceiver {
            cameras,
            detector: Box::new(detector),
            options,
            fine_views: Vec::new(),
        }
    }
}

impl Perceiver for CameraPerceiver {
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError> {
        let mut views = Vec::with_capacity(self.cameras.len());
        for camera in &mut self.cameras {
            let frame = camera.capture()?;
            let detections = self.detector.detect(&frame)?;
            views.push(Arc::new(View {
                camera: camera.name().to_string(),
                frame,
                detections,
            }));
        }
        let earlier = match stage {
            Stage::Scan => {
                self.fine_views.clear();
                0
            }
            Stage::Fine => {
                let keep = (MAX_FUSED_LOOKS - 1) * self.cameras.len();
                let drop = self.fine_views.len().saturating_sub(keep);
                self.fine_views.drain(..drop);
                self.fine_views.extend(views.iter().cloned());
                self.fine_views.len() - views.len()
            }
            Stage::PreCut => 0,
        };
        let fused = &self.fine_views[..earlier];
        let observations: Vec<Observation> = fused
            .iter()
            .chain(&views)
            .map(|v| Observation {
                frame: &v.frame,
                detections: &v.detections,
                fruit_class: FRUIT,
                peduncle_class: PEDUNCLE,
            })
            .collect();
        Ok(Perception {
            estimates: estimate(&observations, &self.options),
            obstacles: None,
            views,
        })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Vector3};

    use super::*;

    #[test]
    fn the_assumed_branch_leaves_the_peduncle_top_into_the_row() {
        let mut e = PepperEstimate::exact(
            Point3::new(0.9, 0.25, 0.45),
            Vector3::z_axis(),
            Some(Point3::new(0.9, 0.25, 0.51)),
        );
        assert_eq!(assumed_branch(&e), None, "no top, no assumption");
        let top = Point3::new(0.9, 0.25, 0.53);
        e.peduncle_top = Some(top);
        let branch = assumed_branch(&e).unwrap();
        assert_eq!(branch.from, top);
        let along = branch.to - branch.from;
        assert!(
            along.x > 0.0 && along.y == 0.0 && along.z == 0.0,
            "{along:?}"
        );
        // Its surface stays clear of a cut at the middle of a 3 cm peduncle (1.5 cm below the
        // top) for jaws 12 mm thick, so only short stalks push the cut lower.
        assert!(branch.radius + 0.006 < 0.015);
    }
}
