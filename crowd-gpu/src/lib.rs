//! crowd-gpu: the crowd frame on the GPU with wgpu 30 and WGSL (DESIGN.md "One frame"): culling with
//! stable compaction, LOD selection, allocation by prefix sums, index generation and skinning in
//! compute shaders, and one indexed indirect draw for the whole crowd.
//!
//! ```no_run
//! # fn demo(pool: &crowd_core::CharacterPool, instances: &[crowd_core::frame::InstanceRecord],
//! #         camera: &crowd_core::scene::Camera) -> crowd_gpu::Result<()> {
//! use crowd_gpu::{GpuContext, GpuCrowd, GpuCrowdConfig};
//! let ctx = GpuContext::new()?; // or the app's own device: GpuCrowd::new checks its limits
//! let config = GpuCrowdConfig::new(wgpu::TextureFormat::Rgba8UnormSrgb);
//! let mut crowd = GpuCrowd::new(&ctx.device, &ctx.queue, pool, &config)?;
//! crowd.update(&ctx.queue, instances, camera, 1.0)?;
//! let mut encoder = ctx.device.create_command_encoder(&Default::default());
//! crowd.encode(&mut encoder); // the compute passes
//! // ... begin the app's render pass (colour + Depth32Float), then:
//! // crowd.draw(&mut render_pass);
//! ctx.queue.submit([encoder.finish()]);
//! let stats = crowd.stats(); // a frame or more late, never blocking
//! # let _ = stats; Ok(()) }
//! ```
//!
//! [`Headless`] renders into its own textures and reads back the image, depth, instance ids, the
//! [`crowd_core::frame::FramePlan`] and the frame buffers (tests, the CLI, cross-validation).
//!
//! # Agreement with crowd-cpu
//! Every per-instance and per-vertex formula of `shaders/` is written after its Rust twin (named in
//! each WGSL function's comment), operation by operation. What is global is done the CPU's way, in
//! integers, so that it cannot depend on the order of a parallel reduction:
//! - compaction and allocation are exclusive prefix sums of integers ([`scan`], reduce-then-scan);
//! - the policies' level sums are exact u64 sums (two u32 lanes with carry);
//! - the budget searches (fixed's ratio, screen's threshold, paper's lambda) bisect over the bit
//!   patterns of f32 exactly as `crowd_core::policy::{smallest,largest}_fitting` do, a fixed 33
//!   rounds of GPU-side probes, so equal sums give the same parameter bit for bit;
//! - the paper policy's remainder pass runs in instance order in one GPU thread, as on the CPU.
//!
//! What can differ is a single instance's float arithmetic (`sin`, `pow`, division and `sqrt` are not
//! correctly rounded on every GPU, and drivers fuse multiply-adds): a cull or level decision within
//! a few ulps of its threshold (a near tie), and skinned positions by a few ulps of their
//! camera-relative magnitude (the placed palette is f32 here, f64 on the CPU).
//!
//! # Limits
//! No stage binds more than 8 storage buffers ([`device::STORAGE_BUFFERS_PER_STAGE`]); an adapter
//! below the pipeline's needs gives an error naming the limit or feature ([`device`]). Frame buffers
//! larger than one storage binding are written in chunks of one binding each; the capacities
//! ([`capacity`]) are capped to the largest buffer and reported; a frame over them is clamped on
//! the GPU, never written out of bounds, and counted in [`FrameStats::overflow`].
#![warn(missing_docs)]

pub mod bindings;
pub mod capacity;
pub mod device;
pub mod error;
pub mod frame;
pub mod headless;
pub mod layout;
pub mod pipelines;
pub mod pool_upload;
pub mod readback;
pub mod scan;
pub mod shaders;
pub mod stats;
pub mod timestamps;

pub use device::GpuContext;
pub use error::{GpuError, Result};
pub use frame::{GpuCrowd, GpuCrowdConfig};
pub use headless::{Headless, HeadlessFrame, Readback};
pub use layout::FrameStats;
