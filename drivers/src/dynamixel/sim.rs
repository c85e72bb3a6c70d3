//! A protocol-level Dynamixel bus simulator: X-series servos with their control tables,
//! answering protocol 2.0 instructions as real servos do (ping, read, write, sync read and
//! write, reboot; access, range and instruction errors), with faults on demand (a silent servo,
//! corrupt replies, a hardware alert, every instruction refused). [`SimPort`] serves it on a
//! pseudo-terminal, so any Dynamixel client, ours or the official SDK, can open the device path.
//!
//! Leader servos (torque off) are moved by a [`Motion`], standing in for the operator's hand;
//! a servo with torque on moves towards its Goal Position at [`TRACKING_SPEED`] (or the speed
//! set for it).

use std::collections::BTreeMap;
use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

use super::packet::{self, DeviceError, ErrorKind, Instruction, Packet, Parsed};
use super::table;

/// How fast a servo with torque on moves to its goal, rad/s.
pub const TRACKING_SPEED: f64 = 4.0;

/// Where the leader's servos are at a time: seconds since the bus started -> (id, rad).
pub type Motion = Box<dyn FnMut(f64) -> Vec<(u8, f64)> + Send>;

/// A fault a simulated servo shows on demand.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// It does not answer at all (unplugged, wrong id or wrong baud).
    Silent,
    /// Its replies arrive with a wrong CRC (electrical noise).
    CorruptReplies,
    /// It reports a hardware error (the alert bit, and this Hardware Error Status).
    Hardware(u8),
    /// It refuses every instruction with this error.
    Refuse(ErrorKind),
}

/// One simulated servo.
#[derive(Debug, Clone)]
struct Servo {
    table: Vec<u8>,
    position: f64,
    velocity: f64,
    /// Where something stops it (a fruit in the gripper, a jam), rad.
    block: Option<f64>,
    /// Whether it presses against its block.
    pressing: bool,
    /// How fast it turns to its goal under torque, rad/s.
    speed: f64,
}

impl Servo {
    fn new(id: u8, model: u16, firmware: u8) -> Servo {
        let mut table = vec![0u8; table::TABLE_SIZE as usize];
        table[table::MODEL_NUMBER as usize..][..2].copy_from_slice(&model.to_le_bytes());
        table[table::FIRMWARE_VERSION as usize] = firmware;
        table[table::ID as usize] = id;
        table[table::BAUD_RATE as usize] = 1;
        table[table::MAX_POSITION_LIMIT as usize..][..4].copy_from_slice(&4095i32.to_le_bytes());
        table[table::MIN_POSITION_LIMIT as usize..][..4].copy_from_slice(&0i32.to_le_bytes());
        table[table::CURRENT_LIMIT as usize..][..2].copy_from_slice(&1193u16.to_le_bytes());
        table[table::OPERATING_MODE as usize] = table::POSITION_MODE;
        Servo {
            table,
            position: 0.0,
            velocity: 0.0,
            block: None,
            pressing: false,
            speed: TRACKING_SPEED,
        }
    }

    fn word(&self, address: u16) -> u16 {
        let a = address as usize;
        u16::from_le_bytes([self.table[a], self.table[a + 1]])
    }

    /// The current it pushes with while blocked: the Goal Current in current-based position
    /// mode, the Current Limit otherwise; nothing when free.
    fn current(&self) -> u16 {
        if !self.pressing {
            0
        } else if self.table[table::OPERATING_MODE as usize] == table::CURRENT_POSITION_MODE {
            self.word(table::GOAL_CURRENT)
                .min(self.word(table::CURRENT_LIMIT))
        } else {
            self.word(table::CURRENT_LIMIT)
        }
    }

    fn item(&self, address: u16) -> i32 {
        let a = address as usize;
        i32::from_le_bytes([
            self.table[a],
            self.table[a + 1],
            self.table[a + 2],
            self.table[a + 3],
        ])
    }

    fn torque(&self) -> bool {
        self.table[table::TORQUE_ENABLE as usize] == 1
    }

    /// Writes the present values of the table from the servo's state.
    fn publish(&mut self) {
        let ticks = table::rad_to_ticks(self.position);
        self.table[table::PRESENT_POSITION as usize..][..4].copy_from_slice(&ticks.to_le_bytes());
        // Present Velocity is in units of 0.229 rev/min.
        let unit = 0.229 * 2.0 * std::f64::consts::PI / 60.0;
        let velocity = (self.velocity / unit).round() as i32;
        self.table[table::PRESENT_VELOCITY as usize..][..4]
            .copy_from_slice(&velocity.to_le_bytes());
        self.table[table::MOVING as usize] = (self.velocity.abs() > 1e-3) as u8;
        let current = self.current();
        self.table[table::PRESENT_CURRENT as usize..][..2].copy_from_slice(&current.to_le_bytes());
    }

    /// Checks and applies a write; the error the servo would answer with, if any.
    fn write(&mut self, address: u16, data: &[u8]) -> Option<ErrorKind> {
        let len = data.len() as u16;
        if data.is_empty() || address as usize + data.len() > self.table.len() {
            return Some(ErrorKind::DataRange);
        }
        if table::read_only(address, len) || (address < table::RAM_START && self.torque()) {
            return Some(ErrorKind::Access);
        }
        let covers = |item: u16, size: u16| address <= item && item + size <= address + len;
        let mut next = self.table.clone();
        next[address as usize..][..data.len()].copy_from_slice(data);
        if covers(table::TORQUE_ENABLE, 1) && next[table::TORQUE_ENABLE as usize] > 1 {
            return Some(ErrorKind::DataRange);
        }
        if covers(table::GOAL_POSITION, 4) {
            let goal = i32::from_le_bytes(
                next[table::GOAL_POSITION as usize..][..4]
                    .try_into()
                    .expect("four bytes"),
            );
            let (min, max) = (
                self.item(table::MIN_POSITION_LIMIT),
                self.item(table::MAX_POSITION_LIMIT),
            );
            if !(min..=max).contains(&goal) {
                return Some(ErrorKind::DataRange);
            }
        }
        if covers(table::BAUD_RATE, 1)
            && next[table::BAUD_RATE as usize] as usize >= table::BAUD_RATES.len()
        {
            return Some(ErrorKind::DataRange);
        }
        self.table = next;
        None
    }
}

/// A bus of simulated servos.
pub struct SimBus {
    servos: BTreeMap<u8, Servo>,
    faults: BTreeMap<u8, Fault>,
    motion: Option<Motion>,
    started: Instant,
    last_step: f64,
}

impl SimBus {
    /// A bus of XL330-M288 servos (GELLO's) with these ids, all at 0 rad, torque off.
    pub fn new(ids: impl IntoIterator<Item = u8>) -> SimBus {
        SimBus {
            servos: ids
                .into_iter()
                .map(|id| (id, Servo::new(id, table::XL330_M288, 46)))
                .collect(),
            faults: BTreeMap::new(),
            motion: None,
            started: Instant::now(),
            last_step: 0.0,
        }
    }

    /// The ids on the bus.
    pub fn ids(&self) -> Vec<u8> {
        self.servos.keys().copied().collect()
    }

    /// Moves a servo by hand (as the operator moves a leader joint), rad.
    pub fn set_position(&mut self, id: u8, rad: f64) {
        if let Some(servo) = self.servos.get_mut(&id) {
            servo.position = rad;
            servo.publish();
        }
    }

    /// A servo's position, rad.
    pub fn position(&self, id: u8) -> Option<f64> {
        self.servos.get(&id).map(|s| s.position)
    }

    /// Whether a servo's torque is on.
    pub fn torque(&self, id: u8) -> Option<bool> {
        self.servos.get(&id).map(Servo::torque)
    }

    /// How fast a servo turns to its goal under torque from now on, rad/s ([`TRACKING_SPEED`]
    /// unless set): a servo geared to a tool, winding a gripper's tendon, turns slower than an
    /// unloaded one.
    pub fn set_speed(&mut self, id: u8, rad_per_s: f64) {
        if let Some(servo) = self.servos.get_mut(&id) {
            servo.speed = rad_per_s;
        }
    }

    /// Puts something in a servo's way at `rad` (a fruit between the gripper's fingers, a
    /// jammed blade), or takes it away with `None`: turning towards larger angles (the way the
    /// tools close), the servo stops there and pushes; it turns back freely.
    pub fn set_block(&mut self, id: u8, block: Option<f64>) {
        if let Some(servo) = self.servos.get_mut(&id) {
            servo.block = block;
        }
    }

    /// Moves the servos along `motion` from now on (replacing any earlier one).
    pub fn set_motion(&mut self, motion: Motion) {
        self.motion = Some(motion);
    }

    /// Gives a servo a fault, or clears it with `None`.
    pub fn set_fault(&mut self, id: u8, fault: Option<Fault>) {
        match fault {
            Some(Fault::Hardware(status)) => {
                if let Some(servo) = self.servos.get_mut(&id) {
                    servo.table[table::HARDWARE_ERROR_STATUS as usize] = status;
                }
                self.faults.insert(id, Fault::Hardware(status));
            }
            Some(fault) => {
                self.faults.insert(id, fault);
            }
            None => {
                self.faults.remove(&id);
            }
        }
    }

    /// Advances the servos to now: the motion for the leaders, goal tracking for servos with
    /// torque on (done before every answer; a bus's owner that watches the servos between
    /// answers, as the hardware-in-the-loop rig does, calls it itself).
    pub fn step(&mut self) {
        let t = self.started.elapsed().as_secs_f64();
        let dt = (t - self.last_step).max(1e-6);
        self.last_step = t;
        let scripted: BTreeMap<u8, f64> = match &mut self.motion {
            Some(motion) => motion(t).into_iter().collect(),
            None => BTreeMap::new(),
        };
        for (id, servo) in &mut self.servos {
            let before = servo.position;
            servo.pressing = false;
            if servo.torque() {
                let goal = table::ticks_to_rad(servo.item(table::GOAL_POSITION));
                let reach = servo.speed * dt;
                let mut next = servo.position + (goal - servo.position).clamp(-reach, reach);
                if let Some(block) = servo.block
                    && goal > block
                    && servo.position <= block
                    && next >= block
                {
                    next = block;
                    servo.pressing = true;
                }
                servo.position = next;
            } else if let Some(&rad) = scripted.get(id) {
                servo.position = rad;
            }
            servo.velocity = (servo.position - before) / dt;
            servo.publish();
        }
    }

    /// The bytes the servos send back for one instruction packet (none for a broadcast write
    /// or a packet for no servo here).
    pub fn answer(&mut self, request: &Packet) -> Vec<u8> {
        self.step();
        let targets: Vec<u8> = match Instruction::from_code(request.instruction) {
            Some(Instruction::SyncRead) => request
                .params
                .get(4..)
                .unwrap_or_default()
                .iter()
                .copied()
                .filter(|id| self.servos.contains_key(id))
                .collect(),
            Some(Instruction::SyncWrite) => {
                self.sync_write(&request.params);
                return Vec::new();
            }
            Some(Instruction::Ping) if request.id == packet::BROADCAST => self.ids(),
            _ if self.servos.contains_key(&request.id) => vec![request.id],
            _ => Vec::new(),
        };
        let mut out = Vec::new();
        for id in targets {
            let fault = self.faults.get(&id).copied();
            if fault == Some(Fault::Silent) {
                continue;
            }
            let (error, data) = match fault {
                Some(Fault::Refuse(kind)) => (Some(kind), Vec::new()),
                _ => self.serve(id, request),
            };
            let alert = matches!(fault, Some(Fault::Hardware(_)));
            let error = DeviceError {
                alert,
                kind: error.map(Ok),
            };
            let mut bytes = Packet::status(id, error.to_byte(), &data).encode();
            if fault == Some(Fault::CorruptReplies) {
                let last = bytes.len() - 1;
                bytes[last] ^= 0x5A;
            }
            out.extend(bytes);
        }
        out
    }

    /// One servo's answer: an error, or the data.
    fn serve(&mut self, id: u8, request: &Packet) -> (Option<ErrorKind>, Vec<u8>) {
        let servo = self.servos.get_mut(&id).expect("a servo of this bus");
        let p = &request.params;
        let word = |i: usize| u16::from_le_bytes([p[i], p[i + 1]]);
        match Instruction::from_code(request.instruction) {
            Some(Instruction::Ping) => {
                let t = &servo.table;
                (None, vec![t[0], t[1], t[table::FIRMWARE_VERSION as usize]])
            }
            Some(Instruction::Read) | Some(Instruction::SyncRead) => {
                if p.len() < 4 {
                    return (Some(ErrorKind::DataLength), Vec::new());
                }
                let (address, len) = (word(0) as usize, word(2) as usize);
                match servo.table.get(address..address + len) {
                    Some(data) if len > 0 => (None, data.to_vec()),
                    _ => (Some(ErrorKind::DataRange), Vec::new()),
                }
            }
            Some(Instruction::Write) => {
                if p.len() < 3 {
                    return (Some(ErrorKind::DataLength), Vec::new());
                }
                (servo.write(word(0), &p[2..]), Vec::new())
            }
            Some(Instruction::Reboot) => {
                servo.table[table::TORQUE_ENABLE as usize] = 0;
                servo.table[table::HARDWARE_ERROR_STATUS as usize] = 0;
                self.faults.remove(&id);
                (None, Vec::new())
            }
            _ => (Some(ErrorKind::Instruction), Vec::new()),
        }
    }

    fn sync_write(&mut self, params: &[u8]) {
        if params.len() < 4 {
            return;
        }
        let address = u16::from_le_bytes([params[0], params[1]]);
        let len = u16::from_le_bytes([params[2], params[3]]) as usize;
        if len == 0 {
            return;
        }
        for entry in params[4..].chunks_exact(len + 1) {
            let (id, data) = (entry[0], &entry[1..]);
            if let Some(servo) = self.servos.get_mut(&id)
                && !self.faults.contains_key(&id)
            {
                let _ = servo.write(address, data);
            }
        }
    }
}

/// A [`SimBus`] served on a pseudo-terminal until dropped.
pub struct SimPort {
    path: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// The device side stays open, so the bus lives while clients come and go.
    _device: TTYPort,
}

impl SimPort {
    /// Serves `bus` on a new pseudo-terminal; clients open [`SimPort::path`].
    pub fn spawn(bus: Arc<Mutex<SimBus>>) -> io::Result<SimPort> {
        let (mut master, device) = TTYPort::pair().map_err(io::Error::other)?;
        master
            .set_timeout(Duration::from_millis(10))
            .map_err(io::Error::other)?;
        let path = device
            .name()
            .ok_or_else(|| io::Error::other("the pseudo-terminal has no name"))?;
        let stop = Arc::new(AtomicBool::new(false));
        let stopping = stop.clone();
        let thread = std::thread::Builder::new()
            .name("dynamixel sim".into())
            .spawn(move || serve(&mut master, &bus, &stopping))?;
        Ok(SimPort {
            path,
            stop,
            thread: Some(thread),
            _device: device,
        })
    }

    /// The device path clients open.
    pub fn path(&self) -> &str {
        &self.path
    }
}

impl Drop for SimPort {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Reads instruction packets off the wire and writes the servos' answers until `stop`.
/// A corrupt instruction gets no answer, as on a real bus, where the servo cannot trust the id.
fn serve(port: &mut TTYPort, bus: &Mutex<SimBus>, stop: &AtomicBool) {
    let mut received = Vec::new();
    let mut chunk = [0u8; 512];
    while !stop.load(Ordering::SeqCst) {
        match port.read(&mut chunk) {
            Ok(n) => received.extend_from_slice(&chunk[..n]),
            Err(e) if e.kind() == io::ErrorKind::TimedOut => continue,
            Err(_) => {
                // No client has the device open right now (EIO on Linux): wait for one.
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
        }
        loop {
            match packet::parse(&received) {
                Parsed::Packet(request, used) => {
                    received.drain(..used);
                    let reply = bus
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .answer(&request);
                    if !reply.is_empty() && port.write_all(&reply).is_err() {
                        break;
                    }
                }
                Parsed::Bad(_, used) => {
                    received.drain(..used);
                }
                Parsed::Incomplete { skip } => {
                    received.drain(..skip);
                    break;
                }
            }
        }
    }
}
