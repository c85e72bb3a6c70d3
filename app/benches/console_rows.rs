//! A soak over an hour of simulated harvesting on the real pipeline: the console's live session
//! (simulator, harvester, device sampler, camera preview, noise perception, the GELLO link with
//! its simulated station and the follower loop, the session recorded), row after row of three
//! peppers, the simulator at 40 times the wall clock, a UI pass every 50 ms and a rendered frame
//! every row. After each row, Next row opens a fresh session (new world, renderer, threads and
//! file). Prints after each row the resident memory, the threads, the recording's dropped
//! messages and the follower's period jitter (p99); they must level off. At the end: the peak
//! memory and the recordings' size per hour.
//!
//! `cargo bench -p vader-app --bench console_rows`

mod support;

use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use vader_app::console::teleop::random_token;
use vader_app::console::{ConsoleApp, SessionConfig, TeleopConfig};
use vader_core::harvest::HarvestOptions;
use vader_drivers::sim::campaign::{NoiseModel, PerceptionMode, paper_scene};
use vader_drivers::sim::{Scene, SimConfig};
use vader_ui::flow::RunStatus;

fn main() {
    let sessions = std::env::temp_dir().join(format!("vader-soak-{}", std::process::id()));
    let config = SessionConfig {
        rig: vader_testkit::rig(),
        scene: Scene::generate(&paper_scene(3), 1).expect("a scene"),
        sim: SimConfig::default(),
        harvest: HarvestOptions::default(),
        perception: PerceptionMode::Noise(NoiseModel::default()),
        rate: 40.0,
        sample_hz: 20.0,
        feed_hz: 2.0,
        start: true,
        teleop: Some(TeleopConfig {
            listen: "127.0.0.1:0".parse().expect("an address"),
            token: random_token(),
            simulated_station: true,
        }),
        record: Some(sessions.clone()),
        live: None,
        devices: None,
    };
    let mut h = Harness::builder()
        .with_size([1600.0, 1000.0])
        .wgpu()
        .build_eframe(move |cc| ConsoleApp::new(cc, config, None));
    let began = Instant::now();
    let mut clock = 0.0;
    println!(
        "row | clock time | cycles | resident memory | threads | dropped | jitter p99 | wall time"
    );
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
        let dropped = m.recording.as_ref().map_or(0, |(_, s)| s.dropped);
        let jitter = m
            .teleop
            .as_ref()
            .map_or(f64::NAN, |t| t.jitter.p99.as_secs_f64() * 1e3);
        println!(
            "{row:>3} | {:>7.1} min | {:>6} | {:>11.1} MiB | {:>7} | {dropped:>7} | {jitter:>7.2} ms | {:>6.1} s",
            clock / 60.0,
            m.cycles.len(),
            support::resident_mib(),
            support::threads(),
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
    drop(h);
    let bytes: u64 = std::fs::read_dir(&sessions)
        .map(|d| {
            d.flatten()
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0);
    println!(
        "peak resident memory {:.1} MiB; recordings {:.1} MB per hour of clock time",
        support::peak_mib(),
        bytes as f64 / 1e6 / (clock / 3600.0)
    );
    let _ = std::fs::remove_dir_all(&sessions);
}
