//! `vader review FILE`: a recorded session in the console's window, served to browsers too with
//! `--web-listen ADDR` (each browser with its own cursor), or only to browsers with
//! `--no-window` on a machine with no display (the farm's server).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Result;
use clap::Args;
use vader_core::harvest::HarvestOptions;
use vader_core::robot::Rig;

use super::web::{self, WebArgs};
use crate::console::{self, review};
use crate::web::{Recorded, Serving};

/// How often a window-less review looks for the stop signal.
const STOP_POLL: Duration = Duration::from_millis(100);

/// What to review and where.
#[derive(Debug, Args)]
pub struct ReviewArgs {
    /// The session file.
    pub session: PathBuf,
    /// The web console.
    #[command(flatten)]
    pub web: WebArgs,
    /// Open no window: only serve the session to browsers (needs --web-listen), until stopped
    /// (Ctrl-C).
    #[arg(long, requires = "web_listen")]
    pub no_window: bool,
}

/// Reviews `args.session`; returns when the window closes (or, without one, at a stop
/// signal), with the exit status.
pub fn execute(
    rig: &Rig,
    rig_path: &std::path::Path,
    args: &ReviewArgs,
    out: &mut dyn std::io::Write,
) -> Result<i32> {
    let Some(addr) = args.web.web_listen else {
        console::review(rig.clone(), &args.session)?;
        let stop = crate::stop::install()?;
        return Ok(stop.exit("the review window closed", out)?);
    };
    writeln!(out, "reading {}", args.session.display())?;
    let replay = review::load(&args.session)?;
    for warning in &replay.warnings {
        tracing::warn!("{}: {warning}", args.session.display());
    }
    let recorded = Arc::new(Recorded::new(&replay)?);
    let harvest = HarvestOptions::default();
    let serving = Serving::Review(recorded);
    // Held until the review ends (by the window, when there is one): dropping it closes every
    // browser's link.
    let server = web::server(addr, &args.web, rig, rig_path, &harvest, serving)?;
    writeln!(out, "{}", server.announcement())?;
    out.flush()?;
    let stop = crate::stop::install()?;
    if args.no_window {
        while !stop.requested() {
            std::thread::sleep(STOP_POLL);
        }
        drop(server);
        return Ok(stop.exit("stopped serving the session", out)?);
    }
    console::review_served(rig.clone(), replay, server)?;
    Ok(stop.exit("the review window closed", out)?)
}
