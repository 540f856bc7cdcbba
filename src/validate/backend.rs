//! What a backend is asked for and what it hands back: one frame's request, and its plan, buffers
//! and image as plain data that [`super::compare`] reads.

use crowd_core::anim::SkinMethod;
use crowd_core::frame::{FramePlan, FrameVertex, InstanceRecord};
use crowd_core::policy::PolicySpec;
use crowd_core::scene::Camera;

/// One frame to draw: the same for both backends.
#[derive(Clone, Debug)]
pub struct FrameRequest<'a> {
    /// The instances.
    pub instances: &'a [InstanceRecord],
    /// The camera.
    pub camera: Camera,
    /// Scene time, seconds.
    pub time: f32,
    /// The LOD policy.
    pub policy: PolicySpec,
    /// Frame vertex budget.
    pub budget: Option<u64>,
    /// Skinning method of the frame vertex buffer.
    pub method: SkinMethod,
    /// Whether to rasterize (images are the slowest part of a comparison).
    pub image: bool,
}

/// Colour, depth and instance-id images of one frame (rows top to bottom; ids as
/// `crowd_core::shading`: the plan slot, `GROUND_ID` or `EMPTY_ID`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// sRGB-encoded RGBA8.
    pub color: Vec<[u8; 4]>,
    /// Depth, `Depth32Float` semantics (cleared to 1).
    pub depth: Vec<f32>,
    /// Plan slot of the character owning each pixel, or `GROUND_ID` / `EMPTY_ID`.
    pub ids: Vec<u32>,
}

/// One frame as a backend produced it.
#[derive(Clone, Debug, Default)]
pub struct FrameOutput {
    /// The backend's name (with the adapter's, for the GPU).
    pub backend: String,
    /// The frame plan.
    pub plan: FramePlan,
    /// The frame vertex buffer.
    pub vertices: Vec<FrameVertex>,
    /// The frame index buffer.
    pub indices: Vec<u32>,
    /// The image, when asked for.
    pub image: Option<FrameImage>,
    /// Plan entries the backend dropped because its frame buffers were full (crowd-gpu's
    /// `FrameStats::overflow`: a frame over the capacities is clamped by design, and the entries
    /// that fit are a prefix of the plan); 0 when the whole frame fitted.
    pub overflow: u64,
    /// What the backend capped to fit its device, in words (crowd-gpu's `Capacities::capped`);
    /// empty when nothing was.
    pub capped: Vec<String>,
}

/// A backend that draws one frame of a pool's characters.
pub trait Backend {
    /// Its name, for the report.
    fn name(&self) -> String;
    /// Runs the frame.
    fn frame(&mut self, request: &FrameRequest<'_>) -> Result<FrameOutput, super::ValidateError>;
}
