//! The harvesting tools on Dynamixel servos (one XM430 each), behind `hal::Tool`:
//! - the soft gripper closes in current-based position mode: it heads for its closed position
//!   pushing with at most its grip current, so on a fruit it stops and holds (reported as
//!   [`ToolState::holding`]) instead of crushing it;
//! - the cutter's blades run in position mode, and each stroke must end within its stroke time:
//!   blades that stall short are reported jammed, and closing them again is refused until they
//!   have been opened.
//!
//! A servo that stops answering is `Disconnected`; its alarms (overload, overheating, input
//! voltage) come back in plain words.

use std::time::{Duration, Instant};

use serialport::SerialPort;
use vader_core::hal::{Cause, CommandRefusal, HalError, Tool, ToolKind, ToolState, ToolTrouble};

use super::bus::{Bus, BusError, BusOptions};
use super::table;

/// A tool's servo and how it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolServo {
    /// The servo's id on its bus.
    pub id: u8,
    /// The servo's angle with the tool fully open, rad.
    pub open_rad: f64,
    /// The servo's angle with the tool fully closed, rad.
    pub closed_rad: f64,
    /// The gripper's grip current, mA (current-based position mode); `None`: position mode.
    pub grip_current_ma: Option<f64>,
    /// The longest a full stroke may take.
    pub stroke_time: Duration,
}

impl ToolServo {
    /// The soft gripper: fingers 1.6 rad of servo travel from open to closed, gripping with at
    /// most 300 mA.
    pub fn gripper(id: u8) -> ToolServo {
        ToolServo {
            id,
            open_rad: 1.0,
            closed_rad: 2.6,
            grip_current_ma: Some(300.0),
            stroke_time: Duration::from_millis(1500),
        }
    }

    /// The peduncle cutter: blades 1.0 rad of servo travel from open to closed.
    pub fn cutter(id: u8) -> ToolServo {
        ToolServo {
            id,
            open_rad: 1.0,
            closed_rad: 2.0,
            grip_current_ma: None,
            stroke_time: Duration::from_millis(1000),
        }
    }

    /// The servo angle, rad, at which the tool is `percent` open.
    pub fn rad_of(&self, percent: f64) -> f64 {
        self.closed_rad + (self.open_rad - self.closed_rad) * percent / 100.0
    }

    /// The tool's opening, percent, at servo angle `rad`.
    pub fn percent_of(&self, rad: f64) -> f64 {
        ((rad - self.closed_rad) / (self.open_rad - self.closed_rad) * 100.0).clamp(0.0, 100.0)
    }
}

/// A share of the grip current above which a stopped gripper is holding something.
const HOLDING_SHARE: f64 = 0.8;

/// A tool on a Dynamixel servo.
pub struct DynamixelTool {
    name: String,
    kind: ToolKind,
    bus: Bus<Box<dyn SerialPort>>,
    servo: ToolServo,
    target: f64,
    commanded: Instant,
    started: Instant,
    jammed: bool,
}

impl DynamixelTool {
    /// Opens the tool `name` of `kind` on the bus at `port` (57 600 baud) and sends it open.
    pub fn open(
        name: &str,
        kind: ToolKind,
        port: &str,
        servo: ToolServo,
    ) -> Result<DynamixelTool, HalError> {
        DynamixelTool::open_with(name, kind, port, BusOptions::default(), servo)
    }

    /// As [`DynamixelTool::open`], on a bus with `options`.
    pub fn open_with(
        name: &str,
        kind: ToolKind,
        port: &str,
        options: BusOptions,
        servo: ToolServo,
    ) -> Result<DynamixelTool, HalError> {
        let bus = Bus::open(port, options).map_err(|e| HalError::Disconnected {
            device: name.into(),
            cause: Cause::of(e),
        })?;
        DynamixelTool::on(name, kind, bus, servo)
    }

    /// The tool on an open bus: checks the servo answers, sets its mode (and grip current),
    /// turns its torque on and sends it open.
    pub fn on(
        name: &str,
        kind: ToolKind,
        bus: Bus<Box<dyn SerialPort>>,
        servo: ToolServo,
    ) -> Result<DynamixelTool, HalError> {
        let mut tool = DynamixelTool {
            name: name.into(),
            kind,
            bus,
            servo,
            target: 100.0,
            commanded: Instant::now(),
            started: Instant::now(),
            jammed: false,
        };
        let id = servo.id;
        let bus = &mut tool.bus;
        let setup = (|| {
            bus.ping(id)?;
            bus.torque_enable(id, false)?;
            let mode = match servo.grip_current_ma {
                Some(_) => table::CURRENT_POSITION_MODE,
                None => table::POSITION_MODE,
            };
            bus.write(id, table::OPERATING_MODE, &[mode])?;
            if let Some(ma) = servo.grip_current_ma {
                let units = (ma / table::CURRENT_UNIT_MA).round() as u16;
                bus.write(id, table::GOAL_CURRENT, &units.to_le_bytes())?;
            }
            bus.torque_enable(id, true)
        })();
        setup.map_err(|e| tool.error(e))?;
        tool.command(100.0)?;
        Ok(tool)
    }

    fn error(&self, e: BusError) -> HalError {
        let device = self.name.clone();
        match e {
            BusError::Hardware { faults, .. } => HalError::ToolFault {
                device,
                fault: ToolTrouble::ServoAlarm(faults),
            },
            BusError::Device { error, .. } => HalError::Refused {
                device,
                reason: CommandRefusal::Servo(error.to_string()),
            },
            other => HalError::Disconnected {
                device,
                cause: Cause::of(other),
            },
        }
    }
}

impl Tool for DynamixelTool {
    fn kind(&self) -> ToolKind {
        self.kind
    }

    fn command(&mut self, open_percent: f64) -> Result<(), HalError> {
        if !(0.0..=100.0).contains(&open_percent) {
            return Err(HalError::Refused {
                device: self.name.clone(),
                reason: CommandRefusal::OpeningOutOfRange(open_percent),
            });
        }
        if self.jammed && open_percent < 100.0 {
            return Err(HalError::Refused {
                device: self.name.clone(),
                reason: CommandRefusal::Jammed,
            });
        }
        let goal = table::rad_to_ticks(self.servo.rad_of(open_percent));
        self.bus
            .write(self.servo.id, table::GOAL_POSITION, &goal.to_le_bytes())
            .map_err(|e| self.error(e))?;
        self.target = open_percent;
        self.commanded = Instant::now();
        if open_percent >= 100.0 {
            self.jammed = false;
        }
        Ok(())
    }

    fn state(&mut self) -> Result<ToolState, HalError> {
        // Present Current (2 bytes), Velocity (4) and Position (4), in one read.
        let raw = self
            .bus
            .read(self.servo.id, table::PRESENT_CURRENT, 10)
            .map_err(|e| self.error(e))?;
        let current_ma = i16::from_le_bytes([raw[0], raw[1]]) as f64 * table::CURRENT_UNIT_MA;
        let ticks = i32::from_le_bytes([raw[6], raw[7], raw[8], raw[9]]);
        let open_percent = self.servo.percent_of(table::ticks_to_rad(ticks));
        let reached = (open_percent - self.target).abs() < 0.5;
        let holding = !reached
            && self
                .servo
                .grip_current_ma
                .is_some_and(|grip| current_ma.abs() >= HOLDING_SHARE * grip);
        if !reached && !holding && self.commanded.elapsed() > self.servo.stroke_time {
            self.jammed = self.servo.grip_current_ma.is_none();
            return Err(HalError::ToolFault {
                device: self.name.clone(),
                fault: ToolTrouble::Stalled {
                    open_percent,
                    target_percent: self.target,
                    stroke_ms: self.servo.stroke_time.as_millis(),
                },
            });
        }
        Ok(ToolState {
            stamp: self.started.elapsed().as_secs_f64(),
            open_percent,
            target_percent: self.target,
            holding,
        })
    }
}
