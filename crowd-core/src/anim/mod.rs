//! Animation: clip sampling, skinning matrices, the baked palette table and animated bounds.
//!
//! - [`sample`]: glTF clip sampling (STEP, LINEAR with shortest-path slerp, CUBICSPLINE), looping.
//! - [`pose`]: joint order, global matrices (in `f64`), skinning matrices.
//! - [`dq`]: dual quaternions and the rigid/stretch split used by DQS.
//! - [`skin`]: per-vertex LBS and DQS of positions and normals (the reference functions).
//! - [`bake`]: the palette table per clip, its measured error, animated bounds, [`frame_blend`].

pub mod bake;
pub mod cache;
pub mod dq;
pub mod pose;
pub mod sample;
pub mod skin;

pub use bake::{bake_all, bake_clip, frame_blend, rest_clip, BakeOptions, REST_CLIP_NAME};
pub use dq::{DqsJoint, DualQuat};
pub use pose::{rest_skinning_matrices, skinning_matrices, Poser};
pub use sample::{sample_local, sample_local_into};
pub use skin::{dqs_vertex, lbs_vertex, skin_mesh, SkinMethod};

use crate::math::Sphere;
use glam::{Mat4, Vec3};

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
    /// The box (lowest and highest corner, model space) holding the skinned mesh, LBS and DQS,
    /// in every baked frame and at every measured time between them, exact and bake-blended,
    /// padded by `max_error`: tighter than the sphere for tall, thin characters (occlusion).
    pub bounds_box: [Vec3; 2],
    /// Per interval between baked frames (`max(frame_count - 1, 1)` of them), the box holding
    /// the skinned mesh at its two frames and at every measured time between them, padded as
    /// `bounds_box` (and so within it): the box of the poses [`frame_blend`] blends from
    /// frames `k` and `k + 1`. Far tighter than the clip's box for a walk, whose limbs sweep
    /// the clip's box over a stride (occlusion culling tests it).
    pub interval_boxes: Vec<[Vec3; 2]>,
}
