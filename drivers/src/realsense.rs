//! Intel RealSense D405 palm cameras through librealsense2 (the `realsense` feature; a user
//! installs librealsense2 2.56): colour (RGB8) and depth (Z16) at 848x480 and 30 fps, depth
//! aligned to colour by librealsense's align block, the intrinsics from the colour stream and the
//! depth scale from each depth frame; each camera chosen by its serial number. Where the camera
//! is comes from whoever knows where its arm is ([`PoseSource`]).

use std::collections::HashSet;
use std::error::Error as StdError;
use std::ffi::CString;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::{Duration, Instant};

use realsense_rust::config::Config;
use realsense_rust::context::Context;
use realsense_rust::frame::{ColorFrame, DepthFrame, PixelKind};
use realsense_rust::kind::{Rs2CameraInfo, Rs2Format, Rs2ProductLine, Rs2StreamKind};
use realsense_rust::pipeline::{ActivePipeline, InactivePipeline};
use realsense_rust::processing_blocks::align::Align;
use thiserror::Error;
use vader_core::camera::Intrinsics;
use vader_core::hal::{Cause, HalError, RgbdCamera, RgbdFrame};

/// The stream size and rate, as the pipeline was tuned for.
pub const WIDTH: usize = 848;
/// See [`WIDTH`].
pub const HEIGHT: usize = 480;
/// Frames a second.
pub const FPS: usize = 30;
/// The longest wait for a frame.
const FRAME_TIMEOUT: Duration = Duration::from_secs(1);

/// Where the camera is now (see [`vader_core::hal::CameraPlacement`]).
pub type PoseSource = vader_core::hal::CameraPlacement;

/// Why a D405 did not open or give a frame.
#[derive(Debug, Error)]
pub enum RealSenseError {
    /// librealsense refused a step (`step` says which).
    #[error("{step}: {source}")]
    Step {
        /// What was being done.
        step: &'static str,
        /// librealsense's error.
        #[source]
        source: Box<dyn StdError + Send + Sync>,
    },
    /// No connected camera has the serial number asked for.
    #[error("no D400-series camera with serial {serial} (connected: {})", if connected.is_empty() { "none".to_string() } else { connected.join(", ") })]
    NotConnected {
        /// The serial number asked for.
        serial: String,
        /// Those of the cameras connected.
        connected: Vec<String>,
    },
    /// The serial number holds a NUL byte (librealsense takes C strings).
    #[error("the serial number {0:?} holds a NUL byte")]
    Serial(String),
    /// The pipeline started without a colour stream.
    #[error("the colour stream did not start")]
    NoColourStream,
    /// A frame set lacks `colour` or `depth`.
    #[error("a frame set without {0}")]
    Missing(&'static str),
    /// A frame of another size than the stream's.
    #[error("frames of {}x{} and {}x{}, not the stream's size", colour.0, colour.1, depth.0, depth.1)]
    Size {
        /// The colour frame's width and height, px.
        colour: (usize, usize),
        /// The depth frame's.
        depth: (usize, usize),
    },
    /// Pixels of another format than the stream's (`colour that is not RGB8`).
    #[error("{0} that is not {1}")]
    Format(&'static str, &'static str),
}

/// librealsense's error while doing `step` (its processing blocks speak `anyhow`, the rest its
/// own error types: both become the source).
fn step<E: Into<Box<dyn StdError + Send + Sync>>>(
    step: &'static str,
) -> impl FnOnce(E) -> RealSenseError {
    move |error| RealSenseError::Step {
        step,
        source: error.into(),
    }
}

/// The serial numbers of the connected D400-series cameras.
pub fn serials() -> Result<Vec<String>, RealSenseError> {
    let context = Context::new().map_err(step("librealsense"))?;
    let line = HashSet::from([Rs2ProductLine::D400]);
    Ok(context
        .query_devices(line)
        .iter()
        .filter_map(|d| d.info(Rs2CameraInfo::SerialNumber))
        .map(|s| s.to_string_lossy().into_owned())
        .collect())
}

/// A D405 streaming colour and aligned depth. librealsense's objects stay on a thread of the
/// camera's own (its align block may not move between threads); captures are asked of it.
pub struct D405 {
    name: String,
    intrinsics: Intrinsics,
    pose: PoseSource,
    requests: Sender<()>,
    frames: Receiver<Result<Pixels, RealSenseError>>,
    epoch: Instant,
}

/// One aligned capture.
struct Pixels {
    colour: Vec<u8>,
    depth: Vec<u16>,
    depth_scale: f64,
}

/// The camera's streams, on its thread.
struct Streams {
    pipeline: ActivePipeline,
    align: Align,
    pixels: usize,
}

impl D405 {
    /// Opens the camera with `serial` as `name`, streaming at [`WIDTH`]x[`HEIGHT`], [`FPS`].
    pub fn open(name: &str, serial: &str, pose: PoseSource) -> Result<D405, HalError> {
        let fail = |cause: Cause| HalError::Disconnected {
            device: name.into(),
            cause,
        };
        let (requests, asked) = channel::<()>();
        let (send, frames) = channel();
        let (ready, started) = channel();
        let serial = serial.to_string();
        std::thread::Builder::new()
            .name(format!("{name} D405"))
            .spawn(move || match Streams::start(&serial) {
                Ok((mut streams, intrinsics)) => {
                    let _ = ready.send(Ok(intrinsics));
                    while asked.recv().is_ok() {
                        if send.send(streams.capture()).is_err() {
                            break;
                        }
                    }
                }
                Err(e) => {
                    let _ = ready.send(Err(e));
                }
            })
            .map_err(|e| {
                fail(Cause::said(format!(
                    "cannot start the camera's thread: {e}"
                )))
            })?;
        let intrinsics = started
            .recv()
            .map_err(|_| fail(Cause::said("the camera's thread stopped")))?
            .map_err(|e| fail(Cause::of(e)))?;
        Ok(D405 {
            name: name.into(),
            intrinsics,
            pose,
            requests,
            frames,
            epoch: Instant::now(),
        })
    }
}

impl Streams {
    fn start(serial: &str) -> Result<(Streams, Intrinsics), RealSenseError> {
        let context = Context::new().map_err(step("librealsense"))?;
        let found = serials()?;
        if !found.iter().any(|s| s == serial) {
            return Err(RealSenseError::NotConnected {
                serial: serial.into(),
                connected: found,
            });
        }
        let serial =
            CString::new(serial).map_err(|_| RealSenseError::Serial(serial.to_string()))?;
        let mut config = Config::new();
        config
            .enable_device_from_serial(&serial)
            .and_then(|c| c.disable_all_streams())
            .and_then(|c| {
                c.enable_stream(
                    Rs2StreamKind::Color,
                    None,
                    WIDTH,
                    HEIGHT,
                    Rs2Format::Rgb8,
                    FPS,
                )
            })
            .and_then(|c| {
                c.enable_stream(
                    Rs2StreamKind::Depth,
                    None,
                    WIDTH,
                    HEIGHT,
                    Rs2Format::Z16,
                    FPS,
                )
            })
            .map_err(step("configuring the streams"))?;
        let pipeline = InactivePipeline::try_from(&context)
            .map_err(step("the pipeline"))?
            .start(Some(config))
            .map_err(step("starting the streams"))?;
        let colour = pipeline
            .profile()
            .streams()
            .iter()
            .find(|s| s.kind() == Rs2StreamKind::Color)
            .ok_or(RealSenseError::NoColourStream)?
            .intrinsics()
            .map_err(step("the colour intrinsics"))?;
        let intrinsics = Intrinsics {
            width: colour.width() as u32,
            height: colour.height() as u32,
            fx: colour.fx() as f64,
            fy: colour.fy() as f64,
            cx: colour.ppx() as f64,
            cy: colour.ppy() as f64,
        };
        let align = Align::new(Rs2StreamKind::Color, 1).map_err(step("the align block"))?;
        let pixels = colour.width() * colour.height();
        Ok((
            Streams {
                pipeline,
                align,
                pixels,
            },
            intrinsics,
        ))
    }

    fn capture(&mut self) -> Result<Pixels, RealSenseError> {
        let frames = self
            .pipeline
            .wait(Some(FRAME_TIMEOUT))
            .map_err(step("no frame within 1 s"))?;
        self.align.queue(frames).map_err(step("aligning"))?;
        let aligned = self.align.wait(FRAME_TIMEOUT).map_err(step("aligning"))?;
        let colour = aligned
            .frames_of_type::<ColorFrame>()
            .into_iter()
            .next()
            .ok_or(RealSenseError::Missing("colour"))?;
        let depth = aligned
            .frames_of_type::<DepthFrame>()
            .into_iter()
            .next()
            .ok_or(RealSenseError::Missing("depth"))?;
        if colour.width() * colour.height() != self.pixels
            || depth.width() * depth.height() != self.pixels
        {
            return Err(RealSenseError::Size {
                colour: (colour.width(), colour.height()),
                depth: (depth.width(), depth.height()),
            });
        }
        let mut rgb = Vec::with_capacity(self.pixels * 3);
        for pixel in colour.iter() {
            match pixel {
                PixelKind::Rgb8 { r, g, b } => rgb.extend([*r, *g, *b]),
                _ => return Err(RealSenseError::Format("colour", "RGB8")),
            }
        }
        let mut z = Vec::with_capacity(self.pixels);
        for pixel in depth.iter() {
            match pixel {
                PixelKind::Z16 { depth } => z.push(*depth),
                _ => return Err(RealSenseError::Format("depth", "Z16")),
            }
        }
        let depth_scale = depth.depth_units().map_err(step("the depth units"))? as f64;
        Ok(Pixels {
            colour: rgb,
            depth: z,
            depth_scale,
        })
    }
}

impl RgbdCamera for D405 {
    fn name(&self) -> &str {
        &self.name
    }

    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn capture(&mut self) -> Result<RgbdFrame, HalError> {
        let camera_pose = (self.pose)()?;
        let lost = |words: &str| HalError::Disconnected {
            device: self.name.clone(),
            cause: Cause::said(words),
        };
        self.requests
            .send(())
            .map_err(|_| lost("the camera's thread stopped"))?;
        let pixels = self
            .frames
            .recv_timeout(3 * FRAME_TIMEOUT)
            .map_err(|_| lost("the camera's thread stopped answering"))?
            .map_err(|e| HalError::Protocol {
                device: self.name.clone(),
                cause: Cause::of(e),
            })?;
        Ok(RgbdFrame {
            stamp: self.epoch.elapsed().as_secs_f64(),
            intrinsics: self.intrinsics,
            colour: pixels.colour,
            depth: pixels.depth,
            depth_scale: pixels.depth_scale,
            camera_pose,
            truth: None,
        })
    }
}
