//! Review mode's playback on the desktop: `vader_ui`'s [`Playback`](vader_ui::playback::Playback)
//! (the cursor, the jumps, the bar; the web console's too) over a session read from its file,
//! the frames' pixels decoded from the file by a [`FrameCache`].

use super::frame_cache::FrameCache;
use super::review::Replay;
use vader_ui::playback::Named;

/// The desktop's playback: pixels from the file.
pub type Playback = vader_ui::playback::Playback<FrameCache>;

/// Playback of `replay`, paused at its start.
pub fn of(replay: Replay) -> Playback {
    let named = Named {
        file: replay.path.file_name().map_or_else(
            || replay.path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        ),
        place: replay.path.display().to_string(),
        to_live: "For the live robot, close this window and run `vader`.".into(),
    };
    let total = replay.updates.len();
    Playback::new(named, replay.updates, total, FrameCache::new(replay.frames))
}
