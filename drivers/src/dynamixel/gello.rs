//! GELLO leader arms on Dynamixel buses (one U2D2 per arm): the servos read with one sync read
//! per arm and mapped to follower joints by each arm's [`JointMap`]; and a simulated GELLO, the
//! same driver on [`SimBus`]es whose servos follow a scripted leader trajectory.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

use serde::{Deserialize, Serialize};
use serialport::SerialPort;
use vader_core::hal::{Cause, HalError, Leader, LeaderReading};
use vader_core::robot::{DOF, Joints};
use vader_core::teleop::{JointMap, MapError, Trigger};

use super::bus::{Bus, BusError, BusOptions};
use super::sim::{SimBus, SimPort};
use super::table;

/// Why a station file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum GelloFileError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The station file (`gello.toml`).
        path: PathBuf,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
    /// It is not a station file's TOML.
    #[error("{}: {source}", path.display())]
    Syntax {
        /// The station file (`gello.toml`).
        path: PathBuf,
        /// Where and why the parser stopped.
        #[source]
        source: toml::de::Error,
    },
    /// It names no leader arm.
    #[error("{}: no [[arm]]", path.display())]
    NoArms {
        /// The station file (`gello.toml`).
        path: PathBuf,
    },
    /// An arm's joint map cannot be used.
    #[error("{}: arm {arm}: {source}", path.display())]
    Map {
        /// The station file (`gello.toml`).
        path: PathBuf,
        /// Which arm, from 1.
        arm: usize,
        /// What is wrong with its map.
        #[source]
        source: MapError,
    },
    /// The bus rate is not one Dynamixel servos run at.
    #[error("{}: {baud} baud is not a Dynamixel rate", path.display())]
    Baud {
        /// The station file (`gello.toml`).
        path: PathBuf,
        /// The rate given.
        baud: u32,
    },
    /// The configuration could not be written as TOML.
    #[error("cannot write the station file: {0}")]
    Write(#[source] toml::ser::Error),
}

/// Why the leader arms cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum GelloError {
    /// An arm's bus did not open, or one of its servos did not answer.
    #[error("leader arm {arm} on {port}: {source}")]
    Bus {
        /// Which arm, from 1.
        arm: usize,
        /// Its serial device.
        port: String,
        /// The bus's error.
        #[source]
        source: BusError,
    },
    /// An arm's servos could not be read.
    #[error("leader arm {arm}: {source}")]
    Read {
        /// Which arm, from 1.
        arm: usize,
        /// The bus's error.
        #[source]
        source: BusError,
    },
    /// An arm's map could not be turned to read near the start pose.
    #[error("leader arm {arm}: {source}")]
    Map {
        /// Which arm, from 1.
        arm: usize,
        /// The map's refusal (an offset that no whole turn brings near the start).
        #[source]
        source: MapError,
    },
    /// A simulated arm's pseudo-terminal could not be opened.
    #[error("cannot open a pseudo-terminal: {0}")]
    Terminal(#[source] std::io::Error),
}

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
    pub fn to_toml(&self) -> Result<String, GelloFileError> {
        toml::to_string(self).map_err(GelloFileError::Write)
    }

    /// Reads and checks a station file.
    pub fn load(path: &Path) -> Result<GelloConfig, GelloFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| GelloFileError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        GelloConfig::parse(&text, path)
    }

    /// Checks a station file's `text`; `path` only names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<GelloConfig, GelloFileError> {
        let path = path.to_path_buf();
        let config: GelloConfig = match toml::from_str(text) {
            Ok(config) => config,
            Err(source) => return Err(GelloFileError::Syntax { path, source }),
        };
        if config.arm.is_empty() {
            return Err(GelloFileError::NoArms { path });
        }
        for (i, arm) in config.arm.iter().enumerate() {
            if let Err(source) = arm.map.validate() {
                return Err(GelloFileError::Map {
                    path,
                    arm: i + 1,
                    source,
                });
            }
        }
        if table::baud_code(config.baud).is_none() {
            return Err(GelloFileError::Baud {
                path,
                baud: config.baud,
            });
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
    pub fn open(name: &str, config: &GelloConfig, timeout_ms: u64) -> Result<Self, GelloError> {
        let options = BusOptions {
            baud: config.baud,
            timeout: std::time::Duration::from_millis(timeout_ms),
            ..BusOptions::default()
        };
        let mut arms = Vec::new();
        for (i, arm) in config.arm.iter().enumerate() {
            let fail = |source: BusError| GelloError::Bus {
                arm: i + 1,
                port: arm.port.clone(),
                source,
            };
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
    pub fn resolve_near(&mut self, start: &[Joints]) -> Result<(), GelloError> {
        for (i, (arm, start)) in self.arms.iter_mut().zip(start).enumerate() {
            let (raw, _) = arm
                .raw()
                .map_err(|source| GelloError::Read { arm: i + 1, source })?;
            arm.map
                .resolve_near(&raw, start)
                .map_err(|source| GelloError::Map { arm: i + 1, source })?;
        }
        Ok(())
    }

    /// Each arm's map in force.
    pub fn maps(&self) -> Vec<JointMap> {
        self.arms.iter().map(|a| a.map.clone()).collect()
    }

    /// Each arm's raw servo angles now, rad (for calibration).
    pub fn raw(&mut self) -> Result<Vec<[f64; DOF]>, GelloError> {
        self.arms
            .iter_mut()
            .enumerate()
            .map(|(i, a)| {
                a.raw()
                    .map(|(q, _)| q)
                    .map_err(|source| GelloError::Read { arm: i + 1, source })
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
                cause: Cause::of(e),
            })?;
            let q = arm.map.joints(&raw).map_err(|e| HalError::Protocol {
                device,
                cause: Cause::of(e),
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
    pub fn start(maps: &[JointMap], script: LeaderScript) -> Result<SimGello, GelloError> {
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
                .unwrap_or_else(PoisonError::into_inner)
                .set_motion(Box::new(move |t| {
                    let (q, squeeze) = script(t).get(arm).copied().unwrap_or_default();
                    leader_raw(&map_for_motion, &q, squeeze)
                }));
            let port = SimPort::spawn(bus.clone()).map_err(GelloError::Terminal)?;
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

/// A leader trajectory file that cannot be played.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// Nothing but blank lines and comments.
    #[error("the trajectory is empty")]
    Empty,
    /// The header lacks a column the rig needs.
    #[error("no `{0}` column")]
    NoColumn(String),
    /// A row is wrong (lines counted from 1, comments and blank lines included).
    #[error("line {line}: {problem}")]
    Row {
        /// The line.
        line: usize,
        /// What is wrong with it.
        #[source]
        problem: RowProblem,
    },
    /// A header and no row.
    #[error("the trajectory has a header but no rows")]
    NoRows,
}

/// What is wrong with one row of a leader trajectory.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RowProblem {
    /// A value does not parse.
    #[error("not a number ({0})")]
    NotANumber(#[source] std::num::ParseFloatError),
    /// The row has another width than the header.
    #[error("{values} values for {columns} columns")]
    Width {
        /// Values in the row.
        values: usize,
        /// Columns in the header.
        columns: usize,
    },
    /// A value is infinite or NaN.
    #[error("a value is not finite")]
    NotFinite,
    /// Its time is not after the row before's.
    #[error("time does not rise")]
    TimeDoesNotRise,
    /// A trigger value outside 0..1.
    #[error("a trigger is outside 0..1 ({0})")]
    Trigger(f64),
}

/// A recorded leader trajectory: rows of time and each arm's joints (and trigger), replayed by
/// a simulated GELLO with linear interpolation, holding the last row at the end.
///
/// The CSV's header names the columns: `t` (s), then per arm `armN_j1` .. `armN_j7` (rad, the
/// follower's joints) and optionally `armN_trigger` (0..1), arms numbered from 1 in the rig's
/// order. Times must rise.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderTrajectory {
    times: Vec<f64>,
    rows: Vec<Vec<(Joints, Option<f64>)>>,
}

impl LeaderTrajectory {
    /// Parses the CSV text for a rig of `arms` arms.
    pub fn from_csv(text: &str, arms: usize) -> Result<LeaderTrajectory, TrajectoryError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
        let (_, header) = lines.next().ok_or(TrajectoryError::Empty)?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let column = |name: String| {
            names
                .iter()
                .position(|n| *n == name)
                .ok_or(TrajectoryError::NoColumn(name))
        };
        let t = column("t".into())?;
        let mut joints = Vec::new();
        let mut triggers = Vec::new();
        for arm in 1..=arms {
            let arm_joints: Vec<usize> = (1..=DOF)
                .map(|j| column(format!("arm{arm}_j{j}")))
                .collect::<Result<_, _>>()?;
            joints.push(arm_joints);
            triggers.push(column(format!("arm{arm}_trigger")).ok());
        }
        let mut times = Vec::new();
        let mut rows = Vec::new();
        for (index, line) in lines {
            let at = |problem: RowProblem| TrajectoryError::Row {
                line: index + 1,
                problem,
            };
            let values: Vec<f64> = line
                .split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| at(RowProblem::NotANumber(e)))?;
            if values.len() != names.len() {
                return Err(at(RowProblem::Width {
                    values: values.len(),
                    columns: names.len(),
                }));
            }
            if values.iter().any(|v| !v.is_finite()) {
                return Err(at(RowProblem::NotFinite));
            }
            if times.last().is_some_and(|&last| values[t] <= last) {
                return Err(at(RowProblem::TimeDoesNotRise));
            }
            let row = joints
                .iter()
                .zip(&triggers)
                .map(|(cols, trigger)| {
                    let q = Joints::from_iterator(cols.iter().map(|&c| values[c]));
                    let squeeze = trigger.map(|c| values[c]);
                    match squeeze {
                        Some(s) if !(0.0..=1.0).contains(&s) => Err(at(RowProblem::Trigger(s))),
                        _ => Ok((q, squeeze)),
                    }
                })
                .collect::<Result<Vec<_>, _>>()?;
            times.push(values[t]);
            rows.push(row);
        }
        if rows.is_empty() {
            return Err(TrajectoryError::NoRows);
        }
        Ok(LeaderTrajectory { times, rows })
    }

    /// The pose at `t` s from the start.
    pub fn at(&self, t: f64) -> Vec<(Joints, Option<f64>)> {
        let next = self.times.partition_point(|&time| time <= t);
        if next == 0 {
            return self.rows[0].clone();
        }
        if next == self.times.len() {
            return self.rows[next - 1].clone();
        }
        let (t0, t1) = (self.times[next - 1], self.times[next]);
        let s = (t - t0) / (t1 - t0);
        self.rows[next - 1]
            .iter()
            .zip(&self.rows[next])
            .map(|((q0, g0), (q1, g1))| {
                let trigger = g0.zip(*g1).map(|(a, b)| a + (b - a) * s).or(*g0);
                (q0 + (q1 - q0) * s, trigger)
            })
            .collect()
    }

    /// The trajectory as a simulated GELLO's script.
    pub fn script(self) -> LeaderScript {
        Box::new(move |t| self.at(t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> String {
        let mut names = vec!["t".to_string()];
        for arm in 1..=2 {
            names.extend((1..=7).map(|j| format!("arm{arm}_j{j}")));
        }
        names.push("arm1_trigger".into());
        names.join(",")
    }

    #[test]
    fn a_recorded_trajectory_replays_interpolated() {
        let row = |t: f64, q: f64, g: f64| {
            let mut v = vec![t];
            v.extend(std::iter::repeat_n(q, 14));
            v.push(g);
            v.iter().map(f64::to_string).collect::<Vec<_>>().join(",")
        };
        let text = format!(
            "{}\n{}\n{}\n",
            header(),
            row(0.0, 0.0, 0.0),
            row(2.0, 0.4, 1.0)
        );
        let trajectory = LeaderTrajectory::from_csv(&text, 2).unwrap();
        let mid = trajectory.at(1.0);
        assert!((mid[0].0[3] - 0.2).abs() < 1e-12);
        assert_eq!(mid[0].1, Some(0.5));
        assert_eq!(mid[1].1, None);
        assert_eq!(trajectory.at(-1.0)[1].0[0], 0.0);
        assert_eq!(trajectory.at(9.0)[1].0[6], 0.4);
    }

    #[test]
    fn bad_trajectories_say_where() {
        let bad = |text: String| LeaderTrajectory::from_csv(&text, 2).unwrap_err();
        let row = |line, problem| TrajectoryError::Row { line, problem };
        assert_eq!(bad(String::new()), TrajectoryError::Empty);
        assert_eq!(
            bad("t,arm1_j1\n".into()),
            TrajectoryError::NoColumn("arm1_j2".into())
        );
        let zeros = vec!["0"; 16].join(",");
        assert_eq!(
            bad(format!("{}\n{zeros}\n{zeros}\n", header())),
            row(3, RowProblem::TimeDoesNotRise)
        );
        assert_eq!(
            bad(format!("{}\n0,1\n", header())),
            row(
                2,
                RowProblem::Width {
                    values: 2,
                    columns: 16
                }
            )
        );
        let nan = format!("{},NaN", vec!["0"; 15].join(","));
        assert_eq!(
            bad(format!("{}\n{nan}\n", header())),
            row(2, RowProblem::NotFinite)
        );
        let word = format!("{},x", vec!["0"; 15].join(","));
        assert!(matches!(
            bad(format!("{}\n{word}\n", header())),
            TrajectoryError::Row {
                line: 2,
                problem: RowProblem::NotANumber(_)
            }
        ));
        let squeezed = format!("{},3", vec!["0"; 15].join(","));
        assert_eq!(
            bad(format!("{}\n{squeezed}\n", header())),
            row(2, RowProblem::Trigger(3.0))
        );
        assert_eq!(bad(format!("{}\n", header())), TrajectoryError::NoRows);
    }
}
