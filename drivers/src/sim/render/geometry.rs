//! The world's meshes on the GPU: one vertex and index buffer for everything, cut into objects
//! that each move with one pose (the static plant row and robot body, every arm link, every
//! pepper with its peduncle).

use std::ops::Range;

use nalgebra::{Isometry3, Point3, Vector3};
use vader_core::hal::PixelClass;
use vader_core::robot::{Joints, Rig, Shape};
use wgpu::util::DeviceExt;

use super::gpu::Gpu;
use super::mesh::{Material, MeshBuilder};
use crate::sim::scene::Scene;

const ARM_GREY: [f32; 3] = [0.6, 0.6, 0.62];
const TOOL_DARK: [f32; 3] = [0.12, 0.12, 0.13];
const PLATFORM: [f32; 3] = [0.35, 0.25, 0.02];
const BIN: [f32; 3] = [0.15, 0.25, 0.5];
const SOIL: [f32; 3] = [0.09, 0.06, 0.035];
const STEM: [f32; 3] = [0.12, 0.2, 0.05];

/// One drawable piece: an index range drawn with one pose.
#[derive(Debug, Clone, PartialEq)]
struct Object {
    indices: Range<u32>,
}

/// What each object's pose comes from, in object order.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mover {
    Fixed,
    Link { arm: usize, link: usize },
    Pepper(usize),
}

/// The world's geometry uploaded once per scene.
pub struct SceneGeometry {
    /// Vertices of every object.
    pub vertices: wgpu::Buffer,
    /// Indices of every object.
    pub indices: wgpu::Buffer,
    objects: Vec<Object>,
    movers: Vec<Mover>,
}

/// The material of arm `arm`'s link `link`: the tool's parts dark, the arm grey.
pub fn link_material(rig: &Rig, arm: usize, link: &str) -> Material {
    let tool = rig.arms[arm].model.tool();
    let colour = if link.starts_with(tool) {
        TOOL_DARK
    } else {
        ARM_GREY
    };
    Material::new(colour, PixelClass::Robot)
}

/// The static part: ground, platform, bin, stems, branches and leaves, in the platform frame.
pub fn static_mesh(rig: &Rig, scene: &Scene) -> MeshBuilder {
    let mut mesh = MeshBuilder::new();
    let c = &rig.config;
    let identity = Isometry3::identity();
    let ground = Shape::Cuboid {
        half_extents: Vector3::new(4.0, 4.0, 0.01),
    };
    mesh.add_shape(
        &Isometry3::translation(0.5, 0.25, c.ground.z - 0.01),
        &ground,
        &Material::new(SOIL, PixelClass::Ground),
    );
    for (b, colour) in [(&c.platform, PLATFORM), (&c.bin, BIN)] {
        let shape = Shape::Cuboid {
            half_extents: Vector3::from(b.size) / 2.0,
        };
        mesh.add_shape(
            &Isometry3::translation(b.centre[0], b.centre[1], b.centre[2]),
            &shape,
            &Material::new(colour, PixelClass::Robot),
        );
    }
    let stem = Material::new(STEM, PixelClass::Stem);
    for s in &scene.stems {
        let base = Point3::from(s.base);
        mesh.add_tube(
            &identity,
            &[base, base + Vector3::z() * s.height],
            s.radius,
            &stem,
        );
    }
    for b in &scene.branches {
        mesh.add_tube(
            &identity,
            &[Point3::from(b.from), Point3::from(b.to)],
            b.radius,
            &stem,
        );
    }
    for l in &scene.leaves {
        mesh.add_ellipse(
            &l.pose,
            l.half_length,
            l.half_width,
            &Material::new(l.colour, PixelClass::Leaf),
        );
    }
    mesh
}

/// Pepper `i`'s fruit and peduncle in the fruit's own frame.
pub fn pepper_mesh(scene: &Scene, i: usize) -> MeshBuilder {
    let pepper = &scene.peppers[i];
    let mut mesh = MeshBuilder::new();
    let instance = i as u16 + 1;
    let fruit = Material {
        colour: pepper.colour,
        class: PixelClass::Pepper,
        instance,
    };
    mesh.add_superellipsoid(&Isometry3::identity(), &pepper.shape, &fruit);
    let to_fruit = pepper.pose.inverse();
    let centreline: Vec<Point3<f64>> = pepper
        .peduncle_points()
        .iter()
        .map(|p| to_fruit * p)
        .collect();
    let peduncle = Material {
        colour: [
            pepper.colour[0] * 0.8 + 0.05,
            pepper.colour[1] * 0.8 + 0.04,
            pepper.colour[2] + 0.02,
        ],
        class: PixelClass::Peduncle,
        instance,
    };
    mesh.add_tube(
        &Isometry3::identity(),
        &centreline,
        pepper.peduncle_radius,
        &peduncle,
    );
    mesh
}

impl SceneGeometry {
    /// Tessellates and uploads the rig and the scene.
    pub fn new(gpu: &Gpu, rig: &Rig, scene: &Scene) -> SceneGeometry {
        let mut all = MeshBuilder::new();
        let mut objects = Vec::new();
        let mut movers = Vec::new();
        let mut add = |mesh: &MeshBuilder, mover: Mover, all: &mut MeshBuilder| {
            let start = all.indices.len() as u32;
            all.append(mesh);
            objects.push(Object {
                indices: start..all.indices.len() as u32,
            });
            movers.push(mover);
        };
        add(&static_mesh(rig, scene), Mover::Fixed, &mut all);
        for (a, arm) in rig.arms.iter().enumerate() {
            for (l, link) in arm.model.links().iter().enumerate() {
                if link.visual.is_empty() {
                    continue;
                }
                let mut mesh = MeshBuilder::new();
                let material = link_material(rig, a, &link.name);
                for v in &link.visual {
                    mesh.add_shape(&v.origin, &v.shape, &material);
                }
                add(&mesh, Mover::Link { arm: a, link: l }, &mut all);
            }
        }
        for i in 0..scene.peppers.len() {
            add(&pepper_mesh(scene, i), Mover::Pepper(i), &mut all);
        }
        let vertices = gpu
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("sim vertices"),
                contents: bytemuck::cast_slice(&all.vertices),
                usage: wgpu::BufferUsages::VERTEX,
            });
        let indices = gpu
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("sim indices"),
                contents: bytemuck::cast_slice(&all.indices),
                usage: wgpu::BufferUsages::INDEX,
            });
        SceneGeometry {
            vertices,
            indices,
            objects,
            movers,
        }
    }

    /// Number of objects (one pose each).
    pub fn object_count(&self) -> usize {
        self.objects.len()
    }

    /// Index range of object `i`.
    pub fn object_indices(&self, i: usize) -> Range<u32> {
        self.objects[i].indices.clone()
    }

    /// The pose of every object, given every arm's joints and every pepper's current pose.
    pub fn poses(
        &self,
        rig: &Rig,
        joints: &[Joints],
        peppers: &[Isometry3<f64>],
    ) -> Vec<Isometry3<f64>> {
        let links: Vec<Vec<Isometry3<f64>>> = rig
            .arms
            .iter()
            .zip(joints)
            .map(|(arm, q)| arm.link_poses(q))
            .collect();
        self.movers
            .iter()
            .map(|m| match *m {
                Mover::Fixed => Isometry3::identity(),
                Mover::Link { arm, link } => links[arm][link],
                Mover::Pepper(i) => peppers[i],
            })
            .collect()
    }
}
