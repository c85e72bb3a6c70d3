//! What the web console and the `vader` serving it say to each other over one WebSocket.
//!
//! The server sends binary messages: a little-endian `u32` length, a [`ServerMessage`] as JSON,
//! then, for an [`Update`] carrying camera frames, each frame's pixels in the order
//! [`Update::views`] gives them: colour as JPEG and depth as 16-bit PNG, each behind its own
//! `u32` length (0: not sent; the live feed's frames go without depth, which only a look's
//! point cloud needs). A [`ServerMessage::Recorded`] part of a session under review is followed
//! by its updates as deflated JSON; a [`ServerMessage::Pixels`] by the recorded frame's colour
//! and depth as the recording keeps them (JPEG or PNG colour, PNG depth). The browser sends
//! [`ClientMessage`]s as JSON text.
//!
//! In review the browser has its own cursor: it is sent the session's updates once, without
//! pixels, folds them itself as the desktop's review does, and asks for the pixels of the
//! frames its panels show ([`ClientMessage::Pixels`]); a seek costs the frames at the cursor.
//!
//! Frames travel compressed because a palm camera's raw colour is ~1.2 MB at 848x480; the
//! update itself serialises as the recording keeps it (pixels skipped), so the browser folds
//! into its model exactly what the desktop console folds into its own.

use std::sync::Arc;

use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use vader_core::harvest::{Command, View};

use crate::action::Action;
use crate::flow::Update;
use crate::model::Settings;

/// The path the WebSocket is served on.
pub const SOCKET_PATH: &str = "/ws";

/// The largest message a browser may send, bytes (its commands are a few hundred).
pub const MAX_CLIENT_MESSAGE: usize = 16 * 1024;

/// The most frames one [`ClientMessage::Pixels`] may ask for (the panels show six at most).
pub const MAX_FRAMES_ASKED: usize = 16;

/// JPEG quality of the feeds: small enough for a farm's Wi-Fi, masks still legible.
const JPEG_QUALITY: u8 = 80;

/// What a browser may do on its token.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Rights {
    /// See everything, command nothing.
    View,
    /// See everything, and command once it holds control.
    Command,
}

/// Whether the served session runs or is a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Served {
    /// A running session.
    Live,
    /// A recorded session under review.
    Review,
}

/// What a browser needs before the first update: the rig to draw and the console's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    /// The name the server knows this browser by (shown to the others when it commands).
    pub you: String,
    /// What its token allows.
    pub rights: Rights,
    /// Live or review.
    pub served: Served,
    /// The rig file (TOML), as the server loaded it.
    pub rig_toml: String,
    /// The URDF the rig file names.
    pub urdf: String,
    /// The settings the session started with.
    pub settings: Settings,
    /// Estimates this close are one pepper, m.
    pub same_pepper: f64,
}

/// Who commands the session from a browser.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Control {
    /// The browser holding control, by name (none: no browser commands).
    pub holder: Option<String>,
}

/// The server's messages.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum ServerMessage {
    /// The first message on a connection.
    Welcome(Box<Welcome>),
    /// A new session replaced the old one (the next row): start from an empty model.
    Reset,
    /// One update of the session, as the desktop console gets it.
    Update(Update),
    /// Who commands now (sent on every change, and after the welcome).
    Control(Control),
    /// What became of the browser's message `id`: done, or refused with why. A command is
    /// answered once the harvester has taken or refused it.
    Reply {
        /// The message's id.
        id: u64,
        /// Done, or why not.
        outcome: Result<(), Refusal>,
    },
    /// A message that could not be read (no id to answer to), with why; nothing changed.
    Refused(Refusal),
    /// A part of the recorded session under review, in order; its updates follow as deflated
    /// JSON.
    Recorded(RecordedPart),
    /// A recorded frame's pixels, asked for by [`ClientMessage::Pixels`]; they follow as the
    /// recording keeps them.
    Pixels(FramePixels),
}

/// A part of a recorded session.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RecordedPart {
    /// The session file's name.
    pub file: String,
    /// The place in the session of this part's first update.
    pub first: usize,
    /// The session's updates in all.
    pub total: usize,
    /// Each update with its clock time, s, frames without their pixels (sent deflated, after
    /// the header).
    #[serde(skip)]
    pub updates: Vec<(f64, Update)>,
}

/// One recorded frame's pixels, compressed as the recording keeps them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FramePixels {
    /// The camera.
    pub camera: String,
    /// The frame's stamp, ns of the recording's clock.
    pub stamp: u64,
    /// Its colour, JPEG or PNG (empty: the recording has none).
    #[serde(skip)]
    pub colour: Vec<u8>,
    /// Its depth, 16-bit PNG (empty: not asked for, or none).
    #[serde(skip)]
    pub depth: Vec<u8>,
}

/// A frame a browser asks the pixels of.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct WantedFrame {
    /// The camera.
    pub camera: String,
    /// The frame's stamp, ns.
    pub stamp: u64,
    /// Whether its depth is wanted too.
    pub depth: bool,
}

/// Why the server did not do what a browser asked; nothing changed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Error)]
pub enum Refusal {
    /// The served session is a recording.
    #[error("a recording takes no commands")]
    Recording,
    /// The browser's token only views.
    #[error("this browser's token may only view")]
    ViewOnly,
    /// Another browser holds control, by name.
    #[error("{0} commands the robot")]
    HeldBy(String),
    /// Control is free: take it first.
    #[error("take control first")]
    TakeControlFirst,
    /// Releasing control this browser does not hold.
    #[error("this browser does not hold control")]
    NotHolding,
    /// No session is attached (it could not be built).
    #[error("no session is running")]
    NoSession,
    /// The console's rule refuses the command now (the reason its button is greyed out).
    #[error("{command}: {why}")]
    NotNow {
        /// The command.
        command: Command,
        /// Why, as the button's tooltip says it.
        why: String,
    },
    /// The harvester refused the command.
    #[error("{command}: {refusal}")]
    Harvester {
        /// The command.
        command: Command,
        /// The harvester's reason.
        refusal: vader_core::harvest::Refusal,
    },
    /// The harvester did not answer in time.
    #[error("the harvester did not answer {command} within {seconds} s")]
    NoAnswer {
        /// The command.
        command: Command,
        /// How long the server waited, s.
        seconds: u64,
    },
    /// The session would not start, with why.
    #[error("cannot start: {0}")]
    CannotStart(String),
    /// The next row waits for this row's harvest to end.
    #[error("the next row waits for this row's harvest to end")]
    RowNotOver,
    /// Not a message of this protocol, with the parser's words.
    #[error("not a message: {0}")]
    NotAMessage(String),
    /// Longer than [`MAX_CLIENT_MESSAGE`].
    #[error("a message of {bytes} bytes: at most {MAX_CLIENT_MESSAGE}")]
    TooLong {
        /// Its length.
        bytes: usize,
    },
    /// Pixels asked for on a live session (its frames come with its updates).
    #[error("a live session's frames come with its updates")]
    Live,
    /// More frames asked for at once than [`MAX_FRAMES_ASKED`].
    #[error("{asked} frames asked for at once: at most {MAX_FRAMES_ASKED}")]
    TooManyFrames {
        /// How many.
        asked: usize,
    },
    /// A binary message (browsers send JSON text).
    #[error("a binary message ({bytes} bytes): browsers send JSON text")]
    Binary {
        /// Its length.
        bytes: usize,
    },
}

/// A browser's messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ClientMessage {
    /// Take control (a commanding token only; refused while another browser holds it).
    TakeControl {
        /// Its id, for the reply.
        id: u64,
    },
    /// Give control back.
    ReleaseControl {
        /// Its id, for the reply.
        id: u64,
    },
    /// Do what the operator clicked (while holding control).
    Act {
        /// Its id, for the reply.
        id: u64,
        /// The click.
        action: Action,
    },
    /// Send the pixels of these recorded frames (review only; each comes as a
    /// [`ServerMessage::Pixels`], in order).
    Pixels {
        /// Its id, for a refusal.
        id: u64,
        /// The frames.
        frames: Vec<WantedFrame>,
    },
}

impl ClientMessage {
    /// The message's id.
    pub fn id(&self) -> u64 {
        match self {
            ClientMessage::TakeControl { id }
            | ClientMessage::ReleaseControl { id }
            | ClientMessage::Act { id, .. }
            | ClientMessage::Pixels { id, .. } => *id,
        }
    }
}

/// Why a message could not be read.
#[derive(Debug, Error)]
pub enum WireError {
    /// Shorter than its lengths say.
    #[error("the message ends {missing} bytes early")]
    Truncated {
        /// Bytes missing.
        missing: usize,
    },
    /// Its JSON is not a message.
    #[error("not a message: {0}")]
    Json(#[source] serde_json::Error),
    /// A frame's pixels do not decode, or do not fit the frame's size.
    #[error("camera {camera}'s {what} does not decode: {source}")]
    Image {
        /// The camera.
        camera: String,
        /// `colour` or `depth`.
        what: &'static str,
        /// The decoder's error.
        #[source]
        source: image::ImageError,
    },
    /// Decoded pixels of the wrong size.
    #[error("camera {camera}'s {what} is {got}, the frame says {want}")]
    Size {
        /// The camera.
        camera: String,
        /// `colour` or `depth`.
        what: &'static str,
        /// The decoded size, w x h.
        got: String,
        /// The frame's intrinsics' size, w x h.
        want: String,
    },
    /// Bytes after the last frame.
    #[error("{0} bytes after the message's end")]
    Trailing(usize),
    /// A recorded part's updates do not inflate.
    #[error("a recorded part does not inflate: {0}")]
    Inflate(#[source] std::io::Error),
    /// A frame's pixels could not be encoded (the server's side).
    #[error("cannot encode camera {camera}'s {what}: {source}")]
    Encode {
        /// The camera.
        camera: String,
        /// `colour` or `depth`.
        what: &'static str,
        /// The encoder's error.
        #[source]
        source: image::ImageError,
    },
}

/// Whether a view's depth goes with it: a look's views do (the 3D view draws their point
/// cloud), the live feed's do not.
fn sends_depth(message: &ServerMessage) -> bool {
    !matches!(message, ServerMessage::Update(Update::Feed(_)))
}

/// `message` as one binary WebSocket message.
pub fn encode(message: &ServerMessage) -> Result<Vec<u8>, WireError> {
    let header = serde_json::to_vec(message).map_err(WireError::Json)?;
    let mut out = Vec::with_capacity(header.len() + 4);
    push_chunk(&mut out, &header);
    match message {
        ServerMessage::Update(update) => {
            let depth = sends_depth(message);
            for view in update.views() {
                push_chunk(&mut out, &colour_jpeg(view)?);
                let png = if depth { depth_png(view)? } else { Vec::new() };
                push_chunk(&mut out, &png);
            }
        }
        ServerMessage::Recorded(part) => push_chunk(&mut out, &deflated(&part.updates)?),
        ServerMessage::Pixels(pixels) => {
            push_chunk(&mut out, &pixels.colour);
            push_chunk(&mut out, &pixels.depth);
        }
        _ => {}
    }
    Ok(out)
}

/// Reads a binary message back, frames' pixels restored.
pub fn decode(bytes: &[u8]) -> Result<ServerMessage, WireError> {
    let mut rest = bytes;
    let header = take_chunk(&mut rest)?;
    let mut message: ServerMessage = serde_json::from_slice(header).map_err(WireError::Json)?;
    match &mut message {
        ServerMessage::Update(update) => {
            for view in update.views_mut() {
                let colour = take_chunk(&mut rest)?;
                let depth = take_chunk(&mut rest)?;
                put_pixels(Arc::make_mut(view), colour, depth)?;
            }
        }
        ServerMessage::Recorded(part) => part.updates = inflated(take_chunk(&mut rest)?)?,
        ServerMessage::Pixels(pixels) => {
            pixels.colour = take_chunk(&mut rest)?.to_vec();
            pixels.depth = take_chunk(&mut rest)?.to_vec();
        }
        _ => {}
    }
    if !rest.is_empty() {
        return Err(WireError::Trailing(rest.len()));
    }
    Ok(message)
}

/// A recorded part's updates as deflated JSON (the fastest level: a long session is deflated
/// once, when it is served, and JSON shrinks ~5x even so).
fn deflated(updates: &[(f64, Update)]) -> Result<Vec<u8>, WireError> {
    let mut out = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
    serde_json::to_writer(&mut out, updates).map_err(WireError::Json)?;
    out.finish().map_err(WireError::Inflate)
}

fn inflated(bytes: &[u8]) -> Result<Vec<(f64, Update)>, WireError> {
    let reader = flate2::read::DeflateDecoder::new(bytes);
    serde_json::from_reader(reader).map_err(|e| match e.io_error_kind() {
        Some(_) => WireError::Inflate(e.into()),
        None => WireError::Json(e),
    })
}

fn push_chunk(out: &mut Vec<u8>, chunk: &[u8]) {
    // A chunk is at most a frame's PNG depth (< 1 MB) or an update's JSON: far below 4 GiB.
    let len = u32::try_from(chunk.len()).unwrap_or(u32::MAX);
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(chunk);
}

fn take_chunk<'a>(rest: &mut &'a [u8]) -> Result<&'a [u8], WireError> {
    let Some((len, tail)) = rest.split_first_chunk::<4>() else {
        return Err(WireError::Truncated {
            missing: 4 - rest.len(),
        });
    };
    let len = u32::from_le_bytes(*len) as usize;
    if tail.len() < len {
        return Err(WireError::Truncated {
            missing: len - tail.len(),
        });
    }
    let (chunk, tail) = tail.split_at(len);
    *rest = tail;
    Ok(chunk)
}

fn size_of(view: &View) -> (u32, u32) {
    (view.frame.intrinsics.width, view.frame.intrinsics.height)
}

/// The view's colour as JPEG (empty when the frame has no pixels, as a review's may not).
fn colour_jpeg(view: &View) -> Result<Vec<u8>, WireError> {
    let (w, h) = size_of(view);
    if view.frame.colour.len() != (w * h * 3) as usize {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY)
        .write_image(&view.frame.colour, w, h, ExtendedColorType::Rgb8)
        .map_err(|source| WireError::Encode {
            camera: view.camera.clone(),
            what: "colour",
            source,
        })?;
    Ok(out)
}

/// The view's depth as 16-bit greyscale PNG (the encoder takes native-endian samples).
fn depth_png(view: &View) -> Result<Vec<u8>, WireError> {
    let (w, h) = size_of(view);
    if view.frame.depth.len() != (w * h) as usize {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    PngEncoder::new(&mut out)
        .write_image(
            bytemuck::cast_slice(&view.frame.depth),
            w,
            h,
            ExtendedColorType::L16,
        )
        .map_err(|source| WireError::Encode {
            camera: view.camera.clone(),
            what: "depth",
            source,
        })?;
    Ok(out)
}

/// Puts `colour` (JPEG or PNG) and 16-bit PNG `depth` into `view` (either empty: left as it
/// is), refusing images that do not decode or do not fit the frame's size.
pub fn put_pixels(view: &mut View, colour: &[u8], depth: &[u8]) -> Result<(), WireError> {
    let (w, h) = size_of(view);
    let camera = view.camera.clone();
    let want = format!("{w}x{h}");
    let image = |bytes: &[u8], what| {
        let decoded = image::load_from_memory(bytes).map_err(|source| WireError::Image {
            camera: camera.clone(),
            what,
            source,
        })?;
        if (decoded.width(), decoded.height()) != (w, h) {
            return Err(WireError::Size {
                camera: camera.clone(),
                what,
                got: format!("{}x{}", decoded.width(), decoded.height()),
                want: want.clone(),
            });
        }
        Ok(decoded)
    };
    if !colour.is_empty() {
        view.frame.colour = image(colour, "colour")?.into_rgb8().into_raw();
    }
    if !depth.is_empty() {
        view.frame.depth = image(depth, "depth")?.into_luma16().into_raw();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use vader_core::camera::Intrinsics;
    use vader_core::hal::RgbdFrame;
    use vader_core::harvest::{Event, Stage};

    use super::*;
    use crate::flow::{Level, LogEntry, Source};

    /// A 64x48 frame: a smooth colour ramp (JPEG keeps it close) and varied depth.
    fn view(camera: &str) -> View {
        let (w, h) = (64u32, 48u32);
        let colour = (0..w * h)
            .flat_map(|i| [(i % w * 4) as u8, 128, (i / w * 5) as u8])
            .collect();
        let depth = (0..w * h).map(|i| 300 + (i % 500) as u16).collect();
        View {
            camera: camera.into(),
            frame: RgbdFrame {
                stamp: 1.0,
                intrinsics: Intrinsics {
                    width: w,
                    height: h,
                    fx: 60.0,
                    fy: 60.0,
                    cx: 32.0,
                    cy: 24.0,
                },
                colour,
                depth,
                depth_scale: 1e-4,
                camera_pose: nalgebra::Isometry3::translation(0.1, 0.2, 0.3),
                truth: None,
            },
            detections: Vec::new(),
        }
    }

    #[test]
    fn a_look_comes_back_with_its_colour_close_and_its_depth_exact() {
        let sent = view("gripper");
        let message = ServerMessage::Update(Update::Harvest(Event::Perceived {
            at: 1.5,
            stage: Stage::Scan,
            estimates: Vec::new(),
            views: vec![Arc::new(sent.clone())],
            compute: std::time::Duration::from_millis(40),
        }));
        let back = decode(&encode(&message).unwrap()).unwrap();
        let ServerMessage::Update(update) = back else {
            panic!("not an update: {back:?}");
        };
        let got = update.views()[0];
        assert!(got.frame.depth == sent.frame.depth, "depth is lossless");
        assert_eq!(got.frame.colour.len(), sent.frame.colour.len());
        let worst = got
            .frame
            .colour
            .iter()
            .zip(&sent.frame.colour)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst < 40, "JPEG strays {worst} levels");
        assert_eq!(got.frame.camera_pose, sent.frame.camera_pose);
    }

    #[test]
    fn the_live_feed_goes_without_depth() {
        let message = ServerMessage::Update(Update::Feed(Arc::new(view("cutter"))));
        let back = decode(&encode(&message).unwrap()).unwrap();
        let ServerMessage::Update(update) = back else {
            panic!("not an update");
        };
        let got = update.views()[0];
        assert!(got.frame.depth.is_empty());
        assert_eq!(got.frame.colour.len(), 64 * 48 * 3);
    }

    #[test]
    fn a_cut_short_message_is_refused_not_misread() {
        let message = ServerMessage::Update(Update::Log(LogEntry {
            at: 0.0,
            level: Level::Info,
            source: Source::Harvester,
            text: "started".into(),
        }));
        let bytes = encode(&message).unwrap();
        for cut in [0, 3, 4, bytes.len() - 1] {
            assert!(matches!(
                decode(&bytes[..cut]),
                Err(WireError::Truncated { .. })
            ));
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(decode(&longer), Err(WireError::Trailing(1))));
    }

    #[test]
    fn pixels_of_the_wrong_size_are_refused() {
        let message = ServerMessage::Update(Update::Feed(Arc::new(view("cutter"))));
        let mut bytes = encode(&message).unwrap();
        // The header says 64x48: claim a 32-pixel-wide frame instead.
        let header_len = u32::from_le_bytes(bytes[..4].try_into().unwrap()) as usize;
        let header = String::from_utf8(bytes[4..4 + header_len].to_vec()).unwrap();
        let narrower = header.replacen("\"width\":64", "\"width\":32", 1);
        assert_ne!(header, narrower, "the header names the width");
        let mut edited = (narrower.len() as u32).to_le_bytes().to_vec();
        edited.extend_from_slice(narrower.as_bytes());
        edited.extend_from_slice(&bytes.split_off(4 + header_len));
        assert!(matches!(decode(&edited), Err(WireError::Size { .. })));
    }

    #[test]
    fn a_recorded_part_travels_deflated_and_comes_back_whole() {
        let log = |i: usize| {
            Update::Log(LogEntry {
                at: i as f64,
                level: Level::Info,
                source: Source::Harvester,
                text: format!("line {i} of a long and repetitive session log"),
            })
        };
        let updates: Vec<(f64, Update)> = (0..500).map(|i| (i as f64 * 0.1, log(i))).collect();
        let json = serde_json::to_vec(&updates).unwrap().len();
        let message = ServerMessage::Recorded(RecordedPart {
            file: "s.mcap".into(),
            first: 1000,
            total: 2000,
            updates,
        });
        let bytes = encode(&message).unwrap();
        assert!(
            bytes.len() * 4 < json,
            "{} bytes for {json} of JSON",
            bytes.len()
        );
        let ServerMessage::Recorded(back) = decode(&bytes).unwrap() else {
            panic!("not a recorded part");
        };
        assert_eq!(
            (back.first, back.total, back.updates.len()),
            (1000, 2000, 500)
        );
        assert!(matches!(&back.updates[499].1, Update::Log(e) if e.text.starts_with("line 499")));
        // Bytes that are not deflate are refused, not misread.
        let header_len = u32::from_le_bytes(bytes[..4].try_into().unwrap()) as usize;
        let mut broken = bytes[..4 + header_len].to_vec();
        broken.extend_from_slice(&5u32.to_le_bytes());
        broken.extend_from_slice(b"\xff\xff\xff\xff\xff");
        assert!(matches!(
            decode(&broken),
            Err(WireError::Inflate(_) | WireError::Json(_))
        ));
    }

    #[test]
    fn recorded_pixels_go_into_their_view_as_recorded() {
        let sent = view("gripper");
        let mut bare = sent.clone();
        bare.frame.colour.clear();
        bare.frame.depth.clear();
        let message = ServerMessage::Pixels(FramePixels {
            camera: "gripper".into(),
            stamp: 1_000_000_000,
            colour: colour_jpeg(&sent).unwrap(),
            depth: depth_png(&sent).unwrap(),
        });
        let ServerMessage::Pixels(back) = decode(&encode(&message).unwrap()).unwrap() else {
            panic!("not pixels");
        };
        put_pixels(&mut bare, &back.colour, &back.depth).unwrap();
        assert_eq!(bare.frame.depth, sent.frame.depth);
        assert_eq!(bare.frame.colour.len(), sent.frame.colour.len());
        // Pixels of another size are refused and leave the view as it was.
        let mut small = view("gripper");
        small.frame.intrinsics.width = 32;
        small.frame.colour.clear();
        assert!(matches!(
            put_pixels(&mut small, &back.colour, &[]),
            Err(WireError::Size { .. })
        ));
        assert!(small.frame.colour.is_empty());
    }
}
