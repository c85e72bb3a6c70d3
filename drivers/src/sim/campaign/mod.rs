//! Simulation campaigns: many randomised trials of the whole harvest loop, headless in simulated
//! time, judged from the simulator's ground truth and summed up like the paper's evaluation.

pub mod noise;
pub mod run;
pub mod summary;
pub mod trial;

pub use noise::{NoiseModel, NoisyPerceiver};
pub use run::{run_campaign, trial_seed};
pub use summary::{CampaignSummary, FailureCount, summarise, wilson_interval};
pub use trial::{
    PepperResult, PerceptionMode, TrialRecord, TrialSetup, Worker, judge, run_alone, run_scene,
    run_trial,
};
