// Step 5b of the frame: one thread per vertex of the frame. The vertex finds its plan entry by binary
// search over the vertex offsets, blends its instance's two baked frames (crowd_core::anim::frame_blend),
// skins with linear blend (crowd_core::anim::skin::lbs_vertex) or dual quaternions (dqs_vertex, with
// the stretch split of crowd_core::anim::dq), and places the result camera-relative
// (crowd_core::scene::instance). Every formula follows its Rust twin operation by operation.

@group(0) @binding(0) var<uniform> frame: FrameUniform;
@group(0) @binding(1) var<storage, read> plan: array<PlannedInstance>;
@group(0) @binding(2) var<storage, read> instances: array<InstanceRecord>;
@group(0) @binding(3) var<storage, read> characters: array<CharacterRecord>;
@group(0) @binding(4) var<storage, read> clips: array<ClipRecord>;
@group(0) @binding(5) var<storage, read> vertices: array<PoolVertex>;
@group(0) @binding(6) var<storage, read> palettes: array<PaletteMatrix>;
@group(0) @binding(7) var<storage, read> state: array<u32>;
@group(0) @binding(8) var<storage, read_write> out_vertices: array<FrameVertex>;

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

// An affine matrix as its upper three rows.
struct Affine {
    r0: vec4<f32>,
    r1: vec4<f32>,
    r2: vec4<f32>,
}

// Frame-blended skinning matrix of one joint: (1 - w) * frame[f0] + w * frame[f1]
// (crowd_core::anim::bake::lerp_palettes).
fn joint_matrix(clip: ClipRecord, b: Blend, joint: u32) -> Affine {
    let n = arrayLength(&palettes);
    let last = max(clip.frame_count, 1u) - 1u;
    let i0 = min(clip.palette_offset + min(b.f0, last) * clip.joint_count + joint, n - 1u);
    let i1 = min(clip.palette_offset + min(b.f1, last) * clip.joint_count + joint, n - 1u);
    let a = palettes[i0];
    let c = palettes[i1];
    let u = 1.0 - b.w;
    return Affine(a.row0 * u + c.row0 * b.w, a.row1 * u + c.row1 * b.w, a.row2 * u + c.row2 * b.w);
}

fn joint_of(v: PoolVertex, k: u32) -> u32 {
    return (v.joints[k / 2u] >> (16u * (k % 2u))) & 0xffffu;
}

// crowd_core::anim::skin::cofactor_normal, the 3x3 given by its columns.
fn cofactor_normal(c0: vec3<f32>, c1: vec3<f32>, c2: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    let k0 = cross(c1, c2);
    let k1 = cross(c2, c0);
    let k2 = cross(c0, c1);
    let det = dot(c0, k0);
    let m = k0 * n.x + k1 * n.y + k2 * n.z;
    if det < 0.0 {
        return -m;
    }
    return m;
}

// glam's Vec3::normalize_or
fn normalize_or(v: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    let rcp = 1.0 / length(v);
    if is_finite(rcp) && rcp > 0.0 {
        return v * rcp;
    }
    return fallback;
}

struct Skinned {
    p: vec3<f32>,
    n: vec3<f32>,
}

fn col(m: Affine, c: u32) -> vec3<f32> {
    return vec3<f32>(m.r0[c], m.r1[c], m.r2[c]);
}

// crowd_core::anim::skin::lbs_vertex: blend the matrices, transform once, normal by the cofactor.
fn skin_lbs(v: PoolVertex, clip: ClipRecord, b: Blend) -> Skinned {
    var m = Affine(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
    for (var k = 0u; k < 4u; k++) {
        let w = v.weights[k];
        let j = joint_of(v, k);
        if w == 0.0 || j >= clip.joint_count {
            continue;
        }
        let a = joint_matrix(clip, b, j);
        m = Affine(m.r0 + a.r0 * w, m.r1 + a.r1 * w, m.r2 + a.r2 * w);
    }
    let p = v.position;
    // glam transform_point3: x_axis * p.x + y_axis * p.y + z_axis * p.z + w_axis
    let q = col(m, 0u) * p.x + col(m, 1u) * p.y + col(m, 2u) * p.z + col(m, 3u);
    let n = normalize_or(cofactor_normal(col(m, 0u), col(m, 1u), col(m, 2u), v.normal), v.normal);
    return Skinned(q, n);
}

// ---- dual quaternions (crowd_core::anim::dq) ----

struct DualQuat {
    real: vec4<f32>,
    dual: vec4<f32>,
}

// Quaternion product a * b, xyzw (glam's Quat::mul).
fn qmul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(
        a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
        a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
        a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z);
}

// glam's Quat::from_rotation_axes (DirectXMath's XMQuaternionRotationMatrix), columns x, y, z.
fn quat_from_axes(x: vec3<f32>, y: vec3<f32>, z: vec3<f32>) -> vec4<f32> {
    let m00 = x.x; let m01 = x.y; let m02 = x.z;
    let m10 = y.x; let m11 = y.y; let m12 = y.z;
    let m20 = z.x; let m21 = z.y; let m22 = z.z;
    if m22 <= 0.0 {
        let dif10 = m11 - m00;
        let omm22 = 1.0 - m22;
        if dif10 <= 0.0 {
            let four_xsq = omm22 - dif10;
            let inv4x = 0.5 / sqrt(four_xsq);
            return vec4<f32>(four_xsq * inv4x, (m01 + m10) * inv4x, (m02 + m20) * inv4x, (m12 - m21) * inv4x);
        }
        let four_ysq = omm22 + dif10;
        let inv4y = 0.5 / sqrt(four_ysq);
        return vec4<f32>((m01 + m10) * inv4y, four_ysq * inv4y, (m12 + m21) * inv4y, (m20 - m02) * inv4y);
    }
    let sum10 = m11 + m00;
    let opm22 = 1.0 + m22;
    if sum10 <= 0.0 {
        let four_zsq = opm22 - sum10;
        let inv4z = 0.5 / sqrt(four_zsq);
        return vec4<f32>((m02 + m20) * inv4z, (m12 + m21) * inv4z, four_zsq * inv4z, (m01 - m10) * inv4z);
    }
    let four_wsq = opm22 + sum10;
    let inv4w = 0.5 / sqrt(four_wsq);
    return vec4<f32>((m12 - m21) * inv4w, (m20 - m02) * inv4w, (m01 - m10) * inv4w, four_wsq * inv4w);
}

// One DQS joint: rigid part and the stretch applied before it.
struct DqsJoint {
    dq: DualQuat,
    stretch: mat3x3<f32>,
    rigid: bool,
}

// crowd_core::anim::dq::polar in f32: rotation r and stretch s with a = r s. The Rust side iterates
// in f64 to 1e-12; here the same iteration stops at f32 precision, which moves the result by about
// 1e-7 of the joint's scale, far inside the 1e-5 tolerance of DESIGN.md.
fn polar(a: mat3x3<f32>) -> array<mat3x3<f32>, 2> {
    let det = determinant(a);
    let ident = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    if !(abs(det) > 1e-30) || !is_finite(det) {
        return array<mat3x3<f32>, 2>(ident, a);
    }
    let sign = select(-1.0, 1.0, det >= 0.0);
    let start = a * sign;
    let ata = transpose(start) * start;
    let s2 = (ata[0].x + ata[1].y + ata[2].z) / 3.0;
    let off = ata - ident * s2;
    var conformal = true;
    for (var c = 0u; c < 3u; c++) {
        let o = abs(off[c]);
        if o.x > 1e-7 * s2 || o.y > 1e-7 * s2 || o.z > 1e-7 * s2 {
            conformal = false;
        }
    }
    var r = start;
    if conformal {
        r = start * (1.0 / sqrt(s2));
    } else {
        for (var it = 0u; it < 30u; it++) {
            // R^-T = cofactor(R) / det(R)
            let d = determinant(r);
            let cof = mat3x3<f32>(cross(r[1], r[2]), cross(r[2], r[0]), cross(r[0], r[1]));
            let next = (r + cof * (1.0 / d)) * 0.5;
            let diff = next - r;
            let delta = max(max(max(abs(diff[0].x), abs(diff[0].y)), max(abs(diff[0].z), abs(diff[1].x))),
                            max(max(abs(diff[1].y), abs(diff[1].z)), max(abs(diff[2].x), max(abs(diff[2].y), abs(diff[2].z)))));
            r = next;
            if delta < 1e-7 {
                break;
            }
        }
    }
    let s = transpose(r) * a;
    return array<mat3x3<f32>, 2>(r, s);
}

// crowd_core::anim::dq::decompose
fn decompose(m: Affine) -> DqsJoint {
    let a = mat3x3<f32>(col(m, 0u), col(m, 1u), col(m, 2u));
    let rs = polar(a);
    let r = rs[0];
    let s = rs[1];
    let q = normalize(quat_from_axes(r[0], r[1], r[2]));
    let t = col(m, 3u);
    let dual = qmul(vec4<f32>(t, 0.0), q) * 0.5;
    let ident = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    let e = s - ident;
    var rigid = true;
    for (var c = 0u; c < 3u; c++) {
        let o = abs(e[c]);
        if o.x > 1e-6 || o.y > 1e-6 || o.z > 1e-6 {
            rigid = false;
        }
    }
    if rigid {
        return DqsJoint(DualQuat(q, dual), ident, true);
    }
    return DqsJoint(DualQuat(q, dual), s, false);
}

// crowd_core::anim::dq::DualQuat::normalized
fn dq_normalized(q: DualQuat) -> DualQuat {
    let len = length(q.real);
    if !(len > 1e-20) || !is_finite(len) {
        return DualQuat(vec4<f32>(0.0, 0.0, 0.0, 1.0), vec4<f32>(0.0));
    }
    let real = q.real / len;
    let dual = q.dual / len;
    return DualQuat(real, dual - real * dot(real, dual));
}

fn dq_transform_point(q_in: DualQuat, p: vec3<f32>) -> vec3<f32> {
    let q = dq_normalized(q_in);
    let r = q.real.xyz;
    let rw = q.real.w;
    let d = q.dual.xyz;
    let dw = q.dual.w;
    let rotated = p + 2.0 * cross(r, cross(r, p) + rw * p);
    return rotated + 2.0 * (rw * d - dw * r + cross(r, d));
}

fn dq_transform_vector(q_in: DualQuat, v: vec3<f32>) -> vec3<f32> {
    let q = dq_normalized(q_in);
    let r = q.real.xyz;
    let rw = q.real.w;
    return v + 2.0 * cross(r, cross(r, v) + rw * v);
}

// crowd_core::anim::skin::dqs_vertex over the frame-blended matrices.
fn skin_dqs(v: PoolVertex, clip: ClipRecord, b: Blend) -> Skinned {
    var joints: array<DqsJoint, 4>;
    var weights = vec4<f32>(0.0);
    var used = 0u;
    var all_rigid = true;
    for (var k = 0u; k < 4u; k++) {
        let w = v.weights[k];
        let j = joint_of(v, k);
        if w == 0.0 || j >= clip.joint_count {
            continue;
        }
        let dj = decompose(joint_matrix(clip, b, j));
        joints[used] = dj;
        weights[used] = w;
        all_rigid = all_rigid && dj.rigid;
        used++;
    }
    if used == 0u {
        return Skinned(v.position, v.normal);
    }
    var p = v.position;
    var n = v.normal;
    if !all_rigid {
        var s = mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
        for (var k = 0u; k < used; k++) {
            s += joints[k].stretch * weights[k];
        }
        p = s * v.position;
        n = cofactor_normal(s[0], s[1], s[2], v.normal);
    }
    // DualQuat::blend with the first influence as the pivot of antipodality
    let pivot = joints[0].dq.real;
    var sum = DualQuat(vec4<f32>(0.0), vec4<f32>(0.0));
    for (var k = 0u; k < used; k++) {
        var w = weights[k];
        if dot(joints[k].dq.real, pivot) < 0.0 {
            w = -w;
        }
        sum = DualQuat(sum.real + joints[k].dq.real * w, sum.dual + joints[k].dq.dual * w);
    }
    let q = dq_transform_point(sum, p);
    let nn = normalize_or(dq_transform_vector(sum, n), v.normal);
    return Skinned(q, nn);
}

@compute @workgroup_size(256)
fn skin(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let g = linear_id(wg, t);
    let count = min(state[S_DRAWN_VERTICES], arrayLength(&out_vertices));
    let planned = min(state[S_DRAWN_PLANNED], arrayLength(&plan));
    if g >= count || planned == 0u {
        return;
    }
    let slot = find_slot(g, planned);
    let p = plan[slot];
    let inst = instances[p.id];
    let ch = characters[min(inst.character, arrayLength(&characters) - 1u)];
    let local = min(g - p.vertex_offset, max(ch.vertex_count, 1u) - 1u);
    let v = vertices[min(ch.vertex_offset + local, arrayLength(&vertices) - 1u)];
    let clip = clips[min(ch.clip_offset + inst.clip, arrayLength(&clips) - 1u)];
    // crowd_core::scene::instance::clip_time
    let clip_t = inst.time_offset + inst.speed * frame.time;
    let b = frame_blend(clip.rate_hz, clip.frame_count, clip.duration, (clip.flags & 1u) != 0u, clip_t);
    var s: Skinned;
    if frame.skin_method == 1u {
        s = skin_dqs(v, clip, b);
    } else {
        s = skin_lbs(v, clip, b);
    }
    // crowd_core::scene::instance::model_relative applied to the skinned point and normal
    let sn = sin(inst.heading);
    let cs = cos(inst.heading);
    let k = inst.scale;
    let walked = inst.walk_speed * frame.time;
    let o = (inst.position - frame.eye.xyz) + vec3<f32>(sn, 0.0, cs) * walked;
    let x_axis = vec3<f32>(cs * k, 0.0, -sn * k);
    let y_axis = vec3<f32>(0.0, k, 0.0);
    let z_axis = vec3<f32>(sn * k, 0.0, cs * k);
    let world = x_axis * s.p.x + y_axis * s.p.y + z_axis * s.p.z + o;
    let normal = vec3<f32>(cs * s.n.x + sn * s.n.z, s.n.y, -sn * s.n.x + cs * s.n.z);
    var flags = 0u;
    if (v.flags & 1u) != 0u {
        flags = VERTEX_FLAT;
    }
    out_vertices[g] = FrameVertex(world, slot, normal, v.material, v.uv, flags, 0u);
}
