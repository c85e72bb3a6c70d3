//! Triangle meshes of the simulated world's solids (arm links, plants, peppers), tessellated on
//! the CPU once per scene. The shapes are analytic (capsules, superellipsoids, tubes along a
//! centreline), which no mesh crate of the field generates together, so the few parametric
//! surfaces are written here.

pub mod world;

use crate::hal::PixelClass;
use crate::robot::Shape;
use crate::superellipsoid::Superellipsoid;
use bytemuck::{Pod, Zeroable};
use nalgebra::{Isometry3, Point3, Vector3};

/// One vertex as the camera shader reads it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// Position in the object's frame, m.
    pub position: [f32; 3],
    /// Unit normal in the object's frame.
    pub normal: [f32; 3],
    /// Albedo, linear RGB, 8 bits per channel (alpha unused).
    pub colour: [u8; 4],
    /// Class in the low 8 bits, pepper instance (index + 1, or 0) above.
    pub label: u32,
}

/// What a surface is: its albedo and its label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Albedo, linear RGB in 0..1.
    pub colour: [f32; 3],
    /// Class of the surface.
    pub class: PixelClass,
    /// Pepper instance (index + 1) for fruit and peduncles, else 0.
    pub instance: u16,
}

impl Material {
    /// An unlabelled-instance surface of `class`.
    pub fn new(colour: [f32; 3], class: PixelClass) -> Self {
        Material {
            colour,
            class,
            instance: 0,
        }
    }

    fn label(&self) -> u32 {
        self.class as u32 | (self.instance as u32) << 8
    }

    fn colour_bytes(&self) -> [u8; 4] {
        let byte = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
        [
            byte(self.colour[0]),
            byte(self.colour[1]),
            byte(self.colour[2]),
            255,
        ]
    }
}

/// An indexed triangle list under construction.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshBuilder {
    /// Vertex positions and attributes, in the order `indices` refers to them.
    pub vertices: Vec<Vertex>,
    /// Triangle indices into `vertices`.
    pub indices: Vec<u32>,
}

fn to_f32(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

impl MeshBuilder {
    /// An empty mesh.
    pub fn new() -> Self {
        Self::default()
    }

    fn push(
        &mut self,
        pose: &Isometry3<f64>,
        p: Point3<f64>,
        n: Vector3<f64>,
        material: &Material,
    ) -> u32 {
        let index = self.vertices.len() as u32;
        self.vertices.push(Vertex {
            position: to_f32(&(pose * p).coords),
            normal: to_f32(&(pose * n)),
            colour: material.colour_bytes(),
            label: material.label(),
        });
        index
    }

    /// A `rows` x `columns` grid of quads from a parametric surface `f(s, t)` with s, t in 0..1,
    /// returning (point, normal); t wraps around when `closed`.
    pub fn add_grid(
        &mut self,
        pose: &Isometry3<f64>,
        material: &Material,
        rows: usize,
        columns: usize,
        surface: impl Fn(f64, f64) -> (Point3<f64>, Vector3<f64>),
    ) {
        let first = self.vertices.len() as u32;
        for r in 0..=rows {
            for c in 0..=columns {
                let (p, n) = surface(r as f64 / rows as f64, c as f64 / columns as f64);
                self.push(pose, p, n, material);
            }
        }
        let stride = columns as u32 + 1;
        for r in 0..rows as u32 {
            for c in 0..columns as u32 {
                let a = first + r * stride + c;
                let (b, d, e) = (a + 1, a + stride, a + stride + 1);
                self.indices.extend_from_slice(&[a, d, b, b, d, e]);
            }
        }
    }

    /// A flat polygon fan around `centre` through `rim` points (counter-clockwise about `normal`).
    fn add_fan(
        &mut self,
        pose: &Isometry3<f64>,
        material: &Material,
        centre: Point3<f64>,
        rim: &[Point3<f64>],
        normal: Vector3<f64>,
    ) {
        let c = self.push(pose, centre, normal, material);
        let first = self.vertices.len() as u32;
        for p in rim {
            self.push(pose, *p, normal, material);
        }
        let n = rim.len() as u32;
        for i in 0..n {
            self.indices
                .extend_from_slice(&[c, first + i, first + (i + 1) % n]);
        }
    }

    /// A primitive solid placed at `pose`.
    pub fn add_shape(&mut self, pose: &Isometry3<f64>, shape: &Shape, material: &Material) {
        use std::f64::consts::{PI, TAU};
        match *shape {
            Shape::Sphere { radius } => self.add_grid(pose, material, 12, 24, |s, t| {
                let (eta, omega) = (PI * (s - 0.5), TAU * t);
                let n = Vector3::new(eta.cos() * omega.cos(), eta.cos() * omega.sin(), eta.sin());
                (Point3::from(n * radius), n)
            }),
            Shape::Capsule {
                radius,
                half_length,
            } => self.add_grid(pose, material, 13, 24, |s, t| {
                // Rows 0..6 the lower cap, 7..13 the upper: the row pair across the equator
                // spans the cylindrical wall.
                let row = (s * 13.0).round();
                let (eta, shift) = if row <= 6.0 {
                    (PI / 2.0 * (row / 6.0 - 1.0), -half_length)
                } else {
                    (PI / 2.0 * ((row - 7.0) / 6.0), half_length)
                };
                let omega = TAU * t;
                let n = Vector3::new(eta.cos() * omega.cos(), eta.cos() * omega.sin(), eta.sin());
                (Point3::from(n * radius + Vector3::z() * shift), n)
            }),
            Shape::Cylinder {
                radius,
                half_length,
            } => {
                self.add_grid(pose, material, 1, 24, |s, t| {
                    let omega = TAU * t;
                    let n = Vector3::new(omega.cos(), omega.sin(), 0.0);
                    (
                        Point3::from(n * radius + Vector3::z() * half_length * (2.0 * s - 1.0)),
                        n,
                    )
                });
                for side in [-1.0, 1.0] {
                    let mut rim: Vec<Point3<f64>> = (0..24)
                        .map(|i| {
                            let omega = TAU * i as f64 / 24.0;
                            Point3::new(
                                radius * omega.cos(),
                                radius * omega.sin(),
                                side * half_length,
                            )
                        })
                        .collect();
                    if side < 0.0 {
                        rim.reverse();
                    }
                    self.add_fan(
                        pose,
                        material,
                        Point3::new(0.0, 0.0, side * half_length),
                        &rim,
                        Vector3::z() * side,
                    );
                }
            }
            Shape::Cuboid { half_extents: h } => {
                for axis in 0..3 {
                    for side in [-1.0, 1.0] {
                        let mut n = Vector3::zeros();
                        n[axis] = side;
                        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                        let corner = |a: f64, b: f64| {
                            let mut p = Vector3::zeros();
                            p[axis] = side * h[axis];
                            p[u] = a * h[u];
                            p[v] = b * h[v];
                            Point3::from(p)
                        };
                        let mut rim = vec![
                            corner(-1.0, -1.0),
                            corner(1.0, -1.0),
                            corner(1.0, 1.0),
                            corner(-1.0, 1.0),
                        ];
                        if side < 0.0 {
                            rim.reverse();
                        }
                        self.add_fan(pose, material, Point3::from(n.component_mul(&h)), &rim, n);
                    }
                }
            }
        }
    }

    /// A superellipsoid in its own frame placed at `pose`.
    pub fn add_superellipsoid(
        &mut self,
        pose: &Isometry3<f64>,
        shape: &Superellipsoid,
        material: &Material,
    ) {
        use std::f64::consts::{PI, TAU};
        self.add_grid(pose, material, 24, 36, |s, t| {
            let (eta, omega) = (PI * (s - 0.5), TAU * t - PI);
            (
                shape.surface_point(eta, omega),
                shape.surface_normal(eta, omega),
            )
        });
    }

    /// A round tube of `radius` along a centreline, closed at both ends.
    pub fn add_tube(
        &mut self,
        pose: &Isometry3<f64>,
        centreline: &[Point3<f64>],
        radius: f64,
        material: &Material,
    ) {
        use std::f64::consts::TAU;
        if centreline.len() < 2 {
            return;
        }
        // Parallel-transported ring frames so the tube does not twist.
        let tangent = |i: usize| {
            let (a, b) = (
                centreline[i.saturating_sub(1)],
                centreline[(i + 1).min(centreline.len() - 1)],
            );
            (b - a).normalize()
        };
        let t0 = tangent(0);
        let helper = if t0.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let mut normal = t0.cross(&helper).normalize();
        let mut frames = Vec::with_capacity(centreline.len());
        for i in 0..centreline.len() {
            let t = tangent(i);
            normal = (normal - t * normal.dot(&t)).normalize();
            frames.push((normal, t.cross(&normal)));
        }
        let rows = centreline.len() - 1;
        self.add_grid(pose, material, rows, 12, |s, t| {
            let i = (s * rows as f64).round() as usize;
            let (n1, n2) = frames[i];
            let omega = TAU * t;
            let n = n1 * omega.cos() + n2 * omega.sin();
            (centreline[i] + n * radius, n)
        });
        for (end, direction) in [(0, -1.0), (centreline.len() - 1, 1.0)] {
            let (n1, n2) = frames[end];
            let mut rim: Vec<Point3<f64>> = (0..12)
                .map(|k| {
                    let omega = TAU * k as f64 / 12.0;
                    centreline[end] + (n1 * omega.cos() + n2 * omega.sin()) * radius
                })
                .collect();
            if direction < 0.0 {
                rim.reverse();
            }
            self.add_fan(
                pose,
                material,
                centreline[end],
                &rim,
                tangent(end) * direction,
            );
        }
    }

    /// A flat ellipse in the local x-y plane of `pose` (a leaf; drawn from both sides).
    pub fn add_ellipse(
        &mut self,
        pose: &Isometry3<f64>,
        half_length: f64,
        half_width: f64,
        material: &Material,
    ) {
        use std::f64::consts::TAU;
        let rim: Vec<Point3<f64>> = (0..20)
            .map(|k| {
                let omega = TAU * k as f64 / 20.0;
                Point3::new(half_length * omega.cos(), half_width * omega.sin(), 0.0)
            })
            .collect();
        self.add_fan(pose, material, Point3::origin(), &rim, Vector3::z());
    }

    /// Appends another mesh.
    pub fn append(&mut self, other: &MeshBuilder) {
        let offset = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.indices
            .extend(other.indices.iter().map(|i| i + offset));
    }
}
