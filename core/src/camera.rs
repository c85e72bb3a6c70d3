//! The pinhole camera model of the palm cameras (RealSense D405: colour and depth aligned, no
//! distortion in the aligned stream). Optical frame: z forward, x right, y down; pixel (0, 0) is
//! the centre of the top-left pixel, as OpenCV and librealsense count.

use nalgebra::{
    Isometry3, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use serde::{Deserialize, Serialize};

use crate::robot::rig::CameraConfig;

/// Image size and pinhole parameters, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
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
}

impl Intrinsics {
    /// Projects a point in the optical frame to pixel coordinates; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        (p.z > 0.0)
            .then(|| Point2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The optical-frame point at pixel (u, v) whose z is `depth` (metres).
    pub fn back_project(&self, u: f64, v: f64, depth: f64) -> Point3<f64> {
        Point3::new(
            (u - self.cx) / self.fx * depth,
            (v - self.cy) / self.fy * depth,
            depth,
        )
    }

    /// Number of pixels in a frame.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

impl From<&CameraConfig> for Intrinsics {
    fn from(c: &CameraConfig) -> Self {
        Intrinsics {
            width: c.width,
            height: c.height,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
        }
    }
}

/// The optical-frame pose (z forward, x right, y down) of a camera at `eye` looking at `target`,
/// upright with respect to `up` (platform z for a level view). `None` when `target` is `eye` or
/// straight along `up`.
pub fn look_at(
    eye: &Point3<f64>,
    target: &Point3<f64>,
    up: &Vector3<f64>,
) -> Option<Isometry3<f64>> {
    let z = (target - eye).try_normalize(1e-12)?;
    let x = z.cross(up).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Some(Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// An axis-aligned box of whole pixels: columns `x0..x1`, rows `y0..y1` (end exclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelBox {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

impl PixelBox {
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    /// The pixels of an RGB8 image `width` wide inside the box, row-major.
    pub fn crop_rgb(&self, rgb: &[u8], width: u32) -> Vec<u8> {
        let mut out = Vec::with_capacity((self.width() * self.height() * 3) as usize);
        for y in self.y0..self.y1 {
            let row = (y * width) as usize * 3;
            out.extend_from_slice(&rgb[row + self.x0 as usize * 3..row + self.x1 as usize * 3]);
        }
        out
    }

    /// The box grown on every side by `factor` times its larger side, clipped to a
    /// `width` x `height` image. VADER crops the peduncle search this way around each fruit
    /// (factor 0.6), so the peduncle above the fruit is inside the crop.
    pub fn grown(&self, factor: f64, width: u32, height: u32) -> PixelBox {
        let margin = (factor * self.width().max(self.height()) as f64).round() as u32;
        PixelBox {
            x0: self.x0.saturating_sub(margin),
            y0: self.y0.saturating_sub(margin),
            x1: (self.x1 + margin).min(width),
            y1: (self.y1 + margin).min(height),
        }
    }
}
