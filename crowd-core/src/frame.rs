//! The per-frame data both backends produce and tests compare: GPU records of instances and camera,
//! the frame plan and the frame vertex.

use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

/// One instance as the GPU sees it (64 bytes). The scene module fills it; both backends read it.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct InstanceRecord {
    /// World position of the character's origin at time 0.
    pub position: [f32; 3],
    /// Rotation about +Y in radians (0 faces +Z).
    pub heading: f32,
    /// Uniform scale.
    pub scale: f32,
    /// Index into the pool's characters.
    pub character: u32,
    /// Clip index within the character.
    pub clip: u32,
    /// Clip time at scene time 0, seconds.
    pub time_offset: f32,
    /// Playback rate (1 = as authored).
    pub speed: f32,
    /// Walking speed along the heading, metres per second of scene time.
    pub walk_speed: f32,
    /// Padding to 16 bytes.
    pub _pad: [f32; 2],
    /// Linear RGBA tint multiplied into the base colour.
    pub tint: [f32; 4],
}

/// One vertex of the frame vertex buffer (48 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct FrameVertex {
    /// World position minus camera position.
    pub position: [f32; 3],
    /// Index of the instance's entry in the frame plan.
    pub slot: u32,
    /// Unit normal, world space.
    pub normal: [f32; 3],
    /// Global material index (into the pool's materials).
    pub material: u32,
    /// Texture coordinates.
    pub uv: [f32; 2],
    /// `_pad[0]`: vertex flags (`crowd_core::shading::VERTEX_FLAT`, `VERTEX_GROUND`; read with
    /// [`FrameVertex::flags`]); `_pad[1]`: 0. Pads the vertex to 48 bytes.
    pub _pad: [u32; 2],
}

/// One visible instance's share of the frame (DESIGN.md "Interfaces": the frame plan's JSON).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable, Serialize, Deserialize)]
pub struct PlannedInstance {
    /// Instance index in the scene.
    pub id: u32,
    /// Vertex count of the level used.
    pub n: u32,
    /// Triangles of that level.
    pub t: u32,
    /// First vertex in the frame vertex buffer.
    pub vertex_offset: u32,
    /// First index in the frame index buffer (three per triangle).
    pub index_offset: u32,
}

/// Steps 2 to 4 of a frame: the visible instances in instance order with their levels and ranges.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FramePlan {
    /// Visible instances in instance order.
    pub instances: Vec<PlannedInstance>,
    /// Sum of `n` over the plan.
    pub vertices: u64,
    /// Sum of `t` over the plan.
    pub triangles: u64,
    /// Instances culled by the frustum (or given no vertices).
    pub culled: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_sizes_are_multiples_of_16() {
        assert_eq!(std::mem::size_of::<InstanceRecord>(), 64);
        assert_eq!(std::mem::size_of::<FrameVertex>(), 48);
        assert_eq!(std::mem::size_of::<PlannedInstance>(), 20);
    }
}
