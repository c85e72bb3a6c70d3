//! A session the console tests run fast (noise perception, no live preview, simulated time 8x
//! the wall clock), and stepping a console until its model shows what a test waits for.

use std::time::Duration;

use egui_kittest::Harness;
use vader_app::console::{ConsoleApp, SessionConfig};
use vader_core::harvest::{Gates, HarvestOptions};
use vader_drivers::sim::campaign::{NoiseModel, PerceptionMode, paper_scene};
use vader_drivers::sim::{Scene, SimConfig};
use vader_testkit::rig;
use vader_ui::model::ConsoleModel;

/// A fast session: noise perception, no live preview, simulated time 8x the wall clock.
pub fn config(peppers: usize, seed: u64, gates: Gates) -> SessionConfig {
    SessionConfig {
        rig: rig(),
        scene: Scene::generate(&paper_scene(peppers), seed).expect("a scene"),
        sim: SimConfig::default(),
        harvest: HarvestOptions {
            gates,
            ..HarvestOptions::default()
        },
        perception: PerceptionMode::Noise(NoiseModel::default()),
        rate: 8.0,
        sample_hz: 20.0,
        feed_hz: 0.0,
        start: false,
        teleop: None,
        record: None,
        live: None,
        devices: None,
    }
}

/// Steps the console until `done` holds for its model; panics with `what` after `seconds`.
pub fn wait_for(
    harness: &mut Harness<'_, ConsoleApp>,
    what: &str,
    seconds: f64,
    done: impl Fn(&ConsoleModel) -> bool,
) {
    let found = vader_testkit::wait::within(Duration::from_secs_f64(seconds), || {
        harness.step();
        done(harness.state().model())
    });
    let m = harness.state().model();
    assert!(
        found,
        "waited {seconds} s for {what}; the console is in {} ({:?}), the arms {:?}, last log: {:?}",
        m.phase.0,
        m.run,
        m.live.as_ref().map(|l| l
            .arms
            .iter()
            .map(|a| (a.motion, a.joints[0]))
            .collect::<Vec<_>>()),
        m.log
            .iter()
            .rev()
            .take(6)
            .map(|e| &e.text)
            .collect::<Vec<_>>()
    );
}
