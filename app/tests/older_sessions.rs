//! Sessions recorded before Foxglove's SDK came in still open in review: their Foxglove
//! channels are version 1, JSON (images base64 in `foxglove.CompressedImage` JSON), where
//! today's files hold protobuf. The fixture is the start of a one-trial `vader sim --perception
//! full --record` campaign recorded by that build (trimmed to its first look and its log).

use std::path::Path;

use vader_app::console::review;
use vader_core::record::channels::{COLOUR, LOG, SCENE};
use vader_record::Recording;
use vader_ui::flow::Update;

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/fixtures/session-v1.mcap"
);

#[test]
fn a_version_1_session_replays_with_its_frames() {
    let recording = Recording::open(Path::new(FIXTURE)).expect("the file opens");
    assert!(recording.warnings.is_empty(), "{:?}", recording.warnings);
    let colour = COLOUR.topic_for("gripper camera");
    assert_eq!(recording.channels[&colour].version, Some(1));
    assert_eq!(recording.encoding(&colour), "json");
    // Read as SDK messages, the old JSON ones are refused, not misread.
    let (lines, bad) = recording.decode_foxglove::<foxglove::messages::Log>(&LOG);
    assert!(lines.is_empty() && bad.is_some());
    assert!(recording.count(&SCENE) > 0);

    let replay = review::load(Path::new(FIXTURE)).expect("review reads it");
    assert!(replay.warnings.is_empty(), "{:?}", replay.warnings);
    let views: Vec<_> = replay.updates.iter().flat_map(|(_, u)| u.views()).collect();
    assert!(!views.is_empty(), "the first look's frames are in the file");
    let restored: Vec<_> = views
        .iter()
        .filter_map(|v| replay.frames.restore(v))
        .collect();
    assert!(!restored.is_empty(), "no frame's pixels came back");
    for view in &restored {
        let frame = &view.frame;
        let pixels = (frame.intrinsics.width * frame.intrinsics.height) as usize;
        assert_eq!(frame.colour.len(), 3 * pixels);
        assert_eq!(frame.depth.len(), pixels);
        assert!(frame.colour.iter().any(|&c| c > 0), "a black frame");
        assert!(frame.depth.iter().any(|&d| d > 0), "no depth");
    }
    assert!(
        replay
            .updates
            .iter()
            .any(|(_, u)| matches!(u, Update::Harvest(_)))
    );
}
