//! `vader` without a subcommand: the operator console on the built-in simulator.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use vader_core::harvest::{Gates, HarvestOptions};
use vader_core::robot::Rig;
use vader_drivers::device_config::DevicesConfig;
use vader_drivers::sim::campaign::{PerceptionMode, paper_scene};
use vader_drivers::sim::{Scene, SimConfig};

use super::campaign::{PerceptionArg, RuleArg, perception_mode};
use super::perception;
use super::web;
use crate::console::app::settings_of;
use crate::console::session::SessionError;
use crate::console::teleop::{self, TeleopConfig};
use crate::console::{self, SessionConfig};
use crate::web::Serving;
use vader_ui::model::ConsoleModel;

/// Where the harvester waits for the operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GatesArg {
    /// Nowhere: autonomous.
    None,
    /// Before each target.
    Targets,
    /// Before each planned motion.
    Plans,
}

/// The console's options.
#[derive(Debug, Args)]
pub struct ConsoleArgs {
    /// Seed of the simulated plant row.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Peppers in the row.
    #[arg(long, default_value_t = 3)]
    pub peppers: usize,
    /// Where the pepper estimates come from (full: segmentation and pose estimation on the
    /// simulated palm cameras).
    #[arg(long, value_enum, default_value_t = PerceptionArg::Full)]
    pub perception: PerceptionArg,
    /// Where to wait for the operator's approval.
    #[arg(long, value_enum, default_value_t = GatesArg::None)]
    pub gates: GatesArg,
    /// Which reachable pepper goes first.
    #[arg(long, value_enum, default_value_t = RuleArg::Centre)]
    pub rule: RuleArg,
    /// Simulated seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Live camera frames per second and camera (0: only perception's frames).
    #[arg(long, default_value_t = 2.0)]
    pub feed_hz: f64,
    /// Start harvesting at once instead of waiting for Start.
    #[arg(long)]
    pub start: bool,
    /// Segmentation model (default: assets/models/pepper_seg.onnx).
    #[arg(long, value_name = "M.onnx")]
    pub model: Option<PathBuf>,
    /// Where GELLO stations connect (`vader gello --connect ws://ADDR`); loopback unless set.
    #[arg(long, value_name = "ADDR", default_value_t = std::net::SocketAddr::from(([127, 0, 0, 1], teleop::DEFAULT_PORT)))]
    pub gello_listen: std::net::SocketAddr,
    /// Serve the session live to Foxglove on this address (HOST:PORT, or a port on loopback):
    /// every channel its recording holds, as it is written; viewers only watch.
    #[arg(long, value_name = "ADDR", value_parser = crate::live::listen_addr)]
    pub foxglove_listen: Option<std::net::SocketAddr>,
    /// The web console.
    #[command(flatten)]
    pub web: super::web::WebArgs,
    /// Open no window: run the session for the web console only (needs --web-listen), until
    /// stopped (Ctrl-C), on a robot computer with no display.
    #[arg(long, requires = "web_listen")]
    pub no_window: bool,
    /// The token stations must present (default: $VADER_GELLO_TOKEN, else a random one,
    /// shown under Devices).
    #[arg(long, value_name = "TOKEN")]
    pub gello_token: Option<String>,
    /// Run a simulated GELLO station in the console: its scripted operator keeps the leaders
    /// with the arms and waves them once the arms are taken over.
    #[arg(long, conflicts_with = "no_gello")]
    pub gello_sim: bool,
    /// No GELLO link (jog is the only teleop).
    #[arg(long)]
    pub no_gello: bool,
    /// The folder each session is recorded into (an MCAP file per session).
    #[arg(long, value_name = "DIR", default_value = "sessions")]
    pub sessions: PathBuf,
    /// Do not record the session.
    #[arg(long)]
    pub no_record: bool,
    /// The devices file naming each device's driver (e.g. assets/config/real.toml; default: all
    /// simulated). Devices that do not answer are reported under Devices.
    #[arg(long, value_name = "FILE")]
    pub devices: Option<PathBuf>,
}

/// The session `args` describe on `rig`.
pub fn session_config(rig: &Rig, args: &ConsoleArgs) -> Result<SessionConfig> {
    if args.peppers == 0 {
        bail!("--peppers must be at least 1");
    }
    if !(args.rate > 0.0 && args.rate <= 100.0) {
        bail!("--rate must be above 0 and at most 100");
    }
    if !(0.0..=30.0).contains(&args.feed_hz) {
        bail!("--feed-hz must be 0 to 30");
    }
    let model = args.model.clone().unwrap_or_else(perception::default_model);
    let perception = perception_mode(args.perception, model, None, false)?;
    let teleop = (!args.no_gello)
        .then(|| -> Result<TeleopConfig> {
            let token = match &args.gello_token {
                Some(t) => t.clone(),
                None => {
                    std::env::var("VADER_GELLO_TOKEN").unwrap_or_else(|_| teleop::random_token())
                }
            };
            if token.len() < 8 {
                bail!("--gello-token must be at least 8 characters");
            }
            Ok(TeleopConfig {
                listen: args.gello_listen,
                token,
                simulated_station: args.gello_sim,
            })
        })
        .transpose()?;
    let devices = args
        .devices
        .as_deref()
        .map(|path| DevicesConfig::load(path, rig))
        .transpose()?;
    // An all-real rig runs no simulator: nothing may ask it for the simulator's truth or pace.
    if let Some(devices) = &devices
        && devices.all_real(rig).is_ok()
    {
        if matches!(perception, PerceptionMode::Noise(_)) {
            bail!("{}", SessionError::NoTruth);
        }
        if args.rate != 1.0 {
            bail!("--rate paces the simulator, and an all-real rig has none: it runs in real time");
        }
    }
    let scene = Scene::generate(&paper_scene(args.peppers), args.seed)?;
    Ok(SessionConfig {
        rig: rig.clone(),
        scene,
        sim: SimConfig::default(),
        harvest: HarvestOptions {
            gates: match args.gates {
                GatesArg::None => Gates::None,
                GatesArg::Targets => Gates::Targets,
                GatesArg::Plans => Gates::Plans,
            },
            rule: args.rule.rule(),
            ..HarvestOptions::default()
        },
        perception,
        rate: args.rate,
        sample_hz: 20.0,
        feed_hz: args.feed_hz,
        start: args.start,
        teleop,
        record: (!args.no_record).then(|| args.sessions.clone()),
        live: None,
        devices,
    })
}

/// Opens the console; returns when its window is closed, with the exit status: `128 + signal`
/// (and a line saying so) when a signal closed it.
pub fn execute(
    rig: &Rig,
    rig_path: &Path,
    args: &ConsoleArgs,
    out: &mut dyn std::io::Write,
) -> Result<i32> {
    let mut config = session_config(rig, args)?;
    // Held until the window closes: dropping it closes every browser's link.
    let web = match args.web.web_listen {
        Some(addr) => {
            let model = ConsoleModel::new(
                Arc::new(rig.clone()),
                settings_of(&config.harvest),
                config.harvest.same_pepper,
            );
            let serving = Serving::Live(Box::new(model));
            let server = web::server(addr, &args.web, rig, rig_path, &config.harvest, serving)?;
            writeln!(out, "{}", server.announcement())?;
            out.flush()?;
            Some(server)
        }
        None => None,
    };
    // Held until the window closes: dropping it stops the server.
    let live = match args.foxglove_listen {
        Some(addr) => {
            let server = crate::live::LiveServer::start(addr, rig)?;
            writeln!(out, "{}", server.announcement())?;
            config.live = Some(server.mirror());
            Some(server)
        }
        None => None,
    };
    let closed = match web {
        Some(web) if args.no_window => {
            console::serve(config, web)?;
            "the console stopped serving"
        }
        web => {
            console::run(config, web)?;
            "the window closed"
        }
    };
    drop(live);
    let stop = crate::stop::install()?;
    Ok(stop.exit(
        &format!("{closed}, the arms stopped and the session's recording is closed"),
        out,
    )?)
}
