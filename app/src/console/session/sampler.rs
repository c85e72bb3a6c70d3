//! The sampler: every arm's and tool's report at a fixed rate (whatever drives them), the
//! platform and (on the simulator) the peppers, sent only when something changed; the
//! simulated plant row again after the platform drove; a device's error logged once, when it
//! appears. An all-real rig has no simulated truth to send: its sample holds no peppers, and
//! without a platform driver the platform stands at 0.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use vader_core::hal::{Arm, ArmMotion, Clock, Platform, PlatformState, Tool, ToolKind, ToolState};
use vader_core::robot::Rig;
use vader_drivers::rigging::{Rigging, SharedArm, SharedTool};
use vader_drivers::sim::{SharedWorld, SimWorld};

use super::SessionError;
use super::threads::spawn_periodic;
use crate::console::watchdog::Watchdog;
use vader_ui::flow::{ArmStatus, Level, LiveSample, Sink, Source, Update, log};

/// While the platform drives, the plant row is sent again at most this often, wall s.
const SCENE_PERIOD: Duration = Duration::from_millis(500);

/// What the sampler watches: a handle on every arm and tool, whatever drives them, the clock,
/// the platform where there is one, and the simulated world where there is one (its peppers
/// and plants).
pub(super) struct Watched {
    clock: Arc<dyn Clock>,
    platform: Option<Box<dyn Platform>>,
    world: Option<SharedWorld>,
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
    /// Every arm and tool of `rigging`, last seen at `rig`'s homes with the tools open.
    pub(super) fn of(rigging: &Rigging, rig: &Rig) -> Watched {
        let n = rig.arms.len();
        let open = ToolState {
            stamp: 0.0,
            open_percent: 100.0,
            target_percent: 100.0,
            holding: false,
        };
        Watched {
            clock: rigging.clock(),
            platform: rigging.platform(),
            world: rigging.simulator().map(|sim| sim.world.clone()),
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
        let platform = match &mut self.platform {
            Some(platform) => platform.state().ok()?,
            None => PlatformState {
                stamp: 0.0,
                position: 0.0,
                target: 0.0,
                moving: false,
            },
        };
        let peppers = match &self.world {
            Some(world) => {
                let w = world.lock().ok()?;
                (0..w.scene().peppers.len())
                    .map(|i| w.pepper_pose(i))
                    .collect()
            }
            None => Vec::new(),
        };
        let sample = LiveSample {
            time: self.clock.now(),
            arms,
            tools: self.last_tools,
            platform,
            peppers,
        };
        Some((sample, news))
    }

    /// The simulated plant row, after the platform drove (`None` on an all-real rig).
    fn scene(&self) -> Option<Arc<vader_drivers::sim::Scene>> {
        let world = self.world.as_ref()?.lock().ok()?;
        Some(Arc::new(world.scene().clone()))
    }
}

/// Reports the devices at `hz`; the plant row again after the platform drove (at most every
/// [`SCENE_PERIOD`] while it drives, and where it stopped); a device's error once, when it
/// appears.
pub(super) fn spawn_sampler(
    mut watched: Watched,
    sink: Sink,
    stop: Arc<AtomicBool>,
    hz: f64,
    watchdog: Arc<Watchdog>,
) -> Result<JoinHandle<()>, SessionError> {
    let mut last: Option<LiveSample> = None;
    let mut scene_sent = (f64::NAN, Instant::now());
    spawn_periodic("sampler", stop, hz, watchdog, move || {
        let Some((sample, errors)) = watched.sample() else {
            return;
        };
        for error in errors {
            log(&sink, sample.time, Level::Error, Source::Device, error);
        }
        let position = sample.platform.position;
        let moved = last.is_some() && position != scene_sent.0;
        let due = !sample.platform.moving || scene_sent.1.elapsed() >= SCENE_PERIOD;
        let scene = (moved && due).then(|| watched.scene()).flatten();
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

/// The simulated world's devices now, read straight from the world (a campaign's record,
/// with no device handles in between).
pub fn world_sample(w: &SimWorld) -> LiveSample {
    let arms = (0..w.rig().arms.len())
        .map(|a| {
            let s = w.arm_state(a);
            ArmStatus {
                joints: s.positions,
                motion: s.motion,
                fault: s.fault.map(|f| f.to_string()),
            }
        })
        .collect();
    let tools = [ToolKind::Gripper, ToolKind::Cutter].map(|k| w.tool_state(w.tool_arm(k)));
    LiveSample {
        time: w.time(),
        arms,
        tools,
        platform: w.platform_state(),
        peppers: (0..w.scene().peppers.len())
            .map(|i| w.pepper_pose(i))
            .collect(),
    }
}
