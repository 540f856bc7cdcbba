//! crowd-gpu: the crowd frame on the GPU with wgpu and WGSL (DESIGN.md "One frame"): culling with
//! stable compaction, LOD selection, allocation by prefix sums, index generation and skinning in
//! compute shaders, and one indexed indirect draw for the whole crowd.
#![warn(missing_docs)]

pub mod device;
pub mod error;

pub use device::GpuContext;
pub use error::{GpuError, Result};
pub mod bindings;
pub mod capacity;
pub mod frame;
pub mod layout;
pub mod pipelines;
pub mod pool_upload;
pub mod readback;
pub mod scan;
pub mod shaders;
pub mod stats;
pub mod timestamps;

pub use frame::{GpuCrowd, GpuCrowdConfig};
pub use headless::{Headless, HeadlessFrame, Readback};
pub use layout::FrameStats;
pub mod headless;
