//! Which driver runs each device: the devices file (`assets/config/real.toml` for the robot, or
//! none for the built-in simulator) names, per arm, the simulated or the xArm driver with the
//! controller's address, and per palm camera and tool the simulated or the real driver. It is
//! parsed strictly (unknown fields and drivers are errors that name the file and the field), and
//! [`probe`] reports each device's connection state with a bounded wait, never hanging.

use std::collections::BTreeMap;
use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;
use thiserror::Error;
use vader_core::hal::Arm;
use vader_core::robot::Rig;

use crate::dynamixel::{Bus, BusOptions, ToolServo};
use crate::xarm::client::{XArm, XArmAddress};

/// The xArm controller's command and real-time report ports.
pub const XARM_COMMAND_PORT: u16 = 502;
/// See [`XARM_COMMAND_PORT`].
pub const XARM_REPORT_PORT: u16 = 30003;

/// An arm's driver.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "driver", rename_all = "lowercase", deny_unknown_fields)]
pub enum ArmDriver {
    /// The built-in simulator.
    Sim,
    /// A UFactory xArm controller over TCP.
    Xarm {
        /// The controller's IP address.
        address: IpAddr,
        /// Command port (default 502).
        #[serde(default = "command_port")]
        command_port: u16,
        /// Real-time report port (default 30003).
        #[serde(default = "report_port")]
        report_port: u16,
    },
}

fn command_port() -> u16 {
    XARM_COMMAND_PORT
}

fn report_port() -> u16 {
    XARM_REPORT_PORT
}

/// A palm camera's driver.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "driver", rename_all = "lowercase", deny_unknown_fields)]
pub enum CameraDriver {
    /// The simulator's rendered camera.
    Sim,
    /// An Intel RealSense D405, by serial number.
    Realsense {
        /// The camera's serial number.
        serial: String,
    },
    /// A camera served as a frame stream (`drivers::framestream`: the HIL rig's palm cameras).
    Stream {
        /// Where it is served, `HOST:PORT`.
        address: SocketAddr,
    },
}

/// A tool's driver.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "driver", rename_all = "lowercase", deny_unknown_fields)]
pub enum ToolDriver {
    /// The simulator's tool.
    Sim,
    /// A Dynamixel motor on a serial bus.
    Dynamixel {
        /// The serial port (e.g. /dev/ttyUSB0).
        port: PathBuf,
        /// The motor's id.
        id: u8,
        /// The bus's rate (default 57 600, as the servos ship).
        #[serde(default = "tool_baud")]
        baud: u32,
        /// The servo's travel and force, where they differ from the tool's defaults
        /// (`drivers::dynamixel::ToolServo::gripper` and `cutter`).
        #[serde(flatten)]
        servo: ServoOverrides,
    },
}

/// A tool servo's settings that differ from its tool's defaults.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoOverrides {
    /// The servo's angle with the tool fully open, rad.
    pub open_rad: Option<f64>,
    /// The servo's angle with the tool fully closed, rad.
    pub closed_rad: Option<f64>,
    /// The gripper's grip current, mA.
    pub grip_current_ma: Option<f64>,
    /// The longest a full stroke may take, ms.
    pub stroke_ms: Option<u64>,
}

impl ServoOverrides {
    /// `servo` with these settings applied.
    pub fn apply(&self, mut servo: ToolServo) -> ToolServo {
        servo.open_rad = self.open_rad.unwrap_or(servo.open_rad);
        servo.closed_rad = self.closed_rad.unwrap_or(servo.closed_rad);
        if servo.grip_current_ma.is_some() {
            servo.grip_current_ma = self.grip_current_ma.or(servo.grip_current_ma);
        }
        if let Some(ms) = self.stroke_ms {
            servo.stroke_time = Duration::from_millis(ms);
        }
        servo
    }
}

/// The devices file.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DevicesConfig {
    /// Per arm name (as in the rig).
    #[serde(default)]
    pub arms: BTreeMap<String, ArmDriver>,
    /// Per arm name: its palm camera.
    #[serde(default)]
    pub cameras: BTreeMap<String, CameraDriver>,
    /// Per arm name: its tool.
    #[serde(default)]
    pub tools: BTreeMap<String, ToolDriver>,
}

/// A devices file that cannot be used.
#[derive(Debug, Error)]
pub enum DevicesError {
    /// The file cannot be read.
    #[error("{path}: {error}")]
    Io {
        /// The file, as given.
        path: PathBuf,
        /// The system's reason.
        error: std::io::Error,
    },
    /// The file is not valid: bad TOML, an unknown field or driver, a bad address.
    #[error("{path}: {message}")]
    Invalid {
        /// The file, as given.
        path: PathBuf,
        /// What is wrong, with the field.
        message: String,
    },
    /// A device names an arm the rig does not have.
    #[error("{path}: {section}.{name}: the rig has no arm `{name}`")]
    UnknownArm {
        /// The file, as given.
        path: PathBuf,
        /// `arms`, `cameras` or `tools`.
        section: &'static str,
        /// The name.
        name: String,
    },
}

impl DevicesConfig {
    /// Reads and checks a devices file against the rig's arm names.
    pub fn load(path: &Path, rig: &Rig) -> Result<DevicesConfig, DevicesError> {
        let text = std::fs::read_to_string(path).map_err(|error| DevicesError::Io {
            path: path.to_owned(),
            error,
        })?;
        DevicesConfig::parse(&text, path, rig)
    }

    /// Checks a devices file's `text` against the rig's arm names; `path` only names it in
    /// errors.
    pub fn parse(text: &str, path: &Path, rig: &Rig) -> Result<DevicesConfig, DevicesError> {
        let config: DevicesConfig = toml::from_str(text).map_err(|e| DevicesError::Invalid {
            path: path.to_owned(),
            message: e.message().to_string()
                + &e.span()
                    .map(|s| format!(" (at byte {})", s.start))
                    .unwrap_or_default(),
        })?;
        let sections: [(&'static str, Vec<&String>); 3] = [
            ("arms", config.arms.keys().collect()),
            ("cameras", config.cameras.keys().collect()),
            ("tools", config.tools.keys().collect()),
        ];
        for (section, names) in sections {
            if let Some(name) = names.into_iter().find(|n| rig.arm(n).is_none()) {
                return Err(DevicesError::UnknownArm {
                    path: path.to_owned(),
                    section,
                    name: name.clone(),
                });
            }
        }
        Ok(config)
    }
}

/// One device's state, as [`probe`] found it.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceReport {
    /// e.g. `arm gripper`.
    pub device: String,
    /// e.g. `xarm at 192.168.1.201:502`.
    pub driver: String,
    /// `Ok` with what it said, or why it is not usable.
    pub state: Result<String, String>,
}

/// Whether the RealSense camera `serial` is connected.
#[cfg(feature = "realsense")]
fn realsense_state(serial: &str) -> Result<&'static str, crate::realsense::RealSenseError> {
    let connected = crate::realsense::serials()?;
    if connected.iter().any(|s| s == serial) {
        Ok("connected")
    } else {
        Err(crate::realsense::RealSenseError::NotConnected {
            serial: serial.to_string(),
            connected,
        })
    }
}

/// A RealSense camera asked of a build without the `realsense` feature; says how to get one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error(
    "this build has no RealSense driver: install librealsense2 2.56 and build with \
     `cargo build --release -p vader-app --features realsense`"
)]
pub struct NoRealSense;

/// Without the `realsense` feature there is no RealSense driver.
#[cfg(not(feature = "realsense"))]
fn realsense_state(_serial: &str) -> Result<&'static str, NoRealSense> {
    Err(NoRealSense)
}

fn tool_baud() -> u32 {
    57_600
}

/// Tries every configured device once, waiting at most `timeout` for each.
pub fn probe(config: &DevicesConfig, rig: &Rig, timeout: Duration) -> Vec<DeviceReport> {
    let mut out = Vec::new();
    for (name, driver) in &config.arms {
        let device = format!("arm {name}");
        let (driver, state) = match driver {
            ArmDriver::Sim => ("sim".to_string(), Ok("simulated".to_string())),
            ArmDriver::Xarm {
                address,
                command_port,
                report_port,
            } => {
                let command = SocketAddr::new(*address, *command_port);
                let arm = rig.arm(name).expect("checked when loaded");
                let limits = arm.joint_limits(&rig.config.motion);
                let address = XArmAddress {
                    command,
                    report: SocketAddr::new(*address, *report_port),
                    timeout,
                };
                let state = XArm::connect(name, address, limits)
                    .and_then(|mut a| {
                        std::thread::sleep(Duration::from_millis(50));
                        a.state()
                    })
                    .map(|s| format!("connected, {:?}, fault {:?}", s.motion, s.fault))
                    .map_err(|e| e.to_string());
                (format!("xarm at {command}"), state)
            }
        };
        out.push(DeviceReport {
            device,
            driver,
            state,
        });
    }
    for (name, driver) in &config.cameras {
        let (driver, state) = match driver {
            CameraDriver::Sim => ("sim".to_string(), Ok("simulated".to_string())),
            CameraDriver::Realsense { serial } => {
                let state = realsense_state(serial)
                    .map(str::to_string)
                    .map_err(|e| e.to_string());
                (format!("realsense {serial}"), state)
            }
            CameraDriver::Stream { address } => {
                // Placed nowhere: the probe only asks what it is.
                let unplaced: crate::framestream::PoseSource =
                    Box::new(|| Ok(nalgebra::Isometry3::identity()));
                let state = crate::framestream::StreamCamera::connect(
                    &format!("{name} camera"),
                    *address,
                    timeout,
                    unplaced,
                )
                .map(|c| {
                    let k = vader_core::hal::RgbdCamera::intrinsics(&c);
                    format!("streaming {} x {} as {}", k.width, k.height, c.served_as())
                })
                .map_err(|e| e.to_string());
                (format!("stream at {address}"), state)
            }
        };
        out.push(DeviceReport {
            device: format!("camera {name}"),
            driver,
            state,
        });
    }
    for (name, driver) in &config.tools {
        let (driver, state) = match driver {
            ToolDriver::Sim => ("sim".to_string(), Ok("simulated".to_string())),
            ToolDriver::Dynamixel { port, id, baud, .. } => {
                let options = BusOptions {
                    baud: *baud,
                    timeout: timeout.min(Duration::from_millis(200)),
                    retries: 1,
                };
                let state = Bus::open(&port.to_string_lossy(), options)
                    .and_then(|mut bus| bus.ping(*id))
                    .map(|p| format!("answering, model {}, firmware {}", p.model, p.firmware))
                    .map_err(|e| e.to_string());
                (format!("dynamixel {} id {id}", port.display()), state)
            }
        };
        out.push(DeviceReport {
            device: format!("tool {name}"),
            driver,
            state,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tool_servo_takes_its_overrides_and_refuses_unknown_fields() {
        let text = "[tools.gripper]\ndriver = \"dynamixel\"\nport = \"/dev/ttyUSB0\"\nid = 2\n\
                    open_rad = 0.5\ngrip_current_ma = 250.0\nstroke_ms = 900\n";
        let config: DevicesConfig = toml::from_str(text).unwrap();
        let ToolDriver::Dynamixel {
            id, baud, servo, ..
        } = &config.tools["gripper"]
        else {
            panic!("{config:?}")
        };
        assert_eq!((*id, *baud), (2, 57_600));
        let gripper = servo.apply(ToolServo::gripper(2));
        assert_eq!(gripper.open_rad, 0.5);
        assert_eq!(gripper.closed_rad, ToolServo::gripper(2).closed_rad);
        assert_eq!(gripper.grip_current_ma, Some(250.0));
        assert_eq!(gripper.stroke_time, Duration::from_millis(900));
        // A cutter has no grip current to set.
        assert_eq!(servo.apply(ToolServo::cutter(2)).grip_current_ma, None);
        let typo = "[tools.gripper]\ndriver = \"dynamixel\"\nport = \"/dev/ttyUSB0\"\nid = 2\n\
                    open_radians = 0.5\n";
        let e = toml::from_str::<DevicesConfig>(typo)
            .unwrap_err()
            .to_string();
        assert!(e.contains("open_radians"), "{e}");
    }
}
