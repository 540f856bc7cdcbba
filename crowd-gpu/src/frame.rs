//! [`GpuCrowd`]: the crowd frame on the GPU, in the style of the wgpu ecosystem's renderers (glyphon,
//! egui-wgpu): `new` uploads the pool and builds the pipelines, `update` writes the frame's instances,
//! camera and time, `encode` records the compute passes, `draw` records the one indexed indirect draw
//! (after the ground) into the app's render pass.

use crate::bindings;
use crate::capacity::Capacities;
use crate::device::{check_device, WORKGROUP_SIZE};
use crate::error::{GpuError, Result};
use crate::layout::{policy, words::*, FrameStats, FrameUniform};
use crate::pipelines::{Pipelines, TargetFormats};
use crate::pool_upload::PoolBuffers;
use crate::scan::{ScanKind, Scans};
use crate::stats::StatsRing;
use crate::timestamps::{Timestamps, RASTER};
use crowd_core::anim::SkinMethod;
use crowd_core::cull::Frustum;
use crowd_core::frame::{FrameVertex, InstanceRecord, PlannedInstance};
use crowd_core::policy::paper::tri_factor;
use crowd_core::policy::PolicySpec;
use crowd_core::scene::Camera;
use crowd_core::shading::{Ground, GroundMesh, Lighting};
use crowd_core::CharacterPool;

/// Budget-search rounds encoded per frame: one to test the interval's upper end, then one per
/// halving of an interval of at most 2^31 f32 bit patterns.
pub const SEARCH_ROUNDS: u32 = 33;

/// How a [`GpuCrowd`] renders and how large its frames may be.
#[derive(Clone, Debug, PartialEq)]
pub struct GpuCrowdConfig {
    /// Colour target format (an sRGB format gets linear output; another is encoded in the shader).
    pub color_format: wgpu::TextureFormat,
    /// Depth format (Depth32Float, as the CPU).
    pub depth_format: wgpu::TextureFormat,
    /// MSAA samples of the app's render pass.
    pub sample_count: u32,
    /// A second colour target with each pixel's plan slot (`R32Uint`), for the instance-id image.
    pub id_format: Option<wgpu::TextureFormat>,
    /// Instances the buffers hold before `update` must grow them.
    pub max_instances: u32,
    /// The LOD policy.
    pub policy: PolicySpec,
    /// Frame vertex budget (`--budget`); the vertex capacity follows from it.
    pub budget: Option<u64>,
    /// Skinning method.
    pub skin: SkinMethod,
    /// The light.
    pub lighting: Lighting,
    /// The ground drawn before the crowd, or none.
    pub ground: Option<Ground>,
    /// Recompute the CPU rasterizer's barycentrics and depth per fragment where the adapter has
    /// `PRIMITIVE_INDEX` (images then agree with crowd-cpu's pixel for pixel, textures included;
    /// writing the depth costs the early depth test). The headless renderer turns it on.
    pub exact_raster: bool,
}

impl GpuCrowdConfig {
    /// Defaults for a colour format: Depth32Float, one sample, no id target, 1024 instances, the
    /// default policy (`screen:1`) without a budget, linear blend skinning, the default light and
    /// ground, hardware interpolation.
    pub fn new(color_format: wgpu::TextureFormat) -> Self {
        GpuCrowdConfig {
            color_format,
            depth_format: wgpu::TextureFormat::Depth32Float,
            sample_count: 1,
            id_format: None,
            max_instances: 1024,
            policy: PolicySpec::default(),
            budget: None,
            skin: SkinMethod::Linear,
            lighting: Lighting::default(),
            ground: Some(Ground::default()),
            exact_raster: false,
        }
    }
}

/// Buffers and bind groups sized by the capacities (some buffers are only reached through their
/// bind groups, and are kept here with them).
#[allow(dead_code)]
struct FrameResources {
    uniform: wgpu::Buffer,
    instances: wgpu::Buffer,
    char_select: wgpu::Buffer,
    elements: wgpu::Buffer,
    candidates: wgpu::Buffer,
    weights: wgpu::Buffer,
    plan: wgpu::Buffer,
    state: wgpu::Buffer,
    args: wgpu::Buffer,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    ground_vertices: wgpu::Buffer,
    ground_indices: wgpu::Buffer,
    scans: Scans,
    args_group: wgpu::BindGroup,
    bg_args: wgpu::BindGroup,
    bg_cull: wgpu::BindGroup,
    bg_select: wgpu::BindGroup,
    bg_allocate: wgpu::BindGroup,
    bg_generate: wgpu::BindGroup,
    bg_skin: wgpu::BindGroup,
    bg_skin_dqs: Option<wgpu::BindGroup>,
    bg_draw: wgpu::BindGroup,
    /// Group 1 of skin per vertex-buffer chunk.
    vertex_groups: Vec<wgpu::BindGroup>,
    /// Group 1 of generate per index-buffer chunk.
    triangle_groups: Vec<wgpu::BindGroup>,
    _chunk_params: wgpu::Buffer,
    _srgb: wgpu::Buffer,
    /// Whether the draw recomputes the CPU's barycentrics this frame.
    exact: bool,
}

/// The sRGB encoder's decision thresholds as crowd-cpu's rasterizer makes them: byte b (>= 1) is the
/// nearest code from `decode((b - 0.5) / 255)`, computed in f64 and rounded to f32; entry 0 is 0.
pub fn srgb_thresholds() -> [f32; 256] {
    let decode = |c: f64| {
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    std::array::from_fn(|b| {
        if b == 0 {
            0.0
        } else {
            decode((b as f64 - 0.5) / 255.0) as f32
        }
    })
}

fn begin<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    ts: Option<&'e Timestamps>,
    stage: usize,
    label: &str,
) -> wgpu::ComputePass<'e> {
    encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: Some(label),
        timestamp_writes: ts.map(|t| t.compute_writes(stage)),
    })
}

/// The first `bytes` of `b` (at least 16, at most all of it) as a binding.
fn first_chunk(b: &wgpu::Buffer, bytes: u64) -> wgpu::BindingResource<'_> {
    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
        buffer: b,
        offset: 0,
        size: wgpu::BufferSize::new(bytes.min(b.size()).max(16)),
    })
}

fn e(b: &wgpu::Buffer) -> wgpu::BindingResource<'_> {
    b.as_entire_binding()
}

fn buffer(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16).div_ceil(4) * 4,
        usage,
        mapped_at_creation: false,
    })
}

impl FrameResources {
    fn new(
        device: &wgpu::Device,
        pool: &PoolBuffers,
        p: &Pipelines,
        caps: &Capacities,
        dqs: Option<&wgpu::Buffer>,
    ) -> FrameResources {
        use wgpu::BufferUsages as U;
        let n = caps.instances as u64;
        let st = U::STORAGE | U::COPY_DST;
        let uniform = buffer(
            device,
            "frame uniform",
            std::mem::size_of::<FrameUniform>() as u64,
            U::UNIFORM | U::COPY_DST,
        );
        let instances = buffer(device, "instances", n * 64, st);
        let char_select = buffer(
            device,
            "char select",
            pool.char_select.len() as u64 * 32,
            st,
        );
        let elements = buffer(device, "scan elements", n * 16, st | U::COPY_SRC);
        let candidates = buffer(device, "candidates", n * 20, st | U::COPY_SRC);
        let weights = buffer(device, "paper weights", n * 4, st);
        let plan = buffer(device, "plan", n * 20, st | U::COPY_SRC);
        let state = buffer(
            device,
            "frame state",
            STATE_WORDS as u64 * 4,
            st | U::COPY_SRC,
        );
        let args = buffer(
            device,
            "frame args",
            ARGS_WORDS as u64 * 4,
            U::STORAGE | U::INDIRECT | U::COPY_SRC,
        );
        let vertices = buffer(
            device,
            "frame vertices",
            caps.vertices as u64 * std::mem::size_of::<FrameVertex>() as u64,
            U::STORAGE | U::VERTEX | U::COPY_SRC,
        );
        let indices = buffer(
            device,
            "frame indices",
            caps.indices as u64 * 4,
            U::STORAGE | U::INDEX | U::COPY_SRC,
        );
        let ground_vertices = buffer(
            device,
            "ground vertices",
            (GroundMesh::MAX_VERTICES * 48) as u64,
            U::VERTEX | U::COPY_DST,
        );
        let ground_indices = buffer(
            device,
            "ground indices",
            (GroundMesh::MAX_INDICES * 4) as u64,
            U::INDEX | U::COPY_DST,
        );
        let scans = Scans::new(
            device,
            caps.instances,
            &elements,
            &state,
            &p.args_group_layout,
        );
        let args_group = bindings::group(device, "args", &p.args_group_layout, &[e(&args)]);
        let bg_args = bindings::group(device, "args", &p.args_layout, &[e(&uniform), e(&state)]);
        let bg_cull = bindings::group(
            device,
            "cull",
            &p.cull_layout,
            &[
                e(&uniform),
                e(&instances),
                e(&pool.characters),
                e(&pool.clips),
                e(&elements),
                e(&state),
                e(&candidates),
            ],
        );
        let bg_select = bindings::group(
            device,
            "select",
            &p.select_layout,
            &[
                e(&uniform),
                e(&candidates),
                e(&char_select),
                e(&pool.lod),
                e(&elements),
                e(&weights),
                e(&state),
            ],
        );
        let bg_allocate = bindings::group(
            device,
            "allocate",
            &p.allocate_layout,
            &[
                e(&uniform),
                e(&candidates),
                e(&elements),
                e(&plan),
                e(&state),
            ],
        );
        let bg_generate = bindings::group(
            device,
            "generate",
            &p.generate_layout,
            &[
                e(&plan),
                e(&instances),
                e(&pool.characters),
                e(&pool.triangles),
                e(&pool.collapse),
                e(&state),
            ],
        );
        let skin_group = |joints: &wgpu::Buffer| {
            bindings::group(
                device,
                "skin",
                &p.skin_layout,
                &[
                    e(&uniform),
                    e(&plan),
                    e(&instances),
                    e(&pool.characters),
                    e(&pool.clips),
                    e(&pool.vertices),
                    e(joints),
                    e(&state),
                ],
            )
        };
        let bg_skin = skin_group(&pool.palettes);
        let bg_skin_dqs = dqs.map(skin_group);
        // The frame buffers in chunks of one binding each (DESIGN.md: split what is larger than the
        // adapter's largest binding): chunk k's parameters at 256 * k in one uniform buffer.
        let vertex_chunks = caps.vertices.div_ceil(caps.vertex_chunk).max(1);
        let triangles = caps.indices / 3;
        let triangle_chunks = triangles.div_ceil(caps.triangle_chunk).max(1);
        let mut chunk_bytes = vec![0u8; 256 * (vertex_chunks + triangle_chunks) as usize];
        let mut put = |slot: u32, base: u32, len: u32| {
            let p = crate::layout::ChunkParams {
                base,
                len,
                _pad0: 0,
                _pad1: 0,
            };
            let at = 256 * slot as usize;
            chunk_bytes[at..at + 16].copy_from_slice(bytemuck::bytes_of(&p));
        };
        for k in 0..vertex_chunks {
            let base = k * caps.vertex_chunk;
            put(k, base, caps.vertex_chunk.min(caps.vertices - base));
        }
        for k in 0..triangle_chunks {
            let base = k * caps.triangle_chunk;
            put(
                vertex_chunks + k,
                base,
                caps.triangle_chunk.min(triangles - base.min(triangles)),
            );
        }
        let chunk_params = wgpu::util::DeviceExt::create_buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("chunk params"),
                contents: &chunk_bytes,
                usage: U::UNIFORM,
            },
        );
        let chunk_group = |slot: u32, buffer: &wgpu::Buffer, offset: u64, size: u64| {
            bindings::group(
                device,
                "frame buffer chunk",
                &p.chunk_layout,
                &[
                    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &chunk_params,
                        offset: 256 * slot as u64,
                        size: wgpu::BufferSize::new(16),
                    }),
                    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer,
                        offset,
                        size: wgpu::BufferSize::new(size.max(16)),
                    }),
                ],
            )
        };
        let vb = std::mem::size_of::<FrameVertex>() as u64;
        let vertex_groups: Vec<wgpu::BindGroup> = (0..vertex_chunks)
            .map(|k| {
                let base = (k * caps.vertex_chunk) as u64;
                let len = (caps.vertex_chunk as u64).min(caps.vertices as u64 - base);
                chunk_group(
                    k,
                    &vertices,
                    base * vb,
                    (len * vb).min(vertices.size() - base * vb),
                )
            })
            .collect();
        let triangle_groups: Vec<wgpu::BindGroup> = (0..triangle_chunks)
            .map(|k| {
                let base = (k * caps.triangle_chunk) as u64;
                let len = (caps.triangle_chunk as u64).min((triangles as u64).saturating_sub(base));
                chunk_group(
                    vertex_chunks + k,
                    &indices,
                    base * 12,
                    (len * 12).min(indices.size() - base * 12),
                )
            })
            .collect();
        // the exact-barycentrics draw reads the first chunk of each frame buffer (one binding);
        // triangles beyond it fall back to the hardware's interpolation, per fragment
        let exact = p.exact;
        let srgb = wgpu::util::DeviceExt::create_buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("sRGB thresholds"),
                contents: bytemuck::cast_slice(&srgb_thresholds()),
                usage: U::UNIFORM,
            },
        );
        let bg_draw = bindings::group(
            device,
            "draw",
            &p.draw_layout,
            &[
                e(&uniform),
                e(&pool.materials),
                e(&plan),
                e(&instances),
                wgpu::BindingResource::TextureView(&pool.texture_view),
                e(&pool.characters),
                e(&srgb),
                first_chunk(&indices, caps.triangle_chunk as u64 * 12),
                first_chunk(&vertices, caps.vertex_chunk as u64 * vb),
            ],
        );
        FrameResources {
            uniform,
            instances,
            char_select,
            elements,
            candidates,
            weights,
            plan,
            state,
            args,
            vertices,
            indices,
            ground_vertices,
            ground_indices,
            scans,
            args_group,
            bg_args,
            bg_cull,
            bg_select,
            bg_allocate,
            bg_generate,
            bg_skin,
            bg_skin_dqs,
            bg_draw,
            vertex_groups,
            triangle_groups,
            _chunk_params: chunk_params,
            _srgb: srgb,
            exact,
        }
    }
}

/// The GPU crowd renderer.
pub struct GpuCrowd {
    device: wgpu::Device,
    pool: PoolBuffers,
    pipelines: Pipelines,
    config: GpuCrowdConfig,
    caps: Capacities,
    res: FrameResources,
    stats: StatsRing,
    timestamps: Option<Timestamps>,
    dqs: Option<wgpu::Buffer>,
    debug_lod: bool,
    frame: u64,
    instance_count: u32,
    ground: bool,
    /// Indices of the ground mesh written this frame.
    ground_indices: u32,
    ran: [bool; 6],
}

/// The policy code and parameters of the frame uniform, and the budget the GPU fits.
fn policy_fields(spec: PolicySpec, budget: Option<u64>) -> (u32, f32, f32, u32) {
    let clamp = |b: u64| b.min(u32::MAX as u64 - 1) as u32;
    let no_budget = u32::MAX;
    match spec {
        PolicySpec::Full => (policy::FULL, 1.0, 0.0, budget.map_or(no_budget, clamp)),
        PolicySpec::Fixed { ratio } => (policy::FIXED, ratio, 0.0, budget.map_or(no_budget, clamp)),
        PolicySpec::Screen { pixels } => {
            (policy::SCREEN, pixels, 0.0, budget.map_or(no_budget, clamp))
        }
        PolicySpec::Paper { n, alpha } => {
            // crowd_core::policy::paper::Paper::effective_budget, and 1 / alpha as `weight` divides
            let effective = budget.map_or(n, |b| b.min(n));
            (policy::PAPER, 0.0, 1.0 / alpha, clamp(effective))
        }
    }
}

impl GpuCrowd {
    /// Uploads `pool`, builds the pipelines for `config`'s targets and sizes the frame buffers from
    /// its budget and instance count (capped to the device's bindings: see [`GpuCrowd::capacities`]).
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        pool: &CharacterPool,
        config: &GpuCrowdConfig,
    ) -> Result<GpuCrowd> {
        check_device(device)?;
        let pool_buffers = PoolBuffers::new(device, queue, pool)?;
        let pipelines = Pipelines::new(
            device,
            &TargetFormats {
                color: config.color_format,
                depth: config.depth_format,
                id: config.id_format,
                sample_count: config.sample_count,
                exact: config.exact_raster,
            },
        );
        let caps = Capacities::new(
            &device.limits(),
            &pool_buffers,
            config.max_instances,
            config.budget,
        );
        let dqs = if config.skin == SkinMethod::DualQuat {
            Some(crate::pool_upload::upload_dqs(device, pool)?)
        } else {
            None
        };
        let res = FrameResources::new(device, &pool_buffers, &pipelines, &caps, dqs.as_ref());
        Ok(GpuCrowd {
            dqs,
            debug_lod: false,
            device: device.clone(),
            stats: StatsRing::new(device),
            timestamps: Timestamps::new(device, queue),
            pool: pool_buffers,
            pipelines,
            config: config.clone(),
            caps,
            res,
            frame: 0,
            instance_count: 0,
            ground: false,
            ground_indices: 0,
            ran: [false; 6],
        })
    }

    /// The frame's capacities, and what was capped to fit the device.
    pub fn capacities(&self) -> &Capacities {
        &self.caps
    }

    /// The configuration.
    pub fn config(&self) -> &GpuCrowdConfig {
        &self.config
    }

    /// Changes the LOD policy and budget from the next `update` (the buffers are resized when the
    /// budget needs more vertices than they hold).
    pub fn set_policy(&mut self, spec: PolicySpec, budget: Option<u64>) {
        self.config.policy = spec;
        self.config.budget = budget;
        self.resize_if_needed(self.caps.instances);
    }

    /// Changes the skinning method from the next `update`; dual quaternions need the pool's DQS
    /// table, made (once) from `pool`, which must be the pool this crowd was made with.
    pub fn set_skin(&mut self, pool: &CharacterPool, skin: SkinMethod) -> Result<()> {
        self.config.skin = skin;
        if skin == SkinMethod::DualQuat && self.dqs.is_none() {
            self.dqs = Some(crate::pool_upload::upload_dqs(&self.device, pool)?);
            self.res = FrameResources::new(
                &self.device,
                &self.pool,
                &self.pipelines,
                &self.caps,
                self.dqs.as_ref(),
            );
        }
        Ok(())
    }

    /// Colours each instance by its level instead of its material (`--debug lod`), from the next
    /// `update`.
    pub fn set_debug_lod(&mut self, on: bool) {
        self.debug_lod = on;
    }

    /// The skinning the GPU runs: dual quaternions only with a DQS table (as crowd-cpu).
    fn skin_method(&self) -> SkinMethod {
        if self.dqs.is_some() {
            self.config.skin
        } else {
            SkinMethod::Linear
        }
    }

    fn resize_if_needed(&mut self, instances: u32) {
        let caps = Capacities::new(
            &self.device.limits(),
            &self.pool,
            instances.max(self.caps.instances),
            self.config.budget,
        );
        if caps != self.caps {
            self.res = FrameResources::new(
                &self.device,
                &self.pool,
                &self.pipelines,
                &caps,
                self.dqs.as_ref(),
            );
            self.caps = caps;
        }
    }

    /// Writes the frame: instances, camera and scene time. Grows the buffers when there are more
    /// instances than they hold. Fails on a camera that cannot make an image.
    pub fn update(
        &mut self,
        queue: &wgpu::Queue,
        instances: &[InstanceRecord],
        camera: &Camera,
        time: f32,
    ) -> Result<()> {
        if let Some(p) = camera.problem() {
            return Err(GpuError::Invalid(p));
        }
        let count = u32::try_from(instances.len())
            .map_err(|_| GpuError::Invalid(format!("{} instances", instances.len())))?;
        // the CPU refuses a frame with an instance naming a missing character or clip: so does this
        let chars = &self.pool.clip_counts;
        if let Some(index) = instances
            .iter()
            .position(|i| chars.get(i.character as usize).is_none_or(|&c| i.clip >= c))
        {
            let i = &instances[index];
            return Err(GpuError::BadInstance {
                index,
                what: format!(
                    "character {} clip {} is not in the pool ({} characters)",
                    i.character,
                    i.clip,
                    chars.len()
                ),
            });
        }
        self.resize_if_needed(count);
        let count = count.min(self.caps.instances);
        if count < instances.len() as u32 {
            return Err(GpuError::TooLarge {
                what: format!("{} instances", instances.len()),
                need: instances.len() as u64 * 64,
                limit: "max_storage_buffer_binding_size",
                have: self.device.limits().max_storage_buffer_binding_size,
            });
        }
        // collect the stats of earlier frames (their command buffers are submitted by now)
        self.stats.pump(&self.device, self.frame);
        self.instance_count = count;
        queue.write_buffer(
            &self.res.instances,
            0,
            bytemuck::cast_slice(&instances[..count as usize]),
        );
        let (code, param_a, param_b, budget) =
            policy_fields(self.config.policy, self.config.budget);
        let alpha = match self.config.policy {
            PolicySpec::Paper { alpha, .. } => alpha,
            _ => 3.0,
        };
        let max_tris = self.pool.triangle_counts.iter().copied().max().unwrap_or(0);
        let chars: Vec<_> = self
            .pool
            .char_select
            .iter()
            .zip(&self.pool.triangle_counts)
            .map(|(c, &t)| crate::layout::CharSelect {
                tri_factor: tri_factor(t, max_tris, alpha),
                ..*c
            })
            .collect();
        if !chars.is_empty() {
            queue.write_buffer(&self.res.char_select, 0, bytemuck::cast_slice(&chars));
        }
        let view_proj = camera.view_proj_relative();
        let frustum = Frustum::from_view_proj(&view_proj);
        let uniform = FrameUniform {
            view_proj: view_proj.to_cols_array_2d(),
            planes: frustum.planes.map(|p| p.to_array()),
            eye: camera.position.extend(0.0).to_array(),
            lighting: self.config.lighting.normalized(),
            time,
            instance_count: count,
            policy: code,
            skin_method: u32::from(self.skin_method() == SkinMethod::DualQuat),
            budget,
            param_a,
            param_b,
            projection_scale: camera.projection_scale(),
            max_vertices: self.caps.vertices,
            max_indices: self.caps.indices,
            max_planned: self.caps.instances,
            near: camera.near,
            debug_lod: u32::from(self.debug_lod),
            vertex_chunk: self.caps.vertex_chunk,
            triangle_chunk: self.caps.triangle_chunk,
            exact_raster: u32::from(self.res.exact),
            viewport: [camera.width as f32, camera.height as f32],
            _pad0: 0,
            _pad1: 0,
        };
        queue.write_buffer(&self.res.uniform, 0, bytemuck::bytes_of(&uniform));
        self.ground = false;
        if let Some(g) = &self.config.ground {
            // crowd-cpu's render: the ground reaches the far plane
            let mesh = GroundMesh::under_camera(camera, g);
            if mesh.vertices.len() <= GroundMesh::MAX_VERTICES
                && mesh.indices.len() <= GroundMesh::MAX_INDICES
            {
                queue.write_buffer(
                    &self.res.ground_vertices,
                    0,
                    bytemuck::cast_slice(&mesh.vertices),
                );
                queue.write_buffer(
                    &self.res.ground_indices,
                    0,
                    bytemuck::cast_slice(&mesh.indices),
                );
                self.ground = true;
                self.ground_indices = mesh.indices.len() as u32;
            }
        }
        Ok(())
    }

    fn search_needed(&self) -> bool {
        matches!(self.config.policy, PolicySpec::Paper { .. }) || self.config.budget.is_some()
    }

    /// Records the frame's compute passes (cull, select, allocate, generate, skin), each a pass of
    /// its own with timestamps where the device has them, and the copy of the frame's stats.
    pub fn encode(&mut self, encoder: &mut wgpu::CommandEncoder) {
        let p = &self.pipelines;
        let r = &self.res;
        let ts = self.timestamps.as_ref();
        let groups = |threads: u32| {
            let g = threads.div_ceil(WORKGROUP_SIZE);
            if g <= 65535 {
                (g, 1)
            } else {
                (65535, g.div_ceil(65535))
            }
        };
        let (gx, gy) = groups(self.instance_count);
        let paper = matches!(self.config.policy, PolicySpec::Paper { .. });
        let search = self.search_needed();
        {
            let mut pass = begin(encoder, ts, 0, "cull");
            pass.set_pipeline(&p.begin);
            pass.set_bind_group(0, &r.bg_args, &[]);
            pass.set_bind_group(1, &r.args_group, &[]);
            pass.dispatch_workgroups(1, 1, 1);
            pass.set_bind_group(1, None, &[]);
            pass.set_pipeline(&p.cull);
            pass.set_bind_group(0, &r.bg_cull, &[]);
            pass.dispatch_workgroups(gx, gy, 1);
            r.scans
                .encode(&mut pass, &r.args, &r.args_group, ScanKind::Cull, false);
            pass.set_pipeline(&p.compact);
            pass.set_bind_group(0, &r.bg_cull, &[]);
            pass.dispatch_workgroups(gx, gy, 1);
            pass.set_pipeline(&p.args_visible);
            pass.set_bind_group(0, &r.bg_args, &[]);
            pass.set_bind_group(1, &r.args_group, &[]);
            pass.dispatch_workgroups(1, 1, 1);
            pass.set_bind_group(1, None, &[]);
        }
        let visible_args = (A_VISIBLE * 4) as u64;
        {
            let mut pass = begin(encoder, ts, 1, "select");
            pass.set_pipeline(&p.select_prepare);
            pass.set_bind_group(0, &r.bg_select, &[]);
            pass.dispatch_workgroups_indirect(&r.args, visible_args);
            if search {
                if !paper {
                    r.scans
                        .encode(&mut pass, &r.args, &r.args_group, ScanKind::SumAll, true);
                }
                pass.set_pipeline(&p.search_begin);
                pass.set_bind_group(0, &r.bg_select, &[]);
                pass.dispatch_workgroups(1, 1, 1);
                for _ in 0..SEARCH_ROUNDS {
                    pass.set_pipeline(&p.search_probe);
                    pass.set_bind_group(0, &r.bg_select, &[]);
                    pass.set_bind_group(1, &r.args_group, &[]);
                    pass.dispatch_workgroups(1, 1, 1);
                    pass.set_bind_group(1, None, &[]);
                    pass.set_pipeline(&p.search_eval);
                    pass.dispatch_workgroups_indirect(&r.args, (A_EVAL * 4) as u64);
                    r.scans
                        .encode(&mut pass, &r.args, &r.args_group, ScanKind::SumRound, true);
                    pass.set_pipeline(&p.search_update);
                    pass.set_bind_group(0, &r.bg_select, &[]);
                    pass.dispatch_workgroups(1, 1, 1);
                }
            }
            pass.set_pipeline(&p.select_final);
            pass.set_bind_group(0, &r.bg_select, &[]);
            pass.dispatch_workgroups_indirect(&r.args, visible_args);
            if paper {
                r.scans
                    .encode(&mut pass, &r.args, &r.args_group, ScanKind::SumAll, true);
                pass.set_pipeline(&p.paper_remainder);
                pass.set_bind_group(0, &r.bg_select, &[]);
                pass.dispatch_workgroups(1, 1, 1);
            }
            pass.set_pipeline(&p.select_emit);
            pass.set_bind_group(0, &r.bg_select, &[]);
            pass.dispatch_workgroups_indirect(&r.args, visible_args);
        }
        {
            let mut pass = begin(encoder, ts, 2, "allocate");
            r.scans
                .encode(&mut pass, &r.args, &r.args_group, ScanKind::Plan, false);
            pass.set_pipeline(&p.allocate);
            pass.set_bind_group(0, &r.bg_allocate, &[]);
            pass.dispatch_workgroups_indirect(&r.args, visible_args);
            pass.set_pipeline(&p.args_draw);
            pass.set_bind_group(0, &r.bg_args, &[]);
            pass.set_bind_group(1, &r.args_group, &[]);
            pass.dispatch_workgroups(1, 1, 1);
            pass.set_bind_group(1, None, &[]);
        }
        {
            let mut pass = begin(encoder, ts, 3, "generate");
            pass.set_pipeline(&p.generate);
            pass.set_bind_group(0, &r.bg_generate, &[]);
            for (k, g) in r.triangle_groups.iter().enumerate() {
                pass.set_bind_group(1, g, &[]);
                let at = (A_TRIANGLE_CHUNKS + 4 * k as u32) * 4;
                pass.dispatch_workgroups_indirect(&r.args, at as u64);
            }
        }
        {
            let mut pass = begin(encoder, ts, 4, "skin");
            pass.set_pipeline(&p.skin);
            let group = match (self.skin_method(), &r.bg_skin_dqs) {
                (SkinMethod::DualQuat, Some(g)) => g,
                _ => &r.bg_skin,
            };
            pass.set_bind_group(0, group, &[]);
            for (k, g) in r.vertex_groups.iter().enumerate() {
                pass.set_bind_group(1, g, &[]);
                let at = (A_VERTEX_CHUNKS + 4 * k as u32) * 4;
                pass.dispatch_workgroups_indirect(&r.args, at as u64);
            }
        }
        self.stats
            .record(encoder, &r.state, (S_STATS * 4) as u64, self.frame);
        self.ran = [true, true, true, true, true, false];
        self.frame += 1;
    }

    /// Records the ground and the crowd into `pass` (whose targets have the config's formats).
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        let r = &self.res;
        pass.set_pipeline(&self.pipelines.draw);
        pass.set_bind_group(0, &r.bg_draw, &[]);
        if self.ground {
            pass.set_vertex_buffer(0, r.ground_vertices.slice(..));
            pass.set_index_buffer(r.ground_indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.ground_indices, 0, 0..1);
        }
        pass.set_vertex_buffer(0, r.vertices.slice(..));
        pass.set_index_buffer(r.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed_indirect(&r.args, (A_DRAW * 4) as u64);
    }

    /// Timestamp writes for the app's render pass that calls [`GpuCrowd::draw`], where the device
    /// has timestamps (then the raster time is reported too).
    pub fn raster_timestamp_writes(&mut self) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
        self.ran[RASTER] = self.timestamps.is_some();
        self.timestamps.as_ref().map(|t| t.render_writes())
    }

    /// Resolves the frame's timestamps (record after the render pass).
    pub fn resolve_timestamps(&self, encoder: &mut wgpu::CommandEncoder) {
        if let Some(t) = &self.timestamps {
            t.resolve(encoder);
        }
    }

    /// Reads the last frame's stage times (blocking; for tools and benchmarks), or `None` where
    /// the device has no timestamps.
    pub fn read_timestamps(
        &self,
        queue: &wgpu::Queue,
    ) -> Result<Option<crate::timestamps::StageTimings>> {
        match &self.timestamps {
            Some(t) => Ok(Some(t.read(&self.device, queue, &self.ran)?)),
            None => Ok(None),
        }
    }

    /// The newest frame stats that have arrived (a frame or more late; never blocks), with the
    /// number of the frame they belong to (0 for the first `encode`).
    pub fn stats(&mut self) -> Option<(u64, FrameStats)> {
        self.stats.pump(&self.device, self.frame);
        self.stats.latest()
    }

    /// The frame's buffers, for the headless helper and tests.
    pub(crate) fn buffers(&self) -> FrameBuffersRef<'_> {
        FrameBuffersRef {
            state: &self.res.state,
            plan: &self.res.plan,
            vertices: &self.res.vertices,
            indices: &self.res.indices,
            instances: self.instance_count,
        }
    }

    /// Frames encoded so far.
    pub fn frames(&self) -> u64 {
        self.frame
    }

    /// Bytes of the pool on the GPU.
    pub fn pool_bytes(&self) -> u64 {
        self.pool.bytes
    }
}

/// Borrowed frame buffers.
pub(crate) struct FrameBuffersRef<'a> {
    pub state: &'a wgpu::Buffer,
    pub plan: &'a wgpu::Buffer,
    pub vertices: &'a wgpu::Buffer,
    pub indices: &'a wgpu::Buffer,
    pub instances: u32,
}

#[allow(dead_code)]
fn _assert_sizes() {
    const _: () = assert!(std::mem::size_of::<PlannedInstance>() == 20);
    const _: () = assert!(std::mem::size_of::<FrameUniform>() == 352);
}
