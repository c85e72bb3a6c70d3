//! The `vader` binary. Everything lives in the library so tests can drive the CLI in-process.

use std::process::ExitCode;

fn main() -> ExitCode {
    vader_app::init_logging();
    let code = vader_app::cli::run(
        std::env::args_os(),
        &mut std::io::stdout().lock(),
        &mut std::io::stderr().lock(),
    );
    ExitCode::from(code as u8)
}
