//! The hardware-in-the-loop rig's camera link. A D405 has no wire protocol to copy (librealsense
//! speaks USB to it), and the existing network ones do not fit: RTSP and WebRTC carry lossy video
//! codecs that cannot hold 16-bit depth, ROS's topics need ROS, and Foxglove's WebSocket would
//! make each camera driver a Foxglove client discovering channels. So the rig serves each palm
//! camera as a small documented stream of its own ([`protocol`]): a hello with the intrinsics
//! and the depth units, then, per ask, one frame of RGB8 colour and 16-bit depth with its
//! timestamp, uncompressed (about 2 MB at 848 x 480: nothing on a loopback or a wired link).
//!
//! One difference from a real camera, on purpose: a D405 streams at 30 fps and its driver takes
//! the latest frame; the rig captures (renders) a frame when asked, so that it renders only what
//! is used. A frame's age at capture is then the render time rather than up to a frame period.

pub mod client;
pub mod protocol;
pub mod server;

pub use client::{OpenError, PoseSource, StreamCamera};
pub use server::FrameServer;

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use nalgebra::Isometry3;
    use vader_core::camera::Intrinsics;
    use vader_core::hal::{HalError, RgbdCamera, RgbdFrame};

    use super::*;

    /// A camera whose frames count up: pixel i of frame n is n + i.
    struct Counting {
        frames: u16,
    }

    impl RgbdCamera for Counting {
        fn name(&self) -> &str {
            "gripper camera"
        }

        fn intrinsics(&self) -> Intrinsics {
            Intrinsics {
                width: 8,
                height: 6,
                fx: 10.0,
                fy: 10.0,
                cx: 4.0,
                cy: 3.0,
            }
        }

        fn capture(&mut self) -> Result<RgbdFrame, HalError> {
            self.frames += 1;
            let n = self.frames;
            Ok(RgbdFrame {
                stamp: f64::from(n) * 0.5,
                intrinsics: self.intrinsics(),
                colour: (0..8 * 6 * 3).map(|i| (i as u16 + n) as u8).collect(),
                depth: (0..8 * 6).map(|i| i as u16 * 100 + n).collect(),
                depth_scale: 1e-4,
                camera_pose: Isometry3::identity(),
                truth: None,
            })
        }
    }

    #[test]
    fn a_served_camera_gives_its_frames_placed_by_its_arm() {
        let server = FrameServer::start(
            Box::new(Counting { frames: 0 }),
            1e-4,
            "127.0.0.1:0".parse().unwrap(),
        )
        .unwrap();
        let placed = Isometry3::translation(0.1, 0.2, 0.3);
        let mut camera = StreamCamera::connect(
            "gripper camera",
            server.addr(),
            Duration::from_secs(2),
            Box::new(move || Ok(placed)),
        )
        .unwrap();
        assert_eq!(camera.served_as(), "gripper camera");
        assert_eq!(camera.intrinsics().width, 8);
        for n in 1..=3u16 {
            let frame = camera.capture().unwrap();
            assert_eq!(frame.stamp, f64::from(n) * 0.5);
            assert_eq!(frame.colour[5], 5 + n as u8);
            assert_eq!(frame.depth[7], 700 + n);
            assert_eq!((frame.depth_scale, frame.camera_pose), (1e-4, placed));
        }
        // The rig going away is a lost camera, not a hang.
        drop(server);
        assert!(matches!(
            camera.capture(),
            Err(HalError::Disconnected { .. })
        ));
    }

    #[test]
    fn something_else_at_the_address_is_refused_at_connect() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let talker = std::thread::spawn(move || {
            use std::io::Write;
            let (mut stream, _) = listener.accept().unwrap();
            let _ = stream.write_all(b"SSH-2.0-OpenSSH_9.2\r\n");
        });
        let opened = StreamCamera::connect(
            "cutter camera",
            addr,
            Duration::from_secs(2),
            Box::new(|| Ok(Isometry3::identity())),
        );
        assert!(matches!(opened, Err(OpenError::Hello { .. })));
        talker.join().unwrap();
    }
}
