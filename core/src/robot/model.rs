//! One arm as a kinematic chain, loaded from URDF with urdf-rs: forward kinematics of every link
//! and the geometric Jacobian at the tool centre point.
//!
//! Loading rules (anything else is rejected with an error that names the offending element):
//! - joints are `revolute`, `continuous` or `fixed`; the movable ones form one serial chain of
//!   [`DOF`] joints from the root link to the tool centre point;
//! - every link has at most one parent joint and all links hang from a single root (no loops);
//! - a *tool* is the subtree under a link named `<tool>_mount`; the selected tool's subtree is kept
//!   and every other tool's is dropped, so one URDF describes the arm with each tool it can carry;
//!   the tool must provide `<tool>_tcp` and may provide `<tool>_camera_optical_frame`;
//! - geometry is primitives only (box, cylinder, capsule, sphere).

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use thiserror::Error;

use super::geometry::{LinkShape, Shape};
use super::{DOF, Jacobian, Joints};

/// Why a URDF could not be turned into an [`ArmModel`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ModelError {
    /// The XML is malformed or does not follow the URDF schema.
    #[error("malformed URDF: {0}")]
    Parse(String),
    /// The document is valid URDF but describes something this model cannot represent.
    #[error("unsupported URDF: {0}")]
    Unsupported(String),
    /// The document is inconsistent (dangling names, loops, bad limits, ...).
    #[error("invalid URDF: {0}")]
    Invalid(String),
}

/// A revolute joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Pose of the joint frame in the previous joint's frame (the arm base frame for joint 1)
    /// at zero angle; fixed links in between are folded in.
    pub origin: Isometry3<f64>,
    /// Rotation axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit, rad (`-inf` for a continuous joint).
    pub lower: f64,
    /// Upper position limit, rad (`+inf` for a continuous joint).
    pub upper: f64,
    /// Velocity limit, rad/s.
    pub max_velocity: f64,
}

/// A rigid link of the model.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// URDF link name.
    pub name: String,
    /// Index of the last movable joint between the root and this link; `None` for links fixed to
    /// the base.
    pub joint: Option<usize>,
    /// Pose of the link frame in that joint's frame (or in the base frame).
    pub offset: Isometry3<f64>,
    /// Collision geometry in the link frame.
    pub collision: Vec<LinkShape>,
    /// Visual geometry in the link frame.
    pub visual: Vec<LinkShape>,
}

/// An arm with one tool: a serial chain of [`DOF`] revolute joints and the links riding on it.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmModel {
    tool: String,
    joints: Vec<Joint>,
    links: Vec<Link>,
    tcp_link: usize,
    camera_link: Option<usize>,
}

impl ArmModel {
    /// Parses URDF text and builds the model of the arm carrying `tool`.
    pub fn from_urdf_str(urdf: &str, tool: &str) -> Result<Self, ModelError> {
        let robot =
            urdf_rs::read_from_string(urdf).map_err(|e| ModelError::Parse(e.to_string()))?;
        Self::from_urdf(&robot, tool)
    }

    /// Builds the model of the arm carrying `tool` from a parsed URDF.
    pub fn from_urdf(robot: &urdf_rs::Robot, tool: &str) -> Result<Self, ModelError> {
        let tree = Tree::new(robot)?;
        let mount = format!("{tool}_mount");
        let mounts: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| n.ends_with("_mount"))
            .collect();
        if !mounts.contains(&mount.as_str()) {
            let tools: Vec<&str> = mounts
                .iter()
                .map(|m| m.trim_end_matches("_mount"))
                .collect();
            return Err(ModelError::Invalid(format!(
                "no tool `{tool}`: expected a link `{mount}`; tools in this URDF: [{}]",
                tools.join(", ")
            )));
        }

        let mut joints: Vec<Joint> = Vec::with_capacity(DOF);
        let mut links: Vec<Link> = Vec::new();
        let mut chain_tip: Option<String> = None;
        // Depth-first walk from the root carrying (movable joint, offset from its frame).
        let mut stack = vec![(tree.root, None::<usize>, Isometry3::identity())];
        while let Some((link_idx, joint, offset)) = stack.pop() {
            let ulink = &robot.links[link_idx];
            links.push(Link {
                name: ulink.name.clone(),
                joint,
                offset,
                collision: ulink
                    .collision
                    .iter()
                    .map(|c| link_shape(&ulink.name, &c.origin, &c.geometry))
                    .collect::<Result<_, _>>()?,
                visual: ulink
                    .visual
                    .iter()
                    .map(|v| link_shape(&ulink.name, &v.origin, &v.geometry))
                    .collect::<Result<_, _>>()?,
            });
            for &j in &tree.children[link_idx] {
                let uj = &robot.joints[j];
                let child = tree.link_index[uj.child.link.as_str()];
                let child_name = robot.links[child].name.as_str();
                if child_name.ends_with("_mount") && child_name != mount {
                    continue; // another tool: not on this arm
                }
                let origin = offset * pose(&uj.origin);
                match uj.joint_type {
                    urdf_rs::JointType::Fixed => stack.push((child, joint, origin)),
                    urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                        if joints.len() != joint.map_or(0, |i| i + 1) {
                            return Err(ModelError::Unsupported(format!(
                                "joint `{}` branches off the chain after `{}`: only one serial chain of movable joints is supported",
                                uj.name,
                                chain_tip.as_deref().unwrap_or("the root")
                            )));
                        }
                        joints.push(revolute(uj, origin)?);
                        chain_tip = Some(uj.name.clone());
                        stack.push((child, Some(joints.len() - 1), Isometry3::identity()));
                    }
                    ref other => {
                        return Err(ModelError::Unsupported(format!(
                            "joint `{}` has type {other:?}; only revolute, continuous and fixed joints are supported",
                            uj.name
                        )));
                    }
                }
            }
        }

        if joints.len() != DOF {
            return Err(ModelError::Unsupported(format!(
                "the chain has {} movable joints; the xArm7 model needs {DOF}",
                joints.len()
            )));
        }
        let find = |name: &str| links.iter().position(|l| l.name == name);
        let tcp_name = format!("{tool}_tcp");
        let tcp_link = find(&tcp_name).ok_or_else(|| {
            ModelError::Invalid(format!(
                "tool `{tool}` has no tool centre point link `{tcp_name}`"
            ))
        })?;
        if links[tcp_link].joint != Some(DOF - 1) {
            return Err(ModelError::Invalid(format!(
                "`{tcp_name}` must ride on the last joint `{}`",
                joints[DOF - 1].name
            )));
        }
        let camera_link = find(&format!("{tool}_camera_optical_frame"));
        Ok(Self {
            tool: tool.to_owned(),
            joints,
            links,
            tcp_link,
            camera_link,
        })
    }

    /// The tool this model carries.
    pub fn tool(&self) -> &str {
        &self.tool
    }

    /// The chain's joints, joint 1 first.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Every link kept for this tool, in depth-first order from the root.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Index of the tool centre point link.
    pub fn tcp_link(&self) -> usize {
        self.tcp_link
    }

    /// Index of the palm camera's optical frame (z forward, x right, y down), if the tool has one.
    pub fn camera_link(&self) -> Option<usize> {
        self.camera_link
    }

    /// Lower joint limits.
    pub fn lower_limits(&self) -> Joints {
        Joints::from_fn(|i, _| self.joints[i].lower)
    }

    /// Upper joint limits.
    pub fn upper_limits(&self) -> Joints {
        Joints::from_fn(|i, _| self.joints[i].upper)
    }

    /// Whether every joint is within its limits (inclusive).
    pub fn within_limits(&self, q: &Joints) -> bool {
        self.joints
            .iter()
            .zip(q.iter())
            .all(|(j, &v)| v >= j.lower && v <= j.upper)
    }

    /// `q` with every joint clamped into its limits.
    pub fn clamp(&self, q: &Joints) -> Joints {
        Joints::from_fn(|i, _| q[i].clamp(self.joints[i].lower, self.joints[i].upper))
    }

    /// Frames of joints 1..7 in the base frame (each after its own rotation).
    #[inline]
    pub fn joint_frames(&self, q: &Joints) -> [Isometry3<f64>; DOF] {
        let mut frames = [Isometry3::identity(); DOF];
        let mut current = Isometry3::identity();
        for (i, joint) in self.joints.iter().enumerate() {
            let rotation = UnitQuaternion::from_axis_angle(&joint.axis, q[i]);
            current = current * joint.origin * rotation;
            frames[i] = current;
        }
        frames
    }

    /// Pose in the base frame of a link, given the joint frames of [`ArmModel::joint_frames`].
    #[inline]
    pub fn link_pose_from(&self, frames: &[Isometry3<f64>; DOF], link: usize) -> Isometry3<f64> {
        let l = &self.links[link];
        match l.joint {
            Some(j) => frames[j] * l.offset,
            None => l.offset,
        }
    }

    /// Poses in the base frame of every link, written into `out` (one entry per link).
    pub fn link_poses_into(&self, q: &Joints, out: &mut [Isometry3<f64>]) {
        let frames = self.joint_frames(q);
        for (i, pose) in out.iter_mut().enumerate().take(self.links.len()) {
            *pose = self.link_pose_from(&frames, i);
        }
    }

    /// Poses in the base frame of every link, in [`ArmModel::links`] order.
    pub fn link_poses(&self, q: &Joints) -> Vec<Isometry3<f64>> {
        let mut out = vec![Isometry3::identity(); self.links.len()];
        self.link_poses_into(q, &mut out);
        out
    }

    /// Pose of the tool centre point in the base frame.
    #[inline]
    pub fn tcp_pose(&self, q: &Joints) -> Isometry3<f64> {
        let frames = self.joint_frames(q);
        self.link_pose_from(&frames, self.tcp_link)
    }

    /// Geometric Jacobian of the tool centre point in the base frame: rows 0..3 map joint rates to
    /// linear velocity (m/s), rows 3..6 to angular velocity (rad/s).
    pub fn jacobian(&self, q: &Joints) -> Jacobian {
        let frames = self.joint_frames(q);
        let tip = self
            .link_pose_from(&frames, self.tcp_link)
            .translation
            .vector;
        self.jacobian_from(&frames, &Point3::from(tip))
    }

    /// Geometric Jacobian of the point `tip` (base frame) rigidly attached to the last link.
    #[inline]
    pub fn jacobian_from(&self, frames: &[Isometry3<f64>; DOF], tip: &Point3<f64>) -> Jacobian {
        let mut jac = Jacobian::zeros();
        for (i, (frame, joint)) in frames.iter().zip(&self.joints).enumerate() {
            let axis = frame.rotation * joint.axis.into_inner();
            let lever = tip.coords - frame.translation.vector;
            let linear = axis.cross(&lever);
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&axis);
        }
        jac
    }
}

/// Parent/child structure of the URDF, validated for names, parents and loops.
struct Tree<'a> {
    link_index: HashMap<&'a str, usize>,
    /// Joint indices leaving each link.
    children: Vec<Vec<usize>>,
    root: usize,
}

impl<'a> Tree<'a> {
    fn new(robot: &'a urdf_rs::Robot) -> Result<Self, ModelError> {
        if robot.links.is_empty() {
            return Err(ModelError::Invalid("the robot has no links".into()));
        }
        let mut link_index = HashMap::new();
        for (i, link) in robot.links.iter().enumerate() {
            if link_index.insert(link.name.as_str(), i).is_some() {
                return Err(ModelError::Invalid(format!(
                    "link `{}` is defined twice",
                    link.name
                )));
            }
        }
        let mut joint_names = std::collections::HashSet::new();
        if let Some(twice) = robot
            .joints
            .iter()
            .find(|j| !joint_names.insert(j.name.as_str()))
        {
            return Err(ModelError::Invalid(format!(
                "joint `{}` is defined twice",
                twice.name
            )));
        }
        let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut children = vec![Vec::new(); robot.links.len()];
        for (j, joint) in robot.joints.iter().enumerate() {
            let lookup = |name: &str, role: &str| {
                link_index.get(name).copied().ok_or_else(|| {
                    ModelError::Invalid(format!(
                        "joint `{}` names {role} link `{name}`, which does not exist",
                        joint.name
                    ))
                })
            };
            let parent = lookup(&joint.parent.link, "parent")?;
            let child = lookup(&joint.child.link, "child")?;
            if let Some(other) = parent_joint[child] {
                return Err(ModelError::Invalid(format!(
                    "link `{}` is the child of both `{}` and `{}`: loops are not supported",
                    joint.child.link, robot.joints[other].name, joint.name
                )));
            }
            parent_joint[child] = Some(j);
            children[parent].push(j);
        }
        let roots: Vec<usize> = (0..robot.links.len())
            .filter(|&i| parent_joint[i].is_none())
            .collect();
        let root = match roots.as_slice() {
            [root] => *root,
            [] => {
                return Err(ModelError::Invalid(
                    "every link has a parent: the joints form a loop".into(),
                ));
            }
            many => {
                let names: Vec<&str> = many.iter().map(|&i| robot.links[i].name.as_str()).collect();
                return Err(ModelError::Invalid(format!(
                    "the links form several trees (roots: {}); exactly one root is required",
                    names.join(", ")
                )));
            }
        };
        // With one root and one parent per link, a link unreachable from the root sits on a loop.
        let mut seen = vec![false; robot.links.len()];
        let mut stack = vec![root];
        while let Some(l) = stack.pop() {
            seen[l] = true;
            for &j in &children[l] {
                stack.push(link_index[robot.joints[j].child.link.as_str()]);
            }
        }
        if let Some(lost) = seen.iter().position(|s| !s) {
            return Err(ModelError::Invalid(format!(
                "link `{}` is on a loop of joints and not connected to the root `{}`",
                robot.links[lost].name, robot.links[root].name
            )));
        }
        Ok(Self {
            link_index,
            children,
            root,
        })
    }
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

fn revolute(joint: &urdf_rs::Joint, origin: Isometry3<f64>) -> Result<Joint, ModelError> {
    let axis = Vector3::new(joint.axis.xyz[0], joint.axis.xyz[1], joint.axis.xyz[2]);
    let axis = Unit::try_new(axis, 1e-9).ok_or_else(|| {
        ModelError::Invalid(format!("joint `{}` has a zero rotation axis", joint.name))
    })?;
    let limit = &joint.limit;
    let (lower, upper) = if joint.joint_type == urdf_rs::JointType::Continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        if !(limit.lower.is_finite() && limit.upper.is_finite() && limit.lower < limit.upper) {
            return Err(ModelError::Invalid(format!(
                "revolute joint `{}` needs finite limits with lower < upper, found lower {} upper {}",
                joint.name, limit.lower, limit.upper
            )));
        }
        (limit.lower, limit.upper)
    };
    if !(limit.velocity.is_finite() && limit.velocity > 0.0) {
        return Err(ModelError::Invalid(format!(
            "joint `{}` needs a positive velocity limit, found {}",
            joint.name, limit.velocity
        )));
    }
    Ok(Joint {
        name: joint.name.clone(),
        origin,
        axis,
        lower,
        upper,
        max_velocity: limit.velocity,
    })
}

fn link_shape(
    link: &str,
    origin: &urdf_rs::Pose,
    geometry: &urdf_rs::Geometry,
) -> Result<LinkShape, ModelError> {
    let shape = match *geometry {
        urdf_rs::Geometry::Box { ref size } => Shape::Cuboid {
            half_extents: Vector3::new(size[0], size[1], size[2]) / 2.0,
        },
        urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder {
            radius,
            half_length: length / 2.0,
        },
        urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule {
            radius,
            half_length: length / 2.0,
        },
        urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius },
        urdf_rs::Geometry::Mesh { ref filename, .. } => {
            return Err(ModelError::Unsupported(format!(
                "link `{link}` uses mesh `{filename}`; only box, cylinder, capsule and sphere are supported"
            )));
        }
    };
    if !shape.is_valid() {
        return Err(ModelError::Invalid(format!(
            "link `{link}` has a shape with non-positive or non-finite size: {shape:?}"
        )));
    }
    Ok(LinkShape {
        shape,
        origin: pose(origin),
    })
}
