//! The `vader` binary. Everything lives in the library so tests can drive the CLI in-process.

use std::process::ExitCode;

fn main() -> ExitCode {
    vader_app::init_logging();
    // Not locked for the whole run: other threads log to stderr through `tracing` meanwhile.
    let code = vader_app::cli::run(
        std::env::args_os(),
        &mut std::io::stdout(),
        &mut std::io::stderr(),
    );
    ExitCode::from(code as u8)
}
