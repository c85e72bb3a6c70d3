//! The world's meshes on the GPU: one vertex and index buffer for everything, cut into objects
//! that each move with one pose (the static plant row and robot body, every arm link, every
//! pepper with its peduncle).

use std::ops::Range;

use nalgebra::Isometry3;
use vader_core::mesh::MeshBuilder;
use vader_core::mesh::world::{link_material, pepper_mesh, static_mesh};
use vader_core::robot::{Joints, Rig};
use vader_core::scene::Scene;
use wgpu::util::DeviceExt;

use super::gpu::Gpu;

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
