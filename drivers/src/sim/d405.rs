//! The RealSense D405's depth errors, applied to a rendered frame's true depth: noise whose
//! standard deviation grows with the square of distance, no reading nearer than the minimum
//! distance or beyond the range, dropouts at depth discontinuities, and quantisation to the
//! stream's u16 units.

use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Parameters of the depth error model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthNoise {
    /// Noise standard deviation per squared metre: sigma(z) = k z². 0.02 gives 0.8 mm at 20 cm
    /// (sub-mm, as Intel states) and 5 mm (1 %) at 50 cm, inside the "better than 2 %" spec.
    pub sigma_per_m2: f64,
    /// A pixel whose 4-neighbour depth jumps by more than this fraction of its own depth is on an
    /// edge.
    pub edge_jump: f64,
    /// Probability that an edge pixel reads nothing (stereo matching fails at discontinuities).
    pub edge_dropout: f64,
}

impl Default for DepthNoise {
    fn default() -> Self {
        DepthNoise {
            sigma_per_m2: 0.02,
            edge_jump: 0.05,
            edge_dropout: 0.6,
        }
    }
}

/// Turns true depth (m, 0 = nothing hit) into the D405's u16 stream in units of `scale` metres.
pub fn depth_stream(
    truth: &[f32],
    width: usize,
    (min_depth, max_depth): (f64, f64),
    scale: f64,
    noise: &DepthNoise,
    rng: &mut impl Rng,
) -> Vec<u16> {
    let height = truth.len() / width.max(1);
    let mut out = vec![0u16; truth.len()];
    for v in 0..height {
        for u in 0..width {
            let i = v * width + u;
            let z = truth[i] as f64;
            if z < min_depth || z > max_depth {
                continue;
            }
            if on_edge(truth, width, height, u, v, z * noise.edge_jump)
                && rng.random_bool(noise.edge_dropout)
            {
                continue;
            }
            let sigma = noise.sigma_per_m2 * z * z;
            let e: f64 = rng.sample(StandardNormal);
            let measured = (z + sigma * e) / scale;
            out[i] = measured.round().clamp(1.0, u16::MAX as f64) as u16;
        }
    }
    out
}

/// Whether any 4-neighbour's depth differs from `z` by more than `jump` (no hit counts as far).
fn on_edge(truth: &[f32], width: usize, height: usize, u: usize, v: usize, jump: f64) -> bool {
    let z = truth[v * width + u] as f64;
    let differs = |uu: usize, vv: usize| {
        let n = truth[vv * width + uu] as f64;
        n == 0.0 || (n - z).abs() > jump
    };
    (u > 0 && differs(u - 1, v))
        || (u + 1 < width && differs(u + 1, v))
        || (v > 0 && differs(u, v - 1))
        || (v + 1 < height && differs(u, v + 1))
}
