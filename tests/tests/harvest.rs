//! The harvest loop end to end on the simulator: a whole scene harvested, every operator
//! command in every phase (taken or refused as specified, the arms ending where they should),
//! the e-stop's latch, the approval gates, a failed trial replaying identically, and the
//! harvest that does not give up: looks again, the closed-loop cut, retries and the
//! operator's help.

use std::sync::mpsc::{Sender, channel};
use std::sync::{Arc, Mutex};

use nalgebra::Vector3;
use vader_core::grasp::ToolRole;
use vader_core::hal::ToolKind;
use vader_core::harvest::{
    Command, Event, Failure, Gates, HarvestOptions, Harvester, HelpAnswer, Outcome, Perceiver,
    Perception, PerceptionError, Phase, Refusal, SetupError, Stage, Summary, admissible,
};
use vader_core::perception::pose::{EstimateSource, ImplausibleFit, PepperEstimate};
use vader_core::plant::PlantError;
use vader_core::robot::rig::WorkspaceConfig;
use vader_drivers::sim::campaign::{
    NoiseModel, NoisyPerceiver, PepperResult, PerceptionMode, TrialSetup, judge, run_alone,
    trial_seed,
};
use vader_drivers::sim::{
    Pacing, Scene, SceneConfig, SharedWorld, SimConfig, SimWorld, harvest_devices,
};

use vader_testkit::rig;

/// Peppers in the middle of the workspace, gently tilted: every one harvestable.
fn easy_scene(peppers: usize, seed: u64) -> Scene {
    let config = SceneConfig {
        peppers,
        region: WorkspaceConfig {
            min: [0.84, 0.12, 0.38],
            max: [0.94, 0.38, 0.52],
        },
        max_tilt: 0.2,
        min_separation: 0.12,
        ..SceneConfig::default()
    };
    Scene::generate(&config, seed).unwrap()
}

/// One pepper at the gripper's end of the row, beyond the cutter's reach from where the
/// platform starts.
fn row_end_scene(seed: u64) -> Scene {
    let config = SceneConfig {
        peppers: 1,
        region: WorkspaceConfig {
            min: [0.98, 0.0, 0.45],
            max: [1.03, 0.03, 0.52],
        },
        max_tilt: 0.2,
        ..SceneConfig::default()
    };
    Scene::generate(&config, seed).unwrap()
}

/// What a run left behind.
struct Run {
    summary: Summary,
    peppers: Vec<PepperResult>,
    events: Vec<Event>,
    /// Whether every arm ended at home, at rest, with both tools open.
    parked: bool,
    /// Where the platform ended along the row, m.
    row: f64,
}

impl Run {
    fn transitions(&self) -> Vec<(Phase, Phase)> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::Transition { from, to, .. } => Some((*from, *to)),
                _ => None,
            })
            .collect()
    }

    fn entered(&self, phase: Phase) -> usize {
        self.transitions()
            .iter()
            .filter(|(_, to)| *to == phase)
            .count()
    }

    /// Every command answered, with the phase it was judged in and whether a target was held.
    fn answers(&self) -> Vec<(Phase, bool, Command, Result<(), Refusal>)> {
        let (mut phase, mut target) = (Phase::Home, false);
        let mut out = Vec::new();
        for e in &self.events {
            match e {
                Event::Transition { to, .. } => phase = *to,
                Event::Target { .. } => target = true,
                Event::Cycle(_) => target = false,
                Event::Command {
                    command, result, ..
                } => out.push((phase, target, *command, *result)),
                _ => {}
            }
        }
        out
    }
}

/// Runs the harvester on `scene` with `options`; `react` sees every event (with the world, as
/// it is when the event is published) and may send commands.
fn run(
    scene: Scene,
    options: HarvestOptions,
    react: impl FnMut(&Event, &SimWorld, &Sender<Command>) + Send + 'static,
) -> Run {
    run_seeing(scene, options, NoiseModel::default(), react)
}

/// [`run`] with perception of `noise`.
fn run_seeing(
    scene: Scene,
    options: HarvestOptions,
    noise: NoiseModel,
    react: impl FnMut(&Event, &SimWorld, &Sender<Command>) + Send + 'static,
) -> Run {
    run_with(
        scene,
        options,
        |world| Box::new(NoisyPerceiver::new(world, noise, 7)),
        react,
    )
}

/// [`run`] with the perceiver `perceiver` makes on the trial's world.
fn run_with(
    scene: Scene,
    options: HarvestOptions,
    perceiver: impl FnOnce(SharedWorld) -> Box<dyn Perceiver>,
    react: impl FnMut(&Event, &SimWorld, &Sender<Command>) + Send + 'static,
) -> Run {
    run_rigged(scene, options, perceiver, react, true)
}

/// [`run_with`], the harvester given the simulated platform or (an all-real rig without a
/// platform driver) none.
fn run_rigged(
    scene: Scene,
    options: HarvestOptions,
    perceiver: impl FnOnce(SharedWorld) -> Box<dyn Perceiver>,
    mut react: impl FnMut(&Event, &SimWorld, &Sender<Command>) + Send + 'static,
    platform: bool,
) -> Run {
    let rig = rig();
    let world: SharedWorld = Arc::new(Mutex::new(
        SimWorld::new(rig.clone(), scene, SimConfig::default()).unwrap(),
    ));
    let (commands, receiver) = channel();
    let log = Arc::new(Mutex::new(Vec::new()));
    let (w, l) = (world.clone(), log.clone());
    let publish = Box::new(move |e: &Event| {
        l.lock().unwrap().push(e.clone());
        react(e, &w.lock().unwrap(), &commands);
    });
    let mut devices = harvest_devices(&world, Pacing::Unpaced);
    if !platform {
        devices.platform = None;
    }
    let perceiver = perceiver(world.clone());
    let summary = Harvester::new(
        rig.clone(),
        devices,
        perceiver,
        options.clone(),
        receiver,
        publish,
    )
    .unwrap()
    .run();
    let w = world.lock().unwrap();
    let parked = (0..rig.arms.len()).all(|a| {
        let s = w.arm_state(a);
        (s.positions - rig.arms[a].home).amax() < 1e-3 && s.velocities.amax() < 1e-9
    }) && [ToolKind::Gripper, ToolKind::Cutter]
        .iter()
        .all(|k| w.tool_state(w.tool_arm(*k)).open_percent > 99.0);
    let peppers = judge(&w, &summary, options.same_pepper);
    let events = log.lock().unwrap().clone();
    Run {
        summary,
        peppers,
        events,
        parked,
        row: w.platform_state().position,
    }
}

fn harvested(run: &Run) -> usize {
    run.peppers.iter().filter(|p| p.harvested).count()
}

#[test]
fn a_three_pepper_scene_ends_with_every_pepper_in_the_bin() {
    let run = run(easy_scene(3, 5), HarvestOptions::default(), |_, _, _| {});
    for p in &run.peppers {
        assert!(
            p.harvested,
            "pepper {}: {:?} {}",
            p.index, p.failure, p.detail
        );
    }
    assert_eq!(run.summary.cycles.len(), 3);
    assert!(
        run.summary
            .cycles
            .iter()
            .all(|c| c.outcome == Outcome::Completed)
    );
    assert!(run.parked, "the arms end at home with the tools open");
    // Every transition is published with a reason, and the run ends in Done.
    assert!(run.events.iter().all(|e| match e {
        Event::Transition { reason, .. } => !reason.is_empty(),
        _ => true,
    }));
    assert_eq!(run.transitions().last().map(|t| t.1), Some(Phase::Done));
}

#[test]
fn commands_that_make_no_sense_are_refused_in_every_phase_and_change_nothing() {
    let run = run(easy_scene(1, 1), HarvestOptions::default(), |e, _, tx| {
        if let Event::Transition { to, .. } = e {
            // Whatever the phase, these are refused unless it awaits them.
            let senseless = [
                Command::Approve,
                Command::Reject,
                Command::Resume,
                Command::Release,
                Command::ResetEStop,
            ];
            if *to != Phase::Done {
                for c in senseless {
                    tx.send(c).unwrap();
                }
            }
        }
    });
    let answers = run.answers();
    assert!(answers.len() >= 5 * 10, "{} answers", answers.len());
    for (phase, target, command, result) in &answers {
        assert_eq!(
            *result,
            admissible(*phase, *target, *command),
            "{command} in {phase}"
        );
        assert!(result.is_err(), "{command} in {phase} was taken");
    }
    assert_eq!(harvested(&run), 1, "the harvest went on undisturbed");
    assert!(run.parked);
}

#[test]
fn a_pause_in_every_phase_stops_the_arms_and_resume_goes_on() {
    let run = run(easy_scene(1, 1), HarvestOptions::default(), |e, _, tx| {
        if let Event::Transition { from, to, .. } = e {
            match (from, to) {
                // Braking has begun; resuming replans from wherever the arms stop.
                (_, Phase::Paused) => tx.send(Command::Resume).unwrap(),
                // Back from a pause, or finished: no new pause.
                (Phase::Paused, _) | (_, Phase::Done) => {}
                _ => tx.send(Command::Pause).unwrap(),
            }
        }
    });
    let answers = run.answers();
    let pauses: Vec<_> = answers.iter().filter(|a| a.2 == Command::Pause).collect();
    assert!(pauses.len() >= 10, "{} pauses", pauses.len());
    for (phase, target, command, result) in &answers {
        assert_eq!(
            *result,
            admissible(*phase, *target, *command),
            "{command} in {phase}"
        );
    }
    let taken = pauses.iter().filter(|a| a.3.is_ok()).count();
    assert_eq!(run.entered(Phase::Paused), taken);
    // Every pause was left for the phase it interrupted.
    let t = run.transitions();
    for w in t.windows(2) {
        if w[0].1 == Phase::Paused {
            assert_eq!(w[1].1, w[0].0, "resumed into the phase it paused");
        }
    }
    assert_eq!(harvested(&run), 1, "paused everywhere, still harvested");
    assert!(run.parked);
}

/// The phases that work on a target, in order: pre-grasp to storage, then the return home.
fn target_phases() -> Vec<Phase> {
    let at = |p: Phase| Phase::ALL.iter().position(|q| *q == p).unwrap();
    Phase::ALL[at(Phase::PreGrasp)..=at(Phase::Store)]
        .iter()
        .copied()
        .chain([Phase::Home])
        .collect()
}

/// Sends `command` once: on the first entry into `phase`, after a target was chosen for the
/// target phases (so `Phase::Home` is the return home after storage).
fn once_in(
    phase: Phase,
    command: Command,
) -> impl FnMut(&Event, &SimWorld, &Sender<Command>) + Send + 'static {
    let needs_target = target_phases().contains(&phase);
    let (mut target, mut sent) = (false, false);
    move |e, _, tx| match e {
        Event::Target { .. } => target = true,
        Event::Transition { to, .. } if *to == phase && (target || !needs_target) && !sent => {
            sent = true;
            tx.send(command).unwrap();
        }
        _ => {}
    }
}

#[test]
fn an_abort_in_every_target_phase_gives_the_target_up_and_parks_the_arms() {
    for phase in target_phases() {
        let run = run(
            easy_scene(1, 1),
            HarvestOptions::default(),
            once_in(phase, Command::Abort),
        );
        let answers = run.answers();
        let abort = answers
            .iter()
            .find(|a| a.2 == Command::Abort)
            .expect("answered");
        assert!(abort.3.is_ok(), "abort in {phase}: {:?}", abort.3);
        assert_eq!(run.entered(Phase::Aborting), 1, "abort in {phase}");
        let cycle = &run.summary.cycles[0];
        assert_eq!(
            cycle.outcome,
            Outcome::Failed {
                failure: Failure::Operator,
                detail: "aborted by the operator".into()
            },
            "abort in {phase}"
        );
        assert_eq!(run.summary.cycles.len(), 1, "the target is not tried again");
        assert!(run.parked, "abort in {phase}: arms home, tools open");
        // Before the fruit is over the bin, an abort loses it.
        if !matches!(phase, Phase::Store | Phase::Home) {
            assert!(!run.peppers[0].harvested, "abort in {phase}");
        }
    }
}

#[test]
fn a_take_over_in_every_phase_stops_autonomy_until_release_then_harvests_from_home() {
    let phases = [Phase::Scan, Phase::Select]
        .into_iter()
        .chain(target_phases());
    for phase in phases {
        let mut take_over = once_in(phase, Command::TakeOver);
        let run = run(
            easy_scene(1, 1),
            HarvestOptions::default(),
            move |e, world, tx| {
                if let Event::Transition {
                    to: Phase::TakenOver,
                    ..
                } = e
                {
                    // Autonomy has let go: the arms only brake (nothing new is commanded) until
                    // the operator releases them.
                    tx.send(Command::Pause).unwrap();
                    tx.send(Command::Release).unwrap();
                }
                take_over(e, world, tx);
            },
        );
        let answers = run.answers();
        let take = answers
            .iter()
            .find(|a| a.2 == Command::TakeOver)
            .expect("answered");
        assert!(take.3.is_ok(), "take over in {phase}: {:?}", take.3);
        let pause = answers
            .iter()
            .find(|a| a.2 == Command::Pause)
            .expect("answered");
        assert_eq!(pause.0, Phase::TakenOver);
        assert!(pause.3.is_err(), "in teleop the harvester takes no pause");
        assert_eq!(run.entered(Phase::TakenOver), 1);
        // Released, it starts again from home and harvests the pepper.
        let t = run.transitions();
        let back = t.iter().position(|x| x.0 == Phase::TakenOver).unwrap();
        assert_eq!(
            t[back].1,
            Phase::Home,
            "take over in {phase}: resumes from home"
        );
        assert_eq!(
            harvested(&run),
            1,
            "take over in {phase}: {} {:?}",
            run.summary.reason,
            run.transitions()
        );
        assert!(run.parked);
    }
}

#[test]
fn the_e_stop_latches_until_reset_in_every_phase() {
    let phases = [Phase::Scan].into_iter().chain(target_phases());
    for phase in phases {
        let mut e_stop = once_in(phase, Command::EStop);
        let stopped_at = Arc::new(Mutex::new(None));
        let s = stopped_at.clone();
        let run = run(
            easy_scene(1, 1),
            HarvestOptions::default(),
            move |e, world, tx| {
                match e {
                    Event::Transition {
                        to: Phase::EStopped,
                        at,
                        ..
                    } => {
                        *s.lock().unwrap() = Some(*at);
                        for c in [
                            Command::Resume,
                            Command::Pause,
                            Command::Abort,
                            Command::TakeOver,
                            Command::Release,
                            Command::EStop,
                        ] {
                            tx.send(c).unwrap();
                        }
                        // The reset comes later: the harvester waits, latched, meanwhile.
                        let tx = tx.clone();
                        std::thread::spawn(move || {
                            std::thread::sleep(std::time::Duration::from_millis(50));
                            tx.send(Command::ResetEStop).unwrap();
                        });
                    }
                    Event::Command {
                        command: Command::ResetEStop,
                        at,
                        ..
                    } => {
                        let since = s.lock().unwrap().expect("stopped first");
                        assert!(*at > since, "time passed while latched");
                        // Stopped dead while latched.
                        for a in 0..2 {
                            assert!(world.arm_state(a).velocities.amax() < 1e-9);
                        }
                    }
                    _ => {}
                }
                e_stop(e, world, tx);
            },
        );
        let answers = run.answers();
        let latched: Vec<_> = answers.iter().filter(|a| a.0 == Phase::EStopped).collect();
        assert_eq!(latched.len(), 7, "e-stop in {phase}: {latched:?}");
        for (_, _, command, result) in &latched {
            match command {
                Command::ResetEStop => assert!(result.is_ok()),
                Command::EStop => {
                    assert_eq!(result, &Err(Refusal::EStopAlreadyLatched))
                }
                _ => assert_eq!(result, &Err(Refusal::EStopLatched)),
            }
        }
        // Nothing moved on while latched: the phase after the e-stop is the one after reset.
        let t = run.transitions();
        let i = t.iter().position(|x| x.1 == Phase::EStopped).unwrap();
        assert_eq!(t[i + 1].0, Phase::EStopped);
        assert_eq!(
            harvested(&run),
            1,
            "e-stop in {phase}: harvested after the reset"
        );
        assert!(run.parked);
    }
}

#[test]
fn targets_and_plans_wait_for_approval_and_a_rejection_gives_up_the_target() {
    for gates in [Gates::Targets, Gates::Plans] {
        let options = HarvestOptions {
            gates,
            ..HarvestOptions::default()
        };
        let approved = run(easy_scene(1, 1), options.clone(), |e, _, tx| {
            if let Event::AwaitingApproval { .. } = e {
                tx.send(Command::Approve).unwrap();
            }
        });
        assert_eq!(harvested(&approved), 1, "{gates:?}: approved, harvested");
        assert!(approved.entered(Phase::AwaitingApproval) >= 1);
        let rejected = run(easy_scene(1, 1), options, |e, _, tx| {
            if let Event::AwaitingApproval { .. } = e {
                tx.send(Command::Reject).unwrap();
            }
        });
        assert_eq!(harvested(&rejected), 0, "{gates:?}: rejected");
        assert_eq!(rejected.peppers[0].failure, Some(Failure::Operator));
        assert!(rejected.parked);
        if gates == Gates::Targets {
            // A rejected target is never approached.
            assert_eq!(rejected.entered(Phase::PreGrasp), 0);
        }
    }
}

#[test]
fn a_failed_trial_replays_identically_from_its_seed() {
    let setup = TrialSetup::new(
        rig(),
        SceneConfig {
            peppers: 1,
            ..SceneConfig::default()
        },
        SimConfig::default(),
        HarvestOptions {
            help_timeout: Some(0.0),
            ..HarvestOptions::default()
        },
        PerceptionMode::Noise(NoiseModel::default()),
    );
    let mut worker = Default::default();
    let failed = (0..40)
        .map(|i| run_alone(&setup, i, trial_seed(7, i), &mut worker).unwrap())
        .find(|r| r.peppers.iter().any(|p| !p.harvested))
        .expect("some trial of 40 fails");
    let again = run_alone(&setup, failed.trial, failed.seed, &mut worker).unwrap();
    assert_eq!(again.replayable(), failed.replayable());
    assert!(again.peppers[0].failure.is_some());
}

#[test]
fn a_pepper_beyond_reach_at_a_row_end_is_harvested_after_a_drive_along_the_row() {
    let fixed = HarvestOptions {
        row_travel: 0.0,
        ..HarvestOptions::default()
    };
    let stuck = run(row_end_scene(1), fixed, |_, _, _| {});
    assert_eq!(stuck.peppers[0].failure, Some(Failure::Unreachable));
    assert_eq!(stuck.entered(Phase::Drive), 0);

    // A rig with no platform gives it up too, saying where a drive would have helped.
    let noise = NoiseModel::default();
    let perceive = move |world| Box::new(NoisyPerceiver::new(world, noise, 7)) as Box<_>;
    let options = HarvestOptions::default();
    let fixed = run_rigged(row_end_scene(1), options, perceive, |_, _, _| {}, false);
    let pepper = &fixed.peppers[0];
    assert_eq!(pepper.failure, Some(Failure::Unreachable));
    assert!(
        pepper.detail.contains("a drive of -0.2") && pepper.detail.contains("has no platform"),
        "{}",
        pepper.detail
    );
    assert_eq!(fixed.entered(Phase::Drive), 0);

    let drove = run(row_end_scene(1), HarvestOptions::default(), |_, _, _| {});
    assert!(drove.peppers[0].harvested, "{}", drove.peppers[0].detail);
    assert_eq!(drove.entered(Phase::Drive), 1);
    // The pepper, at y 0.0..0.03, came to the middle of the workspace (y 0.25).
    assert!((-0.26..=-0.21).contains(&drove.row), "{}", drove.row);
    assert!(drove.parked);
    // The drive is charged to the harvest that needed it, and the records say where along the
    // row each was made.
    let cycle = drove.summary.cycles.last().unwrap();
    assert_eq!(cycle.row, drove.row);
    assert!(cycle.times.scan > 2.0 * 0.21 / SimConfig::default().platform.speed);
}

#[test]
fn a_drive_pauses_and_resumes_and_after_an_e_stop_is_driven_again() {
    let paused = run(
        row_end_scene(1),
        HarvestOptions::default(),
        |e, world, tx| {
            if let Event::Transition { from, to, .. } = e {
                match (from, to) {
                    (Phase::Paused, _) => {}
                    (_, Phase::Drive) => tx.send(Command::Pause).unwrap(),
                    (Phase::Drive, Phase::Paused) => {
                        assert!(!world.platform_state().moving, "the platform stopped");
                        tx.send(Command::Resume).unwrap()
                    }
                    _ => {}
                }
            }
        },
    );
    assert_eq!(paused.entered(Phase::Paused), 1);
    assert!(paused.peppers[0].harvested, "{}", paused.peppers[0].detail);

    let mut sent = false;
    let stopped = run(
        row_end_scene(1),
        HarvestOptions::default(),
        move |e, world, tx| match e {
            Event::Transition {
                to: Phase::Drive, ..
            } if !sent => {
                sent = true;
                tx.send(Command::EStop).unwrap();
            }
            Event::Transition {
                to: Phase::EStopped,
                ..
            } => {
                assert!(!world.platform_state().moving, "the platform stopped");
                tx.send(Command::ResetEStop).unwrap();
            }
            _ => {}
        },
    );
    assert_eq!(stopped.entered(Phase::EStopped), 1);
    assert_eq!(
        stopped.entered(Phase::Drive),
        2,
        "the cut-short drive is driven again"
    );
    assert!(
        stopped.peppers[0].harvested,
        "{}",
        stopped.peppers[0].detail
    );
    assert!(stopped.parked);
}

#[test]
fn a_pepper_whose_peduncle_is_never_seen_is_left_or_cut_on_its_fitted_axis_if_allowed() {
    let careful = HarvestOptions {
        help_timeout: Some(0.0),
        ..HarvestOptions::default()
    };
    let left = run_seeing(easy_scene(1, 1), careful, never_seen(), |_, _, _| {});
    assert_eq!(left.peppers[0].failure, Some(Failure::PeduncleNotFound));
    // Both attempts looked again, and the cutter from close up, and nothing was cut blind.
    assert_eq!(left.entered(Phase::Cut), 0);
    assert_eq!(left.peppers[0].attempts, 2);
    assert!(left.peppers[0].looks > 2, "{} looks", left.peppers[0].looks);
    assert!(left.parked);
    let blind = HarvestOptions {
        blind_cut_height: Some(0.012),
        ..HarvestOptions::default()
    };
    let cut = run_seeing(easy_scene(1, 1), blind, never_seen(), |_, _, _| {});
    assert!(cut.peppers[0].harvested, "{}", cut.peppers[0].detail);
    assert!(cut.parked);
}

#[test]
fn a_harvester_refuses_devices_that_do_not_match_its_rig() {
    let rig = rig();
    let world: SharedWorld = Arc::new(Mutex::new(
        SimWorld::new(
            rig.clone(),
            Scene::generate(&SceneConfig::default(), 1).unwrap(),
            SimConfig::default(),
        )
        .unwrap(),
    ));
    let build = |devices, options: HarvestOptions| {
        let (_commands, receiver) = channel();
        Harvester::new(
            rig.clone(),
            devices,
            Box::new(NoisyPerceiver::new(world.clone(), NoiseModel::default(), 7)),
            options,
            receiver,
            Box::new(|_: &Event| {}),
        )
    };
    let mut devices = harvest_devices(&world, Pacing::Unpaced);
    devices.arms.pop();
    let refused = build(devices, HarvestOptions::default()).err();
    assert!(
        matches!(refused, Some(SetupError::ArmCount { rig: 2, devices: 1 })),
        "{refused:?}"
    );
    // Unusable plant options are refused with the plant map's own reason kept as the source.
    let mut options = HarvestOptions::default();
    options.plant.cell = 0.0;
    let refused = build(harvest_devices(&world, Pacing::Unpaced), options).err();
    let Some(SetupError::PlantOptions(source)) = &refused else {
        panic!("{refused:?}")
    };
    assert!(
        matches!(source, PlantError::Option { name: "cell", .. }),
        "{source}"
    );
    let chained = refused.as_ref().and_then(std::error::Error::source);
    assert_eq!(
        chained.map(ToString::to_string),
        Some(source.to_string()),
        "{refused:?}"
    );
}

/// Perception that passes every estimate of the first `looks` close looks after each scan
/// (and of the scan itself, with `scan`) through `change`; the later ones are the noise
/// model's.
struct FirstCloseLooks {
    inner: NoisyPerceiver,
    fine_looks: usize,
    looks: usize,
    scan: bool,
    change: fn(&mut PepperEstimate),
}

/// Makes the trial's [`FirstCloseLooks`] perceiver.
fn first_close_looks(
    looks: usize,
    scan: bool,
    change: fn(&mut PepperEstimate),
) -> impl Fn(SharedWorld) -> Box<dyn Perceiver> + Copy {
    move |world| {
        Box::new(FirstCloseLooks {
            inner: NoisyPerceiver::new(world, NoiseModel::default(), 7),
            fine_looks: 0,
            looks,
            scan,
            change,
        })
    }
}

impl Perceiver for FirstCloseLooks {
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError> {
        let mut seen = self.inner.perceive(stage)?;
        let changed = match stage {
            Stage::Scan => {
                self.fine_looks = 0;
                self.scan
            }
            Stage::Fine => {
                self.fine_looks += 1;
                self.fine_looks <= self.looks
            }
            Stage::PreCut => false,
        };
        if changed {
            seen.estimates.iter_mut().for_each(self.change);
        }
        Ok(seen)
    }
}

/// Perception that misses every peduncle in the scan and in the first `looks` close looks
/// after each scan (as if a leaf hid it from the pre-grasp views), and sees it from anywhere
/// else.
fn hidden_from(looks: usize) -> impl Fn(SharedWorld) -> Box<dyn Perceiver> + Copy {
    first_close_looks(looks, true, |e| {
        e.cut_point = None;
        e.peduncle_top = None;
    })
}

#[test]
fn a_peduncle_hidden_from_the_first_view_is_found_by_a_second_look() {
    let hidden = hidden_from(1);
    let looked_again = run_with(
        easy_scene(1, 1),
        HarvestOptions::default(),
        hidden,
        |_, _, _| {},
    );
    let pepper = &looked_again.peppers[0];
    assert!(pepper.harvested, "{}", pepper.detail);
    assert!(pepper.first_attempt(), "{:?}", pepper.attempt_failures);
    assert_eq!(looked_again.entered(Phase::Look), 1);
    assert_eq!(looked_again.summary.cycles[0].looks, 2);
    assert!(looked_again.parked);

    let one_look = HarvestOptions {
        looks: 1,
        closed_loop_cut: false,
        help_timeout: Some(0.0),
        ..HarvestOptions::default()
    };
    let blind = run_with(easy_scene(1, 1), one_look, hidden, |_, _, _| {});
    let pepper = &blind.peppers[0];
    assert!(!pepper.harvested);
    assert_eq!(pepper.failure, Some(Failure::PeduncleNotFound));
    assert_eq!(blind.entered(Phase::Look), 0);
    // Both attempts were made, and the harvester asked before skipping it.
    assert_eq!(pepper.attempts, 2);
    assert_eq!(pepper.help_requests, 1);
    assert!(blind.parked);
}

/// Perception whose first `looks` close looks after each scan come back with every fruit fit
/// refused, as the pose estimator marks a fit whose shape is no pepper's (the centre and
/// peduncle still usable, the fitted shape dropped).
fn refusing(looks: usize) -> impl Fn(SharedWorld) -> Box<dyn Perceiver> + Copy {
    first_close_looks(looks, false, |e| {
        e.fitted = None;
        e.source = EstimateSource::Implausible(ImplausibleFit::Axis(0.09));
    })
}

#[test]
fn a_refused_fit_looks_again_and_is_harvested_with_when_no_look_does_better() {
    let look_again = HarvestOptions {
        look_again_on_refused_fit: true,
        ..HarvestOptions::default()
    };
    let looked_again = run_with(
        easy_scene(1, 1),
        look_again.clone(),
        refusing(1),
        |_, _, _| {},
    );
    let pepper = &looked_again.peppers[0];
    assert!(pepper.harvested, "{}", pepper.detail);
    assert!(pepper.first_attempt(), "{:?}", pepper.attempt_failures);
    assert_eq!(looked_again.entered(Phase::Look), 1);
    assert_eq!(looked_again.summary.cycles[0].looks, 2);

    // Every look refused: all of them are made, then the refused estimate is harvested with,
    // as it was before looking again.
    let every = run_with(
        easy_scene(1, 1),
        look_again.clone(),
        refusing(usize::MAX),
        |_, _, _| {},
    );
    let pepper = &every.peppers[0];
    assert!(pepper.harvested, "{}", pepper.detail);
    assert!(pepper.first_attempt(), "{:?}", pepper.attempt_failures);
    assert_eq!(every.summary.cycles[0].looks, look_again.looks);
    assert_eq!(every.entered(Phase::Look), look_again.looks - 1);
    assert!(every.parked);

    // By default the refused look's estimate is harvested with at once.
    let at_once = run_with(
        easy_scene(1, 1),
        HarvestOptions::default(),
        refusing(1),
        |_, _, _| {},
    );
    assert!(
        at_once.peppers[0].harvested,
        "{}",
        at_once.peppers[0].detail
    );
    assert_eq!(at_once.summary.cycles[0].looks, 1);
    assert_eq!(at_once.entered(Phase::Look), 0);
}

/// Perception whose close looks (from the pre-grasp views) pass through `change`; the scan
/// and the pre-cut look are the noiseless truth's.
struct ChangedCloseLook {
    inner: NoisyPerceiver,
    change: fn(&mut Perception),
}

impl Perceiver for ChangedCloseLook {
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError> {
        let mut seen = self.inner.perceive(stage)?;
        if stage == Stage::Fine {
            (self.change)(&mut seen);
        }
        Ok(seen)
    }
}

/// A close look that sees nothing.
fn sees_nothing(seen: &mut Perception) {
    seen.estimates.clear();
}

/// A close look that places every pepper 8 cm higher (the harvester accepts 5 cm).
fn sees_it_higher(seen: &mut Perception) {
    for e in &mut seen.estimates {
        let up = Vector3::new(0.0, 0.0, 0.08);
        e.centre += up;
        e.cut_point = e.cut_point.map(|c| c + up);
        e.peduncle_top = e.peduncle_top.map(|c| c + up);
    }
}

#[test]
fn a_close_look_that_loses_the_pepper_or_strays_from_it_says_which() {
    let options = HarvestOptions {
        looks: 1,
        help_timeout: Some(0.0),
        ..HarvestOptions::default()
    };
    let cases = [
        (
            sees_nothing as fn(&mut Perception),
            Failure::LostOnCloseLook,
        ),
        (sees_it_higher, Failure::EstimateStrayed),
    ];
    for (change, failure) in cases {
        let run = run_with(
            easy_scene(1, 1),
            options.clone(),
            move |world| {
                Box::new(ChangedCloseLook {
                    inner: NoisyPerceiver::new(world, NoiseModel::default(), 7),
                    change,
                })
            },
            |_, _, _| {},
        );
        let pepper = &run.peppers[0];
        assert!(!pepper.harvested);
        assert_eq!(pepper.failure, Some(failure), "{}", pepper.detail);
        // Both attempts met it, and the comparison with the paper still counts it as the
        // paper's class.
        assert_eq!(pepper.attempt_failures, vec![Some(failure); 2]);
        assert_eq!(failure.paper_class(), Failure::PoseOutOfWorkspace);
        assert!(run.parked);
    }
}

/// Perception whose close looks place every cut point `by` away from the truth for the first
/// `looks` close looks (all of them when `None`); the pre-cut look sees it where it is.
struct DisplacedCut {
    inner: NoisyPerceiver,
    by: Vector3<f64>,
    looks: Option<usize>,
}

impl Perceiver for DisplacedCut {
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError> {
        let mut seen = self.inner.perceive(stage)?;
        let displaced = match (stage, &mut self.looks) {
            (Stage::Fine, None) => true,
            (Stage::Fine, Some(left)) => {
                let now = *left > 0;
                *left = left.saturating_sub(1);
                now
            }
            _ => false,
        };
        if displaced {
            for e in &mut seen.estimates {
                e.cut_point = e.cut_point.map(|c| c + self.by);
            }
        }
        Ok(seen)
    }
}

/// 15 mm towards the cutter, which comes in from the robot's side 30° towards the gripper's
/// end of the row: the blades, reaching 12 mm past the tool centre point, stop short of the
/// stalk.
fn towards_the_cutter() -> Vector3<f64> {
    let offset = vader_core::grasp::GraspOptions::default().cutter_offset;
    Vector3::new(-offset.cos(), -offset.sin(), 0.0) * 0.015
}

#[test]
fn a_cut_point_15_mm_off_is_corrected_by_the_pre_cut_look_and_missed_without_it() {
    let displaced = |looks| {
        move |world| {
            Box::new(DisplacedCut {
                inner: NoisyPerceiver::new(world, NoiseModel::default(), 7),
                by: towards_the_cutter(),
                looks,
            }) as Box<dyn Perceiver>
        }
    };
    let corrected = run_with(
        easy_scene(1, 1),
        HarvestOptions::default(),
        displaced(None),
        |_, _, _| {},
    );
    let pepper = &corrected.peppers[0];
    assert!(pepper.harvested, "{}", pepper.detail);
    assert!(pepper.first_attempt());
    assert_eq!(pepper.corrections, 1);
    let moves: Vec<Vector3<f64>> = corrected
        .events
        .iter()
        .filter_map(|e| match e {
            Event::CutCorrected { from, to, .. } => Some(to - from),
            _ => None,
        })
        .collect();
    assert_eq!(moves.len(), 1);

    // Undone within the two looks' noise (2 mm a look and axis: 10 mm holds 99 % of it).
    let left = (moves[0] + towards_the_cutter()).norm();
    assert!(left < 0.01, "{:?}, {left} m left", moves[0]);

    let open_loop = HarvestOptions {
        closed_loop_cut: false,
        help_timeout: Some(0.0),
        ..HarvestOptions::default()
    };
    let missed = run_with(easy_scene(1, 1), open_loop, displaced(None), |_, _, _| {});
    let pepper = &missed.peppers[0];
    assert!(!pepper.harvested);
    assert_eq!(
        pepper.failure,
        Some(Failure::CutterOffset),
        "{}",
        pepper.detail
    );
    assert_eq!(pepper.corrections, 0);
    assert!(missed.parked);
}

/// The label of the last candidate of `role` chosen in each cycle (the one it moved to).
fn chosen_per_cycle(run: &Run, role: ToolRole) -> Vec<String> {
    let mut out = Vec::new();
    let mut last = None;
    for e in &run.events {
        match e {
            Event::Candidates {
                role: r,
                candidates,
                chosen: Some(k),
                ..
            } if *r == role => last = Some(candidates[*k].label()),
            Event::Cycle(_) => out.extend(last.take()),
            _ => {}
        }
    }
    out
}

#[test]
fn a_retry_after_a_missed_cut_moves_differently_and_harvests() {
    let once_off = |world| {
        Box::new(DisplacedCut {
            inner: NoisyPerceiver::new(world, NoiseModel::default(), 7),
            by: towards_the_cutter(),
            looks: Some(1),
        }) as Box<dyn Perceiver>
    };
    let open_loop = HarvestOptions {
        closed_loop_cut: false,
        ..HarvestOptions::default()
    };
    let run = run_with(easy_scene(1, 1), open_loop, once_off, |_, _, _| {});
    let pepper = &run.peppers[0];
    assert!(pepper.harvested, "{}", pepper.detail);
    assert_eq!(
        pepper.attempt_failures,
        vec![Some(Failure::CutterOffset), None]
    );
    assert_eq!(run.summary.cycles[1].attempt, 2);
    let cuts = chosen_per_cycle(&run, ToolRole::Cutter);
    assert_eq!(cuts.len(), 2, "{cuts:?}");
    assert_ne!(cuts[0], cuts[1], "the retry cuts from another candidate");
    assert!(run.summary.help.is_empty());
    assert!(run.parked);
}

/// Options under which a pepper whose peduncle is never seen asks for help after 2 attempts.
fn never_seen() -> NoiseModel {
    NoiseModel {
        peduncle_miss_rate: 1.0,
        ..NoiseModel::default()
    }
}

/// Clock time spent in `phase` over the run, s.
fn time_in(run: &Run, phase: Phase) -> f64 {
    run.events
        .iter()
        .filter_map(|e| match e {
            Event::Transition { from, spent, .. } if *from == phase => Some(*spent),
            _ => None,
        })
        .sum()
}

#[test]
fn spent_attempts_ask_for_help_and_skip_take_over_and_the_timeout_do_what_they_say() {
    // Nobody answers: skipped when the timeout runs out, the arms at home meanwhile.
    let waiting = HarvestOptions {
        help_timeout: Some(5.0),
        ..HarvestOptions::default()
    };
    let mut home_while_waiting = true;
    let timed_out = run_seeing(
        easy_scene(1, 1),
        waiting,
        never_seen(),
        move |e, world, _| {
            if let Event::NeedsHelp { .. } = e {
                home_while_waiting &= (0..2).all(|a| {
                    (world.arm_state(a).positions - world.rig().arms[a].home).amax() < 1e-3
                });
                assert!(home_while_waiting, "the arms wait at home");
            }
        },
    );
    assert_eq!(timed_out.entered(Phase::NeedsHelp), 1);
    let waited = time_in(&timed_out, Phase::NeedsHelp);
    assert!((5.0..5.1).contains(&waited), "{waited} s");
    assert_eq!(timed_out.summary.help.len(), 1);
    assert_eq!(timed_out.summary.help[0].answer, HelpAnswer::TimedOut);
    assert_eq!(timed_out.summary.help[0].attempts, 2);
    assert_eq!(
        timed_out.peppers[0].failure,
        Some(Failure::PeduncleNotFound)
    );
    assert_eq!(timed_out.summary.skipped.len(), 1);
    assert!(timed_out.parked);

    // Skip: at once, however long the timeout.
    let patient = HarvestOptions {
        help_timeout: None,
        ..HarvestOptions::default()
    };
    let skipped = run_seeing(
        easy_scene(1, 1),
        patient.clone(),
        never_seen(),
        |e, _, tx| {
            if let Event::NeedsHelp { skip_at, .. } = e {
                assert_eq!(*skip_at, None);
                tx.send(Command::Skip).unwrap();
            }
        },
    );
    assert_eq!(skipped.summary.help[0].answer, HelpAnswer::Skipped);
    assert!(time_in(&skipped, Phase::NeedsHelp) < 0.1);
    assert_eq!(skipped.peppers[0].attempts, 2);
    assert!(skipped.parked);
    // A skip anywhere else is refused.
    assert!(
        skipped
            .answers()
            .iter()
            .all(|a| a.2 != Command::Skip || a.0 == Phase::NeedsHelp)
    );

    // Take over: teleop until release, then a fresh look and a fresh set of attempts, then
    // help again (skipped this time).
    let mut asked = 0;
    let took_over = run_seeing(
        easy_scene(1, 1),
        patient,
        never_seen(),
        move |e, _, tx| match e {
            Event::NeedsHelp { .. } => {
                asked += 1;
                let answer = if asked == 1 {
                    Command::TakeOver
                } else {
                    Command::Skip
                };
                tx.send(answer).unwrap();
            }
            Event::Transition {
                to: Phase::TakenOver,
                ..
            } => tx.send(Command::Release).unwrap(),
            _ => {}
        },
    );
    let answers: Vec<HelpAnswer> = took_over.summary.help.iter().map(|h| h.answer).collect();
    assert_eq!(answers, vec![HelpAnswer::TakenOver, HelpAnswer::Skipped]);
    assert_eq!(took_over.entered(Phase::TakenOver), 1);
    let t = took_over.transitions();
    let released = t.iter().position(|x| x.0 == Phase::TakenOver).unwrap();
    assert_eq!(t[released].1, Phase::Home, "resumes from home");
    assert_eq!(t[released + 1].1, Phase::Scan, "and looks again");
    assert_eq!(took_over.peppers[0].attempts, 4);
    assert!(took_over.parked);
}

#[test]
fn abort_take_over_and_the_e_stop_work_in_a_look_again_and_when_help_is_needed() {
    let hidden = hidden_from(1);
    // An abort during a look again gives the target up like anywhere else.
    let aborted = run_with(
        easy_scene(1, 1),
        HarvestOptions::default(),
        hidden,
        once_in(Phase::Look, Command::Abort),
    );
    assert_eq!(aborted.entered(Phase::Aborting), 1);
    assert_eq!(aborted.summary.cycles.len(), 1);
    assert_eq!(aborted.peppers[0].failure, Some(Failure::Operator));
    assert!(aborted.parked);
    // The e-stop latches in a look again and while help is awaited; after the reset the
    // harvester goes on (harvests, or asks again).
    let e_stop_in = |phase| {
        let mut sent = false;
        move |e: &Event, _: &SimWorld, tx: &Sender<Command>| match e {
            Event::Transition { to, .. } if *to == phase && !sent => {
                sent = true;
                tx.send(Command::EStop).unwrap();
            }
            Event::Transition {
                to: Phase::EStopped,
                ..
            } => tx.send(Command::ResetEStop).unwrap(),
            Event::NeedsHelp { .. } if sent => tx.send(Command::Skip).unwrap(),
            _ => {}
        }
    };
    let looked = run_with(
        easy_scene(1, 1),
        HarvestOptions::default(),
        hidden,
        e_stop_in(Phase::Look),
    );
    assert_eq!(looked.entered(Phase::EStopped), 1);
    assert_eq!(harvested(&looked), 1, "harvested after the reset");
    assert!(looked.parked);
    let patient = HarvestOptions {
        help_timeout: None,
        ..HarvestOptions::default()
    };
    let helped = run_seeing(
        easy_scene(1, 1),
        patient,
        never_seen(),
        e_stop_in(Phase::NeedsHelp),
    );
    assert_eq!(helped.entered(Phase::EStopped), 1);
    let answers: Vec<HelpAnswer> = helped.summary.help.iter().map(|h| h.answer).collect();
    assert_eq!(answers, vec![HelpAnswer::EStopped, HelpAnswer::Skipped]);
    assert!(helped.parked);
}

#[test]
fn a_peduncle_no_pre_grasp_view_sees_is_cut_only_where_the_cutter_finds_it() {
    let hidden_from_every_view = hidden_from(usize::MAX);
    let found = run_with(
        easy_scene(1, 1),
        HarvestOptions::default(),
        hidden_from_every_view,
        |_, _, _| {},
    );
    let pepper = &found.peppers[0];
    assert!(pepper.harvested, "{}", pepper.detail);
    assert!(pepper.first_attempt(), "{:?}", pepper.attempt_failures);
    assert_eq!(pepper.looks, 3, "every look first");
    assert_eq!(
        pepper.corrections, 1,
        "the cut is aimed at what the cutter saw"
    );
    assert!(found.parked);
}
