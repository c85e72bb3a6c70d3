//! GELLO leader arms on Dynamixel buses (one U2D2 per arm): the servos read with one sync read
//! per arm and mapped to follower joints by each arm's [`JointMap`]; and a simulated GELLO, the
//! same driver on [`SimBus`]es whose servos follow a scripted leader trajectory.

use std::path::Path;
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};
use serialport::SerialPort;
use vader_core::hal::{HalError, Leader, LeaderReading};
use vader_core::robot::{DOF, Joints};
use vader_core::teleop::{JointMap, Trigger};

use super::bus::{Bus, BusError, BusOptions};
use super::sim::{SimBus, SimPort};
use super::table;

/// One leader arm in the station's file: its port and its map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaderArmConfig {
    /// The serial device of its U2D2 (`/dev/ttyUSB0`, or a simulator's pseudo-terminal).
    pub port: String,
    /// The joint map.
    pub map: JointMap,
}

/// The station's file (`gello.toml`): the bus rate and each leader arm, in the rig's order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GelloConfig {
    /// Serial rate, baud.
    pub baud: u32,
    /// The arms.
    pub arm: Vec<LeaderArmConfig>,
}

impl GelloConfig {
    /// The station file's text.
    pub fn to_toml(&self) -> Result<String, String> {
        toml::to_string(self).map_err(|e| format!("cannot write the station file: {e}"))
    }

    /// Reads and checks a station file.
    pub fn load(path: &Path) -> Result<GelloConfig, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let config: GelloConfig =
            toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if config.arm.is_empty() {
            return Err(format!("{}: no [[arm]]", path.display()));
        }
        for (i, arm) in config.arm.iter().enumerate() {
            arm.map
                .validate()
                .map_err(|e| format!("{}: arm {}: {e}", path.display(), i + 1))?;
        }
        if table::baud_code(config.baud).is_none() {
            return Err(format!(
                "{}: {} baud is not a Dynamixel rate",
                path.display(),
                config.baud
            ));
        }
        Ok(config)
    }
}

struct LeaderArm {
    bus: Bus<Box<dyn SerialPort>>,
    map: JointMap,
    ids: Vec<u8>,
}

impl LeaderArm {
    /// The raw joint angles and the trigger's, rad.
    fn raw(&mut self) -> Result<([f64; DOF], Option<f64>), BusError> {
        let ticks = self.bus.present_positions(&self.ids)?;
        let joints = std::array::from_fn(|j| table::ticks_to_rad(ticks[j]));
        Ok((joints, ticks.get(DOF).map(|&t| table::ticks_to_rad(t))))
    }
}

/// GELLO leader arms, one Dynamixel bus each.
pub struct GelloLeader {
    name: String,
    arms: Vec<LeaderArm>,
}

impl GelloLeader {
    /// Opens every arm's bus, checks each servo answers, and turns their torque off (the
    /// operator moves them by hand).
    pub fn open(name: &str, config: &GelloConfig, timeout_ms: u64) -> Result<Self, String> {
        let options = BusOptions {
            baud: config.baud,
            timeout: std::time::Duration::from_millis(timeout_ms),
            ..BusOptions::default()
        };
        let mut arms = Vec::new();
        for (i, arm) in config.arm.iter().enumerate() {
            let fail = |e: BusError| format!("leader arm {} on {}: {e}", i + 1, arm.port);
            let mut bus = Bus::open(&arm.port, options).map_err(fail)?;
            let mut ids = arm.map.ids.to_vec();
            ids.extend(arm.map.trigger.map(|t: Trigger| t.id));
            for &id in &ids {
                bus.ping(id).map_err(fail)?;
                bus.torque_enable(id, false).map_err(fail)?;
            }
            arms.push(LeaderArm {
                bus,
                map: arm.map.clone(),
                ids,
            });
        }
        Ok(GelloLeader {
            name: name.to_string(),
            arms,
        })
    }

    /// Shifts each map's offsets by whole turns so the leaders read nearest `start` (the pose
    /// they were put in before streaming), as a servo's absolute reading can wrap after a
    /// power cycle.
    pub fn resolve_near(&mut self, start: &[Joints]) -> Result<(), String> {
        for (i, (arm, start)) in self.arms.iter_mut().zip(start).enumerate() {
            let (raw, _) = arm
                .raw()
                .map_err(|e| format!("leader arm {}: {e}", i + 1))?;
            arm.map
                .resolve_near(&raw, start)
                .map_err(|e| format!("leader arm {}: {e}", i + 1))?;
        }
        Ok(())
    }

    /// Each arm's map in force.
    pub fn maps(&self) -> Vec<JointMap> {
        self.arms.iter().map(|a| a.map.clone()).collect()
    }

    /// Each arm's raw servo angles now, rad (for calibration).
    pub fn raw(&mut self) -> Result<Vec<[f64; DOF]>, String> {
        self.arms
            .iter_mut()
            .enumerate()
            .map(|(i, a)| {
                a.raw()
                    .map(|(q, _)| q)
                    .map_err(|e| format!("leader arm {}: {e}", i + 1))
            })
            .collect()
    }
}

impl Leader for GelloLeader {
    fn name(&self) -> &str {
        &self.name
    }

    fn read(&mut self) -> Result<LeaderReading, HalError> {
        let mut reading = LeaderReading {
            arms: Vec::with_capacity(self.arms.len()),
            triggers: Vec::with_capacity(self.arms.len()),
        };
        for (i, arm) in self.arms.iter_mut().enumerate() {
            let device = format!("{} arm {}", self.name, i + 1);
            let (raw, trigger) = arm.raw().map_err(|e| HalError::Disconnected {
                device: device.clone(),
                detail: e.to_string(),
            })?;
            let q = arm.map.joints(&raw).map_err(|e| HalError::Protocol {
                device,
                detail: e.to_string(),
            })?;
            reading.arms.push(q.into());
            reading
                .triggers
                .push(arm.map.trigger.zip(trigger).map(|(t, raw)| t.squeeze(raw)));
        }
        Ok(reading)
    }
}

/// Where a scripted operator holds the leaders at a time: s since start -> joints and trigger
/// squeeze per arm.
pub type LeaderScript = Box<dyn Fn(f64) -> Vec<(Joints, Option<f64>)> + Send + Sync>;

/// A simulated GELLO: one [`SimBus`] per leader arm on its own pseudo-terminal, the servos
/// moved by `script` through the inverse of each map; `config` gets the devices' paths.
pub struct SimGello {
    /// The station file for the simulated buses (their pseudo-terminal paths filled in).
    pub config: GelloConfig,
    /// The buses, to inject faults.
    pub buses: Vec<Arc<Mutex<SimBus>>>,
    _ports: Vec<SimPort>,
}

impl SimGello {
    /// Starts the buses for `maps` (one per arm), moving along `script`.
    pub fn start(maps: &[JointMap], script: LeaderScript) -> Result<SimGello, String> {
        let script = Arc::new(script);
        let mut buses = Vec::new();
        let mut ports = Vec::new();
        let mut arms = Vec::new();
        for (arm, map) in maps.iter().enumerate() {
            let mut ids = map.ids.to_vec();
            ids.extend(map.trigger.map(|t| t.id));
            let bus = Arc::new(Mutex::new(SimBus::new(ids)));
            let (map_for_motion, script) = (map.clone(), script.clone());
            bus.lock()
                .map_err(|_| "the simulated bus is broken")?
                .set_motion(Box::new(move |t| {
                    let (q, squeeze) = script(t).get(arm).copied().unwrap_or_default();
                    leader_raw(&map_for_motion, &q, squeeze)
                }));
            let port = SimPort::spawn(bus.clone())
                .map_err(|e| format!("cannot open a pseudo-terminal: {e}"))?;
            arms.push(LeaderArmConfig {
                port: port.path().to_string(),
                map: map.clone(),
            });
            buses.push(bus);
            ports.push(port);
        }
        Ok(SimGello {
            config: GelloConfig {
                baud: BusOptions::default().baud,
                arm: arms,
            },
            buses,
            _ports: ports,
        })
    }
}

/// The servo angles a leader shows in pose `q` (the map run backwards).
fn leader_raw(map: &JointMap, q: &Joints, squeeze: Option<f64>) -> Vec<(u8, f64)> {
    let mut raw: Vec<(u8, f64)> = (0..DOF)
        .map(|j| (map.ids[j], q[j] * map.signs[j] + map.offsets[j]))
        .collect();
    if let (Some(t), Some(s)) = (map.trigger, squeeze) {
        raw.push((
            t.id,
            (t.open_deg + s.clamp(0.0, 1.0) * (t.close_deg - t.open_deg)).to_radians(),
        ));
    }
    raw
}
