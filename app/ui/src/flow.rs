//! What flows from the pipeline to the console, the recording and the exports: the [`Update`]
//! (one message, serialised as is into a session's `vader.updates` channel), what it carries
//! (device samples, log entries, the run's status, the link's set-up) and the [`Sink`] the
//! session's threads send it to. What the console shows of it is `model`'s business; this
//! module imports nothing of the console's, so every other module can depend on it.

use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use vader_core::hal::{ArmMotion, PlatformState, Seconds, ToolState};
use vader_core::harvest::{Event, View};
use vader_core::record::RecorderStats;
use vader_core::record::messages::TeleopTickMessage;
use vader_core::robot::Joints;
use vader_core::scene::Scene;
use vader_core::teleop::TeleopStatus;

/// Where the pipeline's updates go (the console's channel and repaint; a test's collector).
pub type Sink = Arc<dyn Fn(Update) + Send + Sync>;

/// One message from the pipeline to the console.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum Update {
    /// Something the harvester published.
    Harvest(Event),
    /// The devices as they are now.
    Live(LiveSample),
    /// A camera frame outside perception, with what the segmenter found on it.
    Feed(Arc<View>),
    /// The plant row as the simulator has it now (sent at start and after each drive).
    Scene(Arc<Scene>),
    /// The session's own news (started, finished, a device error).
    Log(LogEntry),
    /// Where the harvest run stands.
    Run(RunStatus),
    /// Where the GELLO link listens (sent once, when it starts).
    Link(LinkInfo),
    /// What teleoperation is doing (ten times a second).
    Teleop(Box<TeleopStatus>),
    /// Where the session is recorded and how it goes (once a second).
    Recording(PathBuf, RecorderStats),
    /// A recorded campaign's next trial begins: what came before was another scene.
    Trial(TrialStart),
    /// A follower tick while a leader drives, for the recording only (the window is not sent
    /// these: 100 a second).
    TeleopTick(Box<TeleopTickMessage>),
    /// Each device's driver and what became of it when the session opened it.
    Devices(Vec<DeviceLine>),
}

/// One device's driver and state as the session opened it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeviceLine {
    /// e.g. `arm gripper`.
    pub device: String,
    /// e.g. `sim`, `xarm at 192.168.1.201:502`.
    pub driver: String,
    /// What it said, or why it cannot be used.
    pub state: Result<String, String>,
}

/// A trial of a recorded campaign (`vader sim --trials N --record FILE`), which lays its trials
/// end to end on the file's clock.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrialStart {
    /// The trial's number in the campaign.
    pub index: usize,
    /// Its seed (`vader sim --replay SEED` runs it again).
    pub seed: u64,
    /// Where its clock starts on the file's, s: its own times count from here.
    pub start: Seconds,
}

impl Update {
    /// The camera frames this update carries: a preview frame, or a look's views.
    pub fn views(&self) -> Vec<&View> {
        match self {
            Update::Feed(view) => vec![view.as_ref()],
            Update::Harvest(Event::Perceived { views, .. }) => {
                views.iter().map(Arc::as_ref).collect()
            }
            _ => Vec::new(),
        }
    }

    /// The same frames, shared.
    pub fn view_arcs(&self) -> Vec<&Arc<View>> {
        match self {
            Update::Feed(view) => vec![view],
            Update::Harvest(Event::Perceived { views, .. }) => views.iter().collect(),
            _ => Vec::new(),
        }
    }

    /// The same frames, to change (review moves a campaign trial's stamps).
    pub fn views_mut(&mut self) -> Vec<&mut Arc<View>> {
        match self {
            Update::Feed(view) => vec![view],
            Update::Harvest(Event::Perceived { views, .. }) => views.iter_mut().collect(),
            _ => Vec::new(),
        }
    }
}

/// The devices at one instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LiveSample {
    /// Clock time, s.
    pub time: Seconds,
    /// Every arm, in the rig's order.
    pub arms: Vec<ArmStatus>,
    /// The gripper and the cutter.
    pub tools: [ToolState; 2],
    /// The platform's position and motion.
    pub platform: PlatformState,
    /// Every simulated pepper's pose, platform frame (empty on a real rig).
    pub peppers: Vec<Isometry3<f64>>,
}

/// One arm's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmStatus {
    /// Joint positions, rad.
    pub joints: Joints,
    /// What it is doing.
    pub motion: ArmMotion,
    /// Its fault in plain words.
    pub fault: Option<String>,
}

/// Where the harvest run stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RunStatus {
    /// Built and waiting for the operator's start.
    Ready,
    /// The harvester is running.
    Running,
    /// It ended, with why.
    Finished(String),
    /// It could not be started, with why.
    Failed(String),
    /// One of the session's threads died (see `console::watchdog`): the arms are stopped and
    /// the row stays e-stopped, with why. The next row starts afresh.
    Died(String),
}

/// How much a log entry matters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Level {
    /// Routine progress.
    Info,
    /// Something did not go as planned; the system carries on.
    Warn,
    /// Something failed.
    Error,
}

/// Where a log entry came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Source {
    /// The state machine.
    Harvester,
    /// Operator commands.
    Operator,
    /// Cameras and pose estimation.
    Perception,
    /// Motion planning.
    Planner,
    /// Arms, tools, cameras, the platform.
    Device,
}

impl Source {
    /// Every source, in the filter's order.
    pub const ALL: [Source; 5] = [
        Source::Harvester,
        Source::Operator,
        Source::Perception,
        Source::Planner,
        Source::Device,
    ];

    /// The source's name in the log.
    pub fn label(&self) -> &'static str {
        match self {
            Source::Harvester => "harvester",
            Source::Operator => "operator",
            Source::Perception => "perception",
            Source::Planner => "planner",
            Source::Device => "device",
        }
    }
}

/// One line of the event log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogEntry {
    /// Clock time, s.
    pub at: Seconds,
    /// How much it matters.
    pub level: Level,
    /// Who said it.
    pub source: Source,
    /// What happened.
    pub text: String,
}

/// What the console shows of the link's set-up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkInfo {
    /// The address stations connect to.
    pub url: String,
    /// The token they present.
    pub token: String,
    /// Whether a simulated station runs in the console.
    pub simulated_station: bool,
}

impl LiveSample {
    /// Whether this sample differs from `other` only in its time (nothing moved or changed).
    pub fn same_but_time(&self, other: &LiveSample) -> bool {
        self.arms == other.arms && self.tools == other.tools && self.peppers == other.peppers && {
            let (p, q) = (self.platform, other.platform);
            p.position == q.position && p.target == q.target && p.moving == q.moving
        }
    }
}

/// Sends a line of the log to `sink`: `text` said by `source` at clock time `at`, s.
pub fn log(sink: &Sink, at: Seconds, level: Level, source: Source, text: String) {
    sink(Update::Log(LogEntry {
        at,
        level,
        source,
        text,
    }));
}
