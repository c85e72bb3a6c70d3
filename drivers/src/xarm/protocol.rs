//! The UFactory xArm private TCP protocol's byte format: command frames on port 502 and the
//! real-time report stream (port 30003), encoded and decoded with every malformation reported.
//!
//! A command frame is a 7-byte header (transaction id u16 big-endian, protocol u16 BE = 0x0002,
//! or 0x0003, which UFactory's SDK switches to on firmware 1.8.6 and later, length u16 BE
//! counting the register byte and everything after it, register u8) and a payload.
//! A reply repeats the header, then carries a status byte (error, warning, not ready, invalid
//! flags) and its data. Floats are f32 little-endian. A report is a u32 BE length, then state
//! and mode in one byte, a command count, seven joint angles, the tool pose and seven torques.
//!
//! Hand-written: the protocol is UFactory's own, and no Rust crate implements it.

use thiserror::Error;

/// The protocol identifier in every command frame VADER sends.
pub const PROTOCOL: u16 = 0x0002;
/// The identifier UFactory's SDK uses with firmware 1.8.6 and later (the same frames; the
/// controller echoes whichever a request carries).
pub const PROTOCOL_WITH_HEARTBEAT: u16 = 0x0003;
/// Bytes before a frame's payload: transaction id, protocol, length, register.
pub const HEADER: usize = 7;
/// Largest payload a frame may declare: the length field is a u16 that also counts the register.
pub const MAX_PAYLOAD: usize = u16::MAX as usize - 1;

/// The command registers VADER uses, and those UFactory's SDK reads on connect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Register {
    /// Read the firmware version: 40 bytes of text, NUL-padded (`axis,type,robot SN,control
    /// box SN,vX.Y.Z`).
    GetVersion = 1,
    /// Read the serial numbers: 40 bytes, the robot's, a NUL, the control box's, NUL-padded.
    GetRobotSn = 2,
    /// Enable motion: axis (8 = all), enable flag.
    MotionEnable = 11,
    /// Set the controller state: 0 motion, 3 pause, 4 stop.
    SetState = 12,
    /// Read the controller state.
    GetState = 13,
    /// Read the number of motion commands queued: u16 big-endian.
    GetCmdNum = 14,
    /// Read the error and warning codes.
    GetError = 15,
    /// Clear the error.
    CleanError = 16,
    /// Clear the warning.
    CleanWarning = 17,
    /// Set the motion mode: 0 position, 1 servo, 4 joint velocity, 5 Cartesian velocity.
    SetMode = 19,
    /// Straight-line move: x, y, z mm, roll, pitch, yaw rad, speed, acceleration, time.
    MoveLine = 21,
    /// Joint move: seven joints rad, speed, acceleration, time.
    MoveJoint = 23,
    /// Servo joint target (servo mode): the move-joint payload.
    ServoJoint = 29,
    /// Set the tool centre point offset: x, y, z mm, roll, pitch, yaw rad.
    SetTcpOffset = 35,
    /// Read the tool centre point pose.
    GetTcpPose = 41,
    /// Read the joint positions.
    GetJoints = 42,
    /// Read the DH parameters.
    GetDh = 67,
}

impl Register {
    /// Every register, for decoding.
    pub const ALL: [Register; 17] = [
        Register::GetVersion,
        Register::GetRobotSn,
        Register::GetCmdNum,
        Register::MotionEnable,
        Register::SetState,
        Register::GetState,
        Register::GetError,
        Register::CleanError,
        Register::CleanWarning,
        Register::SetMode,
        Register::MoveLine,
        Register::MoveJoint,
        Register::ServoJoint,
        Register::SetTcpOffset,
        Register::GetTcpPose,
        Register::GetJoints,
        Register::GetDh,
    ];

    /// The register with this number.
    pub fn from_u8(value: u8) -> Option<Register> {
        Register::ALL.into_iter().find(|r| *r as u8 == value)
    }
}

/// The status byte of a reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Status(pub u8);

impl Status {
    /// The controller is in error.
    pub const ERROR: u8 = 0x40;
    /// The controller has a warning.
    pub const WARNING: u8 = 0x20;
    /// The controller is not ready to move (not enabled, or not in the motion state).
    pub const NOT_READY: u8 = 0x10;
    /// The command was invalid.
    pub const INVALID: u8 = 0x08;

    /// Whether the controller reports an error.
    pub fn error(self) -> bool {
        self.0 & Self::ERROR != 0
    }

    /// Whether the controller reports a warning.
    pub fn warning(self) -> bool {
        self.0 & Self::WARNING != 0
    }

    /// Whether the controller is not ready to move.
    pub fn not_ready(self) -> bool {
        self.0 & Self::NOT_READY != 0
    }

    /// Whether the command was rejected as invalid.
    pub fn invalid(self) -> bool {
        self.0 & Self::INVALID != 0
    }
}

/// A frame that cannot be decoded.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum ProtocolError {
    /// The protocol field is neither 0x0002 nor 0x0003.
    #[error("protocol field {0:#06x}, expected 0x0002 or 0x0003")]
    Protocol(u16),
    /// The length field is too small for what the frame must hold.
    #[error("length field {0} is too small for a frame")]
    Length(u16),
    /// A payload or report is not the size its register or format needs.
    #[error("{what}: {got} bytes, expected {expected}")]
    Size {
        /// What was being decoded.
        what: &'static str,
        /// Bytes present.
        got: usize,
        /// Bytes needed.
        expected: usize,
    },
    /// A payload too large for the length field.
    #[error("payload of {0} bytes does not fit a frame")]
    TooLarge(usize),
}

/// A command frame (client to controller).
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// Transaction id, echoed by the reply.
    pub transaction: u16,
    /// The protocol identifier, echoed by the reply.
    pub protocol: u16,
    /// The register's number (one VADER does not know still gets an answer).
    pub register: u8,
    /// The register's arguments.
    pub payload: Vec<u8>,
}

/// A reply frame (controller to client).
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// Transaction id of the request it answers.
    pub transaction: u16,
    /// The request's protocol identifier.
    pub protocol: u16,
    /// The register's number it answers.
    pub register: u8,
    /// The controller's status flags.
    pub status: Status,
    /// The register's data.
    pub data: Vec<u8>,
}

fn header(out: &mut Vec<u8>, transaction: u16, protocol: u16, length: usize, register: u8) {
    out.extend_from_slice(&transaction.to_be_bytes());
    out.extend_from_slice(&protocol.to_be_bytes());
    out.extend_from_slice(&(length as u16).to_be_bytes());
    out.push(register);
}

/// A whole frame found at the start of a buffer.
struct Frame<'a> {
    transaction: u16,
    protocol: u16,
    register: u8,
    /// The bytes after the register.
    body: &'a [u8],
    /// The frame's total length.
    used: usize,
}

/// The frame at the start of `buffer`, once its bytes have all arrived; `Ok(None)` while it is
/// incomplete.
fn split(buffer: &[u8]) -> Result<Option<Frame<'_>>, ProtocolError> {
    if buffer.len() < HEADER {
        return Ok(None);
    }
    let transaction = u16::from_be_bytes([buffer[0], buffer[1]]);
    let protocol = u16::from_be_bytes([buffer[2], buffer[3]]);
    if protocol != PROTOCOL && protocol != PROTOCOL_WITH_HEARTBEAT {
        return Err(ProtocolError::Protocol(protocol));
    }
    let length = u16::from_be_bytes([buffer[4], buffer[5]]);
    if length == 0 {
        return Err(ProtocolError::Length(length));
    }
    let register = buffer[6];
    let total = 6 + length as usize;
    if buffer.len() < total {
        return Ok(None);
    }
    Ok(Some(Frame {
        transaction,
        protocol,
        register,
        body: &buffer[HEADER..total],
        used: total,
    }))
}

impl Request {
    /// A request to `register` on the private protocol (0x0002).
    pub fn new(transaction: u16, register: Register, payload: Vec<u8>) -> Request {
        Request {
            transaction,
            protocol: PROTOCOL,
            register: register as u8,
            payload,
        }
    }

    /// The register, if VADER knows it.
    pub fn known(&self) -> Option<Register> {
        Register::from_u8(self.register)
    }

    /// The frame's bytes.
    pub fn encode(&self) -> Result<Vec<u8>, ProtocolError> {
        if self.payload.len() > MAX_PAYLOAD {
            return Err(ProtocolError::TooLarge(self.payload.len()));
        }
        let mut out = Vec::with_capacity(HEADER + self.payload.len());
        header(
            &mut out,
            self.transaction,
            self.protocol,
            self.payload.len() + 1,
            self.register,
        );
        out.extend_from_slice(&self.payload);
        Ok(out)
    }

    /// Decodes the first request in `buffer`: the request and the bytes it took, `Ok(None)` until
    /// a whole frame has arrived.
    pub fn decode(buffer: &[u8]) -> Result<Option<(Request, usize)>, ProtocolError> {
        Ok(split(buffer)?.map(|f| {
            (
                Request {
                    transaction: f.transaction,
                    protocol: f.protocol,
                    register: f.register,
                    payload: f.body.to_vec(),
                },
                f.used,
            )
        }))
    }
}

impl Reply {
    /// The frame's bytes.
    pub fn encode(&self) -> Result<Vec<u8>, ProtocolError> {
        if self.data.len() + 1 > MAX_PAYLOAD {
            return Err(ProtocolError::TooLarge(self.data.len()));
        }
        let mut out = Vec::with_capacity(HEADER + 1 + self.data.len());
        header(
            &mut out,
            self.transaction,
            self.protocol,
            self.data.len() + 2,
            self.register,
        );
        out.push(self.status.0);
        out.extend_from_slice(&self.data);
        Ok(out)
    }

    /// Decodes the first reply in `buffer`: the reply and the bytes it took, `Ok(None)` until a
    /// whole frame has arrived.
    pub fn decode(buffer: &[u8]) -> Result<Option<(Reply, usize)>, ProtocolError> {
        let Some(f) = split(buffer)? else {
            return Ok(None);
        };
        let (&status, data) = f.body.split_first().ok_or(ProtocolError::Length(1))?;
        Ok(Some((
            Reply {
                transaction: f.transaction,
                protocol: f.protocol,
                register: f.register,
                status: Status(status),
                data: data.to_vec(),
            },
            f.used,
        )))
    }
}

/// Little-endian f32s, as the protocol carries every float.
pub fn floats(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Exactly `N` little-endian f32s from `data`.
pub fn read_floats<const N: usize>(
    data: &[u8],
    what: &'static str,
) -> Result<[f32; N], ProtocolError> {
    if data.len() != 4 * N {
        return Err(ProtocolError::Size {
            what,
            got: data.len(),
            expected: 4 * N,
        });
    }
    Ok(std::array::from_fn(|i| {
        f32::from_le_bytes([
            data[4 * i],
            data[4 * i + 1],
            data[4 * i + 2],
            data[4 * i + 3],
        ])
    }))
}

/// One real-time report (port 30003).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report {
    /// Controller state (low nibble of byte 4).
    pub state: u8,
    /// Motion mode (high nibble of byte 4).
    pub mode: u8,
    /// Commands in the controller's queue.
    pub commands: u16,
    /// Joint angles, rad.
    pub joints: [f32; 7],
    /// Tool pose: x, y, z mm, roll, pitch, yaw rad.
    pub pose: [f32; 6],
    /// Joint torques, N m.
    pub torques: [f32; 7],
}

/// Bytes of the real-time report's fields that VADER reads (the length word included).
pub const REPORT_SIZE: usize = 87;

impl Report {
    /// The report's bytes (the real-time layout; richer reports carry more after these).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(REPORT_SIZE);
        out.extend_from_slice(&(REPORT_SIZE as u32).to_be_bytes());
        out.push((self.mode << 4) | (self.state & 0x0f));
        out.extend_from_slice(&self.commands.to_be_bytes());
        out.extend_from_slice(&floats(&self.joints));
        out.extend_from_slice(&floats(&self.pose));
        out.extend_from_slice(&floats(&self.torques));
        out
    }

    /// Decodes the first report in `buffer`: the report and the bytes it took (its declared
    /// length, which may exceed the fields read), `Ok(None)` until all of it has arrived.
    pub fn decode(buffer: &[u8]) -> Result<Option<(Report, usize)>, ProtocolError> {
        if buffer.len() < 4 {
            return Ok(None);
        }
        let length = u32::from_be_bytes([buffer[0], buffer[1], buffer[2], buffer[3]]) as usize;
        if length < REPORT_SIZE {
            return Err(ProtocolError::Size {
                what: "report",
                got: length,
                expected: REPORT_SIZE,
            });
        }
        if buffer.len() < length {
            return Ok(None);
        }
        let b = &buffer[..length];
        let report = Report {
            state: b[4] & 0x0f,
            mode: b[4] >> 4,
            commands: u16::from_be_bytes([b[5], b[6]]),
            joints: read_floats(&b[7..35], "report joints")?,
            pose: read_floats(&b[35..59], "report pose")?,
            torques: read_floats(&b[59..87], "report torques")?,
        };
        Ok(Some((report, length)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn move_joint() -> Request {
        Request::new(
            0x1234,
            Register::MoveJoint,
            floats(&[0.1, -0.2, 0.3, 1.0, 0.0, 0.5, -1.5, 0.35, 8.0, 0.0]),
        )
    }

    #[test]
    fn a_request_has_the_documented_header_and_round_trips() {
        let bytes = move_joint().encode().unwrap();
        // Transaction, protocol 2, length = register + ten floats, register 23.
        assert_eq!(&bytes[..7], &[0x12, 0x34, 0x00, 0x02, 0x00, 41, 23]);
        assert_eq!(bytes.len(), 7 + 40);
        assert_eq!(&bytes[7..11], &0.1f32.to_le_bytes());
        let (decoded, used) = Request::decode(&bytes).unwrap().unwrap();
        assert_eq!((decoded, used), (move_joint(), bytes.len()));
    }

    #[test]
    fn a_reply_carries_status_flags_and_data() {
        let reply = Reply {
            transaction: 7,
            protocol: PROTOCOL,
            register: Register::GetJoints as u8,
            status: Status(Status::ERROR | Status::NOT_READY),
            data: floats(&[0.5; 7]),
        };
        let bytes = reply.encode().unwrap();
        assert_eq!(&bytes[4..8], &[0x00, 30, 42, 0x50]);
        let (decoded, used) = Reply::decode(&bytes).unwrap().unwrap();
        assert_eq!(used, bytes.len());
        assert!(decoded.status.error() && decoded.status.not_ready());
        assert!(!decoded.status.warning() && !decoded.status.invalid());
        assert_eq!(read_floats::<7>(&decoded.data, "joints").unwrap(), [0.5; 7]);
        assert!(matches!(
            read_floats::<6>(&decoded.data, "pose"),
            Err(ProtocolError::Size {
                got: 28,
                expected: 24,
                ..
            })
        ));
    }

    #[test]
    fn frames_split_across_reads_wait_and_back_to_back_frames_separate() {
        let one = move_joint().encode().unwrap();
        for cut in 0..one.len() {
            assert_eq!(Request::decode(&one[..cut]), Ok(None), "cut at {cut}");
        }
        let mut two = one.clone();
        two.extend(
            Request::new(9, Register::GetState, vec![])
                .encode()
                .unwrap(),
        );
        let (_, used) = Request::decode(&two).unwrap().unwrap();
        let (second, rest) = Request::decode(&two[used..]).unwrap().unwrap();
        assert_eq!(
            (second.transaction, second.known(), rest),
            (9, Some(Register::GetState), 7)
        );
    }

    #[test]
    fn malformed_frames_are_errors_not_panics() {
        let mut bad = move_joint().encode().unwrap();
        bad[3] = 0x04;
        assert_eq!(Request::decode(&bad), Err(ProtocolError::Protocol(4)));
        // The SDK's heartbeat protocol carries the same frames.
        let mut heartbeat = move_joint().encode().unwrap();
        heartbeat[3] = 0x03;
        let (request, _) = Request::decode(&heartbeat).unwrap().unwrap();
        assert_eq!(request.protocol, PROTOCOL_WITH_HEARTBEAT);
        // A register VADER does not know is still a frame (the controller answers it).
        let mut unknown = move_joint().encode().unwrap();
        unknown[6] = 200;
        let (request, _) = Request::decode(&unknown).unwrap().unwrap();
        assert_eq!((request.register, request.known()), (200, None));
        let mut bad = move_joint().encode().unwrap();
        bad[4..6].copy_from_slice(&0u16.to_be_bytes());
        assert_eq!(Request::decode(&bad), Err(ProtocolError::Length(0)));
        // A reply whose length leaves no room for the status byte.
        let bare = [0, 1, 0, 2, 0, 1, 13];
        assert_eq!(Reply::decode(&bare), Err(ProtocolError::Length(1)));
        let huge = Request::new(0, Register::MoveLine, vec![0; MAX_PAYLOAD + 1]);
        assert_eq!(huge.encode(), Err(ProtocolError::TooLarge(MAX_PAYLOAD + 1)));
    }

    #[test]
    fn a_report_round_trips_and_a_short_one_is_refused() {
        let report = Report {
            state: 1,
            mode: 1,
            commands: 3,
            joints: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7],
            pose: [206.0, 0.0, 120.5, 3.0, 0.0, 0.0],
            torques: [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        };
        let mut bytes = report.encode();
        assert_eq!(bytes.len(), REPORT_SIZE);
        assert_eq!(bytes[4], 0x11);
        assert_eq!(Report::decode(&bytes[..50]), Ok(None));
        assert_eq!(Report::decode(&bytes), Ok(Some((report, REPORT_SIZE))));
        // A richer report declares more bytes: the extra ones are skipped.
        bytes[..4].copy_from_slice(&100u32.to_be_bytes());
        bytes.extend([0; 13]);
        assert_eq!(Report::decode(&bytes), Ok(Some((report, 100))));
        bytes[..4].copy_from_slice(&20u32.to_be_bytes());
        assert!(matches!(
            Report::decode(&bytes),
            Err(ProtocolError::Size { got: 20, .. })
        ));
    }
}
