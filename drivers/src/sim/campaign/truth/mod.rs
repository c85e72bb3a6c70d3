//! The truth ladder's oracles: measuring aids that stand the simulator's truth in for one stage
//! of the real pipeline each, so a campaign can tell which stage costs the harvest its points
//! (as driving and manipulation stacks report each module's cost with perfect detections,
//! poses or maps on the same scenes).
//!
//! Each oracle replaces its stage's output and nothing else, and they combine:
//! - [`Oracle::Depth`]: the D405's depth without its noise and edge dropouts (its range and
//!   quantisation kept), from the rendered true depth ([`depth`]);
//! - [`Oracle::FruitMasks`], [`Oracle::PeduncleMasks`], [`Oracle::StemMasks`]: the model's
//!   detections of that class replaced by the frame's true visible pixels of it, one detection
//!   per pepper (stems: one for the frame) ([`masks`]);
//! - [`Oracle::CoarsePose`], [`Oracle::FinePose`]: the fruit's centre, axis and shape of the
//!   scan's (coarse) or the close looks' (fine and pre-cut) estimates made true, the peduncle the
//!   look saw kept ([`pose`]);
//! - [`Oracle::Plant`]: the true stems and branches handed to the planner in place of the
//!   perceived plant and the assumed branches ([`plant`]).
//!
//! None of this reaches the product: with no oracle on, a trial's cameras hand the pipeline
//! frames stripped of their labels ([`depth::WithoutTruth`]), so nothing in the product path can
//! read them, and the honest figure is always the one without oracles.

pub mod depth;
pub mod masks;
pub mod plant;
pub mod pose;

use serde::{Deserialize, Serialize};

pub use depth::{TrueDepth, WithoutTruth};
pub use masks::{TruthMasks, true_stem_detection};
pub use plant::TruePlant;
pub use pose::TruePose;

/// One stage the simulator's truth can stand in for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Oracle {
    /// Depth without the D405's noise.
    Depth,
    /// The true fruit masks.
    FruitMasks,
    /// The true peduncle masks.
    PeduncleMasks,
    /// The true stem and branch masks.
    StemMasks,
    /// The true fruit pose in the close looks' estimates.
    FinePose,
    /// The true fruit pose in the scan's estimates.
    CoarsePose,
    /// The true plant in the planning world.
    Plant,
}

impl Oracle {
    /// Every oracle in pipeline order, from the sensor to the planner: the default ladder adds
    /// them one at a time in this order, so each rung is that stage's cost once everything
    /// before it is perfect.
    pub const LADDER: [Oracle; 7] = [
        Oracle::Depth,
        Oracle::FruitMasks,
        Oracle::PeduncleMasks,
        Oracle::StemMasks,
        Oracle::FinePose,
        Oracle::CoarsePose,
        Oracle::Plant,
    ];

    /// Its name on the command line and in reports.
    pub fn label(self) -> &'static str {
        match self {
            Oracle::Depth => "depth",
            Oracle::FruitMasks => "fruit-masks",
            Oracle::PeduncleMasks => "peduncle-masks",
            Oracle::StemMasks => "stem-masks",
            Oracle::FinePose => "fine-pose",
            Oracle::CoarsePose => "coarse-pose",
            Oracle::Plant => "plant",
        }
    }

    /// The oracle named `label` ([`Oracle::label`]).
    pub fn from_label(label: &str) -> Option<Oracle> {
        Oracle::LADDER.into_iter().find(|o| o.label() == label)
    }

    /// What it stands in, in words.
    pub fn describe(self) -> &'static str {
        match self {
            Oracle::Depth => "depth without noise",
            Oracle::FruitMasks => "true fruit masks",
            Oracle::PeduncleMasks => "true peduncle masks",
            Oracle::StemMasks => "true stem masks",
            Oracle::FinePose => "true fine fruit pose",
            Oracle::CoarsePose => "true coarse fruit pose",
            Oracle::Plant => "true plant",
        }
    }
}

/// Which oracles are on (none in the product).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Oracles {
    /// [`Oracle::Depth`].
    pub depth: bool,
    /// [`Oracle::FruitMasks`].
    pub fruit_masks: bool,
    /// [`Oracle::PeduncleMasks`].
    pub peduncle_masks: bool,
    /// [`Oracle::StemMasks`].
    pub stem_masks: bool,
    /// [`Oracle::FinePose`].
    pub fine_pose: bool,
    /// [`Oracle::CoarsePose`].
    pub coarse_pose: bool,
    /// [`Oracle::Plant`].
    pub plant: bool,
}

impl Oracles {
    /// None: the product.
    pub const NONE: Oracles = Oracles {
        depth: false,
        fruit_masks: false,
        peduncle_masks: false,
        stem_masks: false,
        fine_pose: false,
        coarse_pose: false,
        plant: false,
    };

    /// The oracles in `list`.
    pub fn of(list: &[Oracle]) -> Oracles {
        let mut o = Oracles::NONE;
        for &oracle in list {
            *o.flag(oracle) = true;
        }
        o
    }

    fn flag(&mut self, oracle: Oracle) -> &mut bool {
        match oracle {
            Oracle::Depth => &mut self.depth,
            Oracle::FruitMasks => &mut self.fruit_masks,
            Oracle::PeduncleMasks => &mut self.peduncle_masks,
            Oracle::StemMasks => &mut self.stem_masks,
            Oracle::FinePose => &mut self.fine_pose,
            Oracle::CoarsePose => &mut self.coarse_pose,
            Oracle::Plant => &mut self.plant,
        }
    }

    /// Whether `oracle` is on.
    pub fn has(&self, oracle: Oracle) -> bool {
        let mut copy = *self;
        *copy.flag(oracle)
    }

    /// The oracles on, in pipeline order.
    pub fn list(&self) -> Vec<Oracle> {
        Oracle::LADDER
            .into_iter()
            .filter(|o| self.has(*o))
            .collect()
    }

    /// Whether any is on (the trial is a measurement, not the product).
    pub fn any(&self) -> bool {
        *self != Oracles::NONE
    }

    /// Whether the pipeline must be handed frames that keep their labels (the mask oracles read
    /// them after the camera).
    pub fn reads_labels(&self) -> bool {
        self.fruit_masks || self.peduncle_masks || self.stem_masks
    }

    /// The oracles on, in words (`"true fruit masks, true plant"`); empty for none.
    pub fn describe(&self) -> String {
        self.list()
            .iter()
            .map(|o| o.describe())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_oracle_sets_its_own_flag_only() {
        for oracle in Oracle::LADDER {
            let one = Oracles::of(&[oracle]);
            assert_eq!(one.list(), vec![oracle]);
            assert!(one.any());
            for other in Oracle::LADDER.into_iter().filter(|o| *o != oracle) {
                assert!(!one.has(other), "{oracle:?} set {other:?}");
            }
        }
        assert!(!Oracles::NONE.any());
        assert_eq!(Oracles::of(&Oracle::LADDER).list(), Oracle::LADDER.to_vec());
        let labels: std::collections::HashSet<_> =
            Oracle::LADDER.iter().map(|o| o.label()).collect();
        assert_eq!(labels.len(), Oracle::LADDER.len(), "labels are distinct");
        for oracle in Oracle::LADDER {
            assert_eq!(Oracle::from_label(oracle.label()), Some(oracle));
        }
        assert_eq!(Oracle::from_label("masks"), None);
    }
}
