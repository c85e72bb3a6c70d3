//! `vader devices`: every device a devices file names, probed and reported ready or not.

use std::io::Write;
use std::path::Path;
use std::time::Duration;

use anyhow::Result;
use vader_core::robot::Rig;
use vader_drivers::device_config::{DevicesConfig, probe};

use super::exit;

/// Probes each device of the file at `config` (none: everything is simulated), waiting up to
/// `timeout_ms` for each; exit code [`exit::NEGATIVE`] when one is not ready.
pub fn execute(
    rig: &Rig,
    config: Option<&Path>,
    timeout_ms: u64,
    out: &mut dyn Write,
) -> Result<i32> {
    let devices = match config {
        Some(path) => DevicesConfig::load(path, rig)?,
        None => {
            writeln!(
                out,
                "no devices file: every device runs on the built-in simulator"
            )?;
            return Ok(exit::OK);
        }
    };
    let reports = probe(&devices, rig, Duration::from_millis(timeout_ms));
    for r in &reports {
        match &r.state {
            Ok(state) => writeln!(out, "{}: {}: {state}", r.device, r.driver)?,
            Err(why) => writeln!(out, "{}: {}: NOT READY: {why}", r.device, r.driver)?,
        }
    }
    Ok(if reports.iter().all(|r| r.state.is_ok()) {
        exit::OK
    } else {
        exit::NEGATIVE
    })
}
