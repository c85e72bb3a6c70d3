//! The GELLO link: leader samples from a station to the console over a WebSocket (tokio +
//! tungstenite). The messages ([`message`]), the console's server ([`server`]) and the
//! station's client ([`station`]).

pub mod message;
pub mod server;
pub mod station;

pub use message::{ConsoleMessage, SampleError, StationMessage};
pub use server::{LinkConfig, LinkError, LinkServer};
// What the link reports is core's data (the console's web client shows it without drivers).
pub use station::{Station, StationConfig, StationError, StationStats};
pub use vader_core::teleop::{LinkStatus, Role, StationInfo};
