//! What a GELLO station and the console say to each other: JSON text frames, one message each,
//! tagged by `type`.

use serde::{Deserialize, Serialize};
use vader_core::teleop::{LeaderSample, Role};

/// A station's messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum StationMessage {
    /// The first message: who it is, its token, and whether it asks to control the arms.
    Hello {
        /// The shared secret the console was started with.
        token: String,
        /// The station's name, shown in the console.
        station: String,
        /// Whether it asks for control (else it only watches).
        control: bool,
    },
    /// A leader reading.
    Sample {
        /// The leaders' joints and triggers at one instant.
        sample: LeaderSample,
    },
    /// The answer to a [`ConsoleMessage::Ping`].
    Pong {
        /// The ping's id.
        id: u64,
    },
}

/// The console's messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ConsoleMessage {
    /// The station is in, with this role.
    Welcome {
        /// Its role.
        role: Role,
        /// The controlling station's name, if any.
        controller: Option<String>,
    },
    /// The station is not let in (the connection closes after this).
    Refused {
        /// The console's words: a wrong token, a full room, no hello in time.
        reason: String,
    },
    /// A sample was taken.
    Ack {
        /// Its sequence number.
        seq: u64,
    },
    /// A message was not taken (the connection stays).
    Rejected {
        /// The console's words: a malformed sample, one out of order, a watcher sending.
        reason: String,
    },
    /// Asks for a [`StationMessage::Pong`], to measure the round trip.
    Ping {
        /// An id to echo.
        id: u64,
    },
}

/// What is wrong with a leader sample's shape; sent back to the station as the rejection's
/// reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SampleError {
    /// It does not carry one joint vector per arm of the rig.
    #[error("sample {seq} has {got} arms; the rig has {arms}")]
    Arms {
        /// The sample's number.
        seq: u64,
        /// Arms in the sample.
        got: usize,
        /// Arms of the rig.
        arms: usize,
    },
    /// It carries more triggers than arms.
    #[error("sample {seq} has {got} triggers for {arms} arms")]
    Triggers {
        /// The sample's number.
        seq: u64,
        /// Triggers in the sample.
        got: usize,
        /// Arms of the rig.
        arms: usize,
    },
    /// A joint is NaN or infinite.
    #[error("sample {seq}: arm {arm} joint {joint} is not a number")]
    Joint {
        /// The sample's number.
        seq: u64,
        /// Which arm, from 1.
        arm: usize,
        /// Which joint, from 1.
        joint: usize,
    },
    /// A trigger's squeeze is outside 0..=1.
    #[error("sample {seq}: trigger {value} is outside 0..1")]
    Trigger {
        /// The sample's number.
        seq: u64,
        /// The squeeze sent.
        value: f64,
    },
    /// The stamp is NaN or infinite.
    #[error("sample {seq}: the stamp is not a number")]
    Stamp {
        /// The sample's number.
        seq: u64,
    },
}

/// Checks a sample's shape before anything looks at its numbers: the rig's arm count, finite
/// joints and triggers within 0..=1.
pub fn check_sample(sample: &LeaderSample, arms: usize) -> Result<(), SampleError> {
    let seq = sample.seq;
    if sample.arms.len() != arms {
        return Err(SampleError::Arms {
            seq,
            got: sample.arms.len(),
            arms,
        });
    }
    if sample.triggers.len() > arms {
        return Err(SampleError::Triggers {
            seq,
            got: sample.triggers.len(),
            arms,
        });
    }
    if let Some((a, j)) = sample
        .arms
        .iter()
        .enumerate()
        .find_map(|(a, q)| q.iter().position(|v| !v.is_finite()).map(|j| (a, j)))
    {
        return Err(SampleError::Joint {
            seq,
            arm: a + 1,
            joint: j + 1,
        });
    }
    if let Some(&value) = sample
        .triggers
        .iter()
        .flatten()
        .find(|t| !(0.0..=1.0).contains(*t))
    {
        return Err(SampleError::Trigger { seq, value });
    }
    if !sample.stamp.is_finite() {
        return Err(SampleError::Stamp { seq });
    }
    Ok(())
}
