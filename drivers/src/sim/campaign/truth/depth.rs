//! The cameras' side of the ladder: frames whose depth is the rendered truth without the D405's
//! errors ([`TrueDepth`]), and frames stripped of their labels for the product path
//! ([`WithoutTruth`]).

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use vader_core::camera::Intrinsics;
use vader_core::hal::{HalError, RgbdCamera, RgbdFrame};
use vader_core::robot::rig::CameraConfig;

use crate::sim::d405::{DepthNoise, depth_stream};

/// A simulated camera whose depth is the frame's true depth in the D405's stream: no noise and no
/// dropouts at edges, but its range and its units kept (what a perfect depth sensor of that
/// range reports). A frame without labels passes unchanged.
pub struct TrueDepth {
    inner: Box<dyn RgbdCamera>,
    range: (f64, f64),
}

impl TrueDepth {
    /// Wraps `inner`, a camera configured as `camera` (its depth range).
    pub fn new(inner: Box<dyn RgbdCamera>, camera: &CameraConfig) -> TrueDepth {
        TrueDepth {
            inner,
            range: (camera.min_depth, camera.max_depth),
        }
    }
}

/// The D405's stream with its errors off.
const NO_NOISE: DepthNoise = DepthNoise {
    sigma_per_m2: 0.0,
    edge_jump: 0.05,
    edge_dropout: 0.0,
};

impl RgbdCamera for TrueDepth {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn intrinsics(&self) -> Intrinsics {
        self.inner.intrinsics()
    }

    fn capture(&mut self) -> Result<RgbdFrame, HalError> {
        let mut frame = self.inner.capture()?;
        if let Some(truth) = &frame.truth {
            // Nothing is drawn without noise; the generator only fills the signature.
            let mut unused = Pcg64Mcg::seed_from_u64(0);
            frame.depth = depth_stream(
                &truth.depth,
                frame.intrinsics.width as usize,
                self.range,
                frame.depth_scale,
                &NO_NOISE,
                &mut unused,
            );
        }
        Ok(frame)
    }
}

/// A simulated camera as a real one is: its frames carry no labels. Campaigns hand the product
/// pipeline these, so nothing in it can read the simulator's truth.
pub struct WithoutTruth(pub Box<dyn RgbdCamera>);

impl RgbdCamera for WithoutTruth {
    fn name(&self) -> &str {
        self.0.name()
    }

    fn intrinsics(&self) -> Intrinsics {
        self.0.intrinsics()
    }

    fn capture(&mut self) -> Result<RgbdFrame, HalError> {
        let mut frame = self.0.capture()?;
        frame.truth = None;
        Ok(frame)
    }
}
