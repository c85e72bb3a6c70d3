//! A campaign's figures from its trial records: harvest success (final and by the first
//! attempt) with 95 % confidence intervals, looks, retries, cut corrections and help requests,
//! mean cycle time and its split, failure modes with counts, overall and per attempt.

use serde::{Deserialize, Serialize};
use vader_core::harvest::{Failure, PhaseTimes};

use super::audit::CandidateTally;
use super::map_truth::{CellTally, RodTally};
use super::trial::TrialRecord;

/// How often one failure happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureCount {
    /// The failure.
    pub failure: Failure,
    /// Its name.
    pub label: String,
    /// Peppers it ended.
    pub count: usize,
}

/// What the peppers' n-th attempts came to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttemptSummary {
    /// Which attempt, from 1.
    pub attempt: usize,
    /// Peppers that had it.
    pub made: usize,
    /// ... that it harvested.
    pub harvested: usize,
    /// How the others failed, most frequent first.
    pub failures: Vec<FailureCount>,
}

/// `failures` counted per class, most frequent first, without the empty ones.
fn count(failures: &[Failure]) -> Vec<FailureCount> {
    count_as(failures, |f| f)
}

/// `failures` counted in the paper's taxonomy ([`Failure::paper_class`]).
fn count_paper(failures: &[Failure]) -> Vec<FailureCount> {
    count_as(failures, |f| f.paper_class())
}

/// `failures` counted per `class` of each, most frequent first (ties in report order),
/// without the empty ones.
fn count_as(failures: &[Failure], class: impl Fn(Failure) -> Failure) -> Vec<FailureCount> {
    let mut counts: Vec<FailureCount> = Failure::ALL
        .iter()
        .map(|f| FailureCount {
            failure: *f,
            label: f.label().to_string(),
            count: failures.iter().filter(|g| class(**g) == *f).count(),
        })
        .filter(|c| c.count > 0)
        .collect();
    counts.sort_by_key(|f| std::cmp::Reverse(f.count));
    counts
}

/// A campaign summed up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignSummary {
    /// Trials run.
    pub trials: usize,
    /// Peppers in all their scenes.
    pub peppers: usize,
    /// Peppers that ended in the bin.
    pub successes: usize,
    /// `successes / peppers`.
    pub success_rate: f64,
    /// Wilson score 95 % interval of the success rate.
    pub success_interval: [f64; 2],
    /// Peppers harvested by their first attempt.
    #[serde(default)]
    pub first_attempt_successes: usize,
    /// `first_attempt_successes / peppers`.
    #[serde(default)]
    pub first_attempt_rate: f64,
    /// Its Wilson score 95 % interval.
    #[serde(default)]
    pub first_attempt_interval: [f64; 2],
    /// Mean looks from the pre-grasp views per attempted pepper.
    #[serde(default)]
    pub mean_looks: f64,
    /// Attempts after the first, over all peppers.
    #[serde(default)]
    pub retries: usize,
    /// Cuts the pre-cut look moved.
    #[serde(default)]
    pub corrections: usize,
    /// Times the harvester asked the operator for help.
    #[serde(default)]
    pub help_requests: usize,
    /// `help_requests / peppers`.
    #[serde(default)]
    pub help_rate: f64,
    /// What each attempt (first, second, ...) came to.
    #[serde(default)]
    pub by_attempt: Vec<AttemptSummary>,
    /// Mean cycle time of the harvested peppers, s.
    pub mean_cycle: f64,
    /// Its split (perception and planning in wall-clock seconds on the machine that ran it).
    pub mean_times: PhaseTimes,
    /// The longest perception and planning time of one harvested cycle, s.
    pub max_compute: f64,
    /// Failures, most frequent first.
    pub failures: Vec<FailureCount>,
    /// The same failures in the paper's taxonomy, most frequent first.
    #[serde(default)]
    pub paper_failures: Vec<FailureCount>,
    /// Simulated time of all trials, s.
    pub sim_time: f64,
    /// Wall-clock time of all trials added up, s.
    pub trial_wall_time: f64,
    /// Full perception: the candidate checks repeated against the true plant.
    #[serde(default)]
    pub candidates: CandidateTally,
    /// Full perception: what the perceived plant's cells lay on, over every look.
    #[serde(default)]
    pub cells: CellTally,
    /// Full perception: how much of the rods at peduncle tops lay on the true plant.
    #[serde(default)]
    pub rods: RodTally,
}

/// The Wilson score interval of `successes` out of `n` at the 95 % level.
pub fn wilson_interval(successes: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054;
    let n = n as f64;
    let p = successes as f64 / n;
    let denominator = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denominator;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denominator;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Sums up `records`.
pub fn summarise(records: &[TrialRecord]) -> CampaignSummary {
    let peppers: Vec<_> = records.iter().flat_map(|r| &r.peppers).collect();
    let successes = peppers.iter().filter(|p| p.harvested).count();
    let times: Vec<PhaseTimes> = peppers.iter().filter_map(|p| p.times).collect();
    let n = times.len().max(1) as f64;
    let mean = |f: fn(&PhaseTimes) -> f64| times.iter().map(f).sum::<f64>() / n;
    let mean_times = PhaseTimes {
        perception_planning: mean(|t| t.perception_planning),
        scan: mean(|t| t.scan),
        approach: mean(|t| t.approach),
        cut: mean(|t| t.cut),
        storage: mean(|t| t.storage),
    };
    let ended: Vec<Failure> = peppers.iter().filter_map(|p| p.failure).collect();
    let failures = count(&ended);
    let paper_failures = count_paper(&ended);
    let most = peppers.iter().map(|p| p.attempts).max().unwrap_or(0);
    let by_attempt = (1..=most)
        .map(|n| {
            let outcomes: Vec<Option<Failure>> = peppers
                .iter()
                .filter_map(|p| p.attempt_failures.get(n - 1).copied())
                .collect();
            AttemptSummary {
                attempt: n,
                made: outcomes.len(),
                harvested: outcomes.iter().filter(|o| o.is_none()).count(),
                failures: count(&outcomes.iter().flatten().copied().collect::<Vec<_>>()),
            }
        })
        .collect();
    let attempted: Vec<_> = peppers.iter().filter(|p| p.attempts > 0).collect();
    let first = peppers.iter().filter(|p| p.first_attempt()).count();
    let help_requests = peppers.iter().map(|p| p.help_requests).sum();
    let share = |n: usize| n as f64 / peppers.len().max(1) as f64;
    CampaignSummary {
        trials: records.len(),
        peppers: peppers.len(),
        successes,
        success_rate: share(successes),
        success_interval: wilson_interval(successes, peppers.len()),
        first_attempt_successes: first,
        first_attempt_rate: share(first),
        first_attempt_interval: wilson_interval(first, peppers.len()),
        mean_looks: attempted.iter().map(|p| p.looks).sum::<usize>() as f64
            / attempted.len().max(1) as f64,
        retries: peppers.iter().map(|p| p.attempts.saturating_sub(1)).sum(),
        corrections: peppers.iter().map(|p| p.corrections).sum(),
        help_requests,
        help_rate: share(help_requests),
        by_attempt,
        mean_cycle: mean_times.total(),
        mean_times,
        max_compute: times
            .iter()
            .map(|t| t.perception_planning)
            .fold(0.0, f64::max),
        failures,
        paper_failures,
        sim_time: records.iter().map(|r| r.sim_time).sum(),
        trial_wall_time: records.iter().map(|r| r.wall_time).sum(),
        candidates: records
            .iter()
            .fold(CandidateTally::default(), |mut all, r| {
                all.add(&r.candidates);
                all
            }),
        cells: records.iter().fold(CellTally::default(), |mut all, r| {
            all.add(&r.cells);
            all
        }),
        rods: records.iter().fold(RodTally::default(), |mut all, r| {
            all.add(&r.rods);
            all
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::campaign::trial::PepperResult;

    /// A pepper that ended with `failure` (harvested when `None`) after one attempt.
    fn pepper(index: usize, failure: Option<Failure>) -> PepperResult {
        PepperResult {
            index,
            centre: [0.9, 0.2, 0.45],
            harvested: failure.is_none(),
            failure,
            detail: String::new(),
            phase: None,
            times: failure.is_none().then(PhaseTimes::default),
            attempts: 1,
            attempt_failures: vec![failure],
            looks: 1,
            corrections: 0,
            help_requests: 0,
        }
    }

    #[test]
    fn failures_are_counted_as_they_happened_and_in_the_papers_taxonomy() {
        let ends = [
            Some(Failure::LineBlocked),
            Some(Failure::PlanningTimeout),
            Some(Failure::LineBlocked),
            Some(Failure::LostOnCloseLook),
            Some(Failure::CutterOffset),
            None,
        ];
        let record = TrialRecord {
            trial: 0,
            seed: 1,
            peppers: ends
                .iter()
                .enumerate()
                .map(|(i, f)| pepper(i, *f))
                .collect(),
            cycles: ends.len(),
            sim_time: 1.0,
            wall_time: 1.0,
            reason: String::new(),
            candidates: CandidateTally::default(),
            cells: CellTally::default(),
            rods: RodTally::default(),
        };
        let s = summarise(&[record]);
        let counted = |counts: &[FailureCount]| -> Vec<(Failure, usize)> {
            counts.iter().map(|c| (c.failure, c.count)).collect()
        };
        // Most frequent first; ties in report order.
        assert_eq!(
            counted(&s.failures),
            vec![
                (Failure::LineBlocked, 2),
                (Failure::CutterOffset, 1),
                (Failure::PlanningTimeout, 1),
                (Failure::LostOnCloseLook, 1),
            ]
        );
        assert_eq!(
            counted(&s.paper_failures),
            vec![
                (Failure::PlanningTimeout, 3),
                (Failure::CutterOffset, 1),
                (Failure::PoseOutOfWorkspace, 1),
            ]
        );
        assert_eq!(s.paper_failures[0].label, "planning timeout");
        assert_eq!(s.successes, 1);
    }

    #[test]
    fn wilson_matches_the_textbook_values() {
        // 92 of 100: the interval is about 0.850..0.959.
        let [lo, hi] = wilson_interval(92, 100);
        assert!(
            (lo - 0.850).abs() < 0.001 && (hi - 0.959).abs() < 0.001,
            "{lo} {hi}"
        );
        // All successes still leave room below 1.
        let [lo, hi] = wilson_interval(10, 10);
        assert!(lo < 0.73 && lo > 0.68 && hi > 1.0 - 1e-12, "{lo} {hi}");
        assert_eq!(wilson_interval(0, 0), [0.0, 1.0]);
    }
}
