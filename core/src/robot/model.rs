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

/// Why a URDF could not be turned into an [`ArmModel`]. Names are the URDF's own (links,
/// joints, tools).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ModelError {
    /// The XML is malformed or does not follow the URDF schema (the parser's words).
    #[error("malformed URDF: {0}")]
    Parse(String),
    /// No `<tool>_mount` link: the tool asked for is not in this URDF.
    #[error("no tool `{tool}`: expected a link `{tool}_mount`; tools in this URDF: [{}]", tools.join(", "))]
    NoTool {
        /// The tool asked for.
        tool: String,
        /// The tools the URDF has mounts for.
        tools: Vec<String>,
    },
    /// A second chain of movable joints branches off the first.
    #[error(
        "unsupported URDF: joint `{joint}` branches off the chain after `{after}`: only one serial chain of movable joints is supported"
    )]
    Branch {
        /// The joint that branches.
        joint: String,
        /// The chain's last movable joint before it (`the root` when none).
        after: String,
    },
    /// A joint of a type the model does not represent (prismatic, floating, planar...).
    #[error(
        "unsupported URDF: joint `{joint}` has type {kind}; only revolute, continuous and fixed joints are supported"
    )]
    JointType {
        /// The joint.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// The chain does not have the xArm7's seven movable joints.
    #[error("unsupported URDF: the chain has {0} movable joints; the xArm7 model needs {DOF}")]
    JointCount(usize),
    /// A link uses a mesh, which the collision model does not take.
    #[error(
        "unsupported URDF: link `{link}` uses mesh `{mesh}`; only box, cylinder, capsule and sphere are supported"
    )]
    Mesh {
        /// The link.
        link: String,
        /// The mesh file named.
        mesh: String,
    },
    /// The tool has no `<tool>_tcp` link.
    #[error("invalid URDF: tool `{tool}` has no tool centre point link `{link}`")]
    NoTcp {
        /// The tool.
        tool: String,
        /// The link looked for.
        link: String,
    },
    /// The tool centre point does not ride on the chain's last joint.
    #[error("invalid URDF: `{link}` must ride on the last joint `{last_joint}`")]
    TcpOffTheLastJoint {
        /// The tool centre point link.
        link: String,
        /// The chain's last joint.
        last_joint: String,
    },
    /// The robot has no link at all.
    #[error("invalid URDF: the robot has no links")]
    NoLinks,
    /// Two links share a name.
    #[error("invalid URDF: link `{0}` is defined twice")]
    DuplicateLink(String),
    /// Two joints share a name.
    #[error("invalid URDF: joint `{0}` is defined twice")]
    DuplicateJoint(String),
    /// A joint names a link that does not exist.
    #[error("invalid URDF: joint `{joint}` names {role} link `{link}`, which does not exist")]
    MissingLink {
        /// The joint.
        joint: String,
        /// `parent` or `child`.
        role: &'static str,
        /// The link it names.
        link: String,
    },
    /// A link is the child of two joints.
    #[error(
        "invalid URDF: link `{link}` is the child of both `{first}` and `{second}`: loops are not supported"
    )]
    TwoParents {
        /// The link.
        link: String,
        /// The first joint that claims it.
        first: String,
        /// The second.
        second: String,
    },
    /// Every link has a parent, so the joints close a loop.
    #[error("invalid URDF: every link has a parent: the joints form a loop")]
    NoRoot,
    /// The links form several trees.
    #[error("invalid URDF: the links form several trees (roots: {}); exactly one root is required", .0.join(", "))]
    SeveralRoots(Vec<String>),
    /// A link sits on a loop of joints, away from the root.
    #[error(
        "invalid URDF: link `{link}` is on a loop of joints and not connected to the root `{root}`"
    )]
    OffTheTree {
        /// The link.
        link: String,
        /// The tree's root link.
        root: String,
    },
    /// A joint's rotation axis is zero.
    #[error("invalid URDF: joint `{0}` has a zero rotation axis")]
    ZeroAxis(String),
    /// A revolute joint's limits are not finite with lower < upper.
    #[error(
        "invalid URDF: revolute joint `{joint}` needs finite limits with lower < upper, found lower {lower} upper {upper}"
    )]
    Limits {
        /// The joint.
        joint: String,
        /// Its lower limit, rad.
        lower: f64,
        /// Its upper limit, rad.
        upper: f64,
    },
    /// A joint's velocity limit is not positive and finite.
    #[error("invalid URDF: joint `{joint}` needs a positive velocity limit, found {velocity}")]
    Velocity {
        /// The joint.
        joint: String,
        /// Its velocity limit, rad/s.
        velocity: f64,
    },
    /// A collision or visual shape has a non-positive or non-finite size.
    #[error(
        "invalid URDF: link `{link}` has a shape with non-positive or non-finite size: {shape}"
    )]
    Shape {
        /// The link.
        link: String,
        /// The shape as written (debug form).
        shape: String,
    },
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
            return Err(ModelError::NoTool {
                tool: tool.to_owned(),
                tools: tools.into_iter().map(str::to_owned).collect(),
            });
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
                            return Err(ModelError::Branch {
                                joint: uj.name.clone(),
                                after: chain_tip.unwrap_or_else(|| "the root".into()),
                            });
                        }
                        joints.push(revolute(uj, origin)?);
                        chain_tip = Some(uj.name.clone());
                        stack.push((child, Some(joints.len() - 1), Isometry3::identity()));
                    }
                    ref other => {
                        return Err(ModelError::JointType {
                            joint: uj.name.clone(),
                            kind: format!("{other:?}"),
                        });
                    }
                }
            }
        }

        if joints.len() != DOF {
            return Err(ModelError::JointCount(joints.len()));
        }
        let find = |name: &str| links.iter().position(|l| l.name == name);
        let tcp_name = format!("{tool}_tcp");
        let tcp_link = find(&tcp_name).ok_or_else(|| ModelError::NoTcp {
            tool: tool.to_owned(),
            link: tcp_name.clone(),
        })?;
        if links[tcp_link].joint != Some(DOF - 1) {
            return Err(ModelError::TcpOffTheLastJoint {
                link: tcp_name,
                last_joint: joints[DOF - 1].name.clone(),
            });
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
            return Err(ModelError::NoLinks);
        }
        let mut link_index = HashMap::new();
        for (i, link) in robot.links.iter().enumerate() {
            if link_index.insert(link.name.as_str(), i).is_some() {
                return Err(ModelError::DuplicateLink(link.name.clone()));
            }
        }
        let mut joint_names = std::collections::HashSet::new();
        if let Some(twice) = robot
            .joints
            .iter()
            .find(|j| !joint_names.insert(j.name.as_str()))
        {
            return Err(ModelError::DuplicateJoint(twice.name.clone()));
        }
        let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut children = vec![Vec::new(); robot.links.len()];
        for (j, joint) in robot.joints.iter().enumerate() {
            let lookup = |name: &str, role: &'static str| {
                link_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| ModelError::MissingLink {
                        joint: joint.name.clone(),
                        role,
                        link: name.to_owned(),
                    })
            };
            let parent = lookup(&joint.parent.link, "parent")?;
            let child = lookup(&joint.child.link, "child")?;
            if let Some(other) = parent_joint[child] {
                return Err(ModelError::TwoParents {
                    link: joint.child.link.clone(),
                    first: robot.joints[other].name.clone(),
                    second: joint.name.clone(),
                });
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
                return Err(ModelError::NoRoot);
            }
            many => {
                let names = many.iter().map(|&i| robot.links[i].name.clone());
                return Err(ModelError::SeveralRoots(names.collect()));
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
            return Err(ModelError::OffTheTree {
                link: robot.links[lost].name.clone(),
                root: robot.links[root].name.clone(),
            });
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
    let axis = Unit::try_new(axis, 1e-9).ok_or_else(|| ModelError::ZeroAxis(joint.name.clone()))?;
    let limit = &joint.limit;
    let (lower, upper) = if joint.joint_type == urdf_rs::JointType::Continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        if !(limit.lower.is_finite() && limit.upper.is_finite() && limit.lower < limit.upper) {
            return Err(ModelError::Limits {
                joint: joint.name.clone(),
                lower: limit.lower,
                upper: limit.upper,
            });
        }
        (limit.lower, limit.upper)
    };
    if !(limit.velocity.is_finite() && limit.velocity > 0.0) {
        return Err(ModelError::Velocity {
            joint: joint.name.clone(),
            velocity: limit.velocity,
        });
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
            return Err(ModelError::Mesh {
                link: link.to_owned(),
                mesh: filename.clone(),
            });
        }
    };
    if !shape.is_valid() {
        return Err(ModelError::Shape {
            link: link.to_owned(),
            shape: format!("{shape:?}"),
        });
    }
    Ok(LinkShape {
        shape,
        origin: pose(origin),
    })
}
