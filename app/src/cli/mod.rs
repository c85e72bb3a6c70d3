//! The command line: argument parsing, dispatch and exit codes.
//!
//! Exit codes scripts can rely on: [`exit::OK`] (0) success; [`exit::FAILURE`] (1) an error such
//! as an unreadable or invalid file; [`exit::USAGE`] (2) bad arguments; [`exit::NEGATIVE`] (3)
//! the command ran but the answer is no (target unreachable, configuration in collision).

use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use vader_core::robot::Rig;
use vader_drivers::onnx::LibrarySearch;

mod campaign;
mod campaign_record;
mod console;
mod devices;
mod export;
mod gello;
mod ladder;
mod perception;
mod plot;
mod review;
mod robot;
mod sim;
mod web;

/// Exit codes of the `vader` binary.
pub mod exit {
    /// The command did what was asked (and a yes/no answer was yes).
    pub const OK: i32 = 0;
    /// An error: unreadable or invalid input, failed I/O.
    pub const FAILURE: i32 = 1;
    /// Bad command-line arguments.
    pub const USAGE: i32 = 2;
    /// The command ran and the answer is negative (unreachable, in collision).
    pub const NEGATIVE: i32 = 3;
}

/// VADER: dual-arm bell pepper harvesting, operator console and tools.
#[derive(Debug, Parser)]
#[command(name = "vader", version, about, long_about = None)]
struct Cli {
    /// Rig description (default: $VADER_RIG, else assets/rig.toml of the working folder or of
    /// the nearest folder above `vader` that has one: its checkout).
    #[arg(long, global = true, value_name = "FILE")]
    rig: Option<PathBuf>,
    /// The ONNX Runtime library file (default: $ORT_DYLIB_PATH, else the copy ./setup puts in
    /// .deps/python/onnxruntime/capi of the working folder or of a folder above `vader`).
    #[arg(long, global = true, value_name = "FILE")]
    onnx_runtime: Option<PathBuf>,
    /// Without a subcommand: the operator console on the built-in simulator.
    #[command(flatten)]
    console: console::ConsoleArgs,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the rig and run a kinematics and collision demo.
    Demo,
    /// Print the rig: arms, tools, mounts, homes, obstacles and the harvest workspace.
    Rig,
    /// Forward kinematics: tool centre point and camera pose of one arm.
    Fk {
        /// Arm name (gripper, cutter).
        arm: String,
        /// Seven joint angles in degrees, comma separated.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
        joints_deg: Vec<f64>,
    },
    /// Inverse kinematics for a tool centre point target in the platform frame.
    Ik {
        /// Arm name (gripper, cutter).
        arm: String,
        /// Target position x,y,z in metres.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
        xyz: Vec<f64>,
        /// Tool orientation roll,pitch,yaw in degrees (default 0,90,0: tool axis into the row).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
        rpy_deg: Option<Vec<f64>>,
        /// Ignore orientation: solve for position only.
        #[arg(long, conflicts_with = "rpy_deg")]
        position_only: bool,
    },
    /// Collision check of both arms (home unless given) with contacts and minimum clearance.
    Check {
        /// Configuration of one arm as NAME=J1,...,J7 in degrees; repeat per arm.
        #[arg(long = "arm", value_name = "NAME=DEG,...", allow_hyphen_values = true)]
        arms: Vec<String>,
    },
    /// Fit a superellipsoid to a point cloud (PLY, ASCII or binary); prints JSON (centre, axes,
    /// exponents, rotation as an x, y, z, w quaternion, quality and time).
    Fit {
        /// The cloud.
        cloud: PathBuf,
        /// Rough fruit axis x,y,z to start from (default 0,0,1: upright).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
        axis_hint: Option<Vec<f64>>,
        /// The fit's data term.
        #[arg(long, value_enum, default_value_t = perception::CostArg::Radial)]
        cost: perception::CostArg,
    },
    /// Segment an image with the YOLO model (and estimate pepper poses, with a depth PNG in mm);
    /// prints detections as JSON and writes an overlay PNG.
    Detect {
        /// Colour image (PNG or JPEG).
        image: PathBuf,
        /// Aligned depth, 16-bit PNG in millimetres (as `vader sim frame` writes).
        #[arg(long, value_name = "DEPTH.png")]
        depth: Option<PathBuf>,
        /// Segmentation model (default: assets/models/pepper_seg.onnx).
        #[arg(long, value_name = "M.onnx")]
        model: Option<PathBuf>,
        /// A peduncle model to run on a crop around each fruit (the paper's two-model set-up);
        /// then --model only needs the pepper class.
        #[arg(long, value_name = "M.onnx")]
        peduncle_model: Option<PathBuf>,
        /// Where to write the overlay (default: IMAGE.overlay.png).
        #[arg(long, value_name = "FILE")]
        overlay: Option<PathBuf>,
    },
    /// The planning report: both arms from home to pre-grasp for seeded random peppers (with
    /// the wall and each pepper's stem); prints a Markdown table.
    PlanReport {
        /// Random peppers.
        #[arg(long, default_value_t = 100)]
        peppers: usize,
        /// Seed of the peppers and the planner.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Put a ball in each arm's straight-line way, so the tree search is measured.
        #[arg(long)]
        obstructed: bool,
        /// Weight of the tool distance in the planner's cost (the paper: 1).
        #[arg(long, default_value_t = 1.0)]
        lambda: f64,
    },
    /// Which driver runs each device, and whether each answers (a bounded wait per device).
    Devices {
        /// The devices file (default: none, every device simulated).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// How long to wait for each device, ms.
        #[arg(long, default_value_t = 1000)]
        timeout_ms: u64,
    },
    /// Serve a simulated device: `xarm` answers the xArm private TCP protocol as a controller
    /// does (commands on --listen, real-time reports on --report), moving one of the rig's arms;
    /// `dynamixel` serves a bus of XL330 servos (--ids) on a pseudo-terminal and prints its
    /// path. For clients and SDK scripts without the hardware.
    Simulate {
        /// The device: `xarm`, `dynamixel`, or `rig` (a whole robot: both arms' controllers,
        /// both tools' buses and both palm cameras, on one simulated world, and the devices
        /// file that points VADER at them).
        device: String,
        /// The servo ids of a simulated Dynamixel bus (`1-8`, `1,2,5`).
        #[arg(long, default_value = "1-8")]
        ids: String,
        /// Command address.
        #[arg(long, default_value = "127.0.0.1:502")]
        listen: std::net::SocketAddr,
        /// Report address.
        #[arg(long, default_value = "127.0.0.1:30003")]
        report: std::net::SocketAddr,
        /// Which of the rig's arms it moves.
        #[arg(long, default_value = "gripper")]
        arm: String,
        /// Stop after this many seconds (default: run until killed).
        #[arg(long)]
        seconds: Option<f64>,
        /// The rig's plant row: its seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The rig's plant row: its peppers.
        #[arg(long, default_value_t = 3)]
        peppers: usize,
        /// Where the rig writes the devices file that points at its devices (its devices
        /// listen on `--listen`'s address, on free ports).
        #[arg(long, value_name = "FILE", default_value = "hil-devices.toml")]
        devices_out: PathBuf,
    },
    /// Review a recorded session (`sessions/*.mcap`) in the console: scrub, play at a speed,
    /// jump between events; every panel shows the session at the cursor.
    Review(review::ReviewArgs),
    /// Export a recorded session: its frames and masks as a segmentation dataset (--dataset),
    /// its harvest cycles as a CSV of metrics (--metrics).
    Export {
        /// The session file.
        session: PathBuf,
        /// Write an ultralytics dataset here (images, labels from the recorded masks,
        /// data.yaml).
        #[arg(long, value_name = "DIR")]
        dataset: Option<PathBuf>,
        /// Write one line per cycle here.
        #[arg(long, value_name = "FILE.csv")]
        metrics: Option<PathBuf>,
    },
    /// A GELLO station: reads the leader arms and streams them to the console (or, with
    /// --calibrate, finds the leaders' joint offsets).
    Gello(Box<gello::GelloArgs>),
    /// Simulation campaigns of the whole harvest loop (`--trials N`, `--replay SEED`) and the
    /// simulator's tools: dataset export, scenes, camera frames.
    #[command(args_conflicts_with_subcommands = true)]
    Sim {
        #[command(subcommand)]
        command: Option<sim::SimCommand>,
        #[command(flatten)]
        campaign: campaign::CampaignArgs,
    },
}

/// Parses `args`; the console's options are refused with a subcommand (they would be ignored).
fn parse(args: impl IntoIterator<Item = impl Into<OsString> + Clone>) -> clap::error::Result<Cli> {
    use clap::{Args, CommandFactory, FromArgMatches};
    let mut command = Cli::command();
    let matches = command.try_get_matches_from_mut(args)?;
    if let Some((name, _)) = matches.subcommand() {
        let console = console::ConsoleArgs::augment_args(clap::Command::new("console"));
        let given: Vec<String> = console
            .get_arguments()
            .filter(|a| {
                matches.value_source(a.get_id().as_str())
                    == Some(clap::parser::ValueSource::CommandLine)
            })
            .map(|a| format!("--{}", a.get_long().unwrap_or(a.get_id().as_str())))
            .collect();
        if !given.is_empty() {
            return Err(command.error(
                clap::error::ErrorKind::ArgumentConflict,
                format!(
                    "{} belong to the console (`vader` without a subcommand), not to `{name}`",
                    given.join(", ")
                ),
            ));
        }
    }
    Cli::from_arg_matches(&matches)
}

/// Runs the CLI on `args` (program name first), writing results to `out` and errors to `err`;
/// returns the process exit code.
pub fn run(
    args: impl IntoIterator<Item = impl Into<OsString> + Clone>,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> i32 {
    let cli = match parse(args) {
        Ok(cli) => cli,
        Err(e) => {
            let code = e.exit_code();
            let text = e.render().to_string();
            let _ = if code == 0 {
                write!(out, "{text}")
            } else {
                write!(err, "{text}")
            };
            return if code == 0 { exit::OK } else { exit::USAGE };
        }
    };
    match execute(cli, out) {
        Ok(code) => code,
        Err(e) => {
            let _ = writeln!(err, "error: {}", one_line(&e));
            exit::FAILURE
        }
    }
}

/// `e` and its causes on one line, `what failed: why: why deeper`, leaving out a cause whose
/// words the line already holds (the library errors name their source in their own message, as
/// a reader of one of them alone needs).
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

fn execute(cli: Cli, out: &mut dyn Write) -> Result<i32> {
    if let Some(library) = cli.onnx_runtime {
        vader_drivers::onnx::configure(LibrarySearch::file("--onnx-runtime", library));
    }
    let rig_path = rig_path(cli.rig);
    let rig = Rig::load(&rig_path).with_context(|| "cannot load the rig".to_string())?;
    tracing::info!(path = %rig_path.display(), arms = rig.arms.len(), "rig loaded");
    let Some(command) = cli.command else {
        return console::execute(&rig, &rig_path, &cli.console, out);
    };
    match command {
        Command::Demo => {
            robot::print_rig(&rig, &rig_path, out)?;
            robot::kinematics_demo(&rig, out)?;
            robot::planning_demo(&rig, out)?;
            Ok(exit::OK)
        }
        Command::Rig => {
            robot::print_rig(&rig, &rig_path, out)?;
            Ok(exit::OK)
        }
        Command::Fk { arm, joints_deg } => robot::fk(&rig, &arm, &joints_deg, out),
        Command::Ik {
            arm,
            xyz,
            rpy_deg,
            position_only,
        } => robot::ik(&rig, &arm, &xyz, rpy_deg.as_deref(), position_only, out),
        Command::Check { arms } => robot::check(&rig, &arms, out),
        Command::Sim { command, campaign } => match command {
            Some(command) => sim::execute(&rig, command, out),
            None => {
                let model = campaign
                    .model
                    .clone()
                    .unwrap_or_else(perception::default_model);
                campaign::execute(&rig, campaign, model, out)
            }
        },
        Command::Devices { config, timeout_ms } => {
            devices::execute(&rig, config.as_deref(), timeout_ms, out)
        }
        Command::Simulate {
            device,
            ids,
            listen,
            report,
            arm,
            seconds,
            seed,
            peppers,
            devices_out,
        } => match device.as_str() {
            "dynamixel" => gello::simulate_bus(&ids, seconds, out),
            "rig" => {
                let row = sim::RigRow { seed, peppers };
                sim::simulate_rig(&rig, row, listen.ip(), &devices_out, seconds, out)
            }
            _ => sim::simulate_device(&rig, &device, listen, report, &arm, seconds, out),
        },
        Command::Gello(args) => gello::execute(&rig, &args, out),
        Command::Export {
            session,
            dataset,
            metrics,
        } => export::execute(&session, dataset.as_deref(), metrics.as_deref(), out),
        Command::Review(args) => review::execute(&rig, &rig_path, &args, out),
        Command::PlanReport {
            peppers,
            seed,
            obstructed,
            lambda,
        } => robot::plan_report(&rig, peppers, seed, obstructed, lambda, out),
        Command::Detect {
            image,
            depth,
            model,
            peduncle_model,
            overlay,
        } => perception::detect(
            &rig,
            &image,
            depth.as_deref(),
            &model.unwrap_or_else(perception::default_model),
            peduncle_model.as_deref(),
            overlay.as_deref(),
            out,
        ),
        Command::Fit {
            cloud,
            axis_hint,
            cost,
        } => perception::fit_cloud(&cloud, axis_hint.as_deref(), cost, out),
    }
}

/// The rig file: the flag, else `$VADER_RIG`, else the shipped `assets/rig.toml`.
fn rig_path(flag: Option<PathBuf>) -> PathBuf {
    if let Some(p) = flag {
        return p;
    }
    if let Some(p) = std::env::var_os("VADER_RIG") {
        return PathBuf::from(p);
    }
    shipped("assets/rig.toml")
}

/// A shipped file (`assets/...`): under the working folder, else under the nearest folder above
/// this executable that has it (the checkout, from `target/<profile>/vader`), else the relative
/// path as given, for the error to name. Nothing is compiled in from the checkout the build ran
/// in.
fn shipped(relative: &str) -> PathBuf {
    let local = PathBuf::from(relative);
    if local.is_file() {
        return local;
    }
    std::env::current_exe()
        .ok()
        .and_then(|exe| {
            exe.ancestors()
                .skip(1)
                .map(|dir| dir.join(relative))
                .find(|p| p.is_file())
        })
        .unwrap_or(local)
}
