//! The pipeline behind the console: the simulated world and the rig's devices (simulated, or the
//! real drivers a devices file names, in `drivers::rigging`), the harvester on its own thread, a
//! sampler that reports the devices at a fixed rate, a live camera preview, and the jog worker
//! that drives the arms while the operator holds them. Everything reaches the console as
//! [`Update`]s through one sink; the console reaches the pipeline only through [`Session`]'s
//! methods, none of which waits on the pipeline.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use vader_core::collision::CollisionWorld;
use vader_core::hal::{Arm, ArmMotion, HalError, Platform, RgbdCamera, Tool, ToolKind, ToolState};
use vader_core::harvest::{
    CameraPerceiver, Command, Event, HarvestOptions, Harvester, Perceiver, Phase, View,
};
use vader_core::perception::Segmentation;
use vader_core::perception::pose::PoseOptions;
use vader_core::record::channels::LOG;
use vader_core::robot::{IkOptions, IkTarget, Rig};
use vader_drivers::device_config::DevicesConfig;
use vader_drivers::pace::Pacer;
use vader_drivers::rigging::{Rigging, SharedArm, SharedTool};
use vader_drivers::sim::campaign::{NoisyPerceiver, PerceptionMode, load_segmentation};
use vader_drivers::sim::{
    CameraRig, Pacing, Scene, SharedWorld, SimCameraDevice, SimConfig, SimPlatformDevice, SimWorld,
};
use vader_record::{Mirror, Recorder};

use super::flow::{
    ArmStatus, DeviceLine, Level, LiveSample, LogEntry, RunStatus, Sink, Source, Update,
};
use super::recording::{log_line, recording_sink, session_file};
use super::teleop::{Teleop, TeleopConfig};
use super::watchdog::{Watchdog, watching};

/// What a console session runs.
#[derive(Clone)]
pub struct SessionConfig {
    /// The rig the session runs.
    pub rig: Rig,
    /// The plant row.
    pub scene: Scene,
    /// The simulator's settings.
    pub sim: SimConfig,
    /// The harvester's settings.
    pub harvest: HarvestOptions,
    /// Where the estimates come from.
    pub perception: PerceptionMode,
    /// Simulated seconds per wall second (1: real time).
    pub rate: f64,
    /// Device samples per wall second.
    pub sample_hz: f64,
    /// Live camera frames per wall second and camera, segmented as perception would (0: only
    /// the frames perception takes are shown).
    pub feed_hz: f64,
    /// Start harvesting as soon as the console is up, without waiting for Start.
    pub start: bool,
    /// The GELLO link, if stations may connect.
    pub teleop: Option<TeleopConfig>,
    /// The folder sessions are recorded into (`None`: not recorded).
    pub record: Option<PathBuf>,
    /// Where else every recorded message goes, as it is written: the live Foxglove server
    /// (`--foxglove-listen`); it is served even when nothing is recorded into a file.
    pub live: Option<Mirror>,
    /// Which driver runs each device (`None`: all simulated).
    pub devices: Option<DevicesConfig>,
}

/// The longest a real device may take to answer when the session opens it.
const DEVICE_TIMEOUT: Duration = Duration::from_secs(2);

/// One jog step of an arm held by the operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Jog {
    /// Turn one joint (0-based) by this much, rad.
    Joint {
        /// The arm, in the rig's order.
        arm: usize,
        /// The joint.
        joint: usize,
        /// By how much, rad.
        delta: f64,
    },
    /// Move the tool centre point by this much, platform frame, m, keeping its orientation.
    Cartesian {
        /// The arm, in the rig's order.
        arm: usize,
        /// By how much, m.
        delta: Vector3<f64>,
    },
    /// Open or close the arm's tool to this opening, percent.
    Tool {
        /// The arm, in the rig's order.
        arm: usize,
        /// The opening, percent.
        open_percent: f64,
    },
}

/// What `start` needs, built with the session.
struct Pending {
    commands: Receiver<Command>,
    perceiver: Box<dyn Perceiver>,
}

/// A running console session: the built-in simulator, with the real drivers the devices file
/// names.
pub struct Session {
    world: SharedWorld,
    rigging: Arc<Rigging>,
    rig: Arc<Rig>,
    commands: Sender<Command>,
    jogs: Sender<Jog>,
    pending: Mutex<Option<Pending>>,
    harvest: HarvestOptions,
    sink: Sink,
    /// The harvester's phase, as its events tell (the jog worker's gate).
    phase: Arc<AtomicU8>,
    /// GELLO teleoperation, when its link is up.
    teleop: Option<Arc<Teleop>>,
    /// The session's recording, if it is recorded.
    recorder: Option<Arc<Recorder>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    /// Latches the e-stop when one of the session's threads dies.
    watchdog: Arc<Watchdog>,
}

fn phase_index(phase: Phase) -> u8 {
    Phase::ALL.iter().position(|p| *p == phase).unwrap_or(0) as u8
}

fn log(sink: &Sink, at: f64, level: Level, source: Source, text: String) {
    sink(Update::Log(LogEntry {
        at,
        level,
        source,
        text,
    }));
}

impl Session {
    /// Builds the world, the renderer and the perception, and starts sampling the devices and
    /// the live preview; the harvester waits for [`Session::start`].
    pub fn new(config: SessionConfig, sink: Sink) -> Result<Session, String> {
        let watchdog = Arc::new(Watchdog::default());
        let sink = watching(sink, watchdog.clone());
        let file = (config.record.as_ref()).map(|folder| session_file(folder, config.scene.seed));
        let recorder = match (&file, &config.live) {
            (None, None) => None,
            (file, live) => Some(Arc::new(
                Recorder::start(file.as_deref(), false, live.clone()).map_err(|e| e.to_string())?,
            )),
        };
        let sink = match &recorder {
            Some(recorder) => recording_sink(sink, recorder.clone(), Arc::new(config.rig.clone())),
            None => sink,
        };
        let scene = Arc::new(config.scene.clone());
        let world = SimWorld::new(config.rig.clone(), config.scene, config.sim)
            .map_err(|e| format!("the simulator: {e}"))?;
        let world: SharedWorld = Arc::new(Mutex::new(world));
        let rigging = Arc::new(Rigging::configured(
            config.devices.as_ref().unwrap_or(&DevicesConfig::default()),
            &world,
            Pacing::RealTime(config.rate),
            DEVICE_TIMEOUT,
        ));
        report_devices(&sink, &rigging);
        let arms = config.rig.arms.len();
        let rig = Arc::new(config.rig);
        let segmentation = match &config.perception {
            PerceptionMode::Noise(_) => None,
            PerceptionMode::Full {
                model,
                peduncle_model,
                ..
            } => Some(
                load_segmentation(model, peduncle_model.as_deref()).map_err(|e| e.to_string())?,
            ),
        };
        // Perception has its cameras to itself, so its frames (and their noise) depend only on
        // the world: a seed replays the same harvest whatever the preview does.
        let perceiver: Box<dyn Perceiver> = match (&config.perception, &segmentation) {
            (PerceptionMode::Full { .. }, Some(segmentation)) => Box::new(CameraPerceiver::new(
                camera_devices(&world, &rigging, &camera_rig(&world)?, arms),
                segmentation.clone(),
                PoseOptions::default(),
            )),
            (PerceptionMode::Noise(noise), _) => {
                Box::new(NoisyPerceiver::new(world.clone(), *noise, scene.seed))
            }
            (PerceptionMode::Full { .. }, None) => unreachable!("loaded above"),
        };
        let teleop = config.teleop.as_ref().and_then(|t| {
            let follower = rigging.follower_rig(&rig);
            Teleop::start(t, &world, follower, sink.clone(), recorder.is_some())
                .map(Arc::new)
                .map_err(|e| {
                    let text = format!("GELLO teleop is off: {e}; jog is the fallback");
                    log(&sink, 0.0, Level::Error, Source::Device, text);
                })
                .ok()
        });
        let (commands, receiver) = channel();
        let (jogs, jog_receiver) = channel();
        let stop = Arc::new(AtomicBool::new(false));
        let phase = Arc::new(AtomicU8::new(phase_index(Phase::Home)));
        sink(Update::Scene(scene));
        let devices = Devices {
            arms,
            rigging: rigging.clone(),
            world: world.clone(),
            teleop: teleop.as_ref().map(Arc::downgrade),
        };
        watchdog.arm(
            Arc::new(move || devices.stop()),
            commands.clone(),
            sink.clone(),
        );
        let mut threads = vec![spawn_sampler(
            Watched::of(&world, &rigging, &rig),
            sink.clone(),
            stop.clone(),
            config.sample_hz,
            watchdog.clone(),
        )?];
        if config.feed_hz > 0.0 {
            threads.push(spawn_feed(
                FeedSource {
                    cameras: camera_devices(&world, &rigging, &camera_rig(&world)?, arms),
                    segmentation,
                },
                sink.clone(),
                stop.clone(),
                config.feed_hz,
                watchdog.clone(),
            )?);
        }
        threads.push(spawn_jogger(
            Jogger {
                rig: rig.clone(),
                world: world.clone(),
                rigging: rigging.clone(),
                collision: CollisionWorld::new(&rig),
                phase: phase.clone(),
                teleop: teleop.clone(),
                sink: sink.clone(),
            },
            jog_receiver,
            watchdog.clone(),
        )?);
        sink(Update::Run(RunStatus::Ready));
        Ok(Session {
            world,
            rigging,
            rig,
            commands,
            jogs,
            pending: Mutex::new(Some(Pending {
                commands: receiver,
                perceiver,
            })),
            harvest: config.harvest,
            sink,
            phase,
            teleop,
            recorder,
            stop,
            threads,
            watchdog,
        })
    }

    /// Starts the harvest; `Err` when it already started, or one of the session's threads died.
    pub fn start(&self) -> Result<(), String> {
        if let Some(why) = self.watchdog.died() {
            return Err(format!("{why}; start the next row"));
        }
        let pending = self
            .pending
            .lock()
            .map_err(|_| "the session is broken".to_string())?
            .take()
            .ok_or("the harvest already started")?;
        let sink = self.sink.clone();
        let phase = self.phase.clone();
        // Weak: the harvester thread may outlive the session by a moment, the link must not.
        let teleop = self.teleop.as_ref().map(Arc::downgrade);
        let publish = Box::new(move |event: &Event| {
            if let Event::Transition { to, .. } = event {
                phase.store(phase_index(*to), Ordering::SeqCst);
                // The leaders drive the arms only while the operator holds them.
                if let Some(teleop) = teleop.as_ref().and_then(std::sync::Weak::upgrade) {
                    teleop.enable(*to == Phase::TakenOver);
                }
            }
            sink(Update::Harvest(event.clone()));
        });
        let harvester = Harvester::new(
            (*self.rig).clone(),
            self.rigging.harvest_devices(),
            pending.perceiver,
            self.harvest.clone(),
            pending.commands,
            publish,
        )
        .map_err(|e| e.to_string())?;
        let sink = self.sink.clone();
        let watchdog = self.watchdog.clone();
        std::thread::Builder::new()
            .name("harvester".into())
            .spawn(move || {
                watchdog.guard("harvester", || {
                    sink(Update::Run(RunStatus::Running));
                    let summary = harvester.run();
                    sink(Update::Run(RunStatus::Finished(summary.reason)));
                })
            })
            .map_err(|e| format!("cannot start the harvester thread: {e}"))?;
        Ok(())
    }

    /// Sends an operator command to the harvester (it says, in its event stream, whether it
    /// took it). Never blocks; a command sent before the start waits for it.
    pub fn command(&self, command: Command) {
        if let Some(why) = self.watchdog.died()
            && command != Command::EStop
        {
            let at = self.time();
            let text = format!("{command} refused: {why}; start the next row");
            log(&self.sink, at, Level::Warn, Source::Operator, text);
            return;
        }
        if self.commands.send(command).is_err() {
            let at = self.time();
            log(
                &self.sink,
                at,
                Level::Warn,
                Source::Operator,
                format!("{command}: the harvester is not running"),
            );
        }
        if command == Command::EStop {
            // On the devices themselves: the e-stop does not wait for the harvester to read
            // its command.
            Devices {
                arms: self.rig.arms.len(),
                rigging: self.rigging.clone(),
                world: self.world.clone(),
                teleop: self.teleop.as_ref().map(Arc::downgrade),
            }
            .stop();
        }
    }

    /// Records a line of the console's log with the session (when it is recorded).
    pub fn record_log(&self, entry: &LogEntry) {
        if let Some(recorder) = &self.recorder {
            recorder.record_foxglove(&LOG, entry.at, &log_line(entry));
        }
    }

    /// Queues a jog step (carried out only while the arms are taken over).
    pub fn jog(&self, jog: Jog) {
        let _ = self.jogs.send(jog);
    }

    fn time(&self) -> f64 {
        self.world.lock().map(|w| w.time()).unwrap_or_default()
    }
}

impl Drop for Session {
    /// Stops the sampler and the preview; the harvester sees its command channel close, stops
    /// the arms and ends its run.
    fn drop(&mut self) {
        self.watchdog.disarm();
        self.stop.store(true, Ordering::SeqCst);
        let (closed, _) = channel();
        self.jogs = closed;
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
        // The link's port is free again when the session is gone (the next row binds it).
        self.teleop = None;
        // The file is complete when the window closes, whoever still holds the recorder.
        if let Some(recorder) = self.recorder.take() {
            recorder.close();
        }
    }
}

fn camera_rig(world: &SharedWorld) -> Result<Arc<Mutex<CameraRig>>, String> {
    let w = world
        .lock()
        .map_err(|_| "the simulator is broken".to_string())?;
    let rig = CameraRig::new(&w).map_err(|e| format!("camera renderer: {e}"))?;
    Ok(Arc::new(Mutex::new(rig)))
}

/// Each arm's palm camera: the rigging's where the devices file names a real one, else the
/// simulator's, rendering through `cameras`.
fn camera_devices(
    world: &SharedWorld,
    rigging: &Rigging,
    cameras: &Arc<Mutex<CameraRig>>,
    arms: usize,
) -> Vec<Box<dyn RgbdCamera>> {
    (0..arms)
        .map(|arm| match rigging.camera(arm) {
            Some(real) => Box::new(real) as Box<dyn RgbdCamera>,
            None => Box::new(SimCameraDevice::new(world.clone(), cameras.clone(), arm)),
        })
        .collect()
}

/// What an e-stop stops: every arm and the platform, and the leaders' hold on the arms.
struct Devices {
    arms: usize,
    rigging: Arc<Rigging>,
    world: SharedWorld,
    /// Weak: the link must not outlive the session.
    teleop: Option<std::sync::Weak<Teleop>>,
}

impl Devices {
    fn stop(&self) {
        if let Some(teleop) = self.teleop.as_ref().and_then(std::sync::Weak::upgrade) {
            teleop.enable(false);
        }
        for arm in 0..self.arms {
            let _ = self.rigging.arm(arm).stop();
        }
        let _ = SimPlatformDevice::new(self.world.clone()).stop();
    }
}

/// Runs `tick` every `1 / hz` wall seconds until `stop`, under `watchdog`.
fn spawn_periodic(
    name: &str,
    stop: Arc<AtomicBool>,
    hz: f64,
    watchdog: Arc<Watchdog>,
    mut tick: impl FnMut() + Send + 'static,
) -> Result<JoinHandle<()>, String> {
    let period = Duration::from_secs_f64(1.0 / hz.max(0.1));
    let thread = name.to_string();
    std::thread::Builder::new()
        .name(name.into())
        .spawn(move || {
            watchdog.guard(&thread, || {
                let mut pacer = Pacer::new(period);
                while !stop.load(Ordering::SeqCst) {
                    tick();
                    pacer.wait();
                }
            })
        })
        .map_err(|e| format!("cannot start the {name} thread: {e}"))
}

/// While the platform drives, the plant row is sent again at most this often, wall s.
const SCENE_PERIOD: Duration = Duration::from_millis(500);

/// Tells the console what became of each device the session opened, and logs the real ones.
fn report_devices(sink: &Sink, rigging: &Rigging) {
    let lines: Vec<DeviceLine> = rigging
        .reports()
        .iter()
        .map(|r| DeviceLine {
            device: r.device.clone(),
            driver: r.driver.clone(),
            state: r.state.clone(),
        })
        .collect();
    for line in lines.iter().filter(|l| l.driver != "sim") {
        let (level, text) = match &line.state {
            Ok(state) => (
                Level::Info,
                format!("{}: {}: {state}", line.device, line.driver),
            ),
            Err(why) => (
                Level::Error,
                format!("{}: {}: {why}", line.device, line.driver),
            ),
        };
        log(sink, 0.0, level, Source::Device, text);
    }
    sink(Update::Devices(lines));
}

/// What the sampler watches: the world (clock, platform, peppers, plants) and a handle on every
/// arm and tool, whatever drives them.
struct Watched {
    world: SharedWorld,
    arms: Vec<SharedArm>,
    tools: [SharedTool; 2],
    /// The latest error of each arm and tool (logged when it changes).
    errors: Vec<Option<String>>,
    /// The latest report of each arm (before any: at home, not ready).
    last: Vec<ArmStatus>,
    /// The latest report of each tool (before any: open).
    last_tools: [ToolState; 2],
}

impl Watched {
    fn of(world: &SharedWorld, rigging: &Rigging, rig: &Rig) -> Watched {
        let n = rig.arms.len();
        let open = ToolState {
            stamp: 0.0,
            open_percent: 100.0,
            target_percent: 100.0,
            holding: false,
        };
        Watched {
            world: world.clone(),
            arms: (0..n).map(|i| rigging.arm(i)).collect(),
            tools: [ToolKind::Gripper, ToolKind::Cutter].map(|k| rigging.tool(k)),
            errors: vec![None; n + 2],
            last: rig
                .arms
                .iter()
                .map(|a| ArmStatus {
                    joints: a.home,
                    motion: ArmMotion::Stopped,
                    fault: None,
                })
                .collect(),
            last_tools: [open; 2],
        }
    }

    /// The devices now (read before the world is locked: a simulated device locks it too), and
    /// the errors that are new since the last sample.
    fn sample(&mut self) -> Option<(LiveSample, Vec<String>)> {
        let mut news = Vec::new();
        let mut note = |slot: &mut Option<String>, error: Option<String>| {
            if *slot != error {
                if let Some(e) = &error {
                    news.push(e.clone());
                }
                *slot = error;
            }
        };
        let mut arms = Vec::with_capacity(self.arms.len());
        for (i, arm) in self.arms.iter_mut().enumerate() {
            match arm.state() {
                Ok(s) => {
                    note(&mut self.errors[i], None);
                    self.last[i] = ArmStatus {
                        joints: s.positions,
                        motion: s.motion,
                        fault: s.fault.map(|f| f.to_string()),
                    };
                    arms.push(self.last[i].clone());
                }
                Err(e) => {
                    // Where it was last seen, with why it is not seen now.
                    note(&mut self.errors[i], Some(e.to_string()));
                    arms.push(ArmStatus {
                        fault: Some(e.to_string()),
                        ..self.last[i].clone()
                    });
                }
            }
        }
        let n = self.arms.len();
        for (j, tool) in self.tools.iter_mut().enumerate() {
            match tool.state() {
                Ok(t) => {
                    note(&mut self.errors[n + j], None);
                    self.last_tools[j] = t;
                }
                Err(e) => note(&mut self.errors[n + j], Some(e.to_string())),
            }
        }
        let w = self.world.lock().ok()?;
        let sample = LiveSample {
            time: w.time(),
            arms,
            tools: self.last_tools,
            platform: w.platform_state(),
            peppers: (0..w.scene().peppers.len())
                .map(|i| w.pepper_pose(i))
                .collect(),
        };
        Some((sample, news))
    }
}

/// Reports the devices at `hz`; the plant row again after the platform drove (at most every
/// [`SCENE_PERIOD`] while it drives, and where it stopped); a device's error once, when it
/// appears.
fn spawn_sampler(
    mut watched: Watched,
    sink: Sink,
    stop: Arc<AtomicBool>,
    hz: f64,
    watchdog: Arc<Watchdog>,
) -> Result<JoinHandle<()>, String> {
    let mut last: Option<LiveSample> = None;
    let mut scene_sent = (f64::NAN, Instant::now());
    spawn_periodic("sampler", stop, hz, watchdog, move || {
        let Some((sample, errors)) = watched.sample() else {
            return;
        };
        for error in errors {
            log(&sink, sample.time, Level::Error, Source::Device, error);
        }
        let Ok(w) = watched.world.lock() else { return };
        let position = sample.platform.position;
        let moved = last.is_some() && position != scene_sent.0;
        let due = !sample.platform.moving || scene_sent.1.elapsed() >= SCENE_PERIOD;
        let scene = (moved && due).then(|| Arc::new(w.scene().clone()));
        drop(w);
        if last.is_none() || scene.is_some() {
            scene_sent = (position, Instant::now());
        }
        // Only news is sent: a still rig costs the console nothing.
        let changed = last.as_ref().is_none_or(|l| !l.same_but_time(&sample));
        if let Some(scene) = scene {
            sink(Update::Scene(scene));
        }
        if changed {
            last = Some(sample.clone());
            sink(Update::Live(sample));
        }
    })
}

/// The live preview's cameras and segmenter.
struct FeedSource {
    cameras: Vec<Box<dyn RgbdCamera>>,
    segmentation: Option<Arc<Mutex<Segmentation>>>,
}

fn spawn_feed(
    mut source: FeedSource,
    sink: Sink,
    stop: Arc<AtomicBool>,
    hz: f64,
    watchdog: Arc<Watchdog>,
) -> Result<JoinHandle<()>, String> {
    let mut reported = false;
    spawn_periodic("camera preview", stop, hz, watchdog, move || {
        for camera in &mut source.cameras {
            match preview(camera.as_mut(), source.segmentation.as_ref()) {
                Ok(view) => sink(Update::Feed(Arc::new(view))),
                Err(e) if !reported => {
                    reported = true;
                    log(&sink, 0.0, Level::Error, Source::Device, e);
                }
                Err(_) => {}
            }
        }
    })
}

fn preview(
    camera: &mut dyn RgbdCamera,
    segmentation: Option<&Arc<Mutex<Segmentation>>>,
) -> Result<View, String> {
    let frame = camera
        .capture()
        .map_err(|e| format!("{}: {e}", camera.name()))?;
    let detections = match segmentation {
        Some(s) => {
            let mut s = s
                .lock()
                .map_err(|_| "the segmenter is broken".to_string())?;
            let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
            s.segment(&frame.colour, w, h)
                .map_err(|e| format!("segmentation: {e}"))?
        }
        None => Vec::new(),
    };
    Ok(View {
        camera: camera.name().to_string(),
        frame,
        detections,
    })
}

/// Carries out jog steps while the harvester's phase is teleop.
struct Jogger {
    rig: Arc<Rig>,
    world: SharedWorld,
    rigging: Arc<Rigging>,
    collision: CollisionWorld,
    phase: Arc<AtomicU8>,
    teleop: Option<Arc<Teleop>>,
    sink: Sink,
}

fn spawn_jogger(
    mut jogger: Jogger,
    jogs: Receiver<Jog>,
    watchdog: Arc<Watchdog>,
) -> Result<JoinHandle<()>, String> {
    std::thread::Builder::new()
        .name("jog".into())
        .spawn(move || {
            watchdog.guard("jog", || {
                while let Ok(jog) = jogs.recv() {
                    if let Err(why) = jogger.step(jog) {
                        let at = jogger.world.lock().map(|w| w.time()).unwrap_or_default();
                        log(
                            &jogger.sink,
                            at,
                            Level::Warn,
                            Source::Operator,
                            format!("jog refused: {why}"),
                        );
                    }
                }
            })
        })
        .map_err(|e| format!("cannot start the jog thread: {e}"))
}

impl Jogger {
    fn step(&mut self, jog: Jog) -> Result<(), String> {
        let phase = Phase::ALL[self.phase.load(Ordering::SeqCst) as usize];
        if phase != Phase::TakenOver {
            return Err(format!(
                "the arms belong to autonomy ({phase}); take over first"
            ));
        }
        if self.teleop.as_ref().is_some_and(|t| t.following()) {
            return Err("a GELLO leader is driving the arms; put it down or release".into());
        }
        let arm = match jog {
            Jog::Joint { arm, .. } | Jog::Cartesian { arm, .. } | Jog::Tool { arm, .. } => arm,
        };
        let rig_arm = self.rig.arms.get(arm).ok_or("no such arm")?;
        let mut all = Vec::with_capacity(self.rig.arms.len());
        for (a, other) in self.rig.arms.iter().enumerate() {
            // Every arm's place is needed: a step is checked for contact with the other arm.
            let state = self.rigging.arm(a).state().map_err(|e| {
                format!(
                    "the {} arm does not report where it is ({e}); no step is checked without it",
                    other.name
                )
            })?;
            all.push(state.positions);
        }
        let tool_kind = if rig_arm.model.tool() == "gripper" {
            ToolKind::Gripper
        } else {
            ToolKind::Cutter
        };
        let current = all[arm];
        let target = match jog {
            Jog::Tool { open_percent, .. } => {
                let mut tool = self.rigging.tool(tool_kind);
                return tool.command(open_percent).map_err(|e| e.to_string());
            }
            Jog::Joint { joint, delta, .. } => {
                if joint >= current.len() {
                    return Err(format!("the arm has no joint {}", joint + 1));
                }
                let mut q = current;
                q[joint] += delta;
                if !rig_arm.model.within_limits(&q) {
                    return Err(format!("joint {} would leave its limits", joint + 1));
                }
                q
            }
            Jog::Cartesian { delta, .. } => {
                let tcp = rig_arm.tcp_pose(&current);
                let goal = Isometry3::from_parts(
                    Translation3::from(tcp.translation.vector + delta),
                    UnitQuaternion::from(tcp.rotation),
                );
                let options = IkOptions {
                    max_attempts: 1,
                    ..IkOptions::default()
                };
                let solution = rig_arm
                    .solve_ik(&IkTarget::Pose(goal), &current, &options, |_| true)
                    .map_err(|e| format!("no joint solution for that step: {e}"))?;
                // A small step must stay a small motion: a jump to another branch is refused.
                if (solution.joints - current).amax() > 0.3 {
                    return Err("that step needs a large joint motion; jog the joints".into());
                }
                solution.joints
            }
        };
        all[arm] = target;
        if !self.collision.is_free(&all) {
            return Err("the step would bring the arm into contact".into());
        }
        self.rigging
            .arm(arm)
            .servo(&target)
            .map_err(|e: HalError| e.to_string())
    }
}
