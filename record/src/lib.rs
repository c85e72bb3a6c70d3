//! vader-record: session files on disk. The core defines what a session holds (its channels,
//! schemas and messages, `vader_core::record`); this crate writes them to an MCAP file from a
//! thread of its own ([`writer`]: the pipeline never waits on the disk, a killed session loses
//! at most its last second, a live server mirrors every message) and reads them back
//! ([`reader`]: the file mapped, not loaded; a file cut short recovered up to its last complete
//! record).

// Library code reports what failed; it does not unwrap (its unit tests may: clippy.toml).
#![warn(clippy::unwrap_used)]

pub mod reader;
pub mod writer;

pub use reader::{ChannelInfo, OpenError, Payload, RecordedMessage, Recording};
pub use writer::{Mirror, Out, Recorder, RecorderError};
