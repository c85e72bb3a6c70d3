//! vader-web: the operator console in a browser. `vader --web-listen ADDR` serves this crate
//! built for wasm32-unknown-unknown (by `./setup`, with wasm-bindgen) and a WebSocket; the page
//! folds the session's updates into `vader_ui`'s model and draws it with `vader_ui`'s panels.
//! Nothing of the pipeline, the simulator or the drivers is in it: only core's types,
//! kinematics and rules, which the model uses.
//!
//! [`client`] and [`console`] are the browser-independent part (tested natively); the page's
//! glue (the socket, eframe's web runner) is built for wasm32 only.

// Library code reports what failed; it does not unwrap (its unit tests may: clippy.toml).
#![warn(clippy::unwrap_used)]

pub mod client;
pub mod console;
#[cfg(target_arch = "wasm32")]
mod page;
pub mod review;
