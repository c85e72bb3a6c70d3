//! Jogging: the operator's steps of one joint, of the tool centre point or of the tool, carried
//! out on their own thread while the arms are taken over, each checked first (the phase, a
//! leader not driving, joint limits, a small joint motion, no contact with the other arm) and
//! refused with the reason in the log otherwise.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::mpsc::Receiver;
use std::thread::JoinHandle;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use thiserror::Error;
use vader_core::collision::CollisionWorld;
use vader_core::hal::{Arm, Clock, HalError, Tool, ToolKind};
use vader_core::harvest::Phase;
use vader_core::robot::{IkError, IkOptions, IkTarget, Rig};
use vader_drivers::rigging::Rigging;
use vader_ui::action::Jog;

use super::SessionError;
use crate::console::teleop::Teleop;
use crate::console::watchdog::Watchdog;
use vader_ui::flow::{Level, Sink, Source, log};

/// Why a jog step was not carried out (logged as `jog refused: ...`; nothing moved).
#[derive(Debug, Error)]
pub enum JogRefusal {
    /// The harvester holds the arms.
    #[error("the arms belong to autonomy ({0}); take over first")]
    Autonomy(Phase),
    /// A GELLO leader drives the arms.
    #[error("a GELLO leader is driving the arms; put it down or release")]
    LeaderDriving,
    /// The step names an arm the rig does not have.
    #[error("no arm {0} in the rig")]
    NoArm(usize),
    /// An arm does not say where it is, so the step cannot be checked for contact with it.
    #[error("the {arm} arm does not report where it is ({source}); no step is checked without it")]
    Unreported {
        /// The silent arm's name.
        arm: String,
        /// Its driver's error.
        #[source]
        source: HalError,
    },
    /// The step names a joint the arm does not have (1-based).
    #[error("the arm has no joint {0}")]
    NoJoint(usize),
    /// The step would take a joint (1-based) past its limits.
    #[error("joint {0} would leave its limits")]
    Limits(usize),
    /// No joint solution reaches the stepped tool pose.
    #[error("no joint solution for that step: {0}")]
    NoSolution(#[source] IkError),
    /// The solution is on another branch: a small step would be a large motion.
    #[error("that step needs a large joint motion; jog the joints")]
    LargeMotion,
    /// The stepped arm would touch the other arm or an obstacle.
    #[error("the step would bring the arm into contact")]
    Contact,
    /// The arm or tool refused the command.
    #[error("{0}")]
    Device(#[source] HalError),
}

/// Carries out jog steps while the harvester's phase is teleop.
pub(super) struct Jogger {
    /// The rig: arm models, homes, limits.
    pub(super) rig: Arc<Rig>,
    /// The session's clock (it stamps the refusals).
    pub(super) clock: Arc<dyn Clock>,
    /// The arms and tools the steps command.
    pub(super) rigging: Arc<Rigging>,
    /// The rig's obstacles, for the contact check.
    pub(super) collision: CollisionWorld,
    /// The harvester's phase (an index of `Phase::ALL`), as its events tell.
    pub(super) phase: Arc<AtomicU8>,
    /// GELLO teleoperation, whose leaders come first when they drive.
    pub(super) teleop: Option<Arc<Teleop>>,
    /// Where refusals are logged.
    pub(super) sink: Sink,
}

pub(super) fn spawn_jogger(
    mut jogger: Jogger,
    jogs: Receiver<Jog>,
    watchdog: Arc<Watchdog>,
) -> Result<JoinHandle<()>, SessionError> {
    std::thread::Builder::new()
        .name("jog".into())
        .spawn(move || {
            watchdog.guard("jog", || {
                while let Ok(jog) = jogs.recv() {
                    if let Err(why) = jogger.step(jog) {
                        let at = jogger.clock.now();
                        log(
                            &jogger.sink,
                            at,
                            Level::Warn,
                            Source::Operator,
                            format!("jog refused: {why}"),
                        );
                    }
                }
            })
        })
        .map_err(|source| SessionError::Thread {
            name: "jog".into(),
            source,
        })
}

impl Jogger {
    fn step(&mut self, jog: Jog) -> Result<(), JogRefusal> {
        let phase = Phase::ALL[self.phase.load(Ordering::SeqCst) as usize];
        if phase != Phase::TakenOver {
            return Err(JogRefusal::Autonomy(phase));
        }
        if self.teleop.as_ref().is_some_and(|t| t.following()) {
            return Err(JogRefusal::LeaderDriving);
        }
        let arm = match jog {
            Jog::Joint { arm, .. } | Jog::Cartesian { arm, .. } | Jog::Tool { arm, .. } => arm,
        };
        let rig_arm = self.rig.arms.get(arm).ok_or(JogRefusal::NoArm(arm))?;
        let mut all = Vec::with_capacity(self.rig.arms.len());
        for (a, other) in self.rig.arms.iter().enumerate() {
            // Every arm's place is needed: a step is checked for contact with the other arm.
            let state = self
                .rigging
                .arm(a)
                .state()
                .map_err(|source| JogRefusal::Unreported {
                    arm: other.name.clone(),
                    source,
                })?;
            all.push(state.positions);
        }
        let tool_kind = if rig_arm.model.tool() == "gripper" {
            ToolKind::Gripper
        } else {
            ToolKind::Cutter
        };
        let current = all[arm];
        let target = match jog {
            Jog::Tool { open_percent, .. } => {
                let mut tool = self.rigging.tool(tool_kind);
                return tool.command(open_percent).map_err(JogRefusal::Device);
            }
            Jog::Joint { joint, delta, .. } => {
                if joint >= current.len() {
                    return Err(JogRefusal::NoJoint(joint + 1));
                }
                let mut q = current;
                q[joint] += delta;
                if !rig_arm.model.within_limits(&q) {
                    return Err(JogRefusal::Limits(joint + 1));
                }
                q
            }
            Jog::Cartesian { delta, .. } => {
                let tcp = rig_arm.tcp_pose(&current);
                let goal = Isometry3::from_parts(
                    Translation3::from(tcp.translation.vector + delta),
                    UnitQuaternion::from(tcp.rotation),
                );
                let options = IkOptions {
                    max_attempts: 1,
                    ..IkOptions::default()
                };
                let solution = rig_arm
                    .solve_ik(&IkTarget::Pose(goal), &current, &options, |_| true)
                    .map_err(JogRefusal::NoSolution)?;
                // A small step must stay a small motion: a jump to another branch is refused.
                if (solution.joints - current).amax() > 0.3 {
                    return Err(JogRefusal::LargeMotion);
                }
                solution.joints
            }
        };
        all[arm] = target;
        if !self.collision.is_free(&all) {
            return Err(JogRefusal::Contact);
        }
        self.rigging
            .arm(arm)
            .servo(&target)
            .map_err(JogRefusal::Device)
    }
}
