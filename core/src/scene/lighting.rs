//! Lighting conditions of the VADER dataset (indoor, sunny, shaded, evening) as light and camera
//! parameters for the renderer.

use serde::{Deserialize, Serialize};

/// One of the dataset's lighting conditions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Lighting {
    /// Greenhouse or lab under even artificial light.
    Indoor,
    /// Direct sun: a strong key light, hard shadows' worth of contrast, bright sky.
    Sunny,
    /// Overcast or in the canopy's shade: soft, bluish, dimmer.
    Shaded,
    /// Low warm sun, dark and noisy.
    Evening,
}

impl Lighting {
    /// All conditions, in the order datasets cycle through them.
    pub const ALL: [Lighting; 4] = [
        Lighting::Indoor,
        Lighting::Sunny,
        Lighting::Shaded,
        Lighting::Evening,
    ];

    /// Renderer parameters for the condition.
    pub fn parameters(self) -> LightParameters {
        match self {
            Lighting::Indoor => LightParameters {
                direction_to_light: [-0.3, 0.2, 1.0],
                light: [2.2, 2.15, 2.0],
                ambient: [0.55, 0.55, 0.55],
                background: [0.55, 0.55, 0.52],
                exposure: 1.0,
                colour_noise: 0.012,
            },
            Lighting::Sunny => LightParameters {
                direction_to_light: [-0.6, -0.3, 0.75],
                light: [4.2, 4.0, 3.6],
                ambient: [0.45, 0.5, 0.6],
                background: [0.75, 0.85, 1.0],
                exposure: 0.9,
                colour_noise: 0.008,
            },
            Lighting::Shaded => LightParameters {
                direction_to_light: [-0.2, 0.4, 0.9],
                light: [0.9, 1.0, 1.2],
                ambient: [0.4, 0.45, 0.55],
                background: [0.35, 0.4, 0.45],
                exposure: 1.2,
                colour_noise: 0.02,
            },
            Lighting::Evening => LightParameters {
                direction_to_light: [-0.8, 0.3, 0.25],
                light: [1.6, 0.9, 0.45],
                ambient: [0.12, 0.11, 0.14],
                background: [0.2, 0.15, 0.15],
                exposure: 1.4,
                colour_noise: 0.035,
            },
        }
    }
}

/// What the renderer needs to light a scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightParameters {
    /// Direction towards the key light, platform frame (need not be unit length).
    pub direction_to_light: [f32; 3],
    /// Key light colour times intensity, linear RGB.
    pub light: [f32; 3],
    /// Ambient light, linear RGB.
    pub ambient: [f32; 3],
    /// Colour of pixels that hit nothing (sky and far background), linear RGB.
    pub background: [f32; 3],
    /// Camera exposure multiplier.
    pub exposure: f32,
    /// Standard deviation of per-pixel colour noise, linear 0..1 units (added before encoding).
    pub colour_noise: f32,
}
