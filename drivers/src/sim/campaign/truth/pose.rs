//! The pose estimator's rungs of the ladder: each estimate's fruit made the true fruit it is of
//! (centre, axis and shape), on the scan's looks (the coarse pose), on the close looks (the
//! fine pose: the pre-grasp and pre-cut looks), or both. What the looks found of the peduncle
//! stays theirs: its centroid is projected onto the true axis for the cut point, as the
//! estimator projects it onto its own, and the stalk's top is kept. An estimate that is of no
//! pepper on the plant (nothing within [`MATCH_DISTANCE`]) is left as the look made it.

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use vader_core::harvest::{Perceiver, Perception, PerceptionError, Stage};
use vader_core::perception::pose::{PepperEstimate, coarse_frame};
use vader_core::superellipsoid::Superellipsoid;

use crate::sim::{PepperState, SharedWorld};

/// An estimate is of the pepper on the plant whose centre is nearest, when within this, m: a
/// coarse estimate strays up to a few centimetres, and peppers on one plant hang further apart.
pub const MATCH_DISTANCE: f64 = 0.06;

/// A perceiver whose estimates on the chosen looks carry the true fruit pose.
pub struct TruePose {
    inner: Box<dyn Perceiver>,
    world: SharedWorld,
    coarse: bool,
    fine: bool,
}

impl TruePose {
    /// Wraps `inner`, reading the truth from `world`: the scan's estimates made true when
    /// `coarse`, the close looks' when `fine`.
    pub fn new(inner: Box<dyn Perceiver>, world: SharedWorld, coarse: bool, fine: bool) -> Self {
        TruePose {
            inner,
            world,
            coarse,
            fine,
        }
    }
}

/// A pepper on the plant as it is now: its fruit's pose and shape.
struct TrueFruit {
    centre: Point3<f64>,
    axis: Unit<Vector3<f64>>,
    shape: Superellipsoid,
    /// The shape's frame: z along the fruit's axis.
    pose: Isometry3<f64>,
}

/// `estimate` with `truth`'s fruit: centre, axis and frame, the fitted shape, and the cut point
/// where the seen peduncle's centroid meets the true axis.
fn made_true(estimate: &mut PepperEstimate, truth: &TrueFruit) {
    estimate.centre = truth.centre;
    estimate.axis = truth.axis;
    estimate.pose = coarse_frame(&truth.centre, &truth.axis);
    estimate.fitted = Some((truth.shape, truth.pose));
    estimate.cut_point = estimate
        .peduncle
        .map(|p| truth.centre + truth.axis.into_inner() * (p - truth.centre).dot(&truth.axis));
}

impl Perceiver for TruePose {
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError> {
        let mut perception = self.inner.perceive(stage)?;
        let on = match stage {
            Stage::Scan => self.coarse,
            Stage::Fine | Stage::PreCut => self.fine,
        };
        if !on {
            return Ok(perception);
        }
        let fruit: Vec<TrueFruit> = {
            let world = self.world.lock().unwrap_or_else(|p| p.into_inner());
            world
                .scene()
                .peppers
                .iter()
                .zip(world.pepper_states())
                .filter(|(_, s)| {
                    matches!(s, PepperState::Hanging | PepperState::HeldAttached { .. })
                })
                .map(|(p, _)| TrueFruit {
                    centre: p.centre(),
                    axis: Unit::new_normalize(p.pose.rotation * Vector3::z()),
                    shape: p.shape,
                    pose: p.pose,
                })
                .collect()
        };
        for e in &mut perception.estimates {
            let nearest = fruit
                .iter()
                .map(|f| (f, (f.centre - e.centre).norm()))
                .filter(|(_, d)| *d <= MATCH_DISTANCE)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((truth, _)) = nearest {
                made_true(e, truth);
            }
        }
        Ok(perception)
    }
}
