// The overhead camera's one pass: instanced boxes and cylinders, Lambert
// lighting from one directional light plus ambient, in linear light; the
// sRGB render target encodes the result.

struct Frame {
    view_proj: mat4x4<f32>,
    // xyz: direction the light travels (normalised), w: directional intensity.
    light: vec4<f32>,
    // rgb: light colour × exposure × white balance, w: ambient intensity.
    tint: vec4<f32>,
    // rgb: the clear colour, linear light.
    background: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
};

struct InstanceIn {
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    // rgb: albedo (sRGB), w unused.
    @location(6) color: vec4<f32>,
    // xyz: the instance's scale (for normals), w unused.
    @location(7) scale: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) albedo: vec3<f32>,
};

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

@vertex
fn vs_main(v: VertexIn, i: InstanceIn) -> VertexOut {
    let model = mat4x4<f32>(i.m0, i.m1, i.m2, i.m3);
    var out: VertexOut;
    out.clip = frame.view_proj * model * vec4<f32>(v.position, 1.0);
    let rs = mat3x3<f32>(i.m0.xyz, i.m1.xyz, i.m2.xyz);
    out.normal = normalize(rs * (v.normal / (i.scale.xyz * i.scale.xyz)));
    out.albedo = srgb_to_linear(i.color.rgb);
    return out;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let diffuse = max(dot(n, -frame.light.xyz), 0.0) * frame.light.w;
    let lit = in.albedo * (frame.tint.w + diffuse) * frame.tint.rgb;
    return vec4<f32>(lit, 1.0);
}

// Clearing a scissored region of a kept frame: one triangle over the whole
// target in the clear colour, at the far plane.
@vertex
fn vs_fill(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 1.0, 1.0);
}

@fragment
fn fs_fill() -> @location(0) vec4<f32> {
    return vec4<f32>(frame.background.rgb, 1.0);
}
