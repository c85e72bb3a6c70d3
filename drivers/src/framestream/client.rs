//! A palm camera reached over a frame stream, behind [`RgbdCamera`]: it asks for a frame and
//! waits for it (the rig captures when asked). Where the camera is comes from whoever knows where
//! its arm is, as for a RealSense camera ([`PoseSource`]).

use std::io::Write;
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use vader_core::camera::Intrinsics;
use vader_core::hal::{CameraPlacement, Cause, HalError, RgbdCamera, RgbdFrame};

use super::protocol::{ASK, Hello, StreamError, StreamFrame};

/// Where the camera is now (see [`CameraPlacement`]).
pub type PoseSource = CameraPlacement;

/// Why a frame stream did not open.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// Nothing answered at the address.
    #[error("cannot reach the camera at {addr}: {source}")]
    Connect {
        /// The address.
        addr: SocketAddr,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
    /// Something answered, not a frame stream, or not this camera.
    #[error("the camera at {addr}: {source}")]
    Hello {
        /// The address.
        addr: SocketAddr,
        /// What was wrong.
        #[source]
        source: StreamError,
    },
}

/// A camera on a frame stream.
pub struct StreamCamera {
    name: String,
    stream: TcpStream,
    hello: Hello,
    pose: PoseSource,
}

impl StreamCamera {
    /// Connects to the camera at `addr` within `timeout` (each frame waits as long), placed by
    /// `pose`; `name` is the camera's name in the rig.
    pub fn connect(
        name: &str,
        addr: SocketAddr,
        timeout: Duration,
        pose: PoseSource,
    ) -> Result<StreamCamera, OpenError> {
        let connect = |source| OpenError::Connect { addr, source };
        let mut stream = TcpStream::connect_timeout(&addr, timeout).map_err(connect)?;
        stream.set_read_timeout(Some(timeout)).map_err(connect)?;
        stream.set_write_timeout(Some(timeout)).map_err(connect)?;
        stream.set_nodelay(true).map_err(connect)?;
        let hello = Hello::read(&mut stream).map_err(|source| OpenError::Hello { addr, source })?;
        Ok(StreamCamera {
            name: name.to_string(),
            stream,
            hello,
            pose,
        })
    }

    /// The camera's name as the rig serving it gives it.
    pub fn served_as(&self) -> &str {
        &self.hello.camera
    }

    fn lost(&self, cause: StreamError) -> HalError {
        HalError::Disconnected {
            device: self.name.clone(),
            cause: Cause::of(cause),
        }
    }
}

impl RgbdCamera for StreamCamera {
    fn name(&self) -> &str {
        &self.name
    }

    fn intrinsics(&self) -> Intrinsics {
        self.hello.intrinsics
    }

    fn capture(&mut self) -> Result<RgbdFrame, HalError> {
        // Placed as the frame is asked for: the rig captures at once.
        let camera_pose = (self.pose)()?;
        self.stream
            .write_all(&[ASK])
            .map_err(|e| self.lost(StreamError::Io(e)))?;
        let frame = StreamFrame::read(&mut self.stream, &self.hello).map_err(|e| self.lost(e))?;
        Ok(RgbdFrame {
            stamp: frame.header.stamp,
            intrinsics: self.hello.intrinsics,
            colour: frame.colour,
            depth: frame.depth,
            depth_scale: self.hello.depth_scale,
            camera_pose,
            truth: None,
        })
    }
}
