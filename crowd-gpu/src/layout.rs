//! GPU-only records (the WGSL structs of the same names in `shaders/structs.wgsl`), the word layout of
//! the frame's `state` buffer, and the policy codes. `tests/wgsl_layout.rs` proves that every struct
//! here and in crowd-core matches its WGSL twin in size and field offsets.

use bytemuck::{Pod, Zeroable};
use crowd_core::shading::Lighting;

/// One LOD table entry per (character, n): the pool's `tri_count`, `level_up` and `lod_error`
/// interleaved, so that the select stage binds one buffer for the three (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct LodEntry {
    /// Triangles left with n vertices.
    pub tri_count: u32,
    /// Smallest offered level at or above n.
    pub level_up: u32,
    /// Error bound of the level, model units.
    pub error: f32,
    /// Padding.
    pub _pad: u32,
}

/// Everything of a frame that is not per instance (a uniform, 352 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct FrameUniform {
    /// Camera-relative view-projection, column-major.
    pub view_proj: [[f32; 4]; 4],
    /// The frustum planes of `view_proj` (crowd_core::cull::Frustum), in `PLANE_NAMES` order.
    pub planes: [[f32; 4]; 6],
    /// Eye position, world space (w unused).
    pub eye: [f32; 4],
    /// The light.
    pub lighting: Lighting,
    /// Scene time, seconds.
    pub time: f32,
    /// Instances this frame.
    pub instance_count: u32,
    /// One of the `POLICY_*` codes.
    pub policy: u32,
    /// 0 linear blend skinning, 1 dual quaternions.
    pub skin_method: u32,
    /// Vertex budget of the frame (`u32::MAX`: none).
    pub budget: u32,
    /// First policy parameter (see `shaders/select.wgsl`).
    pub param_a: f32,
    /// Second policy parameter.
    pub param_b: f32,
    /// `Camera::projection_scale()`: pixels per unit at distance one.
    pub projection_scale: f32,
    /// Capacity of the frame vertex buffer.
    pub max_vertices: u32,
    /// Capacity of the frame index buffer.
    pub max_indices: u32,
    /// Capacity of the plan.
    pub max_planned: u32,
    /// Camera near plane distance.
    pub near: f32,
    /// 1 to colour each instance by its level (`--debug lod`).
    pub debug_lod: u32,
    /// Frame vertices per vertex-buffer chunk.
    pub vertex_chunk: u32,
    /// Triangles per index-buffer chunk.
    pub triangle_chunk: u32,
    /// 1 when the draw computes the CPU's barycentrics itself (see `shaders/draw_exact.wgsl`).
    pub exact_raster: u32,
    /// The target's size in pixels.
    pub viewport: [f32; 2],
    /// Padding.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
}

/// One chunk of a frame buffer that a dispatch writes through its own binding (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ChunkParams {
    /// First element (vertex or triangle) of the chunk.
    pub base: u32,
    /// Elements in the chunk.
    pub len: u32,
    /// Padding.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
}

/// One entry of the DQS table (80 bytes), parallel to the pool's palettes: the skinning matrix
/// decomposed by `crowd_core::anim::dq::decompose` (what crowd-cpu's `DqsTable` holds), read by
/// skin.wgsl as five vec4.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct DqsEntry {
    /// Rotation quaternion (xyzw).
    pub real: [f32; 4],
    /// Translation part.
    pub dual: [f32; 4],
    /// Stretch columns; `stretch[0][3]` is 1 when the joint is rigid, `stretch[1][3]` is 1 when every
    /// joint of this entry's frame is rigid.
    pub stretch: [[f32; 4]; 3],
}

/// Parameters of one level of one scan (a uniform, 48 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ScanParams {
    /// The level this dispatch works on.
    pub level: u32,
    /// Levels of the scan (the top one is scanned by one workgroup).
    pub levels: u32,
    /// The state word that holds the element count of level 0.
    pub count_word: u32,
    /// Where the four-word total goes in the state buffer.
    pub total_word: u32,
    /// Where this scan's dispatch arguments go (four words per level).
    pub args_word: u32,
    /// 0: four u32 lanes; 1: two u64 lanes.
    pub mode: u32,
    /// Padding.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
    /// Element offset of each level in the scratch buffer (level 0 is the data buffer).
    pub offsets: [u32; 4],
}

/// Word indices into the `state` buffer (`S_*`, `T_*`, `B_*`) and the `args` buffer (`A_*`), the
/// same names as in structs.wgsl (a test checks them).
pub mod words {
    /// Cull scan total (x: instances inside the frustum).
    pub const T_VISIBLE: u32 = 0;
    /// Plan scan total (x planned instances, y vertices, z indices).
    pub const T_PLAN: u32 = 4;
    /// Level sum of the budget search (x, y: a u64).
    pub const T_SUM: u32 = 8;
    /// Plan entries that fit the capacities.
    pub const S_DRAWN_PLANNED: u32 = 12;
    /// Vertices drawn.
    pub const S_DRAWN_VERTICES: u32 = 13;
    /// Indices drawn.
    pub const S_DRAWN_INDICES: u32 = 14;
    /// Plan entries dropped because a capacity was full.
    pub const S_OVERFLOW: u32 = 15;
    /// The frame's instance count.
    pub const S_INSTANCES: u32 = 16;
    /// Budget search phase: 0 off, 1 test the upper end, 2 bisect, 3 done.
    pub const B_PHASE: u32 = 17;
    /// f32 bits of the low end of the search interval.
    pub const B_LO: u32 = 18;
    /// f32 bits of the high end.
    pub const B_HI: u32 = 19;
    /// f32 bits tested this round.
    pub const B_PROBE: u32 = 20;
    /// f32 bits of the parameter found.
    pub const B_RESULT: u32 = 21;
    /// Candidates this round evaluates.
    pub const B_COUNT: u32 = 22;
    /// The [`super::FrameStats`] record.
    pub const S_STATS: u32 = 24;
    /// Size of the state buffer in words.
    pub const STATE_WORDS: u32 = 28;
    /// Dispatch args over the visible list (a word of the `args` buffer, like every `A_*`).
    pub const A_VISIBLE: u32 = 0;
    /// Dispatch args over a search round's candidates.
    pub const A_EVAL: u32 = 4;
    /// DrawIndexedIndirectArgs.
    pub const A_DRAW: u32 = 8;
    /// Per index-buffer chunk: dispatch args over its triangles, 4 words each.
    pub const A_TRIANGLE_CHUNKS: u32 = 16;
    /// Per vertex-buffer chunk: dispatch args over its vertices, 4 words each.
    pub const A_VERTEX_CHUNKS: u32 = 80;
    /// Chunks a frame buffer may be split into.
    pub const MAX_CHUNKS: u32 = 16;
    /// Scan dispatch args, 4 words per level, `MAX_SCAN_LEVELS` levels per scan.
    pub const A_SCAN: u32 = 144;
    /// Most levels of one scan (1024^4 elements).
    pub const MAX_SCAN_LEVELS: u32 = 4;
    /// Scan argument slots per frame: cull, plan, level sum.
    pub const SCAN_SLOTS: u32 = 3;
    /// Size of the args buffer in words.
    pub const ARGS_WORDS: u32 = 192;
}

/// A character's LOD facts for the policies (32 bytes; written every frame, since `tri_factor`
/// depends on the paper policy's alpha).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct CharSelect {
    /// First entry of the character's LOD tables.
    pub lod_offset: u32,
    /// Vertices at full detail.
    pub vertex_count: u32,
    /// Triangles at full detail.
    pub triangle_count: u32,
    /// `crowd_core::policy::levels::min_level`.
    pub min_level: u32,
    /// `crowd_core::policy::paper::tri_factor` at the frame's alpha.
    pub tri_factor: f32,
    /// Padding.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
    /// Padding.
    pub _pad2: u32,
}

/// LOD policy codes of [`FrameUniform::policy`].
pub mod policy {
    /// Every visible instance at full detail.
    pub const FULL: u32 = 0;
    /// A fixed fraction of each character's triangles.
    pub const FIXED: u32 = 1;
    /// Screen-space error threshold in pixels.
    pub const SCREEN: u32 = 2;
    /// The paper's budget formula.
    pub const PAPER: u32 = 3;
}

/// The four-word stats record the app reads a frame late (a copy of part of the state buffer).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct FrameStats {
    /// Instances inside the frustum.
    pub visible: u32,
    /// Vertices drawn.
    pub vertices: u32,
    /// Triangles drawn.
    pub triangles: u32,
    /// Plan entries dropped because a capacity was full (0 in a frame that fits).
    pub overflow: u32,
}
