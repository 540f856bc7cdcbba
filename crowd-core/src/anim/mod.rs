//! Animation: clip sampling, skinning matrices, the baked palette table and animated bounds.

use crate::math::Sphere;
use glam::Mat4;

/// A clip baked into skinning matrices at a fixed rate.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedClip {
    /// Frames per second of the bake.
    pub rate_hz: f32,
    /// Number of frames; frame k is at time `k / rate_hz`, the last at the clip's duration.
    pub frame_count: u32,
    /// Joints per frame.
    pub joint_count: u32,
    /// Skinning matrices (global joint transform times inverse bind), frame after frame.
    pub matrices: Vec<Mat4>,
    /// Largest distance, in model units, between a vertex skinned from the bake (two frames blended)
    /// and the same vertex skinned from exact sampling, measured over the clip.
    pub max_error: f32,
    /// Holds the skinned mesh in every baked frame, in model space.
    pub bounds: Sphere,
}
