//! Session recording: the channels and their versioned schemas ([`channels`]), their messages
//! ([`messages`]; Foxglove's come from its SDK), the recorder ([`writer`]: MCAP through the `mcap` crate, off the pipeline's
//! threads, crash-safe to the last second) and the reader ([`reader`]: indexed reads of a mapped file; recovers a file cut short).

pub mod channels;
pub mod messages;
pub mod reader;
pub mod writer;

pub use reader::{ChannelInfo, OpenError, Payload, RecordedMessage, Recording};
pub use writer::{Mirror, Out, Recorder, RecorderError, RecorderStats};
