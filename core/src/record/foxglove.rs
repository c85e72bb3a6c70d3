//! Foxglove's well-known scene schemas, the parts VADER writes (JSON encoding): frame
//! transforms, point clouds and scene updates (triangle meshes, arrows, lines). Field names and
//! meanings follow Foxglove's schema reference, so Foxglove's 3D panel draws these channels.

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use super::messages::Timestamp;

/// A vector or point, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<&Point3<f64>> for Vector3 {
    fn from(p: &Point3<f64>) -> Self {
        Vector3 {
            x: p.x,
            y: p.y,
            z: p.z,
        }
    }
}

/// A rotation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// A position and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl From<&Isometry3<f64>> for Pose {
    fn from(iso: &Isometry3<f64>) -> Self {
        let q = iso.rotation.quaternion();
        Pose {
            position: Vector3::from(&Point3::from(iso.translation.vector)),
            orientation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

/// A colour, each channel 0..1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// One frame placed in its parent (`foxglove.FrameTransform`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// When.
    pub timestamp: Timestamp,
    /// The parent frame.
    pub parent_frame_id: String,
    /// The frame placed.
    pub child_frame_id: String,
    /// The child's origin in the parent, m.
    pub translation: Vector3,
    /// The child's orientation in the parent.
    pub rotation: Quaternion,
}

impl FrameTransform {
    /// `child` at `pose` in `parent` at `at` s.
    pub fn new(at: f64, parent: &str, child: &str, pose: &Isometry3<f64>) -> FrameTransform {
        let pose = Pose::from(pose);
        FrameTransform {
            timestamp: Timestamp::of(at),
            parent_frame_id: parent.into(),
            child_frame_id: child.into(),
            translation: pose.position,
            rotation: pose.orientation,
        }
    }
}

/// Several frames at once (`foxglove.FrameTransforms`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTransforms {
    /// The frames.
    pub transforms: Vec<FrameTransform>,
}

/// Foxglove's numeric type of a packed field: 32-bit float.
pub const FLOAT32: u8 = 7;
/// Foxglove's numeric type of a packed field: unsigned byte.
pub const UINT8: u8 = 1;

/// A field of each point of a [`PointCloud`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PackedElementField {
    /// Its name (`x`, `y`, `z`, or a value to colour by).
    pub name: String,
    /// Its offset in the point, bytes.
    pub offset: u32,
    /// Its numeric type ([`FLOAT32`], [`UINT8`]).
    #[serde(rename = "type")]
    pub kind: u8,
}

/// Points packed in bytes (`foxglove.PointCloud`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointCloud {
    /// When.
    pub timestamp: Timestamp,
    /// The frame the points are in.
    pub frame_id: String,
    /// The points' origin in that frame.
    pub pose: Pose,
    /// Bytes per point.
    pub point_stride: u32,
    /// The fields of each point.
    pub fields: Vec<PackedElementField>,
    /// The points, little-endian.
    #[serde(with = "super::messages::base64_bytes")]
    pub data: Vec<u8>,
}

/// A triangle mesh (`foxglove.TriangleListPrimitive`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TriangleListPrimitive {
    /// Its origin.
    pub pose: Pose,
    /// The vertices.
    pub points: Vec<Vector3>,
    /// Its colour.
    pub color: Color,
    /// Three vertex indices per triangle.
    pub indices: Vec<u32>,
}

/// An arrow along its pose's x axis (`foxglove.ArrowPrimitive`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArrowPrimitive {
    /// Its tail and direction.
    pub pose: Pose,
    /// Shaft length, m.
    pub shaft_length: f64,
    /// Shaft diameter, m.
    pub shaft_diameter: f64,
    /// Head length, m.
    pub head_length: f64,
    /// Head diameter, m.
    pub head_diameter: f64,
    /// Its colour.
    pub color: Color,
}

/// A box centred on its pose (`foxglove.CubePrimitive`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CubePrimitive {
    /// Its centre and orientation.
    pub pose: Pose,
    /// Edge lengths along its x, y and z, m.
    pub size: Vector3,
    /// Its colour.
    pub color: Color,
}

/// Foxglove's line type: a strip through every point.
pub const LINE_STRIP: u8 = 0;

/// A polyline (`foxglove.LinePrimitive`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinePrimitive {
    /// [`LINE_STRIP`].
    #[serde(rename = "type")]
    pub kind: u8,
    /// Its origin.
    pub pose: Pose,
    /// Width, pixels.
    pub thickness: f64,
    /// Whether the width is in pixels.
    pub scale_invariant: bool,
    /// The points.
    pub points: Vec<Vector3>,
    /// Its colour.
    pub color: Color,
}

/// A lifetime (`{sec, nsec}`; zero: until replaced).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Duration {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds.
    pub nsec: u32,
}

/// One named thing in the scene (`foxglove.SceneEntity`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntity {
    /// When.
    pub timestamp: Timestamp,
    /// The frame its primitives are in.
    pub frame_id: String,
    /// Its id: an entity replaces the one with its id.
    pub id: String,
    /// How long it shows (zero: until replaced).
    pub lifetime: Duration,
    /// Whether it moves with its frame.
    pub frame_locked: bool,
    /// Arrows.
    #[serde(default)]
    pub arrows: Vec<ArrowPrimitive>,
    /// Boxes.
    #[serde(default)]
    pub cubes: Vec<CubePrimitive>,
    /// Lines.
    #[serde(default)]
    pub lines: Vec<LinePrimitive>,
    /// Meshes.
    #[serde(default)]
    pub triangles: Vec<TriangleListPrimitive>,
}

impl SceneEntity {
    /// An empty entity `id` in `frame` at `at` s, shown until replaced.
    pub fn new(at: f64, frame: &str, id: String) -> SceneEntity {
        SceneEntity {
            timestamp: Timestamp::of(at),
            frame_id: frame.into(),
            id,
            lifetime: Duration::default(),
            frame_locked: false,
            arrows: Vec::new(),
            cubes: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
        }
    }
}

/// Entities removed: all of them (`type` 1) before the new ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntityDeletion {
    /// When.
    pub timestamp: Timestamp,
    /// 0: the entity `id`; 1: every entity.
    #[serde(rename = "type")]
    pub kind: u8,
    /// The entity's id (type 0).
    pub id: String,
}

/// Entities added, replaced or removed (`foxglove.SceneUpdate`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneUpdate {
    /// Removed first.
    pub deletions: Vec<SceneEntityDeletion>,
    /// Then added or replaced.
    pub entities: Vec<SceneEntity>,
}
