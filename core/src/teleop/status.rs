//! What teleoperation is doing, as the console shows it: the follower's state per arm, the
//! loop's regularity and the GELLO link's stations. The follower loop and the link server (in
//! drivers) fill these in; they are data, here so the console's web client can show them
//! without either.

use std::net::SocketAddr;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::Engagement;
use crate::robot::DOF;

/// One follower arm as the console shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmTeleop {
    /// Where it stands with its leader.
    pub engagement: Engagement,
    /// Leader minus follower per joint, rad.
    pub mismatch: [f64; DOF],
}

/// How regular the loop's period is: the deviation from the nominal period.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Jitter {
    /// Median deviation.
    pub p50: Duration,
    /// 99th-percentile deviation.
    pub p99: Duration,
    /// Largest deviation.
    pub max: Duration,
}

/// What teleoperation is doing.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TeleopStatus {
    /// Whether the follower drives the arms (only while the operator has taken over).
    pub enabled: bool,
    /// Per arm, while enabled.
    pub arms: Vec<ArmTeleop>,
    /// The link.
    pub link: LinkStatus,
    /// Ticks run.
    pub ticks: u64,
    /// The loop period's regularity over the last ticks.
    pub jitter: Jitter,
    /// The latest device problem, in words.
    pub problem: Option<String>,
    /// Why the follower's thread died (a panic), once it did: the arms were stopped and the
    /// loop drives nothing any more.
    #[serde(default)]
    pub died: Option<String>,
}

impl TeleopStatus {
    /// Whether any arm moves with its leader now (so jogging would fight it).
    pub fn following(&self) -> bool {
        self.enabled && self.arms.iter().any(|a| a.engagement.moving())
    }
}

/// What a station may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Its samples drive the arms.
    Control,
    /// It is connected but another station has control (it keeps watching; control is taken
    /// by connecting again once the other has left).
    Watch,
}

/// A connected station.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StationInfo {
    /// Its connection number.
    pub connection: u64,
    /// Its name.
    pub name: String,
    /// Where it connects from.
    pub peer: SocketAddr,
    /// Its role.
    pub role: Role,
}

/// The link as the console shows it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkStatus {
    /// Connected stations.
    pub stations: Vec<StationInfo>,
    /// Samples taken from the controller.
    pub samples: u64,
    /// Messages rejected (malformed, out of order, from a watcher).
    pub rejected: u64,
    /// Connections refused (bad token, no hello).
    pub refused: u64,
    /// The latest round trip to the controller.
    pub rtt: Option<Duration>,
    /// The median of the recent round trips.
    pub rtt_median: Option<Duration>,
    /// The latest problem, in words.
    pub last_problem: Option<String>,
}

impl LinkStatus {
    /// The controlling station's name.
    pub fn controller(&self) -> Option<&str> {
        self.stations
            .iter()
            .find(|s| s.role == Role::Control)
            .map(|s| s.name.as_str())
    }
}
