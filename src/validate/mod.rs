//! Cross-validation of the backends (issue 8, DESIGN.md "Agreement between the backends"): the same
//! scene, camera, time and policy drawn by two backends, compared quantity by quantity.
//!
//! Backends ([`Backend`]): [`cpu::Cpu`] (crowd-cpu's frame and rasterizer), [`gpu`] (crowd-gpu,
//! when it is there and an adapter exists) and [`reference::Reference`], an independent sequential
//! recomputation from the crowd-core contracts, so that the CPU is checked even without a GPU.
//!
//! ```no_run
//! # fn demo(pool: crowd_core::CharacterPool, scene: &crowd_core::scene::Scene) -> Result<(), crowd::validate::ValidateError> {
//! use crowd::validate::*;
//! let request = FrameRequest {
//!     instances: &scene.instances,
//!     camera: scene.camera,
//!     time: 1.0,
//!     policy: scene.lod.policy,
//!     budget: scene.lod.budget,
//!     method: crowd_core::anim::SkinMethod::Linear,
//!     image: true,
//! };
//! let report = run_pair(&pool, &request, &mut reference::Reference::new(pool.clone()), &mut cpu::Cpu::new(pool.clone())?, &Tolerances::default())?;
//! println!("{report}");
//! # Ok(()) }
//! ```

pub mod backend;
pub mod compare;
pub mod cpu;
pub mod depth;
pub mod gpu;
pub mod reference;
pub mod report;

pub use backend::{Backend, FrameImage, FrameOutput, FrameRequest};
pub use compare::{compare, Tolerances};
pub use report::{Quantity, Report};

use crowd_core::pool::CharacterPool;

/// What can stop a comparison (a disagreement is not an error: it is in the [`Report`]).
#[derive(Debug, thiserror::Error)]
pub enum ValidateError {
    /// The scene or the request cannot be drawn.
    #[error("{0}")]
    Input(String),
    /// A backend failed to draw the frame.
    #[error("{backend} backend: {what}")]
    Backend {
        /// Which backend.
        backend: String,
        /// What went wrong.
        what: String,
    },
}

/// Draws `request` with `a` and `b` and compares `b` against `a`.
pub fn run_pair(
    pool: &CharacterPool,
    request: &FrameRequest<'_>,
    a: &mut dyn Backend,
    b: &mut dyn Backend,
    tol: &Tolerances,
) -> Result<Report, ValidateError> {
    let fa = a.frame(request)?;
    let fb = b.frame(request)?;
    Ok(compare(pool, request, &fa, &fb, tol))
}
