//! Headless rendering: a [`GpuCrowd`] drawing into its own textures, and everything read back (image,
//! depth, instance-id image, the [`FramePlan`], the frame vertex and index buffers, the stats and the
//! stage times) for the CLI, tests and cross-validation.

use crate::device::GpuContext;
use crate::error::{GpuError, Result};
use crate::frame::{GpuCrowd, GpuCrowdConfig};
use crate::layout::{words::*, FrameStats};
use crate::readback::{map_blocking, read_pod};
use crate::timestamps::StageTimings;
use crowd_core::frame::{FramePlan, FrameVertex, InstanceRecord, PlannedInstance};
use crowd_core::scene::Camera;
use crowd_core::CharacterPool;

/// Colour format of the headless image: unorm, encoded to sRGB in the shader with the CPU's formula.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Format of the instance-id image.
pub const ID_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
/// Depth format.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// What a headless frame reads back besides the plan and stats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Readback {
    /// The colour, depth and id images.
    pub images: bool,
    /// The frame vertex and index buffers.
    pub buffers: bool,
}

impl Readback {
    /// Everything.
    pub const ALL: Readback = Readback {
        images: true,
        buffers: true,
    };
}

/// One frame as the GPU made it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HeadlessFrame {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// RGBA8 pixels (sRGB), rows top to bottom (empty unless images were read).
    pub rgba: Vec<u8>,
    /// Depth per pixel (1 where nothing was drawn); empty on an adapter that cannot copy depth
    /// textures (the GL backend: downlevel flag DEPTH_TEXTURE_AND_BUFFER_COPIES).
    pub depth: Vec<f32>,
    /// Plan slot per pixel, `GROUND_ID` for the ground, `EMPTY_ID` where nothing was drawn.
    pub ids: Vec<u32>,
    /// The frame plan read back from the GPU, in the CPU's format (entries that fit the capacities).
    pub plan: FramePlan,
    /// The frame vertex buffer (its drawn part; empty unless buffers were read).
    pub vertices: Vec<FrameVertex>,
    /// The frame index buffer (its drawn part).
    pub indices: Vec<u32>,
    /// Visible instances, vertices, triangles and overflow of this frame.
    pub stats: FrameStats,
    /// GPU time per stage, where the adapter has timestamps.
    pub timings: Option<StageTimings>,
}

struct Targets {
    width: u32,
    height: u32,
    color: wgpu::Texture,
    depth: wgpu::Texture,
    id: wgpu::Texture,
}

impl Targets {
    fn new(device: &wgpu::Device, width: u32, height: u32) -> Targets {
        let make = |label, format, extra| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | extra,
                view_formats: &[],
            })
        };
        let src = wgpu::TextureUsages::COPY_SRC;
        Targets {
            width,
            height,
            color: make("headless colour", COLOR_FORMAT, src),
            depth: make("headless depth", DEPTH_FORMAT, src),
            id: make("headless ids", ID_FORMAT, src),
        }
    }
}

/// A GPU crowd that renders to textures.
pub struct Headless {
    /// The device it runs on.
    pub ctx: GpuContext,
    /// The crowd renderer.
    pub crowd: GpuCrowd,
    targets: Option<Targets>,
}

/// sRGB encoding of a linear value (crowd_cpu::raster::srgb_encode's formula).
fn srgb_encode(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

impl Headless {
    /// A headless renderer of `pool` on `ctx`'s device. `config`'s target formats are replaced by
    /// the headless ones (RGBA8 unorm with sRGB encoding in the shader, Depth32Float, an R32Uint
    /// id image, one sample), and the exact raster is on.
    pub fn new(ctx: GpuContext, pool: &CharacterPool, config: &GpuCrowdConfig) -> Result<Headless> {
        let config = GpuCrowdConfig {
            color_format: COLOR_FORMAT,
            depth_format: DEPTH_FORMAT,
            id_format: Some(ID_FORMAT),
            sample_count: 1,
            exact_raster: true,
            ..config.clone()
        };
        let crowd = GpuCrowd::new(&ctx.device, &ctx.queue, pool, &config)?;
        Ok(Headless {
            ctx,
            crowd,
            targets: None,
        })
    }

    /// Renders one frame at the camera's image size and reads it back.
    pub fn render(
        &mut self,
        instances: &[InstanceRecord],
        camera: &Camera,
        time: f32,
        what: Readback,
    ) -> Result<HeadlessFrame> {
        let device = &self.ctx.device;
        let queue = &self.ctx.queue;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        self.crowd.update(queue, instances, camera, time)?;
        let (w, h) = (camera.width, camera.height);
        if self
            .targets
            .as_ref()
            .is_none_or(|t| t.width != w || t.height != h)
        {
            self.targets = Some(Targets::new(device, w, h));
        }
        let t = self.targets.as_ref().expect("targets were just made");
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("frame"),
        });
        self.crowd.encode(&mut encoder);
        let clear = self.crowd.config().lighting.clear_color;
        let color_view = t.color.create_view(&Default::default());
        let depth_view = t.depth.create_view(&Default::default());
        let id_view = t.id.create_view(&Default::default());
        {
            let ts = self.crowd.raster_timestamp_writes();
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("crowd"),
                color_attachments: &[
                    Some(wgpu::RenderPassColorAttachment {
                        view: &color_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color {
                                r: srgb_encode(clear[0]) as f64,
                                g: srgb_encode(clear[1]) as f64,
                                b: srgb_encode(clear[2]) as f64,
                                a: 1.0,
                            }),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                    Some(wgpu::RenderPassColorAttachment {
                        view: &id_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color {
                                r: crowd_core::shading::EMPTY_ID as f64,
                                g: 0.0,
                                b: 0.0,
                                a: 0.0,
                            }),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: ts,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            self.crowd.draw(&mut pass);
        }
        self.crowd.resolve_timestamps(&mut encoder);
        queue.submit([encoder.finish()]);
        let b = self.crowd.buffers();
        let state: Vec<u32> = read_pod(device, queue, b.state, 0, STATE_WORDS as u64, "state")?;
        let planned = state[T_PLAN as usize];
        let drawn = state[S_DRAWN_PLANNED as usize];
        let stats = FrameStats {
            visible: state[T_VISIBLE as usize],
            vertices: state[S_DRAWN_VERTICES as usize],
            triangles: state[S_DRAWN_INDICES as usize] / 3,
            overflow: state[S_OVERFLOW as usize],
        };
        let entries: Vec<PlannedInstance> =
            read_pod(device, queue, b.plan, 0, drawn as u64, "plan")?;
        let plan = FramePlan {
            vertices: entries.iter().map(|p| p.n as u64).sum(),
            triangles: entries.iter().map(|p| p.t as u64).sum(),
            culled: b.instances.saturating_sub(planned),
            instances: entries,
        };
        let (vertices, indices) = if what.buffers {
            (
                read_pod(
                    device,
                    queue,
                    b.vertices,
                    0,
                    stats.vertices as u64,
                    "frame vertices",
                )?,
                read_pod(
                    device,
                    queue,
                    b.indices,
                    0,
                    state[S_DRAWN_INDICES as usize] as u64,
                    "frame indices",
                )?,
            )
        } else {
            (Vec::new(), Vec::new())
        };
        let depth_copies = self
            .ctx
            .adapter
            .get_downlevel_capabilities()
            .flags
            .contains(wgpu::DownlevelFlags::DEPTH_TEXTURE_AND_BUFFER_COPIES);
        let (rgba, depth, ids) = if what.images {
            (
                read_texture(device, queue, &t.color, 4, wgpu::TextureAspect::All)?,
                if depth_copies {
                    bytemuck::pod_collect_to_vec(&read_texture(
                        device,
                        queue,
                        &t.depth,
                        4,
                        wgpu::TextureAspect::DepthOnly,
                    )?)
                } else {
                    Vec::new()
                },
                bytemuck::pod_collect_to_vec(&read_texture(
                    device,
                    queue,
                    &t.id,
                    4,
                    wgpu::TextureAspect::All,
                )?),
            )
        } else {
            (Vec::new(), Vec::new(), Vec::new())
        };
        let timings = self.crowd.read_timestamps(queue)?;
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Wgpu {
                during: "a headless frame",
                message: e.to_string(),
            });
        }
        Ok(HeadlessFrame {
            width: w,
            height: h,
            rgba,
            depth,
            ids,
            plan,
            vertices,
            indices,
            stats,
            timings,
        })
    }
}

/// Reads a 2D texture of `texel` bytes per texel, rows top to bottom without padding.
fn read_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    texture: &wgpu::Texture,
    texel: u32,
    aspect: wgpu::TextureAspect,
) -> Result<Vec<u8>> {
    let (w, h) = (texture.width(), texture.height());
    let row = (w * texel).div_ceil(256) * 256;
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("texture readback"),
        size: row as u64 * h as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &staging,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
    queue.submit([encoder.finish()]);
    map_blocking(device, &staging, "texture")?;
    let view = staging
        .slice(..)
        .get_mapped_range()
        .map_err(|e| GpuError::Readback {
            what: "texture",
            message: e.to_string(),
        })?;
    let mut out = Vec::with_capacity((w * h * texel) as usize);
    for y in 0..h as usize {
        let start = y * row as usize;
        out.extend_from_slice(&view[start..start + (w * texel) as usize]);
    }
    drop(view);
    staging.unmap();
    Ok(out)
}
