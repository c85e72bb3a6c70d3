//! Simulation campaigns: many randomised trials of the whole harvest loop, headless in simulated
//! time (or through the HIL rig in real time), judged from the simulator's ground truth and
//! summed up like the paper's evaluation.

pub mod audit;
mod hil_trial;
pub mod map_truth;
pub mod noise;
pub mod run;
pub mod summary;
pub mod trial;
pub mod truth;

pub use audit::{CandidateAudit, CandidateTally};
pub use hil_trial::ServeError;
pub use map_truth::{CellTally, RodCount, RodTally};
pub use noise::{NoiseModel, NoisyPerceiver};
pub use run::{CampaignError, run_campaign, trial_seed};
pub use summary::{CampaignSummary, FailureCount, summarise, wilson_interval};
pub use trial::{
    PepperResult, PerceptionMode, TrialDevices, TrialError, TrialRecord, TrialSetup, Watch, Worker,
    judge, load_segmentation, run_alone, run_scene, run_trial, run_watched, unwatched,
};
pub use truth::{Oracle, Oracles};

/// Scenes of `peppers` fruit drawn as in the paper's simulation: x 0.82..1.05, y 0..0.5,
/// z 0.3..0.6 m, tilted up to 0.5 rad.
pub fn paper_scene(peppers: usize) -> crate::sim::SceneConfig {
    crate::sim::SceneConfig {
        peppers,
        region: vader_core::robot::rig::WorkspaceConfig {
            min: [0.82, 0.0, 0.3],
            max: [1.05, 0.5, 0.6],
        },
        max_tilt: 0.5,
        ..crate::sim::SceneConfig::default()
    }
}
