//! One arm's configuration space, the other arms held still: validity of configurations and of
//! straight joint-space segments, and the paper's weighted distance.

use nalgebra::Point3;

use super::{Endpoint, PlanningError};
use crate::collision::CollisionWorld;
use crate::robot::{Joints, Rig, RigArm};

/// The configuration space of arm `arm` of a rig, with every other arm fixed where it stands.
pub struct ArmSpace<'a> {
    arm: &'a RigArm,
    index: usize,
    world: &'a CollisionWorld,
    configuration: Vec<Joints>,
    clearance: f64,
}

impl<'a> ArmSpace<'a> {
    /// The space of arm `index`, the arms standing at `configuration` (one entry per arm; the
    /// planned arm's entry is ignored), keeping `clearance` m from everything.
    pub fn new(
        rig: &'a Rig,
        world: &'a CollisionWorld,
        index: usize,
        configuration: &[Joints],
        clearance: f64,
    ) -> Result<Self, PlanningError> {
        let arm = rig.arms.get(index).ok_or(PlanningError::NoArm(index))?;
        if configuration.len() != rig.arms.len() {
            return Err(PlanningError::NoArm(index));
        }
        Ok(ArmSpace {
            arm,
            index,
            world,
            configuration: configuration.to_vec(),
            clearance,
        })
    }

    /// The planned arm.
    pub fn arm(&self) -> &RigArm {
        self.arm
    }

    /// Every arm's configuration with the planned arm at `q`.
    pub fn with(&self, q: &Joints) -> Vec<Joints> {
        let mut all = self.configuration.clone();
        all[self.index] = *q;
        all
    }

    /// Whether `q` is within limits and free of collision.
    pub fn is_free(&self, q: &Joints) -> bool {
        self.arm.model.within_limits(q) && self.world.is_free(&self.with(q))
    }

    /// Whether the straight joint-space segment from `a` to `b` keeps the clearance throughout
    /// (the collision world's exact check: no obstacle, however thin, is skipped).
    pub fn segment_free(&self, a: &Joints, b: &Joints) -> bool {
        self.world
            .check_motion(&self.with(a), &self.with(b), self.clearance)
            .is_free()
    }

    /// The tool centre point's position, platform frame.
    pub fn tool_position(&self, q: &Joints) -> Point3<f64> {
        Point3::from(self.arm.tcp_pose(q).translation.vector)
    }

    /// Checks a start or goal: finite, within limits, free.
    pub fn check_endpoint(&self, q: &Joints, name: Endpoint) -> Result<(), PlanningError> {
        if !q.iter().all(|v| v.is_finite()) {
            return Err(PlanningError::NonFinite(name));
        }
        if !self.arm.model.within_limits(q) {
            return Err(PlanningError::OutOfLimits(name));
        }
        if !self.world.is_free(&self.with(q)) {
            return Err(PlanningError::InCollision(name));
        }
        Ok(())
    }
}
