//! vader-tests: end-to-end tests across VADER's crates. This library holds the helpers the test
//! files share.

// Library code reports what failed; it does not unwrap (its unit tests may: clippy.toml).
#![warn(clippy::unwrap_used)]

pub mod decoders;
pub mod foxglove_client;

/// What one `vader` invocation produced.
#[cfg(feature = "cli")]
#[derive(Debug)]
pub struct CliRun {
    /// Exit code.
    pub code: i32,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
}

/// Runs the `vader` command line in-process with `args` (without the program name).
#[cfg(feature = "cli")]
pub fn vader(args: &[&str]) -> CliRun {
    let mut out = Vec::new();
    let (code, stderr) = vader_into(args, &mut out);
    CliRun {
        code,
        stdout: String::from_utf8(out).expect("utf-8 output"),
        stderr,
    }
}

/// As [`vader`], its standard output written to `out` as it goes (a test that must act on a
/// line the command prints while it runs); returns the exit code and standard error.
#[cfg(feature = "cli")]
pub fn vader_into(args: &[&str], out: &mut dyn std::io::Write) -> (i32, String) {
    let mut err = Vec::new();
    let argv = std::iter::once("vader").chain(args.iter().copied());
    let code = vader_app::cli::run(argv, out, &mut err);
    (code, String::from_utf8(err).expect("utf-8 errors"))
}

pub use vader_testkit::scratch;
