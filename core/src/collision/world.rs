//! The world's contents and the static queries: intersection, contacts and minimum distance.

use std::cell::Cell;
use std::collections::HashSet;
use std::ops::{ControlFlow, Range};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::query::{self, PointQuery};
use parry3d_f64::shape::{Capsule, SharedShape};

use crate::robot::rig::half_extents;
use crate::robot::{ArmModel, DOF, Joints, Rig, Shape};

/// Something a collision or clearance result refers to.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Part {
    /// A link of an arm.
    Link {
        /// Arm name.
        arm: String,
        /// URDF link name.
        link: String,
    },
    /// A named obstacle.
    Obstacle(String),
    /// A joint whose value is not a finite number. Queries never call such a configuration
    /// free: they report this part in contact with itself, at zero clearance.
    InvalidJoint {
        /// Arm name.
        arm: String,
        /// URDF joint name.
        joint: String,
    },
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Part::Link { arm, link } => write!(f, "{arm}/{link}"),
            Part::Obstacle(name) => write!(f, "{name}"),
            Part::InvalidJoint { arm, joint } => write!(f, "{arm}/{joint} (not a finite angle)"),
        }
    }
}

/// Two parts in contact.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Contact {
    /// First part.
    pub a: Part,
    /// Second part.
    pub b: Part,
}

/// The closest pair of parts and their distance.
#[derive(Debug, Clone, PartialEq)]
pub struct Clearance {
    /// Separation, m (0 when in contact).
    pub distance: f64,
    /// First part.
    pub a: Part,
    /// Second part.
    pub b: Part,
}

impl std::fmt::Display for Contact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} and {}", self.a, self.b)
    }
}

/// Handle of an obstacle added at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ObstacleId(u64);

/// One collision shape of an arm, in the frame of the joint its body rides on.
pub(super) struct ArmShape {
    pub shape: SharedShape,
    pub local: Isometry3<f64>,
    pub radius: f64,
    pub link: usize,
}

/// Links rigidly attached to one joint (or to the base).
pub(super) struct Body {
    pub joint: Option<usize>,
    pub shapes: Range<usize>,
    pub centre: Point3<f64>,
    pub radius: f64,
    /// Upper bound on the distance from joint `i`'s axis to any point of the body, for every
    /// configuration: a joint move of `dq` displaces the body by at most `sum reach[i] |dq[i]|`.
    pub reach: [f64; DOF],
}

pub(super) struct ArmEntry {
    pub name: String,
    pub model: ArmModel,
    pub mount: Isometry3<f64>,
    pub shapes: Vec<ArmShape>,
    pub bodies: Vec<Body>,
    pub self_pairs: Vec<(usize, usize)>,
    pub allowed: HashSet<(usize, usize)>,
}

pub(super) struct Obstacle {
    pub id: ObstacleId,
    pub name: String,
    pub shape: SharedShape,
    pub pose: Isometry3<f64>,
    pub aabb: Aabb,
}

/// One side of a checked pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Side {
    Body { arm: usize, body: usize },
    Obstacle(usize),
}

/// World poses of every arm shape for one configuration of all arms.
pub(super) struct Posed {
    /// Per arm: world pose of each shape.
    pub shapes: Vec<Vec<Isometry3<f64>>>,
    /// Per arm: world centre of each body's bounding sphere.
    pub bodies: Vec<Vec<Point3<f64>>>,
}

/// Arms and obstacles of the rig, ready for queries. Arms are indexed in rig order; every query
/// takes one configuration per arm.
pub struct CollisionWorld {
    pub(super) arms: Vec<ArmEntry>,
    pub(super) obstacles: Vec<Obstacle>,
    wall: Option<ObstacleId>,
    wall_config: crate::robot::rig::WallConfig,
    next_id: u64,
    /// The rig's own obstacles that carry the robot (platform, bin): what a camera sees of them
    /// is the robot, not the plant.
    rig_parts: Vec<ObstacleId>,
}

impl CollisionWorld {
    /// Builds the world of a rig: its arms, platform, ground and bin.
    pub fn new(rig: &Rig) -> Self {
        let allowed_names = &rig.config.collision.allowed;
        let arms = rig
            .arms
            .iter()
            .map(|arm| ArmEntry::new(&arm.name, &arm.model, arm.mount, allowed_names))
            .collect();
        let mut world = Self {
            arms,
            obstacles: Vec::new(),
            wall: None,
            wall_config: rig.config.wall,
            next_id: 0,
            rig_parts: Vec::new(),
        };
        let c = &rig.config;
        for (name, b) in [("platform", &c.platform), ("bin", &c.bin)] {
            let h = half_extents(&b.size);
            let id = world.add_obstacle(
                name,
                SharedShape::cuboid(h.x, h.y, h.z),
                Isometry3::translation(b.centre[0], b.centre[1], b.centre[2]),
            );
            world.rig_parts.push(id);
        }
        world.add_obstacle(
            "ground",
            SharedShape::halfspace(Vector3::z_axis()),
            Isometry3::translation(0.0, 0.0, c.ground.z),
        );
        world
    }

    /// Adds an obstacle with `shape` placed at `pose` (platform frame).
    pub fn add_obstacle(
        &mut self,
        name: impl Into<String>,
        shape: SharedShape,
        pose: Isometry3<f64>,
    ) -> ObstacleId {
        let id = ObstacleId(self.next_id);
        self.next_id += 1;
        let aabb = world_aabb(&shape, &pose);
        self.obstacles.push(Obstacle {
            id,
            name: name.into(),
            shape,
            pose,
            aabb,
        });
        id
    }

    /// Removes an obstacle; returns whether it was there.
    pub fn remove_obstacle(&mut self, id: ObstacleId) -> bool {
        let before = self.obstacles.len();
        self.obstacles.retain(|o| o.id != id);
        self.obstacles.len() != before
    }

    /// Names of the obstacles currently in the world.
    pub fn obstacle_names(&self) -> impl Iterator<Item = &str> {
        self.obstacles.iter().map(|o| o.name.as_str())
    }

    /// The dividing wall's centre, while it is raised.
    pub fn wall(&self) -> Option<Point3<f64>> {
        let id = self.wall?;
        self.obstacles
            .iter()
            .find(|o| o.id == id)
            .map(|o| Point3::from(o.pose.translation.vector))
    }

    /// Raises the dividing wall at the target's `y` (clamped into the rig's band), or lowers it
    /// with `None`. Returns the wall's centre when raised.
    pub fn set_wall(&mut self, target_y: Option<f64>) -> Option<Point3<f64>> {
        if let Some(id) = self.wall.take() {
            self.remove_obstacle(id);
        }
        let y = target_y?;
        let centre = self.wall_config.centre(y);
        let h = half_extents(&self.wall_config.size);
        self.wall = Some(self.add_obstacle(
            "wall",
            SharedShape::cuboid(h.x, h.y, h.z),
            Isometry3::translation(centre.x, centre.y, centre.z),
        ));
        Some(centre)
    }

    /// Whether the configuration (one entry per arm) is free of collisions.
    pub fn is_free(&self, q: &[Joints]) -> bool {
        if self.invalid_joint(q).is_some() {
            return false;
        }
        let posed = self.pose(q);
        self.visit(
            &posed,
            |_, _, lb| lb <= 0.0,
            |a, sa, b, sb, lb| {
                if lb <= 0.0 && self.intersect(a, sa, b, sb, &posed) {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            },
        )
        .is_continue()
    }

    /// Every pair of parts in contact in the configuration, each listed once.
    pub fn contacts(&self, q: &[Joints]) -> Vec<Contact> {
        if let Some(part) = self.invalid_joint(q) {
            return vec![Contact {
                a: part.clone(),
                b: part,
            }];
        }
        let posed = self.pose(q);
        let mut found: Vec<Contact> = Vec::new();
        let _ = self.visit(
            &posed,
            |_, _, lb| lb <= 0.0,
            |a, sa, b, sb, lb| {
                if lb <= 0.0 && self.intersect(a, sa, b, sb, &posed) {
                    let c = Contact {
                        a: self.part(a, sa),
                        b: self.part(b, sb),
                    };
                    if !found.contains(&c) {
                        found.push(c);
                    }
                }
                ControlFlow::<()>::Continue(())
            },
        );
        found
    }

    /// Whether `point` (platform frame) lies within `within` metres of the robot in
    /// configuration `q`: any shape of either arm and its tool, the platform or the bin. The
    /// perceived plant's self-filter: what a camera sees there is the robot itself. A
    /// configuration with a joint that is not finite counts as everywhere (nothing is added).
    pub fn near_robot(&self, q: &[Joints], point: &Point3<f64>, within: f64) -> bool {
        if self.invalid_joint(q).is_some() {
            return true;
        }
        let posed = self.pose(q);
        let on_arm = self.arms.iter().enumerate().any(|(a, arm)| {
            arm.bodies.iter().enumerate().any(|(b, body)| {
                if (posed.bodies[a][b] - point).norm() > body.radius + within {
                    return false;
                }
                body.shapes.clone().any(|i| {
                    arm.shapes[i]
                        .shape
                        .distance_to_point(&posed.shapes[a][i], point, true)
                        <= within
                })
            })
        });
        on_arm
            || self
                .obstacles
                .iter()
                .filter(|o| self.rig_parts.contains(&o.id))
                .any(|o| o.shape.distance_to_point(&o.pose, point, true) <= within)
    }

    /// The closest pair of parts over every checked pair, or `None` when nothing is checked.
    pub fn min_distance(&self, q: &[Joints]) -> Option<Clearance> {
        if let Some(part) = self.invalid_joint(q) {
            return Some(Clearance {
                distance: 0.0,
                a: part.clone(),
                b: part,
            });
        }
        let posed = self.pose(q);
        let best_d = Cell::new(f64::INFINITY);
        let mut best = None;
        let _ = self.visit(
            &posed,
            |_, _, lb| lb < best_d.get(),
            |a, sa, b, sb, lb| {
                if lb < best_d.get() {
                    let d = self.distance(a, sa, b, sb, &posed);
                    if d < best_d.get() {
                        best_d.set(d);
                        best = Some((a, sa, b, sb));
                    }
                }
                ControlFlow::<()>::Continue(())
            },
        );
        best.map(|(a, sa, b, sb)| Clearance {
            distance: best_d.get(),
            a: self.part(a, sa),
            b: self.part(b, sb),
        })
    }

    /// The first joint, over all arms, whose value is not finite.
    pub(super) fn invalid_joint(&self, q: &[Joints]) -> Option<Part> {
        self.arms.iter().zip(q).find_map(|(arm, q)| {
            let j = q.iter().position(|v| !v.is_finite())?;
            Some(Part::InvalidJoint {
                arm: arm.name.clone(),
                joint: arm.model.joints()[j].name.clone(),
            })
        })
    }

    /// World poses of every arm shape.
    pub(super) fn pose(&self, q: &[Joints]) -> Posed {
        assert_eq!(
            q.len(),
            self.arms.len(),
            "one configuration per arm is required"
        );
        let mut shapes = Vec::with_capacity(self.arms.len());
        let mut bodies = Vec::with_capacity(self.arms.len());
        for (arm, q) in self.arms.iter().zip(q) {
            let frames = arm.model.joint_frames(q);
            let mut arm_shapes = Vec::with_capacity(arm.shapes.len());
            let mut arm_bodies = Vec::with_capacity(arm.bodies.len());
            for body in &arm.bodies {
                let base = match body.joint {
                    Some(j) => arm.mount * frames[j],
                    None => arm.mount,
                };
                arm_bodies.push(base * body.centre);
                arm_shapes.extend(
                    arm.shapes[body.shapes.clone()]
                        .iter()
                        .map(|s| base * s.local),
                );
            }
            shapes.push(arm_shapes);
            bodies.push(arm_bodies);
        }
        Posed { shapes, bodies }
    }

    /// Walks every checked pair. `descend(a, b, lower_bound)` decides from the two sides' bounding
    /// volumes whether to look at their shapes; `visit(a, shape_a, b, shape_b, lower_bound)` sees
    /// each shape pair with a lower bound on its distance and may stop the walk.
    pub(super) fn visit<B>(
        &self,
        posed: &Posed,
        mut descend: impl FnMut(Side, Side, f64) -> bool,
        mut visit: impl FnMut(Side, usize, Side, usize, f64) -> ControlFlow<B>,
    ) -> ControlFlow<B> {
        for (ai, arm) in self.arms.iter().enumerate() {
            for &(b1, b2) in &arm.self_pairs {
                let (s1, s2) = (
                    Side::Body { arm: ai, body: b1 },
                    Side::Body { arm: ai, body: b2 },
                );
                if !descend(s1, s2, self.side_bound(s1, s2, posed)) {
                    continue;
                }
                for x in arm.bodies[b1].shapes.clone() {
                    for y in arm.bodies[b2].shapes.clone() {
                        let (lx, ly) = (arm.shapes[x].link, arm.shapes[y].link);
                        if arm.allowed.contains(&(lx.min(ly), lx.max(ly))) {
                            continue;
                        }
                        visit(s1, x, s2, y, self.shape_bound(s1, x, s2, y, posed))?;
                    }
                }
            }
            for (aj, other) in self.arms.iter().enumerate().skip(ai + 1) {
                for b1 in 0..arm.bodies.len() {
                    for b2 in 0..other.bodies.len() {
                        let (s1, s2) = (
                            Side::Body { arm: ai, body: b1 },
                            Side::Body { arm: aj, body: b2 },
                        );
                        self.visit_shapes(s1, s2, posed, &mut descend, &mut visit)?;
                    }
                }
            }
            for (b, body) in arm.bodies.iter().enumerate() {
                if body.joint.is_none() {
                    continue; // the base is bolted to the platform and cannot move into anything
                }
                for o in 0..self.obstacles.len() {
                    let s1 = Side::Body { arm: ai, body: b };
                    self.visit_shapes(s1, Side::Obstacle(o), posed, &mut descend, &mut visit)?;
                }
            }
        }
        ControlFlow::Continue(())
    }

    fn visit_shapes<B>(
        &self,
        s1: Side,
        s2: Side,
        posed: &Posed,
        descend: &mut impl FnMut(Side, Side, f64) -> bool,
        visit: &mut impl FnMut(Side, usize, Side, usize, f64) -> ControlFlow<B>,
    ) -> ControlFlow<B> {
        if !descend(s1, s2, self.side_bound(s1, s2, posed)) {
            return ControlFlow::Continue(());
        }
        for x in self.side_shapes(s1) {
            for y in self.side_shapes(s2) {
                visit(s1, x, s2, y, self.shape_bound(s1, x, s2, y, posed))?;
            }
        }
        ControlFlow::Continue(())
    }

    fn side_shapes(&self, side: Side) -> Range<usize> {
        match side {
            Side::Body { arm, body } => self.arms[arm].bodies[body].shapes.clone(),
            Side::Obstacle(_) => 0..1,
        }
    }

    /// Lower bound on the distance between two sides from their bounding volumes.
    fn side_bound(&self, a: Side, b: Side, posed: &Posed) -> f64 {
        let sphere = |s: Side| match s {
            Side::Body { arm, body } => {
                Some((posed.bodies[arm][body], self.arms[arm].bodies[body].radius))
            }
            Side::Obstacle(_) => None,
        };
        self.bound(a, sphere(a), b, sphere(b))
    }

    /// Lower bound on the distance between two shapes from their bounding volumes.
    fn shape_bound(&self, a: Side, sa: usize, b: Side, sb: usize, posed: &Posed) -> f64 {
        let sphere = |s: Side, i: usize| match s {
            Side::Body { arm, .. } => Some((
                Point3::from(posed.shapes[arm][i].translation.vector),
                self.arms[arm].shapes[i].radius,
            )),
            Side::Obstacle(_) => None,
        };
        self.bound(a, sphere(a, sa), b, sphere(b, sb))
    }

    /// Distance bound between two bounding volumes: an arm part's sphere (centre, radius) or, for
    /// an obstacle (no sphere), its box.
    fn bound(
        &self,
        a: Side,
        sphere_a: Option<(Point3<f64>, f64)>,
        b: Side,
        sphere_b: Option<(Point3<f64>, f64)>,
    ) -> f64 {
        match (sphere_a, sphere_b, a, b) {
            (Some((c1, r1)), Some((c2, r2)), _, _) => (c1 - c2).norm() - r1 - r2,
            (Some((c, r)), None, _, Side::Obstacle(o))
            | (None, Some((c, r)), Side::Obstacle(o), _) => {
                self.obstacles[o].aabb.distance_to_local_point(&c, true) - r
            }
            _ => f64::NEG_INFINITY,
        }
    }

    fn shape_of<'a>(
        &'a self,
        side: Side,
        i: usize,
        posed: &'a Posed,
    ) -> (&'a SharedShape, &'a Isometry3<f64>) {
        match side {
            Side::Body { arm, .. } => (&self.arms[arm].shapes[i].shape, &posed.shapes[arm][i]),
            Side::Obstacle(o) => (&self.obstacles[o].shape, &self.obstacles[o].pose),
        }
    }

    pub(super) fn intersect(&self, a: Side, sa: usize, b: Side, sb: usize, posed: &Posed) -> bool {
        self.distance(a, sa, b, sb, posed) <= 0.0
    }

    /// Exact distance between two shapes (0 when they overlap).
    pub(super) fn distance(&self, a: Side, sa: usize, b: Side, sb: usize, posed: &Posed) -> f64 {
        let (g1, p1) = self.shape_of(a, sa, posed);
        let (g2, p2) = self.shape_of(b, sb, posed);
        if let (Some(c1), Some(c2)) = (g1.as_capsule(), g2.as_capsule()) {
            return capsule_distance(p1, c1, p2, c2);
        }
        // Every shape this world builds is convex or a half-space, which parry always supports;
        // an unsupported pair is treated as touching, the safe answer.
        query::distance(p1, g1.as_ref(), p2, g2.as_ref()).unwrap_or(0.0)
    }

    /// Names the part a shape belongs to.
    pub(super) fn part(&self, side: Side, shape: usize) -> Part {
        match side {
            Side::Body { arm, .. } => {
                let entry = &self.arms[arm];
                Part::Link {
                    arm: entry.name.clone(),
                    link: entry.model.links()[entry.shapes[shape].link].name.clone(),
                }
            }
            Side::Obstacle(o) => Part::Obstacle(self.obstacles[o].name.clone()),
        }
    }
}

impl ArmEntry {
    fn new(name: &str, model: &ArmModel, mount: Isometry3<f64>, allowed: &[[String; 2]]) -> Self {
        let mut shapes = Vec::new();
        let mut bodies = Vec::new();
        for joint in std::iter::once(None).chain((0..DOF).map(Some)) {
            let start = shapes.len();
            for (li, link) in model.links().iter().enumerate() {
                if link.joint != joint {
                    continue;
                }
                for ls in &link.collision {
                    let (shape, local) = shared_shape(&ls.shape, &(link.offset * ls.origin));
                    shapes.push(ArmShape {
                        shape,
                        local,
                        radius: ls.shape.bounding_radius(),
                        link: li,
                    });
                }
            }
            if shapes.len() == start {
                continue;
            }
            let members = &shapes[start..];
            let centre = members
                .iter()
                .map(|s| s.local.translation.vector)
                .sum::<Vector3<f64>>()
                / members.len() as f64;
            let centre = Point3::from(centre);
            let radius = members
                .iter()
                .map(|s| (s.local.translation.vector - centre.coords).norm() + s.radius)
                .fold(0.0, f64::max);
            let extent = members
                .iter()
                .map(|s| s.local.translation.vector.norm() + s.radius)
                .fold(0.0, f64::max);
            bodies.push(Body {
                joint,
                shapes: start..shapes.len(),
                centre,
                radius,
                reach: reach(model, joint, extent),
            });
        }
        let order = |b: &Body| b.joint.map_or(0, |j| j + 1);
        let mut self_pairs = Vec::new();
        for i in 0..bodies.len() {
            for j in i + 1..bodies.len() {
                if order(&bodies[j]) - order(&bodies[i]) > 1 {
                    self_pairs.push((i, j));
                }
            }
        }
        let allowed = allowed
            .iter()
            .filter_map(|[a, b]| {
                let (a, b) = (model.link_index(a)?, model.link_index(b)?);
                Some((a.min(b), a.max(b)))
            })
            .collect();
        Self {
            name: name.to_owned(),
            model: model.clone(),
            mount,
            shapes,
            bodies,
            self_pairs,
            allowed,
        }
    }
}

/// Per-joint bound on the distance from joint `i`'s axis to a body riding on `joint` whose
/// shapes lie within `extent` of that joint's origin: the chain of link offsets from joint
/// `i + 1` up to the body, plus the extent (triangle inequality, valid in every configuration).
fn reach(model: &ArmModel, joint: Option<usize>, extent: f64) -> [f64; DOF] {
    let mut reach = [0.0; DOF];
    if let Some(last) = joint {
        for (i, r) in reach.iter_mut().enumerate().take(last + 1) {
            let chain: f64 = model.joints()[i + 1..=last]
                .iter()
                .map(|j| j.origin.translation.vector.norm())
                .sum();
            *r = chain + extent;
        }
    }
    reach
}

/// A parry shape for `shape` and its pose, given the pose of the shape's frame (parry's
/// cylinders stand on y, ours on z).
pub fn shared_shape(shape: &Shape, pose: &Isometry3<f64>) -> (SharedShape, Isometry3<f64>) {
    match *shape {
        Shape::Capsule {
            radius,
            half_length,
        } => (SharedShape::capsule_z(half_length, radius), *pose),
        Shape::Cylinder {
            radius,
            half_length,
        } => (
            SharedShape::cylinder(half_length, radius),
            pose * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            ),
        ),
        Shape::Cuboid { half_extents } => (
            SharedShape::cuboid(half_extents.x, half_extents.y, half_extents.z),
            *pose,
        ),
        Shape::Sphere { radius } => (SharedShape::ball(radius), *pose),
    }
}

/// Distance between two capsules from their core segments (0 when they overlap).
fn capsule_distance(p1: &Isometry3<f64>, c1: &Capsule, p2: &Isometry3<f64>, c2: &Capsule) -> f64 {
    let pos12 = p1.inv_mul(p2);
    let d = query::details::distance_segment_segment(&pos12, &c1.segment, &c2.segment);
    (d - c1.radius - c2.radius).max(0.0)
}

/// World bounding box of a shape; a half-space's box is infinite on the sides it opens to.
fn world_aabb(shape: &SharedShape, pose: &Isometry3<f64>) -> Aabb {
    if let Some(half_space) = shape.as_halfspace() {
        let normal = pose.rotation * *half_space.normal;
        let t = pose.translation.vector;
        let mut mins = Point3::from(Vector3::repeat(f64::NEG_INFINITY));
        let mut maxs = Point3::from(Vector3::repeat(f64::INFINITY));
        // Axis-aligned half-spaces get a tight bound; tilted ones stay unbounded.
        for axis in 0..3 {
            if (normal[axis].abs() - 1.0).abs() < 1e-12 {
                if normal[axis] > 0.0 {
                    maxs[axis] = t[axis];
                } else {
                    mins[axis] = t[axis];
                }
            }
        }
        return Aabb::new(mins, maxs);
    }
    shape.compute_aabb(pose)
}
