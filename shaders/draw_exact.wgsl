// The draw's fragment entry points where the adapter has primitive_index (the module then starts
// with `enable primitive_index;`): each fragment recomputes its triangle's barycentrics exactly as
// crowd-cpu's rasterizer does (crowd_cpu::raster setup.rs and shade.rs): the three vertices through
// view_proj, the viewport transform, snapping to 8 sub-pixel bits (ties to even), the integer edge
// functions at the pixel centre, then b_i = (E_i / 2A) / w_i normalized. The hardware's own
// interpolation differs from that by the snapping (about 1/256 pixel), which is invisible except on
// minified textures, where it moves samples by a visible fraction of a texel. The hardware path is
// kept where the CPU would clip the triangle (near, far, guard band), for the ground, for triangles
// too large for exact i32 edge functions, and when the frame buffers are split over several
// bindings (frame.exact_raster = 0).

@group(0) @binding(7) var<storage, read> frame_indices: array<u32>;
@group(0) @binding(8) var<storage, read> frame_vertices: array<FrameVertex>;

// crowd_cpu::raster::setup::MAX_SCREEN
const MAX_SCREEN: f32 = 262144.0;
// Largest |coordinate| relative to the triangle's first vertex, in snapped units (62 pixels), for
// which every edge-function product and difference fits an i32.
const EXACT_EXTENT: i32 = 16000;

struct Exact {
    ok: bool,
    surface: Surface,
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

// Edge function of a -> b at p (all relative to the first vertex): (bx - ax)(py - ay) - (by - ay)(px - ax)
fn edge(a: vec2<i32>, b: vec2<i32>, p: vec2<i32>) -> i32 {
    return (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
}

fn exact_surface(f: VertexOut, prim: u32, pixel: vec2<f32>) -> Exact {
    let none = Exact(false, Surface(vec2<f32>(0.0), vec3<f32>(0.0)));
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
    }
    let r1 = snapped[1] - snapped[0];
    let r2 = snapped[2] - snapped[0];
    let centre = vec2<i32>(i32(floor(pixel.x)), i32(floor(pixel.y))) * 256 + vec2<i32>(128)
        - snapped[0];
    let far = max(max(abs(r1), abs(r2)), abs(centre));
    if far.x >= EXACT_EXTENT || far.y >= EXACT_EXTENT {
        return none;
    }
    let area = r1.x * r2.y - r1.y * r2.x;
    if area == 0 {
        return none;
    }
    // counter-clockwise in NDC is negative area in y-down screen space; the CPU then swaps
    // vertices 1 and 2 so that the stored triangle has positive area
    let front = area < 0;
    var o = vec3<u32>(0u, 1u, 2u);
    if front {
        o = vec3<u32>(0u, 2u, 1u);
    }
    let rel = array<vec2<i32>, 3>(vec2<i32>(0), r1, r2);
    let a = rel[o.x];
    let b = rel[o.y];
    let c = rel[o.z];
    let e = vec3<i32>(edge(b, c, centre), edge(c, a, centre), edge(a, b, centre));
    let inv_area = 1.0 / f32(abs(area));
    let q = vec3<f32>(f32(e.x) * inv_area * inv_w[o.x], f32(e.y) * inv_area * inv_w[o.y],
                      f32(e.z) * inv_area * inv_w[o.z]);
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
    return Exact(true, Surface(uv, n));
}

fn shade_exact(f: VertexOut, front: bool, prim: u32, pixel: vec2<f32>) -> vec4<f32> {
    let face = normalize(cross(dpdx(f.position), dpdy(f.position)));
    cull_back(f, front);
    let x = exact_surface(f, prim, pixel);
    if x.ok {
        return light_surface(f, x.surface);
    }
    return light_surface(f, surface_interpolated(f, front, face));
}

@fragment
fn fs_linear_exact(f: VertexOut, @builtin(front_facing) front: bool,
                   @builtin(primitive_index) prim: u32) -> FragmentOut {
    return FragmentOut(shade_exact(f, front, prim, f.clip.xy));
}

@fragment
fn fs_encode_exact(f: VertexOut, @builtin(front_facing) front: bool,
                   @builtin(primitive_index) prim: u32) -> FragmentOut {
    let c = shade_exact(f, front, prim, f.clip.xy);
    return FragmentOut(vec4<f32>(srgb_encode8(c.r), srgb_encode8(c.g), srgb_encode8(c.b), 1.0));
}

@fragment
fn fs_linear_id_exact(f: VertexOut, @builtin(front_facing) front: bool,
                      @builtin(primitive_index) prim: u32) -> FragmentIdOut {
    return FragmentIdOut(shade_exact(f, front, prim, f.clip.xy), f.id);
}

@fragment
fn fs_encode_id_exact(f: VertexOut, @builtin(front_facing) front: bool,
                      @builtin(primitive_index) prim: u32) -> FragmentIdOut {
    let c = shade_exact(f, front, prim, f.clip.xy);
    return FragmentIdOut(vec4<f32>(srgb_encode8(c.r), srgb_encode8(c.g), srgb_encode8(c.b), 1.0), f.id);
}
