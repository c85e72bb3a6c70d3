//! vader-app: the `vader` command line and the operator console.

// Library code reports what failed; it does not unwrap (its unit tests may: clippy.toml).
#![warn(clippy::unwrap_used)]

pub mod cli;
pub mod console;
pub mod live;
pub mod stop;
pub mod web;

/// Sends `tracing` output to stderr, filtered by `RUST_LOG` (default: warnings and errors).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}
