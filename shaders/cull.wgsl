// Step 2 of the frame (DESIGN.md): each instance's animated bounding sphere against the six frustum
// planes, then stable compaction of the survivors into the visible list (instance order, as on the
// CPU). Mirrors crowd_core::cull::cull_instance and crowd_core::scene::instance::sphere_relative
// operation by operation; the planes are the CPU's own numbers (FrameUniform.planes).

@group(0) @binding(0) var<uniform> frame: FrameUniform;
@group(0) @binding(1) var<storage, read> instances: array<InstanceRecord>;
@group(0) @binding(2) var<storage, read> characters: array<CharacterRecord>;
@group(0) @binding(3) var<storage, read> clips: array<ClipRecord>;
// scan elements: cull writes (visible, 0, 0, 0); after the scan they hold the exclusive prefix
@group(0) @binding(4) var<storage, read_write> elements: array<vec4<u32>>;
@group(0) @binding(5) var<storage, read_write> state: array<u32>;
// the visible list, as crowd_core::policy::Candidate records in instance order
@group(0) @binding(6) var<storage, read_write> candidates: array<Candidate>;

// crowd_core::scene::instance::origin_relative: (position - eye) + (sin h, 0, cos h) * (walk_speed * t)
fn origin_relative(inst: InstanceRecord, eye: vec3<f32>, t: f32) -> vec3<f32> {
    let s = sin(inst.heading);
    let c = cos(inst.heading);
    let walked = inst.walk_speed * t;
    return (inst.position - eye) + vec3<f32>(s, 0.0, c) * walked;
}

// crowd_core::scene::instance::rotate_y
fn rotate_y(v: vec3<f32>, s: f32, c: f32) -> vec3<f32> {
    return vec3<f32>(c * v.x + s * v.z, v.y, -s * v.x + c * v.z);
}

// crowd_core::cull::Frustum::sphere_margin, plane by plane in PLANE_NAMES order. Rust's f32::min
// returns the other operand when one is NaN; `if d < m` does the same. The start is the largest f32
// instead of infinity (a WGSL constant cannot be infinite); no decision changes, as both are > 0.
fn sphere_margin(center: vec3<f32>, radius: f32) -> f32 {
    var m = 3.40282347e38;
    for (var k = 0u; k < 6u; k++) {
        let q = frame.planes[k];
        let d = (q.x * center.x + q.y * center.y + q.z * center.z + q.w) + radius;
        if d < m {
            m = d;
        }
    }
    return m;
}

// The instance's camera-relative bounding sphere (xyz centre, w radius) at the frame's time
// (crowd_core::scene::instance::sphere_relative); `valid` is false when the instance names no
// character or clip of the pool (such an instance is culled).
struct Bound {
    sphere: vec4<f32>,
    valid: bool,
}

fn instance_sphere(inst: InstanceRecord) -> Bound {
    if inst.character >= arrayLength(&characters) {
        return Bound(vec4<f32>(0.0), false);
    }
    let ch = characters[inst.character];
    if inst.clip >= ch.clip_count || ch.clip_offset + inst.clip >= arrayLength(&clips) {
        return Bound(vec4<f32>(0.0), false);
    }
    let b = clips[ch.clip_offset + inst.clip].bounds;
    let s = sin(inst.heading);
    let c = cos(inst.heading);
    let k = inst.scale;
    let local = vec3<f32>(b.x * k, b.y * k, b.z * k);
    let center = origin_relative(inst, frame.eye.xyz, frame.time) + rotate_y(local, s, c);
    return Bound(vec4<f32>(center, b.w * k), true);
}

fn instance_count() -> u32 {
    return min(frame.instance_count, min(arrayLength(&instances), arrayLength(&elements)));
}

@compute @workgroup_size(256)
fn cull(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let i = linear_id(wg, t);
    if i >= instance_count() {
        return;
    }
    let b = instance_sphere(instances[i]);
    // crowd_core::cull::Frustum::keeps: margin > 0
    let keep = b.valid && sphere_margin(b.sphere.xyz, b.sphere.w) > 0.0;
    elements[i] = vec4<u32>(select(0u, 1u, keep), 0u, 0u, 0u);
}

// Stable compaction: each visible instance writes its policy Candidate (id first) at its exclusive
// prefix. The instance's own flag is the step from its prefix to the next (or to the total).
@compute @workgroup_size(256)
fn compact(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let i = linear_id(wg, t);
    let n = instance_count();
    if i >= n {
        return;
    }
    let here = elements[i].x;
    var next = state[T_VISIBLE];
    if i + 1u < n {
        next = elements[i + 1u].x;
    }
    if next == here || here >= arrayLength(&candidates) {
        return;
    }
    let inst = instances[i];
    let b = instance_sphere(inst);
    // crowd_core::policy::Candidate: distance = length(centre), camera-relative
    candidates[here] = Candidate(i, inst.character, length(b.sphere.xyz), b.sphere.w, inst.scale);
}
