//! The pipeline behind the console: the rig's devices (simulated, or the real drivers a devices
//! file names, in `drivers::rigging`; a file naming a real driver for every device has no
//! simulator inside, so no simulated world, scene or truth), the harvester on its own thread, a
//! sampler that reports the devices at a fixed rate, a live camera preview, and the jog worker
//! that drives the arms while the operator holds them. Everything reaches the console as
//! [`Update`]s through one sink; the console reaches the pipeline only through [`Session`]'s
//! methods, none of which waits on the pipeline. One job a file: the session's life here, the
//! devices (`devices`), the sampler, the preview, the jog worker and their threads.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use thiserror::Error;
use vader_core::collision::CollisionWorld;
use vader_core::hal::Clock;
use vader_core::harvest::{
    CameraPerceiver, Command, Event, HarvestOptions, Harvester, Perceiver, Phase, SetupError,
};
use vader_core::perception::pose::PoseOptions;
use vader_core::record::channels::LOG;
use vader_core::robot::Rig;
use vader_drivers::device_config::DevicesConfig;
use vader_drivers::rigging::{Rigging, SimBacking};
use vader_drivers::sim::campaign::{NoisyPerceiver, PerceptionMode, TrialError, load_segmentation};
use vader_drivers::sim::render::RenderError;
use vader_drivers::sim::{Pacing, Scene, SimConfig, SimError, SimWorld};
use vader_record::{Mirror, Recorder, RecorderError};

use super::recording::{log_line, recording_sink, session_file};
use super::teleop::{Teleop, TeleopConfig};
use super::watchdog::{Watchdog, watching};
use devices::{Devices, camera_devices, report_devices};
use jog::{Jogger, spawn_jogger};
use preview::{FeedSource, spawn_feed};
use sampler::{Watched, spawn_sampler};
use vader_ui::action::Jog;
use vader_ui::flow::{Level, LogEntry, RunStatus, Sink, Source, Update, log};

mod devices;
mod jog;
mod preview;
mod sampler;
mod threads;

pub use jog::JogRefusal;
pub use preview::PreviewError;
pub use sampler::world_sample;

/// Why a session could not be built or its harvest started.
#[derive(Debug, Error)]
pub enum SessionError {
    /// The recording (or the live server's mirror) did not start.
    #[error(transparent)]
    Recording(#[from] RecorderError),
    /// The simulated world refused its rig, scene or settings.
    #[error("the simulator: {0}")]
    Simulator(#[source] SimError),
    /// A panic elsewhere left the simulated world unusable.
    #[error("the simulator is broken")]
    SimulatorBroken,
    /// The segmentation models did not load.
    #[error(transparent)]
    Perception(#[from] TrialError),
    /// The simulated palm cameras' renderer could not be made.
    #[error("camera renderer: {0}")]
    Renderer(#[source] RenderError),
    /// The system would not start one of the session's threads.
    #[error("cannot start the {name} thread: {source}")]
    Thread {
        /// The thread's name.
        name: String,
        /// The system's refusal.
        #[source]
        source: std::io::Error,
    },
    /// One of the session's threads died; this row is over.
    #[error("{0}; start the next row")]
    Died(String),
    /// A panic while starting left the session unusable.
    #[error("the session is broken")]
    Broken,
    /// Start was asked twice.
    #[error("the harvest already started")]
    AlreadyStarted,
    /// The harvester refused its devices or options.
    #[error(transparent)]
    Harvester(#[from] SetupError),
    /// Noise perception asked of an all-real rig, which has no simulated truth to add noise to.
    #[error(
        "noise perception reads the simulator's truth, and an all-real rig has none: \
         use full perception"
    )]
    NoTruth,
}

/// What a console session runs.
#[derive(Clone)]
pub struct SessionConfig {
    /// The rig the session runs.
    pub rig: Rig,
    /// The simulated plant row (unused on an all-real rig).
    pub scene: Scene,
    /// The simulator's settings (unused on an all-real rig).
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

/// What `start` needs, built with the session.
struct Pending {
    commands: Receiver<Command>,
    perceiver: Box<dyn Perceiver>,
}

/// A running console session: the built-in simulator, with the real drivers the devices file
/// names, or those only.
pub struct Session {
    /// The session's clock: the simulator's, or an all-real rig's wall clock.
    clock: Arc<dyn Clock>,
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

impl Session {
    /// Builds the world, the renderer and the perception, and starts sampling the devices and
    /// the live preview; the harvester waits for [`Session::start`].
    pub fn new(config: SessionConfig, sink: Sink) -> Result<Session, SessionError> {
        let devices = config.devices.clone().unwrap_or_default();
        // Refused before anything starts: no recording is made of a session that cannot run.
        if matches!(config.perception, PerceptionMode::Noise(_))
            && devices.all_real(&config.rig).is_ok()
        {
            return Err(SessionError::NoTruth);
        }
        let watchdog = Arc::new(Watchdog::default());
        let sink = watching(sink, watchdog.clone());
        let file = (config.record.as_ref()).map(|folder| session_file(folder, config.scene.seed));
        let recorder = match (&file, &config.live) {
            (None, None) => None,
            (file, live) => Some(Arc::new(Recorder::start(
                file.as_deref(),
                false,
                live.clone(),
            )?)),
        };
        let sink = match &recorder {
            Some(recorder) => recording_sink(sink, recorder.clone(), Arc::new(config.rig.clone())),
            None => sink,
        };
        // The simulator is built only where the file leaves a device to it.
        let rigging = Arc::new(Rigging::open(
            &devices,
            &config.rig,
            DEVICE_TIMEOUT,
            || {
                let world = SimWorld::new(config.rig.clone(), config.scene.clone(), config.sim)
                    .map_err(SessionError::Simulator)?;
                Ok::<_, SessionError>(SimBacking {
                    world: Arc::new(Mutex::new(world)),
                    pacing: Pacing::RealTime(config.rate),
                })
            },
        )?);
        report_devices(&sink, &rigging);
        let rig = Arc::new(config.rig);
        let segmentation = match &config.perception {
            PerceptionMode::Noise(_) => None,
            PerceptionMode::Full {
                model,
                peduncle_model,
                ..
            } => Some(load_segmentation(model, peduncle_model.as_deref())?),
        };
        // Perception has its cameras to itself, so its frames (and their noise) depend only on
        // the world: a seed replays the same harvest whatever the preview does.
        let perceiver: Box<dyn Perceiver> = match (&config.perception, &segmentation) {
            (PerceptionMode::Full { .. }, Some(segmentation)) => Box::new(CameraPerceiver::new(
                camera_devices(&rigging)?,
                segmentation.clone(),
                PoseOptions::default(),
            )),
            (PerceptionMode::Noise(noise), _) => {
                let sim = rigging.simulator().ok_or(SessionError::NoTruth)?;
                Box::new(NoisyPerceiver::new(
                    sim.world.clone(),
                    *noise,
                    config.scene.seed,
                ))
            }
            (PerceptionMode::Full { .. }, None) => unreachable!("loaded above"),
        };
        let teleop = config.teleop.as_ref().and_then(|t| {
            let follower = rigging.follower_rig(&rig);
            Teleop::start(t, &rigging, follower, sink.clone(), recorder.is_some())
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
        // The simulated row, where there is one; an all-real rig knows its plant only as perceived.
        if rigging.simulator().is_some() {
            sink(Update::Scene(Arc::new(config.scene)));
        }
        let devices = Devices {
            rigging: rigging.clone(),
            teleop: teleop.as_ref().map(Arc::downgrade),
        };
        watchdog.arm(
            Arc::new(move || devices.stop()),
            commands.clone(),
            sink.clone(),
        );
        let mut threads = vec![spawn_sampler(
            Watched::of(&rigging, &rig),
            sink.clone(),
            stop.clone(),
            config.sample_hz,
            watchdog.clone(),
        )?];
        if config.feed_hz > 0.0 {
            threads.push(spawn_feed(
                FeedSource {
                    cameras: camera_devices(&rigging)?,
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
                clock: rigging.clock(),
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
            clock: rigging.clock(),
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
    pub fn start(&self) -> Result<(), SessionError> {
        if let Some(why) = self.watchdog.died() {
            return Err(SessionError::Died(why));
        }
        let pending = self
            .pending
            .lock()
            .map_err(|_| SessionError::Broken)?
            .take()
            .ok_or(SessionError::AlreadyStarted)?;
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
        )?;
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
            .map_err(|source| SessionError::Thread {
                name: "harvester".into(),
                source,
            })?;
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
                rigging: self.rigging.clone(),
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

    /// Says `text` in the session's log as the operator's (and so in its recording).
    pub fn note(&self, level: Level, text: String) {
        log(&self.sink, self.time(), level, Source::Operator, text);
    }

    fn time(&self) -> f64 {
        self.clock.now()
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
