//! GELLO teleoperation, the pure part: the leader-to-follower joint map and its calibration
//! ([`map`]), the follower's safety filter, takeover alignment and watchdog ([`follower`]), and
//! what the console shows of both ([`status`]).
//! The link that carries samples and the loop that drives the arms live in drivers and app.

pub mod follower;
pub mod map;
pub mod status;

pub use follower::{
    ArmLimits, ArmTick, Engagement, Follower, LeaderSample, TeleopOptions, Unfollowable,
};
pub use map::{JointMap, MapError, Trigger, calibrate};
pub use status::{ArmTeleop, Jitter, LinkStatus, Role, StationInfo, TeleopStatus};
