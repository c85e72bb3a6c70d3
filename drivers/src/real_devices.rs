//! An all-real rig's devices: a devices file that names a real driver for every arm, palm
//! camera and tool, in types that cannot name the simulator. Only such a file opens a rigging
//! with no simulator inside (`Rigging::real`): no simulated world, clock, platform or scene.
//! A file that leaves any device to the simulator is a mixed rig, and
//! [`DevicesConfig::left_to_simulator`] says which parts are simulated.

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;

use thiserror::Error;
use vader_core::hal::ToolKind;
use vader_core::robot::Rig;

use crate::device_config::{ArmDriver, CameraDriver, DevicesConfig, ServoOverrides, ToolDriver};

/// Where an xArm controller answers: its address and its command and report ports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct XarmLink {
    /// The controller's IP address.
    pub address: IpAddr,
    /// The command port (502 on the controller).
    pub command_port: u16,
    /// The real-time report port (30003 on the controller).
    pub report_port: u16,
}

/// A tool's Dynamixel servo: its bus, its id and rate, and its settings.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamixelLink {
    /// The serial port.
    pub port: PathBuf,
    /// The servo's id on the bus.
    pub id: u8,
    /// The bus's rate, baud.
    pub baud: u32,
    /// The servo's travel and force where they differ from the tool's defaults.
    pub servo: ServoOverrides,
}

/// A real palm camera.
#[derive(Debug, Clone, PartialEq)]
pub enum RealCamera {
    /// An Intel RealSense D405, by serial number.
    Realsense {
        /// The camera's serial number.
        serial: String,
    },
    /// A camera served as a frame stream (`drivers::framestream`).
    Stream {
        /// Where it is served.
        address: SocketAddr,
    },
}

impl ArmDriver {
    /// The controller this driver connects to; `None` for the simulator.
    pub fn real(&self) -> Option<XarmLink> {
        match self {
            ArmDriver::Sim => None,
            ArmDriver::Xarm {
                address,
                command_port,
                report_port,
            } => Some(XarmLink {
                address: *address,
                command_port: *command_port,
                report_port: *report_port,
            }),
        }
    }
}

impl ToolDriver {
    /// The servo this driver commands; `None` for the simulator.
    pub fn real(&self) -> Option<DynamixelLink> {
        match self {
            ToolDriver::Sim => None,
            ToolDriver::Dynamixel {
                port,
                id,
                baud,
                servo,
            } => Some(DynamixelLink {
                port: port.clone(),
                id: *id,
                baud: *baud,
                servo: *servo,
            }),
        }
    }
}

impl CameraDriver {
    /// The camera this driver reads; `None` for the simulator's.
    pub fn real(&self) -> Option<RealCamera> {
        match self {
            CameraDriver::Sim => None,
            CameraDriver::Realsense { serial } => Some(RealCamera::Realsense {
                serial: serial.clone(),
            }),
            CameraDriver::Stream { address } => Some(RealCamera::Stream { address: *address }),
        }
    }
}

/// Every device of a rig on its real driver, in the rig's arm order.
#[derive(Debug, Clone, PartialEq)]
pub struct RealDevices {
    /// Each arm's controller.
    pub arms: Vec<XarmLink>,
    /// Each arm's palm camera.
    pub cameras: Vec<RealCamera>,
    /// The gripper and the cutter, each with the arm it rides on.
    pub tools: [(ToolKind, usize, DynamixelLink); 2],
}

/// Why a devices file is not an all-real rig: the devices it leaves to the simulator.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("the devices file leaves {} to the simulator", .0.join(", "))]
pub struct LeftToSimulator(pub Vec<String>);

/// Which tool an arm of `rig` carries, by its model's tool link.
pub fn tool_kind(rig: &Rig, arm: usize) -> Option<ToolKind> {
    match rig.arms[arm].model.tool() {
        "gripper" => Some(ToolKind::Gripper),
        "cutter" => Some(ToolKind::Cutter),
        _ => None,
    }
}

impl DevicesConfig {
    /// Every device on its real driver, or the devices the file leaves to the simulator (an
    /// arm, camera or tool it does not name, or names as `sim`).
    pub fn all_real(&self, rig: &Rig) -> Result<RealDevices, LeftToSimulator> {
        let left = self.left_to_simulator(rig);
        if !left.is_empty() {
            return Err(LeftToSimulator(left));
        }
        let real_arm = |name: &String| self.arms.get(name).and_then(ArmDriver::real);
        let real_camera = |name: &String| self.cameras.get(name).and_then(CameraDriver::real);
        let tool = |kind: ToolKind| {
            let arm = (0..rig.arms.len()).find(|&i| tool_kind(rig, i) == Some(kind))?;
            let link = self.tools.get(&rig.arms[arm].name)?.real()?;
            Some((kind, arm, link))
        };
        // Each is there: `left` named every one that is not.
        let complete = || {
            Some(RealDevices {
                arms: rig
                    .arms
                    .iter()
                    .map(|a| real_arm(&a.name))
                    .collect::<Option<_>>()?,
                cameras: (rig.arms.iter().map(|a| real_camera(&a.name))).collect::<Option<_>>()?,
                tools: [tool(ToolKind::Gripper)?, tool(ToolKind::Cutter)?],
            })
        };
        complete().ok_or_else(|| {
            LeftToSimulator(vec![
                "a tool (the rig needs one gripper arm and one cutter arm)".into(),
            ])
        })
    }

    /// The devices of `rig` this file leaves to the simulator, e.g. `camera cutter`; with any,
    /// the simulator also runs the clock, the platform and the plant row.
    pub fn left_to_simulator(&self, rig: &Rig) -> Vec<String> {
        let mut left = Vec::new();
        for (i, arm) in rig.arms.iter().enumerate() {
            let name = &arm.name;
            if self.arms.get(name).and_then(ArmDriver::real).is_none() {
                left.push(format!("arm {name}"));
            }
            if self
                .cameras
                .get(name)
                .and_then(CameraDriver::real)
                .is_none()
            {
                left.push(format!("camera {name}"));
            }
            let tool = self.tools.get(name).and_then(ToolDriver::real);
            match (tool_kind(rig, i), tool) {
                (Some(_), None) => left.push(format!("tool {name}")),
                (None, _) => left.push(format!("tool {name} (its model's tool is no known tool)")),
                (Some(_), Some(_)) => {}
            }
        }
        left
    }
}
