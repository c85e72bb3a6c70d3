//! A recorded session read back as the updates the console was sent, in order, each frame's
//! pixels put back from the camera channels, so that folding them into a `ConsoleModel` shows
//! the session as it looked live.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use vader_core::harvest::View;
use vader_core::record::Recording;
use vader_core::record::channels::{COLOUR, DEPTH, UPDATES};
use vader_core::record::messages::{CompressedImage, nanoseconds};

use super::model::Update;

/// A session to review.
pub struct Replay {
    /// Each update with its clock time, s, in the order it was sent.
    pub updates: Vec<(f64, Update)>,
    /// What was odd about the file.
    pub warnings: Vec<String>,
}

/// Reads the session at `path`.
pub fn load(path: &Path) -> Result<Replay, String> {
    let recording = Recording::open(path)?;
    let mut warnings = recording.warnings.clone();
    // The camera images by topic and stamp.
    let images: HashMap<(&str, u64), &[u8]> = recording
        .messages
        .iter()
        .filter(|m| COLOUR.matches(&m.topic) || DEPTH.matches(&m.topic))
        .map(|m| ((m.topic.as_str(), m.log_time), m.data.as_slice()))
        .collect();
    let mut unreadable = 0;
    let mut missing = 0;
    let mut updates = Vec::new();
    for message in recording
        .messages
        .iter()
        .filter(|m| m.topic == UPDATES.topic)
    {
        let Ok(mut update) = serde_json::from_slice::<Update>(&message.data) else {
            unreadable += 1;
            continue;
        };
        for view in update.views_mut() {
            if !restore_pixels(Arc::make_mut(view), &images) {
                missing += 1;
            }
        }
        updates.push((message.log_time as f64 * 1e-9, update));
    }
    if unreadable > 0 {
        warnings.push(format!(
            "{unreadable} updates could not be read and are left out"
        ));
    }
    if missing > 0 {
        warnings.push(format!(
            "{missing} frames have no pixels in the file and show black"
        ));
    }
    if updates.is_empty() {
        return Err(format!("{}: no console updates recorded", path.display()));
    }
    Ok(Replay { updates, warnings })
}

/// Puts a frame's colour and depth back from the images; `false` (and a black frame) when
/// they are missing or do not decode to the frame's size.
fn restore_pixels(view: &mut View, images: &HashMap<(&str, u64), &[u8]>) -> bool {
    let frame = &mut view.frame;
    let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
    let stamp = nanoseconds(frame.stamp);
    let decode = |topic: String| {
        let bytes = images.get(&(topic.as_str(), stamp))?;
        let message: CompressedImage = serde_json::from_slice(bytes).ok()?;
        let image =
            image::load_from_memory_with_format(&message.data, image::ImageFormat::Png).ok()?;
        (image.width() == w && image.height() == h).then_some(image)
    };
    let colour = decode(COLOUR.topic_for(&view.camera)).map(|i| i.into_rgb8().into_raw());
    let depth = decode(DEPTH.topic_for(&view.camera)).map(|i| i.into_luma16().into_raw());
    let pixels = (w * h) as usize;
    let restored = colour.is_some() && depth.is_some();
    frame.colour = colour.unwrap_or_else(|| vec![0; pixels * 3]);
    frame.depth = depth.unwrap_or_else(|| vec![0; pixels]);
    restored
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use nalgebra::Isometry3;
    use vader_core::camera::Intrinsics;
    use vader_core::hal::RgbdFrame;
    use vader_core::record::Recorder;

    use super::*;
    use crate::console::model::{Level, LogEntry, Source};
    use crate::console::recording::recording_sink;

    fn view(stamp: f64) -> View {
        let (w, h) = (6, 4);
        View {
            camera: "gripper camera".into(),
            frame: RgbdFrame {
                stamp,
                intrinsics: Intrinsics {
                    width: w,
                    height: h,
                    fx: 5.0,
                    fy: 5.0,
                    cx: 3.0,
                    cy: 2.0,
                },
                colour: (0..w * h * 3).map(|i| (i * 7 % 256) as u8).collect(),
                depth: (0..w * h).map(|i| (i * 1000) as u16).collect(),
                depth_scale: 1e-4,
                camera_pose: Isometry3::translation(0.1, 0.2, 0.3),
                truth: None,
            },
            detections: Vec::new(),
        }
    }

    #[test]
    fn a_recorded_session_replays_as_it_was_sent_frames_and_all() {
        let dir = std::env::temp_dir().join(format!("vader-review-{}", std::process::id()));
        let path = dir.join("s.mcap");
        let recorder = Arc::new(Recorder::create(&path).unwrap());
        let seen = Arc::new(Mutex::new(0));
        let counting = seen.clone();
        let sink = recording_sink(
            Arc::new(move |_| *counting.lock().unwrap() += 1),
            recorder.clone(),
            vec!["gripper".into(), "cutter".into()],
        );
        let frame = view(1.25);
        sink(Update::Feed(Arc::new(frame.clone())));
        sink(Update::Log(LogEntry {
            at: 1.5,
            level: Level::Warn,
            source: Source::Device,
            text: "a camera hiccup".into(),
        }));
        recorder.close();
        let replay = load(&path).unwrap();
        assert!(replay.warnings.is_empty(), "{:?}", replay.warnings);
        assert_eq!(replay.updates.len(), 2);
        let Update::Feed(back) = &replay.updates[0].1 else {
            panic!("{:?}", replay.updates[0].1)
        };
        assert_eq!(back.frame.colour, frame.frame.colour);
        assert_eq!(back.frame.depth, frame.frame.depth);
        assert_eq!(back.frame.camera_pose, frame.frame.camera_pose);
        assert!(matches!(&replay.updates[1].1, Update::Log(e) if e.text == "a camera hiccup"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
