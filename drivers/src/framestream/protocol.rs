//! The frame stream's bytes: a hello when a client connects, a one-byte ask per frame, and a
//! frame per ask. Integers are big-endian, depth samples little-endian (as the frame holds them).
//!
//! - **Hello** (server to client, once): `VFS1`, a u32 length, then JSON: the camera's name, its
//!   intrinsics and its metres per depth unit.
//! - **Ask** (client to server): the byte [`ASK`]: capture a frame now.
//! - **Frame** (server to client, one per ask): `VFR1`, a u32 length, then JSON (the stamp, s of
//!   the rig's clock, and the width and height), then width x height x 3 bytes of colour (sRGB,
//!   RGB interleaved, row-major from the top-left), then width x height u16 depth samples (in
//!   the hello's units; 0: no reading).
//!
//! Hand-written: it is this project's own link (see the module above for why).

use serde::{Deserialize, Serialize};
use thiserror::Error;
use vader_core::camera::Intrinsics;

/// What opens a hello.
pub const HELLO_MAGIC: &[u8; 4] = b"VFS1";
/// What opens a frame.
pub const FRAME_MAGIC: &[u8; 4] = b"VFR1";
/// The byte that asks for a frame.
pub const ASK: u8 = 0x01;
/// The largest JSON part taken, bytes (a hello or a frame header is under 300).
pub const MAX_JSON: usize = 4096;
/// The largest image side taken, px (a D405 streams at most 1280 x 720).
pub const MAX_SIDE: u32 = 2048;

/// What the camera is, sent once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// The camera's name (the arm it rides on, e.g. `gripper camera`).
    pub camera: String,
    /// Its pinhole model (depth is aligned to colour).
    pub intrinsics: Intrinsics,
    /// Metres per depth unit.
    pub depth_scale: f64,
}

/// A frame's header.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameHeader {
    /// When it was exposed, s of the rig's clock.
    pub stamp: f64,
    /// Its width, px.
    pub width: u32,
    /// Its height, px.
    pub height: u32,
}

/// One frame's pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamFrame {
    /// Its header.
    pub header: FrameHeader,
    /// Colour, RGB8.
    pub colour: Vec<u8>,
    /// Depth samples.
    pub depth: Vec<u16>,
}

/// Bytes that are not the stream's.
#[derive(Debug, Error)]
pub enum StreamError {
    /// Not the magic expected.
    #[error("not a frame stream: {0:?} where {1:?} was due")]
    Magic([u8; 4], &'static [u8; 4]),
    /// A JSON part longer than [`MAX_JSON`].
    #[error("a {0}-byte header: at most {MAX_JSON}")]
    TooLong(usize),
    /// The JSON part does not read.
    #[error("a header that does not read: {0}")]
    Json(#[source] serde_json::Error),
    /// An image larger than [`MAX_SIDE`] a side, or empty.
    #[error("a {0} x {1} frame: each side 1 to {MAX_SIDE} px")]
    Size(u32, u32),
    /// The frame's size is not the hello's.
    #[error("a {got:?} frame from a camera that said {want:?}")]
    Mismatch {
        /// The frame's width and height.
        got: (u32, u32),
        /// The hello's.
        want: (u32, u32),
    },
    /// The link failed or ended early.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

fn json_part(magic: &[u8; 4], json: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + json.len());
    out.extend_from_slice(magic);
    out.extend_from_slice(&(json.len() as u32).to_be_bytes());
    out.extend_from_slice(json);
    out
}

fn read_json<T: for<'de> Deserialize<'de>>(
    read: &mut impl std::io::Read,
    magic: &'static [u8; 4],
) -> Result<T, StreamError> {
    let mut opening = [0u8; 8];
    read.read_exact(&mut opening)?;
    let got: [u8; 4] = [opening[0], opening[1], opening[2], opening[3]];
    if &got != magic {
        return Err(StreamError::Magic(got, magic));
    }
    let len = u32::from_be_bytes([opening[4], opening[5], opening[6], opening[7]]) as usize;
    if len > MAX_JSON {
        return Err(StreamError::TooLong(len));
    }
    let mut json = vec![0u8; len];
    read.read_exact(&mut json)?;
    serde_json::from_slice(&json).map_err(StreamError::Json)
}

impl Hello {
    /// Its bytes.
    pub fn encode(&self) -> Vec<u8> {
        // A hello is plain data: it always serialises.
        json_part(HELLO_MAGIC, &serde_json::to_vec(self).unwrap_or_default())
    }

    /// Reads a hello from `read`, checking its image size.
    pub fn read(read: &mut impl std::io::Read) -> Result<Hello, StreamError> {
        let hello: Hello = read_json(read, HELLO_MAGIC)?;
        let (w, h) = (hello.intrinsics.width, hello.intrinsics.height);
        if !(1..=MAX_SIDE).contains(&w) || !(1..=MAX_SIDE).contains(&h) {
            return Err(StreamError::Size(w, h));
        }
        Ok(hello)
    }
}

impl StreamFrame {
    /// Its bytes.
    pub fn encode(&self) -> Vec<u8> {
        let header = serde_json::to_vec(&self.header).unwrap_or_default();
        let mut out = json_part(FRAME_MAGIC, &header);
        out.reserve(self.colour.len() + 2 * self.depth.len());
        out.extend_from_slice(&self.colour);
        for d in &self.depth {
            out.extend_from_slice(&d.to_le_bytes());
        }
        out
    }

    /// Reads a frame from `read`, which must be `hello`'s size.
    pub fn read(read: &mut impl std::io::Read, hello: &Hello) -> Result<StreamFrame, StreamError> {
        let header: FrameHeader = read_json(read, FRAME_MAGIC)?;
        let want = (hello.intrinsics.width, hello.intrinsics.height);
        if (header.width, header.height) != want {
            return Err(StreamError::Mismatch {
                got: (header.width, header.height),
                want,
            });
        }
        let pixels = (header.width * header.height) as usize;
        let mut colour = vec![0u8; pixels * 3];
        read.read_exact(&mut colour)?;
        let mut raw = vec![0u8; pixels * 2];
        read.read_exact(&mut raw)?;
        let depth = raw
            .chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .collect();
        Ok(StreamFrame {
            header,
            colour,
            depth,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hello(width: u32, height: u32) -> Hello {
        Hello {
            camera: "gripper camera".into(),
            intrinsics: Intrinsics {
                width,
                height,
                fx: 400.0,
                fy: 400.0,
                cx: width as f64 / 2.0,
                cy: height as f64 / 2.0,
            },
            depth_scale: 1e-4,
        }
    }

    #[test]
    fn a_hello_and_a_frame_come_back_as_sent() {
        let hello = hello(4, 3);
        let back = Hello::read(&mut hello.encode().as_slice()).unwrap();
        assert_eq!(back, hello);
        let frame = StreamFrame {
            header: FrameHeader {
                stamp: 12.5,
                width: 4,
                height: 3,
            },
            colour: (0..36).collect(),
            depth: (0..12).map(|i| 1000 + i * 300).collect(),
        };
        let bytes = frame.encode();
        assert_eq!(
            bytes.len(),
            8 + bytes[4..8].iter().fold(0, |a, &b| a * 256 + b as usize) + 36 + 24
        );
        assert_eq!(
            StreamFrame::read(&mut bytes.as_slice(), &hello).unwrap(),
            frame
        );
    }

    #[test]
    fn bytes_that_are_not_the_stream_are_refused() {
        let hello = hello(4, 3);
        assert!(matches!(
            Hello::read(&mut b"GET / HTTP/1.1\r\n".as_slice()),
            Err(StreamError::Magic(..))
        ));
        let mut long = HELLO_MAGIC.to_vec();
        long.extend_from_slice(&(1u32 << 30).to_be_bytes());
        assert!(matches!(
            Hello::read(&mut long.as_slice()),
            Err(StreamError::TooLong(_))
        ));
        let huge = self::hello(100_000, 3).encode();
        assert!(matches!(
            Hello::read(&mut huge.as_slice()),
            Err(StreamError::Size(100_000, 3))
        ));
        let other = StreamFrame {
            header: FrameHeader {
                stamp: 0.0,
                width: 2,
                height: 2,
            },
            colour: vec![0; 12],
            depth: vec![0; 4],
        }
        .encode();
        assert!(matches!(
            StreamFrame::read(&mut other.as_slice(), &hello),
            Err(StreamError::Mismatch { .. })
        ));
        let good = StreamFrame {
            header: FrameHeader {
                stamp: 0.0,
                width: 4,
                height: 3,
            },
            colour: vec![0; 36],
            depth: vec![0; 12],
        }
        .encode();
        assert!(matches!(
            StreamFrame::read(&mut &good[..good.len() - 1], &hello),
            Err(StreamError::Io(_))
        ));
    }
}
