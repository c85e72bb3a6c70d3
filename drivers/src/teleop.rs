//! The follower loop: at 100 Hz, while enabled (the operator has taken over), it takes the link's
//! latest leader sample, runs it through `vader_core::teleop::Follower` (watchdog, alignment,
//! safety filter) and streams the resulting joint targets to the arms in servo mode, and the
//! trigger to the tools. It reports what it does as a [`TeleopStatus`] ten times a second, and
//! every tick while enabled as a [`TeleopTick`] to a tap (the session's recording), if given.

use std::collections::VecDeque;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use vader_core::collision::Contact;
use vader_core::hal::{Arm, Tool};
use vader_core::robot::Joints;
use vader_core::teleop::{
    ArmLimits, ArmTeleop, ArmTick, Follower, Jitter, LeaderSample, TeleopOptions, TeleopStatus,
};

use crate::link::LinkServer;
use crate::pace::{Pacer, percentile};

/// Loop periods kept for the jitter figures.
const PERIODS_KEPT: usize = 1000;
/// Ticks between two status reports.
const REPORT_EVERY: u64 = 10;

/// Checks a whole-rig configuration before it is sent: the first contact it finds, if any.
pub type ContactCheck = Box<dyn Fn(&[Joints]) -> Option<Contact> + Send>;

/// One tick while enabled: the leader sample it followed and what it sent each arm.
#[derive(Debug, Clone, PartialEq)]
pub struct TeleopTick {
    /// The link's latest leader sample (none: no station has sent one).
    pub leader: Option<LeaderSample>,
    /// Each arm's target and tool command, and where it stands.
    pub arms: Vec<ArmTick>,
}

/// Gets every tick while the follower is enabled (on the follower's thread: keep it short).
pub type TickTap = Box<dyn Fn(&TeleopTick) + Send>;

/// The devices the follower drives, and its collision check.
pub struct FollowerRig {
    /// The arms, in the rig's order.
    pub arms: Vec<Box<dyn Arm>>,
    /// Each arm's tool, where the trigger drives one.
    pub tools: Vec<Option<Box<dyn Tool>>>,
    /// Each arm's limits.
    pub limits: Vec<ArmLimits>,
    /// Checks a whole-rig configuration before it is sent.
    pub check: ContactCheck,
}

/// Why the follower loop did not start.
#[derive(Debug, thiserror::Error)]
pub enum FollowerError {
    /// The rig lacks limits or a tool slot for some arm.
    #[error("the follower needs limits and a tool slot for every arm")]
    Incomplete,
    /// Its thread could not be started.
    #[error("cannot start the follower thread: {0}")]
    Start(#[source] std::io::Error),
}

/// A running follower loop; stops when dropped.
pub struct FollowerLoop {
    enabled: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    status: Arc<Mutex<TeleopStatus>>,
    thread: Option<JoinHandle<()>>,
}

impl FollowerLoop {
    /// Starts the loop, disabled; `publish` gets each status report, `tap` (if any) each tick
    /// while enabled.
    pub fn spawn(
        server: Arc<LinkServer>,
        rig: FollowerRig,
        options: TeleopOptions,
        publish: Box<dyn Fn(&TeleopStatus) + Send>,
        tap: Option<TickTap>,
    ) -> Result<FollowerLoop, FollowerError> {
        if rig.arms.len() != rig.limits.len() || rig.arms.len() != rig.tools.len() {
            return Err(FollowerError::Incomplete);
        }
        let enabled = Arc::new(AtomicBool::new(false));
        let stop = Arc::new(AtomicBool::new(false));
        let status = Arc::new(Mutex::new(TeleopStatus::default()));
        let follower = Follower::new(rig.limits.clone(), options);
        let mut state = LoopState {
            server,
            rig,
            follower,
            enabled: enabled.clone(),
            status: status.clone(),
            publish,
            tap,
            periods: VecDeque::with_capacity(PERIODS_KEPT),
            ticks: 0,
            problem: None,
        };
        let stopping = stop.clone();
        let thread = std::thread::Builder::new()
            .name("teleop follower".into())
            .spawn(move || {
                let ran = catch_unwind(AssertUnwindSafe(|| state.run(&stopping)));
                if let Err(payload) = ran {
                    state.died(&vader_core::panic::message(payload.as_ref()));
                }
            })
            .map_err(FollowerError::Start)?;
        Ok(FollowerLoop {
            enabled,
            stop,
            status,
            thread: Some(thread),
        })
    }

    /// Lets the follower drive the arms (takeover), or stops it (release, e-stop); each change
    /// makes every arm align again before it follows.
    pub fn enable(&self, on: bool) {
        self.enabled.store(on, Ordering::SeqCst);
    }

    /// The latest status report.
    pub fn status(&self) -> TeleopStatus {
        self.status
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

impl Drop for FollowerLoop {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

struct LoopState {
    server: Arc<LinkServer>,
    rig: FollowerRig,
    follower: Follower,
    enabled: Arc<AtomicBool>,
    status: Arc<Mutex<TeleopStatus>>,
    publish: Box<dyn Fn(&TeleopStatus) + Send>,
    tap: Option<TickTap>,
    periods: VecDeque<Duration>,
    ticks: u64,
    problem: Option<String>,
}

impl LoopState {
    fn run(&mut self, stop: &AtomicBool) {
        let period = Duration::from_secs_f64(1.0 / self.follower.options().rate_hz);
        let start = Instant::now();
        let mut pacer = Pacer::new(period);
        let mut last: Option<Instant> = None;
        let mut was_enabled = false;
        while !stop.load(Ordering::SeqCst) {
            let now = Instant::now();
            if let Some(last) = last {
                let actual = now - last;
                let deviation = actual.abs_diff(period);
                if self.periods.len() == PERIODS_KEPT {
                    self.periods.pop_front();
                }
                self.periods.push_back(deviation);
            }
            last = Some(now);
            let enabled = self.enabled.load(Ordering::SeqCst);
            if enabled != was_enabled {
                self.follower.reset();
                was_enabled = enabled;
            }
            let arms = if enabled {
                self.tick(now.duration_since(start).as_secs_f64(), start)
            } else {
                Vec::new()
            };
            self.ticks += 1;
            if self.ticks % REPORT_EVERY == 1 {
                self.report(enabled, arms);
            }
            pacer.wait();
        }
    }

    fn tick(&mut self, now: f64, start: Instant) -> Vec<ArmTeleop> {
        let mut current = Vec::with_capacity(self.rig.arms.len());
        for arm in &mut self.rig.arms {
            match arm.state() {
                Ok(state) => current.push(state.positions),
                Err(e) => {
                    self.problem = Some(e.to_string());
                    return Vec::new();
                }
            }
        }
        let latest = self.server.latest();
        let leader = latest
            .as_ref()
            .map(|(sample, at)| (sample, at.saturating_duration_since(start).as_secs_f64()));
        let ticks = self.follower.tick(now, leader, &current, &*self.rig.check);
        for (arm, tick) in ticks.iter().enumerate() {
            if let Some(target) = tick.target
                && let Err(e) = self.rig.arms[arm].servo(&target)
            {
                self.problem = Some(e.to_string());
            }
            if let (Some(open), Some(tool)) = (tick.tool, self.rig.tools[arm].as_mut())
                && let Err(e) = tool.command(open)
            {
                self.problem = Some(e.to_string());
            }
        }
        if let Some(tap) = &self.tap {
            tap(&TeleopTick {
                leader: latest.map(|(sample, _)| sample),
                arms: ticks.clone(),
            });
        }
        ticks
            .into_iter()
            .map(|t| ArmTeleop {
                engagement: t.engagement,
                mismatch: t.mismatch,
            })
            .collect()
    }

    fn report(&mut self, enabled: bool, arms: Vec<ArmTeleop>) {
        let mut sorted: Vec<Duration> = self.periods.iter().copied().collect();
        sorted.sort_unstable();
        let at = |q: f64| percentile(&sorted, q).unwrap_or_default();
        let status = TeleopStatus {
            enabled,
            arms,
            link: self.server.status(),
            ticks: self.ticks,
            jitter: Jitter {
                p50: at(0.5),
                p99: at(0.99),
                max: sorted.last().copied().unwrap_or_default(),
            },
            problem: self.problem.clone(),
            died: None,
        };
        (self.publish)(&status);
        *self.status.lock().unwrap_or_else(PoisonError::into_inner) = status;
    }

    /// After the loop panicked: stops every arm, and says why in the status (a publisher that
    /// panics again is not asked twice).
    fn died(&mut self, message: &str) {
        for arm in &mut self.rig.arms {
            let _ = arm.stop();
        }
        let status = {
            let mut status = self.status.lock().unwrap_or_else(PoisonError::into_inner);
            status.enabled = false;
            status.died = Some(format!("the teleop follower thread panicked: {message}"));
            status.clone()
        };
        let _ = catch_unwind(AssertUnwindSafe(|| (self.publish)(&status)));
    }
}
