//! What a GELLO station and the console say to each other: JSON text frames, one message each,
//! tagged by `type`.

use serde::{Deserialize, Serialize};
use vader_core::teleop::LeaderSample;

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
        /// The reading.
        sample: LeaderSample,
    },
    /// The answer to a [`ConsoleMessage::Ping`].
    Pong {
        /// The ping's id.
        id: u64,
    },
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
        /// Why.
        reason: String,
    },
    /// A sample was taken.
    Ack {
        /// Its sequence number.
        seq: u64,
    },
    /// A message was not taken (the connection stays).
    Rejected {
        /// Why.
        reason: String,
    },
    /// Asks for a [`StationMessage::Pong`], to measure the round trip.
    Ping {
        /// An id to echo.
        id: u64,
    },
}

/// Checks a sample's shape before anything looks at its numbers: the rig's arm count, finite
/// joints and triggers within 0..=1.
pub fn check_sample(sample: &LeaderSample, arms: usize) -> Result<(), String> {
    if sample.arms.len() != arms {
        return Err(format!(
            "sample {} has {} arms; the rig has {arms}",
            sample.seq,
            sample.arms.len()
        ));
    }
    if sample.triggers.len() > arms {
        return Err(format!(
            "sample {} has {} triggers for {arms} arms",
            sample.seq,
            sample.triggers.len()
        ));
    }
    if let Some((a, j)) = sample
        .arms
        .iter()
        .enumerate()
        .find_map(|(a, q)| q.iter().position(|v| !v.is_finite()).map(|j| (a, j)))
    {
        return Err(format!(
            "sample {}: arm {} joint {} is not a number",
            sample.seq,
            a + 1,
            j + 1
        ));
    }
    if let Some(t) = sample
        .triggers
        .iter()
        .flatten()
        .find(|t| !(0.0..=1.0).contains(*t))
    {
        return Err(format!(
            "sample {}: trigger {t} is outside 0..1",
            sample.seq
        ));
    }
    if !sample.stamp.is_finite() {
        return Err(format!("sample {}: the stamp is not a number", sample.seq));
    }
    Ok(())
}
