//! Memory over an hour of simulated harvesting on the real pipeline: the console's live session
//! (simulator, harvester, device sampler, camera preview, noise perception), row after row of
//! three peppers, the simulator at 40 times the wall clock, a UI pass every 50 ms and a rendered
//! frame every row. After each row, Next row opens a fresh session (new world, renderer and
//! threads). Prints the resident memory after each row; it must level off.
//!
//! `cargo bench -p vader-app --bench console_rows`

mod support;

use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use vader_app::console::model::RunStatus;
use vader_app::console::{ConsoleApp, SessionConfig};
use vader_core::harvest::HarvestOptions;
use vader_core::robot::Rig;
use vader_drivers::sim::campaign::{NoiseModel, PerceptionMode, paper_scene};
use vader_drivers::sim::{Scene, SimConfig};

fn main() {
    let config = SessionConfig {
        rig: Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/rig.toml"))
            .expect("the rig loads"),
        scene: Scene::generate(&paper_scene(3), 1).expect("a scene"),
        sim: SimConfig::default(),
        harvest: HarvestOptions::default(),
        perception: PerceptionMode::Noise(NoiseModel::default()),
        rate: 40.0,
        sample_hz: 20.0,
        feed_hz: 2.0,
        start: true,
        teleop: None,
        record: None,
        devices: None,
    };
    let mut h = Harness::builder()
        .with_size([1600.0, 1000.0])
        .wgpu()
        .build_eframe(move |cc| ConsoleApp::new(cc, config));
    let began = Instant::now();
    let mut clock = 0.0;
    println!("row | clock time | cycles | resident memory | wall time");
    for row in 1.. {
        while !matches!(
            h.state().model().run,
            RunStatus::Finished(_) | RunStatus::Failed(_)
        ) {
            h.step();
            std::thread::sleep(Duration::from_millis(50));
        }
        h.render().expect("renders");
        let m = h.state().model();
        clock += m.now();
        println!(
            "{row:>3} | {:>7.1} min | {:>6} | {:>11.1} MiB | {:>6.1} s",
            clock / 60.0,
            m.cycles.len(),
            support::resident_mib(),
            began.elapsed().as_secs_f64()
        );
        if clock >= 3600.0 {
            break;
        }
        h.get_by_label("Next row").click();
        h.run_steps(2);
        h.get_by_label("Start").click();
        h.run_steps(2);
    }
}
