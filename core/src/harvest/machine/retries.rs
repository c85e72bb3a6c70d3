//! A target's attempts: what each one moved to (so a retry tries other candidates first), when
//! its attempts are spent, and then the operator's help: the arms wait at home, the console
//! asks to take over or skip, and a timeout skips it when nobody answers.

use nalgebra::Point3;

use crate::grasp::{Candidate, ToolRole};
use crate::harvest::command::Command;
use crate::harvest::event::{Event, Failure, HelpAnswer, HelpRequest};
use crate::harvest::phase::Phase;
use crate::perception::pose::PepperEstimate;

use super::{Avoid, Harvester, Stop, Tries};

impl Harvester {
    /// The attempts entry of the target at `at` (row frame), if it was attempted.
    fn tries_at(&self, at: &Point3<f64>) -> Option<usize> {
        self.tries
            .iter()
            .position(|t| (t.at - at).norm() < self.options.same_pepper)
    }

    /// Attempts made at the target at `at` (row frame).
    pub(super) fn attempts_at(&self, at: &Point3<f64>) -> usize {
        self.tries_at(at).map_or(0, |k| self.tries[k].attempts)
    }

    /// The candidates the attempts at `at` moved to (none for a new target).
    pub(super) fn tried_at(&self, at: &Point3<f64>) -> Avoid {
        self.tries_at(at)
            .map(|k| self.tries[k].tried.clone())
            .unwrap_or_default()
    }

    /// Notes an attempt at the target at `at` (row frame) that may have left it hanging, with
    /// why it failed and the candidates the current attempt moved to.
    pub(super) fn remember_try(&mut self, at: Point3<f64>, failure: Failure, why: &str) {
        let used = self
            .attempt
            .as_ref()
            .map(|a| a.used.clone())
            .unwrap_or_default();
        let allowed = 1 + self.options.retries;
        let k = self.tries_at(&at).unwrap_or_else(|| {
            self.tries.push(Tries {
                at,
                attempts: 0,
                allowed,
                tried: Avoid::default(),
                why: (failure, String::new()),
            });
            self.tries.len() - 1
        });
        let tries = &mut self.tries[k];
        tries.attempts += 1;
        tries.why = (failure, why.to_string());
        tries.tried.grasps.extend(used.grasps);
        tries.tried.cuts.extend(used.cuts);
    }

    /// Drops the survey's estimate of a target just harvested, so it is not looked for again.
    pub(super) fn forget_estimate(&mut self, centre: &Point3<f64>) {
        let same = self.options.same_pepper;
        self.remembered
            .retain(|e| (e.centre - centre).norm() >= same);
    }

    /// Notes that the current attempt moved tool `role` to `candidate`.
    pub(super) fn used(&mut self, role: ToolRole, candidate: &Candidate) {
        if let Some(a) = &mut self.attempt {
            let used = match role {
                ToolRole::Gripper => &mut a.used.grasps,
                ToolRole::Cutter => &mut a.used.cuts,
            };
            used.push(candidate.label());
        }
    }

    /// `candidates` with the ones earlier attempts at the current target moved to put last
    /// (in their order), so a retry never starts with the motion that just failed.
    pub(super) fn untried_first(&self, role: ToolRole, candidates: &mut [Candidate]) {
        let tried = match role {
            ToolRole::Gripper => &self.avoid.grasps,
            ToolRole::Cutter => &self.avoid.cuts,
        };
        if !tried.is_empty() {
            candidates.sort_by_key(|c| tried.contains(&c.label()));
        }
    }

    /// Whether the target `e` has spent its attempts.
    pub(super) fn spent(&self, e: &PepperEstimate) -> bool {
        self.tries_at(&self.in_row(&e.centre))
            .is_some_and(|k| self.tries[k].attempts >= self.tries[k].allowed)
    }

    /// Asks the operator about `e`, whose attempts are spent: the arms wait (at home, where
    /// the selection runs) for a skip, a take-over or the timeout. `Ok` when it was skipped
    /// (given up, with why its last attempt failed); a take-over gives it a fresh set of
    /// attempts for after the release, as the operator may clear its way.
    pub(super) fn ask_for_help(&mut self, e: &PepperEstimate) -> Result<(), Stop> {
        let at = self.in_row(&e.centre);
        let Some(k) = self.tries_at(&at) else {
            return Ok(());
        };
        let (attempts, (failure, why)) = (self.tries[k].attempts, self.tries[k].why.clone());
        let now = self.now();
        let skip_at = self.options.help_timeout.map(|t| now + t);
        self.enter(
            Phase::NeedsHelp,
            &format!("{attempts} attempts failed, the last: {failure}: {why}"),
        );
        (self.publish)(&Event::NeedsHelp {
            at: now,
            centre: e.centre,
            attempts,
            why: format!("{failure}: {why}"),
            skip_at,
        });
        let mut request = HelpRequest {
            centre: e.centre,
            row: self.row,
            attempts,
            failure,
            answer: HelpAnswer::TimedOut,
        };
        let answer = loop {
            if skip_at.is_some_and(|t| self.now() >= t) {
                break HelpAnswer::TimedOut;
            }
            match self.next_command() {
                Ok(Some(Command::Skip)) => break HelpAnswer::Skipped,
                Ok(Some(other)) => {
                    let stop = self.interrupt(other);
                    request.answer = match stop {
                        Stop::TakeOver => {
                            self.tries[k].allowed = attempts + 1 + self.options.retries;
                            HelpAnswer::TakenOver
                        }
                        _ => HelpAnswer::EStopped,
                    };
                    self.help.push(request);
                    return Err(stop);
                }
                Ok(None) => self.devices.clock.sleep(self.options.tick),
                Err(stop) => return Err(stop),
            }
        };
        request.answer = answer;
        self.help.push(request);
        let how = match answer {
            HelpAnswer::Skipped => "skipped by the operator",
            _ => "nobody answered",
        };
        self.give_up(
            &e.centre,
            failure,
            format!("{how} after {attempts} attempts; the last: {why}"),
        );
        self.enter(Phase::Select, how);
        Ok(())
    }
}
