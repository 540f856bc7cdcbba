// Step 5b of the frame: one thread per vertex of the frame. The vertex finds its plan entry by binary
// search over the vertex offsets, and is skinned exactly as crowd-cpu skins it (crowd_cpu::skin): the
// instance's two baked frames blended (crowd_core::anim::frame_blend) and composed with its placement
// (rotation about +Y from the heading's quaternion, uniform scale, camera-relative origin of
// crowd_core::scene::instance::origin_relative), joint by joint, then the per-vertex kernel with all
// four influences (joint indices clamped to the palette). LBS blends the placed matrices; DQS blends
// the pool's precomputed dual quaternions (crowd_cpu::skin::DqsTable, made on the CPU with
// crowd_core::anim::dq::decompose) between the frames, normalizes, composes with the placement, and
// applies the blended stretch first. The CPU forms the placed palette in f64; here it is f32 (the
// difference is a rounding of the camera-relative translation, far below the 1e-5 tolerance near the
// camera).

@group(0) @binding(0) var<uniform> frame: FrameUniform;
@group(0) @binding(1) var<storage, read> plan: array<PlannedInstance>;
@group(0) @binding(2) var<storage, read> instances: array<InstanceRecord>;
@group(0) @binding(3) var<storage, read> characters: array<CharacterRecord>;
@group(0) @binding(4) var<storage, read> clips: array<ClipRecord>;
@group(0) @binding(5) var<storage, read> vertices: array<PoolVertex>;
// LBS: the pool's palettes, three vec4 rows per matrix (PaletteMatrix). DQS: the DQS table, five
// vec4 per matrix (crowd_gpu::layout::DqsEntry: real, dual, stretch columns with the joint's rigid
// flag in the first column's w and the frame's all-rigid flag in the second's).
@group(0) @binding(6) var<storage, read> joints: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> state: array<u32>;
// this dispatch's chunk of the frame vertex buffer: vertices chunk.base .. chunk.base + chunk.len
@group(1) @binding(0) var<uniform> chunk: ChunkParams;
@group(1) @binding(1) var<storage, read_write> out_vertices: array<FrameVertex>;

const VERTEX_FLAT: u32 = 1u;

fn find_slot(vertex: u32, count: u32) -> u32 {
    var lo = 0u;
    var hi = count;
    while hi - lo > 1u {
        let mid = (lo + hi) / 2u;
        if plan[mid].vertex_offset <= vertex {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

// crowd_core::anim::bake::frame_blend: (f0, f1, w).
struct Blend {
    f0: u32,
    f1: u32,
    w: f32,
}

fn frame_blend(rate_hz: f32, frame_count: u32, duration: f32, looping: bool, time_in: f32) -> Blend {
    if frame_count < 2u || !(duration > 0.0) || !is_finite(duration) || !is_finite(rate_hz) {
        return Blend(0u, 0u, 0.0);
    }
    var time = time_in;
    if !is_finite(time) {
        time = 0.0;
    }
    var t = time;
    if looping {
        t = time - duration * floor(time / duration);
    }
    let x = clamp(t * rate_hz, 0.0, f32(frame_count - 1u));
    let f0 = min(u32(floor(x)), frame_count - 2u);
    return Blend(f0, f0 + 1u, x - f32(f0));
}

// Quaternion product a * b, xyzw (glam's Quat::mul_quat).
fn qmul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(
        a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
        a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
        a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z);
}

// glam's Quat::mul_vec3.
fn qrot(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let b = q.xyz;
    let b2 = dot(b, b);
    return v * (q.w * q.w - b2) + b * (dot(v, b) * 2.0) + cross(b, v) * (q.w * 2.0);
}

fn conj(q: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(-q.xyz, q.w);
}

// The instance's placement (crowd_cpu::skin::Placement, crowd_cpu::frame::stages::placement).
struct Placement {
    rotation: vec4<f32>,
    // scale times the rotation's matrix (glam's from_scale_rotation_translation)
    m: mat3x3<f32>,
    scale: f32,
    translation: vec3<f32>,
}

fn placement(inst: InstanceRecord) -> Placement {
    // Quat::from_rotation_y
    let y = sin(inst.heading * 0.5);
    let w = cos(inst.heading * 0.5);
    let q = vec4<f32>(0.0, y, 0.0, w);
    // the rotation matrix of (0, y, 0, w) as glam's from_quat builds it
    let y2 = y + y;
    let yy = y * y2;
    let wy = w * y2;
    let k = inst.scale;
    let m = mat3x3<f32>(vec3<f32>(1.0 - yy, 0.0, -wy) * k, vec3<f32>(0.0, 1.0, 0.0) * k,
                        vec3<f32>(wy, 0.0, 1.0 - yy) * k);
    // crowd_core::scene::instance::origin_relative
    let s = sin(inst.heading);
    let c = cos(inst.heading);
    let walked = inst.walk_speed * frame.time;
    let o = (inst.position - frame.eye.xyz) + vec3<f32>(s, 0.0, c) * walked;
    return Placement(q, m, k, o);
}

// An affine matrix: three columns and a translation.
struct Affine {
    m: mat3x3<f32>,
    t: vec3<f32>,
}

fn palette_affine(i: u32) -> Affine {
    let n = arrayLength(&joints);
    let r0 = joints[min(3u * i, n - 1u)];
    let r1 = joints[min(3u * i + 1u, n - 1u)];
    let r2 = joints[min(3u * i + 2u, n - 1u)];
    return Affine(mat3x3<f32>(vec3<f32>(r0.x, r1.x, r2.x), vec3<f32>(r0.y, r1.y, r2.y),
                              vec3<f32>(r0.z, r1.z, r2.z)), vec3<f32>(r0.w, r1.w, r2.w));
}

// Palette index of joint j of frame f of the clip.
fn palette_index(clip: ClipRecord, f: u32, j: u32) -> u32 {
    let last = max(clip.frame_count, 1u) - 1u;
    return clip.palette_offset + min(f, last) * clip.joint_count + j;
}

// crowd_cpu::skin::blend_linear_palette for one joint: placement * ((1 - w) a + w b).
fn lbs_joint(clip: ClipRecord, b: Blend, j: u32, pl: Placement) -> Affine {
    let a = palette_affine(palette_index(clip, b.f0, j));
    let c = palette_affine(palette_index(clip, b.f1, j));
    let u = 1.0 - b.w;
    let m = a.m * u + c.m * b.w;
    let t = a.t * u + c.t * b.w;
    return Affine(pl.m * m, pl.m * t + pl.translation);
}

fn joint_of(v: PoolVertex, k: u32) -> u32 {
    return (v.joints[k / 2u] >> (16u * (k % 2u))) & 0xffffu;
}

// crowd_cpu::skin's cofactor: the normal transform of a 3x3 given by its columns.
fn cofactor(c0: vec3<f32>, c1: vec3<f32>, c2: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    let k0 = cross(c1, c2);
    let k1 = cross(c2, c0);
    let k2 = cross(c0, c1);
    let m = k0 * n.x + k1 * n.y + k2 * n.z;
    if dot(c0, k0) < 0.0 {
        return -m;
    }
    return m;
}

// crowd_cpu::skin's normalize_or.
fn normalize_or(v: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    let l2 = dot(v, v);
    if l2 > 1e-30 && is_finite(l2) {
        return v * (1.0 / sqrt(l2));
    }
    return fallback;
}

struct Skinned {
    p: vec3<f32>,
    n: vec3<f32>,
}

// crowd_cpu::skin::lbs_kernel.
fn skin_lbs(v: PoolVertex, clip: ClipRecord, b: Blend, pl: Placement) -> Skinned {
    let last = clip.joint_count - 1u;
    var c0 = vec3<f32>(0.0);
    var c1 = vec3<f32>(0.0);
    var c2 = vec3<f32>(0.0);
    var t = vec3<f32>(0.0);
    for (var k = 0u; k < 4u; k++) {
        let m = lbs_joint(clip, b, min(joint_of(v, k), last), pl);
        let w = v.weights[k];
        c0 += m.m[0] * w;
        c1 += m.m[1] * w;
        c2 += m.m[2] * w;
        t += m.t * w;
    }
    let p = c0 * v.position.x + c1 * v.position.y + c2 * v.position.z + t;
    return Skinned(p, normalize_or(cofactor(c0, c1, c2, v.normal), v.normal));
}

// ---- dual quaternions (crowd_core::anim::dq, crowd_cpu::skin::blend_dq_palette, dqs_kernel) ----

struct DualQuat {
    real: vec4<f32>,
    dual: vec4<f32>,
}

// DualQuat::normalized
fn dq_normalized(q: DualQuat) -> DualQuat {
    let len = length(q.real);
    if !(len > 1e-20) || !is_finite(len) {
        return DualQuat(vec4<f32>(0.0, 0.0, 0.0, 1.0), vec4<f32>(0.0));
    }
    let real = q.real / len;
    let dual = q.dual / len;
    return DualQuat(real, dual - real * dot(real, dual));
}

// DualQuat::from_rotation_translation
fn dq_from_rt(r: vec4<f32>, t: vec3<f32>) -> DualQuat {
    let real = normalize(r);
    return DualQuat(real, qmul(vec4<f32>(t, 0.0), real) * 0.5);
}

// DualQuat::translation
fn dq_translation(q: DualQuat) -> vec3<f32> {
    return (qmul(q.dual, conj(q.real)) * 2.0).xyz;
}

// One joint of the instance's DQS palette (crowd_cpu::skin::DqJoint).
struct DqJoint {
    real: vec4<f32>,
    dual: vec4<f32>,
    stretch: mat3x3<f32>,
}

// crowd_cpu::skin::blend_dq_palette for one joint; `place_t` is the placement's dual-quaternion
// translation, computed once.
fn dqs_joint(clip: ClipRecord, b: Blend, j: u32, pl: Placement, place_t: vec3<f32>) -> DqJoint {
    let n = arrayLength(&joints);
    let ia = min(5u * palette_index(clip, b.f0, j), n - 5u);
    let ib = min(5u * palette_index(clip, b.f1, j), n - 5u);
    let ra = joints[ia];
    let rb = joints[ib];
    // DualQuat::blend with pivot ja.real over [(ja, 1 - w), (jb, w)]
    var wa = 1.0 - b.w;
    if dot(ra, ra) < 0.0 {
        wa = -wa;
    }
    var wb = b.w;
    if dot(rb, ra) < 0.0 {
        wb = -wb;
    }
    let q = dq_normalized(DualQuat(ra * wa + rb * wb, joints[ia + 1u] * wa + joints[ib + 1u] * wb));
    let r = qmul(pl.rotation, q.real);
    let t = qrot(pl.rotation, dq_translation(q) * pl.scale) + place_t;
    let dq = dq_from_rt(r, t);
    let rigid = joints[ia + 2u].w != 0.0 && joints[ib + 2u].w != 0.0;
    var stretch = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    if !rigid {
        let sa = mat3x3<f32>(joints[ia + 2u].xyz, joints[ia + 3u].xyz, joints[ia + 4u].xyz);
        let sb = mat3x3<f32>(joints[ib + 2u].xyz, joints[ib + 3u].xyz, joints[ib + 4u].xyz);
        stretch = sa * (1.0 - b.w) + sb * b.w;
    }
    return DqJoint(dq.real, dq.dual, stretch * pl.scale);
}

fn qrotate(r: vec3<f32>, rw: f32, v: vec3<f32>) -> vec3<f32> {
    return v + 2.0 * cross(r, cross(r, v) + rw * v);
}

// crowd_cpu::skin::dqs_kernel; `uniform_scale` when every joint of both frames is rigid.
fn skin_dqs(v: PoolVertex, clip: ClipRecord, b: Blend, pl: Placement) -> Skinned {
    let place = dq_from_rt(pl.rotation, pl.translation);
    let place_t = dq_translation(place);
    let last = clip.joint_count - 1u;
    let q0 = dqs_joint(clip, b, min(joint_of(v, 0u), last), pl, place_t);
    let q1 = dqs_joint(clip, b, min(joint_of(v, 1u), last), pl, place_t);
    let q2 = dqs_joint(clip, b, min(joint_of(v, 2u), last), pl, place_t);
    let q3 = dqs_joint(clip, b, min(joint_of(v, 3u), last), pl, place_t);
    let w = v.weights;
    let w1 = select(w[1], -w[1], dot(q0.real, q1.real) < 0.0);
    let w2 = select(w[2], -w[2], dot(q0.real, q2.real) < 0.0);
    let w3 = select(w[3], -w[3], dot(q0.real, q3.real) < 0.0);
    let real = q0.real * w[0] + q1.real * w1 + q2.real * w2 + q3.real * w3;
    let dual = q0.dual * w[0] + q1.dual * w1 + q2.dual * w2 + q3.dual * w3;
    let p = v.position;
    let n = v.normal;
    var ps: vec3<f32>;
    var ns: vec3<f32>;
    let n_joints = arrayLength(&joints);
    let fa = min(5u * palette_index(clip, b.f0, 0u), n_joints - 5u);
    let fb = min(5u * palette_index(clip, b.f1, 0u), n_joints - 5u);
    let uniform_scale = joints[fa + 3u].w != 0.0 && joints[fb + 3u].w != 0.0;
    if uniform_scale {
        ps = p * pl.scale;
        ns = n;
    } else {
        let c0 = q0.stretch[0] * w[0] + q1.stretch[0] * w[1] + q2.stretch[0] * w[2] + q3.stretch[0] * w[3];
        let c1 = q0.stretch[1] * w[0] + q1.stretch[1] * w[1] + q2.stretch[1] * w[2] + q3.stretch[1] * w[3];
        let c2 = q0.stretch[2] * w[0] + q1.stretch[2] * w[1] + q2.stretch[2] * w[2] + q3.stretch[2] * w[3];
        ps = c0 * p.x + c1 * p.y + c2 * p.z;
        ns = cofactor(c0, c1, c2, n);
    }
    let len2 = dot(real, real);
    if len2 <= 1e-30 || !is_finite(len2) {
        return Skinned(ps, normalize_or(ns, n));
    }
    let inv = 1.0 / sqrt(len2);
    let rr = real * inv;
    let dd = dual * inv;
    let r = rr.xyz;
    let d = dd.xyz;
    let out_p = qrotate(r, rr.w, ps) + 2.0 * (rr.w * d - dd.w * r + cross(r, d));
    return Skinned(out_p, normalize_or(qrotate(r, rr.w, ns), n));
}

@compute @workgroup_size(256)
fn skin(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let local_id = linear_id(wg, t);
    let g = chunk.base + local_id;
    let planned = min(state[S_DRAWN_PLANNED], arrayLength(&plan));
    if local_id >= chunk.len || local_id >= arrayLength(&out_vertices)
        || g >= state[S_DRAWN_VERTICES] || planned == 0u {
        return;
    }
    let slot = find_slot(g, planned);
    let p = plan[slot];
    let inst = instances[min(p.id, arrayLength(&instances) - 1u)];
    let ch = characters[min(inst.character, arrayLength(&characters) - 1u)];
    let local = min(g - p.vertex_offset, max(ch.vertex_count, 1u) - 1u);
    let v = vertices[min(ch.vertex_offset + local, arrayLength(&vertices) - 1u)];
    let clip = clips[min(ch.clip_offset + inst.clip, arrayLength(&clips) - 1u)];
    var s = Skinned(v.position, v.normal);
    // an empty palette copies the source vertex (crowd_cpu::skin's kernels)
    if clip.joint_count > 0u {
        // crowd_core::scene::instance::clip_time
        let clip_t = inst.time_offset + inst.speed * frame.time;
        let b = frame_blend(clip.rate_hz, clip.frame_count, clip.duration, (clip.flags & 1u) != 0u, clip_t);
        let pl = placement(inst);
        if frame.skin_method == 1u {
            s = skin_dqs(v, clip, b, pl);
        } else {
            s = skin_lbs(v, clip, b, pl);
        }
    }
    var flags = 0u;
    if (ch.flags & 1u) != 0u {
        flags = VERTEX_FLAT;
    }
    out_vertices[local_id] = FrameVertex(s.p, slot, s.n, v.material, v.uv, flags, 0u);
}
