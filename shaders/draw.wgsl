// Step 6 of the frame: the one indexed draw of the frame vertex buffer (and, before it, the ground),
// shaded as crowd-cpu's rasterizer shades (crowd_cpu::raster, shade.rs): Lambert plus ambient, base
// colour from the material's colour or texture times the instance tint, flat-shaded triangles lit by
// their geometric normal, back faces of double-sided materials lit from behind, back faces of
// single-sided ones (and of the ground) discarded (the pipeline culls nothing, as the CPU decides
// facing per triangle), per-triangle values from the provoking (first) vertex.

@group(0) @binding(0) var<uniform> frame: FrameUniform;
@group(0) @binding(1) var<storage, read> materials: array<MaterialRecord>;
@group(0) @binding(2) var<storage, read> plan: array<PlannedInstance>;
@group(0) @binding(3) var<storage, read> instances: array<InstanceRecord>;
// every character's base-colour texture, one layer each, all of one size (Rgba8Unorm: sRGB-encoded
// bytes, decoded here by texel_linear exactly as the CPU's table is made)
@group(0) @binding(4) var textures: texture_2d_array<f32>;
@group(0) @binding(5) var<storage, read> characters: array<CharacterRecord>;
// sRGB decision thresholds (crowd_cpu::raster::shade's encoder): byte b is the nearest code for
// linear values from thresholds[b] = decode((b - 0.5) / 255) (computed in f64) up to the next
@group(0) @binding(6) var<uniform> srgb_thresholds: array<vec4<f32>, 64>;

const VERTEX_FLAT: u32 = 1u;
const VERTEX_GROUND: u32 = 2u;
const GROUND_ID: u32 = 0xfffffffeu;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) slot: u32,
    @location(2) normal: vec3<f32>,
    @location(3) material: u32,
    @location(4) uv: vec2<f32>,
    @location(5) flags: u32,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    // material colour times tint (rgb), and 1 when a texture applies (a)
    @location(3) @interpolate(flat) color: vec4<f32>,
    // x: texture layer, y: wrap u, z: wrap v, w: flags | double-sided << 8
    @location(4) @interpolate(flat) info: vec4<u32>,
    // the slot, or GROUND_ID
    @location(5) @interpolate(flat) id: u32,
    // the instance tint (for textured materials the texel is multiplied in before it)
    @location(6) @interpolate(flat) tint: vec4<f32>,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = frame.view_proj * vec4<f32>(v.position, 1.0);
    out.position = v.position;
    out.normal = v.normal;
    out.uv = v.uv;
    if (v.flags & VERTEX_GROUND) != 0u || v.slot == GROUND_ID {
        out.color = vec4<f32>(0.0);
        out.info = vec4<u32>(0u, 0u, 0u, VERTEX_GROUND);
        out.id = GROUND_ID;
        out.tint = vec4<f32>(1.0);
        return out;
    }
    var tint = vec4<f32>(1.0);
    var fraction = 1.0;
    if v.slot < arrayLength(&plan) {
        let e = plan[v.slot];
        if e.id < arrayLength(&instances) {
            let inst = instances[e.id];
            tint = inst.tint;
            let ch = characters[min(inst.character, arrayLength(&characters) - 1u)];
            fraction = f32(e.n) / f32(max(ch.vertex_count, 1u));
        }
    }
    out.id = v.slot;
    if frame.debug_lod != 0u {
        // TintMode::Replace: the level's colour replaces material and texture (still lit)
        out.color = vec4<f32>(lod_color(fraction).rgb, 0.0);
        let dm = materials[min(v.material, arrayLength(&materials) - 1u)];
        out.info = vec4<u32>(0u, 0u, 0u, (v.flags & 0xffu) | (min(dm.double_sided, 1u) << 8u));
        out.tint = vec4<f32>(1.0);
        return out;
    }
    let m = materials[min(v.material, arrayLength(&materials) - 1u)];
    let textured = m.texture_layer >= 0;
    out.color = vec4<f32>(m.base_color.rgb, select(0.0, 1.0, textured));
    out.info = vec4<u32>(u32(max(m.texture_layer, 0)), m.wrap_u, m.wrap_v,
                         (v.flags & 0xffu) | (min(m.double_sided, 1u) << 8u));
    out.tint = tint;
    return out;
}

// crowd_cpu::frame::lod_color: blue at the coarsest level, through green, to red at full detail.
fn lod_color(fraction: f32) -> vec4<f32> {
    let f = clamp(fraction, 0.0, 1.0);
    var rgb: vec3<f32>;
    if f < 0.5 {
        let k = f * 2.0;
        rgb = vec3<f32>(0.0, k, 1.0 - k);
    } else {
        let k = (f - 0.5) * 2.0;
        rgb = vec3<f32>(k, 1.0 - k, 0.0);
    }
    return vec4<f32>(0.05 + 0.95 * rgb, 1.0);
}

// crowd_cpu::raster::shade::wrap
fn wrap(i: i32, size: i32, mode: u32) -> i32 {
    if mode == 1u {
        return clamp(i, 0, size - 1);
    }
    if mode == 2u {
        let a = (((i % (2 * size)) + 2 * size) % (2 * size)) - size;
        var mirror = a;
        if a < 0 {
            mirror = -(1 + a);
        }
        return size - 1 - mirror;
    }
    return ((i % size) + size) % size;
}

// crowd_cpu::raster::shade::srgb_decode of one byte value (the CPU's SRGB_TO_LINEAR table entry).
fn srgb_decode(c: f32) -> f32 {
    if c <= 0.04045 {
        return c / 12.92;
    }
    return pow((c + 0.055) / 1.055, 2.4);
}

// A texel of the unorm array as the CPU reads it: rgb decoded from sRGB, alpha linear. The unorm
// value is rebuilt as byte / 255 first, as the CPU's table is indexed.
fn texel_linear(t: vec4<f32>) -> vec4<f32> {
    let b = round(t * 255.0) / 255.0;
    return vec4<f32>(srgb_decode(b.r), srgb_decode(b.g), srgb_decode(b.b), b.a);
}

// crowd_cpu::raster::shade::sample_bilinear on the layer.
fn sample_bilinear(layer: u32, wrap_u: u32, wrap_v: u32, uv: vec2<f32>) -> vec4<f32> {
    let dims = vec2<i32>(textureDimensions(textures));
    let x = uv.x * f32(dims.x) - 0.5;
    let y = uv.y * f32(dims.y) - 0.5;
    let fx = floor(x);
    let fy = floor(y);
    let ax = x - fx;
    let ay = y - fy;
    // clamp huge or NaN coordinates into i32 range (the CPU saturates; any texel will do)
    let ix = i32(clamp(fx, -1.0e9, 1.0e9));
    let iy = i32(clamp(fy, -1.0e9, 1.0e9));
    let x0 = wrap(ix, dims.x, wrap_u);
    let x1 = wrap(ix + 1, dims.x, wrap_u);
    let y0 = wrap(iy, dims.y, wrap_v);
    let y1 = wrap(iy + 1, dims.y, wrap_v);
    let l = i32(layer);
    let t00 = texel_linear(textureLoad(textures, vec2<i32>(x0, y0), l, 0));
    let t10 = texel_linear(textureLoad(textures, vec2<i32>(x1, y0), l, 0));
    let t01 = texel_linear(textureLoad(textures, vec2<i32>(x0, y1), l, 0));
    let t11 = texel_linear(textureLoad(textures, vec2<i32>(x1, y1), l, 0));
    let top = t00 * (1.0 - ax) + t10 * ax;
    let bottom = t01 * (1.0 - ax) + t11 * ax;
    return top * (1.0 - ay) + bottom * ay;
}

// crowd_cpu::raster::shade::srgb_encode
fn srgb_encode(c: f32) -> f32 {
    if c <= 0.0031308 {
        return 12.92 * c;
    }
    return 1.055 * pow(c, 1.0 / 2.4) - 0.055;
}

fn threshold(b: u32) -> f32 {
    if b > 255u {
        return 3.40282347e38;
    }
    return srgb_thresholds[b / 4u][b % 4u];
}

// crowd_cpu::raster::shade::srgb_encode8: the nearest 8-bit sRGB code of a linear value, decided
// by comparison with the thresholds, as the byte's unorm value (the target stores it exactly).
fn srgb_encode8(c_in: f32) -> f32 {
    var c = 0.0;
    if c_in > 0.0 {
        c = min(c_in, 1.0);
    }
    var b = u32(clamp(round(255.0 * srgb_encode(c)), 0.0, 255.0));
    for (var k = 0u; k < 3u; k++) {
        if b < 255u && c >= threshold(b + 1u) {
            b++;
        }
        if b > 0u && c < threshold(b) {
            b--;
        }
    }
    return f32(b) / 255.0;
}

struct FragmentOut {
    @location(0) color: vec4<f32>,
}

struct FragmentIdOut {
    @location(0) color: vec4<f32>,
    @location(1) id: u32,
}

// The surface at a pixel: where on the texture, and the normal lit.
struct Surface {
    uv: vec2<f32>,
    normal: vec3<f32>,
}

// The pixel's surface from the hardware's interpolation: the geometric normal from the
// screen-space derivatives of the position (`face`, taken by the caller in uniform control flow)
// turned towards the eye, as the CPU's face normal is; the smooth normal negated on back faces.
fn surface_interpolated(f: VertexOut, front: bool, face_in: vec3<f32>) -> Surface {
    var face = face_in;
    if dot(face, f.position) > 0.0 {
        face = -face;
    }
    var n = face;
    if (f.info.w & VERTEX_FLAT) == 0u {
        let len = length(f.normal);
        if len > 0.0 && is_finite(1.0 / len) {
            n = f.normal / len;
            if !front {
                n = -n;
            }
        }
    }
    return Surface(f.uv, n);
}

// Discards back faces of single-sided materials and of the ground (the CPU culls them).
fn cull_back(f: VertexOut, front: bool) {
    let ground = (f.info.w & VERTEX_GROUND) != 0u;
    let double_sided = !ground && ((f.info.w >> 8u) & 1u) != 0u;
    if !front && !double_sided {
        discard;
    }
}

// Base colour times light (crowd_cpu::raster::shade::ShadeContext::shade after the surface).
fn light_surface(f: VertexOut, s: Surface) -> vec4<f32> {
    let ground = (f.info.w & VERTEX_GROUND) != 0u;
    var base: vec3<f32>;
    if ground {
        let cells = floor(s.uv.x) + floor(s.uv.y);
        let parity = cells - 2.0 * floor(cells / 2.0);
        if parity < 0.5 {
            base = frame.lighting.ground_color_a.rgb;
        } else {
            base = frame.lighting.ground_color_b.rgb;
        }
    } else {
        if frame.debug_lod != 0u {
            base = f.color.rgb;
        } else {
            var c = vec4<f32>(f.color.rgb, 1.0);
            if f.color.a > 0.5 {
                c = c * sample_bilinear(f.info.x, f.info.y, f.info.z, s.uv);
            }
            base = (c * f.tint).rgb;
        }
    }
    let sun = frame.lighting.sun_direction.xyz;
    let lambert = max(dot(s.normal, sun), 0.0);
    let light = frame.lighting.ambient.rgb + frame.lighting.sun_color.rgb * lambert;
    return vec4<f32>(base * light, 1.0);
}

fn shade(f: VertexOut, front: bool) -> vec4<f32> {
    let face = normalize(cross(dpdx(f.position), dpdy(f.position)));
    cull_back(f, front);
    return light_surface(f, surface_interpolated(f, front, face));
}

// For sRGB targets: the hardware encodes.
@fragment
fn fs_linear(f: VertexOut, @builtin(front_facing) front: bool) -> FragmentOut {
    return FragmentOut(shade(f, front));
}

// For unorm targets: encoded here exactly as the CPU encodes.
@fragment
fn fs_encode(f: VertexOut, @builtin(front_facing) front: bool) -> FragmentOut {
    let c = shade(f, front);
    return FragmentOut(vec4<f32>(srgb_encode8(c.r), srgb_encode8(c.g), srgb_encode8(c.b), 1.0));
}

// With the instance-id image (headless, cross-validation).
@fragment
fn fs_linear_id(f: VertexOut, @builtin(front_facing) front: bool) -> FragmentIdOut {
    return FragmentIdOut(shade(f, front), f.id);
}

@fragment
fn fs_encode_id(f: VertexOut, @builtin(front_facing) front: bool) -> FragmentIdOut {
    let c = shade(f, front);
    return FragmentIdOut(vec4<f32>(srgb_encode8(c.r), srgb_encode8(c.g), srgb_encode8(c.b), 1.0), f.id);
}
