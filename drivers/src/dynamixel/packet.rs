//! Dynamixel protocol 2.0 packets: building and parsing, the CRC-16 and byte stuffing, and the
//! status packet's error byte.
//!
//! A packet is `FF FF FD 00`, the id, a little-endian length (the bytes after it: instruction,
//! parameters, CRC), the instruction, the parameters and the CRC-16 (polynomial 0x8005, as
//! `crc`'s CRC_16_UMTS) of everything before it. Any `FF FF FD` in the instruction and
//! parameters gets an extra `FD` on the wire, so a header never appears inside a packet.
//!
//! Written here rather than taken from a Dynamixel crate: the bus simulator needs the servo's
//! side too (parsing instructions, building status packets, corrupting them on demand), which
//! the client crates do not offer.

use std::fmt;

use crc::{CRC_16_UMTS, Crc};
use thiserror::Error;

/// The four bytes that open every packet.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The id every servo listens to (and none answers, but for ping and sync read).
pub const BROADCAST: u8 = 0xFE;
/// The largest length field taken: a bigger one is a corrupt header.
pub const MAX_LENGTH: usize = 1024;

const CRC: Crc<u16> = Crc::<u16>::new(&CRC_16_UMTS);

/// The protocol 2.0 instructions used here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Instruction {
    /// Asks a servo for its model number and firmware version.
    Ping = 0x01,
    /// Reads bytes of the control table.
    Read = 0x02,
    /// Writes bytes of the control table.
    Write = 0x03,
    /// Restarts a servo.
    Reboot = 0x08,
    /// A servo's answer.
    Status = 0x55,
    /// Reads the same bytes of several servos, each answering in turn.
    SyncRead = 0x82,
    /// Writes the same bytes of several servos at once.
    SyncWrite = 0x83,
}

impl Instruction {
    /// The instruction with this code, if it is one of ours.
    pub fn from_code(code: u8) -> Option<Instruction> {
        use Instruction::*;
        [Ping, Read, Write, Reboot, Status, SyncRead, SyncWrite]
            .into_iter()
            .find(|i| *i as u8 == code)
    }
}

/// One packet, parameters unstuffed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// The servo it is for or from.
    pub id: u8,
    /// The instruction code (see [`Instruction`]; any byte parses).
    pub instruction: u8,
    /// The parameters (for a status packet: the error byte, then the data).
    pub params: Vec<u8>,
}

impl Packet {
    /// An instruction packet.
    pub fn instruction(id: u8, instruction: Instruction, params: Vec<u8>) -> Packet {
        Packet {
            id,
            instruction: instruction as u8,
            params,
        }
    }

    /// A status packet with this error byte and data.
    pub fn status(id: u8, error: u8, data: &[u8]) -> Packet {
        let mut params = Vec::with_capacity(data.len() + 1);
        params.push(error);
        params.extend_from_slice(data);
        Packet {
            id,
            instruction: Instruction::Status as u8,
            params,
        }
    }

    /// The bytes on the wire.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.params.len() + 12);
        out.extend_from_slice(&HEADER);
        out.push(self.id);
        out.extend_from_slice(&[0, 0]);
        out.push(self.instruction);
        let body_start = out.len() - 1;
        for &byte in &self.params {
            out.push(byte);
            if out.len() - body_start >= 3 && out[out.len() - 3..] == [0xFF, 0xFF, 0xFD] {
                out.push(0xFD);
            }
        }
        let length = (out.len() - 7 + 2) as u16;
        out[5..7].copy_from_slice(&length.to_le_bytes());
        let crc = CRC.checksum(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// For a status packet: its error byte and its data.
    pub fn status_parts(&self) -> Result<(DeviceError, &[u8]), PacketError> {
        if self.instruction != Instruction::Status as u8 {
            return Err(PacketError::NotStatus(self.instruction));
        }
        let (&error, data) = self.params.split_first().ok_or(PacketError::NoErrorByte)?;
        Ok((DeviceError::from_byte(error), data))
    }
}

/// What was wrong with the bytes received.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PacketError {
    /// The CRC did not match the packet.
    #[error("CRC mismatch: the packet says {sent:#06x}, its bytes give {computed:#06x}")]
    Crc {
        /// The CRC in the packet.
        sent: u16,
        /// The CRC of its bytes.
        computed: u16,
    },
    /// The length field cannot be right.
    #[error("length field {0} is outside 3..={MAX_LENGTH}")]
    Length(usize),
    /// A status packet was expected.
    #[error("instruction {0:#04x} where a status packet (0x55) was expected")]
    NotStatus(u8),
    /// A status packet without its error byte.
    #[error("status packet without an error byte")]
    NoErrorByte,
}

/// What [`parse`] found at the start of a buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Parsed {
    /// Not a whole packet yet: read more (this many bytes before the first possible header can
    /// be dropped).
    Incomplete {
        /// Leading bytes that can never start a packet.
        skip: usize,
    },
    /// A packet, and how many bytes it (and any noise before it) took.
    Packet(Packet, usize),
    /// A packet-shaped run of bytes that is not a packet, and how many bytes to drop.
    Bad(PacketError, usize),
}

/// Finds the first packet in `buf`, skipping noise before a header.
pub fn parse(buf: &[u8]) -> Parsed {
    let Some(start) = buf.windows(4).position(|w| w == HEADER) else {
        // Keep a tail that may be the beginning of a header.
        let keep = (1..=3.min(buf.len()))
            .rev()
            .find(|&n| buf[buf.len() - n..] == HEADER[..n])
            .unwrap_or(0);
        return Parsed::Incomplete {
            skip: buf.len() - keep,
        };
    };
    let packet = &buf[start..];
    if packet.len() < 7 {
        return Parsed::Incomplete { skip: start };
    }
    let length = u16::from_le_bytes([packet[5], packet[6]]) as usize;
    if !(3..=MAX_LENGTH).contains(&length) {
        // Drop the false header and look again after it.
        return Parsed::Bad(PacketError::Length(length), start + 1);
    }
    let total = 7 + length;
    if packet.len() < total {
        return Parsed::Incomplete { skip: start };
    }
    let sent = u16::from_le_bytes([packet[total - 2], packet[total - 1]]);
    let computed = CRC.checksum(&packet[..total - 2]);
    if sent != computed {
        return Parsed::Bad(PacketError::Crc { sent, computed }, start + total);
    }
    Parsed::Packet(
        Packet {
            id: packet[4],
            instruction: packet[7],
            params: unstuff(&packet[8..total - 2]),
        },
        start + total,
    )
}

fn unstuff(stuffed: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(stuffed.len());
    let mut i = 0;
    while i < stuffed.len() {
        out.push(stuffed[i]);
        let n = out.len();
        if n >= 3 && out[n - 3..] == [0xFF, 0xFF, 0xFD] && stuffed.get(i + 1) == Some(&0xFD) {
            i += 1;
        }
        i += 1;
    }
    out
}

/// The kinds of error a servo reports in a status packet's error byte (bits 0..6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// It failed to process the instruction.
    ResultFail = 1,
    /// An undefined instruction, or an action without a registered write.
    Instruction = 2,
    /// The instruction's CRC did not match.
    Crc = 3,
    /// The data is outside the item's range.
    DataRange = 4,
    /// Less data than the item needs.
    DataLength = 5,
    /// The data is beyond the item's configured limit.
    DataLimit = 6,
    /// A read-only item written, a write-only item read, or an EEPROM item written with torque on.
    Access = 7,
}

impl ErrorKind {
    /// The kind with this number.
    pub fn from_number(n: u8) -> Option<ErrorKind> {
        use ErrorKind::*;
        [
            ResultFail,
            Instruction,
            Crc,
            DataRange,
            DataLength,
            DataLimit,
            Access,
        ]
        .into_iter()
        .find(|k| *k as u8 == n)
    }

    fn describe(self) -> &'static str {
        match self {
            ErrorKind::ResultFail => "failed to process the instruction",
            ErrorKind::Instruction => "undefined instruction",
            ErrorKind::Crc => "the instruction's CRC did not match",
            ErrorKind::DataRange => "data outside the item's range",
            ErrorKind::DataLength => "data shorter than the item",
            ErrorKind::DataLimit => "data beyond the item's limit",
            ErrorKind::Access => {
                "access refused (read-only item, or EEPROM written with torque on)"
            }
        }
    }
}

/// A status packet's error byte, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeviceError {
    /// Bit 7: the servo has a hardware error (see its Hardware Error Status item).
    pub alert: bool,
    /// Bits 0..6: what went wrong with the instruction; `None` when it went through. An
    /// unknown number is kept as `Err(n)`.
    pub kind: Option<Result<ErrorKind, u8>>,
}

impl DeviceError {
    /// Decodes an error byte.
    pub fn from_byte(byte: u8) -> DeviceError {
        let number = byte & 0x7F;
        DeviceError {
            alert: byte & 0x80 != 0,
            kind: (number != 0).then(|| ErrorKind::from_number(number).ok_or(number)),
        }
    }

    /// The error byte.
    pub fn to_byte(self) -> u8 {
        let number = match self.kind {
            None => 0,
            Some(Ok(kind)) => kind as u8,
            Some(Err(n)) => n & 0x7F,
        };
        number | if self.alert { 0x80 } else { 0 }
    }

    /// Whether the instruction went through (an alert alone does not stop it).
    pub fn is_ok(self) -> bool {
        self.kind.is_none()
    }
}

impl fmt::Display for DeviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            None => write!(f, "no instruction error")?,
            Some(Ok(kind)) => write!(f, "{}", kind.describe())?,
            Some(Err(n)) => write!(f, "unknown error {n}")?,
        }
        if self.alert {
            write!(f, " (hardware alert)")?;
        }
        Ok(())
    }
}

/// The hardware faults of the Hardware Error Status item (address 70), in plain words.
pub fn hardware_faults(status: u8) -> Vec<&'static str> {
    [
        (0, "input voltage out of range"),
        (2, "overheating"),
        (3, "motor encoder fault"),
        (4, "electrical shock"),
        (5, "overload"),
    ]
    .into_iter()
    .filter(|(bit, _)| status & (1 << bit) != 0)
    .map(|(_, text)| text)
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|b| u8::from_str_radix(b, 16).unwrap())
            .collect()
    }

    #[test]
    fn the_crc_is_crc16_with_polynomial_8005() {
        // The standard check value of CRC-16 (poly 0x8005, init 0, unreflected).
        assert_eq!(CRC.checksum(b"123456789"), 0xFEE8);
    }

    #[test]
    fn instructions_encode_as_the_protocol_manual_shows() {
        // Ping id 1, and Read of Present Position (132, 4 bytes) of id 1, from the e-Manual.
        let ping = Packet::instruction(1, Instruction::Ping, vec![]);
        assert_eq!(ping.encode(), hex("FF FF FD 00 01 03 00 01 19 4E"));
        let read = Packet::instruction(1, Instruction::Read, vec![0x84, 0x00, 0x04, 0x00]);
        assert_eq!(
            read.encode(),
            hex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")
        );
    }

    #[test]
    fn status_packets_parse_as_the_protocol_manual_shows() {
        // Ping reply of an XM430-W210 (model 1030, firmware 38), and a Present Position of 166.
        let bytes = hex("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D");
        let Parsed::Packet(packet, used) = parse(&bytes) else {
            panic!("no packet in {bytes:02X?}");
        };
        assert_eq!(used, bytes.len());
        let (error, data) = packet.status_parts().unwrap();
        assert!(error.is_ok());
        assert_eq!(data, [0x06, 0x04, 0x26]);
        let bytes = hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0");
        let Parsed::Packet(packet, _) = parse(&bytes) else {
            panic!("no packet");
        };
        assert_eq!(packet.status_parts().unwrap().1, [0xA6, 0, 0, 0]);
    }

    #[test]
    fn a_header_inside_the_parameters_is_stuffed_and_unstuffed() {
        let packet = Packet::instruction(
            3,
            Instruction::Write,
            vec![0x74, 0x00, 0xFF, 0xFF, 0xFD, 0x01],
        );
        let bytes = packet.encode();
        // One FD added after FF FF FD, and counted in the length.
        assert_eq!(bytes[8..15], [0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0x01]);
        assert_eq!(
            u16::from_le_bytes([bytes[5], bytes[6]]) as usize,
            bytes.len() - 7
        );
        assert_eq!(parse(&bytes), Parsed::Packet(packet, bytes.len()));
    }

    #[test]
    fn noise_before_a_packet_is_skipped_and_a_split_packet_waits() {
        let packet = Packet::status(2, 0, &[1, 2, 3]);
        let mut bytes = vec![0x00, 0xFF, 0x13];
        bytes.extend(packet.encode());
        assert_eq!(parse(&bytes), Parsed::Packet(packet.clone(), bytes.len()));
        assert_eq!(parse(&bytes[..9]), Parsed::Incomplete { skip: 3 });
        // A lone FF FF at the end may be a header's start: kept.
        assert_eq!(parse(&[1, 2, 0xFF, 0xFF]), Parsed::Incomplete { skip: 2 });
    }

    #[test]
    fn corrupt_packets_are_named_and_dropped() {
        let mut bytes = Packet::status(1, 0, &[9, 9]).encode();
        let last = bytes.len() - 1;
        bytes[last] ^= 0x01;
        match parse(&bytes) {
            Parsed::Bad(PacketError::Crc { .. }, used) => assert_eq!(used, bytes.len()),
            other => panic!("{other:?}"),
        }
        let bad_length = hex("FF FF FD 00 01 FF FF 55");
        assert_eq!(
            parse(&bad_length),
            Parsed::Bad(PacketError::Length(0xFFFF), 1)
        );
        assert_eq!(
            Packet::instruction(1, Instruction::Ping, vec![]).status_parts(),
            Err(PacketError::NotStatus(0x01))
        );
    }

    #[test]
    fn error_bytes_decode_to_plain_words() {
        let e = DeviceError::from_byte(0x87);
        assert!(e.alert);
        assert_eq!(e.kind, Some(Ok(ErrorKind::Access)));
        assert_eq!(e.to_byte(), 0x87);
        assert_eq!(
            e.to_string(),
            "access refused (read-only item, or EEPROM written with torque on) (hardware alert)"
        );
        assert!(DeviceError::from_byte(0x80).is_ok());
        assert_eq!(DeviceError::from_byte(0x0C).kind, Some(Err(12)));
        assert_eq!(hardware_faults(0b0010_0100), ["overheating", "overload"]);
    }
}
