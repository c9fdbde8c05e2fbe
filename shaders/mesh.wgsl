// Mesh shading for the offscreen renderer: per-vertex colour, a headlight (two-sided
// diffuse plus a little specular) and ambient light, alpha for transparent surfaces.
// The CPU twin is `shade_cpu` in src/render/renderer.rs.

// Keep in sync with `Globals` in src/render/renderer.rs.
struct Globals {
    view_proj: mat4x4<f32>,
    // Unit vector from the surface towards the light (the camera), world space.
    light_dir: vec4<f32>,
    // x: ambient, y: diffuse, z: specular, w: specular exponent.
    params: vec4<f32>,
}

@group(0) @binding(0) var<uniform> g: Globals;

struct VsIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
}

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec4<f32>,
}

@vertex
fn vs_main(v: VsIn) -> VsOut {
    var out: VsOut;
    out.clip = g.view_proj * vec4<f32>(v.position, 1.0);
    out.normal = v.normal;
    out.color = v.color;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let len = length(in.normal);
    var d = 1.0;
    if (len > 1e-6) {
        d = abs(dot(in.normal / len, g.light_dir.xyz));
    }
    let diffuse = g.params.x + g.params.y * d;
    let spec = g.params.z * pow(d, g.params.w);
    let rgb = min(in.color.rgb * diffuse + vec3<f32>(spec), vec3<f32>(1.0));
    return vec4<f32>(rgb, in.color.a);
}
