//! Simulation campaigns: many randomised trials of the whole harvest loop, headless in simulated
//! time, judged from the simulator's ground truth and summed up like the paper's evaluation.

pub mod noise;
pub mod trial;

pub use noise::{NoiseModel, NoisyPerceiver};
pub use trial::{
    PepperResult, PerceptionMode, TrialRecord, TrialSetup, judge, run_alone, run_trial,
};
