//! The GELLO link: leader samples from a station to the console over a WebSocket (tokio +
//! tungstenite). The messages ([`message`]), the console's server ([`server`]) and the
//! station's client ([`station`]).

pub mod message;
pub mod server;
pub mod station;

pub use message::{ConsoleMessage, Role, SampleError, StationMessage};
pub use server::{LinkConfig, LinkError, LinkServer, LinkStatus, StationInfo};
pub use station::{Station, StationConfig, StationError, StationStats};
