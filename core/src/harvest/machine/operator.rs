//! The operator's commands between steps: settings applied at once, pause and resume, abort,
//! take-over and e-stop turned into a [`Stop`], and the approval gates.

use std::sync::mpsc::TryRecvError;

use crate::harvest::command::{Command, Setting, admissible};
use crate::harvest::event::{Approval, Event};
use crate::harvest::phase::Phase;

use super::{Harvester, Stop};

impl Harvester {
    /// The next command, checked against the phase and published; refused ones are dropped,
    /// settings applied. `Err` when the channel closed: the arms are stopped.
    pub(super) fn next_command(&mut self) -> Result<Option<Command>, Stop> {
        loop {
            let command = match self.commands.try_recv() {
                Ok(command) => command,
                Err(TryRecvError::Empty) => return Ok(None),
                Err(TryRecvError::Disconnected) => {
                    self.halt();
                    return Err(Stop::Unsupervised);
                }
            };
            let result = admissible(self.phase, self.attempt.is_some(), command);
            let at = self.now();
            (self.publish)(&Event::Command {
                at,
                command,
                result,
            });
            match (result, command) {
                (Ok(()), Command::Set(setting)) => self.apply(setting),
                (Ok(()), _) => return Ok(Some(command)),
                (Err(_), _) => {}
            }
        }
    }

    /// Applies an operator's setting from the next decision on.
    pub(super) fn apply(&mut self, setting: Setting) {
        match setting {
            Setting::Gates(gates) => self.options.gates = gates,
            Setting::Rule(rule) => self.options.rule = rule,
            Setting::SpeedPercent(percent) => {
                let share = f64::from(percent) / 100.0;
                let motion = &mut self.rig.config.motion;
                motion.max_joint_velocity = self.full_speed.max_joint_velocity * share;
                motion.max_joint_acceleration = self.full_speed.max_joint_acceleration * share;
            }
        }
    }

    /// Takes the commands that arrived while the harvester works: `Ok(true)` after a pause
    /// and resume (the caller plans its motion again).
    pub(super) fn poll(&mut self) -> Result<bool, Stop> {
        let mut resumed = false;
        while let Some(command) = self.next_command()? {
            match command {
                Command::Pause => {
                    self.halt();
                    let back_to = self.phase;
                    self.enter(Phase::Paused, "paused by the operator");
                    self.wait_for(Command::Resume)?;
                    self.settle()?;
                    self.enter(back_to, "resumed by the operator");
                    resumed = true;
                }
                other => return Err(self.interrupt(other)),
            }
        }
        Ok(resumed)
    }

    /// The stop an abort, take-over or e-stop command means; the arms are stopped at once.
    pub(super) fn interrupt(&mut self, command: Command) -> Stop {
        self.halt();
        match command {
            Command::EStop => Stop::Emergency,
            Command::TakeOver => Stop::TakeOver,
            _ => Stop::Abort,
        }
    }

    /// Waits in the current phase for `wanted`; an abort, take-over or e-stop (where the phase
    /// admits them) ends the wait instead.
    pub(super) fn wait_for(&mut self, wanted: Command) -> Result<(), Stop> {
        loop {
            match self.next_command()? {
                Some(command) if command == wanted => return Ok(()),
                Some(command) => return Err(self.interrupt(command)),
                None => self.devices.clock.sleep(self.options.tick),
            }
        }
    }

    /// Waits for the operator's approval: `Ok(false)` when rejected.
    pub(super) fn approve(&mut self, what: Approval) -> Result<bool, Stop> {
        let back_to = self.phase;
        self.enter(Phase::AwaitingApproval, &format!("{what:?} gate"));
        let at = self.now();
        (self.publish)(&Event::AwaitingApproval { at, what });
        let answer = loop {
            match self.next_command()? {
                Some(Command::Approve) => break true,
                Some(Command::Reject) => break false,
                Some(other) => return Err(self.interrupt(other)),
                None => self.devices.clock.sleep(self.options.tick),
            }
        };
        self.enter(
            back_to,
            if answer {
                "approved by the operator"
            } else {
                "rejected by the operator"
            },
        );
        Ok(answer)
    }
}
