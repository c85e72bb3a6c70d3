//! The palm cameras: render the world from each arm's camera pose (FK at capture time), then apply
//! the D405 depth model. One GPU device and one set of targets serve both cameras.

use nalgebra::Isometry3;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use vader_core::camera::Intrinsics;
use vader_core::hal::{FrameTruth, RgbdFrame};

use super::d405::{DepthNoise, depth_stream};
use super::render::{CameraPass, Gpu, RawFrame, RenderError, SceneGeometry, View};
use super::world::SimWorld;
use super::{GOLDEN_GAMMA, splitmix};
use vader_core::robot::rig::CameraConfig;
use vader_core::robot::{Joints, Rig};
use vader_core::scene::Scene;

/// Renders frames of a [`SimWorld`].
pub struct CameraRig {
    gpu: Gpu,
    pass: CameraPass,
    geometry: SceneGeometry,
    scene_seed: u64,
    /// The platform's position along the row the plant geometry was uploaded at.
    uploaded_at: f64,
    noise: DepthNoise,
    frames: Vec<u64>,
}

/// Mixes integers into one well-spread 64-bit seed (SplitMix64's finaliser).
fn mix(values: &[u64]) -> u64 {
    values.iter().fold(GOLDEN_GAMMA, |acc, &v| {
        splitmix(acc ^ v.wrapping_add(GOLDEN_GAMMA))
    })
}

impl CameraRig {
    /// Opens the GPU and uploads the world's geometry.
    pub fn new(world: &SimWorld) -> Result<CameraRig, RenderError> {
        let gpu = Gpu::new()?;
        let intrinsics = Intrinsics::from(&world.rig().config.camera);
        let pass = CameraPass::new(&gpu, intrinsics);
        let geometry = SceneGeometry::new(&gpu, world.rig(), world.scene());
        Ok(CameraRig {
            gpu,
            pass,
            geometry,
            scene_seed: world.scene().seed,
            uploaded_at: world.platform_state().position,
            noise: DepthNoise::default(),
            frames: vec![0; world.rig().arms.len()],
        })
    }

    /// Re-uploads geometry after the world's scene changed.
    pub fn reload(&mut self, world: &SimWorld) {
        self.geometry = SceneGeometry::new(&self.gpu, world.rig(), world.scene());
        self.scene_seed = world.scene().seed;
        self.uploaded_at = world.platform_state().position;
        self.frames = vec![0; world.rig().arms.len()];
    }

    /// The adapter rendering the frames.
    pub fn adapter_name(&self) -> &str {
        &self.gpu.adapter_name
    }

    /// The cameras' pinhole model.
    pub fn intrinsics(&self) -> Intrinsics {
        self.pass.intrinsics()
    }

    /// Renders the world as it is now from an arbitrary optical-frame pose, with noise `seed`.
    /// After the platform drove, the plant row is uploaded again where it now stands.
    pub fn render_from(
        &mut self,
        world: &SimWorld,
        camera_pose: &Isometry3<f64>,
        seed: u64,
    ) -> Result<RawFrame, RenderError> {
        self.draw(&Exposure::of(world, *camera_pose), seed)
    }

    fn draw(&mut self, exposure: &Exposure, seed: u64) -> Result<RawFrame, RenderError> {
        if exposure.platform != self.uploaded_at {
            self.geometry = SceneGeometry::new(&self.gpu, &exposure.rig, &exposure.scene);
            self.uploaded_at = exposure.platform;
        }
        let poses = self
            .geometry
            .poses(&exposure.rig, &exposure.joints, &exposure.peppers);
        let view = View {
            camera_pose: exposure.camera_pose,
            light: exposure.scene.config.lighting.parameters(),
            noise_seed: seed as u32,
        };
        self.pass.render(&self.gpu, &self.geometry, &poses, &view)
    }

    /// Turns a rendered frame into the D405's output, with noise from `seed`.
    pub fn sensor_frame(
        &self,
        world: &SimWorld,
        raw: RawFrame,
        camera_pose: Isometry3<f64>,
        seed: u64,
    ) -> RgbdFrame {
        self.develop(
            &world.rig().config.camera,
            world.time(),
            raw,
            camera_pose,
            seed,
        )
    }

    fn develop(
        &self,
        config: &CameraConfig,
        stamp: f64,
        raw: RawFrame,
        camera_pose: Isometry3<f64>,
        seed: u64,
    ) -> RgbdFrame {
        let intrinsics = self.intrinsics();
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let depth = depth_stream(
            &raw.depth,
            intrinsics.width as usize,
            (config.min_depth, config.max_depth),
            config.depth_scale,
            &self.noise,
            &mut rng,
        );
        RgbdFrame {
            stamp,
            intrinsics,
            colour: raw.colour,
            depth,
            depth_scale: config.depth_scale,
            camera_pose,
            truth: Some(FrameTruth {
                class: raw.label.iter().map(|l| (l & 0xff) as u8).collect(),
                instance: raw.label.iter().map(|l| (l >> 8) as u16).collect(),
                depth: raw.depth,
            }),
        }
    }

    /// Captures the next frame of arm `arm`'s palm camera.
    pub fn capture(&mut self, world: &SimWorld, arm: usize) -> Result<RgbdFrame, RenderError> {
        self.capture_exposure(&Exposure::of_camera(world, arm)?, arm)
    }

    /// Captures the next frame of arm `arm`'s palm camera from a copy of the world taken
    /// before, so the world need not be held while the GPU draws.
    pub fn capture_exposure(
        &mut self,
        exposure: &Exposure,
        arm: usize,
    ) -> Result<RgbdFrame, RenderError> {
        let count = self.frames.get_mut(arm).ok_or(RenderError::NoCamera(arm))?;
        *count += 1;
        let seed = mix(&[self.scene_seed, arm as u64, *count]);
        let raw = self.draw(exposure, seed)?;
        Ok(self.develop(
            &exposure.rig.config.camera,
            exposure.time,
            raw,
            exposure.camera_pose,
            seed,
        ))
    }
}

/// What one frame is drawn from, copied out of the world: the rig and the plant row, every
/// arm's joints, every pepper's pose, the platform's position and the time.
pub struct Exposure {
    camera_pose: Isometry3<f64>,
    rig: Rig,
    scene: Scene,
    joints: Vec<Joints>,
    peppers: Vec<Isometry3<f64>>,
    platform: f64,
    time: f64,
}

impl Exposure {
    /// The world now, seen from `camera_pose` (optical frame, platform frame).
    pub fn of(world: &SimWorld, camera_pose: Isometry3<f64>) -> Self {
        Exposure {
            camera_pose,
            rig: world.rig().clone(),
            scene: world.scene().clone(),
            joints: world.joints(),
            peppers: (0..world.scene().peppers.len())
                .map(|i| world.pepper_pose(i))
                .collect(),
            platform: world.platform_state().position,
            time: world.time(),
        }
    }

    /// The world now, seen from arm `arm`'s palm camera.
    pub fn of_camera(world: &SimWorld, arm: usize) -> Result<Self, RenderError> {
        let pose = world.camera_pose(arm).ok_or(RenderError::NoCamera(arm))?;
        Ok(Exposure::of(world, pose))
    }
}
