//! VADER's own messages of each recorded channel (JSON), as they are written and read back; the
//! Foxglove channels' messages are the SDK's (`foxglove::messages`).

use foxglove::messages::Timestamp;
use serde::{Deserialize, Serialize};

use crate::hal::Seconds;
use crate::harvest::{CycleRecord, Outcome, Phase, PhaseTimes};

/// Foxglove's timestamp of `t` s (negative and non-finite times are 0; past 2106 it saturates).
pub fn timestamp(t: Seconds) -> Timestamp {
    let ns = nanoseconds(t);
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

/// `t` s in whole nanoseconds (an MCAP log time); negative and non-finite times are 0.
pub fn nanoseconds(t: Seconds) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

/// A phase change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransitionMessage {
    /// When, clock time, s.
    pub at: Seconds,
    /// The phase left.
    pub from: Phase,
    /// The phase entered.
    pub to: Phase,
    /// Time spent in `from`, s.
    pub spent: Seconds,
    /// The machine's reason for the transition.
    pub reason: String,
}

/// An operator command and the harvester's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandMessage {
    /// When, clock time, s.
    pub at: Seconds,
    /// The command, in words.
    pub command: String,
    /// Whether it was taken.
    pub taken: bool,
    /// Why it was refused.
    pub refused: Option<String>,
}

/// A harvest cycle's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CycleMessage {
    /// Cycle number from 0.
    pub index: usize,
    /// Start and end, clock time, s.
    pub span: (Seconds, Seconds),
    /// The target's centre, platform frame, m.
    pub target: [f64; 3],
    /// The target estimate's quality, 0..1.
    pub quality: f64,
    /// Where the time went.
    pub times: PhaseTimes,
    /// How it ended.
    pub outcome: Outcome,
    /// The phase it ended in.
    pub last_phase: Phase,
    /// The platform's position along the row, m.
    pub row: f64,
}

impl From<&CycleRecord> for CycleMessage {
    fn from(c: &CycleRecord) -> Self {
        let centre = c.target.centre;
        CycleMessage {
            index: c.index,
            span: c.span,
            target: [centre.x, centre.y, centre.z],
            quality: c.target.quality,
            times: c.times,
            outcome: c.outcome.clone(),
            last_phase: c.last_phase,
            row: c.row,
        }
    }
}

/// One arm as its device reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmMessage {
    /// The arm's name in the rig.
    pub name: String,
    /// Joint positions, rad.
    pub positions: Vec<f64>,
    /// What it is doing, in words.
    pub motion: String,
    /// Its fault, in words.
    pub fault: Option<String>,
}

/// A tool's opening.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ToolMessage {
    /// Current opening, percent.
    pub open_percent: f64,
    /// Commanded opening, percent.
    pub target_percent: f64,
}

/// The platform along the row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlatformMessage {
    /// Where it is, m.
    pub position: f64,
    /// Where it goes, m.
    pub target: f64,
    /// Whether it moves.
    pub moving: bool,
}

/// Every device at one instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeviceStateMessage {
    /// Clock time, s.
    pub time: Seconds,
    /// Each arm in the rig's order.
    pub arms: Vec<ArmMessage>,
    /// The gripper and the cutter.
    pub tools: Vec<ToolMessage>,
    /// The platform's position and motion.
    pub platform: PlatformMessage,
}

/// One follower arm's standing with its leader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeleopArmMessage {
    /// In words (following, refused, holding ...).
    pub engagement: String,
    /// Leader minus follower per joint, rad.
    pub mismatch: Vec<f64>,
}

/// What teleoperation was doing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeleopMessage {
    /// Whether the follower drove the arms.
    pub enabled: bool,
    /// The station in control.
    pub controller: Option<String>,
    /// The latest round trip, ms.
    pub rtt_ms: Option<f64>,
    /// Samples taken so far.
    pub samples: u64,
    /// Each arm.
    pub arms: Vec<TeleopArmMessage>,
}

/// One follower tick while a GELLO leader drives (100 Hz): the leader sample it followed and
/// what it sent each arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeleopTickMessage {
    /// Clock time, s (the session's latest, when recorded).
    pub time: Seconds,
    /// The leader sample's sequence number and station stamp, s (none: no sample yet).
    pub leader_seq: Option<u64>,
    /// The leader sample's stamp on the station's clock, s.
    pub leader_stamp: Option<f64>,
    /// Each leader's joints, mapped to the follower's, rad.
    pub leader: Vec<[f64; 7]>,
    /// Each leader's trigger squeeze, 0..1.
    pub triggers: Vec<Option<f64>>,
    /// Each arm's joint target sent (none: held).
    pub targets: Vec<Option<[f64; 7]>>,
    /// Each arm's tool opening sent, percent (none: unchanged).
    pub tools: Vec<Option<f64>>,
    /// Each arm's standing, in words.
    pub engagement: Vec<String>,
}

/// A camera image as files recorded before Foxglove's SDK came in hold it (version 1 of the
/// camera channels: `foxglove.CompressedImage` in JSON, its bytes in base64); review still reads
/// them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JsonCompressedImage {
    /// The encoded image.
    #[serde(with = "base64_bytes")]
    pub data: Vec<u8>,
    /// `png` or `jpeg`.
    pub format: String,
}

/// Bytes as a base64 string.
mod base64_bytes {
    use base64::Engine;
    use base64::engine::general_purpose::STANDARD;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&STANDARD.encode(bytes))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = String::deserialize(d)?;
        STANDARD.decode(text).map_err(serde::de::Error::custom)
    }
}
