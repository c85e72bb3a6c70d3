//! Reading a session back: every message with its channel, in file order. A file cut short (a
//! session killed mid-write) is read up to its last complete chunk, with a warning; channels
//! VADER does not know, and newer versions of its own, are kept and named in a warning.

use std::collections::BTreeMap;
use std::path::Path;

use serde::de::DeserializeOwned;

use super::channels::{ChannelSpec, spec};

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedMessage {
    /// Its channel's topic.
    pub topic: String,
    /// When it was logged, ns of clock time.
    pub log_time: u64,
    /// Its bytes (JSON on VADER's channels).
    pub data: Vec<u8>,
}

/// A channel found in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// Its schema's name.
    pub schema: String,
    /// Its schema version (metadata `version`), if given.
    pub version: Option<u32>,
    /// How many messages it has.
    pub messages: usize,
}

/// A recorded session, read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    /// Every message, in file order.
    pub messages: Vec<RecordedMessage>,
    /// The channels, by topic.
    pub channels: BTreeMap<String, ChannelInfo>,
    /// What was odd about the file (cut short, unknown channels, unreadable messages).
    pub warnings: Vec<String>,
}

impl Recording {
    /// Reads the file at `path`.
    pub fn open(path: &Path) -> Result<Recording, String> {
        let bytes =
            std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Recording::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Reads a recording from its bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Recording, String> {
        if !bytes.starts_with(mcap::MAGIC) {
            return Err("not an MCAP recording (no MCAP magic at its start)".into());
        }
        let stream =
            mcap::MessageStream::new(bytes).map_err(|e| format!("not an MCAP recording ({e})"))?;
        let mut recording = Recording::default();
        for message in stream {
            match message {
                Ok(m) => {
                    let channel = recording
                        .channels
                        .entry(m.channel.topic.clone())
                        .or_insert_with(|| ChannelInfo {
                            schema: m
                                .channel
                                .schema
                                .as_ref()
                                .map_or(String::new(), |s| s.name.clone()),
                            version: m
                                .channel
                                .metadata
                                .get("version")
                                .and_then(|v| v.parse().ok()),
                            messages: 0,
                        });
                    channel.messages += 1;
                    recording.messages.push(RecordedMessage {
                        topic: m.channel.topic.clone(),
                        log_time: m.log_time,
                        data: m.data.into_owned(),
                    });
                }
                Err(e) => {
                    recording.warnings.push(format!(
                        "the file ends early or is damaged ({e}): read {} messages up to its last complete chunk",
                        recording.messages.len()
                    ));
                    break;
                }
            }
        }
        for (topic, info) in &recording.channels {
            match spec(topic) {
                None => recording.warnings.push(format!(
                    "unknown channel {topic} (schema {}): kept, not interpreted",
                    info.schema
                )),
                Some(known) if info.version.is_some_and(|v| v > known.version) => {
                    recording.warnings.push(format!(
                        "{topic} is version {}, newer than this build's {}: read as far as it goes",
                        info.version.unwrap_or_default(),
                        known.version
                    ))
                }
                Some(_) => {}
            }
        }
        Ok(recording)
    }

    /// How many messages `channel` has.
    pub fn count(&self, channel: &ChannelSpec) -> usize {
        self.channels.get(channel.topic).map_or(0, |c| c.messages)
    }

    /// Every message of `channel` decoded, with its log time in ns; undecodable ones are left
    /// out and counted in the returned warning.
    pub fn decode<T: DeserializeOwned>(
        &self,
        channel: &ChannelSpec,
    ) -> (Vec<(u64, T)>, Option<String>) {
        let mut bad = 0;
        let decoded = self
            .messages
            .iter()
            .filter(|m| m.topic == channel.topic)
            .filter_map(|m| match serde_json::from_slice(&m.data) {
                Ok(v) => Some((m.log_time, v)),
                Err(_) => {
                    bad += 1;
                    None
                }
            })
            .collect();
        let warning =
            (bad > 0).then(|| format!("{}: {bad} messages could not be read", channel.topic));
        (decoded, warning)
    }
}
