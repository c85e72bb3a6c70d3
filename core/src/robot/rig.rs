//! The dual-arm rig: `assets/rig.toml` parsed with serde into typed sections, validated, and
//! combined with the URDF into one [`ArmModel`] per arm placed at its mount.
//!
//! Every error names the file, the field and what is wrong with it.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::ik::{IkError, IkOptions, IkSolution, IkTarget};
use super::model::{ArmModel, ModelError};
use super::{DOF, Joints, joints_from_degrees};
use crate::trajectory::JointLimits;

/// Why a rig could not be loaded.
#[derive(Debug, Error)]
pub enum RigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {error}")]
    Io {
        /// The file, as given.
        path: PathBuf,
        /// The I/O failure.
        #[source]
        error: std::io::Error,
    },
    /// The file is not valid TOML or does not match the rig schema.
    #[error("{path}: {message}")]
    Parse {
        /// The file, as given.
        path: PathBuf,
        /// What the parser reported, with line and column.
        message: String,
    },
    /// A field holds a value the rig cannot use.
    #[error("{path}: field `{field}`: {problem}")]
    Invalid {
        /// The file, as given.
        path: PathBuf,
        /// Dotted path of the field, e.g. `arms[1].home_deg[3]`.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// The robot description named by the rig is unusable.
    #[error("{path}: {error}")]
    Model {
        /// The URDF file.
        path: PathBuf,
        /// What is wrong with it.
        #[source]
        error: ModelError,
    },
}

/// The whole of `rig.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    /// Where the robot description lives.
    pub robot: RobotConfig,
    /// The arms, in the order the rest of the system indexes them.
    pub arms: Vec<ArmConfig>,
    /// The vehicle body behind the arms.
    pub platform: BoxConfig,
    /// The ground plane.
    pub ground: GroundConfig,
    /// The storage bin.
    pub bin: BoxConfig,
    /// The harvest workspace.
    pub workspace: WorkspaceConfig,
    /// The wall that splits the shared workspace.
    pub wall: WallConfig,
    /// Palm camera model.
    pub camera: CameraConfig,
    /// Speed and acceleration limits.
    pub motion: MotionConfig,
    /// Collision-check settings.
    #[serde(default)]
    pub collision: CollisionConfig,
}

/// `[robot]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// URDF path, relative to the rig file.
    pub urdf: PathBuf,
}

/// One `[[arms]]` entry.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// Name used everywhere else (`gripper`, `cutter`).
    pub name: String,
    /// Tool subtree of the URDF this arm carries.
    pub tool: String,
    /// Pose of the arm base in the platform frame.
    pub mount: MountConfig,
    /// Home configuration, degrees.
    pub home_deg: [f64; DOF],
    /// Configuration above the bin, degrees, for arms that store fruit.
    #[serde(default)]
    pub storage_deg: Option<[f64; DOF]>,
}

/// A pose given as a position and roll-pitch-yaw in degrees (URDF's fixed-axis convention).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountConfig {
    /// Position, m.
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw, degrees.
    pub rpy_deg: [f64; 3],
}

impl MountConfig {
    /// As an isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        let [r, p, y] = self.rpy_deg.map(f64::to_radians);
        Isometry3::from_parts(
            Translation3::new(self.xyz[0], self.xyz[1], self.xyz[2]),
            UnitQuaternion::from_euler_angles(r, p, y),
        )
    }
}

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxConfig {
    /// Centre, m.
    pub centre: [f64; 3],
    /// Full extents, m.
    pub size: [f64; 3],
}

/// `[ground]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundConfig {
    /// Height of the ground plane, m.
    pub z: f64,
}

/// `[workspace]`: the box peppers are harvested from.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceConfig {
    /// Lowest corner, m.
    pub min: [f64; 3],
    /// Highest corner, m.
    pub max: [f64; 3],
}

impl WorkspaceConfig {
    /// Whether `p` lies inside the box (boundary included).
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// `[wall]`: the dividing wall.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallConfig {
    /// Full extents, m.
    pub size: [f64; 3],
    /// Centre x, m.
    pub centre_x: f64,
    /// Centre z, m.
    pub centre_z: f64,
    /// Lowest y the wall may stand at, m.
    pub y_min: f64,
    /// Highest y the wall may stand at, m.
    pub y_max: f64,
}

impl WallConfig {
    /// Centre of the wall for a target at `target_y` (clamped into the allowed band).
    pub fn centre(&self, target_y: f64) -> Point3<f64> {
        Point3::new(
            self.centre_x,
            target_y.clamp(self.y_min, self.y_max),
            self.centre_z,
        )
    }
}

/// `[camera]`: the palm cameras' stream and pinhole model.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Focal length in x, px.
    pub fx: f64,
    /// Focal length in y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Metres per depth unit.
    pub depth_scale: f64,
    /// Frame rate, Hz.
    pub fps: f64,
    /// Nearest valid depth, m.
    pub min_depth: f64,
    /// Farthest depth reported, m.
    pub max_depth: f64,
}

/// `[motion]`: speed limits for planning and execution.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionConfig {
    /// Joint speed limit used for planning, rad/s.
    pub max_joint_velocity: f64,
    /// Joint acceleration limit, rad/s².
    pub max_joint_acceleration: f64,
    /// Fraction of the speed limit used for Cartesian moves, (0, 1].
    pub velocity_scaling: f64,
    /// Fraction of the acceleration limit used for Cartesian moves, (0, 1].
    pub acceleration_scaling: f64,
}

/// `[collision]`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionConfig {
    /// Pairs of link names never checked against each other (on the same arm), beyond adjacent
    /// links, which are always skipped.
    #[serde(default)]
    pub allowed: Vec<[String; 2]>,
}

/// One arm of the rig, placed at its mount.
#[derive(Debug, Clone, PartialEq)]
pub struct RigArm {
    /// Arm name from the rig.
    pub name: String,
    /// Kinematic model with the arm's tool.
    pub model: ArmModel,
    /// Pose of the arm base in the platform frame.
    pub mount: Isometry3<f64>,
    /// Home configuration.
    pub home: Joints,
    /// Configuration above the bin, if this arm stores fruit.
    pub storage: Option<Joints>,
}

impl RigArm {
    /// The limits this arm moves under: its joint ranges, and the rig's `motion` speed and
    /// acceleration limits.
    pub fn joint_limits(&self, motion: &MotionConfig) -> JointLimits {
        JointLimits {
            lower: self.model.lower_limits(),
            upper: self.model.upper_limits(),
            max_velocity: motion.max_joint_velocity,
            max_acceleration: motion.max_joint_acceleration,
        }
    }

    /// Tool centre point in the platform frame.
    pub fn tcp_pose(&self, q: &Joints) -> Isometry3<f64> {
        self.mount * self.model.tcp_pose(q)
    }

    /// The palm camera's optical frame (z forward, x right, y down) in the platform frame, if the
    /// arm's tool carries a camera.
    pub fn camera_pose(&self, q: &Joints) -> Option<Isometry3<f64>> {
        let link = self.model.camera_link()?;
        Some(self.mount * self.model.link_pose_from(&self.model.joint_frames(q), link))
    }

    /// Every link's pose in the platform frame, in [`ArmModel::links`] order.
    pub fn link_poses(&self, q: &Joints) -> Vec<Isometry3<f64>> {
        let mut poses = self.model.link_poses(q);
        for p in &mut poses {
            *p = self.mount * *p;
        }
        poses
    }

    /// IK for a target given in the platform frame (see [`ArmModel::solve_ik`]).
    pub fn solve_ik(
        &self,
        target: &IkTarget,
        seed: &Joints,
        options: &IkOptions,
        accept: impl FnMut(&Joints) -> bool,
    ) -> Result<IkSolution, IkError> {
        let inv = self.mount.inverse();
        let local = match target {
            IkTarget::Pose(p) => IkTarget::Pose(inv * p),
            IkTarget::Position(p) => IkTarget::Position(inv * p),
        };
        self.model.solve_ik(&local, seed, options, accept)
    }
}

/// The loaded rig: its configuration and one placed model per arm.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// The parsed configuration.
    pub config: RigConfig,
    /// The arms, in configuration order.
    pub arms: Vec<RigArm>,
}

impl Rig {
    /// Reads and validates a rig file and the URDF it names.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, RigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|error| RigError::Io {
            path: path.to_owned(),
            error,
        })?;
        let config = parse_config(&text, path)?;
        let urdf_path = path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&config.robot.urdf);
        let urdf = std::fs::read_to_string(&urdf_path).map_err(|error| RigError::Io {
            path: urdf_path.clone(),
            error,
        })?;
        Self::assemble(config, &urdf, path, &urdf_path)
    }

    /// Builds a rig from rig TOML and URDF text; `rig_path` and `urdf_path` only name the
    /// sources in errors.
    pub fn from_strs(
        rig_toml: &str,
        urdf: &str,
        rig_path: &Path,
        urdf_path: &Path,
    ) -> Result<Self, RigError> {
        let config = parse_config(rig_toml, rig_path)?;
        Self::assemble(config, urdf, rig_path, urdf_path)
    }

    fn assemble(
        config: RigConfig,
        urdf: &str,
        rig_path: &Path,
        urdf_path: &Path,
    ) -> Result<Self, RigError> {
        let model_err = |error| RigError::Model {
            path: urdf_path.to_owned(),
            error,
        };
        let robot = urdf_rs::read_from_string(urdf)
            .map_err(|e| model_err(ModelError::Parse(e.to_string())))?;
        let invalid = |field: String, problem: String| RigError::Invalid {
            path: rig_path.to_owned(),
            field,
            problem,
        };
        let mut arms = Vec::with_capacity(config.arms.len());
        for (i, arm) in config.arms.iter().enumerate() {
            let model = ArmModel::from_urdf(&robot, &arm.tool).map_err(|e| match e {
                // A tool the URDF does not carry is the rig file's mistake.
                ModelError::NoTool { .. } => invalid(format!("arms[{i}].tool"), e.to_string()),
                other => model_err(other),
            })?;
            let home = checked_config(&model, &arm.home_deg)
                .map_err(|(j, p)| invalid(format!("arms[{i}].home_deg[{j}]"), p))?;
            let storage = arm
                .storage_deg
                .map(|deg| {
                    checked_config(&model, &deg)
                        .map_err(|(j, p)| invalid(format!("arms[{i}].storage_deg[{j}]"), p))
                })
                .transpose()?;
            arms.push(RigArm {
                name: arm.name.clone(),
                model,
                mount: arm.mount.isometry(),
                home,
                storage,
            });
        }
        // Allowed pairs apply to every arm that has both links (tool links differ between
        // arms), so a name must exist on at least one arm.
        for (k, pair) in config.collision.allowed.iter().enumerate() {
            for (side, name) in pair.iter().enumerate() {
                if arms.iter().all(|a| a.model.link_index(name).is_none()) {
                    return Err(invalid(
                        format!("collision.allowed[{k}][{side}]"),
                        format!("no arm has a link `{name}`"),
                    ));
                }
            }
        }
        Ok(Self { config, arms })
    }

    /// The arm called `name`.
    pub fn arm(&self, name: &str) -> Option<&RigArm> {
        self.arm_index(name).map(|i| &self.arms[i])
    }

    /// Index, in arm order, of the arm called `name`.
    pub fn arm_index(&self, name: &str) -> Option<usize> {
        self.arms.iter().position(|a| a.name == name)
    }

    /// Every arm's home configuration, in arm order.
    pub fn homes(&self) -> Vec<Joints> {
        self.arms.iter().map(|a| a.home).collect()
    }
}

/// Parses and validates the TOML itself (everything that does not need the URDF).
fn parse_config(text: &str, path: &Path) -> Result<RigConfig, RigError> {
    let config: RigConfig = toml::from_str(text).map_err(|e| RigError::Parse {
        path: path.to_owned(),
        message: toml_message(text, &e),
    })?;
    validate(&config).map_err(|(field, problem)| RigError::Invalid {
        path: path.to_owned(),
        field,
        problem,
    })?;
    Ok(config)
}

/// One line for a TOML error: `line L, column C: message (in `the offending line`)`.
fn toml_message(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim_end();
    let Some(span) = e.span() else {
        return message.to_owned();
    };
    let before = &text[..span.start.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    let source = text.lines().nth(line - 1).unwrap_or("").trim();
    if source.is_empty() {
        format!("line {line}, column {column}: {message}")
    } else {
        format!("line {line}, column {column}: {message} (in `{source}`)")
    }
}

type FieldProblem = (String, String);

fn validate(c: &RigConfig) -> Result<(), FieldProblem> {
    let bad = |field: &str, problem: &str| Err((field.to_owned(), problem.to_owned()));
    if c.arms.is_empty() {
        return bad("arms", "at least one arm is required");
    }
    for (i, arm) in c.arms.iter().enumerate() {
        if arm.name.trim().is_empty() {
            return bad(&format!("arms[{i}].name"), "must not be empty");
        }
        if c.arms[..i].iter().any(|a| a.name == arm.name) {
            return bad(
                &format!("arms[{i}].name"),
                &format!("`{}` is used twice", arm.name),
            );
        }
        finite(&format!("arms[{i}].mount.xyz"), &arm.mount.xyz)?;
        finite(&format!("arms[{i}].mount.rpy_deg"), &arm.mount.rpy_deg)?;
    }
    for (name, b) in [("platform", &c.platform), ("bin", &c.bin)] {
        finite(&format!("{name}.centre"), &b.centre)?;
        positive(&format!("{name}.size"), &b.size)?;
    }
    finite("ground.z", &[c.ground.z])?;
    finite("workspace.min", &c.workspace.min)?;
    finite("workspace.max", &c.workspace.max)?;
    if let Some(axis) = (0..3).find(|&i| c.workspace.min[i] >= c.workspace.max[i]) {
        return bad(
            "workspace",
            &format!("min must be below max on every axis; axis {axis} is not"),
        );
    }
    positive("wall.size", &c.wall.size)?;
    finite(
        "wall",
        &[c.wall.centre_x, c.wall.centre_z, c.wall.y_min, c.wall.y_max],
    )?;
    if c.wall.y_min > c.wall.y_max {
        return bad("wall.y_min", "must not exceed wall.y_max");
    }
    let cam = &c.camera;
    if cam.width == 0 || cam.height == 0 {
        return bad("camera.width", "image size must be non-zero");
    }
    positive("camera.fx", &[cam.fx])?;
    positive("camera.fy", &[cam.fy])?;
    if !(cam.cx >= 0.0 && cam.cx <= f64::from(cam.width)) {
        return bad("camera.cx", "principal point must lie inside the image");
    }
    if !(cam.cy >= 0.0 && cam.cy <= f64::from(cam.height)) {
        return bad("camera.cy", "principal point must lie inside the image");
    }
    positive("camera.depth_scale", &[cam.depth_scale])?;
    positive("camera.fps", &[cam.fps])?;
    positive("camera.min_depth", &[cam.min_depth])?;
    if cam.max_depth.partial_cmp(&cam.min_depth) != Some(std::cmp::Ordering::Greater) {
        return bad("camera.max_depth", "must exceed camera.min_depth");
    }
    let m = &c.motion;
    positive("motion.max_joint_velocity", &[m.max_joint_velocity])?;
    positive("motion.max_joint_acceleration", &[m.max_joint_acceleration])?;
    for (name, v) in [
        ("motion.velocity_scaling", m.velocity_scaling),
        ("motion.acceleration_scaling", m.acceleration_scaling),
    ] {
        if !(v > 0.0 && v <= 1.0) {
            return bad(name, &format!("must be in (0, 1], found {v}"));
        }
    }
    Ok(())
}

fn finite(field: &str, values: &[f64]) -> Result<(), FieldProblem> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err((field.to_owned(), format!("value {i} is not finite"))),
        None => Ok(()),
    }
}

fn positive(field: &str, values: &[f64]) -> Result<(), FieldProblem> {
    match values.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
        Some(i) => Err((
            field.to_owned(),
            format!("must be positive, value {i} is {}", values[i]),
        )),
        None => Ok(()),
    }
}

/// Converts a configuration in degrees and checks it against the joint limits.
fn checked_config(model: &ArmModel, deg: &[f64; DOF]) -> Result<Joints, (usize, String)> {
    let q = joints_from_degrees(*deg);
    for (i, joint) in model.joints().iter().enumerate() {
        if !(q[i] >= joint.lower && q[i] <= joint.upper) {
            return Err((
                i,
                format!(
                    "{} deg is outside the limits of `{}` ({:.2}..{:.2} deg)",
                    deg[i],
                    joint.name,
                    joint.lower.to_degrees(),
                    joint.upper.to_degrees()
                ),
            ));
        }
    }
    Ok(q)
}

/// Half extents of a box given by full `size`.
pub fn half_extents(size: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(size[0], size[1], size[2]) / 2.0
}
