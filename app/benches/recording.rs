//! Session recording at camera rate: both palm cameras' frames (848x480 colour and depth,
//! rendered once by the simulator) sent through the console's recording sink at 30 frames a
//! second each, as a live session would, for `RECORD_SECONDS` (default 10). Prints what was
//! written and dropped, the file's size and rate, then the time to open the file for review
//! and to seek in it: the fold of the updates to the cursor (what the window waits for) and
//! the frames there decoded (off the window's thread). `RECORD_SECONDS=22` makes a 1 GB file.
//!
//! `cargo bench -p vader-app --bench recording`

use std::sync::Arc;
use std::time::{Duration, Instant};

use vader_ui::model::{ConsoleModel, Settings};

use vader_app::console::playback;
use vader_app::console::recording::recording_sink;
use vader_app::console::review;
use vader_core::harvest::{Gates, TargetRule, View};
use vader_drivers::pace::Pacer;
use vader_drivers::sim::campaign::paper_scene;
use vader_drivers::sim::{CameraRig, Scene, SimConfig, SimWorld};
use vader_record::Recorder;
use vader_ui::flow::Update;

/// Seeks measured.
const SEEKS: usize = 20;

fn main() {
    let seconds: f64 = std::env::var("RECORD_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let rig = vader_testkit::rig();
    let names: Vec<String> = rig.arms.iter().map(|a| a.name.clone()).collect();
    let scene = Scene::generate(&paper_scene(3), 1).expect("a scene");
    let world = SimWorld::new(rig.clone(), scene, SimConfig::default()).expect("a world");
    let mut cameras = CameraRig::new(&world).expect("a renderer (lavapipe without a GPU)");
    let frames: Vec<View> = names
        .iter()
        .enumerate()
        .map(|(arm, name)| View {
            camera: format!("{name} camera"),
            frame: cameras.capture(&world, arm).expect("a frame"),
            detections: Vec::new(),
        })
        .collect();
    let dir = std::env::temp_dir().join(format!("vader-recording-bench-{}", std::process::id()));
    let path = dir.join("bench.mcap");
    let recorder = Arc::new(Recorder::create(&path).expect("the file"));
    let sink = recording_sink(Arc::new(|_| {}), recorder.clone(), Arc::new(rig.clone()));
    let mut pacer = Pacer::new(Duration::from_secs_f64(1.0 / 30.0));
    let start = Instant::now();
    let mut sent = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        let t = start.elapsed().as_secs_f64();
        for view in &frames {
            let mut view = view.clone();
            view.frame.stamp = t;
            sink(Update::Feed(Arc::new(view)));
            sent += 1;
        }
        pacer.wait();
    }
    let stats = recorder.close();
    let elapsed = start.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
    println!(
        "recording, {} cores: {sent} frames ({:.0} per second, colour + depth each) in {elapsed:.1} s",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        sent as f64 / elapsed
    );
    println!(
        "  {} messages written, {} dropped (the disk or the encoder behind), {:.1} MB ({:.1} MB/s)",
        stats.written,
        stats.dropped,
        bytes as f64 / 1e6,
        bytes as f64 / 1e6 / elapsed
    );
    let opened = Instant::now();
    let replay = review::load(&path).expect("the file opens");
    let open = opened.elapsed();
    let updates = replay.updates.len();
    let settings = Settings {
        gates: Gates::None,
        rule: TargetRule::Centre,
        speed_percent: 100,
    };
    let rig = Arc::new(rig);
    let fresh = || ConsoleModel::new(rig.clone(), settings, 0.03);
    let mut model = fresh();
    let mut playback = playback::of(replay);
    let end = playback.end();
    println!(
        "  open for review: {:.2} s ({updates} updates over {end:.1} s)",
        open.as_secs_f64()
    );
    // Seeks to spread-out times, backwards and forwards: the fold (the window's thread) and
    // the frames at the cursor decoded (the decoder thread).
    let mut folds = Vec::new();
    let mut frames = Vec::new();
    for i in 0..SEEKS {
        let t = end * ((i * 7) % SEEKS) as f64 / SEEKS as f64;
        let sought = Instant::now();
        playback.seek(t);
        playback.update(&mut model, fresh);
        folds.push(sought.elapsed().as_secs_f64() * 1e3);
        assert!(
            playback.frames().settle(Duration::from_secs(10)),
            "frames decoded"
        );
        playback.update(&mut model, fresh);
        frames.push(sought.elapsed().as_secs_f64() * 1e3);
        assert!(
            model
                .feeds
                .iter()
                .flatten()
                .all(|f| !f.view.frame.colour.is_empty()),
            "the frames at the cursor have their pixels"
        );
    }
    let stats = |v: &[f64]| {
        let max = v.iter().copied().fold(0.0, f64::max);
        (v.iter().sum::<f64>() / v.len() as f64, max)
    };
    let (fold_mean, fold_max) = stats(&folds);
    let (frame_mean, frame_max) = stats(&frames);
    println!(
        "  {SEEKS} seeks: fold {fold_mean:.1} ms mean, {fold_max:.1} ms max (the window never waits longer); \
         frames at the cursor decoded {frame_mean:.0} ms mean, {frame_max:.0} ms max"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
