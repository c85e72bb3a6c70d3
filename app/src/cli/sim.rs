//! `vader sim ...`: the simulator's command-line tools (dataset export, scenes, camera frames).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use vader_core::robot::Rig;
use vader_drivers::sim::dataset::{DatasetOptions, export};
use vader_drivers::sim::{CameraRig, Lighting, Scene, SceneConfig, SimConfig, SimWorld};

use super::exit;

/// Lighting names on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LightingArg {
    /// Even artificial light.
    Indoor,
    /// Direct sun.
    Sunny,
    /// Overcast or canopy shade.
    Shaded,
    /// Low warm sun, dark and noisy.
    Evening,
}

impl From<LightingArg> for Lighting {
    fn from(l: LightingArg) -> Self {
        match l {
            LightingArg::Indoor => Lighting::Indoor,
            LightingArg::Sunny => Lighting::Sunny,
            LightingArg::Shaded => Lighting::Shaded,
            LightingArg::Evening => Lighting::Evening,
        }
    }
}

/// `vader sim` subcommands.
#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Render a YOLO segmentation dataset (coarse, fine and full layouts, train/val, data.yaml).
    Dataset {
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Number of full frames to render.
        #[arg(long, value_name = "N")]
        images: usize,
        /// Seed of the whole dataset.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Generate a scene from a seed and save it (TOML), to replay or edit.
    Scene {
        /// Scene seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Number of peppers.
        #[arg(long, default_value_t = 3)]
        peppers: usize,
        /// Lighting condition.
        #[arg(long, value_enum, default_value_t = LightingArg::Indoor)]
        lighting: LightingArg,
        /// Leaves per plant.
        #[arg(long, default_value_t = SceneConfig::default().leaves_per_plant)]
        leaves: usize,
        /// Fraction of peppers with a leaf hung in front of them, 0..1.
        #[arg(long, default_value_t = SceneConfig::default().occlusion)]
        occlusion: f64,
        /// Output file.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// Render both palm cameras with the arms at home: colour PNG, depth PNG (u16 mm) and the
    /// class mask PNG per camera.
    Frame {
        /// Scene file (from `vader sim scene`); default: the scene of --seed.
        #[arg(long, value_name = "FILE")]
        scene: Option<PathBuf>,
        /// Scene seed when no file is given.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
}

/// Runs a `vader sim` subcommand.
pub fn execute(rig: &Rig, command: SimCommand, out: &mut dyn Write) -> Result<i32> {
    match command {
        SimCommand::Dataset {
            out: dir,
            images,
            seed,
        } => {
            let bar = ProgressBar::new(images as u64).with_style(
                ProgressStyle::with_template("{spinner} rendering [{bar:40}] {pos}/{len} frames, {elapsed} elapsed, ~{eta} left")
                    .expect("a valid template")
                    .progress_chars("=> "),
            );
            let options = DatasetOptions {
                out: dir.clone(),
                images,
                seed,
            };
            let summary = export(rig, &options, |done, _| bar.set_position(done as u64))
                .context("dataset export failed")?;
            bar.finish_and_clear();
            writeln!(
                out,
                "wrote {} frames (coarse, full) and {} fruit crops (fine) to {}: {} fruit, {} peduncle and {} stem polygons",
                summary.coarse_images,
                summary.fine_images,
                dir.display(),
                summary.fruit_labels,
                summary.peduncle_labels,
                summary.stem_labels
            )?;
            Ok(exit::OK)
        }
        SimCommand::Scene {
            seed,
            peppers,
            lighting,
            leaves,
            occlusion,
            out: path,
        } => {
            let config = SceneConfig {
                peppers,
                lighting: lighting.into(),
                leaves_per_plant: leaves,
                occlusion,
                ..SceneConfig::default()
            };
            let scene = Scene::generate(&config, seed)?;
            scene.save(&path)?;
            writeln!(
                out,
                "scene {seed}: {} peppers, {} leaves, {} stems -> {}",
                scene.peppers.len(),
                scene.leaves.len(),
                scene.stems.len(),
                path.display()
            )?;
            Ok(exit::OK)
        }
        SimCommand::Frame {
            scene,
            seed,
            out: dir,
        } => {
            let scene = match scene {
                Some(path) => Scene::load(&path)?,
                None => Scene::generate(&SceneConfig::default(), seed)?,
            };
            let world = SimWorld::new(rig.clone(), scene, SimConfig::default())?;
            let mut cameras = CameraRig::new(&world)?;
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            for arm in 0..rig.arms.len() {
                let frame = cameras.capture(&world, arm)?;
                let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
                let name = &rig.arms[arm].name;
                let save = |suffix: &str, bytes: &[u8], kind: image::ExtendedColorType| {
                    let path = dir.join(format!("{name}_{suffix}.png"));
                    image::save_buffer(&path, bytes, w, h, kind)
                        .with_context(|| format!("cannot write {}", path.display()))
                };
                save("colour", &frame.colour, image::ExtendedColorType::Rgb8)?;
                let depth: Vec<u8> = frame.depth.iter().flat_map(|d| d.to_be_bytes()).collect();
                save("depth", &depth, image::ExtendedColorType::L16)?;
                let truth = frame.truth.as_ref().expect("simulated frames carry truth");
                save("class", &truth.class, image::ExtendedColorType::L8)?;
                let valid = frame.depth.iter().filter(|d| **d != 0).count();
                writeln!(
                    out,
                    "{name} camera: {w}x{h}, {valid} px with depth -> {}",
                    dir.display()
                )?;
            }
            writeln!(out, "rendered on {}", cameras.adapter_name())?;
            Ok(exit::OK)
        }
    }
}

/// `vader simulate xarm`: serves a simulated xArm controller until a stop signal (or for
/// `seconds`).
pub fn simulate_device(
    rig: &Rig,
    device: &str,
    listen: std::net::SocketAddr,
    report: std::net::SocketAddr,
    arm: &str,
    seconds: Option<f64>,
    out: &mut dyn Write,
) -> anyhow::Result<i32> {
    use vader_drivers::xarm::controller::Controller;
    use vader_drivers::xarm::server::ControllerServer;
    if device != "xarm" {
        anyhow::bail!("unknown device `{device}` (`xarm`, `dynamixel` and `rig` are simulated)");
    }
    // Before the first line says it serves: a signal from then on stops it cleanly.
    let stop = crate::stop::install()?;
    let placed = rig
        .arm(arm)
        .with_context(|| format!("the rig has no arm `{arm}`"))?;
    let limits = placed.joint_limits(&rig.config.motion);
    let controller = Controller::new(placed.model.clone(), placed.home, limits);
    let server = ControllerServer::start(controller, listen, report)
        .with_context(|| format!("cannot listen on {listen} and {report}"))?;
    writeln!(
        out,
        "simulated xArm ({arm}) listening: commands on {}, real-time reports on {}",
        server.command_addr(),
        server.report_addr()
    )?;
    out.flush()?;
    let started = std::time::Instant::now();
    while seconds.is_none_or(|s| started.elapsed().as_secs_f64() < s) && !stop.requested() {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    drop(server);
    Ok(stop.exit("the simulated controller closed its connections", out)?)
}

/// The plant row a simulated rig stands at.
#[derive(Debug, Clone, Copy)]
pub struct RigRow {
    /// The row's seed.
    pub seed: u64,
    /// Its peppers.
    pub peppers: usize,
}

/// `vader simulate rig`: a whole simulated robot behind its devices' real protocols (see
/// `drivers::sim::hil`) on `host`, the devices file that points at them written to
/// `devices_out`; until a stop signal (or for `seconds`).
pub fn simulate_rig(
    rig: &Rig,
    row: RigRow,
    host: std::net::IpAddr,
    devices_out: &std::path::Path,
    seconds: Option<f64>,
    out: &mut dyn Write,
) -> anyhow::Result<i32> {
    use vader_drivers::sim::campaign::paper_scene;
    use vader_drivers::sim::hil::HilRig;
    use vader_drivers::sim::{Scene, SimConfig, SimWorld};
    if row.peppers == 0 {
        anyhow::bail!("--peppers must be at least 1");
    }
    let stop = crate::stop::install()?;
    let scene = Scene::generate(&paper_scene(row.peppers), row.seed)?;
    let world = SimWorld::new(rig.clone(), scene, SimConfig::default())?;
    let hil = HilRig::start(world, host)?;
    std::fs::write(devices_out, hil.devices_toml())
        .with_context(|| format!("cannot write {}", devices_out.display()))?;
    writeln!(
        out,
        "simulated rig (row seed {}, {} peppers) serving:",
        row.seed, row.peppers
    )?;
    for line in hil.describe() {
        writeln!(out, "  {line}")?;
    }
    writeln!(
        out,
        "devices file: {} (vader --devices {0}, vader devices --config {0})",
        devices_out.display()
    )?;
    out.flush()?;
    let started = std::time::Instant::now();
    while seconds.is_none_or(|s| started.elapsed().as_secs_f64() < s) && !stop.requested() {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    drop(hil);
    Ok(stop.exit("the simulated rig closed its devices' links", out)?)
}
