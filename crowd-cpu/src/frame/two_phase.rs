//! The CPU frame with occlusion on ([`super::occlusion`] says why it is exact): the frame is made
//! and drawn in two phases into the crowd's own image, which [`CpuCrowd::render`] then hands over.
//!
//! 1. Phase 1 (what the last frame saw, and the large instances): generate, skin, draw (after the
//!    ground, in its own draw, so that the primitive order is the ground's, then the crowd's).
//! 2. Phase 2: the rest of the plan tested against the phase-1 depth; the survivors are generated
//!    and skinned into the frame buffers after phase 1 and drawn into the same image.
//!
//! The plan lists phase 1, then phase 2, each in instance order (with occlusion off it is instance
//! order, as DESIGN.md says); offsets are the prefix sums of the counts in that order.

use super::cpu_time::process_cpu_ms;
use super::stages;
use super::{ms, CpuCrowd, FrameError, RenderOptions};
use crate::raster::{AfterBand, FrameInput, GroundMesh, RasterStats, RenderTarget, TintMode};
use crowd_core::frame::{FrameVertex, InstanceRecord};
use crowd_core::occlusion::OcclusionSettings;
use crowd_core::scene::Camera;
use crowd_core::shading::Ground;
use std::time::Instant;

impl CpuCrowd {
    /// Steps 3 to 5 with occlusion on, from `self.plan` (every instance in the frustum, planned):
    /// leaves the final plan and buffers, and the finished image in `self.image`.
    pub(super) fn update_two_phase(
        &mut self,
        instances: &[InstanceRecord],
        camera: &Camera,
        time: f32,
        settings: &OcclusionSettings,
    ) -> Result<(), FrameError> {
        let options = self.render_options;
        self.image_ready = None;
        std::mem::swap(&mut self.plan, &mut self.full_plan);
        self.triangle_stats = Default::default();
        self.draw_indices.clear();
        self.timings.raster = 0.0;
        self.timings.triangles = 0.0;
        self.draw_cpu_ms = 0.0;

        let t = Instant::now();
        self.occlusion.first_phase(
            &self.pool,
            instances,
            camera,
            time,
            settings,
            &self.full_plan,
            &mut self.plan,
        );
        self.timings.occlusion = ms(t);

        let t = Instant::now();
        self.index_len = 0;
        self.generate_from(instances, 0);
        self.timings.generate = ms(t);
        let t = Instant::now();
        self.vertex_len = 0;
        self.skin_from(instances, camera, time, 0);
        self.clear_tints();
        self.push_tints(instances, 0);
        self.timings.skin = ms(t);

        let t = Instant::now();
        let cpu = process_cpu_ms();
        let (w, h) = (camera.width, camera.height);
        let image = match self.image.take() {
            Some(i) if i.width() == w && i.height() == h => i,
            _ => RenderTarget::new(w, h)?,
        };
        let mut image = image;
        image.clear_to(&options.lighting);
        let mut stats = RasterStats::default();
        if options.ground {
            self.ground = GroundMesh::under_camera(camera, &Ground::default());
            let mut input = FrameInput::new(
                &[],
                &[],
                &self.pool.materials,
                &self.pool.textures,
                &[],
                camera.view_proj_relative(),
            );
            input.lighting = options.lighting;
            input.ground = Some(&self.ground);
            stats.add(&self.rasterizer.draw(&mut image, &input)?);
        }
        self.timings.raster += ms(t);
        // Phase 2's indices start after phase 1's.
        let phase_two = 3 * self.plan.triangles as usize;
        let first = self.draw_part(&mut image, camera, &options, 0, false);
        self.draw_cpu_ms += process_cpu_ms() - cpu;
        stats.add(&first?.0);

        let t = Instant::now();
        let start = self.occlusion.second_phase(
            &self.pool,
            instances,
            camera,
            time,
            &self.full_plan,
            image.depth(),
            image.ids(),
            &mut self.plan,
        );
        self.plan.culled = (instances.len() - self.plan.instances.len()) as u32;
        self.timings.occlusion += ms(t);

        // Phase 2's indices after phase 1's, in place (phase 1's stay as they were drawn).
        let t = Instant::now();
        self.generate_from(instances, start);
        self.timings.generate += ms(t);
        let t = Instant::now();
        self.skin_from(instances, camera, time, start);
        self.push_tints(instances, start);
        self.timings.skin += ms(t);

        let cpu = process_cpu_ms();
        let drawn = self.draw_part(&mut image, camera, &options, phase_two, true);
        self.draw_cpu_ms += process_cpu_ms() - cpu;
        let (second, scanned) = drawn?;
        stats.add(&second);
        let t = Instant::now();
        let (covered, ground) =
            self.occlusion
                .remember_scanned(image.ids(), &self.plan, instances.len(), scanned);
        self.timings.occlusion += ms(t);
        stats.covered_pixels = covered;
        stats.ground_pixels = ground;
        self.image_stats = stats;
        self.image = Some(image);
        self.image_ready = Some(options);
        Ok(())
    }

    /// Appends the tints, characters and instance ids of plan slots `from..`.
    pub(super) fn push_tints(&mut self, instances: &[InstanceRecord], from: usize) {
        for e in &self.plan.instances[from..] {
            let i = &instances[e.id as usize];
            self.tints.push(i.tint);
            self.slot_chars.push(i.character);
            self.slot_ids.push(e.id);
        }
    }

    /// Writes the indices of plan entries `start..` into the index buffer after the others, and
    /// makes them part of the frame. The buffer is only grown (by what no earlier frame needed),
    /// never cut: growing it between the phases would zero-fill phase 2's part before its indices
    /// are written.
    fn generate_from(&mut self, instances: &[InstanceRecord], start: usize) {
        let from = self.index_len;
        self.index_len = 3 * self.plan.triangles as usize;
        if self.indices.len() < self.index_len {
            self.indices.resize(self.index_len, 0);
        }
        stages::generate_entries(
            &self.pool,
            instances,
            &self.plan.instances[start..],
            &mut self.levels_cache,
            &mut self.indices[from..self.index_len],
        );
    }

    /// Skins plan entries `start..` into the vertex buffer after the others, and makes them part
    /// of the frame.
    fn skin_from(
        &mut self,
        instances: &[InstanceRecord],
        camera: &Camera,
        time: f32,
        start: usize,
    ) {
        let p = &self.plan.instances[start..];
        let base = p
            .first()
            .map_or(self.vertex_len, |e| e.vertex_offset as usize);
        let total = p
            .last()
            .map_or(base, |e| e.vertex_offset as usize + e.n as usize);
        self.vertex_len = total;
        // The buffer is only grown (by what no earlier frame needed), never cut: in a steady
        // frame no vertex is written twice, a default fill then the skinning.
        if self.vertices.len() < total {
            self.vertices.resize(total, FrameVertex::default());
        }
        stages::skin_entries(
            &self.pool,
            self.dqs.as_ref(),
            self.config.skin,
            instances,
            p,
            start,
            (camera.position, time),
            &mut self.vertices[base..total],
        );
    }

    /// Draws a phase into `image`: the frame's triangles from index `index_from` on (the vertex
    /// buffer as it is: phase 2's indices are the frame's own), through triangle culling when it
    /// is on (phase 2, `second`, against the phase-1 pyramid). Phase 1's draw fills the
    /// pyramid's first levels as it goes; phase 2's scans the finished image for the next frame
    /// and returns that scan's pixel counts (`occlusion::SeenBands::counts`).
    fn draw_part(
        &mut self,
        image: &mut RenderTarget,
        camera: &Camera,
        options: &RenderOptions,
        index_from: usize,
        second: bool,
    ) -> Result<(RasterStats, Option<(u64, u64)>), FrameError> {
        self.refresh_debug_tints(options);
        let tints = if options.debug_lod {
            &self.debug_tints
        } else {
            &self.tints
        };
        let vertices = &self.vertices[..self.vertex_len];
        let indices = &self.indices[index_from..self.index_len];
        let mut input = FrameInput::new(
            vertices,
            indices,
            &self.pool.materials,
            &self.pool.textures,
            tints,
            camera.view_proj_relative(),
        );
        input.lighting = options.lighting;
        // Phase 2 draws after instances that may come later in instance order: ranks keep the
        // image that of drawing in instance order.
        input.slot_order = Some(&self.slot_ids);
        input.tint_mode = if options.debug_lod {
            TintMode::Replace
        } else {
            TintMode::Multiply
        };
        let (w, h) = (camera.width, camera.height);
        // Everything this draw does beyond the triangle culler's own pass is the draw's: its
        // input, the kept list's copy for `render` (measured: 0.4 to 0.6 ms untimed for phase 1
        // of the default frame before it was counted).
        let draw_start = Instant::now();
        let triangles_before = self.timings.triangles;
        let mut part = std::mem::take(&mut self.part_indices);
        if self.config.triangle_culling {
            let t = Instant::now();
            let pyramid = if second {
                self.occlusion.pyramid()
            } else {
                None
            };
            let s = self.culler.run(w, h, &input, pyramid, &mut part);
            self.timings.triangles += ms(t);
            self.triangle_stats.add(&s?);
            input.indices = &part;
            input.projection = self.culler.projection(&input, w, h);
        }
        // The occlusion stage's passes over the image, done by the draw band by band while
        // each is in cache: phase 1's pyramid levels 0 and 1, the last draw's visibility scan.
        let (stats, scanned) = if second {
            let seen = self.occlusion.seen_bands(&self.plan, h);
            let hook = |b: usize, _: &[f32], ids: &[u32]| seen.scan(b, ids);
            input.after_band = Some(AfterBand(&hook));
            let stats = self.rasterizer.draw(image, &input);
            (stats, seen.counts())
        } else {
            let stats = match self.occlusion.pyramid_bands(w, h) {
                Some(bands) => {
                    let hook = |b: usize, d: &[f32], ids: &[u32]| bands.fill(b, d, ids);
                    input.after_band = Some(AfterBand(&hook));
                    let stats = self.rasterizer.draw(image, &input);
                    let complete = bands.complete();
                    self.occlusion.bands_filled_pyramid(complete);
                    stats
                }
                None => self.rasterizer.draw(image, &input),
            };
            (stats, None)
        };
        if self.config.triangle_culling {
            self.draw_indices.extend_from_slice(&part);
        }
        self.part_indices = part;
        self.timings.raster += ms(draw_start) - (self.timings.triangles - triangles_before);
        Ok((stats?, scanned))
    }

    /// With `--debug lod`, the per-slot level colours of the plan's slots.
    pub(super) fn refresh_debug_tints(&mut self, options: &RenderOptions) {
        if !options.debug_lod {
            return;
        }
        self.debug_tints.clear();
        let pool = &self.pool;
        self.debug_tints.extend(
            self.plan
                .instances
                .iter()
                .zip(&self.slot_chars)
                .map(|(e, &c)| {
                    let v = pool.characters[c as usize].vertex_count.max(1);
                    super::lod_color(e.n as f32 / v as f32)
                }),
        );
    }
}
