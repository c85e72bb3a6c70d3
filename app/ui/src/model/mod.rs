//! What the console shows, folded from the pipeline's stream of updates: the harvester's events,
//! the simulator's live samples and camera frames. The UI thread owns the model and applies
//! whatever arrived before each frame, so drawing never waits on the pipeline. What each
//! harvester event changes is in [`events`].

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Vector3};
use vader_core::grasp::ToolRole;
use vader_core::hal::Seconds;
use vader_core::harvest::{
    Approval, Command, CycleRecord, Failure, Gates, Outcome, Phase, PlantObstacle, Refusal, Stage,
    TargetRule, View,
};
use vader_core::perception::pose::PepperEstimate;
use vader_core::planning::Schedule;
use vader_core::record::RecorderStats;
use vader_core::robot::Rig;
use vader_core::scene::Scene;
use vader_core::teleop::Engagement;
use vader_core::teleop::TeleopStatus;

use super::flow::{
    DeviceLine, Level, LinkInfo, LiveSample, LogEntry, RunStatus, Source, TrialStart, Update,
};

mod events;

/// How many log entries the console keeps (older ones scroll away; the recorder keeps all).
pub const LOG_CAPACITY: usize = 5_000;
/// How many phase spans the timeline keeps.
const TIMELINE_CAPACITY: usize = 2_000;

/// One stretch of time in one phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseSpan {
    /// The phase.
    pub phase: Phase,
    /// The cycle it belongs to (0 before the first cycle record).
    pub cycle: usize,
    /// When it began and ended, clock time (`None`: still in it).
    pub span: (Seconds, Option<Seconds>),
}

/// Where a pepper the harvester knows of stands.
#[derive(Debug, Clone, PartialEq)]
pub enum PepperStatus {
    /// Seen, waiting its turn.
    Queued,
    /// Being worked on.
    Target,
    /// In the bin.
    Harvested,
    /// Given up, with the failure.
    Failed(Failure, String),
    /// Seen and left alone, with why.
    Skipped(Failure, String),
}

/// One pepper in the queue.
#[derive(Debug, Clone, PartialEq)]
pub struct QueuedPepper {
    /// Its centre in the row's frame (the platform frame where the run began), m.
    pub centre: Point3<f64>,
    /// Its status.
    pub status: PepperStatus,
}

/// The motion awaiting approval or running: what it is, and each arm's tool path.
#[derive(Debug, Clone, PartialEq)]
pub struct ShownPlan {
    /// What it does.
    pub what: String,
    /// When it was planned, clock time.
    pub at: Seconds,
    /// The timed motions.
    pub schedule: Schedule,
}

/// One tool's candidates for the target.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateSet {
    /// Each candidate's tool pose at the target, platform frame.
    pub targets: Vec<Isometry3<f64>>,
    /// The chosen one.
    pub chosen: Option<usize>,
}

/// The latest look: the estimates and the frames behind them.
#[derive(Debug, Clone)]
pub struct Look {
    /// Which look.
    pub stage: Stage,
    /// When, clock time.
    pub at: Seconds,
    /// Every pepper estimated, platform frame.
    pub estimates: Vec<PepperEstimate>,
    /// The frames and detections behind them.
    pub views: Vec<Arc<View>>,
}

/// One camera feed: the latest frame and where it came from.
#[derive(Debug, Clone)]
pub struct Feed {
    /// The frame with its detections.
    pub view: Arc<View>,
    /// The look it was taken for (`None`: the live preview).
    pub stage: Option<Stage>,
}

/// The settings the operator changed, as the console last sent them.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settings {
    /// Approval gates.
    pub gates: Gates,
    /// Target rule.
    pub rule: TargetRule,
    /// Arm speed, percent.
    pub speed_percent: u8,
}

/// The perceived plant as the harvester last published it.
#[derive(Debug, Clone, PartialEq)]
pub struct PerceivedPlant {
    /// When, clock time.
    pub at: Seconds,
    /// Cell edge, m.
    pub cell: f64,
    /// Every cell's centre, platform frame, m.
    pub centres: Vec<[f32; 3]>,
    /// The stems fitted to the cells, before the planner's margin.
    pub stems: Vec<PlantObstacle>,
}

/// The rods the harvester plans around at peduncle tops where its map sees no branch
/// (`Event::Branches`), platform frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AssumedBranches {
    /// Back into the row from each peduncle's top.
    pub assumed: Vec<PlantObstacle>,
    /// From a peduncle's top to the nearest map cells beyond its keep-out.
    pub bridged: Vec<PlantObstacle>,
}

/// A target whose attempts are spent, while the harvester waits for the operator.
#[derive(Debug, Clone, PartialEq)]
pub struct HelpNeeded {
    /// Its estimated centre, platform frame, m.
    pub centre: Point3<f64>,
    /// Attempts made at it.
    pub attempts: usize,
    /// Why the last one failed.
    pub why: String,
    /// Clock time the harvester skips it itself (`None`: it waits).
    pub skip_at: Option<Seconds>,
}

/// Why a command's button is greyed out (its tooltip says this).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Inadmissible {
    /// The run waits for the operator's Start.
    #[error("press Start first")]
    NotStarted,
    /// The run could not start, with why.
    #[error("the run could not start: {0}")]
    CouldNotStart(String),
    /// The harvest ended.
    #[error("the harvest is over")]
    Over,
    /// One of the session's threads died, with why.
    #[error("{0}; start the next row")]
    Died(String),
    /// The harvester's own rule refuses it in this phase ([`vader_core::harvest::admissible`]).
    #[error(transparent)]
    Harvester(Refusal),
}

/// Everything the console shows.
#[derive(Debug, Clone)]
pub struct ConsoleModel {
    /// The rig the session runs.
    pub rig: Arc<Rig>,
    /// Where the run stands.
    pub run: RunStatus,
    /// The current phase and since when.
    pub phase: (Phase, Seconds),
    /// Whether a target is being worked on (for which commands apply).
    pub has_target: bool,
    /// What awaits approval.
    pub awaiting: Option<Approval>,
    /// The target that needs the operator's help, while the harvester waits.
    pub help: Option<HelpNeeded>,
    /// The target being worked on.
    pub target: Option<PepperEstimate>,
    /// The latest look.
    pub look: Option<Look>,
    /// The perceived plant after the latest look: what the robot believes stands in its way.
    pub plant: Option<PerceivedPlant>,
    /// The branches the harvester assumes where its map cannot see them, as last published.
    pub branches: AssumedBranches,
    /// The latest plan.
    pub plan: Option<ShownPlan>,
    /// The gripper's and the cutter's latest candidates for the target.
    pub candidates: [Option<CandidateSet>; 2],
    /// Every pepper the harvester knows of.
    pub queue: Vec<QueuedPepper>,
    /// Phases, oldest first.
    pub timeline: VecDeque<PhaseSpan>,
    /// Every cycle record.
    pub cycles: Vec<CycleRecord>,
    /// The event log, oldest first.
    pub log: VecDeque<LogEntry>,
    /// The devices now.
    pub live: Option<LiveSample>,
    /// The plant row (simulator only).
    pub scene: Option<Arc<Scene>>,
    /// Each arm's camera feed, in the rig's order.
    pub feeds: Vec<Option<Feed>>,
    /// Settings in force.
    pub settings: Settings,
    /// Bumped on every change the 3D view draws: the scene, a look, the target, candidates or a
    /// plan (its geometry is rebuilt when it moves).
    pub revision: u64,
    /// Bumped on every live sample.
    pub live_revision: u64,
    /// Where the GELLO link listens, if it runs.
    pub link: Option<LinkInfo>,
    /// What teleoperation is doing.
    pub teleop: Option<TeleopStatus>,
    /// Where the session is recorded and how it goes.
    pub recording: Option<(PathBuf, RecorderStats)>,
    /// Each device's driver and state, as the session opened them.
    pub devices: Vec<DeviceLine>,
    /// Lines logged in all.
    logged: u64,
    /// The platform's position along the row where the run began, m.
    row_start: Option<f64>,
    /// Peppers this close are one, m.
    same_pepper: f64,
}

impl ConsoleModel {
    /// An empty model of `rig` with `settings`; estimates within `same_pepper` m are one pepper.
    pub fn new(rig: Arc<Rig>, settings: Settings, same_pepper: f64) -> Self {
        let arms = rig.arms.len();
        ConsoleModel {
            rig,
            run: RunStatus::Ready,
            phase: (Phase::Home, 0.0),
            has_target: false,
            awaiting: None,
            help: None,
            target: None,
            look: None,
            plant: None,
            branches: AssumedBranches::default(),
            plan: None,
            candidates: [None, None],
            queue: Vec::new(),
            timeline: VecDeque::new(),
            cycles: Vec::new(),
            log: VecDeque::new(),
            live: None,
            scene: None,
            feeds: vec![None; arms],
            settings,
            revision: 0,
            live_revision: 0,
            link: None,
            teleop: None,
            recording: None,
            devices: Vec::new(),
            logged: 0,
            row_start: None,
            same_pepper,
        }
    }

    /// The clock time of the latest news, s.
    pub fn now(&self) -> Seconds {
        self.live.as_ref().map_or(self.phase.1, |l| l.time)
    }

    /// Whether `command` would be taken now, `Err` with why not (the harvester's own rule, plus
    /// the run's state).
    pub fn admissible(&self, command: Command) -> Result<(), Inadmissible> {
        match &self.run {
            RunStatus::Ready => Err(Inadmissible::NotStarted),
            RunStatus::Failed(why) => Err(Inadmissible::CouldNotStart(why.clone())),
            RunStatus::Finished(_) => Err(Inadmissible::Over),
            RunStatus::Died(why) => Err(Inadmissible::Died(why.clone())),
            RunStatus::Running => {
                vader_core::harvest::admissible(self.phase.0, self.has_target, command)
                    .map_err(Inadmissible::Harvester)
            }
        }
    }

    /// Whether this row's harvest is over (finished, failed to start or died): the next row
    /// may be opened.
    pub fn row_over(&self) -> bool {
        matches!(
            self.run,
            RunStatus::Finished(_) | RunStatus::Failed(_) | RunStatus::Died(_)
        )
    }

    /// The platform's position along the row, m.
    fn row(&self) -> f64 {
        self.live.as_ref().map_or(0.0, |l| l.platform.position)
    }

    /// `p` (platform frame now) in the row's frame.
    fn in_row(&self, p: &Point3<f64>) -> Point3<f64> {
        p + Vector3::y() * (self.row() - self.row_start.unwrap_or(self.row()))
    }

    /// Adds a log line, dropping the oldest beyond [`LOG_CAPACITY`].
    pub fn log(&mut self, level: Level, source: Source, text: String) {
        let at = self.now();
        self.push_log(LogEntry {
            at,
            level,
            source,
            text,
        });
    }

    fn push_log(&mut self, entry: LogEntry) {
        let (source, at, text) = (entry.source.label(), entry.at, &entry.text);
        match entry.level {
            Level::Info => tracing::info!(source, "{at:.2} s: {text}"),
            Level::Warn => tracing::warn!(source, "{at:.2} s: {text}"),
            Level::Error => tracing::error!(source, "{at:.2} s: {text}"),
        }
        if self.log.len() == LOG_CAPACITY {
            self.log.pop_front();
        }
        self.log.push_back(entry);
        self.logged += 1;
    }

    /// The log entries added since `seen` lines had been logged in all, oldest first (as
    /// many as the log still holds).
    pub fn log_since(&self, seen: u64) -> impl Iterator<Item = &LogEntry> {
        let new = self.logged.saturating_sub(seen).min(self.log.len() as u64) as usize;
        self.log.iter().skip(self.log.len() - new)
    }

    /// Lines logged since the model was made (the log itself keeps the last [`LOG_CAPACITY`]).
    pub fn logged(&self) -> u64 {
        self.logged
    }

    fn set_status(&mut self, centre: &Point3<f64>, status: PepperStatus) {
        let centre = self.in_row(centre);
        let same = self.same_pepper;
        match self
            .queue
            .iter_mut()
            .find(|q| (q.centre - centre).norm() < same)
        {
            Some(q) => q.status = status,
            None => self.queue.push(QueuedPepper { centre, status }),
        }
    }

    /// Starts afresh for a campaign's next trial, keeping the log.
    fn begin_trial(&mut self, trial: TrialStart) {
        let mut fresh = ConsoleModel::new(self.rig.clone(), self.settings, self.same_pepper);
        fresh.log = std::mem::take(&mut self.log);
        fresh.logged = self.logged;
        fresh.revision = self.revision + 1;
        fresh.live_revision = self.live_revision + 1;
        *self = fresh;
        self.log(
            Level::Info,
            Source::Harvester,
            format!(
                "trial {} (seed {}) begins at {:.1} s of the campaign",
                trial.index, trial.seed, trial.start
            ),
        );
    }

    /// Folds one update in.
    pub fn apply(&mut self, update: Update) {
        match update {
            Update::Harvest(event) => self.apply_event(event),
            Update::Live(sample) => {
                self.row_start.get_or_insert(sample.platform.position);
                self.live = Some(sample);
                self.live_revision += 1;
            }
            Update::Feed(view) => {
                // The feeds notice a new frame themselves; the 3D view does not draw these.
                if let Some(slot) = self.camera_slot(&view.camera) {
                    self.feeds[slot] = Some(Feed { view, stage: None });
                }
            }
            Update::Scene(scene) => {
                self.scene = Some(scene);
                self.revision += 1;
            }
            Update::Log(entry) => self.push_log(entry),
            Update::Link(info) => {
                let text = format!("GELLO link listening on {}", info.url);
                self.log(Level::Info, Source::Device, text);
                self.link = Some(info);
            }
            Update::Teleop(status) => self.apply_teleop(*status),
            Update::Recording(path, stats) => self.apply_recording(path, stats),
            Update::Trial(trial) => self.begin_trial(trial),
            Update::TeleopTick(_) => {}
            Update::Devices(lines) => self.devices = lines,
            Update::Run(status) => {
                let (level, text) = match &status {
                    RunStatus::Ready => (Level::Info, "ready: press Start".to_string()),
                    RunStatus::Running => (Level::Info, "harvest started".to_string()),
                    RunStatus::Finished(why) => (Level::Info, format!("harvest over: {why}")),
                    RunStatus::Failed(why) => (Level::Error, format!("cannot start: {why}")),
                    RunStatus::Died(why) => (
                        Level::Error,
                        format!("{why}: the arms are stopped and this row stays e-stopped"),
                    ),
                };
                self.log(level, Source::Harvester, text);
                if matches!(status, RunStatus::Died(_)) {
                    let at = self.now();
                    self.enter(Phase::EStopped, at);
                }
                self.run = status;
            }
        }
    }

    /// Enters phase `to` at clock time `at`: the timeline's last span ends there.
    fn enter(&mut self, to: Phase, at: Seconds) {
        if let Some(last) = self.timeline.back_mut() {
            last.span.1 = Some(at);
        }
        if self.timeline.len() == TIMELINE_CAPACITY {
            self.timeline.pop_front();
        }
        self.timeline.push_back(PhaseSpan {
            phase: to,
            cycle: self.cycles.len(),
            span: (at, None),
        });
        self.phase = (to, at);
    }

    /// Takes a recording report; says when messages start being dropped or the writer fails.
    fn apply_recording(&mut self, path: PathBuf, stats: RecorderStats) {
        let before = self.recording.take().map(|(_, s)| s).unwrap_or_default();
        if before.written == 0 && stats.written == 0 && before.dropped == 0 {
            let text = format!("recording the session to {}", path.display());
            self.log(Level::Info, Source::Device, text);
        }
        if stats.dropped > before.dropped {
            let text = format!(
                "recording: the disk cannot keep up; {} messages dropped so far",
                stats.dropped
            );
            self.log(Level::Error, Source::Device, text);
        }
        if let (Some(e), None) = (&stats.error, &before.error) {
            self.log(
                Level::Error,
                Source::Device,
                format!("recording stopped: {e}"),
            );
        }
        self.recording = Some((path, stats));
    }

    /// Takes a teleop report, logging what changed: a station in or out of control, an arm
    /// engaged, refused or holding.
    fn apply_teleop(&mut self, status: TeleopStatus) {
        let before = self.teleop.take();
        let controller =
            |s: Option<&TeleopStatus>| s.and_then(|s| s.link.controller().map(str::to_string));
        let (was, now) = (controller(before.as_ref()), controller(Some(&status)));
        if was != now {
            let text = match (&was, &now) {
                (_, Some(name)) => format!("GELLO station {name} has control"),
                (Some(name), None) => format!("GELLO station {name} left"),
                (None, None) => unreachable!("they differ"),
            };
            self.log(Level::Info, Source::Device, text);
        }
        for (i, arm) in status.arms.iter().enumerate() {
            let old = before
                .as_ref()
                .and_then(|b| b.arms.get(i))
                .map(|a| std::mem::discriminant(&a.engagement));
            if old != Some(std::mem::discriminant(&arm.engagement)) {
                let name = self.rig.arms.get(i).map_or("?", |a| a.name.as_str());
                let level = match arm.engagement {
                    Engagement::Engaged | Engagement::Converging | Engagement::NoLeader => {
                        Level::Info
                    }
                    _ => Level::Warn,
                };
                self.log(
                    level,
                    Source::Operator,
                    format!("{name} arm: {}", arm.engagement),
                );
            }
        }
        self.teleop = Some(status);
    }

    /// The feed slot of the camera called `name` (`<arm> camera`).
    fn camera_slot(&self, name: &str) -> Option<usize> {
        self.rig
            .arms
            .iter()
            .position(|a| name.strip_suffix(" camera") == Some(a.name.as_str()))
    }

    /// Cycles completed and failed, and failures by class.
    pub fn counters(&self) -> (usize, Vec<(Failure, usize)>) {
        let completed = self
            .cycles
            .iter()
            .filter(|c| c.outcome == Outcome::Completed)
            .count();
        let failures = Failure::ALL
            .into_iter()
            .map(|f| {
                let n = self
                    .cycles
                    .iter()
                    .filter(
                        |c| matches!(&c.outcome, Outcome::Failed { failure, .. } if *failure == f),
                    )
                    .count();
                (f, n)
            })
            .filter(|(_, n)| *n > 0)
            .collect();
        (completed, failures)
    }

    /// Mean clock time per visit of each phase that occurred, s, in cycle order.
    pub fn phase_means(&self) -> Vec<(Phase, f64)> {
        Phase::ALL
            .into_iter()
            .filter_map(|phase| {
                let spent: Vec<f64> = self
                    .timeline
                    .iter()
                    .filter(|s| s.phase == phase)
                    .filter_map(|s| s.span.1.map(|end| end - s.span.0))
                    .collect();
                (!spent.is_empty()).then(|| (phase, spent.iter().sum::<f64>() / spent.len() as f64))
            })
            .collect()
    }
}

/// Where a tool's candidates are kept in [`ConsoleModel::candidates`].
pub fn role_slot(role: ToolRole) -> usize {
    match role {
        ToolRole::Gripper => 0,
        ToolRole::Cutter => 1,
    }
}

/// How the console names what awaits approval.
pub fn approval_label(what: Approval) -> &'static str {
    match what {
        Approval::Target => "target",
        Approval::Plan => "plan",
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use nalgebra::Unit;
    use vader_core::harvest::{Event, PhaseTimes};

    use super::*;

    fn model() -> ConsoleModel {
        let rig = vader_testkit::rig();
        let settings = Settings {
            gates: Gates::None,
            rule: TargetRule::Centre,
            speed_percent: 100,
        };
        ConsoleModel::new(Arc::new(rig), settings, 0.03)
    }

    fn pepper(y: f64) -> PepperEstimate {
        PepperEstimate::exact(
            Point3::new(0.9, y, 0.45),
            Unit::new_normalize(Vector3::z()),
            None,
        )
    }

    fn transition(at: f64, from: Phase, to: Phase) -> Update {
        Update::Harvest(Event::Transition {
            at,
            from,
            to,
            spent: 0.0,
            reason: "test".into(),
        })
    }

    #[test]
    fn each_pepper_is_queued_once_and_follows_its_cycle() {
        let mut m = model();
        let look = |estimates| {
            Update::Harvest(Event::Perceived {
                at: 1.0,
                stage: Stage::Scan,
                estimates,
                views: Vec::new(),
                compute: Duration::ZERO,
            })
        };
        m.apply(look(vec![pepper(0.1), pepper(0.3)]));
        // Seen again a centimetre off: the same pepper.
        m.apply(look(vec![pepper(0.11)]));
        assert_eq!(m.queue.len(), 2);
        assert!(m.queue.iter().all(|q| q.status == PepperStatus::Queued));
        m.apply(Update::Harvest(Event::Target {
            at: 2.0,
            estimate: Box::new(pepper(0.3)),
            reason: "test".into(),
        }));
        assert_eq!(m.queue[1].status, PepperStatus::Target);
        assert!(m.has_target);
        let record = CycleRecord {
            index: 0,
            target: pepper(0.3),
            fine: None,
            span: (0.0, 20.0),
            times: PhaseTimes::default(),
            outcome: Outcome::Completed,
            last_phase: Phase::Store,
            row: 0.0,
            attempt: 1,
            looks: 1,
            corrected: false,
        };
        m.apply(Update::Harvest(Event::Cycle(Box::new(record))));
        assert_eq!(m.queue[1].status, PepperStatus::Harvested);
        assert_eq!(m.queue[0].status, PepperStatus::Queued);
        assert!(!m.has_target && m.target.is_none() && m.plan.is_none());
        assert_eq!(m.counters(), (1, Vec::new()));
    }

    #[test]
    fn commands_apply_only_to_a_running_harvest_in_the_right_phase() {
        let mut m = model();
        assert_eq!(
            m.admissible(Command::Approve),
            Err(Inadmissible::NotStarted)
        );
        m.apply(Update::Run(RunStatus::Running));
        assert!(matches!(
            m.admissible(Command::Approve),
            Err(Inadmissible::Harvester(_))
        ));
        m.apply(transition(0.0, Phase::Home, Phase::AwaitingApproval));
        assert_eq!(m.admissible(Command::Approve), Ok(()));
        m.apply(Update::Run(RunStatus::Finished("done".into())));
        assert_eq!(m.admissible(Command::EStop), Err(Inadmissible::Over));
    }

    #[test]
    fn the_timeline_closes_each_phase_when_the_next_begins() {
        let mut m = model();
        m.apply(transition(0.0, Phase::Home, Phase::Scan));
        m.apply(transition(2.0, Phase::Scan, Phase::Select));
        m.apply(transition(2.5, Phase::Select, Phase::Scan));
        m.apply(transition(6.5, Phase::Scan, Phase::Select));
        let spans: Vec<_> = m.timeline.iter().map(|s| (s.phase, s.span)).collect();
        assert_eq!(spans[0], (Phase::Scan, (0.0, Some(2.0))));
        assert_eq!(spans[3], (Phase::Select, (6.5, None)));
        let means = m.phase_means();
        assert!(means.contains(&(Phase::Scan, 3.0)), "{means:?}");
        assert!(means.contains(&(Phase::Select, 0.5)), "{means:?}");
    }

    #[test]
    fn the_log_keeps_the_newest_lines() {
        let mut m = model();
        for i in 0..LOG_CAPACITY + 10 {
            m.log(Level::Info, Source::Harvester, format!("line {i}"));
        }
        assert_eq!(m.log.len(), LOG_CAPACITY);
        assert_eq!(m.log.front().map(|e| e.text.as_str()), Some("line 10"));
    }
}
