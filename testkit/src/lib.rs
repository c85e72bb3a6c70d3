//! The test kit: what the test crates (`core/tests`, `drivers/tests`, `app/tests`, `tests/`)
//! share, so that none rebuilds the world by hand: the shipped assets, rig and segmentation
//! models, scratch folders, the simplest scenes, and waiting for a condition with a deadline instead of sleeping a fixed
//! time.
//!
//! Unit tests inside `vader-core` cannot use it (it depends on the core: the core would be built
//! twice, with two `Rig` types); everything else can.

// Library code reports what failed; it does not unwrap (its unit tests may: clippy.toml).
#![warn(clippy::unwrap_used)]

pub mod devices;
pub mod scenes;
pub mod wait;

use std::path::PathBuf;
use std::sync::OnceLock;

use vader_core::robot::Rig;
use vader_drivers::onnx::OnnxSegmenter;

/// The checkout's `assets/` folder.
pub fn assets() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets"))
}

/// The shipped rig's file, `assets/rig.toml`.
pub fn rig_file() -> PathBuf {
    assets().join("rig.toml")
}

/// A shipped segmentation model's file, `assets/models/<name>`.
pub fn model_file(name: &str) -> PathBuf {
    assets().join("models").join(name)
}

/// A shipped segmentation model (`pepper_seg.onnx`, the frame model with a stem class, or
/// `peduncle_seg.onnx`, the crop stage's), loaded on `threads` threads.
pub fn segmenter(name: &str, threads: usize) -> OnnxSegmenter {
    OnnxSegmenter::load(&model_file(name), threads).expect("the shipped model loads")
}

/// The shipped rig, parsed once per test binary.
pub fn shared_rig() -> &'static Rig {
    static RIG: OnceLock<Rig> = OnceLock::new();
    RIG.get_or_init(|| Rig::load(rig_file()).expect("the shipped rig loads"))
}

/// The shipped rig, a copy of its own for a test to change.
pub fn rig() -> Rig {
    shared_rig().clone()
}

/// An empty scratch folder for one test (named after it and the process), removed first if a
/// previous run left it.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vader-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}
