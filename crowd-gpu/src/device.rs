//! Adapter and device set-up, and the checks that turn a missing feature or limit into an error that
//! names it. An app that brings its own device calls [`check_device`]; headless users call
//! [`GpuContext::new`].

use crate::error::{GpuError, Result};

/// Threads per workgroup of every compute shader (WGSL `@workgroup_size(256)`).
pub const WORKGROUP_SIZE: u32 = 256;
/// Elements one scan workgroup handles (four per thread).
pub const SCAN_BLOCK: u32 = WORKGROUP_SIZE * 4;
/// Storage buffers the busiest shader stage binds (skin.wgsl); DESIGN.md caps it at 8.
pub const STORAGE_BUFFERS_PER_STAGE: u32 = 8;

/// A needed limit: the wgpu field's name, the least value, and how to read it.
type NeededLimit = (&'static str, u64, fn(&wgpu::Limits) -> u64);

/// The limits the pipeline needs, with the name of each wgpu field; checked against a device.
fn needed_limits() -> [NeededLimit; 7] {
    [
        (
            "max_storage_buffers_per_shader_stage",
            STORAGE_BUFFERS_PER_STAGE as u64,
            |l| l.max_storage_buffers_per_shader_stage as u64,
        ),
        (
            "max_compute_invocations_per_workgroup",
            WORKGROUP_SIZE as u64,
            |l| l.max_compute_invocations_per_workgroup as u64,
        ),
        ("max_compute_workgroup_size_x", WORKGROUP_SIZE as u64, |l| {
            l.max_compute_workgroup_size_x as u64
        }),
        // the scan keeps one vec4<u32> per thread in workgroup memory
        (
            "max_compute_workgroup_storage_size",
            WORKGROUP_SIZE as u64 * 16,
            |l| l.max_compute_workgroup_storage_size as u64,
        ),
        ("max_bind_groups", 2, |l| l.max_bind_groups as u64),
        // one vertex buffer of FrameVertex (48 bytes)
        ("max_vertex_buffer_array_stride", 48, |l| {
            l.max_vertex_buffer_array_stride as u64
        }),
        // the generate and skin dispatches are two-dimensional beyond this many workgroups
        ("max_compute_workgroups_per_dimension", 65535, |l| {
            l.max_compute_workgroups_per_dimension as u64
        }),
    ]
}

/// Checks that `limits` (a device's or an adapter's) are enough for the pipeline.
pub fn check_limits(adapter: &str, limits: &wgpu::Limits) -> Result<()> {
    for (name, need, get) in needed_limits() {
        let have = get(limits);
        if have < need {
            return Err(GpuError::MissingLimit {
                adapter: adapter.to_string(),
                limit: name,
                have,
                need,
            });
        }
    }
    Ok(())
}

/// Checks the downlevel capabilities (WebGL- and GLES-class adapters lack some).
pub fn check_downlevel(adapter: &str, caps: &wgpu::DownlevelCapabilities) -> Result<()> {
    use wgpu::DownlevelFlags as F;
    let needed: [(F, &'static str, &'static str); 4] = [
        (
            F::COMPUTE_SHADERS,
            "downlevel flag COMPUTE_SHADERS",
            "every frame stage but the draw is a compute shader",
        ),
        (
            F::INDIRECT_EXECUTION,
            "downlevel flag INDIRECT_EXECUTION",
            "the GPU writes the dispatch and draw arguments",
        ),
        (
            F::VERTEX_STORAGE,
            "downlevel flag VERTEX_STORAGE",
            "the vertex shader reads materials and instance tints",
        ),
        (
            F::BASE_VERTEX,
            "downlevel flag BASE_VERTEX",
            "indexed indirect draws",
        ),
    ];
    for (flag, feature, why) in needed {
        if !caps.flags.contains(flag) {
            return Err(GpuError::MissingFeature {
                adapter: adapter.to_string(),
                feature,
                why,
            });
        }
    }
    Ok(())
}

/// Checks a device that an app created: its limits (features are optional: timestamps are used
/// where present).
pub fn check_device(device: &wgpu::Device) -> Result<()> {
    check_limits("the app's device", &device.limits())
}

/// Optional features the pipeline uses when the adapter has them: timestamps (stage times) and
/// primitive indices (the draw recomputes the CPU's barycentrics).
pub fn optional_features(adapter: &wgpu::Adapter) -> wgpu::Features {
    adapter.features() & (wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::PRIMITIVE_INDEX)
}

/// An instance, adapter, device and queue for headless use (tests, the CLI, benchmarks).
pub struct GpuContext {
    /// The wgpu instance.
    pub instance: wgpu::Instance,
    /// The adapter.
    pub adapter: wgpu::Adapter,
    /// The device, with the adapter's own limits (so that the largest bindings are available).
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What the adapter says about itself.
    pub info: wgpu::AdapterInfo,
}

impl GpuContext {
    /// Finds an adapter (the `WGPU_BACKEND`, `WGPU_ADAPTER_NAME` and `WGPU_POWER_PREF` variables
    /// choose among several) and creates a device; an error names what is missing.
    pub fn new() -> Result<GpuContext> {
        pollster::block_on(Self::new_async())
    }

    /// The async form of [`GpuContext::new`].
    pub async fn new_async() -> Result<GpuContext> {
        let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        let backends = format!("{:?}", desc.backends);
        let instance = wgpu::Instance::new(desc);
        let adapter = wgpu::util::initialize_adapter_from_env_or_default(&instance, None)
            .await
            .map_err(|_| GpuError::NoAdapter { backends })?;
        Self::from_adapter(instance, adapter).await
    }

    /// Creates the device on a chosen adapter.
    pub async fn from_adapter(
        instance: wgpu::Instance,
        adapter: wgpu::Adapter,
    ) -> Result<GpuContext> {
        Self::from_adapter_with_limits(instance, adapter, |_| {}).await
    }

    /// As [`GpuContext::new`], with the device's limits lowered by `lower` from the adapter's (tests
    /// use it to exercise buffer splitting and capacity caps with small bindings).
    pub fn new_with_limits(lower: impl FnOnce(&mut wgpu::Limits)) -> Result<GpuContext> {
        pollster::block_on(async {
            let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
            let backends = format!("{:?}", desc.backends);
            let instance = wgpu::Instance::new(desc);
            let adapter = wgpu::util::initialize_adapter_from_env_or_default(&instance, None)
                .await
                .map_err(|_| GpuError::NoAdapter { backends })?;
            Self::from_adapter_with_limits(instance, adapter, lower).await
        })
    }

    async fn from_adapter_with_limits(
        instance: wgpu::Instance,
        adapter: wgpu::Adapter,
        lower: impl FnOnce(&mut wgpu::Limits),
    ) -> Result<GpuContext> {
        let mut limits = adapter.limits();
        lower(&mut limits);
        let info = adapter.get_info();
        check_limits(&info.name, &limits)?;
        check_downlevel(&info.name, &adapter.get_downlevel_capabilities())?;
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("crowd"),
                required_features: optional_features(&adapter),
                required_limits: limits,
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|source| GpuError::RequestDevice {
                adapter: info.name.clone(),
                source,
            })?;
        Ok(GpuContext {
            instance,
            adapter,
            device,
            queue,
            info,
        })
    }

    /// The adapter's name and backend, as every printed GPU figure carries it.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    /// True for a software adapter (lavapipe, llvmpipe, WARP): its timings are not GPU performance.
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }
}

/// For tests: a context, or `None` after printing "SKIPPED: no GPU adapter" when there is none.
/// Panics instead when `CROWD_REQUIRE_GPU=1` (CI), so that a missing driver cannot pass silently.
pub fn test_context(test: &str) -> Option<GpuContext> {
    test_context_with_limits(test, |_| {})
}

/// As [`test_context`], with the device's limits lowered by `lower` (see
/// [`GpuContext::new_with_limits`]).
pub fn test_context_with_limits(
    test: &str,
    lower: impl FnOnce(&mut wgpu::Limits),
) -> Option<GpuContext> {
    match GpuContext::new_with_limits(lower) {
        Ok(c) => Some(c),
        Err(e) => {
            if std::env::var("CROWD_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("{test}: CROWD_REQUIRE_GPU=1 but no usable GPU adapter: {e}");
            }
            eprintln!("SKIPPED: no GPU adapter ({test}): {e}");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_limit_is_named() {
        let mut limits = wgpu::Limits::default();
        assert!(check_limits("test", &limits).is_ok());
        limits.max_storage_buffers_per_shader_stage = 4;
        let e = check_limits("tiny", &limits).unwrap_err().to_string();
        assert!(
            e.contains("max_storage_buffers_per_shader_stage") && e.contains("tiny"),
            "{e}"
        );
        assert!(e.contains('4') && e.contains('8'), "{e}");
    }

    #[test]
    fn a_missing_capability_is_named() {
        let mut caps = wgpu::DownlevelCapabilities::default();
        assert!(check_downlevel("full", &caps).is_ok());
        caps.flags.remove(wgpu::DownlevelFlags::INDIRECT_EXECUTION);
        let e = check_downlevel("webgl", &caps).unwrap_err().to_string();
        assert!(e.contains("INDIRECT_EXECUTION"), "{e}");
    }
}
