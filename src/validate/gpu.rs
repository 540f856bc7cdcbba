//! The GPU backend as the comparison drives it. crowd-gpu's frame (`GpuCrowd` and its headless
//! read-back) is not in the crate yet; until it lands, [`gpu_backend`] says so and the comparison
//! runs the CPU against the reference only.

use super::backend::Backend;
use super::ValidateError;
use crowd_core::pool::CharacterPool;

/// Why there is no GPU backend, when there is none.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unavailable(pub String);

/// The GPU backend over `pool`, or why there is none (no adapter, or no GPU frame in crowd-gpu).
pub fn gpu_backend(
    _pool: &CharacterPool,
) -> Result<Result<Box<dyn Backend>, Unavailable>, ValidateError> {
    Ok(Err(Unavailable(
        "crowd-gpu has no GpuCrowd frame yet (issue 7); only the CPU is compared, against the reference".into(),
    )))
}
