//! A recorded session read back as the updates the console was sent, in order. Frames come
//! back without their pixels, which stay in the file ([`Frames`]) until a panel shows them:
//! opening a long session reads its indexes and small messages only. A campaign's trials are
//! laid end to end: from each [`Update::Trial`] on, frame stamps are moved to the file's clock.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use foxglove::messages::CompressedImage;
use prost::Message as _;
use vader_core::harvest::View;
use vader_core::record::channels::{COLOUR, ChannelSpec, DEPTH, UPDATES};
use vader_core::record::messages::{JsonCompressedImage, nanoseconds};
use vader_record::{OpenError, Recording};

use vader_ui::flow::Update;

/// Why a session cannot be reviewed.
#[derive(Debug, thiserror::Error)]
pub enum ReviewError {
    /// The file could not be read as a recording.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// The file is a recording with no console updates (another tool's, or a session that ended
    /// before its first).
    #[error("{}: no console updates recorded", .0.display())]
    NoUpdates(PathBuf),
}

/// A session to review.
pub struct Replay {
    /// The session file.
    pub path: PathBuf,
    /// Each update with its clock time, s, in the order it was sent; frames without pixels.
    pub updates: Vec<(f64, Update)>,
    /// What was odd about the file.
    pub warnings: Vec<String>,
    /// The frames' pixels, in the file.
    pub frames: Arc<Frames>,
}

/// Reads the session at `path`.
pub fn load(path: &Path) -> Result<Replay, ReviewError> {
    load_with_progress(path, &|_| {})
}

/// Reads the session at `path`, telling `progress` how far it is (0..1).
pub fn load_with_progress(path: &Path, progress: &dyn Fn(f64)) -> Result<Replay, ReviewError> {
    let recording = Recording::open_with_progress(path, &|p| progress(0.8 * p))?;
    replay_of(recording, path, &|p| progress(0.8 + 0.2 * p))
}

/// The session in `recording` (read from `path`), telling `progress` how far it is (0..1).
pub fn replay_of(
    recording: Recording,
    path: &Path,
    progress: &dyn Fn(f64),
) -> Result<Replay, ReviewError> {
    let mut warnings = recording.warnings.clone();
    let mut unreadable = 0;
    let mut updates = Vec::new();
    // The clock the running trial's own times count from (a campaign's; 0 otherwise).
    let mut origin = 0.0;
    let total = recording.messages.len().max(1);
    for (i, message) in recording.messages.iter().enumerate() {
        if i.is_multiple_of(4096) {
            progress(i as f64 / total as f64);
        }
        if &*message.topic != UPDATES.topic {
            continue;
        }
        let Ok(mut update) = serde_json::from_slice::<Update>(recording.data(message)) else {
            unreadable += 1;
            continue;
        };
        if let Update::Trial(trial) = &update {
            origin = trial.start;
        }
        if origin != 0.0 {
            for view in update.views_mut() {
                Arc::make_mut(view).frame.stamp += origin;
            }
        }
        updates.push((message.log_time as f64 * 1e-9, update));
    }
    if unreadable > 0 {
        warnings.push(format!(
            "{unreadable} updates could not be read and are left out"
        ));
    }
    if updates.is_empty() {
        return Err(ReviewError::NoUpdates(path.to_path_buf()));
    }
    progress(1.0);
    Ok(Replay {
        path: path.to_path_buf(),
        updates,
        warnings,
        frames: Arc::new(Frames::new(recording)),
    })
}

/// Every recorded frame's colour and depth images, by camera topic and stamp, read from the
/// file on demand.
pub struct Frames {
    recording: Recording,
    images: HashMap<(Arc<str>, u64), usize>,
}

impl Frames {
    fn new(recording: Recording) -> Frames {
        let images = recording
            .messages
            .iter()
            .enumerate()
            .filter(|(_, m)| COLOUR.matches(&m.topic) || DEPTH.matches(&m.topic))
            .map(|(i, m)| ((m.topic.clone(), m.log_time), i))
            .collect();
        Frames { recording, images }
    }

    /// The image `channel` recorded for `camera` at `stamp`, ns, as the file keeps it (JPEG or
    /// PNG); `None` when the file has none.
    pub fn encoded(&self, channel: &ChannelSpec, camera: &str, stamp: u64) -> Option<Vec<u8>> {
        let topic = channel.topic_for(camera);
        let &index = self.images.get(&(Arc::from(topic.as_str()), stamp))?;
        let message = &self.recording.messages[index];
        let data = self.recording.data(message);
        // Protobuf through Foxglove's SDK; JSON in files recorded before it (version 1).
        match self.recording.encoding(&message.topic) {
            "protobuf" => Some(CompressedImage::decode(data).ok()?.data.to_vec()),
            _ => Some(
                serde_json::from_slice::<JsonCompressedImage>(data)
                    .ok()?
                    .data,
            ),
        }
    }

    /// `view` with its pixels put back from the file; `None` when they are missing or do not
    /// decode to the frame's size.
    pub fn restore(&self, view: &View) -> Option<View> {
        let stamp = nanoseconds(view.frame.stamp);
        let colour = self.encoded(&COLOUR, &view.camera, stamp)?;
        let depth = self.encoded(&DEPTH, &view.camera, stamp)?;
        let mut restored = view.clone();
        vader_ui::remote::put_pixels(&mut restored, &colour, &depth).ok()?;
        Some(restored)
    }

    /// `view` with its pixels, black where the file has none.
    pub fn restore_or_black(&self, view: &View) -> View {
        self.restore(view)
            .unwrap_or_else(|| vader_ui::playback::frames::black(view))
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use nalgebra::Isometry3;
    use vader_core::camera::Intrinsics;
    use vader_core::hal::RgbdFrame;
    use vader_core::record::messages::timestamp;
    use vader_record::{Out, Recorder};

    use super::*;
    use crate::console::recording::recording_sink;
    use vader_ui::flow::{Level, LogEntry, Source};

    fn view(stamp: f64) -> View {
        let (w, h) = (32, 24);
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
                // Smooth, as a camera's frames are: red across, green down.
                colour: (0..w * h)
                    .flat_map(|i| [(i % w * 8) as u8, (i / w * 10) as u8, 128])
                    .collect(),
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
            Arc::new(vader_testkit::rig()),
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
        // The pixels stay in the file until asked for.
        assert!(back.frame.colour.is_empty());
        let back = replay.frames.restore(back).unwrap();
        // Colour is JPEG: close to what was shown; depth is exact.
        let errors: Vec<i32> = (back.frame.colour.iter().zip(&frame.frame.colour))
            .map(|(&a, &b)| (i32::from(a) - i32::from(b)).abs())
            .collect();
        assert_eq!(errors.len(), frame.frame.colour.len());
        let mean = errors.iter().sum::<i32>() as f64 / errors.len() as f64;
        assert!(mean < 2.0 && errors.iter().all(|&e| e <= 12), "{mean}");
        assert_eq!(back.frame.depth, frame.frame.depth);
        assert_eq!(back.frame.camera_pose, frame.frame.camera_pose);
        assert!(matches!(&replay.updates[1].1, Update::Log(e) if e.text == "a camera hiccup"));
        let _ = std::fs::remove_dir_all(&dir);
    }
    #[test]
    fn colour_recorded_as_png_by_earlier_versions_still_restores() {
        let dir = std::env::temp_dir().join(format!("vader-review-png-{}", std::process::id()));
        let path = dir.join("s.mcap");
        let recorder = Recorder::create(&path).unwrap();
        let frame = view(2.0);
        let (w, h) = (frame.frame.intrinsics.width, frame.frame.intrinsics.height);
        let png = |image: image::DynamicImage| {
            let mut data = Vec::new();
            image
                .write_to(
                    &mut std::io::Cursor::new(&mut data),
                    image::ImageFormat::Png,
                )
                .unwrap();
            data
        };
        let colour = image::RgbImage::from_raw(w, h, frame.frame.colour.clone()).unwrap();
        let depth =
            image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, frame.frame.depth.clone())
                .unwrap();
        let update = Update::Feed(Arc::new(frame.clone()));
        let camera = frame.camera.clone();
        recorder.record_with(1 << 16, move || {
            let mut out: Vec<Out> = [(&COLOUR, png(colour.into())), (&DEPTH, png(depth.into()))]
                .into_iter()
                .filter_map(|(channel, data)| {
                    let message = CompressedImage {
                        timestamp: Some(timestamp(2.0)),
                        frame_id: camera.clone(),
                        data: data.into(),
                        format: "png".into(),
                    };
                    Some(Out::foxglove(channel, 2.0, &message)?.on(channel.topic_for(&camera)))
                })
                .collect();
            out.extend(Out::json(&UPDATES, 2.0, &update));
            out
        });
        recorder.close();
        let replay = load(&path).unwrap();
        let Update::Feed(back) = &replay.updates[0].1 else {
            panic!("{:?}", replay.updates[0].1)
        };
        let back = replay.frames.restore(back).unwrap();
        assert_eq!(back.frame.colour, frame.frame.colour);
        assert_eq!(back.frame.depth, frame.frame.depth);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
