//! The camera render pass: pinhole projection from the D405 intrinsics, three colour targets
//! (sRGB colour, u32 label, f32 camera-z depth) plus a z-buffer, and the readback to the CPU.

use bytemuck::{Pod, Zeroable};
use nalgebra::{Isometry3, Matrix4, Vector3};
use vader_core::camera::Intrinsics;

use super::geometry::SceneGeometry;
use super::gpu::{Gpu, RenderError};
use vader_core::mesh::Vertex;
use vader_core::scene::LightParameters;

/// Nearest rendered distance, m (the D405 sees nothing closer than 7 cm anyway).
const NEAR: f64 = 0.01;
/// Farthest rendered distance, m.
const FAR: f64 = 8.0;

const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const LABEL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
const ZBUFFER_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Where the camera is and how the scene is lit for one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Optical frame (z forward, x right, y down) in the platform frame.
    pub camera_pose: Isometry3<f64>,
    /// The key and ambient light, background, exposure and noise this frame is rendered with.
    pub light: LightParameters,
    /// Seed of this frame's colour noise.
    pub noise_seed: u32,
}

/// One rendered frame before the sensor model.
#[derive(Debug, Clone, PartialEq)]
pub struct RawFrame {
    /// Colour, sRGB, RGB interleaved.
    pub colour: Vec<u8>,
    /// Label per pixel: class in the low 8 bits, pepper instance above.
    pub label: Vec<u32>,
    /// Camera-z depth per pixel, m; 0 where nothing was hit.
    pub depth: Vec<f32>,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct CameraUniform {
    view_projection: [f32; 16],
    eye: [f32; 4],
    forward: [f32; 4],
    to_light: [f32; 4],
    light: [f32; 4],
    ambient: [f32; 4],
    noise: [u32; 4],
}

/// Platform frame -> clip space for a pinhole camera at `pose` (optical frame). Pixel centres sit
/// at integer (u, v) as in OpenCV; wgpu puts them at half-integers, hence the 0.5 shift.
pub fn view_projection(intrinsics: &Intrinsics, pose: &Isometry3<f64>) -> Matrix4<f64> {
    let (w, h) = (intrinsics.width as f64, intrinsics.height as f64);
    let (fx, fy) = (intrinsics.fx, intrinsics.fy);
    let (cx, cy) = (intrinsics.cx + 0.5, intrinsics.cy + 0.5);
    #[rustfmt::skip]
    let projection = Matrix4::new(
        2.0 * fx / w, 0.0, 2.0 * cx / w - 1.0, 0.0,
        0.0, -2.0 * fy / h, 1.0 - 2.0 * cy / h, 0.0,
        0.0, 0.0, FAR / (FAR - NEAR), -FAR * NEAR / (FAR - NEAR),
        0.0, 0.0, 1.0, 0.0,
    );
    projection * pose.inverse().to_homogeneous()
}

struct Target {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    readback: wgpu::Buffer,
}

/// Bytes per row of a readback, padded to wgpu's copy alignment.
fn padded_row(width: u32) -> u32 {
    let unpadded = width * 4;
    unpadded.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// A frame-sized 2-D texture.
fn frame_texture(
    gpu: &Gpu,
    intrinsics: &Intrinsics,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
    name: &str,
) -> wgpu::Texture {
    gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(name),
        size: wgpu::Extent3d {
            width: intrinsics.width,
            height: intrinsics.height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

fn target(gpu: &Gpu, intrinsics: &Intrinsics, format: wgpu::TextureFormat, name: &str) -> Target {
    let texture = frame_texture(
        gpu,
        intrinsics,
        format,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        name,
    );
    let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
    let readback = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(name),
        size: (padded_row(intrinsics.width) * intrinsics.height) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    Target {
        texture,
        view,
        readback,
    }
}

/// The pipeline, targets and buffers of one camera resolution.
pub struct CameraPass {
    intrinsics: Intrinsics,
    pipeline: wgpu::RenderPipeline,
    uniform: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    colour: Target,
    label: Target,
    depth: Target,
    zbuffer: wgpu::TextureView,
    instances: wgpu::Buffer,
    instance_capacity: usize,
}

const INSTANCE_SIZE: u64 = 64;

fn instance_buffer(gpu: &Gpu, capacity: usize) -> wgpu::Buffer {
    gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("sim instances"),
        size: capacity as u64 * INSTANCE_SIZE,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl CameraPass {
    /// Builds the pipeline and targets for frames of `intrinsics`' size.
    pub fn new(gpu: &Gpu, intrinsics: Intrinsics) -> CameraPass {
        let device = &gpu.device;
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("sim_camera.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                include_str!("../../../../shaders/sim_camera.wgsl").into(),
            ),
        });
        let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sim camera"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sim camera"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let vertex_attributes =
            wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Unorm8x4, 3 => Uint32];
        let instance_attributes = wgpu::vertex_attr_array![4 => Float32x4, 5 => Float32x4, 6 => Float32x4, 7 => Float32x4];
        let colour_target = |format| {
            Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })
        };
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("sim camera"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[
                    Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &vertex_attributes,
                    }),
                    Some(wgpu::VertexBufferLayout {
                        array_stride: INSTANCE_SIZE,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &instance_attributes,
                    }),
                ],
            },
            primitive: wgpu::PrimitiveState {
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: ZBUFFER_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[
                    colour_target(COLOUR_FORMAT),
                    colour_target(LABEL_FORMAT),
                    colour_target(DEPTH_FORMAT),
                ],
            }),
            multiview_mask: None,
            cache: None,
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sim camera uniform"),
            size: std::mem::size_of::<CameraUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("sim camera"),
            layout: &bind_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let zbuffer = frame_texture(
            gpu,
            &intrinsics,
            ZBUFFER_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
            "sim zbuffer",
        )
        .create_view(&wgpu::TextureViewDescriptor::default());
        CameraPass {
            intrinsics,
            pipeline,
            uniform,
            bind_group,
            colour: target(gpu, &intrinsics, COLOUR_FORMAT, "sim colour"),
            label: target(gpu, &intrinsics, LABEL_FORMAT, "sim label"),
            depth: target(gpu, &intrinsics, DEPTH_FORMAT, "sim depth"),
            zbuffer,
            instances: instance_buffer(gpu, 64),
            instance_capacity: 64,
        }
    }

    /// The frame size and pinhole model.
    pub fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    /// Renders `geometry` with one pose per object and reads the frame back.
    pub fn render(
        &mut self,
        gpu: &Gpu,
        geometry: &SceneGeometry,
        poses: &[Isometry3<f64>],
        view: &View,
    ) -> Result<RawFrame, RenderError> {
        assert_eq!(poses.len(), geometry.object_count(), "one pose per object");
        if poses.len() > self.instance_capacity {
            self.instance_capacity = poses.len().next_power_of_two();
            self.instances = instance_buffer(gpu, self.instance_capacity);
        }
        let matrices: Vec<[f32; 16]> = poses
            .iter()
            .map(|p| {
                let m = p.to_homogeneous();
                std::array::from_fn(|i| m.as_slice()[i] as f32)
            })
            .collect();
        gpu.queue
            .write_buffer(&self.instances, 0, bytemuck::cast_slice(&matrices));
        gpu.queue.write_buffer(
            &self.uniform,
            0,
            bytemuck::bytes_of(&self.uniform_for(view)),
        );

        let mut encoder = gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("sim camera"),
            });
        {
            let bg = view.light.background;
            fn clear(
                view: &wgpu::TextureView,
                colour: wgpu::Color,
            ) -> Option<wgpu::RenderPassColorAttachment<'_>> {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(colour),
                        store: wgpu::StoreOp::Store,
                    },
                })
            }
            let background = wgpu::Color {
                r: bg[0] as f64,
                g: bg[1] as f64,
                b: bg[2] as f64,
                a: 1.0,
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("sim camera"),
                color_attachments: &[
                    clear(&self.colour.view, background),
                    clear(&self.label.view, wgpu::Color::TRANSPARENT),
                    clear(&self.depth.view, wgpu::Color::TRANSPARENT),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.zbuffer,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_vertex_buffer(0, geometry.vertices.slice(..));
            pass.set_vertex_buffer(1, self.instances.slice(..));
            pass.set_index_buffer(geometry.indices.slice(..), wgpu::IndexFormat::Uint32);
            for i in 0..geometry.object_count() {
                pass.draw_indexed(geometry.object_indices(i), 0, i as u32..i as u32 + 1);
            }
        }
        let size = wgpu::Extent3d {
            width: self.intrinsics.width,
            height: self.intrinsics.height,
            depth_or_array_layers: 1,
        };
        for t in [&self.colour, &self.label, &self.depth] {
            encoder.copy_texture_to_buffer(
                t.texture.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: &t.readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(padded_row(self.intrinsics.width)),
                        rows_per_image: None,
                    },
                },
                size,
            );
        }
        gpu.queue.submit([encoder.finish()]);
        for t in [&self.colour, &self.label, &self.depth] {
            t.readback.map_async(wgpu::MapMode::Read, .., |_| {});
        }
        gpu.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let colour_rgba = self.read(&self.colour)?;
        let label = self.read(&self.label)?;
        let depth = self.read(&self.depth)?;
        let colour = colour_rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        Ok(RawFrame {
            colour,
            label: bytemuck::pod_collect_to_vec(&label),
            depth: bytemuck::pod_collect_to_vec(&depth),
        })
    }

    /// Copies a mapped readback without its row padding, then unmaps it.
    fn read(&self, target: &Target) -> Result<Vec<u8>, RenderError> {
        let row = (self.intrinsics.width * 4) as usize;
        let padded = padded_row(self.intrinsics.width) as usize;
        let mut out = Vec::with_capacity(row * self.intrinsics.height as usize);
        {
            let mapped = target
                .readback
                .get_mapped_range(..)
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            for r in 0..self.intrinsics.height as usize {
                out.extend_from_slice(&mapped[r * padded..r * padded + row]);
            }
        }
        target.readback.unmap();
        Ok(out)
    }

    fn uniform_for(&self, view: &View) -> CameraUniform {
        let vp = view_projection(&self.intrinsics, &view.camera_pose);
        let eye = view.camera_pose.translation.vector;
        let forward = view.camera_pose.rotation * Vector3::z();
        let l = view.light;
        let to_light = Vector3::from(l.direction_to_light.map(|v| v as f64)).normalize();
        CameraUniform {
            view_projection: std::array::from_fn(|i| vp.as_slice()[i] as f32),
            eye: [eye.x as f32, eye.y as f32, eye.z as f32, 0.0],
            forward: [forward.x as f32, forward.y as f32, forward.z as f32, 0.0],
            to_light: [to_light.x as f32, to_light.y as f32, to_light.z as f32, 0.0],
            light: [l.light[0], l.light[1], l.light[2], l.exposure],
            ambient: [l.ambient[0], l.ambient[1], l.ambient[2], l.colour_noise],
            noise: [view.noise_seed, self.intrinsics.width, 0, 0],
        }
    }
}
