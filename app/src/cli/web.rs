//! The web console's options and server, for the live console (`vader --web-listen ADDR`) and
//! for review (`vader review FILE --web-listen ADDR`).

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;
use vader_core::harvest::HarvestOptions;
use vader_core::robot::Rig;

use crate::console::app::settings_of;
use crate::console::teleop;
use crate::web::{ClientFiles, Serving, Tokens, WebConfig, WebServer};
use vader_ui::remote::{Rights, Served, Welcome};

/// Where and to whom the console is served on the web.
#[derive(Debug, Clone, Args)]
pub struct WebArgs {
    /// Serve the console to browsers on this address (HOST:PORT, or a port on loopback): the
    /// same panels, and in a live session the operator's controls for the browser holding
    /// control.
    #[arg(long, value_name = "ADDR", value_parser = crate::live::listen_addr)]
    pub web_listen: Option<std::net::SocketAddr>,
    /// The token that lets a browser view (default: $VADER_WEB_VIEW_TOKEN, else a random one,
    /// printed with the address).
    #[arg(long, value_name = "TOKEN")]
    pub web_view_token: Option<String>,
    /// The token that lets a browser take control and command (default:
    /// $VADER_WEB_COMMAND_TOKEN, else a random one, printed with the address).
    #[arg(long, value_name = "TOKEN")]
    pub web_command_token: Option<String>,
}

/// The web console's server on `addr` serving `serving`, drawn on `rig` (read from
/// `rig_path`) with `harvest`'s settings.
pub fn server(
    addr: std::net::SocketAddr,
    args: &WebArgs,
    rig: &Rig,
    rig_path: &Path,
    harvest: &HarvestOptions,
    serving: Serving,
) -> Result<Arc<WebServer>> {
    let token = |given: &Option<String>, var: &str| {
        given
            .clone()
            .or_else(|| std::env::var(var).ok())
            .unwrap_or_else(teleop::random_token)
    };
    let tokens = Tokens {
        view: token(&args.web_view_token, "VADER_WEB_VIEW_TOKEN"),
        command: token(&args.web_command_token, "VADER_WEB_COMMAND_TOKEN"),
    };
    let read = |path: &Path| {
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
    };
    let urdf_path = rig_path
        .parent()
        .unwrap_or(Path::new("."))
        .join(&rig.config.robot.urdf);
    let index = super::shipped(".deps/web/index.html");
    let files = ClientFiles::load(index.parent().unwrap_or(Path::new(".")))?;
    let welcome = Welcome {
        you: String::new(),
        rights: Rights::View,
        // The hub says which, from what it serves.
        served: Served::Live,
        rig_toml: read(rig_path)?,
        urdf: read(&urdf_path)?,
        settings: settings_of(harvest),
        same_pepper: harvest.same_pepper,
    };
    Ok(WebServer::start(WebConfig {
        listen: addr,
        tokens,
        files,
        welcome,
        serving,
    })?)
}
