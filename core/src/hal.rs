//! The device traits the pipeline drives. Each has a simulated implementation (drivers::sim) and
//! a real one (xArm TCP protocol, Dynamixel, RealSense D405); the pipeline cannot tell them apart.
//!
//! The traits follow the real devices (shared/REFERENCE.md): an xArm takes whole joint moves or,
//! in servo mode, a stream of joint targets of which it runs only the latest, reports state at
//! 100 Hz or more with an error code, and stops on collision; the gripper and the cutter are each
//! one Dynamixel servo commanded to an opening; the D405 gives colour and aligned depth in u16
//! units with a pinhole model. Time comes from a [`Clock`], so the simulator can run faster than
//! real time.

use std::error::Error as StdError;
use std::sync::Arc;

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::camera::Intrinsics;
use crate::robot::{DOF, Joints};
use crate::trajectory::{JointTrajectory, TrajectoryError};

/// Seconds since the clock's epoch (the start of the session).
pub type Seconds = f64;

/// What went wrong talking to a device.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum HalError {
    /// The device cannot be reached or stopped answering.
    #[error("{device}: not connected ({cause})")]
    Disconnected {
        /// Device name.
        device: String,
        /// What the transport failed with.
        #[source]
        cause: Cause,
    },
    /// The device is in a fault state and refuses motion until the fault is cleared.
    #[error("{device}: in fault {fault}; clear it before moving")]
    Faulted {
        /// Device name.
        device: String,
        /// The active fault.
        fault: ArmFault,
    },
    /// The command was refused as given (bad trajectory, wrong mode, out of range).
    #[error("{device}: command refused: {reason}")]
    Refused {
        /// Device name.
        device: String,
        /// Why.
        reason: CommandRefusal,
    },
    /// A trajectory was malformed or broke a limit.
    #[error("{device}: trajectory refused: {error}")]
    Trajectory {
        /// Device name.
        device: String,
        /// The problem.
        error: TrajectoryError,
    },
    /// A tool reports trouble (a servo alarm, blades that jammed) and stays as it is.
    #[error("{device}: {fault}")]
    ToolFault {
        /// Device name.
        device: String,
        /// The trouble.
        fault: ToolTrouble,
    },
    /// The device answered with something that does not parse.
    #[error("{device}: bad reply: {cause}")]
    Protocol {
        /// Device name.
        device: String,
        /// What was wrong with it.
        #[source]
        cause: Cause,
    },
}

/// What a device's link or reply failed with: the driver's own error where it has one (an I/O
/// error, a bus or protocol error), kept whole so a caller can look into it
/// ([`Cause::error`]), or the driver's words where the failure has no error of its own (no
/// report yet, a panicked simulator). Shared, so a [`HalError`] stays cheap to clone; two causes
/// are equal when they say the same.
#[derive(Debug, Clone)]
pub struct Cause(Arc<dyn StdError + Send + Sync>);

/// A cause that is only words.
#[derive(Debug, Error)]
#[error("{0}")]
struct Words(String);

impl Cause {
    /// The cause `error`, kept whole.
    pub fn of(error: impl StdError + Send + Sync + 'static) -> Cause {
        Cause(Arc::new(error))
    }

    /// A cause that has no error of its own, in the driver's words.
    pub fn said(words: impl Into<String>) -> Cause {
        Cause(Arc::new(Words(words.into())))
    }

    /// The error itself, to look into (`cause.error().downcast_ref::<std::io::Error>()`).
    pub fn error(&self) -> &(dyn StdError + Send + Sync + 'static) {
        self.0.as_ref()
    }
}

impl std::fmt::Display for Cause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl StdError for Cause {
    fn source(&self) -> Option<&(dyn StdError + 'static)> {
        self.0.source()
    }
}

impl PartialEq for Cause {
    fn eq(&self, other: &Cause) -> bool {
        Arc::ptr_eq(&self.0, &other.0) || self.to_string() == other.to_string()
    }
}

/// Why a device (or its driver, before sending) refused a command as given.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CommandRefusal {
    /// A tool opening outside 0..100 %.
    #[error("an opening of {0} % is outside 0..100")]
    OpeningOutOfRange(f64),
    /// The cutter's blades jammed on the last close; only opening is taken.
    #[error("the blades jammed: open them before closing again")]
    Jammed,
    /// A camera pose was asked of an arm whose tool has no camera.
    #[error("the arm's tool carries no camera")]
    NoCamera,
    /// A trajectory that does not start where the arm stands: `gap` rad at the worst joint,
    /// more than `tolerance` rad.
    #[error("the trajectory starts {gap:.4} rad from where the arm stands (tolerance {tolerance})")]
    StartsAway {
        /// The largest joint difference, rad.
        gap: f64,
        /// The most the device takes, rad.
        tolerance: f64,
    },
    /// A new trajectory while the arm moves on something other than a trajectory.
    #[error("the arm is moving; stop it first")]
    Moving,
    /// A servo target with a joint that is not a finite number.
    #[error("servo target is not finite")]
    TargetNotFinite,
    /// A servo target outside the joint limits; `joint` counts from 1.
    #[error("servo target puts joint {joint} at {value:.4} rad, outside its limits")]
    TargetOutOfLimits {
        /// The joint, from 1.
        joint: usize,
        /// Its target, rad.
        value: f64,
    },
    /// A platform target outside its travel, m.
    #[error("{position} m is outside the platform's travel of ±{travel} m")]
    BeyondTravel {
        /// The target, m along the row.
        position: f64,
        /// The travel either side of the start, m.
        travel: f64,
    },
    /// A platform drive while the named arm moves.
    #[error("arm {0} is moving")]
    ArmMoving(String),
    /// A platform drive while the gripper holds a fruit not yet cut free.
    #[error("the gripper holds a fruit still on the plant")]
    HoldingAttachedFruit,
    /// The controller refused to write a register, with its status byte.
    #[error("{register} refused (status {status:#04x})")]
    Register {
        /// The register's name.
        register: String,
        /// The reply's status byte.
        status: u8,
    },
    /// The servo answered an instruction with an error, in its protocol's words.
    #[error("the servo refused: {0}")]
    Servo(String),
}

/// Trouble a tool reports about itself.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ToolTrouble {
    /// The servo raised its hardware alarm: these faults, in plain words.
    #[error("servo alarm: {}", .0.join(", "))]
    ServoAlarm(Vec<&'static str>),
    /// The tool stopped short of its target for longer than a full stroke takes.
    #[error(
        "stalled at {open_percent:.0} % open on the way to {target_percent:.0} % ({stroke_ms} ms)"
    )]
    Stalled {
        /// Where it stands, % open.
        open_percent: f64,
        /// Where it was sent, % open.
        target_percent: f64,
        /// Its full stroke time, ms.
        stroke_ms: u128,
    },
}

/// A fault that stops an arm, as its controller reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ArmFault {
    /// The arm touched something in the world or the other arm (the xArm's collision
    /// detection, error C31).
    Collision {
        /// The arm's link involved.
        link: String,
        /// The other body.
        with: String,
    },
    /// Two links of the same arm touched (the xArm's self-collision check, C22).
    SelfCollision {
        /// One link.
        link: String,
        /// The other link.
        with: String,
    },
    /// A joint reached its position limit (C23).
    JointLimit {
        /// Zero-based joint index.
        joint: usize,
    },
    /// Any other controller error code.
    Controller {
        /// The controller's error code.
        code: u8,
    },
}

impl ArmFault {
    /// The xArm controller error code for this fault.
    pub fn code(&self) -> u8 {
        match self {
            ArmFault::Collision { .. } => 31,
            ArmFault::SelfCollision { .. } => 22,
            ArmFault::JointLimit { .. } => 23,
            ArmFault::Controller { code } => *code,
        }
    }

    /// Whether the arm touched something or itself, however it was reported (a real xArm
    /// says only its code: 31 for a collision, 22 for a self-collision).
    pub fn is_contact(&self) -> bool {
        matches!(self.code(), 22 | 31)
    }
}

/// What an xArm controller error code means (UFactory's documented codes, in plain words).
pub fn controller_error(code: u8) -> Option<&'static str> {
    Some(match code {
        1 => "the controller's emergency stop is pressed",
        2 => "the control box's emergency stop input is triggered",
        3 => "the three-state switch's emergency stop is pressed",
        10 => "a servo motor failed",
        11 => "joint 1's servo motor failed",
        12 => "joint 2's servo motor failed",
        13 => "joint 3's servo motor failed",
        14 => "joint 4's servo motor failed",
        15 => "joint 5's servo motor failed",
        16 => "joint 6's servo motor failed",
        17 => "joint 7's servo motor failed",
        18 => "the force-torque sensor stopped answering",
        19 => "the end effector stopped answering",
        21 => "kinematics error",
        22 => "self-collision",
        23 => "a joint angle is beyond its limit",
        24 => "a speed is beyond its limit",
        25 => "planning error",
        26 => "real-time system error",
        27 => "command reply error",
        28 => "the end module stopped answering",
        30 => "a feedback speed is beyond its limit",
        31 => "collision: abnormal motor current",
        32 => "a three-point circle could not be computed",
        33 => "controller GPIO error",
        34 => "recording timed out",
        35 => "the safety boundary was reached",
        36 => "too many delayed commands",
        37 => "abnormal motion in manual mode",
        38 => "abnormal joint angle",
        39 => "the power board's processors stopped talking to each other",
        40 => "a joint trajectory could not be solved",
        41 => "the friction file is invalid",
        42 => "the calibration file is invalid",
        50 => "the force-torque sensor could not be read",
        51 => "the force-torque sensor's mode could not be set",
        52 => "the force-torque sensor could not be zeroed",
        53 => "the force-torque sensor is overloaded",
        60 => "the linear speed is beyond its limit in servo mode",
        110 => "the arm's base board stopped answering",
        111 => "an external RS-485 device stopped answering",
        _ => return None,
    })
}

impl std::fmt::Display for ArmFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ArmFault::Collision { link, with } => write!(f, "C31: {link} hit {with}"),
            ArmFault::SelfCollision { link, with } => {
                write!(f, "C22: self-collision of {link} with {with}")
            }
            ArmFault::JointLimit { joint } => write!(f, "C23: joint {} at its limit", joint + 1),
            ArmFault::Controller { code } => write!(
                f,
                "C{code}: {}",
                controller_error(*code).unwrap_or("controller error")
            ),
        }
    }
}

/// What an arm is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ArmMotion {
    /// Enabled and standing still, ready for a command.
    Ready,
    /// Running a trajectory.
    Executing,
    /// In servo mode, following streamed targets.
    Servoing,
    /// Stopped by a stop command or a fault; a new command restarts it (after clearing a fault).
    Stopped,
}

/// One state report of an arm.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmState {
    /// When the state was measured.
    pub stamp: Seconds,
    /// Joint positions, rad.
    pub positions: Joints,
    /// Joint velocities, rad/s.
    pub velocities: Joints,
    /// What the arm is doing.
    pub motion: ArmMotion,
    /// The active fault, if any.
    pub fault: Option<ArmFault>,
}

/// A 7-DOF arm (UFactory xArm7).
pub trait Arm: Send {
    /// The arm's name in the rig.
    fn name(&self) -> &str;
    /// The latest state report.
    fn state(&mut self) -> Result<ArmState, HalError>;
    /// Starts a trajectory; returns at once. The trajectory must start within a small tolerance
    /// of the current position and respect the arm's limits, or it is refused and nothing moves.
    fn execute(&mut self, trajectory: &JointTrajectory) -> Result<(), HalError>;
    /// Streams one joint target (servo mode); the arm moves towards the latest target under its
    /// speed and acceleration limits. The caller paces the stream (100 Hz).
    fn servo(&mut self, target: &Joints) -> Result<(), HalError>;
    /// Decelerates to a stop as fast as the limits allow and drops the current command.
    fn stop(&mut self) -> Result<(), HalError>;
    /// Clears a fault so the arm accepts commands again (it stays where it is).
    fn clear_fault(&mut self) -> Result<(), HalError>;
}

/// Which tool a [`Tool`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ToolKind {
    /// The soft gripper that holds the fruit.
    Gripper,
    /// The peduncle cutter.
    Cutter,
}

/// One state report of a tool.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ToolState {
    /// When the state was measured.
    pub stamp: Seconds,
    /// Current opening, percent (0 closed, 100 fully open).
    pub open_percent: f64,
    /// Commanded opening, percent.
    pub target_percent: f64,
    /// Whether it stopped short of its commanded opening on something, pushing at its force
    /// limit (the soft gripper on a fruit).
    #[serde(default)]
    pub holding: bool,
}

impl ToolState {
    /// Whether the tool has reached its commanded opening, or holds what stopped it.
    pub fn settled(&self) -> bool {
        self.holding || (self.open_percent - self.target_percent).abs() < 0.5
    }
}

/// A one-motor end effector commanded by opening (the gripper or the cutter).
pub trait Tool: Send {
    /// Which tool this is.
    fn kind(&self) -> ToolKind;
    /// Commands an opening in percent; returns at once, the tool takes its actuation time.
    fn command(&mut self, open_percent: f64) -> Result<(), HalError>;
    /// The latest state report.
    fn state(&mut self) -> Result<ToolState, HalError>;
}

/// One state report of the mobile platform.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlatformState {
    /// When the state was measured.
    pub stamp: Seconds,
    /// Distance driven along the plant row since the platform was started, m (+ is the platform
    /// frame's +y).
    pub position: f64,
    /// Where it was last commanded to go along the row, m.
    pub target: f64,
    /// Whether it is moving.
    pub moving: bool,
}

/// The mobile base that carries both arms along the plant row (the Clearpath Warthog): it drives
/// straight along the row, the platform frame riding with it.
pub trait Platform: Send {
    /// The platform's name.
    fn name(&self) -> &str;
    /// The latest state report.
    fn state(&mut self) -> Result<PlatformState, HalError>;
    /// Starts driving to `position` along the row, m; returns at once. Refused, and nothing
    /// moves, outside the platform's travel, while an arm moves or while a held fruit is still
    /// on the plant.
    fn drive_to(&mut self, position: f64) -> Result<(), HalError>;
    /// Brakes to a stop where it is.
    fn stop(&mut self) -> Result<(), HalError>;
}

/// One frame of an RGB-D camera. Serialised without its pixels (recordings keep them as
/// images on their own channels).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RgbdFrame {
    /// When the frame was exposed.
    pub stamp: Seconds,
    /// Pinhole model shared by colour and depth (depth is aligned to colour).
    pub intrinsics: Intrinsics,
    /// Colour, sRGB 8-bit, RGB interleaved, row-major from the top-left.
    #[serde(skip)]
    pub colour: Vec<u8>,
    /// Depth in units of `depth_scale`, row-major; 0 means no reading.
    #[serde(skip)]
    pub depth: Vec<u16>,
    /// Metres per depth unit.
    pub depth_scale: f64,
    /// Pose of the optical frame (z forward, x right, y down) in the platform frame at `stamp`.
    pub camera_pose: Isometry3<f64>,
    /// Per-pixel truth, only from the simulator.
    #[serde(skip)]
    pub truth: Option<FrameTruth>,
}

impl RgbdFrame {
    /// Depth at pixel (u, v) in metres, `None` where there is no reading.
    pub fn depth_at(&self, u: u32, v: u32) -> Option<f64> {
        let raw = *self.depth.get((v * self.intrinsics.width + u) as usize)?;
        (raw != 0).then_some(raw as f64 * self.depth_scale)
    }
}

/// Object classes the simulator labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum PixelClass {
    /// Nothing (sky, far background).
    Background = 0,
    /// A pepper fruit body.
    Pepper = 1,
    /// A peduncle.
    Peduncle = 2,
    /// A leaf.
    Leaf = 3,
    /// A plant stem.
    Stem = 4,
    /// The robot: arms, tools, platform, bin.
    Robot = 5,
    /// The ground.
    Ground = 6,
}

/// Ground-truth labels of a simulated frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTruth {
    /// Class per pixel ([`PixelClass`] as u8), row-major.
    pub class: Vec<u8>,
    /// Pepper instance per pixel: 0 for none, else the pepper's index + 1. Fruit and peduncle of one
    /// pepper share the instance.
    pub instance: Vec<u16>,
    /// True depth in metres before noise, row-major; 0 where nothing was hit.
    pub depth: Vec<f32>,
}

/// Where a palm camera is now, in the platform frame: its arm's tool pose and the hand-eye
/// calibration, from whoever knows where the arm is (a real camera does not know where it is).
pub type CameraPlacement = Box<dyn FnMut() -> Result<Isometry3<f64>, HalError> + Send>;

/// An RGB-D camera (RealSense D405).
pub trait RgbdCamera: Send {
    /// The camera's name (the arm it rides on).
    fn name(&self) -> &str;
    /// The pinhole model of its frames.
    fn intrinsics(&self) -> Intrinsics;
    /// Captures a frame now.
    fn capture(&mut self) -> Result<RgbdFrame, HalError>;
}

/// One reading of the leader arms (GELLO): each arm's joints, already mapped to the
/// follower's, and its trigger squeeze.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderReading {
    /// Joints per arm, rad, in the rig's arm order.
    pub arms: Vec<[f64; DOF]>,
    /// Trigger squeeze per arm, 0 (open) ..= 1 (closed), where the leader has one.
    pub triggers: Vec<Option<f64>>,
}

/// The operator's leader arms (GELLO: Dynamixel replicas of the follower arms).
pub trait Leader: Send {
    /// The leader's name.
    fn name(&self) -> &str;
    /// Reads every leader arm now.
    fn read(&mut self) -> Result<LeaderReading, HalError>;
}

/// The source of time. The simulator's clock advances the world when a caller sleeps.
pub trait Clock: Send + Sync {
    /// Seconds since the epoch.
    fn now(&self) -> Seconds;
    /// Returns once `now() >= t`.
    fn sleep_until(&self, t: Seconds);
    /// Sleeps for `dt` seconds.
    fn sleep(&self, dt: Seconds) {
        self.sleep_until(self.now() + dt);
    }
    /// Whether time passes on this clock while the caller computes (the wall's does; the
    /// simulator's stands still until someone sleeps), which says whether a cycle's clock
    /// intervals hold its compute already.
    fn runs_while_computing(&self) -> bool {
        true
    }
}

/// The wall's time, in seconds since the clock was made: a real rig's clock (the harvester's
/// waits are real waits, and its stamps line up with the devices' own).
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    epoch: std::time::Instant,
}

impl WallClock {
    /// A clock at 0 now.
    pub fn new() -> WallClock {
        WallClock {
            epoch: std::time::Instant::now(),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        WallClock::new()
    }
}

impl Clock for WallClock {
    fn now(&self) -> Seconds {
        self.epoch.elapsed().as_secs_f64()
    }
    fn sleep_until(&self, t: Seconds) {
        let left = t - self.now();
        if left > 0.0 {
            std::thread::sleep(std::time::Duration::from_secs_f64(left));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wall_clock_starts_at_zero_and_sleeps_until_its_deadline() {
        let clock = WallClock::new();
        assert!(clock.now() < 0.5);
        let until = clock.now() + 0.02;
        clock.sleep_until(until);
        assert!(clock.now() >= until);
        // A deadline gone by returns at once.
        clock.sleep_until(0.0);
    }

    #[test]
    fn a_lost_link_keeps_the_transport_error_to_look_into() {
        let io = std::io::Error::new(std::io::ErrorKind::TimedOut, "read timed out");
        let lost = HalError::Disconnected {
            device: "gripper".into(),
            cause: Cause::of(io),
        };
        assert_eq!(lost.to_string(), "gripper: not connected (read timed out)");
        let cause = StdError::source(&lost).expect("the cause is the source");
        let kind = cause
            .downcast_ref::<Cause>()
            .and_then(|c| c.error().downcast_ref::<std::io::Error>())
            .map(|e| e.kind());
        assert_eq!(kind, Some(std::io::ErrorKind::TimedOut));
        // Clones share the error; causes in the same words are equal, others not.
        assert_eq!(lost.clone(), lost);
        assert_eq!(Cause::said("no report yet"), Cause::said("no report yet"));
        assert_ne!(Cause::said("no report yet"), Cause::said("closed"));
    }

    #[test]
    fn controller_faults_read_as_plain_words_and_unknown_codes_say_so() {
        assert_eq!(
            ArmFault::Controller { code: 31 }.to_string(),
            "C31: collision: abnormal motor current"
        );
        assert_eq!(
            ArmFault::Controller { code: 14 }.to_string(),
            "C14: joint 4's servo motor failed"
        );
        assert_eq!(controller_error(99), None);
        assert_eq!(
            ArmFault::Controller { code: 99 }.to_string(),
            "C99: controller error"
        );
        assert_eq!(ArmFault::Controller { code: 99 }.code(), 99);
    }
}
