//! The occlusion stage of a CPU frame (see [`crowd_core::occlusion`] for the rule and why it leaves
//! the image unchanged): between selection and allocation, the occluders' depth is drawn at their
//! chosen levels, reduced into a max pyramid, and every other visible instance whose bounding sphere
//! lies behind it is given level 0, which allocation counts as culled.

use super::stages::{self, clip_bounds, LevelCache};
use crate::raster::{FrameInput, RasterError, Rasterizer, RenderTarget};
use crate::skin::{DqsTable, SkinMethod};
use crowd_core::frame::{FramePlan, FrameVertex, InstanceRecord};
use crowd_core::occlusion::{
    occlusion_margin, sphere_footprint, DepthPyramid, FootprintView, OcclusionSettings,
};
use crowd_core::policy::SelectInput;
use crowd_core::pool::CharacterPool;
use crowd_core::scene::instance::sphere_relative;
use crowd_core::scene::Camera;
use rayon::prelude::*;
use serde::Serialize;

/// What the occlusion stage did in the last frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct OcclusionStats {
    /// Visible instances drawn as occluders.
    pub occluders: u32,
    /// Vertices of the occluder pass.
    pub occluder_vertices: u64,
    /// Triangles of the occluder pass.
    pub occluder_triangles: u64,
    /// Instances tested against the pyramid (in the frustum, not occluders, footprint testable).
    pub tested: u32,
    /// Tested instances found hidden and removed from the frame.
    pub occluded: u32,
}

/// The buffers of the occlusion stage, reused from frame to frame.
#[derive(Debug, Default)]
pub struct OcclusionPass {
    levels: Vec<u32>,
    plan: FramePlan,
    indices: Vec<u32>,
    vertices: Vec<FrameVertex>,
    tints: Vec<[f32; 4]>,
    levels_cache: LevelCache,
    target: Option<RenderTarget>,
    rasterizer: Rasterizer,
    pyramid: DepthPyramid,
    tested: Vec<f32>,
    margins: Vec<f32>,
    stats: OcclusionStats,
}

/// The frame state the occlusion stage reads.
pub struct OcclusionInput<'a> {
    /// The pool.
    pub pool: &'a CharacterPool,
    /// The dual-quaternion tables, when skinning with DQS.
    pub dqs: Option<&'a DqsTable>,
    /// The skinning method.
    pub skin: SkinMethod,
    /// The frame's instances.
    pub instances: &'a [InstanceRecord],
    /// The candidates (frustum-visible instances) and the policy's view.
    pub select: &'a SelectInput<'a>,
    /// The camera.
    pub camera: &'a Camera,
    /// Scene time.
    pub time: f32,
    /// Most vertices a frame may hold.
    pub max_vertices: u64,
}

impl OcclusionPass {
    /// Buffers for a first frame.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets `levels[k]` (the policy's level of candidate `k`) to 0 for every candidate that the
    /// occluders hide. Fails only when the occluders alone exceed the frame's vertex limit or the
    /// rasterizer refuses them.
    pub fn run(
        &mut self,
        input: &OcclusionInput<'_>,
        settings: &OcclusionSettings,
        levels: &mut [u32],
    ) -> Result<(), super::FrameError> {
        let cam = input.camera;
        let candidates = input.select.candidates;
        let k = cam.projection_scale();
        let occluder = |c: &crowd_core::policy::Candidate| {
            settings.is_occluder(c.radius, c.distance, k, cam.near)
        };
        self.stats = OcclusionStats::default();
        self.margins.clear();
        self.margins.resize(input.instances.len(), f32::NAN);
        self.levels.clear();
        self.levels
            .extend(
                candidates
                    .iter()
                    .zip(levels.iter())
                    .map(|(c, &n)| if occluder(c) { n } else { 0 }),
            );
        crowd_core::plan::allocate(
            input.select,
            &self.levels,
            input.instances.len(),
            input.max_vertices,
            &mut self.plan,
        )?;
        self.stats.occluders = self.plan.instances.len() as u32;
        self.stats.occluder_vertices = self.plan.vertices;
        self.stats.occluder_triangles = self.plan.triangles;
        self.pyramid.levels.clear();
        if self.plan.instances.is_empty() {
            return Ok(());
        }
        self.draw_occluders(input)?;
        let (w, h) = (cam.width, cam.height);
        let depth = self.target.as_ref().map_or(&[][..], |t| t.depth());
        if !self.pyramid.rebuild(w, h, depth) {
            return Ok(());
        }

        let view = FootprintView::new(cam);
        let eye = cam.position;
        let (pool, instances, time) = (input.pool, input.instances, input.time);
        let pyramid = &self.pyramid;
        // Per candidate, NaN where untested; the buffer is kept from frame to frame.
        self.tested.clear();
        self.tested.resize(candidates.len(), f32::NAN);
        candidates
            .par_iter()
            .zip(levels.par_iter_mut())
            .zip(self.tested.par_iter_mut())
            .for_each(|((c, n), m)| {
                if *n == 0 || occluder(c) {
                    return;
                }
                let inst = &instances[c.id as usize];
                let Some(bounds) = clip_bounds(pool, inst) else {
                    return;
                };
                let s = sphere_relative(inst, bounds, eye, time);
                let Some(f) = sphere_footprint(&view, s.center, s.radius) else {
                    return;
                };
                *m = occlusion_margin(pyramid, &f);
                if *m > 0.0 {
                    *n = 0;
                }
            });
        for (c, &m) in candidates.iter().zip(&self.tested) {
            if !m.is_nan() {
                self.margins[c.id as usize] = m;
                self.stats.tested += 1;
                self.stats.occluded += u32::from(m > 0.0);
            }
        }
        Ok(())
    }

    /// Generates, skins and rasterizes (depth only) the occluders of `self.plan`.
    fn draw_occluders(&mut self, input: &OcclusionInput<'_>) -> Result<(), RasterError> {
        let cam = input.camera;
        stages::generate(
            input.pool,
            input.instances,
            &self.plan,
            &mut self.levels_cache,
            &mut self.indices,
        );
        stages::skin(
            input.pool,
            input.dqs,
            input.skin,
            input.instances,
            &self.plan,
            cam.position,
            input.time,
            &mut self.vertices,
        );
        self.tints.clear();
        self.tints.resize(self.plan.instances.len(), [1.0; 4]);
        let target = match &mut self.target {
            Some(t) if t.width() == cam.width && t.height() == cam.height => t,
            slot => slot.insert(RenderTarget::new(cam.width, cam.height)?),
        };
        let mut frame = FrameInput::new(
            &self.vertices,
            &self.indices,
            &input.pool.materials,
            &input.pool.textures,
            &self.tints,
            cam.view_proj_relative(),
        );
        frame.depth_only = true;
        target.clear([0.0; 4]);
        self.rasterizer.draw(target, &frame)?;
        Ok(())
    }

    /// What the last frame's stage did.
    pub fn stats(&self) -> &OcclusionStats {
        &self.stats
    }

    /// Each instance's occlusion margin in the last frame (see
    /// [`crowd_core::occlusion::occlusion_margin`]; `> 0` occluded), NaN where it was not tested.
    pub fn margins(&self) -> &[f32] {
        &self.margins
    }

    /// The occluders' depth pyramid of the last frame, `None` when it had no occluders.
    pub fn pyramid(&self) -> Option<&DepthPyramid> {
        (!self.pyramid.levels.is_empty()).then_some(&self.pyramid)
    }
}
