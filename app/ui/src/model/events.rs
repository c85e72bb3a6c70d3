//! How the harvester's events change what the console shows: one function per event, each
//! saying what it changes (the queue, the feeds, the plan, the log).

use std::sync::Arc;
use std::time::Duration;

use nalgebra::Point3;
use vader_core::grasp::{Candidate, ToolRole};
use vader_core::hal::Seconds;
use vader_core::harvest::{
    Approval, Command, CycleRecord, Event, Failure, Outcome, Phase, PlantObstacle, Refusal,
    Skipped, Stage, View,
};
use vader_core::perception::pose::PepperEstimate;
use vader_core::planning::Schedule;
use vader_core::plant::LookUpdate;

use super::{
    AssumedBranches, CandidateSet, ConsoleModel, Feed, HelpNeeded, Look, PepperStatus,
    PerceivedPlant, ShownPlan, approval_label, role_slot,
};
use crate::flow::{Level, LogEntry, Source};

impl ConsoleModel {
    pub(super) fn apply_event(&mut self, event: Event) {
        match event {
            Event::Transition {
                at,
                from,
                to,
                reason,
                ..
            } => self.on_transition(at, from, to, reason),
            Event::Command {
                at,
                command,
                result,
            } => self.on_command(at, command, result),
            Event::Perceived {
                at,
                stage,
                estimates,
                views,
                compute,
            } => self.on_perceived(at, stage, estimates, views, compute),
            Event::Plant {
                at,
                cell,
                centres,
                stems,
                update,
            } => self.on_plant(
                at,
                PerceivedPlant {
                    at,
                    cell,
                    centres,
                    stems,
                },
                update,
            ),
            Event::Branches {
                assumed, bridged, ..
            } => self.on_branches(assumed, bridged),
            Event::Target {
                at,
                estimate,
                reason,
            } => self.on_target(at, estimate, reason),
            Event::Candidates {
                at,
                role,
                candidates,
                chosen,
                ..
            } => self.on_candidates(at, role, candidates, chosen),
            Event::Skipped { at, skipped } => self.on_skipped(at, skipped),
            Event::Planned {
                at,
                what,
                schedule,
                compute,
            } => self.on_planned(at, what, schedule, compute),
            Event::AwaitingApproval { at, what } => self.on_awaiting_approval(at, what),
            Event::Cycle(record) => self.on_cycle(record),
            Event::CutCorrected {
                at, shift, turned, ..
            } => self.on_cut_corrected(at, shift, turned),
            Event::NeedsHelp {
                at,
                centre,
                attempts,
                why,
                skip_at,
            } => self.on_needs_help(at, centre, attempts, why, skip_at),
            Event::Finished { at, reason } => self.on_finished(at, reason),
        }
    }

    /// A phase change: the timeline's next span, the end of an approval or help wait, and a log
    /// line.
    fn on_transition(&mut self, at: Seconds, from: Phase, to: Phase, reason: String) {
        self.enter(to, at);
        if from == Phase::AwaitingApproval {
            self.awaiting = None;
        }
        if from == Phase::NeedsHelp {
            self.help = None;
        }
        let level = if reason.contains(':') && to == Phase::Aborting {
            Level::Warn
        } else {
            Level::Info
        };
        self.push_log(LogEntry {
            at,
            level,
            source: Source::Harvester,
            text: format!("{from} -> {to}: {reason}"),
        });
    }

    /// An operator command, taken or refused with why.
    fn on_command(&mut self, at: Seconds, command: Command, result: Result<(), Refusal>) {
        let (level, text) = match result {
            Ok(()) => (Level::Info, format!("{command}: taken")),
            Err(why) => (Level::Warn, format!("{command}: refused: {why}")),
        };
        self.push_log(LogEntry {
            at,
            level,
            source: Source::Operator,
            text,
        });
    }

    /// A look: new peppers queued (scan looks only), the feeds it saw, and the look itself.
    fn on_perceived(
        &mut self,
        at: Seconds,
        stage: Stage,
        estimates: Vec<PepperEstimate>,
        views: Vec<Arc<View>>,
        compute: Duration,
    ) {
        if stage == Stage::Scan {
            for e in &estimates {
                let known = {
                    let c = self.in_row(&e.centre);
                    self.queue
                        .iter()
                        .any(|q| (q.centre - c).norm() < self.same_pepper)
                };
                if !known {
                    self.set_status(&e.centre, PepperStatus::Queued);
                }
            }
        }
        for view in &views {
            if let Some(slot) = self.camera_slot(&view.camera) {
                self.feeds[slot] = Some(Feed {
                    view: view.clone(),
                    stage: Some(stage),
                });
            }
        }
        self.push_log(LogEntry {
            at,
            level: Level::Info,
            source: Source::Perception,
            text: format!(
                "{stage:?} look: {} pepper(s) in {:.0} ms",
                estimates.len(),
                compute.as_secs_f64() * 1e3
            ),
        });
        self.look = Some(Look {
            stage,
            at,
            estimates,
            views,
        });
        self.revision += 1;
    }

    /// The perceived plant's map, and why it did not change when it did not.
    fn on_plant(&mut self, at: Seconds, plant: PerceivedPlant, update: Result<LookUpdate, String>) {
        if let Err(why) = &update {
            self.push_log(LogEntry {
                at,
                level: Level::Warn,
                source: Source::Harvester,
                text: format!("perceived plant unchanged: {why}"),
            });
        }
        self.plant = Some(plant);
        self.revision += 1;
    }

    /// The rods assumed where the map sees no branch, and those bridging its gaps.
    fn on_branches(&mut self, assumed: Vec<PlantObstacle>, bridged: Vec<PlantObstacle>) {
        self.branches = AssumedBranches { assumed, bridged };
        self.revision += 1;
    }

    /// The pepper the harvester works on next.
    fn on_target(&mut self, at: Seconds, estimate: Box<PepperEstimate>, reason: String) {
        self.set_status(&estimate.centre, PepperStatus::Target);
        let c = estimate.centre;
        self.push_log(LogEntry {
            at,
            level: Level::Info,
            source: Source::Harvester,
            text: format!("target at ({:.3}, {:.3}, {:.3}) m: {reason}", c.x, c.y, c.z),
        });
        self.target = Some(*estimate);
        self.has_target = true;
        self.revision += 1;
    }

    /// One tool's candidates for the target, and the one chosen (none: a warning).
    fn on_candidates(
        &mut self,
        at: Seconds,
        role: ToolRole,
        candidates: Vec<Candidate>,
        chosen: Option<usize>,
    ) {
        let targets: Vec<_> = candidates.iter().map(|c| c.target).collect();
        if chosen.is_none() {
            self.push_log(LogEntry {
                at,
                level: Level::Warn,
                source: Source::Planner,
                text: format!(
                    "none of {} {role:?} candidates is feasible from here",
                    targets.len()
                )
                .to_lowercase(),
            });
        }
        self.candidates[role_slot(role)] = Some(CandidateSet { targets, chosen });
        self.revision += 1;
    }

    /// A pepper given up before any attempt, with why.
    fn on_skipped(&mut self, at: Seconds, skipped: Skipped) {
        let status = PepperStatus::Skipped(skipped.failure, skipped.detail.clone());
        self.set_status(&skipped.centre, status);
        self.push_log(LogEntry {
            at,
            level: Level::Info,
            source: Source::Harvester,
            text: format!("skipped a pepper: {}: {}", skipped.failure, skipped.detail),
        });
    }

    /// A motion planned: shown until the next one, logged with its duration and compute time.
    fn on_planned(&mut self, at: Seconds, what: String, schedule: Schedule, compute: Duration) {
        self.push_log(LogEntry {
            at,
            level: Level::Info,
            source: Source::Planner,
            text: format!(
                "planned {what}: {:.1} s of motion in {:.0} ms",
                schedule.duration(),
                compute.as_secs_f64() * 1e3
            ),
        });
        self.plan = Some(ShownPlan { what, at, schedule });
        self.revision += 1;
    }

    /// The harvester waits for the operator's approval.
    fn on_awaiting_approval(&mut self, at: Seconds, what: Approval) {
        self.awaiting = Some(what);
        self.push_log(LogEntry {
            at,
            level: Level::Warn,
            source: Source::Operator,
            text: format!("awaiting approval of the {}", approval_label(what)),
        });
    }

    /// A cycle's record: the pepper harvested or failed, and the target, plan and candidates
    /// cleared.
    fn on_cycle(&mut self, record: Box<CycleRecord>) {
        let (status, level, text) = match &record.outcome {
            Outcome::Completed => (
                PepperStatus::Harvested,
                Level::Info,
                format!(
                    "cycle {} completed in {:.1} s",
                    record.index + 1,
                    record.times.total()
                ),
            ),
            Outcome::Failed { failure, detail } => (
                PepperStatus::Failed(*failure, detail.clone()),
                level_of(*failure),
                format!("cycle {} failed: {failure}: {detail}", record.index + 1),
            ),
        };
        self.set_status(&record.target.centre, status);
        self.push_log(LogEntry {
            at: record.span.1,
            level,
            source: source_of(&record.outcome),
            text,
        });
        self.cycles.push(*record);
        self.target = None;
        self.has_target = false;
        self.plan = None;
        self.candidates = [None, None];
        self.revision += 1;
    }

    /// The cutter's close look moved the cut point.
    fn on_cut_corrected(&mut self, at: Seconds, shift: f64, turned: f64) {
        let text = format!(
            "pre-cut look moved the cut {:.1} mm, turned {:.0}°",
            shift * 1e3,
            turned.to_degrees()
        );
        self.push_log(LogEntry {
            at,
            level: Level::Info,
            source: Source::Perception,
            text,
        });
    }

    /// A target's attempts are spent: the harvester waits for the operator.
    fn on_needs_help(
        &mut self,
        at: Seconds,
        centre: Point3<f64>,
        attempts: usize,
        why: String,
        skip_at: Option<Seconds>,
    ) {
        self.push_log(LogEntry {
            at,
            level: Level::Warn,
            source: Source::Harvester,
            text: format!("needs help after {attempts} attempts: {why}"),
        });
        self.help = Some(HelpNeeded {
            centre,
            attempts,
            why,
            skip_at,
        });
        self.revision += 1;
    }

    /// The harvest ended, with why.
    fn on_finished(&mut self, at: Seconds, reason: String) {
        self.push_log(LogEntry {
            at,
            level: Level::Info,
            source: Source::Harvester,
            text: format!("finished: {reason}"),
        });
    }
}

fn level_of(failure: Failure) -> Level {
    match failure {
        Failure::Operator => Level::Info,
        Failure::Device | Failure::Collision => Level::Error,
        _ => Level::Warn,
    }
}

fn source_of(outcome: &Outcome) -> Source {
    match outcome {
        Outcome::Failed { failure, .. } => match failure {
            Failure::PlanningTimeout
            | Failure::StorageTimeout
            | Failure::Unreachable
            | Failure::LineBlocked
            | Failure::StartInCollision
            | Failure::GoalInCollision
            | Failure::NoCloseCandidate
            | Failure::PlanRefused => Source::Planner,
            Failure::PeduncleNotFound
            | Failure::NotDetected
            | Failure::PoseOutOfWorkspace
            | Failure::LostOnCloseLook
            | Failure::EstimateStrayed => Source::Perception,
            Failure::Device | Failure::Collision => Source::Device,
            Failure::Operator => Source::Operator,
            Failure::CutterOffset | Failure::GraspFailure | Failure::Dropped => Source::Harvester,
        },
        Outcome::Completed => Source::Harvester,
    }
}
