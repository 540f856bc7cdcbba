//! The GPU backend as the comparison drives it: crowd-gpu's [`Headless`] renderer (GpuCrowd into
//! its own textures), reading back the frame plan, the frame buffers and the images.

use super::backend::{Backend, FrameImage, FrameOutput, FrameRequest};
use super::ValidateError;
use crowd_core::pool::CharacterPool;
use crowd_gpu::{GpuContext, GpuCrowdConfig, Headless, Readback};

/// Why there is no GPU backend, when there is none.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unavailable(pub String);

/// The GPU backend.
pub struct Gpu {
    headless: Headless,
    pool: CharacterPool,
    adapter: String,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Gpu({})", self.adapter)
    }
}

fn gpu_err(e: impl std::fmt::Display) -> ValidateError {
    ValidateError::Backend {
        backend: "gpu".into(),
        what: e.to_string(),
    }
}

/// The GPU backend over `pool`, or why there is none (no adapter, or one that cannot run the
/// pipeline: the reason names the missing feature or limit). Errors setting up the pool on a
/// usable adapter are errors.
pub fn gpu_backend(
    pool: &CharacterPool,
) -> Result<Result<Box<dyn Backend>, Unavailable>, ValidateError> {
    let ctx = match GpuContext::new() {
        Ok(c) => c,
        Err(e) => return Ok(Err(Unavailable(e.to_string()))),
    };
    gpu_backend_on(ctx, pool).map(Ok)
}

/// The GPU backend over `pool` on a device already made (tests lower its limits to exercise the
/// capacity caps with small crowds: `crowd_gpu::device::test_context_with_limits`).
pub fn gpu_backend_on(
    ctx: GpuContext,
    pool: &CharacterPool,
) -> Result<Box<dyn Backend>, ValidateError> {
    let adapter = ctx.describe();
    let config = GpuCrowdConfig::new(crowd_gpu::headless::COLOR_FORMAT);
    let headless = Headless::new(ctx, pool, &config).map_err(gpu_err)?;
    Ok(Box::new(Gpu {
        headless,
        pool: pool.clone(),
        adapter,
    }))
}

impl Backend for Gpu {
    fn name(&self) -> String {
        format!("gpu (crowd-gpu Headless on {})", self.adapter)
    }

    fn frame(&mut self, request: &FrameRequest<'_>) -> Result<FrameOutput, ValidateError> {
        let crowd = &mut self.headless.crowd;
        crowd.set_policy(request.policy, request.budget);
        crowd
            .set_skin(&self.pool, request.method)
            .map_err(gpu_err)?;
        let f = self
            .headless
            .render(
                request.instances,
                &request.camera,
                request.time,
                Readback {
                    images: request.image,
                    buffers: true,
                },
            )
            .map_err(gpu_err)?;
        let image = request.image.then(|| FrameImage {
            width: f.width,
            height: f.height,
            color: f
                .rgba
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect(),
            depth: f.depth,
            ids: f.ids,
        });
        Ok(FrameOutput {
            backend: self.name(),
            plan: f.plan,
            vertices: f.vertices,
            indices: f.indices,
            image,
            overflow: f.stats.overflow as u64,
            capped: self.headless.crowd.capacities().capped.clone(),
        })
    }
}
