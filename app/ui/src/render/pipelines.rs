//! The 3D view's render pipelines, all from shaders/console_scene.wgsl.

use vader_core::mesh::Vertex;

use super::{ColourVertex, Instance};

/// The offscreen colour target: gamma-encoded RGBA, as egui draws.
pub const OFFSCREEN_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// The offscreen depth buffer.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Every pipeline and layout the view uses.
pub struct Pipelines {
    /// The view uniform's layout.
    pub view_layout: wgpu::BindGroupLayout,
    blit_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// Lit meshes that write depth.
    pub opaque: wgpu::RenderPipeline,
    /// Lit meshes blended over the rest, not writing depth.
    pub translucent: wgpu::RenderPipeline,
    /// Line segments.
    pub lines: wgpu::RenderPipeline,
    /// Round points, one instance each.
    pub points: wgpu::RenderPipeline,
    /// The copy into egui's pass.
    pub blit: wgpu::RenderPipeline,
}

const MESH_ATTRIBUTES: [wgpu::VertexAttribute; 4] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Unorm8x4, 3 => Uint32];
const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 5] = wgpu::vertex_attr_array![
    4 => Float32x4, 5 => Float32x4, 6 => Float32x4, 7 => Float32x4, 8 => Float32x4
];
const COLOUR_ATTRIBUTES: [wgpu::VertexAttribute; 2] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4];

/// How one pipeline differs from the others.
struct Variant<'a> {
    label: &'static str,
    vertex: &'static str,
    fragment: &'static str,
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    topology: wgpu::PrimitiveTopology,
    depth_write: bool,
    blend: Option<wgpu::BlendState>,
}

impl Pipelines {
    /// Compiles the shader and builds the pipelines for egui's target `format`.
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("console_scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                include_str!("../../../../shaders/console_scene.wgsl").into(),
            ),
        });
        let view_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("console view"),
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
        let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("console blit"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("console blit"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let scene_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("console scene"),
            bind_group_layouts: &[Some(&view_layout)],
            immediate_size: 0,
        });
        let blit_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("console blit"),
            bind_group_layouts: &[Some(&blit_layout)],
            immediate_size: 0,
        });
        let mesh_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &MESH_ATTRIBUTES,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Instance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &INSTANCE_ATTRIBUTES,
            }),
        ];
        let colour_buffer = |step_mode| {
            [Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<ColourVertex>() as u64,
                step_mode,
                attributes: &COLOUR_ATTRIBUTES,
            })]
        };
        let line_buffers = colour_buffer(wgpu::VertexStepMode::Vertex);
        let point_buffers = colour_buffer(wgpu::VertexStepMode::Instance);
        let scene = |v: Variant| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(v.label),
                layout: Some(&scene_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(v.vertex),
                    compilation_options: Default::default(),
                    buffers: v.buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology: v.topology,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(v.depth_write),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(v.fragment),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: OFFSCREEN_FORMAT,
                        blend: v.blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let triangles = wgpu::PrimitiveTopology::TriangleList;
        let opaque = scene(Variant {
            label: "console meshes",
            vertex: "vs_mesh",
            fragment: "fs_mesh",
            buffers: &mesh_buffers,
            topology: triangles,
            depth_write: true,
            blend: None,
        });
        let translucent = scene(Variant {
            label: "console translucent meshes",
            vertex: "vs_mesh",
            fragment: "fs_mesh",
            buffers: &mesh_buffers,
            topology: triangles,
            depth_write: false,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
        });
        let lines = scene(Variant {
            label: "console lines",
            vertex: "vs_line",
            fragment: "fs_flat",
            buffers: &line_buffers,
            topology: wgpu::PrimitiveTopology::LineList,
            depth_write: true,
            blend: None,
        });
        let points = scene(Variant {
            label: "console points",
            vertex: "vs_point",
            fragment: "fs_point",
            buffers: &point_buffers,
            topology: triangles,
            depth_write: true,
            blend: None,
        });
        let blit = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("console blit"),
            layout: Some(&blit_pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_blit"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some(if format.is_srgb() {
                    "fs_blit_srgb"
                } else {
                    "fs_blit"
                }),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        Pipelines {
            view_layout,
            blit_layout,
            sampler,
            opaque,
            translucent,
            lines,
            points,
            blit,
        }
    }

    /// The copy's bind group for the offscreen `colour` target.
    pub fn blit_group(&self, device: &wgpu::Device, colour: &wgpu::TextureView) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("console blit"),
            layout: &self.blit_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(colour),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
            ],
        })
    }
}
