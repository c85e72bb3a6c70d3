//! Devices files for tests of the real path.

use std::net::{Ipv4Addr, SocketAddr};

use vader_core::robot::Rig;
use vader_drivers::device_config::{ArmDriver, CameraDriver, DevicesConfig, ToolDriver};

/// A devices file naming a real driver for every device of `rig`, none of which answers: each
/// xArm and camera stream at loopback `port` (where nothing listens), each tool on a serial port
/// that does not exist.
pub fn all_real_unanswering(rig: &Rig, port: u16) -> DevicesConfig {
    let mut config = DevicesConfig::default();
    let address = SocketAddr::from((Ipv4Addr::LOCALHOST, port));
    for (i, arm) in rig.arms.iter().enumerate() {
        let name = arm.name.clone();
        let xarm = ArmDriver::Xarm {
            address: address.ip(),
            command_port: port,
            report_port: port,
        };
        config.arms.insert(name.clone(), xarm);
        config
            .cameras
            .insert(name.clone(), CameraDriver::Stream { address });
        let servo = ToolDriver::Dynamixel {
            port: format!("/dev/vader-no-such-port-{i}").into(),
            id: 1,
            baud: 57_600,
            servo: Default::default(),
        };
        config.tools.insert(name, servo);
    }
    config
}
