//! After a stop: what each kind of [`Stop`] leaves the rig in (a failed target's arms backed
//! out and home, a pause braked, a take-over handed to the operator, an e-stop latched), and
//! backing the tools out of the plant before any free move.

use nalgebra::{Isometry3, Translation3, Vector3};

use crate::grasp::ToolRole;
use crate::harvest::command::Command;
use crate::harvest::event::Failure;
use crate::harvest::motion::{Line, Move};
use crate::harvest::phase::Phase;

use super::execution::Unplanned;
use super::{Harvester, NEAR_PLANT, PlanGate, Stop, device};
use crate::hal::HalError;

/// Why the harvester cannot go on after a stop (the run's end, as its summary says it).
#[derive(Debug, thiserror::Error)]
pub(super) enum Halt {
    /// The operator's commands can no longer arrive.
    #[error("the operator's command channel closed: the arms were stopped")]
    Unsupervised,
    /// Another stop came while waiting for the operator's reset.
    #[error("{0:?}")]
    Interrupted(Stop),
    /// An arm's fault would not clear after the e-stop.
    #[error("{0}")]
    Device(#[source] HalError),
    /// A target failed while the arms were at home or scanning: nothing to back out of, and
    /// nothing that would go differently next time.
    #[error("{failure}: {detail}")]
    AtHome {
        /// The failure class.
        failure: Failure,
        /// What the harvester saw.
        detail: String,
    },
    /// Backing out of the plant and going home failed: the operator must take over.
    #[error("cannot bring the arms back to safety ({failure}: {detail}); take over")]
    Unsafe {
        /// The failure class.
        failure: Failure,
        /// What the harvester saw.
        detail: String,
    },
}

impl Harvester {
    /// Brings the rig back after a stop; `Ok(Some)` when another stop came on the way, `Err`
    /// when the harvester cannot go on.
    pub(super) fn handle(&mut self, stop: Stop) -> Result<Option<Stop>, Halt> {
        if matches!(stop, Stop::Emergency | Stop::TakeOver) {
            // The plants may have been worked by hand: the next cycle surveys afresh.
            self.remembered.clear();
        }
        match stop {
            Stop::Unsupervised => {
                self.halt();
                Err(Halt::Unsupervised)
            }
            Stop::Emergency => {
                self.enter(Phase::EStopped, "e-stop pressed");
                self.wait_for(Command::ResetEStop)
                    .map_err(Halt::Interrupted)?;
                for arm in &mut self.devices.arms {
                    arm.clear_fault().map_err(Halt::Device)?;
                }
                Ok(None)
            }
            Stop::TakeOver => {
                self.enter(Phase::TakenOver, "taken over by the operator");
                match self.wait_for(Command::Release) {
                    Ok(()) => Ok(None),
                    Err(stop) => Ok(Some(stop)),
                }
            }
            Stop::Abort => {
                self.enter(Phase::Aborting, "aborted by the operator");
                self.recover()
            }
            Stop::Failed(failure, detail) => {
                if self.phase == Phase::Home || self.phase == Phase::Scan {
                    return Err(Halt::AtHome { failure, detail });
                }
                self.enter(Phase::Aborting, &format!("{failure}: {detail}"));
                self.recover()
            }
            Stop::Lost(detail) => {
                self.remembered.clear();
                self.halt();
                let mut why = detail;
                // Latched: nothing is sent until the operator resets; a reset that cannot
                // reconnect latches again.
                loop {
                    self.enter(Phase::Faulted, &format!("{why}; reset to reconnect"));
                    self.wait_for(Command::ResetEStop)
                        .map_err(Halt::Interrupted)?;
                    match self
                        .devices
                        .arms
                        .iter_mut()
                        .try_for_each(|arm| arm.clear_fault())
                    {
                        Ok(()) => break,
                        Err(e) => why = e.to_string(),
                    }
                }
                self.enter(Phase::Aborting, "reconnected: parking the arms");
                self.recover()
            }
        }
    }

    /// Stop, clear faults, open both tools, back both tools away along their axes, go home.
    pub(super) fn recover(&mut self) -> Result<Option<Stop>, Halt> {
        let result = (|| {
            self.halt();
            self.settle()?;
            for arm in &mut self.devices.arms {
                arm.clear_fault().map_err(device)?;
            }
            let open = [
                (ToolRole::Cutter, self.options.cutter_open),
                (ToolRole::Gripper, self.options.gripper_open),
            ];
            for (role, percent) in open {
                self.actuate(role, percent)?;
            }
            self.back_away()?;
            self.go_home()
        })();
        match result {
            Ok(()) => Ok(None),
            Err(Stop::Failed(failure, detail)) => Err(Halt::Unsafe { failure, detail }),
            Err(other) => Ok(Some(other)),
        }
    }

    /// Every tool in or near the plant backs straight out along its axis (as far as it can),
    /// so the way home does not sweep through the plant.
    pub(super) fn back_away(&mut self) -> Result<(), Stop> {
        let current = self.joints()?;
        let near_plant = self.rig.config.workspace.min[0] - NEAR_PLANT;
        let lines: Vec<Line> = [self.gripper, self.cutter]
            .into_iter()
            .filter_map(|arm| {
                let tcp = self.rig.arms[arm].tcp_pose(&current[arm]);
                let at_home = (current[arm] - self.rig.arms[arm].home).amax() < 1e-3;
                (!at_home && tcp.translation.x > near_plant).then(|| {
                    let back = tcp.rotation * Vector3::z() * -self.options.grasp.retract;
                    Line {
                        arm,
                        target: Isometry3::from_parts(
                            Translation3::from(tcp.translation.vector + back),
                            tcp.rotation,
                        ),
                        min_fraction: 0.0,
                    }
                })
            })
            .collect();
        if lines.is_empty() {
            return Ok(());
        }
        self.execute(
            "back away",
            &Move::Lines(lines),
            PlanGate::Open,
            Unplanned::ByCause,
        )
    }

    pub(super) fn halt(&mut self) {
        // A stop that cannot be sent leaves nothing better to do; the device's own fault
        // handling takes over.
        for arm in &mut self.devices.arms {
            let _ = arm.stop();
        }
        if let Some(platform) = &mut self.devices.platform {
            let _ = platform.stop();
        }
    }

    /// Waits until every arm and the platform stand still, and takes the platform's position
    /// along the row.
    pub(super) fn settle(&mut self) -> Result<(), Stop> {
        let deadline = self.now() + self.options.motion_grace;
        loop {
            let arm_moving = self.devices.arms.iter_mut().try_fold(false, |any, a| {
                a.state()
                    .map(|s| any || s.velocities.amax() > 1e-6)
                    .map_err(device)
            })?;
            let platform_moving = match &mut self.devices.platform {
                Some(p) => {
                    let state = p.state().map_err(device)?;
                    self.row = state.position;
                    state.moving
                }
                None => false,
            };
            if !arm_moving && !platform_moving {
                return Ok(());
            }
            if self.now() > deadline {
                let what = if arm_moving { "an arm" } else { "the platform" };
                return Err(Stop::Failed(
                    Failure::Device,
                    format!("{what} did not come to a stop"),
                ));
            }
            self.devices.clock.sleep(self.options.tick);
        }
    }
}
