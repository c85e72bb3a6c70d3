//! Primitive shapes attached to links, as the URDF gives them. The collision world turns them
//! into parry shapes; the console draws the same list.

use nalgebra::{Isometry3, Vector3};

/// A primitive solid centred on its own frame's origin; elongated shapes run along local z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Segment of length `2 * half_length` on z, swept by a sphere of `radius`.
    Capsule {
        /// Radius of the swept sphere, m.
        radius: f64,
        /// Half the length of the core segment, m.
        half_length: f64,
    },
    /// Flat-ended cylinder of height `2 * half_length` on z.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Half the height, m.
        half_length: f64,
    },
    /// Box with the given half extents on x, y and z.
    Cuboid {
        /// Half extents, m.
        half_extents: Vector3<f64>,
    },
    /// Sphere of `radius`.
    Sphere {
        /// Radius, m.
        radius: f64,
    },
}

impl Shape {
    /// Radius of the smallest origin-centred sphere that contains the shape.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Shape::Capsule {
                radius,
                half_length,
            } => radius + half_length,
            Shape::Cylinder {
                radius,
                half_length,
            } => radius.hypot(half_length),
            Shape::Cuboid { half_extents } => half_extents.norm(),
            Shape::Sphere { radius } => radius,
        }
    }

    /// Whether every dimension is finite and strictly positive.
    pub fn is_valid(&self) -> bool {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        match *self {
            Shape::Capsule {
                radius,
                half_length,
            } => positive(radius) && half_length.is_finite() && half_length >= 0.0,
            Shape::Cylinder {
                radius,
                half_length,
            } => positive(radius) && positive(half_length),
            Shape::Cuboid { half_extents } => half_extents.iter().all(|&v| positive(v)),
            Shape::Sphere { radius } => positive(radius),
        }
    }
}

/// A shape placed in a link frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkShape {
    /// The solid.
    pub shape: Shape,
    /// Pose of the shape's frame in the link frame.
    pub origin: Isometry3<f64>,
}
