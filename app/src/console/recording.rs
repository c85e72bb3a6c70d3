//! The console's session recording: a sink in front of the console's own that writes what the
//! pipeline sends into the session's MCAP file (`core::record`), then passes it on; the
//! console's log lines are recorded as the window folds them in (`Session::record_log`).
//! Every update is recorded as it was sent, for review (`/console/updates`, frames' colour as
//! JPEG on `/camera/<camera>/colour`, depth as 16-bit PNG on `/depth`); the phase changes,
//! commands, cycles, devices, log and teleoperation also on channels of their own, for
//! Foxglove and for scripts.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use ::foxglove::messages::{CompressedImage, Log, log};
use vader_core::harvest::Event;
use vader_core::harvest::View;
use vader_core::record::RecorderStats;
use vader_core::record::channels::{
    COLOUR, COMMANDS, CYCLES, DEPTH, DEVICES, JOINTS, POINTS, ROBOT, SCENE, TELEOP, TELEOP_TICKS,
    TRANSFORMS, TRANSITIONS, UPDATES,
};
use vader_core::record::messages::{
    ArmMessage, CommandMessage, CycleMessage, DeviceStateMessage, PlatformMessage,
    TeleopArmMessage, TeleopMessage, TeleopTickMessage, ToolMessage, TransitionMessage, timestamp,
};
use vader_record::{Out, Recorder};

use vader_core::robot::Rig;

use super::foxglove;
use vader_ui::flow::{Level, LiveSample, LogEntry, Sink, Update};

/// How often the console is told how the recording goes.
const REPORT_PERIOD: Duration = Duration::from_secs(1);
/// How often the robot's links are written again on [`ROBOT`], file time, s: a viewer that
/// seeks or joins late has them within this long.
const ROBOT_PERIOD: f64 = 1.0;

/// Where a session of `seed` started now is recorded in `folder`:
/// `vader-YYYY-MM-DDTHH-MM-SSZ-seedN.mcap` (UTC).
pub fn session_file(folder: &Path, seed: u64) -> PathBuf {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    folder.join(format!("vader-{}-seed{seed}.mcap", utc_stamp(secs)))
}

/// `YYYY-MM-DDTHH-MM-SSZ` of seconds since the Unix epoch (days to civil date: Howard
/// Hinnant's algorithm).
fn utc_stamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rest = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}-{:02}-{:02}Z",
        rest / 3600,
        rest % 3600 / 60,
        rest % 60
    )
}

/// Where recorded updates go on the file's clock.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Clock {
    /// Where the run's own clock starts on the file's, s (0 for a console session; a campaign
    /// lays its trials end to end).
    pub shift: f64,
    /// The latest time of the run's own seen (updates without a time of their own go here).
    pub now: f64,
    /// When the robot's links were last written, on the file's clock.
    pub robot: Option<f64>,
}

impl Clock {
    /// A time of the run's own on the file's clock.
    fn file(&self, t: f64) -> f64 {
        self.shift + t
    }
}

/// What the recording sink keeps between updates.
struct State {
    clock: Clock,
    reported: Instant,
}

/// A sink that records each update of a session on `rig` with `recorder` and then hands it to
/// `inner`; once a second it also tells `inner` how the recording goes (when it records into a
/// file, not only to a live server).
pub fn recording_sink(inner: Sink, recorder: Arc<Recorder>, rig: Arc<Rig>) -> Sink {
    if let Some(path) = recorder.path() {
        inner(Update::Recording(
            path.to_path_buf(),
            RecorderStats::default(),
        ));
    }
    let state = Mutex::new(State {
        clock: Clock::default(),
        reported: Instant::now(),
    });
    Arc::new(move |update: Update| {
        let report = {
            let mut state = state.lock().unwrap_or_else(PoisonError::into_inner);
            record(&recorder, &rig, &mut state.clock, &update);
            if matches!(update, Update::TeleopTick(_)) {
                // Recorded only: the window is not sent the follower's ticks.
                return;
            }
            let due = state.reported.elapsed() >= REPORT_PERIOD;
            if due {
                state.reported = Instant::now();
            }
            due
        };
        inner(update);
        if report && let Some(path) = recorder.path() {
            inner(Update::Recording(path.to_path_buf(), recorder.stats()));
        }
    })
}

/// Records `update` of a session on `rig` on the file's clock; `clock` follows it.
pub fn record(recorder: &Recorder, rig: &Arc<Rig>, clock: &mut Clock, update: &Update) {
    let own = match update {
        Update::Harvest(event) => Some(event.at()),
        Update::Live(sample) => Some(sample.time),
        Update::Feed(view) => Some(view.frame.stamp),
        _ => None,
    };
    if let Some(t) = own {
        clock.now = clock.now.max(t);
    }
    let shift = clock.shift;
    if let Update::TeleopTick(tick) = update {
        let message = TeleopTickMessage {
            time: clock.now,
            ..tick.as_ref().clone()
        };
        recorder.record(&TELEOP_TICKS, clock.file(clock.now), &message);
        return;
    }
    if !matches!(update, Update::Recording(..)) {
        // The update itself, for review; serialised (and its frames encoded) by the writer.
        let (at, update) = (clock.file(clock.now), update.clone());
        let size = frame_bytes(&update) + 1024;
        recorder.record_with(size, move || replayable(at, shift, &update));
    }
    if let Update::Harvest(event) = update {
        // Meshes and tool paths are built by the writer, off the pipeline's thread.
        let (rig, event, at) = (rig.clone(), event.clone(), clock.file(event.at()));
        recorder.record_with(1024, move || {
            foxglove::scene_update(&rig, &event, at)
                .and_then(|scene| Out::foxglove(&SCENE, at, &scene))
                .into_iter()
                .collect()
        });
    }
    match update {
        Update::Harvest(Event::Transition {
            at,
            from,
            to,
            spent,
            reason,
        }) => {
            let message = TransitionMessage {
                at: *at,
                from: *from,
                to: *to,
                spent: *spent,
                reason: reason.clone(),
            };
            recorder.record(&TRANSITIONS, clock.file(*at), &message);
        }
        Update::Harvest(Event::Command {
            at,
            command,
            result,
        }) => {
            let message = CommandMessage {
                at: *at,
                command: command.to_string(),
                taken: result.is_ok(),
                refused: result.err().map(|r| r.to_string()),
            };
            recorder.record(&COMMANDS, clock.file(*at), &message);
        }
        Update::Harvest(Event::Cycle(cycle)) => {
            let message = CycleMessage::from(cycle.as_ref());
            recorder.record(&CYCLES, clock.file(cycle.span.1), &message);
        }
        Update::Live(sample) => {
            let at = clock.file(sample.time);
            recorder.record(&DEVICES, at, &device_state(rig, sample));
            recorder.record_foxglove(&TRANSFORMS, at, &foxglove::transforms(rig, sample, at));
            for (arm, joints) in foxglove::joint_states(rig, sample, at) {
                if let Some(out) = Out::foxglove(&JOINTS, at, &joints) {
                    recorder.record_out(out.on(JOINTS.topic_for(arm)));
                }
            }
            if clock.robot.is_none_or(|last| at - last >= ROBOT_PERIOD) {
                clock.robot = Some(at);
                recorder.record_foxglove(&ROBOT, at, &foxglove::robot(rig, at));
            }
        }
        Update::Teleop(status) => {
            let message = TeleopMessage {
                enabled: status.enabled,
                controller: status.link.controller().map(str::to_string),
                rtt_ms: status.link.rtt.map(|d| d.as_secs_f64() * 1e3),
                samples: status.link.samples,
                arms: status
                    .arms
                    .iter()
                    .map(|a| TeleopArmMessage {
                        engagement: a.engagement.to_string(),
                        mismatch: a.mismatch.to_vec(),
                    })
                    .collect(),
            };
            recorder.record(&TELEOP, clock.file(clock.now), &message);
        }
        _ => {}
    }
}

/// An update as review replays it: on [`UPDATES`] at `at` on the file's clock, its frames'
/// pixels on the camera channels at each frame's stamp (`shift` on, on the file's clock), with
/// the camera's place and the frame's point cloud for Foxglove.
fn replayable(at: f64, shift: f64, update: &Update) -> Vec<Out> {
    let mut out = Vec::new();
    for view in update.views() {
        let stamp = shift + view.frame.stamp;
        out.extend(frame_images(view, stamp));
        out.extend(Out::foxglove(
            &TRANSFORMS,
            stamp,
            &foxglove::camera_transform(view, stamp),
        ));
        if let Some(cloud) = foxglove::point_cloud(view, stamp)
            && let Some(points) = Out::foxglove(&POINTS, stamp, &cloud)
        {
            out.push(points.on(POINTS.topic_for(&view.camera)));
        }
    }
    out.extend(Out::json(&UPDATES, at, update));
    out
}

/// The pixels an update's frames hold, bytes.
fn frame_bytes(update: &Update) -> usize {
    let views = update.views();
    views
        .iter()
        .map(|v| v.frame.colour.len() + 2 * v.frame.depth.len())
        .sum()
}

/// JPEG quality of recorded colour frames: with it a session at camera rate takes a quarter of
/// the disk PNG colour took (see the README's recording figures); depth stays lossless.
const COLOUR_QUALITY: u8 = 90;

/// A frame's colour (JPEG) and depth (16-bit PNG: depth must come back exact) as
/// `foxglove.CompressedImage`s, stamped `stamp` on the file's clock.
fn frame_images(view: &View, stamp: f64) -> Vec<Out> {
    let frame = &view.frame;
    let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
    let colour = || {
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, COLOUR_QUALITY)
            .encode(&frame.colour, w, h, image::ExtendedColorType::Rgb8)
            .ok()?;
        Some((jpeg, "jpeg"))
    };
    let depth = || {
        let image = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, frame.depth.clone())?;
        let mut png = Vec::new();
        image::DynamicImage::from(image)
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .ok()?;
        Some((png, "png"))
    };
    [(&COLOUR, colour()), (&DEPTH, depth())]
        .into_iter()
        .filter_map(|(channel, encoded)| {
            let (data, format) = encoded?;
            let message = CompressedImage {
                timestamp: Some(timestamp(stamp)),
                frame_id: view.camera.clone(),
                data: data.into(),
                format: format.into(),
            };
            Some(Out::foxglove(channel, stamp, &message)?.on(channel.topic_for(&view.camera)))
        })
        .collect()
}

fn device_state(rig: &Rig, sample: &LiveSample) -> DeviceStateMessage {
    DeviceStateMessage {
        time: sample.time,
        arms: sample
            .arms
            .iter()
            .zip(&rig.arms)
            .map(|(a, arm)| ArmMessage {
                name: arm.name.clone(),
                positions: a.joints.iter().copied().collect(),
                motion: format!("{:?}", a.motion).to_lowercase(),
                fault: a.fault.clone(),
            })
            .collect(),
        tools: sample
            .tools
            .iter()
            .map(|t| ToolMessage {
                open_percent: t.open_percent,
                target_percent: t.target_percent,
            })
            .collect(),
        platform: PlatformMessage {
            position: sample.platform.position,
            target: sample.platform.target,
            moving: sample.platform.moving,
        },
    }
}

/// A console log line as a recorded `foxglove.Log`.
pub fn log_line(entry: &LogEntry) -> Log {
    let level = match entry.level {
        Level::Info => log::Level::Info,
        Level::Warn => log::Level::Warning,
        Level::Error => log::Level::Error,
    };
    Log {
        timestamp: Some(timestamp(entry.at)),
        level: level as i32,
        message: entry.text.clone(),
        name: entry.source.label().to_string(),
        file: String::new(),
        line: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::utc_stamp;

    #[test]
    fn session_files_are_named_by_their_utc_start() {
        assert_eq!(utc_stamp(0), "1970-01-01T00-00-00Z");
        // 2026-12-15 09:58:07 UTC.
        assert_eq!(utc_stamp(1_797_328_687), "2026-12-15T09-58-07Z");
        assert_eq!(utc_stamp(951_782_400), "2000-02-29T00-00-00Z");
    }
}
