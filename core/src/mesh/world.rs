//! The world's solids as meshes, in the frames they move with: the static part (ground,
//! platform, bin, the plant row) in the platform frame, each arm link in its own, each pepper in
//! its fruit frame. The simulated cameras and the console's 3D view draw the same meshes, so an
//! operator sees the row the cameras see.

use nalgebra::{Isometry3, Point3, Vector3};

use super::{Material, MeshBuilder};
use crate::hal::PixelClass;
use crate::robot::{Rig, Shape};
use crate::scene::Scene;

const ARM_GREY: [f32; 3] = [0.6, 0.6, 0.62];
const TOOL_DARK: [f32; 3] = [0.12, 0.12, 0.13];
const PLATFORM: [f32; 3] = [0.35, 0.25, 0.02];
const BIN: [f32; 3] = [0.15, 0.25, 0.5];
const SOIL: [f32; 3] = [0.09, 0.06, 0.035];
const STEM: [f32; 3] = [0.12, 0.2, 0.05];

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
