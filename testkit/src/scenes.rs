//! The simplest scenes: upright peppers and nothing else, for tests of one mechanism (a grasp,
//! a camera, a collision) that the row's stems, branches and leaves would only obscure.

use nalgebra::Isometry3;
use vader_core::scene::Pepper;
use vader_core::superellipsoid::Superellipsoid;
use vader_drivers::sim::{Lighting, Scene, SceneConfig, SimConfig, SimWorld};

/// A bare scene (no stems, branches or leaves) with upright peppers at `centres` (platform
/// frame, m), each a superellipsoid of `shape` with a straight vertical peduncle of radius 5 mm
/// and length 4 cm.
pub fn bare_scene(centres: &[[f64; 3]], shape: Superellipsoid) -> Scene {
    let peppers: Vec<Pepper> = centres
        .iter()
        .map(|c| {
            let top = c[2] + shape.c * 0.92;
            Pepper {
                pose: Isometry3::translation(c[0], c[1], c[2]),
                shape,
                peduncle: (0..8)
                    .map(|i| [c[0], c[1], top + 0.04 * i as f64 / 7.0])
                    .collect(),
                peduncle_radius: 0.005,
                colour: [0.08, 0.25, 0.03],
            }
        })
        .collect();
    Scene {
        seed: 0,
        config: SceneConfig {
            peppers: centres.len(),
            leaves_per_plant: 0,
            occlusion: 0.0,
            lighting: Lighting::Indoor,
            ..SceneConfig::default()
        },
        stems: Vec::new(),
        branches: Vec::new(),
        leaves: Vec::new(),
        peppers,
    }
}

/// A typical bell pepper: 8 cm wide, 9 cm tall.
pub fn bell() -> Superellipsoid {
    Superellipsoid {
        a: 0.04,
        b: 0.04,
        c: 0.045,
        e1: 0.5,
        e2: 0.8,
    }
}

/// A world on the shipped rig with `scene` and the default simulator settings.
pub fn world(scene: Scene) -> SimWorld {
    SimWorld::new(crate::rig(), scene, SimConfig::default()).expect("the world builds")
}
