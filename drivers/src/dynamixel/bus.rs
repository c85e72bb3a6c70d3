//! A Dynamixel protocol 2.0 bus master: ping, read, write, sync read and torque enable over any
//! byte stream (a serial port on hardware, a pseudo-terminal against the simulator), with a
//! reply timeout and retries of lost or corrupt replies.

use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serialport::SerialPort;
use thiserror::Error;

use super::packet::{self, DeviceError, Instruction, Packet, PacketError, Parsed};
use super::table;

/// How the bus waits and retries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusOptions {
    /// Serial rate, baud (57 600 by default, as the servos ship).
    pub baud: u32,
    /// How long one reply may take.
    pub timeout: Duration,
    /// How many times a transaction is tried again after a lost or corrupt reply.
    pub retries: u32,
}

impl Default for BusOptions {
    fn default() -> Self {
        BusOptions {
            baud: 57_600,
            timeout: Duration::from_millis(20),
            retries: 2,
        }
    }
}

/// What went wrong on the bus.
#[derive(Debug, Error)]
pub enum BusError {
    /// The port could not be opened or used.
    #[error("serial port: {0}")]
    Io(#[from] io::Error),
    /// The port could not be opened.
    #[error("serial port {path}: {detail}")]
    Open {
        /// The device path.
        path: String,
        /// What the system said.
        detail: String,
    },
    /// No (valid) reply in time, after every retry.
    #[error("servo {id}: no reply within {timeout:?} after {tries} tries{}", last.as_ref().map(|e| format!(" (last: {e})")).unwrap_or_default())]
    Timeout {
        /// The servo that did not answer.
        id: u8,
        /// The wait per try.
        timeout: Duration,
        /// Tries made.
        tries: u32,
        /// The last corrupt reply, if any.
        last: Option<PacketError>,
    },
    /// The servo refused the instruction.
    #[error("servo {id}: {error}")]
    Device {
        /// The servo's bus id.
        id: u8,
        /// What it said.
        error: DeviceError,
    },
    /// The servo reports a hardware fault.
    #[error("servo {id}: hardware error: {}", faults.join(", "))]
    Hardware {
        /// The servo's bus id.
        id: u8,
        /// Its faults in plain words.
        faults: Vec<&'static str>,
    },
    /// A reply that parses but is not the answer asked for.
    #[error("servo {id}: unexpected reply: {detail}")]
    Reply {
        /// The servo's bus id.
        id: u8,
        /// What was wrong.
        detail: String,
    },
    /// A request that cannot be sent as asked.
    #[error("bad request: {0}")]
    Request(String),
    /// A baud rate the servos cannot be set to.
    #[error("bad request: {0} baud is not a Dynamixel rate (one of {rates:?})", rates = table::BAUD_RATES)]
    Baud(u32),
}

/// A servo's answer to ping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PingReply {
    /// The model number.
    pub model: u16,
    /// The firmware version.
    pub firmware: u8,
}

/// A bus master over a byte stream whose reads time out (or return nothing) when idle.
pub struct Bus<P> {
    port: P,
    options: BusOptions,
    received: Vec<u8>,
}

impl Bus<Box<dyn SerialPort>> {
    /// Opens a serial port (a U2D2, or the simulator's pseudo-terminal) at `options.baud`.
    pub fn open(path: &str, options: BusOptions) -> Result<Self, BusError> {
        if table::baud_code(options.baud).is_none() {
            return Err(BusError::Baud(options.baud));
        }
        let port = serialport::new(path, options.baud)
            .timeout(Duration::from_millis(2))
            .open()
            .map_err(|e| BusError::Open {
                path: path.to_string(),
                detail: e.to_string(),
            })?;
        lower_latency_timer(path, Path::new(USB_SERIAL_SYSFS));
        Ok(Bus::new(port, options))
    }
}

/// Where Linux lists USB serial adapters (a U2D2 is an FTDI one).
const USB_SERIAL_SYSFS: &str = "/sys/bus/usb-serial/devices";

/// An FTDI adapter holds received bytes up to its latency timer (16 ms by default) before
/// handing them over: each reply waits that long, which kept VADER's GELLO loop at 15 Hz until
/// the timer was set to 1 ms (42 Hz). Sets it to 1 ms where the adapter has one and it is
/// higher; says how to do it by hand when that is not permitted. Nothing for other devices.
fn lower_latency_timer(path: &str, sysfs: &Path) {
    let device = std::fs::canonicalize(path).unwrap_or_else(|_| PathBuf::from(path));
    let Some(name) = device.file_name() else {
        return;
    };
    let timer = sysfs.join(name).join("latency_timer");
    let Ok(current) = std::fs::read_to_string(&timer) else {
        return;
    };
    if current.trim().parse::<u32>().is_ok_and(|ms| ms <= 1) {
        return;
    }
    if let Err(e) = std::fs::write(&timer, "1") {
        tracing::warn!(
            "{path}: the adapter's latency timer is {} ms and cannot be lowered ({e}): every servo reply waits that long; run `echo 1 | sudo tee {}`",
            current.trim(),
            timer.display()
        );
    }
}

impl<P: Read + Write> Bus<P> {
    /// A bus on an open port.
    pub fn new(port: P, options: BusOptions) -> Self {
        Bus {
            port,
            options,
            received: Vec::new(),
        }
    }

    /// Asks a servo for its model and firmware.
    pub fn ping(&mut self, id: u8) -> Result<PingReply, BusError> {
        let data = self.transact(Packet::instruction(id, Instruction::Ping, vec![]), &[id])?;
        match data[0].as_slice() {
            [lo, hi, firmware] => Ok(PingReply {
                model: u16::from_le_bytes([*lo, *hi]),
                firmware: *firmware,
            }),
            other => Err(BusError::Reply {
                id,
                detail: format!("ping answered with {} bytes, not 3", other.len()),
            }),
        }
    }

    /// Reads `len` bytes of a servo's control table from `address`.
    pub fn read(&mut self, id: u8, address: u16, len: u16) -> Result<Vec<u8>, BusError> {
        self.read_item(id, address, len, Alerts::Explain)
    }

    fn read_item(
        &mut self,
        id: u8,
        address: u16,
        len: u16,
        alerts: Alerts,
    ) -> Result<Vec<u8>, BusError> {
        let params = [address.to_le_bytes(), len.to_le_bytes()].concat();
        let request = Packet::instruction(id, Instruction::Read, params);
        let data = self.transact_with(request, &[id], alerts)?.remove(0);
        check_len(id, &data, len)?;
        Ok(data)
    }

    /// Writes bytes to a servo's control table at `address`.
    pub fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<(), BusError> {
        let params = [&address.to_le_bytes()[..], data].concat();
        self.transact(Packet::instruction(id, Instruction::Write, params), &[id])?;
        Ok(())
    }

    /// Reads `len` bytes from `address` of every servo in `ids` with one instruction; the
    /// answers come back in the order of `ids`.
    pub fn sync_read(
        &mut self,
        ids: &[u8],
        address: u16,
        len: u16,
    ) -> Result<Vec<Vec<u8>>, BusError> {
        if ids.is_empty() || ids.contains(&packet::BROADCAST) {
            return Err(BusError::Request(
                "sync read needs servo ids, and not the broadcast id".into(),
            ));
        }
        let mut params = [address.to_le_bytes(), len.to_le_bytes()].concat();
        params.extend_from_slice(ids);
        let data = self.transact(
            Packet::instruction(packet::BROADCAST, Instruction::SyncRead, params),
            ids,
        )?;
        for (id, d) in ids.iter().zip(&data) {
            check_len(*id, d, len)?;
        }
        Ok(data)
    }

    /// The Present Position of each servo in `ids`, ticks.
    pub fn present_positions(&mut self, ids: &[u8]) -> Result<Vec<i32>, BusError> {
        Ok(self
            .sync_read(ids, table::PRESENT_POSITION, 4)?
            .into_iter()
            .map(|d| i32::from_le_bytes([d[0], d[1], d[2], d[3]]))
            .collect())
    }

    /// Turns a servo's torque on or off.
    pub fn torque_enable(&mut self, id: u8, on: bool) -> Result<(), BusError> {
        self.write(id, table::TORQUE_ENABLE, &[on as u8])
    }

    /// The servo's hardware faults, in plain words (empty when it has none).
    pub fn hardware_faults(&mut self, id: u8) -> Result<Vec<&'static str>, BusError> {
        let status = self.read_item(id, table::HARDWARE_ERROR_STATUS, 1, Alerts::Ignore)?;
        Ok(packet::hardware_faults(status[0]))
    }

    /// Sends `request` and collects one status packet from each of `from`, in order; tries
    /// again after a lost or corrupt reply.
    fn transact(&mut self, request: Packet, from: &[u8]) -> Result<Vec<Vec<u8>>, BusError> {
        self.transact_with(request, from, Alerts::Explain)
    }

    fn transact_with(
        &mut self,
        request: Packet,
        from: &[u8],
        alerts: Alerts,
    ) -> Result<Vec<Vec<u8>>, BusError> {
        let bytes = request.encode();
        let mut last = None;
        let tries = self.options.retries + 1;
        for _ in 0..tries {
            self.received.clear();
            self.port.write_all(&bytes)?;
            self.port.flush()?;
            match self.collect(from) {
                Ok(replies) => return self.judge(replies, from, alerts),
                Err(Lost::Corrupt(e)) => last = Some(e),
                Err(Lost::Silent) => {}
                Err(Lost::Io(e)) => return Err(BusError::Io(e)),
            }
        }
        Err(BusError::Timeout {
            id: from[0],
            timeout: self.options.timeout,
            tries,
            last,
        })
    }

    fn judge(
        &mut self,
        replies: Vec<Packet>,
        from: &[u8],
        alerts: Alerts,
    ) -> Result<Vec<Vec<u8>>, BusError> {
        let mut data = Vec::with_capacity(replies.len());
        for (reply, &id) in replies.into_iter().zip(from) {
            let (error, bytes) = reply.status_parts().map_err(|e| BusError::Reply {
                id,
                detail: e.to_string(),
            })?;
            if !error.is_ok() {
                return Err(BusError::Device { id, error });
            }
            if error.alert && alerts == Alerts::Explain {
                // The instruction went through, but the servo has a fault: say which.
                let faults = self.hardware_faults(id)?;
                return Err(BusError::Hardware { id, faults });
            }
            data.push(bytes.to_vec());
        }
        Ok(data)
    }

    /// Reads status packets from `from`, in order, each within the timeout.
    fn collect(&mut self, from: &[u8]) -> Result<Vec<Packet>, Lost> {
        let mut replies = Vec::with_capacity(from.len());
        let mut deadline = Instant::now() + self.options.timeout;
        let mut chunk = [0u8; 256];
        while replies.len() < from.len() {
            match packet::parse(&self.received) {
                Parsed::Packet(packet, used) => {
                    self.received.drain(..used);
                    // Our own request echoed (a half-duplex adapter), or a stray servo: skip.
                    if packet.instruction != Instruction::Status as u8
                        || packet.id != from[replies.len()]
                    {
                        continue;
                    }
                    replies.push(packet);
                    deadline = Instant::now() + self.options.timeout;
                    continue;
                }
                Parsed::Bad(error, _) => return Err(Lost::Corrupt(error)),
                Parsed::Incomplete { skip } => {
                    self.received.drain(..skip);
                }
            }
            if Instant::now() >= deadline {
                return Err(Lost::Silent);
            }
            match self.port.read(&mut chunk) {
                Ok(n) => self.received.extend_from_slice(&chunk[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::TimedOut
                            | io::ErrorKind::WouldBlock
                            | io::ErrorKind::Interrupted
                    ) => {}
                Err(e) => return Err(Lost::Io(e)),
            }
        }
        Ok(replies)
    }
}

/// Whether a reply's hardware alert is looked into (not while reading the fault itself).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Alerts {
    Explain,
    Ignore,
}

/// Why a transaction got no usable reply.
enum Lost {
    Silent,
    Corrupt(PacketError),
    Io(io::Error),
}

fn check_len(id: u8, data: &[u8], len: u16) -> Result<(), BusError> {
    if data.len() == len as usize {
        Ok(())
    } else {
        Err(BusError::Reply {
            id,
            detail: format!("{} bytes where {len} were asked for", data.len()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ftdi_latency_timer_is_lowered_to_one_millisecond() {
        let sysfs = std::env::temp_dir().join(format!("vader-sysfs-{}", std::process::id()));
        let adapter = sysfs.join("ttyUSB7");
        std::fs::create_dir_all(&adapter).unwrap();
        std::fs::write(adapter.join("latency_timer"), "16\n").unwrap();
        lower_latency_timer("/dev/ttyUSB7", &sysfs);
        assert_eq!(
            std::fs::read_to_string(adapter.join("latency_timer")).unwrap(),
            "1"
        );
        // A device that is not a USB adapter (a pseudo-terminal) is left alone.
        lower_latency_timer("/dev/pts/3", &sysfs);
        let _ = std::fs::remove_dir_all(&sysfs);
    }
}
