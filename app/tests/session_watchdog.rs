//! A thread that dies stops the robot: a console session whose camera preview thread panics
//! mid-harvest (its report to the window panics, on purpose) stops both arms, latches the
//! e-stop with the panic's message, and refuses a reset for the rest of the row.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use vader_app::console::session::SessionError;
use vader_app::console::{Session, SessionConfig};
use vader_core::hal::ArmMotion;
use vader_core::harvest::{Command, Event, HarvestOptions, Phase};
use vader_drivers::sim::campaign::{NoiseModel, PerceptionMode, paper_scene};
use vader_drivers::sim::{Scene, SimConfig};
use vader_testkit::wait;
use vader_ui::flow::{LogEntry, RunStatus, Sink, Update};

const WHY: &str = "the camera preview thread panicked: the window's feed is broken";

fn config() -> SessionConfig {
    SessionConfig {
        rig: vader_testkit::rig(),
        scene: Scene::generate(&paper_scene(1), 3).unwrap(),
        sim: SimConfig::default(),
        harvest: HarvestOptions::default(),
        perception: PerceptionMode::Noise(NoiseModel::default()),
        rate: 4.0,
        sample_hz: 20.0,
        feed_hz: 4.0,
        start: false,
        teleop: None,
        record: None,
        live: None,
        devices: None,
    }
}

/// Waits up to `seconds` for an update that `found` picks out.
fn wait_for<T>(
    seen: &Mutex<Vec<Update>>,
    seconds: u64,
    what: &str,
    found: impl Fn(&Update) -> Option<T>,
) -> T {
    wait::until_some(what, Duration::from_secs(seconds), || {
        seen.lock().unwrap().iter().find_map(&found)
    })
}

#[test]
fn a_worker_that_panics_stops_the_arms_and_latches_the_e_stop() {
    let seen = Arc::new(Mutex::new(Vec::<Update>::new()));
    let moving = Arc::new(Mutex::new(false));
    let (keep, armed) = (seen.clone(), moving.clone());
    let sink: Sink = Arc::new(move |update: Update| {
        let executing = matches!(&update, Update::Live(l)
            if l.arms.iter().any(|a| a.motion == ArmMotion::Executing));
        let feed = matches!(update, Update::Feed(_));
        keep.lock().unwrap().push(update);
        let mut moving = armed.lock().unwrap();
        *moving |= executing;
        // Once the arms move, the preview's next frame for the window panics on its thread.
        if feed && *moving {
            drop(moving);
            panic!("the window's feed is broken");
        }
    });
    let session = Session::new(config(), sink).unwrap();
    session.start().unwrap();
    let why = wait_for(&seen, 120, "death", |u| match u {
        Update::Run(RunStatus::Died(why)) => Some(why.clone()),
        _ => None,
    });
    assert_eq!(why, WHY);
    wait_for(&seen, 30, "e-stop", |u| {
        matches!(
            u,
            Update::Harvest(Event::Transition {
                to: Phase::EStopped,
                ..
            })
        )
        .then_some(())
    });
    // Both arms stand still from then on, once they have braked: of the next 40 device samples
    // (2 s at 20 Hz), the last 30 all hold the same joints.
    let after = seen.lock().unwrap().len();
    let live = || -> Vec<_> {
        seen.lock().unwrap()[after..]
            .iter()
            .filter_map(|u| match u {
                Update::Live(l) => Some(l.clone()),
                _ => None,
            })
            .collect()
    };
    wait::until("the sampler's 40 reports", Duration::from_secs(10), || {
        live().len() >= 40
    });
    let samples = live().split_off(10);
    assert!(samples.len() > 5, "the sampler still reports");
    let (first, last) = (&samples[0], samples.last().unwrap());
    for (a, b) in first.arms.iter().zip(&last.arms) {
        assert_ne!(b.motion, ArmMotion::Executing);
        assert_eq!(a.joints, b.joints, "an arm moved after the e-stop");
    }
    // The latch holds: a reset is refused, and says why.
    session.command(Command::ResetEStop);
    let refused = wait_for(&seen, 5, "refusal", |u| match u {
        Update::Log(LogEntry { text, .. }) if text.contains("refused") => Some(text.clone()),
        _ => None,
    });
    assert!(refused.contains(WHY), "{refused}");
}

#[test]
fn a_session_whose_worker_died_before_the_start_does_not_start() {
    let seen = Arc::new(Mutex::new(Vec::<Update>::new()));
    let keep = seen.clone();
    // The sampler's first report to the window panics, before anyone pressed Start.
    let sink: Sink = Arc::new(move |update: Update| {
        let live = matches!(update, Update::Live(_));
        keep.lock().unwrap().push(update);
        if live {
            panic!("the window is gone");
        }
    });
    let session = Session::new(config(), sink).unwrap();
    let why = wait_for(&seen, 30, "death", |u| match u {
        Update::Run(RunStatus::Died(why)) => Some(why.clone()),
        _ => None,
    });
    assert_eq!(why, "the sampler thread panicked: the window is gone");
    let refused = session
        .start()
        .expect_err("a latched session does not start");
    assert!(
        matches!(&refused, SessionError::Died(died) if *died == why),
        "{refused}"
    );
}
