//! One target's grasp and cut: candidates checked from where the arms stand (a grasp only with
//! a cut that fits beside it), each tool's approach and straight-in move, and storage in the bin.

use std::time::Instant;

use thiserror::Error;

use crate::grasp::{
    Candidate, Chosen, GraspError, ToolRole, candidates, choose, storage_configuration,
};
use crate::harvest::event::{Event, Failure};
use crate::harvest::motion::{Line, Move};
use crate::perception::pose::PepperEstimate;
use crate::robot::Joints;

use super::execution::Unplanned;
use super::{Harvester, PROVISIONAL_CUT, PlanGate, PreGrasp, Stop};

/// Why no candidate of a tool could be chosen.
#[derive(Debug, Error)]
pub(super) enum CandidateError {
    /// The candidates could not be made (no cut point, an estimate that is not finite).
    #[error("{0}")]
    Made(#[source] GraspError),
    /// None of them is feasible for the named arm.
    #[error("{arm}: {source}")]
    Infeasible {
        /// The arm's name.
        arm: String,
        /// Each candidate's reason.
        #[source]
        source: GraspError,
    },
}

/// Where a candidate's arm looks from before its approach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Viewpoint {
    /// From the candidate's pre-grasp pose raised by this much, m (0: as planned).
    Raised(f64),
    /// From where the arm stands: it is past its pre-grasp.
    Here,
}

impl Harvester {
    /// Both tools' candidates for a target, checked by IK and collision from `current` with the
    /// wall raised at the target, each tool's from position `from` in its candidate order on.
    /// A coarse estimate without a peduncle gets a provisional cut point (6 cm up its axis) to
    /// look from; the fine estimate must find the real one. With `raise` (m), each pre-grasp
    /// view is taken that much higher (towards the peduncle above the fruit).
    pub(super) fn pre_grasp(
        &mut self,
        target: &PepperEstimate,
        current: &[Joints],
        from: [usize; 2],
        raise: f64,
    ) -> Result<PreGrasp, CandidateError> {
        let mut looked_at = target.clone();
        if looked_at.cut_point.is_none() {
            looked_at.cut_point =
                Some(looked_at.centre + looked_at.axis.into_inner() * PROVISIONAL_CUT);
        }
        let view = Viewpoint::Raised(raise);
        self.world.set_wall(Some(target.centre.y));
        let chosen = (|| {
            let g = self.choose_from(&looked_at, ToolRole::Gripper, current, from[0], view)?;
            let c = self.choose_from(&looked_at, ToolRole::Cutter, current, from[1], view)?;
            Ok(PreGrasp {
                gripper: g.0,
                cutter: c.0,
                next: [g.1 + 1, c.1 + 1],
            })
        })();
        self.world.set_wall(None);
        chosen
    }

    /// The first feasible candidate of `role` at or after position `from` in the candidate
    /// order, and its position, each candidate's pre-grasp pose as `view` says.
    pub(super) fn choose_from(
        &mut self,
        estimate: &PepperEstimate,
        role: ToolRole,
        current: &[Joints],
        from: usize,
        view: Viewpoint,
    ) -> Result<(Chosen, usize), CandidateError> {
        let arm = self.arm_of(role);
        let mut all: Vec<Candidate> =
            candidates(estimate, role, &self.options.grasp).map_err(CandidateError::Made)?;
        self.untried_first(role, &mut all);
        match view {
            Viewpoint::Raised(raise) => {
                for c in &mut all {
                    c.pre_grasp.translation.vector.z += raise;
                }
            }
            Viewpoint::Here => {
                let standing = self.rig.arms[arm].tcp_pose(&current[arm]);
                for c in &mut all {
                    c.pre_grasp = standing;
                }
            }
        }
        let rest = all.get(from..).unwrap_or_default();
        let chosen = choose(
            &self.rig,
            &self.world,
            arm,
            current,
            rest,
            &self.options.grasp,
            &self.options.ik,
        )
        .map_err(|source| CandidateError::Infeasible {
            arm: self.rig.arms[arm].name.clone(),
            source,
        });
        let at = chosen.as_ref().ok().map(|chosen| {
            rest.iter()
                .position(|c| c.approach_start == chosen.candidate.approach_start)
                .map_or(all.len(), |k| from + k)
        });
        let now = self.now();
        let count = all.len();
        (self.publish)(&Event::Candidates {
            at: now,
            role,
            chosen: at.filter(|&k| k < count),
            candidates: all,
            first: from,
            from: current.to_vec(),
            wall: self.world.wall().map(|w| w.y),
        });
        Ok((chosen?, at.unwrap_or(count)))
    }

    /// Before anything touches the fruit: a grasp from where the gripper stands, and a cut with
    /// the gripper holding there, must both solve (a fruit held but not cuttable is worse than
    /// one left alone). Gives the position of the grasp candidate the cut fits with.
    pub(super) fn check_harvest(&mut self, fine: &PepperEstimate) -> Result<usize, Stop> {
        self.poll()?;
        let standing = self.joints()?;
        let started = Instant::now();
        // The cut is checked with the gripper at its grasp, and which grasp decides whether
        // the cutter's body still fits beside the gripper's palm: when no cut fits one grasp,
        // the next feasible grasp is tried with every cut again.
        let mut from = 0;
        let mut why = Vec::new();
        let checked = loop {
            let grasp = self.choose_from(fine, ToolRole::Gripper, &standing, from, Viewpoint::Here);
            let (grasp, at) = match grasp {
                Ok(found) => found,
                Err(e) => {
                    why.push(e.to_string());
                    break Err(why.join("; then "));
                }
            };
            let mut current = standing.clone();
            current[self.gripper] = grasp.target;
            match self.choose_from(fine, ToolRole::Cutter, &current, 0, Viewpoint::Here) {
                Ok(_) => break Ok(at),
                Err(e) => {
                    why.push(format!(
                        "with the grasp at {}: {e}",
                        grasp.candidate.label()
                    ));
                    from = at + 1;
                }
            }
        };
        self.compute += started.elapsed();
        checked.map_err(|e| Stop::Failed(Failure::NoCloseCandidate, e))
    }

    /// Moves tool `role` to its candidate's approach start and straight in to its target,
    /// trying candidates from position `first` on and the next feasible one when one cannot
    /// be planned.
    pub(super) fn approach(
        &mut self,
        estimate: &PepperEstimate,
        role: ToolRole,
        first: usize,
    ) -> Result<Chosen, Stop> {
        let arm = self.arm_of(role);
        let mut from = first;
        let mut why: Vec<String> = Vec::new();
        // The class of the last move that could not be planned; none planned yet.
        let mut failure = Failure::NoCloseCandidate;
        for _ in 0..self.options.candidate_tries {
            let current = self.joints()?;
            let started = Instant::now();
            let chosen = self.choose_from(estimate, role, &current, from, Viewpoint::Here);
            self.compute += started.elapsed();
            let (chosen, at) = match chosen {
                Ok(found) => found,
                Err(e) => {
                    why.push(e.to_string());
                    break;
                }
            };
            from = at + 1;
            let name = self.rig.arms[arm].name.clone();
            let to_start = Move::Free {
                goals: vec![(arm, chosen.approach_start)],
                wall: None,
            };
            let min_fraction = match role {
                ToolRole::Gripper => self.options.min_approach_fraction,
                ToolRole::Cutter => self.options.min_cut_fraction,
            };
            self.used(role, &chosen.candidate);
            let mut chosen = chosen;
            let done = self
                .execute(
                    &format!("{name} to its approach"),
                    &to_start,
                    PlanGate::Operator,
                    Unplanned::ByCause,
                )
                .and_then(|()| {
                    if role == ToolRole::Cutter && self.options.closed_loop_cut {
                        let aimed = self.aim_cut(estimate, &chosen.candidate)?;
                        if aimed != chosen.candidate {
                            // Over to the moved approach start, so the way in still runs
                            // along the tool's axis, as the candidate was checked.
                            let over = Move::Lines(vec![Line {
                                arm,
                                target: aimed.approach_start,
                                min_fraction: 1.0,
                            }]);
                            self.execute(
                                &format!("{name} over to the corrected cut"),
                                &over,
                                PlanGate::Operator,
                                Unplanned::ByCause,
                            )?;
                            chosen.candidate = aimed;
                        }
                    }
                    let line = Move::Lines(vec![Line {
                        arm,
                        target: chosen.candidate.target,
                        min_fraction,
                    }]);
                    self.execute(
                        &format!("{name} straight in"),
                        &line,
                        PlanGate::Operator,
                        Unplanned::ByCause,
                    )
                });
            match done {
                Ok(()) => return Ok(chosen),
                Err(Stop::Failed(unplanned, e)) if unplanned.is_planning() => {
                    failure = unplanned;
                    why.push(format!("{}: {e}", chosen.candidate.label()))
                }
                Err(other) => return Err(other),
            }
        }
        Err(Stop::Failed(failure, why.join("; then ")))
    }

    /// Both arms home, then the gripper over the bin and open; the bin's plan is approved as
    /// `gate` says.
    pub(super) fn store(&mut self, gate: PlanGate) -> Result<(), Stop> {
        // Through home: the straight way from the plant to the bin can sweep the held fruit
        // and the palm through branches; home is clear of them.
        self.back_away()?;
        self.go_home()?;
        let current = self.joints()?;
        let started = Instant::now();
        let storage = storage_configuration(
            &self.rig,
            &self.world,
            self.gripper,
            &current,
            &self.options.grasp,
            &self.options.ik,
        );
        self.compute += started.elapsed();
        let storage = storage.map_err(|e| Stop::Failed(Failure::StorageTimeout, e.to_string()))?;
        let to_bin = Move::Free {
            goals: vec![(self.gripper, storage)],
            wall: None,
        };
        self.execute("gripper to the bin", &to_bin, gate, Unplanned::Storage)?;
        self.actuate(ToolRole::Gripper, self.options.gripper_open)
    }
}
