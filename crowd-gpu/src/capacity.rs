//! How large the frame buffers are: from the vertex budget and the instance count, capped to what
//! one storage binding of the device can hold; every cap is reported.

use crate::pool_upload::PoolBuffers;
use crowd_core::frame::{FrameVertex, InstanceRecord};

/// The frame's capacities.
#[derive(Clone, Debug, PartialEq)]
pub struct Capacities {
    /// Instances per frame.
    pub instances: u32,
    /// Frame vertices.
    pub vertices: u32,
    /// Frame indices (three per triangle).
    pub indices: u32,
    /// Vertices per chunk of the frame vertex buffer (each chunk is one storage binding of skin).
    pub vertex_chunk: u32,
    /// Triangles per chunk of the frame index buffer (one storage binding of generate each).
    pub triangle_chunk: u32,
    /// What had to be capped, and why (empty when nothing was).
    pub capped: Vec<String>,
}

/// Bytes one frame vertex takes.
pub const VERTEX_BYTES: u64 = std::mem::size_of::<FrameVertex>() as u64;

impl Capacities {
    /// Capacities for up to `instances` instances and a frame of at most `budget` vertices (`None`:
    /// every instance at full detail). The vertex capacity also holds every instance at its
    /// coarsest level (the policies never go below it, whatever the budget); the index capacity
    /// follows from the largest triangles-per-vertex ratio of the pool's levels, so a frame within
    /// the vertex capacity always fits. The frame buffers are split into chunks of one storage
    /// binding each; they are capped to the device's largest buffer (and to `MAX_CHUNKS` bindings),
    /// which is reported in `capped`.
    pub fn new(
        limits: &wgpu::Limits,
        pool: &PoolBuffers,
        instances: u32,
        budget: Option<u64>,
    ) -> Capacities {
        let mut capped = Vec::new();
        let binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size)
            .min(u32::MAX as u64);
        let instances = instances.max(1);
        let max_instances =
            (binding / std::mem::size_of::<InstanceRecord>() as u64).min(u32::MAX as u64) as u32;
        let instances = if instances > max_instances {
            capped.push(format!(
                "instances capped at {max_instances} (max_storage_buffer_binding_size {binding} bytes / 64)"
            ));
            max_instances
        } else {
            instances
        };
        let everything = instances as u64 * pool.max_vertex_count as u64;
        let least = instances as u64 * pool.max_min_level as u64;
        let want_vertices = budget
            .map_or(everything, |b| b.min(everything).max(least))
            .max(1);
        // The frame buffers may be larger than one binding: skin and generate then write them in
        // chunks of at most one binding each (offsets multiples of 256 bytes, the largest storage
        // offset alignment WebGPU allows), up to MAX_CHUNKS chunks and the largest buffer.
        let whole = limits.max_buffer_size;
        let chunks = crate::layout::words::MAX_CHUNKS as u64;
        let vertex_chunk = (binding / VERTEX_BYTES / 256 * 256).clamp(256, u32::MAX as u64 / 2);
        let max_vertices = (whole / VERTEX_BYTES).min(chunks * vertex_chunk);
        let vertices = if want_vertices > max_vertices {
            capped.push(format!(
                "frame vertices capped at {max_vertices} of {want_vertices} wanted \
                 (max_buffer_size {whole} bytes, or {chunks} bindings of \
                 max_storage_buffer_binding_size {binding} bytes, / {VERTEX_BYTES}); \
                 frames beyond it are clamped and counted in FrameStats::overflow"
            ));
            max_vertices
        } else {
            want_vertices
        };
        let want_indices =
            (3.0 * (vertices as f64 * pool.max_triangles_per_vertex).ceil()).max(3.0) as u64;
        let triangle_chunk = (binding / 12 / 256 * 256).clamp(256, u32::MAX as u64 / 4);
        let max_indices = (whole / 4).min(chunks * triangle_chunk * 3);
        let indices = if want_indices > max_indices {
            capped.push(format!(
                "frame indices capped at {max_indices} of {want_indices} wanted \
                 (max_buffer_size {whole} bytes, or {chunks} bindings of \
                 max_storage_buffer_binding_size {binding} bytes, / 4)"
            ));
            max_indices
        } else {
            want_indices
        };
        let clamp32 = |x: u64| x.min(u32::MAX as u64 - 3) as u32;
        Capacities {
            instances,
            vertices: clamp32(vertices),
            indices: clamp32(indices) / 3 * 3,
            vertex_chunk: vertex_chunk as u32,
            triangle_chunk: triangle_chunk as u32,
            capped,
        }
    }
}
