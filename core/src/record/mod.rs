//! Session recording: the channels and their versioned schemas ([`channels`]), their messages
//! ([`messages`]), the recorder ([`writer`]: MCAP through the `mcap` crate, off the pipeline's
//! threads, crash-safe to the last second) and the reader ([`reader`]: recovers a file cut short).

pub mod channels;
pub mod messages;
pub mod reader;
pub mod writer;

pub use reader::{ChannelInfo, RecordedMessage, Recording};
pub use writer::{Out, Recorder, RecorderStats};
