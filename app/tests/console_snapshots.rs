//! Snapshot images of the console's main views, from a scripted, deterministic stream (see
//! `common::script`). A change in how any view draws shows up as a failed comparison
//! (regenerate with UPDATE_SNAPSHOTS=1 after checking the new images).

mod common;

use std::sync::Arc;

use egui_kittest::kittest::Queryable;
use egui_kittest::{SnapshotError, SnapshotOptions, try_image_snapshot_options};
use vader_core::harvest::{Event, Phase, View};
use vader_ui::flow::Update;

#[test]
fn the_main_views_look_as_recorded() {
    let rig = common::rig();
    let updates = common::script(&rig);
    let (mut h, _sink) = common::offline(&rig, updates, [1400.0, 900.0]);
    h.run_steps(4);
    let m = h.state().model();
    assert_eq!(m.phase.0, Phase::AwaitingApproval);
    assert!(m.plan.is_some() && m.target.is_some());
    // Without a session the approval is offered (the state allows it) but has nowhere to go.
    h.snapshot("console_overview");

    h.get_by_label("Timing").click();
    h.run_steps(3);
    h.snapshot("console_timing");
    h.get_by_label("Log").click();
    h.run_steps(3);
    h.snapshot("console_log");
}

/// The comparison keeps its power: the same moment with the feeds' masks missing (a feed that
/// stopped drawing what the segmenter found) fails against the stored overview. Skipped while
/// the snapshots are being regenerated, when every comparison passes by definition.
#[test]
fn a_feed_without_its_masks_fails_the_overview() {
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        return;
    }
    let rig = common::rig();
    let mut updates = common::script(&rig);
    let mut stripped = 0;
    for update in &mut updates {
        if let Update::Harvest(Event::Perceived { views, .. }) = update {
            for view in views.iter_mut() {
                let mut broken = View::clone(view);
                stripped += broken.detections.len();
                broken.detections.clear();
                *view = Arc::new(broken);
            }
        }
    }
    assert!(stripped > 0, "the script's look has masks to lose");
    let (mut h, _sink) = common::offline(&rig, updates, [1400.0, 900.0]);
    h.run_steps(4);
    let image = h.render().expect("the console renders");
    // Compared in a folder of its own, so the stored image and its neighbours stay untouched.
    let dir = vader_testkit::scratch("broken-snapshot");
    std::fs::create_dir_all(&dir).unwrap();
    let stored = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/snapshots/console_overview.png"
    );
    std::fs::copy(stored, dir.join("console_overview.png")).unwrap();
    let result = try_image_snapshot_options(
        &image,
        "console_overview",
        &SnapshotOptions::new().output_path(&dir),
    );
    std::fs::remove_dir_all(&dir).ok();
    match result {
        Err(SnapshotError::Diff { diff, .. }) => {
            assert!(diff > 100, "only {diff} pixels differ without the masks")
        }
        other => panic!("a feed without masks must fail the overview, got {other:?}"),
    }
}
