// Step 4 of the frame: after the plan scan, each visible instance with n > 0 takes its slot in the plan
// and its ranges in the frame's vertex and index buffers (exclusive prefix sums, instance order).
// An entry whose range does not fit the capacities is dropped and counted (S_OVERFLOW); since the
// offsets grow with the slot, the entries that fit are a prefix of the plan, and nothing is ever
// written out of bounds.

@group(0) @binding(0) var<uniform> frame: FrameUniform;
@group(0) @binding(1) var<storage, read> candidates: array<Candidate>;
@group(0) @binding(2) var<storage, read> elements: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read_write> plan: array<PlannedInstance>;
@group(0) @binding(4) var<storage, read_write> state: array<atomic<u32>>;

@compute @workgroup_size(256)
fn allocate(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let k = linear_id(wg, t);
    let count = min(atomicLoad(&state[T_VISIBLE]), min(arrayLength(&candidates), arrayLength(&elements)));
    if k >= count {
        return;
    }
    let here = elements[k];
    var next = vec4<u32>(atomicLoad(&state[T_PLAN]), atomicLoad(&state[T_PLAN + 1u]),
                         atomicLoad(&state[T_PLAN + 2u]), atomicLoad(&state[T_PLAN + 3u]));
    if k + 1u < count {
        next = elements[k + 1u];
    }
    if next.x == here.x {
        return; // n = 0: not in the plan
    }
    // the scan saturates at u32::MAX, so a saturated range never fits
    let n = next.y - here.y;
    let indices = next.z - here.z;
    let slot = here.x;
    let vo = here.y;
    let io = here.z;
    let cap_p = min(frame.max_planned, arrayLength(&plan));
    let fits = slot < cap_p
        && next.y != 0xffffffffu && next.z != 0xffffffffu
        && vo <= frame.max_vertices && n <= frame.max_vertices - vo
        && io <= frame.max_indices && indices <= frame.max_indices - io;
    if !fits {
        atomicAdd(&state[S_OVERFLOW], 1u);
        return;
    }
    plan[slot] = PlannedInstance(candidates[k].id, n, indices / 3u, vo, io);
    atomicMax(&state[S_DRAWN_PLANNED], slot + 1u);
    atomicMax(&state[S_DRAWN_VERTICES], vo + n);
    atomicMax(&state[S_DRAWN_INDICES], io + indices);
}
