//! `vader sim --trials N --record FILE.mcap`: a headless campaign recorded as the console
//! records a session. Each trial's scene, events and device states are kept while it runs (the
//! devices sampled at each event, and every [`DEVICE_PERIOD`] of simulated time while they
//! change, so arms move smoothly in review), then written in trial order, laid end to end on
//! the file's clock, each trial opened by an [`Update::Trial`]: `vader review` replays the
//! campaign trial by trial (a jump mark on each), `vader export` takes its frames and harvest
//! metrics.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::{Arc, Mutex, PoisonError};

use anyhow::Result;
use vader_core::harvest::Publisher;
use vader_core::record::RecorderStats;
use vader_core::record::channels::LOG;
use vader_core::robot::Rig;
use vader_drivers::sim::SharedWorld;
use vader_drivers::sim::campaign::TrialRecord;
use vader_record::{Mirror, Recorder};

use vader_ui::flow::{Level, LogEntry, Source, TrialStart, Update};

use crate::console::recording::{Clock, log_line, record};
use crate::console::session::world_sample;

/// The pause between one trial's end and the next one's start on the file's clock, s.
const GAP: f64 = 1.0;

/// How often a trial's devices are sampled, simulated s (the console's 20 Hz).
pub const DEVICE_PERIOD: f64 = 0.05;

/// A trial's updates so far.
type Buffer = Arc<Mutex<Vec<Update>>>;

/// The trials finished but not yet written (an earlier one still runs).
#[derive(Default)]
struct Order {
    /// The next trial to write.
    next: usize,
    /// Where it starts on the file's clock, s.
    start: f64,
    ready: BTreeMap<usize, (TrialRecord, Vec<Update>)>,
}

/// A campaign being recorded.
pub struct CampaignRecording {
    recorder: Recorder,
    rig: Arc<Rig>,
    running: Mutex<HashMap<usize, Buffer>>,
    order: Mutex<Order>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl CampaignRecording {
    /// Starts recording the campaign of `rig`: into `path` when given, and to `mirror` (the
    /// live server) when given.
    pub fn start(
        path: Option<&Path>,
        mirror: Option<Mirror>,
        rig: &Rig,
    ) -> Result<CampaignRecording> {
        Ok(CampaignRecording {
            recorder: Recorder::start(path, true, mirror)?,
            rig: Arc::new(rig.clone()),
            running: Mutex::new(HashMap::new()),
            order: Mutex::new(Order::default()),
        })
    }

    /// The publisher of trial `trial` (seed `seed`) on `world`: it keeps the trial's scene,
    /// every event and the devices as they were at it, and has the world report its devices
    /// every [`DEVICE_PERIOD`] as it steps (when they changed).
    pub fn publisher(&self, trial: usize, seed: u64, world: &SharedWorld) -> Publisher {
        let buffer: Buffer = Arc::default();
        {
            let mut w = lock(world);
            let first = world_sample(&w);
            let mut b = lock(&buffer);
            b.push(Update::Trial(TrialStart {
                index: trial,
                seed,
                start: 0.0,
            }));
            b.push(Update::Scene(Arc::new(w.scene().clone())));
            b.push(Update::Live(first.clone()));
            let (sampled, mut last) = (buffer.clone(), first);
            w.observe(DEVICE_PERIOD, move |w| {
                let now = world_sample(w);
                if !last.same_but_time(&now) {
                    last = now.clone();
                    lock(&sampled).push(Update::Live(now));
                }
            });
        }
        lock(&self.running).insert(trial, buffer.clone());
        let world = world.clone();
        Box::new(move |event| {
            let mut b = lock(&buffer);
            b.push(Update::Harvest(event.clone()));
            // The harvester publishes between device calls; if the world is busy all the same,
            // this event goes without a sample.
            if let Ok(w) = world.try_lock() {
                b.push(Update::Live(world_sample(&w)));
            }
        })
    }

    /// Trial `record.trial` is over: it is written once every earlier one is.
    pub fn finished(&self, record: &TrialRecord) {
        let Some(buffer) = lock(&self.running).remove(&record.trial) else {
            return;
        };
        let updates = std::mem::take(&mut *lock(&buffer));
        let mut order = lock(&self.order);
        order.ready.insert(record.trial, (record.clone(), updates));
        loop {
            let next = order.next;
            let Some((record, updates)) = order.ready.remove(&next) else {
                break;
            };
            let start = order.start;
            self.write(&record, updates, start);
            order.next += 1;
            order.start = start + record.sim_time + GAP;
        }
    }

    fn write(&self, trial: &TrialRecord, updates: Vec<Update>, start: f64) {
        let mut clock = Clock {
            shift: start,
            ..Clock::default()
        };
        for mut update in updates {
            if let Update::Trial(t) = &mut update {
                t.start = start;
            }
            record(&self.recorder, &self.rig, &mut clock, &update);
        }
        let harvested = trial.peppers.iter().filter(|p| p.failure.is_none()).count();
        let entry = LogEntry {
            at: trial.sim_time,
            level: Level::Info,
            source: Source::Harvester,
            text: format!(
                "trial {} (seed {}): {harvested} of {} harvested; {}",
                trial.trial,
                trial.seed,
                trial.peppers.len(),
                trial.reason
            ),
        };
        let at = start + entry.at;
        self.recorder.record_foxglove(&LOG, at, &log_line(&entry));
        record(&self.recorder, &self.rig, &mut clock, &Update::Log(entry));
    }

    /// Writes what is left and closes the file.
    pub fn close(self) -> RecorderStats {
        self.recorder.close()
    }

    /// Where it records (none: only to the live server).
    pub fn path(&self) -> Option<&Path> {
        self.recorder.path()
    }
}
