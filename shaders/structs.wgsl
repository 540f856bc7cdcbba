// Shared definitions, prepended to every stage's WGSL by crowd-gpu (shaders.rs). Each struct here has
// the size and field offsets of the #[repr(C)] Rust type of the same name (crowd-core pool.rs,
// frame.rs, shading.rs; crowd-gpu layout.rs); crowd-gpu/tests/wgsl_layout.rs proves it with naga.

const WORKGROUP: u32 = 256u;
// Elements per scan workgroup (four per thread).
const SCAN_BLOCK: u32 = 1024u;

// crowd_core::pool::PoolVertex (64 bytes).
struct PoolVertex {
    position: vec3<f32>,
    material: u32,
    normal: vec3<f32>,
    flags: u32,
    uv: vec2<f32>,
    // four u16 joint indices, two per word, low half first
    joints: vec2<u32>,
    weights: vec4<f32>,
}

// crowd_core::pool::CharacterRecord (64 bytes).
struct CharacterRecord {
    vertex_offset: u32,
    vertex_count: u32,
    triangle_offset: u32,
    triangle_count: u32,
    lod_offset: u32,
    joint_count: u32,
    clip_offset: u32,
    clip_count: u32,
    material_offset: u32,
    material_count: u32,
    flags: u32,
    height: f32,
    rest_bounds: vec4<f32>,
}

// crowd_core::pool::ClipRecord (48 bytes).
struct ClipRecord {
    palette_offset: u32,
    frame_count: u32,
    joint_count: u32,
    flags: u32,
    rate_hz: f32,
    duration: f32,
    bake_error: f32,
    _pad: f32,
    bounds: vec4<f32>,
}

// crowd_core::pool::PaletteMatrix (48 bytes): the upper three rows of an affine matrix.
struct PaletteMatrix {
    row0: vec4<f32>,
    row1: vec4<f32>,
    row2: vec4<f32>,
}

// crowd_core::pool::MaterialRecord (32 bytes).
struct MaterialRecord {
    base_color: vec4<f32>,
    texture_layer: i32,
    wrap_u: u32,
    wrap_v: u32,
    double_sided: u32,
}

// crowd_core::frame::InstanceRecord (64 bytes).
struct InstanceRecord {
    position: vec3<f32>,
    heading: f32,
    scale: f32,
    character: u32,
    clip: u32,
    time_offset: f32,
    speed: f32,
    walk_speed: f32,
    _pad: vec2<f32>,
    tint: vec4<f32>,
}

// crowd_core::frame::FrameVertex (48 bytes); `flags` is the Rust `_pad[0]` (crowd_core::shading).
struct FrameVertex {
    position: vec3<f32>,
    slot: u32,
    normal: vec3<f32>,
    material: u32,
    uv: vec2<f32>,
    flags: u32,
    _pad: u32,
}

// crowd_core::frame::PlannedInstance (20 bytes).
struct PlannedInstance {
    id: u32,
    n: u32,
    t: u32,
    vertex_offset: u32,
    index_offset: u32,
}

// crowd_core::shading::Lighting (96 bytes).
struct Lighting {
    sun_direction: vec4<f32>,
    sun_color: vec4<f32>,
    ambient: vec4<f32>,
    clear_color: vec4<f32>,
    ground_color_a: vec4<f32>,
    ground_color_b: vec4<f32>,
}

// crowd_gpu::layout::LodEntry (16 bytes): the pool's tri_count, level_up and lod_error interleaved.
struct LodEntry {
    tri_count: u32,
    level_up: u32,
    error: f32,
    _pad: u32,
}

// crowd_gpu::layout::FrameUniform: everything of a frame that is not per instance.
struct FrameUniform {
    // camera-relative view-projection (crowd_core Camera::view_proj_relative)
    view_proj: mat4x4<f32>,
    // crowd_core::cull::Frustum planes of view_proj, in PLANE_NAMES order
    planes: array<vec4<f32>, 6>,
    // eye position, world (w unused)
    eye: vec4<f32>,
    lighting: Lighting,
    time: f32,
    instance_count: u32,
    // crowd_gpu::layout::POLICY_*
    policy: u32,
    // 0 linear blend, 1 dual quaternion
    skin_method: u32,
    // vertex budget (u32::MAX: none)
    budget: u32,
    // policy parameters (see select.wgsl)
    param_a: f32,
    param_b: f32,
    // Camera::projection_scale
    projection_scale: f32,
    max_vertices: u32,
    max_indices: u32,
    max_planned: u32,
    // Camera near plane (crowd_core::policy::View::near)
    near: f32,
    // 1: `--debug lod`, each instance coloured by its level (crowd_cpu::frame::lod_color)
    debug_lod: u32,
    // frame vertices per vertex-buffer chunk, triangles per index-buffer chunk
    vertex_chunk: u32,
    triangle_chunk: u32,
    // 1 when the draw computes the CPU's barycentrics itself (draw_exact.wgsl)
    exact_raster: u32,
    // the target's size in pixels
    viewport: vec2<f32>,
    _pad0: u32,
    _pad1: u32,
}

// crowd_core::policy::Candidate (20 bytes): a visible instance as the policies see it.
struct Candidate {
    id: u32,
    character: u32,
    distance: f32,
    radius: f32,
    scale: f32,
}

// crowd_gpu::layout::CharSelect (32 bytes): a character's LOD facts for the policies.
struct CharSelect {
    lod_offset: u32,
    vertex_count: u32,
    triangle_count: u32,
    // crowd_core::policy::levels::min_level
    min_level: u32,
    // crowd_core::policy::paper::tri_factor at this frame's alpha
    tri_factor: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Word indices into the `state` buffer (crowd_gpu::layout::words, same names): the frame's counters,
// the budget search, and the dispatch and draw arguments the GPU writes for itself. Scans write their
// four-word totals at T_*.
const T_VISIBLE: u32 = 0u;        // cull scan total: x = instances inside the frustum
const T_PLAN: u32 = 4u;           // plan scan total: x = planned instances, y = vertices, z = indices
const T_SUM: u32 = 8u;            // level sum of the budget search (x, y: a u64)
const S_DRAWN_PLANNED: u32 = 12u; // plan entries that fit the capacities (a prefix of the plan)
const S_DRAWN_VERTICES: u32 = 13u;
const S_DRAWN_INDICES: u32 = 14u;
const S_OVERFLOW: u32 = 15u;      // plan entries dropped because a capacity was full
const S_INSTANCES: u32 = 16u;     // the frame's instance count
const B_PHASE: u32 = 17u;         // budget search: 0 off, 1 test the upper end, 2 bisect, 3 done
const B_LO: u32 = 18u;            // f32 bits of the search interval
const B_HI: u32 = 19u;
const B_PROBE: u32 = 20u;         // f32 bits being tested this round
const B_RESULT: u32 = 21u;        // f32 bits of the parameter found
const B_COUNT: u32 = 22u;         // candidates the round evaluates (0 when it has nothing to do)
const S_STATS: u32 = 24u;         // crowd_gpu::layout::FrameStats: visible, vertices, triangles, overflow
const STATE_WORDS: u32 = 28u;

// Word indices into the `args` buffer: the dispatch and draw arguments the GPU writes for itself. A
// buffer cannot be an indirect argument and a writable storage binding of the same dispatch, so
// these live apart from `state`, bound (as @group(1)) only by the one-thread kernels that write them.
const A_VISIBLE: u32 = 0u;        // dispatch args (x, y, z) over the visible list
const A_EVAL: u32 = 4u;           // over the candidates of a budget-search round
const A_DRAW: u32 = 8u;           // DrawIndexedIndirectArgs (5 words)
const A_TRIANGLE_CHUNKS: u32 = 16u; // per index-buffer chunk: args over its triangles (4 words each)
const A_VERTEX_CHUNKS: u32 = 80u; // per vertex-buffer chunk: args over its vertices (4 words each)
const MAX_CHUNKS: u32 = 16u;      // chunks a frame buffer may be split into (one binding each)
const A_SCAN: u32 = 144u;         // scan level dispatch args: 4 words per level, MAX_SCAN_LEVELS per scan
const MAX_SCAN_LEVELS: u32 = 4u;
const SCAN_SLOTS: u32 = 3u;       // cull scan, plan scan, level sum
const ARGS_WORDS: u32 = 192u;     // A_SCAN + 4 * MAX_SCAN_LEVELS * SCAN_SLOTS

// crowd_gpu::layout::ChunkParams (16 bytes): the part of a frame buffer one dispatch writes through
// its own binding, since a buffer may be larger than the largest storage binding.
struct ChunkParams {
    // first element (vertex, or triangle) of the chunk in the whole buffer
    base: u32,
    // elements in the chunk
    len: u32,
    _pad0: u32,
    _pad1: u32,
}

// f32 helpers with Rust's semantics (WGSL leaves NaN in min, max and comparisons to the driver).
fn is_nan(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7fffffffu) > 0x7f800000u;
}

fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// Rust's f32::max: the other operand when one is NaN.
fn rmax(a: f32, b: f32) -> f32 {
    if is_nan(a) {
        return b;
    }
    if is_nan(b) {
        return a;
    }
    return max(a, b);
}

// Most workgroups per dispatch dimension (WebGPU's default limit, which crowd-gpu requires).
const MAX_GROUPS_X: u32 = 65535u;

// How many workgroups `threads` need, as a 2D grid when more than MAX_GROUPS_X.
fn grid_for(threads: u32) -> vec3<u32> {
    let groups = (threads + WORKGROUP - 1u) / WORKGROUP;
    if groups <= MAX_GROUPS_X {
        return vec3<u32>(groups, 1u, 1u);
    }
    return vec3<u32>(MAX_GROUPS_X, (groups + MAX_GROUPS_X - 1u) / MAX_GROUPS_X, 1u);
}

// The linear thread index of a (possibly 2D) dispatch made by grid_for.
fn linear_id(wg: vec3<u32>, local: u32) -> u32 {
    return (wg.y * MAX_GROUPS_X + wg.x) * WORKGROUP + local;
}
