//! Scenes: characters, instances, a camera and LOD settings; per-instance maths.

pub mod camera;
pub mod instance;
pub mod rng;

pub use camera::Camera;
