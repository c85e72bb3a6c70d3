//! Many trials at once: each job thread takes the next trial number, runs it on its own
//! renderer and models, and the records come back in trial order. Trial seeds come from the
//! campaign seed, so any trial replays alone from the seed in its record.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use super::trial::{TrialError, TrialRecord, TrialSetup, Watch, Worker, run_watched};

/// The first trial of a campaign that could not be run, and why.
#[derive(Debug, thiserror::Error)]
#[error("trial {trial}: {source}")]
pub struct CampaignError {
    /// Its number in the campaign, from 0.
    pub trial: usize,
    /// What stopped it from running.
    #[source]
    pub source: TrialError,
}
use crate::sim::{GOLDEN_GAMMA, splitmix};

/// The seed of trial `trial` of a campaign seeded `seed` (SplitMix64 of the pair: neighbouring
/// trials get unrelated scenes and noise).
pub fn trial_seed(seed: u64, trial: usize) -> u64 {
    splitmix(
        seed.wrapping_mul(GOLDEN_GAMMA)
            .wrapping_add(trial as u64)
            .wrapping_add(GOLDEN_GAMMA),
    )
}

/// Runs `trials` trials on `jobs` threads, each publishing where `watch` says, calling `done`
/// with each record and the number finished so far. The first trial that cannot be set up stops
/// the campaign with its error. Once `stop` is set no trial starts; the ones running finish
/// (seconds each), and the records are those of the trials finished.
pub fn run_campaign(
    setup: &TrialSetup,
    trials: usize,
    seed: u64,
    jobs: usize,
    stop: &AtomicBool,
    watch: &Watch<'_>,
    done: &(dyn Fn(&TrialRecord, usize) + Sync),
) -> Result<Vec<TrialRecord>, CampaignError> {
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let records = Mutex::new(Vec::with_capacity(trials));
    let error = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, trials.max(1)) {
            scope.spawn(|| {
                let mut worker = Worker::default();
                loop {
                    let trial = next.fetch_add(1, Ordering::Relaxed);
                    if trial >= trials
                        || stop.load(Ordering::SeqCst)
                        || error.lock().is_ok_and(|e| e.is_some())
                    {
                        return;
                    }
                    let seed = trial_seed(seed, trial);
                    match run_watched(setup, trial, seed, &mut worker, watch) {
                        Ok(record) => {
                            done(&record, finished.fetch_add(1, Ordering::Relaxed) + 1);
                            if let Ok(mut r) = records.lock() {
                                r.push(record);
                            }
                        }
                        Err(e) => {
                            if let Ok(mut slot) = error.lock() {
                                slot.get_or_insert(CampaignError { trial, source: e });
                            }
                            return;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    let mut records = records.into_inner().unwrap_or_else(|p| p.into_inner());
    records.sort_by_key(|r| r.trial);
    Ok(records)
}
