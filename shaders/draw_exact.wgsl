// The draw's fragment entry points where the adapter has primitive_index (the module then starts
// with `enable primitive_index;`): each fragment recomputes its triangle's barycentrics exactly as
// crowd-cpu's rasterizer does (crowd_cpu::raster setup.rs and shade.rs): the three vertices through
// view_proj, the viewport transform, snapping to 8 sub-pixel bits (ties to even), the integer edge
// functions at the pixel centre, then b_i = (E_i / 2A) / w_i normalized. The hardware's own
// interpolation differs from that by the snapping (about 1/256 pixel), which is invisible except on
// minified textures, where it moves samples by a visible fraction of a texel. The hardware path is
// kept where the CPU would clip the triangle (near, far, guard band), for the ground, and for
// triangles past the first binding of the frame buffers. The edge functions are 64-bit integers
// as on the CPU (two u32 words), converted to f32 with Rust's rounding. The depth written is the CPU's too (frag_depth), which costs
// the early depth test: GpuCrowdConfig::exact_raster chooses this path (the headless renderer
// does; an app wanting speed leaves it off).

@group(0) @binding(7) var<storage, read> frame_indices: array<u32>;
@group(0) @binding(8) var<storage, read> frame_vertices: array<FrameVertex>;

// crowd_cpu::raster::setup::MAX_SCREEN
const MAX_SCREEN: f32 = 262144.0;
// ---- 64-bit integers as vec2<u32> (lo, hi), two's complement: the CPU's edge functions are i64 ----

fn neg64(v: vec2<u32>) -> vec2<u32> {
    let lo = ~v.x + 1u;
    return vec2<u32>(lo, ~v.y + select(0u, 1u, lo == 0u));
}

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    return vec2<u32>(lo, a.y + b.y + select(0u, 1u, lo < a.x));
}

// The exact product of two i32 (|values| < 2^31).
fn mul64(a: i32, b: i32) -> vec2<u32> {
    let ua = u32(abs(a));
    let ub = u32(abs(b));
    let a0 = ua & 0xffffu;
    let a1 = ua >> 16u;
    let b0 = ub & 0xffffu;
    let b1 = ub >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let p11 = a1 * b1;
    let mid = p01 + p10;
    let mid_carry = select(0u, 1u, mid < p01);
    let lo = p00 + (mid << 16u);
    let hi = p11 + (mid >> 16u) + (mid_carry << 16u) + select(0u, 1u, lo < p00);
    let m = vec2<u32>(lo, hi);
    if (a < 0) != (b < 0) {
        return neg64(m);
    }
    return m;
}

// `i64 as f32`: rounded to nearest, ties to even, as Rust converts.
fn f32_of64(v: vec2<u32>) -> f32 {
    let negative = (v.y >> 31u) != 0u;
    var m = v;
    if negative {
        m = neg64(v);
    }
    var r: f32;
    if m.y == 0u && m.x < 0x1000000u {
        r = f32(m.x);
    } else {
        // the highest set bit, and the 24 bits from it
        var top: u32;
        if m.y != 0u {
            top = 63u - countLeadingZeros(m.y);
        } else {
            top = 31u - countLeadingZeros(m.x);
        }
        let shift = top - 23u; // 1 ..= 40
        var mant: u32;
        // whether the dropped bits are exactly half a unit of the kept ones, or more
        var half: bool;
        var above: bool;
        if shift == 32u {
            mant = m.y;
            half = m.x == 0x80000000u;
            above = m.x > 0x80000000u;
        } else if shift > 32u {
            mant = m.y >> (shift - 32u);
            let dropped_hi = m.y & ((1u << (shift - 32u)) - 1u);
            let half_bit = 1u << (shift - 33u);
            half = dropped_hi == half_bit && m.x == 0u;
            above = dropped_hi > half_bit || (dropped_hi == half_bit && m.x != 0u);
        } else {
            mant = (m.x >> shift) | (m.y << (32u - shift));
            let dropped = m.x & ((1u << shift) - 1u);
            let half_bit = 1u << (shift - 1u);
            half = dropped == half_bit;
            above = dropped > half_bit;
        }
        if above || (half && (mant & 1u) != 0u) {
            mant += 1u;
        }
        r = ldexp(f32(mant), i32(shift));
    }
    if negative {
        return -r;
    }
    return r;
}

fn is_zero64(v: vec2<u32>) -> bool {
    return v.x == 0u && v.y == 0u;
}

fn is_negative64(v: vec2<u32>) -> bool {
    return (v.y >> 31u) != 0u;
}

struct Exact {
    ok: bool,
    surface: Surface,
    // crowd_cpu::raster::tiles::raster_triangle's depth: z/w blended by the screen-space edge values
    depth: f32,
}

// crowd_cpu::raster::setup::guard_band
fn guard_band(pixels: f32) -> f32 {
    return max(2.0 * MAX_SCREEN / max(pixels, 1.0) - 1.0, 1.0);
}

// crowd_cpu::raster::clip::outcode != 0: outside the near, far or a guard-band plane (or NaN)
fn must_clip(c: vec4<f32>, gx: f32, gy: f32) -> bool {
    let d = array<f32, 6>(c.z, c.w - c.z, gx * c.w + c.x, gx * c.w - c.x, gy * c.w + c.y,
                          gy * c.w - c.y);
    for (var i = 0u; i < 6u; i++) {
        if is_nan(d[i]) || d[i] < 0.0 {
            return true;
        }
    }
    return false;
}

// Edge function of a -> b at p: (bx - ax)(py - ay) - (by - ay)(px - ax), exactly (i64 on the CPU).
fn edge(a: vec2<i32>, b: vec2<i32>, p: vec2<i32>) -> vec2<u32> {
    return add64(mul64(b.x - a.x, p.y - a.y), neg64(mul64(b.y - a.y, p.x - a.x)));
}

fn exact_surface(f: VertexOut, prim: u32, pixel: vec2<f32>) -> Exact {
    let none = Exact(false, Surface(vec2<f32>(0.0), vec3<f32>(0.0)), 0.0);
    if frame.exact_raster == 0u || (f.info.w & VERTEX_GROUND) != 0u {
        return none;
    }
    let first = 3u * prim;
    if first + 2u >= arrayLength(&frame_indices) {
        return none;
    }
    let gx = guard_band(frame.viewport.x);
    let gy = guard_band(frame.viewport.y);
    let hw = frame.viewport.x * 0.5;
    let hh = frame.viewport.y * 0.5;
    var v: array<FrameVertex, 3>;
    var snapped: array<vec2<i32>, 3>;
    var inv_w: array<f32, 3>;
    var zs: array<f32, 3>;
    for (var k = 0u; k < 3u; k++) {
        let i = frame_indices[first + k];
        if i >= arrayLength(&frame_vertices) {
            return none;
        }
        v[k] = frame_vertices[i];
        let c = frame.view_proj * vec4<f32>(v[k].position, 1.0);
        if must_clip(c, gx, gy) {
            return none;
        }
        // crowd_cpu::raster::setup::Viewport::project
        let iw = 1.0 / c.w;
        let sx = c.x * iw * hw + hw;
        let sy = -(c.y * iw) * hh + hh;
        let limit = MAX_SCREEN + max(frame.viewport.x, frame.viewport.y);
        if abs(sx) > limit || abs(sy) > limit {
            return none;
        }
        snapped[k] = vec2<i32>(i32(round(sx * 256.0)), i32(round(sy * 256.0)));
        inv_w[k] = iw;
        zs[k] = c.z * iw;
    }
    // snapped coordinates stay below 2^27 in magnitude (the guard band), so differences fit i32
    let r1 = snapped[1] - snapped[0];
    let r2 = snapped[2] - snapped[0];
    let centre = vec2<i32>(i32(floor(pixel.x)), i32(floor(pixel.y))) * 256 + vec2<i32>(128)
        - snapped[0];
    let area = add64(mul64(r1.x, r2.y), neg64(mul64(r1.y, r2.x)));
    if is_zero64(area) {
        return none;
    }
    // counter-clockwise in NDC is negative area in y-down screen space; the CPU then swaps
    // vertices 1 and 2 so that the stored triangle has positive area
    let front = is_negative64(area);
    var o = vec3<u32>(0u, 1u, 2u);
    if front {
        o = vec3<u32>(0u, 2u, 1u);
    }
    let rel = array<vec2<i32>, 3>(vec2<i32>(0), r1, r2);
    let a = rel[o.x];
    let b = rel[o.y];
    let c = rel[o.z];
    let e0 = f32_of64(edge(b, c, centre));
    let e1 = f32_of64(edge(c, a, centre));
    let e2 = f32_of64(edge(a, b, centre));
    let inv_area = 1.0 / abs(f32_of64(area));
    let q = vec3<f32>(e0 * inv_area * inv_w[o.x], e1 * inv_area * inv_w[o.y],
                      e2 * inv_area * inv_w[o.z]);
    let s = q.x + q.y + q.z;
    var w = vec3<f32>(1.0 / 3.0);
    if s > 0.0 {
        let r = 1.0 / s;
        w = vec3<f32>(q.x * r, q.y * r, q.z * r);
    }
    let uv = v[o.x].uv * w.x + v[o.y].uv * w.y + v[o.z].uv * w.z;
    // the geometric normal of the source triangle, facing the eye at the origin
    let p0 = v[0].position;
    let g = cross(v[1].position - p0, v[2].position - p0);
    let gl = length(g);
    var face = vec3<f32>(0.0);
    if gl > 0.0 && is_finite(1.0 / gl) {
        face = g * (1.0 / gl);
    }
    if dot(face, p0) > 0.0 {
        face = -face;
    }
    var n = face;
    if (f.info.w & VERTEX_FLAT) == 0u {
        let m = v[o.x].normal * w.x + v[o.y].normal * w.y + v[o.z].normal * w.z;
        let rcp = 1.0 / length(m);
        if is_finite(rcp) && rcp > 0.0 {
            n = m * rcp;
            if !front {
                n = -n;
            }
        }
    }
    let z0 = zs[o.x];
    let z = clamp(z0 + (e1 * (zs[o.y] - z0) + e2 * (zs[o.z] - z0)) * inv_area, 0.0, 1.0);
    return Exact(true, Surface(uv, n), z);
}

// A shaded fragment and its depth: the CPU's where the exact path applies, else the hardware's.
struct Shaded {
    color: vec4<f32>,
    depth: f32,
}

fn shade_exact(f: VertexOut, front: bool, prim: u32, pixel: vec2<f32>) -> Shaded {
    let face = normalize(cross(dpdx(f.position), dpdy(f.position)));
    cull_back(f, front);
    let x = exact_surface(f, prim, pixel);
    if x.ok {
        return Shaded(light_surface(f, x.surface), x.depth);
    }
    return Shaded(light_surface(f, surface_interpolated(f, front, face)), f.clip.z);
}

// The exact entry points write the CPU's depth, so that the depth test keeps the CPU's winner.
struct ExactOut {
    @location(0) color: vec4<f32>,
    @builtin(frag_depth) depth: f32,
}

struct ExactIdOut {
    @location(0) color: vec4<f32>,
    @location(1) id: u32,
    @builtin(frag_depth) depth: f32,
}

fn encoded(c: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(srgb_encode8(c.r), srgb_encode8(c.g), srgb_encode8(c.b), 1.0);
}

@fragment
fn fs_linear_exact(f: VertexOut, @builtin(front_facing) front: bool,
                   @builtin(primitive_index) prim: u32) -> ExactOut {
    let s = shade_exact(f, front, prim, f.clip.xy);
    return ExactOut(s.color, s.depth);
}

@fragment
fn fs_encode_exact(f: VertexOut, @builtin(front_facing) front: bool,
                   @builtin(primitive_index) prim: u32) -> ExactOut {
    let s = shade_exact(f, front, prim, f.clip.xy);
    return ExactOut(encoded(s.color), s.depth);
}

@fragment
fn fs_linear_id_exact(f: VertexOut, @builtin(front_facing) front: bool,
                      @builtin(primitive_index) prim: u32) -> ExactIdOut {
    let s = shade_exact(f, front, prim, f.clip.xy);
    return ExactIdOut(s.color, f.id, s.depth);
}

@fragment
fn fs_encode_id_exact(f: VertexOut, @builtin(front_facing) front: bool,
                      @builtin(primitive_index) prim: u32) -> ExactIdOut {
    let s = shade_exact(f, front, prim, f.clip.xy);
    return ExactIdOut(encoded(s.color), f.id, s.depth);
}
