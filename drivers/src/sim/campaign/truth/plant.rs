//! The plant map's rung of the ladder: every look reports the simulator's true stems and
//! branches, whole and where they are, as noise mode does without its noise. The harvester then
//! plans around them (from the close look on, as it does any plant a perceiver reports) in
//! place of the perceived plant and the branches it would assume.

use vader_core::harvest::{Perceiver, Perception, PerceptionError, Stage};

use crate::sim::SharedWorld;

/// A perceiver whose looks report the true plant.
pub struct TruePlant {
    inner: Box<dyn Perceiver>,
    world: SharedWorld,
}

impl TruePlant {
    /// Wraps `inner`, reading the plant from `world`.
    pub fn new(inner: Box<dyn Perceiver>, world: SharedWorld) -> TruePlant {
        TruePlant { inner, world }
    }
}

impl Perceiver for TruePlant {
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError> {
        let mut perception = self.inner.perceive(stage)?;
        let world = self.world.lock().unwrap_or_else(|p| p.into_inner());
        perception.obstacles = Some(world.scene().rigid_plant());
        Ok(perception)
    }
}
