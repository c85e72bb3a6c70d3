// The simulated palm camera: one pass writes colour (sRGB), the pixel's label (class and pepper
// instance) and its true camera-frame depth, for the D405 model to add noise to on the CPU.

struct Camera {
    // Platform frame -> clip space (pinhole intrinsics, optical frame z forward).
    view_projection: mat4x4<f32>,
    // Optical centre in the platform frame (w unused).
    eye: vec4<f32>,
    // Optical axis (camera z) in the platform frame (w unused).
    forward: vec4<f32>,
    // Unit direction towards the key light (w unused).
    to_light: vec4<f32>,
    // Key light colour x intensity (w: exposure).
    light: vec4<f32>,
    // Ambient light (w: colour noise standard deviation).
    ambient: vec4<f32>,
    // x: noise seed, y: image width, z, w unused.
    noise: vec4<u32>,
};

@group(0) @binding(0) var<uniform> camera: Camera;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
    @location(3) label: u32,
    // The object's pose, one column per attribute.
    @location(4) model0: vec4<f32>,
    @location(5) model1: vec4<f32>,
    @location(6) model2: vec4<f32>,
    @location(7) model3: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
    @location(3) @interpolate(flat) label: u32,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let model = mat4x4<f32>(v.model0, v.model1, v.model2, v.model3);
    let world = model * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    out.clip = camera.view_projection * world;
    out.world = world.xyz;
    // Poses are rigid, so the rotation part transforms normals too.
    out.normal = (model * vec4<f32>(v.normal, 0.0)).xyz;
    out.colour = v.colour;
    out.label = v.label;
    return out;
}

struct FragmentOut {
    @location(0) colour: vec4<f32>,
    @location(1) label: u32,
    @location(2) depth: f32,
};

// PCG hash: a well-mixed 32-bit value per pixel and seed.
fn hash(x: u32) -> u32 {
    let state = x * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn uniform01(x: u32) -> f32 {
    return f32(hash(x) >> 8u) / 16777216.0;
}

const CLASS_PEPPER: u32 = 1u;

@fragment
fn fs_main(in: VertexOut) -> FragmentOut {
    let pixel = in.clip;
    let to_eye = normalize(camera.eye.xyz - in.world);
    var n = normalize(in.normal);
    // Leaves are drawn from both sides: light the side facing the camera.
    if (dot(n, to_eye) < 0.0) {
        n = -n;
    }
    let to_light = camera.to_light.xyz;
    let diffuse = max(dot(n, to_light), 0.0);
    var lit = in.colour.rgb * (camera.ambient.rgb + camera.light.rgb * diffuse);
    // Waxy pepper skin: a Blinn-Phong highlight.
    if ((in.label & 0xffu) == CLASS_PEPPER) {
        let half_vector = normalize(to_light + to_eye);
        lit += camera.light.rgb * 0.35 * pow(max(dot(n, half_vector), 0.0), 40.0);
    }
    lit *= camera.light.w;
    // Sensor noise: a sum of three uniforms approximates a Gaussian (variance 1/4 per unit).
    let index = u32(pixel.y) * camera.noise.y + u32(pixel.x);
    let seed = camera.noise.x ^ (index * 3u);
    let gaussian = (uniform01(seed) + uniform01(seed + 1u) + uniform01(seed + 2u) - 1.5) * 2.0;
    lit += vec3<f32>(gaussian * camera.ambient.w);

    var out: FragmentOut;
    out.colour = vec4<f32>(clamp(lit, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
    out.label = in.label;
    out.depth = dot(in.world - camera.eye.xyz, camera.forward.xyz);
    return out;
}
