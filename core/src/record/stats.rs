//! How a session's recording goes, as the console shows it. The recorder (in `vader-record`)
//! keeps these counts; they are data here so the console's web client can show them without the
//! recorder.

use serde::{Deserialize, Serialize};

/// What the recorder has done.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecorderStats {
    /// Messages written.
    pub written: u64,
    /// Messages dropped because the writer could not keep up.
    pub dropped: u64,
    /// The writer's error, if it stopped on one.
    pub error: Option<String>,
    /// Whether the writer's thread died of a panic (the error holds its message): a fault of
    /// the recorder itself, which the console treats as a dead worker and stops the robot for.
    #[serde(default)]
    pub writer_died: bool,
}
