//! One simulated trial: a scene generated from the trial's seed, the harvester run on the
//! simulated devices until it is done, and every pepper judged from the simulator's ground truth
//! (the harvester's own records explain what it saw).

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use vader_core::hal::RgbdCamera;
use vader_core::harvest::{
    CameraPerceiver, CycleRecord, Event, Failure, HarvestOptions, Harvester, Outcome, Perceiver,
    Phase, PhaseTimes, Publisher, SetupError, Summary, SurveyViews,
};
use vader_core::perception::Segmentation;
use vader_core::perception::pose::PoseOptions;
use vader_core::robot::Rig;

use super::audit::{CandidateAudit, CandidateTally};
use super::hil_trial;
use super::map_truth::{CellTally, RodTally};
use super::noise::{NoiseModel, NoisyPerceiver};
use super::truth::{Oracles, TrueDepth, TruePlant, TruePose, TruthMasks, WithoutTruth};
use crate::onnx::{LoadError, load_models};
use crate::sim::render::RenderError;
use crate::sim::{
    CameraRig, HarvestEvent, Pacing, PepperState, Scene, SceneConfig, SceneError, SharedWorld,
    SimCameraDevice, SimConfig, SimError, SimWorld, WorldEvent, harvest_devices,
};

/// Where a trial's estimates come from.
#[derive(Debug, Clone, PartialEq)]
pub enum PerceptionMode {
    /// Ground truth with noise.
    Noise(NoiseModel),
    /// The real pipeline on rendered frames.
    Full {
        /// The segmentation model (ONNX).
        model: PathBuf,
        /// A peduncle model run on crops around each fruit, when the paper's pair is used.
        peduncle_model: Option<PathBuf>,
        /// The stages the simulator's truth stands in for ([`super::truth`]: measuring aids,
        /// none in the product).
        oracles: Oracles,
    },
}

/// Why a trial could not be run (a failed harvest is a result, not an error).
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    /// Its scene could not be generated.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// Its world could not be built.
    #[error(transparent)]
    World(#[from] SimError),
    /// The palm cameras' renderer could not be made.
    #[error("camera renderer: {0}")]
    Renderer(#[from] RenderError),
    /// A segmentation model did not load (the error names its file).
    #[error(transparent)]
    Model(#[from] LoadError),
    /// The harvester refused its devices or options.
    #[error(transparent)]
    Harvester(#[from] SetupError),
    /// A panic elsewhere left the simulated world or the camera renderer half-changed.
    #[error("the simulated {0} was left broken by a panic")]
    Poisoned(&'static str),
    /// The HIL rig did not serve the trial.
    #[error(transparent)]
    Hil(Box<hil_trial::ServeError>),
    /// A perception that reads the simulator's truth, asked of a trial through the HIL rig,
    /// whose harvester sees only what its cameras stream.
    #[error(
        "a trial through the HIL rig perceives through its cameras only: {0} reads the \
         simulator's truth"
    )]
    HilPerception(&'static str),
}

impl From<hil_trial::ServeError> for TrialError {
    fn from(error: hil_trial::ServeError) -> Self {
        TrialError::Hil(Box::new(error))
    }
}

/// What a trial's harvester drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrialDevices {
    /// The simulator's devices in process, on its unpaced clock; with its platform, or none
    /// (as a rig without a platform driver).
    InProcess {
        /// Whether the harvester may drive the platform.
        platform: bool,
    },
    /// The trial's world served by a HIL rig, driven through the real drivers in real time
    /// ([`super::hil_trial`]).
    HilRig,
}

/// What one worker thread keeps between trials: the renderer and the loaded models, made on
/// first use.
#[derive(Default)]
pub struct Worker {
    cameras: Option<Arc<Mutex<CameraRig>>>,
    segmentation: Option<Arc<Mutex<Segmentation>>>,
}

impl Worker {
    /// The renderer, made for `world` or reloaded with its scene.
    fn cameras(&mut self, world: &SimWorld) -> Result<Arc<Mutex<CameraRig>>, TrialError> {
        match &self.cameras {
            Some(c) => c
                .lock()
                .map_err(|_| TrialError::Poisoned("camera renderer"))?
                .reload(world),
            None => {
                let rig = CameraRig::new(world)?;
                self.cameras = Some(Arc::new(Mutex::new(rig)));
            }
        }
        Ok(self.cameras.clone().expect("made above"))
    }

    /// The models, loaded on first use.
    fn segmentation(
        &mut self,
        model: &Path,
        peduncle_model: Option<&Path>,
    ) -> Result<Arc<Mutex<Segmentation>>, TrialError> {
        if let Some(s) = &self.segmentation {
            return Ok(s.clone());
        }
        let segmentation = load_segmentation(model, peduncle_model)?;
        self.segmentation = Some(segmentation.clone());
        Ok(segmentation)
    }
}

/// The segmentation models, one thread each: `model` on the frame and, when given,
/// `peduncle_model` on a crop around each fruit (the paper's two-model set-up).
pub fn load_segmentation(
    model: &Path,
    peduncle_model: Option<&Path>,
) -> Result<Arc<Mutex<Segmentation>>, TrialError> {
    let models = load_models(model, peduncle_model, 1)?;
    Ok(Arc::new(Mutex::new(Segmentation::new(models))))
}

/// Everything a trial is built from, besides its seed.
#[derive(Clone)]
pub struct TrialSetup {
    /// The rig the trials run on.
    pub rig: Rig,
    /// How scenes are randomised.
    pub scene: SceneConfig,
    /// The simulator's settings.
    pub sim: SimConfig,
    /// The harvester's settings.
    pub harvest: HarvestOptions,
    /// The perception.
    pub perception: PerceptionMode,
    /// The scan's survey views on this rig, solved once for every trial.
    pub survey: SurveyViews,
    /// What the harvester drives.
    pub devices: TrialDevices,
}

impl TrialSetup {
    /// A setup, its survey views solved.
    pub fn new(
        rig: Rig,
        scene: SceneConfig,
        sim: SimConfig,
        harvest: HarvestOptions,
        perception: PerceptionMode,
    ) -> Self {
        let survey = harvest.survey_views(&rig);
        TrialSetup {
            rig,
            scene,
            sim,
            harvest,
            perception,
            survey,
            devices: TrialDevices::InProcess { platform: true },
        }
    }
}

/// One pepper's fate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PepperResult {
    /// Index in the scene.
    pub index: usize,
    /// Where it hung, in the row's frame (the platform frame where the platform started), m.
    pub centre: [f64; 3],
    /// Whether it ended in the bin.
    pub harvested: bool,
    /// Why not, when it did not.
    pub failure: Option<Failure>,
    /// What happened, in words.
    pub detail: String,
    /// The harvester's phase when its cycle for this pepper ended.
    pub phase: Option<Phase>,
    /// Harvested: where the time of all its attempts went.
    pub times: Option<PhaseTimes>,
    /// Attempts the harvester made at it (its cycles, less those that ended in a drive along
    /// the row to bring it within reach).
    #[serde(default)]
    pub attempts: usize,
    /// Each attempt's failure, in order (`None`: the attempt that harvested it).
    #[serde(default)]
    pub attempt_failures: Vec<Option<Failure>>,
    /// Looks at it from its pre-grasp views, over all attempts.
    #[serde(default)]
    pub looks: usize,
    /// Cuts the pre-cut look moved.
    #[serde(default)]
    pub corrections: usize,
    /// Times the harvester asked the operator for help with it.
    #[serde(default)]
    pub help_requests: usize,
}

impl PepperResult {
    /// Whether its first attempt harvested it.
    pub fn first_attempt(&self) -> bool {
        self.harvested && self.attempt_failures.first() == Some(&None)
    }
}

/// One trial's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// The trial's number in its campaign.
    pub trial: usize,
    /// The seed it replays from.
    pub seed: u64,
    /// Every pepper.
    pub peppers: Vec<PepperResult>,
    /// Cycles the harvester ran.
    pub cycles: usize,
    /// Simulated time, s.
    pub sim_time: f64,
    /// Wall-clock time of the whole trial, s.
    pub wall_time: f64,
    /// Why the harvester stopped.
    pub reason: String,
    /// Full perception: its candidate checks repeated against the true plant ([`super::audit`]).
    #[serde(default)]
    pub candidates: CandidateTally,
    /// Full perception: what the perceived plant's cells lie on ([`super::map_truth`]).
    #[serde(default)]
    pub cells: CellTally,
    /// Full perception: how much of the rods at peduncle tops lies on the true plant.
    #[serde(default)]
    pub rods: RodTally,
}

impl TrialRecord {
    /// The record with its wall-clock figures zeroed: what must replay identically.
    pub fn replayable(&self) -> TrialRecord {
        let mut r = self.clone();
        r.wall_time = 0.0;
        for p in &mut r.peppers {
            if let Some(t) = &mut p.times {
                t.perception_planning = 0.0;
            }
        }
        r
    }
}

/// Runs one trial with `seed` on `worker`'s renderer and models. `commands` reach the harvester
/// (a campaign sends nothing); `publisher` makes what it publishes to, given the trial's world
/// (an observer may look at it between events).
pub fn run_trial(
    setup: &TrialSetup,
    trial: usize,
    seed: u64,
    worker: &mut Worker,
    commands: Receiver<vader_core::harvest::Command>,
    publisher: impl FnOnce(&SharedWorld) -> Publisher,
) -> Result<(TrialRecord, Summary), TrialError> {
    let scene = Scene::generate(&setup.scene, seed)?;
    run_scene(setup, trial, seed, scene, worker, commands, publisher)
}

/// Runs one trial on `scene` (its noise drawn from `seed`), as [`run_trial`] does.
pub fn run_scene(
    setup: &TrialSetup,
    trial: usize,
    seed: u64,
    scene: Scene,
    worker: &mut Worker,
    commands: Receiver<vader_core::harvest::Command>,
    publisher: impl FnOnce(&SharedWorld) -> Publisher,
) -> Result<(TrialRecord, Summary), TrialError> {
    let began = Instant::now();
    let world = SimWorld::new(setup.rig.clone(), scene, setup.sim.clone())?;
    let (world, hil) = match setup.devices {
        TrialDevices::InProcess { .. } => (Arc::new(Mutex::new(world)), None),
        TrialDevices::HilRig => {
            let (hil, rigging) = hil_trial::serve(world, &setup.rig)?;
            (hil.world(), Some((hil, rigging)))
        }
    };
    let audit = Arc::new(Mutex::new(Audit {
        candidates: CandidateAudit::new(setup.rig.clone(), setup.harvest.grasp, setup.harvest.ik),
        cells: CellTally::default(),
        rods: RodTally::default(),
    }));
    let publish = audited(
        publisher(&world),
        world.clone(),
        matches!(setup.perception, PerceptionMode::Full { .. }).then(|| audit.clone()),
    );
    let perceiver: Box<dyn Perceiver> = match (&setup.perception, &hil) {
        (PerceptionMode::Noise(_), Some(_)) => return Err(TrialError::HilPerception("noise")),
        (PerceptionMode::Full { oracles, .. }, Some(_)) if oracles.any() => {
            return Err(TrialError::HilPerception("the truth ladder"));
        }
        (PerceptionMode::Noise(noise), None) => {
            Box::new(NoisyPerceiver::new(world.clone(), *noise, seed))
        }
        (
            PerceptionMode::Full {
                model,
                peduncle_model,
                oracles,
            },
            _,
        ) => {
            let segmentation = worker.segmentation(model, peduncle_model.as_deref())?;
            let devices: Vec<Box<dyn RgbdCamera>> = match &hil {
                Some((_, rigging)) => (0..setup.rig.arms.len())
                    .filter_map(|arm| rigging.camera(arm))
                    .map(|camera| Box::new(camera) as Box<dyn RgbdCamera>)
                    .collect(),
                None => {
                    let rig = {
                        let w = world.lock().map_err(|_| TrialError::Poisoned("world"))?;
                        worker.cameras(&w)?
                    };
                    (0..setup.rig.arms.len())
                        .map(|arm| {
                            Box::new(SimCameraDevice::new(world.clone(), rig.clone(), arm))
                                as Box<dyn RgbdCamera>
                        })
                        .collect()
                }
            };
            full_perceiver(devices, segmentation, *oracles, &world, &setup.rig)
        }
    };
    let devices = match &hil {
        Some((_, rigging)) => rigging.harvest_devices(),
        None => {
            let mut devices = harvest_devices(&world, Pacing::Unpaced);
            if setup.devices == (TrialDevices::InProcess { platform: false }) {
                devices.platform = None;
            }
            devices
        }
    };
    // The harvester's clock against the world's: a wall clock starts when its rigging opens.
    // (Read apart: the simulator's clock locks the world itself.)
    let harvester_time = devices.clock.now();
    let world_time = world
        .lock()
        .map_err(|_| TrialError::Poisoned("world"))?
        .time();
    let clock_offset = world_time - harvester_time;
    let harvester = Harvester::new(
        setup.rig.clone(),
        devices,
        perceiver,
        setup.harvest.clone(),
        commands,
        publish,
    )?
    .with_survey(setup.survey.clone());
    let summary = harvester.run();
    let world = world.lock().map_err(|_| TrialError::Poisoned("world"))?;
    let audited = audit
        .lock()
        .map_err(|_| TrialError::Poisoned("candidate audit"))?;
    let record = TrialRecord {
        trial,
        seed,
        peppers: judge(
            &world,
            &on_world_clock(&summary, clock_offset),
            setup.harvest.same_pepper,
        ),
        cycles: summary.cycles.len(),
        sim_time: world.time(),
        wall_time: began.elapsed().as_secs_f64(),
        reason: summary.reason.clone(),
        candidates: audited.candidates.tally(),
        cells: audited.cells,
        rods: audited.rods,
    };
    Ok((record, summary))
}

/// The real pipeline on `cameras` with `segmentation`, the stages `oracles` names stood in for
/// by `world`'s truth. Without oracles (the product) the cameras' frames lose their labels
/// before the pipeline sees them; the mask oracles alone keep them, to read them after the
/// camera.
fn full_perceiver(
    cameras: Vec<Box<dyn RgbdCamera>>,
    segmentation: Arc<Mutex<Segmentation>>,
    oracles: Oracles,
    world: &SharedWorld,
    rig: &Rig,
) -> Box<dyn Perceiver> {
    let camera_config = &rig.config.camera;
    let cameras = cameras
        .into_iter()
        .map(|c| match oracles.depth {
            true => Box::new(TrueDepth::new(c, camera_config)) as Box<dyn RgbdCamera>,
            false => c,
        })
        .map(|c| match oracles.reads_labels() {
            true => c,
            false => Box::new(WithoutTruth(c)) as Box<dyn RgbdCamera>,
        })
        .collect();
    let options = PoseOptions::default();
    let mut perceiver: Box<dyn Perceiver> = match oracles.reads_labels() {
        true => Box::new(CameraPerceiver::new(
            cameras,
            TruthMasks::new(
                Box::new(segmentation),
                oracles.fruit_masks,
                oracles.peduncle_masks,
                oracles.stem_masks,
            ),
            options,
        )),
        false => Box::new(CameraPerceiver::new(cameras, segmentation, options)),
    };
    if oracles.coarse_pose || oracles.fine_pose {
        perceiver = Box::new(TruePose::new(
            perceiver,
            world.clone(),
            oracles.coarse_pose,
            oracles.fine_pose,
        ));
    }
    if oracles.plant {
        perceiver = Box::new(TruePlant::new(perceiver, world.clone()));
    }
    perceiver
}

/// `summary` with its cycles' spans moved `offset` s, onto the world's clock the judge reads
/// its events on.
fn on_world_clock(summary: &Summary, offset: f64) -> Summary {
    let mut moved = summary.clone();
    for cycle in &mut moved.cycles {
        cycle.span = (cycle.span.0 + offset, cycle.span.1 + offset);
    }
    moved
}

/// A full-perception trial's measures of its perceived plant against the truth.
struct Audit {
    candidates: CandidateAudit,
    cells: CellTally,
    rods: RodTally,
}

/// `publish`, with every candidate check and every published map shown to `audit` first (when
/// there is one) together with `world`'s scene at the time.
fn audited(
    mut publish: Publisher,
    world: SharedWorld,
    audit: Option<Arc<Mutex<Audit>>>,
) -> Publisher {
    let Some(audit) = audit else {
        return publish;
    };
    Box::new(move |event| {
        if matches!(
            event,
            Event::Candidates { .. } | Event::Plant { .. } | Event::Branches { .. }
        ) {
            let world = world.lock().unwrap_or_else(|p| p.into_inner());
            let mut audit = audit.lock().unwrap_or_else(|p| p.into_inner());
            audit
                .candidates
                .observe(event, &world.scene().rigid_plant());
            audit.cells.observe(event, world.scene());
            audit.rods.observe(event, world.scene());
        }
        publish(event)
    })
}

/// A trial run by itself: no commands, no observer.
pub fn run_alone(
    setup: &TrialSetup,
    trial: usize,
    seed: u64,
    worker: &mut Worker,
) -> Result<TrialRecord, TrialError> {
    run_watched(setup, trial, seed, worker, &unwatched)
}

/// Makes the publisher of a campaign's trial (its number, its seed, its world).
pub type Watch<'a> = dyn Fn(usize, u64, &SharedWorld) -> Publisher + Sync + 'a;

/// The publisher of an unwatched trial: it drops every event.
pub fn unwatched(_trial: usize, _seed: u64, _world: &SharedWorld) -> Publisher {
    Box::new(|_| {})
}

/// A trial without commands whose events go where `watch` says.
pub fn run_watched(
    setup: &TrialSetup,
    trial: usize,
    seed: u64,
    worker: &mut Worker,
    watch: &Watch<'_>,
) -> Result<TrialRecord, TrialError> {
    let (_commands, receiver) = channel();
    run_trial(setup, trial, seed, worker, receiver, |world| {
        watch(trial, seed, world)
    })
    .map(|(r, _)| r)
}

/// The physical failure the world recorded for pepper `i` during `cycle`, first one first.
fn physical_failure(world: &SimWorld, i: usize, cycle: &CycleRecord) -> Option<(Failure, String)> {
    let (from, to) = cycle.span;
    world
        .events()
        .iter()
        .filter(|(t, _)| *t >= from - 1e-9 && *t <= to + 1e-9)
        .find_map(|(_, event)| match event {
            WorldEvent::Collision { arm, fault } => Some((
                Failure::Collision,
                format!("{}: {fault}", world.rig().arms[*arm].name),
            )),
            WorldEvent::Harvest(HarvestEvent::GraspMissed { nearest, distance })
                if *nearest == Some(i) =>
            {
                Some((
                    Failure::GraspFailure,
                    format!(
                        "the gripper closed {:.0} mm from the fruit centre",
                        distance * 1e3
                    ),
                ))
            }
            WorldEvent::Harvest(HarvestEvent::Slipped { pepper }) if *pepper == i => Some((
                Failure::GraspFailure,
                "the fruit slipped out of the gripper".into(),
            )),
            WorldEvent::Harvest(HarvestEvent::CutMissed { nearest, offset })
                if *nearest == Some(i) =>
            {
                Some((
                    Failure::CutterOffset,
                    format!("the blades closed {:.0} mm from the peduncle", offset * 1e3),
                ))
            }
            WorldEvent::Harvest(HarvestEvent::Dropped { pepper }) if *pepper == i => {
                Some((Failure::Dropped, "the fruit fell outside the bin".into()))
            }
            _ => None,
        })
}

/// Every pepper's fate from the simulator's truth. Each cycle belongs to the pepper nearest its
/// target (each an attempt at it); a pepper's failure is the first physical failure of its last
/// cycle, else what the harvester reported; a harvested pepper's times are all its cycles'; a pepper without a cycle was skipped (within `same` m of a skipped
/// estimate) or never detected. Positions are compared, and reported, in the row's frame (the
/// platform frame where the platform started), as the platform may have driven.
pub fn judge(world: &SimWorld, summary: &Summary, same: f64) -> Vec<PepperResult> {
    let in_row = |p: &Point3<f64>, row: f64| p + Vector3::y() * row;
    let now = world.platform_state().position;
    let peppers: Vec<Point3<f64>> = world
        .scene()
        .peppers
        .iter()
        .map(|p| in_row(&p.centre(), now))
        .collect();
    let owner = |centre: &Point3<f64>| {
        (0..peppers.len()).min_by(|&a, &b| {
            let d = |k: usize| (peppers[k] - centre).norm();
            d(a).total_cmp(&d(b))
        })
    };
    peppers
        .iter()
        .enumerate()
        .map(|(i, &centre)| {
            let mine: Vec<&CycleRecord> = summary
                .cycles
                .iter()
                .filter(|c| owner(&in_row(&c.target.centre, c.row)) == Some(i))
                .collect();
            let harvested = matches!(world.pepper_states()[i], PepperState::Harvested { .. });
            // What ended one cycle: what the world saw, else what the harvester reported.
            let ended = |cycle: &CycleRecord| {
                physical_failure(world, i, cycle).unwrap_or_else(|| match &cycle.outcome {
                    Outcome::Failed { failure, detail } => (*failure, detail.clone()),
                    Outcome::Completed => (
                        Failure::GraspFailure,
                        "every step ran but the fruit is not in the bin".into(),
                    ),
                })
            };
            let (failure, detail) = if harvested {
                (None, "in the bin".to_string())
            } else if let Some(last) = mine.last() {
                let (failure, detail) = ended(last);
                let asked = summary
                    .help
                    .iter()
                    .any(|h| owner(&in_row(&h.centre, h.row)) == Some(i));
                let detail = if asked {
                    format!("skipped after {} attempts; the last: {detail}", mine.len())
                } else {
                    detail
                };
                (Some(failure), detail)
            } else if let Some(s) = summary
                .skipped
                .iter()
                .find(|s| (in_row(&s.centre, s.row) - centre).norm() < same)
            {
                (Some(s.failure), s.detail.clone())
            } else {
                (Some(Failure::NotDetected), "never estimated".into())
            };
            // Attempts as the harvester counted them: a cycle whose grasp and cut could not be
            // planned where the platform stood, followed by a drive, is not one. Of the cycles
            // of one attempt the last tells how it ended: every attempt before the last failed
            // (the pepper was tried again); the last one harvested it, or failed as above.
            let attempts = mine.iter().map(|c| c.attempt).max().unwrap_or(0);
            let attempt_failures = (1..=attempts)
                .filter_map(|n| {
                    let k = mine.iter().rposition(|c| c.attempt == n)?;
                    Some(match (k + 1 == mine.len(), harvested) {
                        (true, true) => None,
                        _ => Some(ended(mine[k]).0),
                    })
                })
                .collect();
            let times = harvested
                .then(|| mine.iter().map(|c| c.times).reduce(|all, t| all.plus(&t)))
                .flatten();
            PepperResult {
                index: i,
                centre: [centre.x, centre.y, centre.z],
                harvested,
                failure,
                detail,
                phase: mine.last().map(|c| c.last_phase),
                times,
                attempts,
                attempt_failures,
                looks: mine.iter().map(|c| c.looks).sum(),
                corrections: mine.iter().filter(|c| c.corrected).count(),
                help_requests: summary
                    .help
                    .iter()
                    .filter(|h| owner(&in_row(&h.centre, h.row)) == Some(i))
                    .count(),
            }
        })
        .collect()
}
