//! Typed errors of crowd-gpu. Every error about the adapter names the feature or limit that is missing.

/// What went wrong while setting up or running the GPU pipeline.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No wgpu adapter was found (no GPU and no software driver such as lavapipe).
    #[error("no GPU adapter found (backends tried: {backends}); on a machine without a GPU install Mesa's lavapipe: apt-get install mesa-vulkan-drivers libvulkan1")]
    NoAdapter {
        /// The backends wgpu tried.
        backends: String,
    },
    /// The adapter or device has a limit below what the pipeline needs.
    #[error(
        "adapter {adapter:?}: limit {limit} is {have}, the crowd pipeline needs at least {need}"
    )]
    MissingLimit {
        /// The adapter's name.
        adapter: String,
        /// The wgpu limit's field name.
        limit: &'static str,
        /// The adapter's value.
        have: u64,
        /// The value needed.
        need: u64,
    },
    /// The adapter lacks a capability the pipeline needs.
    #[error("adapter {adapter:?}: lacks {feature}, which the crowd pipeline needs ({why})")]
    MissingFeature {
        /// The adapter's name.
        adapter: String,
        /// The wgpu feature or downlevel flag.
        feature: &'static str,
        /// What it is needed for.
        why: &'static str,
    },
    /// wgpu refused to create the device.
    #[error("adapter {adapter:?}: cannot create a device: {source}")]
    RequestDevice {
        /// The adapter's name.
        adapter: String,
        /// wgpu's error.
        #[source]
        source: wgpu::RequestDeviceError,
    },
    /// The pool or a frame needs more than the device allows and cannot be split or capped.
    #[error("{what}: {need} bytes exceed the device's {limit} of {have} bytes")]
    TooLarge {
        /// The buffer.
        what: String,
        /// Bytes needed.
        need: u64,
        /// The wgpu limit's field name.
        limit: &'static str,
        /// The device's value.
        have: u64,
    },
    /// An instance names a character or clip that the pool does not have (crowd-cpu refuses the
    /// same frames).
    #[error("instance {index}: {what}")]
    BadInstance {
        /// Instance index.
        index: usize,
        /// What is wrong.
        what: String,
    },
    /// Input that the pipeline cannot use (an instance naming a character that is not in the pool, ...).
    #[error("invalid input: {0}")]
    Invalid(String),
    /// wgpu reported a validation or out-of-memory error.
    #[error("wgpu error during {during}: {message}")]
    Wgpu {
        /// The operation.
        during: &'static str,
        /// wgpu's message.
        message: String,
    },
    /// Reading a buffer back failed.
    #[error("reading back {what} failed: {message}")]
    Readback {
        /// The buffer.
        what: &'static str,
        /// The reason.
        message: String,
    },
    /// Bad character data from crowd-core.
    #[error(transparent)]
    Core(#[from] crowd_core::CoreError),
}

/// Result alias of crowd-gpu.
pub type Result<T, E = GpuError> = std::result::Result<T, E>;
