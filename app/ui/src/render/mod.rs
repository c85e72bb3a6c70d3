//! The 3D view's wgpu renderer, run inside egui's frame through an `egui_wgpu` paint callback:
//! the scene is drawn offscreen (colour and depth at the view's pixel size), then copied into
//! egui's pass, so the view needs nothing from egui's own pass (no depth buffer, any format).
//! Geometry is uploaded only when its revision changes; each frame writes the camera and the
//! object poses.

mod pipelines;

use std::ops::Range;
use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use nalgebra::{Isometry3, Matrix4, Point3};
use vader_core::mesh::{MeshBuilder, Vertex};
use wgpu::util::DeviceExt;

use pipelines::Pipelines;

/// One coloured vertex of a line or a point, platform frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct ColourVertex {
    /// Position, m.
    pub position: [f32; 3],
    /// Linear RGBA, 8 bits per channel.
    pub colour: [u8; 4],
}

impl ColourVertex {
    /// A vertex at `p` with linear colour `c` (0..1).
    pub fn new(p: &Point3<f64>, c: [f32; 3]) -> Self {
        let byte = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        ColourVertex {
            position: [p.x as f32, p.y as f32, p.z as f32],
            colour: [byte(c[0]), byte(c[1]), byte(c[2]), 255],
        }
    }
}

/// One object's pose and tint.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Instance {
    /// Column-major pose matrix.
    pub model: [f32; 16],
    /// RGB factor and alpha.
    pub tint: [f32; 4],
}

impl Instance {
    /// `pose` with `tint`.
    pub fn new(pose: &Isometry3<f64>, tint: [f32; 4]) -> Self {
        let m = pose.to_homogeneous();
        Instance {
            model: std::array::from_fn(|i| m.as_slice()[i] as f32),
            tint,
        }
    }
}

/// Triangle meshes cut into objects that each take one [`Instance`]; translucent objects are
/// drawn last, over the rest.
#[derive(Debug, Clone, Default)]
pub struct Meshes {
    /// What changed when this is bumped.
    pub revision: u64,
    /// Every object's triangles.
    pub mesh: MeshBuilder,
    /// Each object's index range.
    pub objects: Vec<Range<u32>>,
}

impl Meshes {
    /// Appends `mesh` as the next object.
    pub fn add(&mut self, mesh: &MeshBuilder) {
        let start = self.mesh.indices.len() as u32;
        self.mesh.append(mesh);
        self.objects.push(start..self.mesh.indices.len() as u32);
    }
}

/// Lines and points, platform frame.
#[derive(Debug, Clone, Default)]
pub struct Overlay {
    /// What changed when this is bumped.
    pub revision: u64,
    /// Line segments, two vertices each.
    pub lines: Vec<ColourVertex>,
    /// Point cloud points.
    pub points: Vec<ColourVertex>,
}

/// Everything one frame of the view draws.
#[derive(Clone)]
pub struct Frame {
    /// Platform frame to clip space.
    pub view_projection: Matrix4<f32>,
    /// Eye position, platform frame.
    pub eye: Point3<f32>,
    /// Point diameter, pixels.
    pub point_size: f32,
    /// The meshes.
    pub meshes: Arc<Meshes>,
    /// One instance per object of `meshes`.
    pub instances: Vec<Instance>,
    /// Lines and points.
    pub overlay: Arc<Overlay>,
    /// Background, linear RGB.
    pub background: [f32; 3],
    /// The view's size, points.
    pub rect_points: [f32; 2],
}

/// The callback egui runs for the view's rectangle.
pub struct SceneCallback {
    frame: Frame,
}

impl SceneCallback {
    /// A callback drawing `frame`.
    pub fn new(frame: Frame) -> Self {
        SceneCallback { frame }
    }
}

/// A GPU buffer that grows to what it must hold.
struct Growable {
    buffer: wgpu::Buffer,
    capacity: u64,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl Growable {
    fn new(device: &wgpu::Device, label: &'static str, usage: wgpu::BufferUsages) -> Self {
        let capacity = 1024;
        Growable {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: capacity,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            capacity,
            usage,
            label,
        }
    }

    fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8]) {
        let size = bytes.len() as u64;
        if size > self.capacity {
            self.capacity = size.next_power_of_two();
            self.buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(self.label),
                contents: &{
                    let mut padded = bytes.to_vec();
                    padded.resize(self.capacity as usize, 0);
                    padded
                },
                usage: self.usage | wgpu::BufferUsages::COPY_DST,
            });
        } else if size > 0 {
            queue.write_buffer(&self.buffer, 0, bytes);
        }
    }
}

/// The offscreen colour and depth targets at one size.
struct Target {
    size: [u32; 2],
    colour: wgpu::TextureView,
    depth: wgpu::TextureView,
    blit: wgpu::BindGroup,
}

/// The renderer's GPU state, kept in egui's callback resources.
pub struct SceneRenderer {
    pipelines: Pipelines,
    uniform: wgpu::Buffer,
    view_group: wgpu::BindGroup,
    vertices: Growable,
    indices: Growable,
    instances: Growable,
    lines: Growable,
    points: Growable,
    uploaded: (Option<u64>, Option<u64>),
    objects: Vec<Range<u32>>,
    counts: (u32, u32),
    target: Option<Target>,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    view_projection: [f32; 16],
    eye: [f32; 4],
    viewport: [f32; 4],
}

impl SceneRenderer {
    /// The pipelines for egui's target `format`.
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let pipelines = Pipelines::new(device, format);
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("console view"),
            size: std::mem::size_of::<ViewUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let view_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("console view"),
            layout: &pipelines.view_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let vertex = wgpu::BufferUsages::VERTEX;
        SceneRenderer {
            pipelines,
            uniform,
            view_group,
            vertices: Growable::new(device, "console vertices", vertex),
            indices: Growable::new(device, "console indices", wgpu::BufferUsages::INDEX),
            instances: Growable::new(device, "console instances", vertex),
            lines: Growable::new(device, "console lines", vertex),
            points: Growable::new(device, "console points", vertex),
            uploaded: (None, None),
            objects: Vec::new(),
            counts: (0, 0),
            target: None,
        }
    }

    fn target(&mut self, device: &wgpu::Device, size: [u32; 2]) -> &Target {
        if self.target.as_ref().is_none_or(|t| t.size != size) {
            let texture = |format, usage, label| {
                device
                    .create_texture(&wgpu::TextureDescriptor {
                        label: Some(label),
                        size: wgpu::Extent3d {
                            width: size[0],
                            height: size[1],
                            depth_or_array_layers: 1,
                        },
                        mip_level_count: 1,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format,
                        usage,
                        view_formats: &[],
                    })
                    .create_view(&wgpu::TextureViewDescriptor::default())
            };
            let colour = texture(
                pipelines::OFFSCREEN_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                "console colour",
            );
            let depth = texture(
                pipelines::DEPTH_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
                "console depth",
            );
            let blit = self.pipelines.blit_group(device, &colour);
            self.target = Some(Target {
                size,
                colour,
                depth,
                blit,
            });
        }
        self.target.as_ref().expect("made above")
    }

    /// Draws the opaque objects, or the translucent ones (alpha below 1; alpha 0 hides one).
    fn draw_objects(&self, pass: &mut wgpu::RenderPass<'_>, frame: &Frame, translucent: bool) {
        let objects = self.objects.len().min(frame.instances.len());
        if objects == 0 {
            return;
        }
        pass.set_pipeline(if translucent {
            &self.pipelines.translucent
        } else {
            &self.pipelines.opaque
        });
        pass.set_vertex_buffer(0, self.vertices.buffer.slice(..));
        pass.set_vertex_buffer(1, self.instances.buffer.slice(..));
        pass.set_index_buffer(self.indices.buffer.slice(..), wgpu::IndexFormat::Uint32);
        for (i, instance) in frame.instances.iter().enumerate().take(objects) {
            let alpha = instance.tint[3];
            if alpha > 0.0 && (alpha < 1.0) == translucent {
                pass.draw_indexed(self.objects[i].clone(), 0, i as u32..i as u32 + 1);
            }
        }
    }

    fn upload(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, frame: &Frame) {
        if self.uploaded.0 != Some(frame.meshes.revision) {
            let m = &frame.meshes;
            self.vertices.write(
                device,
                queue,
                bytemuck::cast_slice::<Vertex, u8>(&m.mesh.vertices),
            );
            self.indices
                .write(device, queue, bytemuck::cast_slice(&m.mesh.indices));
            self.objects = m.objects.clone();
            self.uploaded.0 = Some(m.revision);
        }
        if self.uploaded.1 != Some(frame.overlay.revision) {
            let o = &frame.overlay;
            self.lines
                .write(device, queue, bytemuck::cast_slice(&o.lines));
            self.points
                .write(device, queue, bytemuck::cast_slice(&o.points));
            self.counts = (o.lines.len() as u32, o.points.len() as u32);
            self.uploaded.1 = Some(o.revision);
        }
        self.instances
            .write(device, queue, bytemuck::cast_slice(&frame.instances));
    }
}

impl egui_wgpu::CallbackTrait for SceneCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen: &egui_wgpu::ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(renderer) = resources.get_mut::<SceneRenderer>() else {
            return Vec::new();
        };
        let frame = &self.frame;
        renderer.upload(device, queue, frame);
        let size = [
            ((frame.rect_points[0] * screen.pixels_per_point).round() as u32).max(1),
            ((frame.rect_points[1] * screen.pixels_per_point).round() as u32).max(1),
        ];
        let uniform = ViewUniform {
            view_projection: frame
                .view_projection
                .as_slice()
                .try_into()
                .unwrap_or([0.0; 16]),
            eye: [frame.eye.x, frame.eye.y, frame.eye.z, 1.0],
            viewport: [size[0] as f32, size[1] as f32, frame.point_size, 0.0],
        };
        queue.write_buffer(&renderer.uniform, 0, bytemuck::bytes_of(&uniform));
        renderer.target(device, size);
        let renderer = &*renderer;
        let target = renderer.target.as_ref().expect("made above");
        let [r, g, b] = frame.background.map(|c| c.powf(1.0 / 2.2) as f64);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("console 3D view"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target.colour,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target.depth,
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
        pass.set_bind_group(0, &renderer.view_group, &[]);
        renderer.draw_objects(&mut pass, frame, false);
        let (lines, points) = renderer.counts;
        if lines > 0 {
            pass.set_pipeline(&renderer.pipelines.lines);
            pass.set_vertex_buffer(0, renderer.lines.buffer.slice(..));
            pass.draw(0..lines, 0..1);
        }
        if points > 0 {
            pass.set_pipeline(&renderer.pipelines.points);
            pass.set_vertex_buffer(0, renderer.points.buffer.slice(..));
            pass.draw(0..6, 0..points);
        }
        renderer.draw_objects(&mut pass, frame, true);
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        let Some(renderer) = resources.get::<SceneRenderer>() else {
            return;
        };
        let Some(target) = &renderer.target else {
            return;
        };
        pass.set_pipeline(&renderer.pipelines.blit);
        pass.set_bind_group(0, &target.blit, &[]);
        pass.draw(0..3, 0..1);
    }
}
