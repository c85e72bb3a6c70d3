//! The session format: the channels and their versioned schemas ([`channels`]) and their
//! messages ([`messages`]; Foxglove's come from its SDK). Writing and reading session files (a
//! writer thread, a mapped file) is I/O and lives in the `vader-record` crate.

pub mod channels;
pub mod messages;
pub mod stats;

pub use stats::RecorderStats;
