//! crowd-gpu: the crowd frame on the GPU with wgpu and WGSL (DESIGN.md "One frame"): culling with
//! stable compaction, LOD selection, allocation by prefix sums, index generation and skinning in
//! compute shaders, and one indexed indirect draw for the whole crowd.
#![warn(missing_docs)]

pub mod device;
pub mod error;

pub use device::GpuContext;
pub use error::{GpuError, Result};
pub mod layout;
pub mod shaders;
