// The console's 3D view: lit meshes (arms, plants, peppers, fitted shapes), lines (paths, frames,
// the wall and the workspace box) and round points (point clouds), drawn offscreen, then copied
// into egui's pass by a full-screen triangle.

struct View {
    // Platform frame -> clip space.
    view_projection: mat4x4<f32>,
    // Eye position, platform frame (w unused).
    eye: vec4<f32>,
    // x, y: target size in pixels; z: point diameter in pixels; w unused.
    viewport: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;

// Colours are written gamma-encoded (sRGB curve), as egui's own target expects.
fn encode(linear: vec3<f32>) -> vec3<f32> {
    return pow(clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0)), vec3<f32>(1.0 / 2.2));
}

struct MeshIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
    @location(3) label: u32,
    // The object's pose, one column per attribute, and its tint (rgb factor, alpha).
    @location(4) model0: vec4<f32>,
    @location(5) model1: vec4<f32>,
    @location(6) model2: vec4<f32>,
    @location(7) model3: vec4<f32>,
    @location(8) tint: vec4<f32>,
};

struct MeshOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
};

@vertex
fn vs_mesh(v: MeshIn) -> MeshOut {
    let model = mat4x4<f32>(v.model0, v.model1, v.model2, v.model3);
    let world = model * vec4<f32>(v.position, 1.0);
    var out: MeshOut;
    out.clip = view.view_projection * world;
    out.world = world.xyz;
    out.normal = (model * vec4<f32>(v.normal, 0.0)).xyz;
    out.colour = vec4<f32>(v.colour.rgb * v.tint.rgb, v.tint.a);
    return out;
}

@fragment
fn fs_mesh(in: MeshOut) -> @location(0) vec4<f32> {
    // A headlight with a little sky from above: every visible face is lit, shapes read clearly.
    let to_eye = normalize(view.eye.xyz - in.world);
    var n = normalize(in.normal);
    if (dot(n, to_eye) < 0.0) {
        n = -n;
    }
    let key = max(dot(n, to_eye), 0.0);
    let sky = 0.5 + 0.5 * n.z;
    let light = 0.25 + 0.6 * key + 0.2 * sky;
    return vec4<f32>(encode(in.colour.rgb * light), in.colour.a);
}

struct LineIn {
    @location(0) position: vec3<f32>,
    @location(1) colour: vec4<f32>,
};

struct FlatOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
    @location(1) corner: vec2<f32>,
};

@vertex
fn vs_line(v: LineIn) -> FlatOut {
    var out: FlatOut;
    out.clip = view.view_projection * vec4<f32>(v.position, 1.0);
    out.colour = v.colour;
    out.corner = vec2<f32>(0.0, 0.0);
    return out;
}

@fragment
fn fs_flat(in: FlatOut) -> @location(0) vec4<f32> {
    return vec4<f32>(encode(in.colour.rgb), in.colour.a);
}

// Points: one instance per point, six vertices making a screen-facing square, cut round below.
@vertex
fn vs_point(@builtin(vertex_index) index: u32, p: LineIn) -> FlatOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let corner = corners[index];
    var clip = view.view_projection * vec4<f32>(p.position, 1.0);
    let radius = 0.5 * view.viewport.z;
    clip = vec4<f32>(clip.xy + corner * radius * 2.0 / view.viewport.xy * clip.w, clip.zw);
    var out: FlatOut;
    out.clip = clip;
    out.colour = p.colour;
    out.corner = corner;
    return out;
}

@fragment
fn fs_point(in: FlatOut) -> @location(0) vec4<f32> {
    if (dot(in.corner, in.corner) > 1.0) {
        discard;
    }
    return vec4<f32>(encode(in.colour.rgb), 1.0);
}

// The copy into egui's pass.
@group(0) @binding(1) var frame: texture_2d<f32>;
@group(0) @binding(2) var frame_sampler: sampler;

struct BlitOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_blit(@builtin(vertex_index) index: u32) -> BlitOut {
    let uv = vec2<f32>(f32((index << 1u) & 2u), f32(index & 2u));
    var out: BlitOut;
    out.clip = vec4<f32>(uv * vec2<f32>(2.0, -2.0) + vec2<f32>(-1.0, 1.0), 0.0, 1.0);
    out.uv = uv;
    return out;
}

// For a gamma-space target (egui's usual): the frame as drawn.
@fragment
fn fs_blit(in: BlitOut) -> @location(0) vec4<f32> {
    return textureSample(frame, frame_sampler, in.uv);
}

// For an sRGB target, which encodes on write: decode first.
@fragment
fn fs_blit_srgb(in: BlitOut) -> @location(0) vec4<f32> {
    let c = textureSample(frame, frame_sampler, in.uv);
    return vec4<f32>(pow(c.rgb, vec3<f32>(2.2)), c.a);
}
