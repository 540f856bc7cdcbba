//! The crowd frame on the CPU (DESIGN.md "One frame", steps 2 to 5): cull, select, allocate,
//! generate and skin with rayon, into one vertex buffer and one index buffer that are reused from
//! frame to frame. Nothing is allocated per instance: every pass writes into disjoint ranges of
//! buffers sized once per frame (and only grown).
//!
//! ```no_run
//! # use crowd_cpu::frame::{CpuCrowd, CpuConfig};
//! # fn demo(pool: crowd_core::CharacterPool, instances: &[crowd_core::frame::InstanceRecord],
//! #         camera: &crowd_core::scene::Camera) -> Result<(), crowd_cpu::frame::FrameError> {
//! let mut crowd = CpuCrowd::new(pool, CpuConfig::default())?;
//! let plan = crowd.update(instances, camera, 1.0)?;
//! println!("{} visible, {} vertices", plan.instances.len(), plan.vertices);
//! # Ok(()) }
//! ```

pub mod allocate;
pub mod cpu_time;
pub mod fused;
pub mod occlusion;
pub mod occlusion_scan;
pub mod prepare;
pub mod split;
pub mod stages;
mod two_phase;

use crate::raster::{
    FrameInput, Ground, GroundMesh, Lighting, RasterError, RasterStats, Rasterizer, RenderTarget,
    TintMode, TriangleCullStats, TriangleCuller,
};
use crate::skin::{DqsTable, SkinMethod};
use crowd_core::cull::Frustum;
use crowd_core::frame::{FramePlan, FrameVertex, InstanceRecord};
use crowd_core::occlusion::OcclusionSettings;
use crowd_core::policy::{Candidate, Exec, LodPolicy, PolicySpec, SelectInput, View};
use crowd_core::pool::CharacterPool;
use crowd_core::scene::Camera;
use crowd_core::CoreError;
use rayon::prelude::*;
use serde::Serialize;
use std::ops::Range;
use std::time::Instant;

/// What can stop a CPU frame.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// An instance names a character or a clip that the pool does not have.
    #[error("instance {index}: {what}")]
    BadInstance {
        /// Instance index.
        index: usize,
        /// What is wrong.
        what: String,
    },
    /// The camera cannot make an image.
    #[error("camera: {0}")]
    BadCamera(String),
    /// A limit of the frame (its vertex or index count) was exceeded.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// The rasterizer refused the frame or the target.
    #[error(transparent)]
    Raster(#[from] RasterError),
}

/// How [`CpuCrowd::render`] draws.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Colour each instance by its level (`--debug lod`): blue at the coarsest, through green, to
    /// red at full detail, replacing the material colour.
    pub debug_lod: bool,
    /// Draw the ground.
    pub ground: bool,
    /// The light.
    pub lighting: Lighting,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            debug_lod: false,
            ground: true,
            lighting: Lighting::default(),
        }
    }
}

/// The `--debug lod` colour of a level that keeps `fraction` of the vertices: blue, green, red.
pub fn lod_color(fraction: f32) -> [f32; 4] {
    let f = fraction.clamp(0.0, 1.0);
    let (r, g, b) = if f < 0.5 {
        let k = f * 2.0;
        (0.0, k, 1.0 - k)
    } else {
        let k = (f - 0.5) * 2.0;
        (k, 1.0 - k, 0.0)
    };
    [0.05 + 0.95 * r, 0.05 + 0.95 * g, 0.05 + 0.95 * b, 1.0]
}

/// How a [`CpuCrowd`] draws.
#[derive(Clone, Debug, PartialEq)]
pub struct CpuConfig {
    /// The LOD policy.
    pub policy: PolicySpec,
    /// Frame vertex budget for the policy.
    pub budget: Option<u64>,
    /// Most vertices a frame may hold (a frame over it is an error that suggests a budget).
    pub max_vertices: u64,
    /// Linear blend or dual-quaternion skinning.
    pub skin: SkinMethod,
    /// Occlusion culling of instances hidden behind the nearest ones (`crowd_core::occlusion`);
    /// `None` turns it off. It never changes the image, only what is drawn to make it.
    pub occlusion: Option<OcclusionSettings>,
    /// Leave out of the draw the triangles that cannot change the image (back faces, no pixel
    /// covered, and with occlusion, phase-2 triangles behind phase 1's depth; see
    /// `crate::raster::TriangleCuller` and `frame/occlusion.rs`).
    /// The frame buffers and the plan keep every triangle; only the draw list shrinks.
    pub triangle_culling: bool,
}

impl Default for CpuConfig {
    fn default() -> Self {
        CpuConfig {
            policy: PolicySpec::default(),
            budget: None,
            max_vertices: 1 << 26,
            skin: SkinMethod::Linear,
            occlusion: None,
            triangle_culling: false,
        }
    }
}

/// Wall-clock milliseconds of each stage of the last frame (`raster` is 0 until a frame is drawn).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StageTimings {
    /// Frustum culling and compaction of the visible instances.
    pub cull: f64,
    /// LOD selection.
    pub select: f64,
    /// Occlusion culling: the occluders' depth and the tests against it (0 when off).
    pub occlusion: f64,
    /// Prefix sums into the frame plan.
    pub allocate: f64,
    /// Index generation (collapse-map walk).
    pub generate: f64,
    /// Vertex skinning.
    pub skin: f64,
    /// Triangle culling into the draw list (0 when off).
    pub triangles: f64,
    /// Rasterization.
    pub raster: f64,
    /// Everything above.
    pub total: f64,
}

/// The policies' loops on rayon's pool, in fixed chunks (integer sums: any split gives the same).
#[derive(Clone, Copy, Debug, Default)]
pub struct RayonExec;

const EXEC_CHUNK: usize = 2048;

impl Exec for RayonExec {
    fn for_chunks(&self, out: &mut [u32], f: &(dyn Fn(usize, &mut [u32]) + Sync)) {
        out.par_chunks_mut(EXEC_CHUNK)
            .enumerate()
            .for_each(|(i, c)| f(i * EXEC_CHUNK, c));
    }
    fn sum(&self, n: usize, f: &(dyn Fn(Range<usize>) -> u64 + Sync)) -> u64 {
        (0..n.div_ceil(EXEC_CHUNK))
            .into_par_iter()
            .map(|i| f(i * EXEC_CHUNK..((i + 1) * EXEC_CHUNK).min(n)))
            .sum()
    }
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// The CPU reference backend: a pool of characters and the buffers of the last frame.
#[derive(Debug)]
pub struct CpuCrowd {
    pool: CharacterPool,
    config: CpuConfig,
    policy: Box<dyn LodPolicy>,
    dqs: Option<DqsTable>,
    camera: Camera,
    time: f32,
    margins: Vec<f32>,
    counts: Vec<u32>,
    scratch: stages::CullScratch,
    fused: fused::FusedScratch,
    candidates: Vec<Candidate>,
    levels: Vec<u32>,
    allocate_scratch: allocate::AllocateScratch,
    plan: FramePlan,
    /// The frame's vertices are `vertices[..vertex_len]`: with occlusion the buffer is only grown,
    /// so that a frame never writes its vertices twice (a default fill, then the skinning).
    vertices: Vec<FrameVertex>,
    vertex_len: usize,
    /// The frame's indices are `indices[..index_len]`, for the same reason: the two-phase frame
    /// writes phase 2's after phase 1's, and growing the buffer between them would first fill
    /// phase 2's part with zeros, 12 bytes per triangle written twice.
    indices: Vec<u32>,
    index_len: usize,
    levels_cache: stages::LevelCache,
    tints: Vec<[f32; 4]>,
    debug_tints: Vec<[f32; 4]>,
    slot_chars: Vec<u32>,
    /// Per plan slot, its instance id: the raster's order for exact depth ties.
    slot_ids: Vec<u32>,
    rasterizer: Rasterizer,
    ground: GroundMesh,
    occlusion: occlusion::OcclusionPass,
    culler: TriangleCuller,
    draw_indices: Vec<u32>,
    triangle_stats: TriangleCullStats,
    timings: StageTimings,
    cpu_time: cpu_time::FrameCpuTime,
    /// With occlusion on: the process CPU time of this frame's draws so far (ms, all threads).
    draw_cpu_ms: f64,
    /// With occlusion on: the plan before occlusion (every instance in the frustum).
    full_plan: FramePlan,
    /// With occlusion on: the image the two phases drew, and the options it was drawn with
    /// (`None` once handed over or when stale).
    image: Option<RenderTarget>,
    image_ready: Option<RenderOptions>,
    image_stats: RasterStats,
    /// The options the two phases draw with (see [`CpuCrowd::set_render_options`]).
    render_options: RenderOptions,
    /// One phase's draw list (triangle culling with occlusion).
    part_indices: Vec<u32>,
}

impl CpuCrowd {
    /// A crowd drawing characters of `pool` as `config` says.
    pub fn new(pool: CharacterPool, config: CpuConfig) -> Result<Self, FrameError> {
        let dqs = (config.skin == SkinMethod::DualQuat).then(|| DqsTable::new(&pool));
        Ok(CpuCrowd {
            policy: config.policy.build(config.budget),
            dqs,
            pool,
            config,
            camera: Camera::default(),
            time: 0.0,
            margins: Vec::new(),
            counts: Vec::new(),
            scratch: stages::CullScratch::default(),
            fused: fused::FusedScratch::default(),
            candidates: Vec::new(),
            levels: Vec::new(),
            allocate_scratch: allocate::AllocateScratch::default(),
            plan: FramePlan::default(),
            vertices: Vec::new(),
            vertex_len: 0,
            indices: Vec::new(),
            index_len: 0,
            levels_cache: stages::LevelCache::default(),
            tints: Vec::new(),
            debug_tints: Vec::new(),
            slot_chars: Vec::new(),
            slot_ids: Vec::new(),
            rasterizer: Rasterizer::new(),
            ground: GroundMesh::default(),
            occlusion: occlusion::OcclusionPass::new(),
            culler: TriangleCuller::new(),
            draw_indices: Vec::new(),
            triangle_stats: TriangleCullStats::default(),
            timings: StageTimings::default(),
            cpu_time: cpu_time::FrameCpuTime::default(),
            draw_cpu_ms: 0.0,
            full_plan: FramePlan::default(),
            image: None,
            image_ready: None,
            image_stats: RasterStats::default(),
            render_options: RenderOptions::default(),
            part_indices: Vec::new(),
        })
    }

    /// Changes the LOD policy and budget for the next frames.
    pub fn set_policy(&mut self, policy: PolicySpec, budget: Option<u64>) {
        self.config.policy = policy;
        self.config.budget = budget;
        self.policy = policy.build(budget);
    }

    /// How the next frames will be drawn. With occlusion on, [`Self::update`] draws the frame (it
    /// needs the first phase's depth) with these options, and [`Self::render`] with the same options
    /// hands that image over; with other options it draws the frame again.
    pub fn set_render_options(&mut self, options: RenderOptions) {
        self.render_options = options;
    }

    /// Runs steps 2 to 5 for `instances` seen by `camera` at scene time `time`: the frame plan and
    /// the frame buffers (read them with [`Self::plan`], [`Self::vertices`], [`Self::indices`]).
    pub fn update(
        &mut self,
        instances: &[InstanceRecord],
        camera: &Camera,
        time: f32,
    ) -> Result<&FramePlan, FrameError> {
        if let Some(p) = camera.problem() {
            return Err(FrameError::BadCamera(p));
        }
        if instances.len() > u32::MAX as usize {
            return Err(FrameError::BadInstance {
                index: u32::MAX as usize,
                what: "more than 2^32 instances".into(),
            });
        }
        let t_all = Instant::now();
        let cpu_all = cpu_time::process_cpu_ms();
        self.cpu_time = cpu_time::FrameCpuTime {
            without_raster: f64::NAN,
        };
        self.camera = *camera;
        self.time = time;
        let eye = camera.position;
        let frustum = Frustum::from_view_proj(&camera.view_proj_relative());

        let view = View {
            projection_scale: camera.projection_scale(),
            near: camera.near,
        };
        // Cull, select and allocate in one pass where the policy allows (frame/fused.rs).
        let fused = self.plan_fused(instances, &frustum, view)?;
        if fused {
            self.candidates.clear();
        }
        let t = Instant::now();
        let bad = (!fused)
            .then(|| {
                stages::cull(
                    &self.pool,
                    instances,
                    &frustum,
                    eye,
                    time,
                    &mut self.margins,
                    &mut self.counts,
                    &mut self.scratch,
                    &mut self.candidates,
                )
            })
            .flatten();
        if let Some(index) = bad {
            self.plan = FramePlan::default();
            let i = &instances[index];
            return Err(FrameError::BadInstance {
                index,
                what: format!(
                    "character {} clip {} is not in the pool ({} characters)",
                    i.character,
                    i.clip,
                    self.pool.characters.len()
                ),
            });
        }
        if !fused {
            self.timings.cull = ms(t);
        }

        self.timings.occlusion = 0.0;
        if !fused {
            // The fused pass made its own input; the stages need theirs.
            let t = Instant::now();
            let input = SelectInput::new(&self.pool, view, &self.candidates);
            self.levels.resize(self.candidates.len(), 0);
            self.policy.select(&input, &RayonExec, &mut self.levels);
            self.timings.select = ms(t);

            let t = Instant::now();
            let alloc = allocate::allocate(
                &input,
                &self.levels,
                instances.len(),
                self.config.max_vertices,
                &mut self.plan,
                &mut self.allocate_scratch,
            );
            self.timings.allocate = ms(t);
            alloc?;
        }

        if let Some(settings) = self.config.occlusion {
            // Generation, skinning and the draw happen in two phases (frame/two_phase.rs).
            if let Err(e) = self.update_two_phase(instances, camera, time, &settings) {
                self.plan = FramePlan::default();
                return Err(e);
            }
            self.timings.total = ms(t_all);
            self.cpu_time.without_raster = cpu_time::process_cpu_ms() - cpu_all - self.draw_cpu_ms;
            return Ok(&self.plan);
        }
        self.image_ready = None;
        self.timings.generate = self.generate_plan(instances);

        let t = Instant::now();
        stages::skin(
            &self.pool,
            self.dqs.as_ref(),
            self.config.skin,
            instances,
            &self.plan,
            eye,
            time,
            &mut self.vertices,
        );
        self.vertex_len = self.vertices.len();
        self.index_len = self.indices.len();
        self.clear_tints();
        self.push_tints(instances, 0);
        self.timings.skin = ms(t);

        self.cpu_time.without_raster = cpu_time::process_cpu_ms() - cpu_all;
        let t = Instant::now();
        self.triangle_stats = TriangleCullStats::default();
        if self.config.triangle_culling {
            let input = FrameInput::new(
                &self.vertices[..self.vertex_len],
                &self.indices[..self.index_len],
                &self.pool.materials,
                &self.pool.textures,
                &self.tints,
                camera.view_proj_relative(),
            );
            // Occlusion is off on this path: no occluders.
            let occluders = None;
            let culled = self.culler.run(
                camera.width,
                camera.height,
                &input,
                occluders,
                &mut self.draw_indices,
            );
            match culled {
                Ok(s) => self.triangle_stats = s,
                Err(e) => {
                    self.plan = FramePlan::default();
                    return Err(e.into());
                }
            }
        }
        self.timings.triangles = ms(t);
        self.timings.raster = 0.0;
        self.timings.total = ms(t_all);
        Ok(&self.plan)
    }

    /// The plan's indices into the frame index buffer (step 5's generation); its milliseconds.
    fn generate_plan(&mut self, instances: &[InstanceRecord]) -> f64 {
        let t = Instant::now();
        stages::generate(
            &self.pool,
            instances,
            &self.plan,
            &mut self.levels_cache,
            &mut self.indices,
        );
        ms(t)
    }

    /// Forgets the per-slot tints, characters and instance ids of the last frame.
    fn clear_tints(&mut self) {
        self.tints.clear();
        self.slot_chars.clear();
        self.slot_ids.clear();
    }

    /// Draws the last frame (see [`Self::update`]) onto `target`, cleared first, with the camera of
    /// that frame; the raster time goes into the timings and their total. With occlusion or triangle
    /// culling on, `target` must have the camera's size (what they left out is invisible at that
    /// size only).
    pub fn render(
        &mut self,
        target: &mut RenderTarget,
        options: &RenderOptions,
    ) -> Result<RasterStats, FrameError> {
        let t = Instant::now();
        let cam = self.camera;
        let culled = self.config.occlusion.is_some() || self.config.triangle_culling;
        if culled && (target.width(), target.height()) != (cam.width, cam.height) {
            // What was left out is invisible at the camera's size, not necessarily at another.
            return Err(FrameError::BadCamera(format!(
                "the target is {}x{} but occlusion and triangle culling culled for the camera's {}x{}",
                target.width(),
                target.height(),
                cam.width,
                cam.height
            )));
        }
        if self.image_ready.as_ref() == Some(options) {
            // The two phases drew this frame with these options: hand the image over (the old
            // target's buffers are reused for the next frame).
            if let Some(image) = self.image.as_mut() {
                std::mem::swap(target, image);
                self.image_ready = None;
                return Ok(self.image_stats);
            }
        }
        self.refresh_debug_tints(options);
        let tints = if options.debug_lod {
            &self.debug_tints
        } else {
            &self.tints
        };
        let indices = if self.config.triangle_culling {
            &self.draw_indices
        } else {
            &self.indices[..self.index_len]
        };
        let mut input = FrameInput::new(
            &self.vertices[..self.vertex_len],
            indices,
            &self.pool.materials,
            &self.pool.textures,
            tints,
            cam.view_proj_relative(),
        );
        input.lighting = options.lighting;
        input.slot_order = Some(&self.slot_ids);
        if self.config.triangle_culling {
            input.projection = self
                .culler
                .projection(&input, target.width(), target.height());
        }
        input.tint_mode = if options.debug_lod {
            TintMode::Replace
        } else {
            TintMode::Multiply
        };
        if options.ground {
            self.ground = GroundMesh::under_camera(&cam, &Ground::default());
            input.ground = Some(&self.ground);
        }
        target.clear_to(&input.lighting);
        let stats = self.rasterizer.draw(target, &input)?;
        self.timings.raster = ms(t);
        self.timings.total += self.timings.raster;
        Ok(stats)
    }

    /// The pool.
    pub fn pool(&self) -> &CharacterPool {
        &self.pool
    }

    /// The configuration.
    pub fn config(&self) -> &CpuConfig {
        &self.config
    }

    /// The last frame's plan.
    pub fn plan(&self) -> &FramePlan {
        &self.plan
    }

    /// The last frame's vertex buffer.
    pub fn vertices(&self) -> &[FrameVertex] {
        &self.vertices[..self.vertex_len]
    }

    /// The last frame's index buffer.
    pub fn indices(&self) -> &[u32] {
        &self.indices[..self.index_len]
    }

    /// Each plan slot's instance tint, linear RGBA.
    pub fn tints(&self) -> &[[f32; 4]] {
        &self.tints
    }

    /// The last frame's cull margin of every instance (NaN for none), see
    /// [`Frustum::sphere_margin`]: cross-validation uses it to find near ties.
    pub fn margins(&self) -> &[f32] {
        &self.margins
    }

    /// The camera and scene time of the last frame.
    pub fn view(&self) -> (&Camera, f32) {
        (&self.camera, self.time)
    }

    /// What occlusion culling did in the last frame (all zero when it is off).
    pub fn occlusion_stats(&self) -> occlusion::OcclusionStats {
        // The pass never runs when occlusion is off (the config is fixed at `new`).
        *self.occlusion.stats()
    }

    /// Each instance's occlusion margin in the last frame (`> 0`: hidden and removed), NaN where
    /// it was not tested; empty when occlusion is off. For near-tie checks of a future GPU
    /// occlusion stage (cross-validation runs with occlusion off today).
    pub fn occlusion_margins(&self) -> &[f32] {
        self.occlusion.margins()
    }

    /// The last frame's phase-1 depth pyramid (the ground at the far plane), `None` when
    /// occlusion is off or before a frame: what its tests read, for benchmarks and tools.
    pub fn occlusion_pyramid(&self) -> Option<&crowd_core::occlusion::DepthPyramid> {
        self.occlusion.pyramid()
    }

    /// What triangle culling did in the last frame (all zero when it is off).
    pub fn triangle_stats(&self) -> &TriangleCullStats {
        &self.triangle_stats
    }

    /// The triangles the last frame draws: the draw list's with triangle culling, else the plan's.
    pub fn drawn_triangles(&self) -> u64 {
        if self.config.triangle_culling {
            (self.draw_indices.len() / 3) as u64
        } else {
            self.plan.triangles
        }
    }

    /// The stage timings of the last frame.
    pub fn timings(&self) -> &StageTimings {
        &self.timings
    }

    /// The process CPU time of the last [`Self::update`] (all threads; NaN where not measured).
    pub fn cpu_time(&self) -> &cpu_time::FrameCpuTime {
        &self.cpu_time
    }
}
