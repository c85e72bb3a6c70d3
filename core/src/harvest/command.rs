//! The operator's commands, the approval gates, and which command each phase accepts. The rule
//! is a pure function of the phase, so the console can grey out what would be refused and the
//! harvester refuses exactly the same commands, with the same reason.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::options::{Gates, TargetRule};
use super::phase::Phase;

/// A command from the operator (console buttons, keyboard, the teleop station).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Command {
    /// Approve the target or plan awaiting approval.
    Approve,
    /// Reject it: a rejected target is skipped, a rejected plan gives up the target.
    Reject,
    /// Stop the arms where they are and wait.
    Pause,
    /// Go on after a pause (the interrupted motion is planned again from where the arms stopped).
    Resume,
    /// Give up the current target: stop, open the tools, back away, go home, go on.
    Abort,
    /// Stop autonomy and hand the arms to teleop.
    TakeOver,
    /// End teleop: autonomy resumes from home.
    Release,
    /// Stop every arm at once; latched until reset.
    EStop,
    /// Unlatch the e-stop: the arms' faults are cleared and autonomy resumes from home.
    ResetEStop,
    /// Leave the target that needs help on the plant and go on with the next.
    Skip,
    /// Change a setting; taken in every phase until the harvest is over, and applied from the
    /// next decision (the next gate, selection or planned motion) on.
    Set(Setting),
}

/// A setting the operator may change while the harvester runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Setting {
    /// Where to wait for approval.
    Gates(Gates),
    /// Which reachable pepper goes first.
    Rule(TargetRule),
    /// Arm speed as a percentage of the rig's limits (1 to 100): scales the joint speed and
    /// acceleration every later motion is timed with.
    SpeedPercent(u8),
}

impl Command {
    /// Every command, in the console's order.
    pub const ALL: [Command; 10] = [
        Command::Approve,
        Command::Reject,
        Command::Pause,
        Command::Resume,
        Command::Abort,
        Command::TakeOver,
        Command::Release,
        Command::EStop,
        Command::ResetEStop,
        Command::Skip,
    ];
}

impl std::fmt::Display for Command {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Command::Approve => "approve",
            Command::Reject => "reject",
            Command::Pause => "pause",
            Command::Resume => "resume",
            Command::Abort => "abort",
            Command::TakeOver => "take over",
            Command::Release => "release",
            Command::EStop => "e-stop",
            Command::ResetEStop => "reset e-stop",
            Command::Skip => "skip",
            Command::Set(Setting::Gates(g)) => return write!(f, "set gates to {g:?}"),
            Command::Set(Setting::Rule(r)) => return write!(f, "set target rule to {r:?}"),
            Command::Set(Setting::SpeedPercent(p)) => return write!(f, "set speed to {p} %"),
        })
    }
}

/// Why a command is refused in a phase. Recorded (in the command events of session files) by
/// its text, the same text files held before it was typed, so a wording must not change
/// without an older one still being read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Error, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum Refusal {
    /// The harvest is over: nothing is taken any more.
    #[error("the harvest is over")]
    HarvestOver,
    /// A speed setting outside 1 to 100 %.
    #[error("speed must be 1 to 100 %")]
    SpeedOutOfRange,
    /// An e-stop while it is latched.
    #[error("the e-stop is already latched")]
    EStopAlreadyLatched,
    /// Anything but its reset while the e-stop is latched.
    #[error("the e-stop is latched; reset it first")]
    EStopLatched,
    /// An e-stop while a lost device has stopped everything.
    #[error("a device was lost: everything is stopped already")]
    AlreadyStopped,
    /// Anything but the reset (reconnect) while a device is lost.
    #[error("a device was lost; reset to reconnect first")]
    DeviceLost,
    /// A reset with nothing latched.
    #[error("the e-stop is not latched")]
    EStopNotLatched,
    /// A take-over while teleop has the arms.
    #[error("the arms are already in teleop")]
    AlreadyInTeleop,
    /// Anything but the release while teleop has the arms.
    #[error("the arms are in teleop; release them first")]
    InTeleop,
    /// A release without teleop.
    #[error("no teleop session to release")]
    NoTeleop,
    /// A skip when no target waits for help.
    #[error("no target needs help")]
    NoneNeedsHelp,
    /// An abort while the target waits for help (skip or take over say what to do).
    #[error("the target needs help: skip it or take over")]
    NeedsHelp,
    /// An approval or rejection with nothing waiting for one.
    #[error("nothing awaits approval")]
    NothingAwaitsApproval,
    /// A pause while paused.
    #[error("already paused")]
    AlreadyPaused,
    /// A resume while not paused.
    #[error("not paused")]
    NotPaused,
    /// A pause while the harvester waits for an approval.
    #[error("nothing moves while awaiting approval")]
    AwaitingApproval,
    /// A pause while the harvester waits for help.
    #[error("nothing moves while the harvester waits for help")]
    WaitingForHelp,
    /// An abort while aborting.
    #[error("already aborting")]
    AlreadyAborting,
    /// An abort without a target.
    #[error("no target to abort")]
    NoTarget,
}

impl Refusal {
    /// Every refusal.
    pub const ALL: [Refusal; 19] = [
        Refusal::HarvestOver,
        Refusal::SpeedOutOfRange,
        Refusal::EStopAlreadyLatched,
        Refusal::EStopLatched,
        Refusal::AlreadyStopped,
        Refusal::DeviceLost,
        Refusal::EStopNotLatched,
        Refusal::AlreadyInTeleop,
        Refusal::InTeleop,
        Refusal::NoTeleop,
        Refusal::NoneNeedsHelp,
        Refusal::NeedsHelp,
        Refusal::NothingAwaitsApproval,
        Refusal::AlreadyPaused,
        Refusal::NotPaused,
        Refusal::AwaitingApproval,
        Refusal::WaitingForHelp,
        Refusal::AlreadyAborting,
        Refusal::NoTarget,
    ];
}

impl From<Refusal> for String {
    fn from(refusal: Refusal) -> String {
        refusal.to_string()
    }
}

/// A recorded refusal's text that no refusal has.
#[derive(Debug, Error)]
#[error("unknown refusal `{0}`")]
pub struct UnknownRefusal(String);

impl TryFrom<String> for Refusal {
    type Error = UnknownRefusal;

    fn try_from(text: String) -> Result<Refusal, UnknownRefusal> {
        Refusal::ALL
            .into_iter()
            .find(|r| r.to_string() == text)
            .ok_or(UnknownRefusal(text))
    }
}

/// Whether `command` makes sense in `phase` (`target`: whether a target is being worked on);
/// `Err` says why not. Nothing is changed by a refused command.
pub fn admissible(phase: Phase, target: bool, command: Command) -> Result<(), Refusal> {
    use Command::*;
    use Refusal::*;
    match (phase, command) {
        (Phase::Done, _) => Err(HarvestOver),
        (_, Set(Setting::SpeedPercent(p))) if !(1..=100).contains(&p) => Err(SpeedOutOfRange),
        (_, Set(_)) => Ok(()),
        (Phase::EStopped, EStop) => Err(EStopAlreadyLatched),
        (Phase::EStopped, ResetEStop) => Ok(()),
        (Phase::EStopped, _) => Err(EStopLatched),
        (Phase::Faulted, EStop) => Err(AlreadyStopped),
        (Phase::Faulted, ResetEStop) => Ok(()),
        (Phase::Faulted, _) => Err(DeviceLost),
        (_, EStop) => Ok(()),
        (_, ResetEStop) => Err(EStopNotLatched),
        (Phase::TakenOver, TakeOver) => Err(AlreadyInTeleop),
        (Phase::TakenOver, Release) => Ok(()),
        (Phase::TakenOver, _) => Err(InTeleop),
        (_, TakeOver) => Ok(()),
        (_, Release) => Err(NoTeleop),
        (Phase::NeedsHelp, Skip) => Ok(()),
        (_, Skip) => Err(NoneNeedsHelp),
        (Phase::NeedsHelp, Abort) => Err(NeedsHelp),
        (Phase::AwaitingApproval, Approve | Reject) => Ok(()),
        (_, Approve | Reject) => Err(NothingAwaitsApproval),
        (Phase::Paused, Pause) => Err(AlreadyPaused),
        (Phase::Paused, Resume) => Ok(()),
        (_, Resume) => Err(NotPaused),
        (Phase::AwaitingApproval, Pause) => Err(AwaitingApproval),
        (Phase::NeedsHelp, Pause) => Err(WaitingForHelp),
        (_, Pause) => Ok(()),
        (Phase::Aborting, Abort) => Err(AlreadyAborting),
        (_, Abort) if target => Ok(()),
        (_, Abort) => Err(NoTarget),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_e_stop_is_taken_everywhere_until_latched_and_then_only_reset_is() {
        for phase in Phase::ALL {
            for target in [false, true] {
                let e_stop = admissible(phase, target, Command::EStop);
                match phase {
                    Phase::EStopped | Phase::Faulted | Phase::Done => assert!(e_stop.is_err()),
                    _ => assert_eq!(e_stop, Ok(()), "{phase}"),
                }
                for command in Command::ALL {
                    let ok = admissible(phase, target, command).is_ok();
                    if matches!(phase, Phase::EStopped | Phase::Faulted) {
                        assert_eq!(ok, command == Command::ResetEStop, "{command} latched");
                    } else if command == Command::ResetEStop {
                        assert!(!ok, "reset in {phase}");
                    }
                }
            }
        }
    }

    #[test]
    fn each_command_is_taken_exactly_where_it_makes_sense() {
        use Command::*;
        let active = [
            Phase::Home,
            Phase::Scan,
            Phase::PreGrasp,
            Phase::Cut,
            Phase::Store,
        ];
        for phase in active {
            assert_eq!(admissible(phase, true, Pause), Ok(()));
            assert_eq!(admissible(phase, true, Abort), Ok(()));
            assert_eq!(admissible(phase, true, TakeOver), Ok(()));
            for refused in [Approve, Reject, Resume, Release, ResetEStop, Skip] {
                assert!(
                    admissible(phase, true, refused).is_err(),
                    "{refused} in {phase}"
                );
            }
        }
        // Nothing to abort without a target.
        assert_eq!(
            admissible(Phase::Scan, false, Abort),
            Err(Refusal::NoTarget)
        );
        // Approval gates take approve, reject and the interruptions, not a pause.
        for command in [Approve, Reject, Abort, TakeOver, EStop] {
            assert_eq!(admissible(Phase::AwaitingApproval, true, command), Ok(()));
        }
        assert!(admissible(Phase::AwaitingApproval, true, Pause).is_err());
        // Paused: resume, abort, take over; not a second pause.
        assert_eq!(admissible(Phase::Paused, true, Resume), Ok(()));
        assert_eq!(
            admissible(Phase::Paused, true, Pause),
            Err(Refusal::AlreadyPaused)
        );
        // In teleop only release (and the e-stop) are taken.
        for command in Command::ALL {
            let ok = admissible(Phase::TakenOver, true, command).is_ok();
            assert_eq!(
                ok,
                matches!(command, Release | EStop),
                "{command} in teleop"
            );
        }
        // Needing help: skip, take over or the e-stop; nothing else moves the arms.
        for command in Command::ALL {
            let ok = admissible(Phase::NeedsHelp, false, command).is_ok();
            assert_eq!(
                ok,
                matches!(command, Skip | TakeOver | EStop),
                "{command} when help is needed"
            );
        }
        // Aborting can be paused or interrupted, not aborted twice.
        assert_eq!(
            admissible(Phase::Aborting, true, Abort),
            Err(Refusal::AlreadyAborting)
        );
        assert_eq!(admissible(Phase::Aborting, true, Pause), Ok(()));
        // Settings are taken everywhere, within their range.
        for phase in Phase::ALL.into_iter().filter(|p| *p != Phase::Done) {
            assert_eq!(
                admissible(phase, false, Set(Setting::Gates(Gates::Plans))),
                Ok(())
            );
            assert_eq!(
                admissible(phase, true, Set(Setting::SpeedPercent(100))),
                Ok(())
            );
            for percent in [0, 101] {
                assert_eq!(
                    admissible(phase, true, Set(Setting::SpeedPercent(percent))),
                    Err(Refusal::SpeedOutOfRange)
                );
            }
        }
        // Nothing after the end.
        for command in Command::ALL {
            assert_eq!(
                admissible(Phase::Done, false, command),
                Err(Refusal::HarvestOver)
            );
        }
    }

    #[test]
    fn a_refusal_is_recorded_by_its_text_and_read_back_from_it() {
        for refusal in Refusal::ALL {
            let json = serde_json::to_string(&refusal).unwrap();
            assert_eq!(json, format!("\"{refusal}\""));
            assert_eq!(serde_json::from_str::<Refusal>(&json).unwrap(), refusal);
        }
        // A session file's command event as files held it before refusals were typed.
        let recorded: Result<(), Refusal> =
            serde_json::from_str(r#"{"Err":"the e-stop is latched; reset it first"}"#).unwrap();
        assert_eq!(recorded, Err(Refusal::EStopLatched));
        assert!(serde_json::from_str::<Refusal>("\"no such refusal\"").is_err());
        // Every refusal the rule gives is one of them, so every one reads back.
        let speed = Command::Set(Setting::SpeedPercent(0));
        for phase in Phase::ALL {
            for target in [false, true] {
                for command in Command::ALL.into_iter().chain([speed]) {
                    if let Err(refusal) = admissible(phase, target, command) {
                        assert!(Refusal::ALL.contains(&refusal), "{refusal}");
                    }
                }
            }
        }
    }
}
