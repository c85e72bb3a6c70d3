//! Motions planned and run on the arms (re-planned after a pause), the tools actuated, and the
//! arms sent home.

use std::time::Instant;

use crate::grasp::ToolRole;
use crate::hal::{ArmMotion, Tool};
use crate::harvest::event::{Approval, Event, Failure};
use crate::harvest::motion::{Move, MoveError, plan_move};
use crate::harvest::options::Gates;
use crate::planning::{Endpoint, PlanningError, Schedule};
use crate::robot::Joints;

use super::{Harvester, PlanGate, Stop, device};

/// Which class a move that cannot be planned fails in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Unplanned {
    /// By why the planner gave out ([`planning_failure`]).
    ByCause,
    /// The move to the bin: the paper's storage timeout, whatever the cause (the detail says it).
    Storage,
}

/// The failure a move that cannot be planned stands for: the budget running out is the
/// paper's planning timeout; a line that ends short, an endpoint in collision or a refused
/// request say so.
pub(super) fn planning_failure(error: &MoveError) -> Failure {
    match error {
        MoveError::ShortLine { .. } => Failure::LineBlocked,
        MoveError::Planning(PlanningError::NoPath { .. }) => Failure::PlanningTimeout,
        MoveError::Planning(PlanningError::InCollision(Endpoint::Start)) => {
            Failure::StartInCollision
        }
        MoveError::Planning(PlanningError::InCollision(Endpoint::Goal)) => Failure::GoalInCollision,
        MoveError::Planning(
            PlanningError::NonFinite(_)
            | PlanningError::OutOfLimits(_)
            | PlanningError::Options(_)
            | PlanningError::NoArm(_),
        ) => Failure::PlanRefused,
    }
}

impl Harvester {
    pub(super) fn joints(&mut self) -> Result<Vec<Joints>, Stop> {
        self.devices
            .arms
            .iter_mut()
            .map(|a| a.state().map(|s| s.positions).map_err(device))
            .collect()
    }

    pub(super) fn go_home(&mut self) -> Result<(), Stop> {
        let goals = (0..self.rig.arms.len())
            .map(|i| (i, self.rig.arms[i].home))
            .collect();
        self.execute(
            "both arms home",
            &Move::Free { goals, wall: None },
            PlanGate::Open,
            Unplanned::ByCause,
        )
    }

    /// Plans `motion` from where the arms stand, has it approved when `gate` asks the operator
    /// and plans are gated, and runs it; after a pause it is planned again. A plan that cannot
    /// be made fails in the class `unplanned` gives it.
    pub(super) fn execute(
        &mut self,
        what: &str,
        motion: &Move,
        gate: PlanGate,
        unplanned: Unplanned,
    ) -> Result<(), Stop> {
        loop {
            self.poll()?;
            let current = self.joints()?;
            let started = Instant::now();
            let planned = plan_move(&self.rig, &mut self.world, &current, motion, &self.options);
            let compute = started.elapsed();
            self.compute += compute;
            let schedule = planned.map_err(|e| {
                let failure = match unplanned {
                    Unplanned::ByCause => planning_failure(&e),
                    Unplanned::Storage => Failure::StorageTimeout,
                };
                Stop::Failed(failure, format!("{what}: {e}"))
            })?;
            if schedule.motions.is_empty() {
                return Ok(());
            }
            let at = self.now();
            (self.publish)(&Event::Planned {
                at,
                what: what.to_string(),
                schedule: schedule.clone(),
                compute,
            });
            if gate == PlanGate::Operator
                && self.options.gates == Gates::Plans
                && !self.approve(Approval::Plan)?
            {
                return Err(Stop::Failed(
                    Failure::Operator,
                    format!("{what}: plan rejected"),
                ));
            }
            if !self.run_schedule(&schedule)? {
                return Ok(());
            }
        }
    }

    /// Runs a schedule on the arms, each motion at its start time; `Ok(true)` when a pause
    /// interrupted it (the arms have stopped).
    pub(super) fn run_schedule(&mut self, schedule: &Schedule) -> Result<bool, Stop> {
        let began = self.now();
        let end = schedule.duration();
        let mut started = vec![false; schedule.motions.len()];
        loop {
            let t = self.now() - began;
            for (m, started) in schedule.motions.iter().zip(&mut started) {
                if !*started && t >= m.start - 1e-9 {
                    self.devices.arms[m.arm]
                        .execute(&m.trajectory)
                        .map_err(device)?;
                    *started = true;
                }
            }
            let mut busy = false;
            for m in &schedule.motions {
                let state = self.devices.arms[m.arm].state().map_err(device)?;
                if let Some(fault) = state.fault {
                    self.halt();
                    let failure = match fault.is_contact() {
                        true => Failure::Collision,
                        false => Failure::Device,
                    };
                    let name = self.rig.arms[m.arm].name.clone();
                    return Err(Stop::Failed(failure, format!("{name}: {fault}")));
                }
                busy |= state.motion == ArmMotion::Executing;
            }
            if started.iter().all(|s| *s) && t >= end && !busy {
                return Ok(false);
            }
            if t > end + self.options.motion_grace {
                self.halt();
                return Err(Stop::Failed(
                    Failure::Device,
                    format!(
                        "a motion overran its {end:.2} s by more than {:.1} s",
                        self.options.motion_grace
                    ),
                ));
            }
            if self.poll()? {
                return Ok(true);
            }
            self.devices.clock.sleep(self.options.tick);
        }
    }

    /// Commands a tool to an opening and waits until it gets there.
    pub(super) fn actuate(&mut self, role: ToolRole, percent: f64) -> Result<(), Stop> {
        'command: loop {
            self.tool(role).command(percent).map_err(device)?;
            let deadline = self.now() + self.options.tool_timeout;
            loop {
                if self.tool(role).state().map_err(device)?.settled() {
                    return Ok(());
                }
                if self.now() > deadline {
                    return Err(Stop::Failed(
                        Failure::Device,
                        format!("the {role:?} did not reach {percent:.0} % open").to_lowercase(),
                    ));
                }
                if self.poll()? {
                    continue 'command;
                }
                self.devices.clock.sleep(self.options.tick);
            }
        }
    }

    /// The index of the arm carrying `role`'s tool.
    pub(super) fn arm_of(&self, role: ToolRole) -> usize {
        match role {
            ToolRole::Gripper => self.gripper,
            ToolRole::Cutter => self.cutter,
        }
    }

    pub(super) fn tool(&mut self, role: ToolRole) -> &mut dyn Tool {
        match role {
            ToolRole::Gripper => self.devices.gripper.as_mut(),
            ToolRole::Cutter => self.devices.cutter.as_mut(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_planning_error_fails_as_what_happened_and_all_are_the_papers_planning_timeout() {
        let cases = [
            (
                MoveError::Planning(PlanningError::NoPath {
                    iterations: 100,
                    nodes: 40,
                }),
                Failure::PlanningTimeout,
            ),
            (
                MoveError::ShortLine {
                    arm: "cutter".into(),
                    reached: 0.4,
                    needed: 1.0,
                },
                Failure::LineBlocked,
            ),
            (
                MoveError::Planning(PlanningError::InCollision(Endpoint::Start)),
                Failure::StartInCollision,
            ),
            (
                MoveError::Planning(PlanningError::InCollision(Endpoint::Goal)),
                Failure::GoalInCollision,
            ),
            (
                MoveError::Planning(PlanningError::OutOfLimits(Endpoint::Goal)),
                Failure::PlanRefused,
            ),
            (
                MoveError::Planning(PlanningError::Options("step")),
                Failure::PlanRefused,
            ),
        ];
        for (error, failure) in cases {
            assert_eq!(planning_failure(&error), failure, "{error}");
            assert!(failure.is_planning(), "{failure}");
            assert_eq!(failure.paper_class(), Failure::PlanningTimeout);
        }
    }
}
