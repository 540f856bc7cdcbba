//! crowd-core: the data layout, the LOD, animation and skinning algorithms, and asset import that
//! crowd's CPU and GPU backends share. It knows nothing of thread pools or GPUs.
#![warn(missing_docs)]

pub mod anim;
pub mod assets;
pub mod character;
pub mod clip;
pub mod cull;
pub mod disk_cache;
pub mod error;
pub mod frame;
pub mod import;
pub mod lod;
pub mod material;
pub mod math;
pub mod mesh;
pub mod occlusion;
pub mod plan;
pub mod policy;
pub mod pool;
pub mod procedural;
pub mod scene;
pub mod seam;
pub mod shading;
pub mod skeleton;
pub mod validate;

pub use character::Character;
pub use error::{CoreError, Result};
pub use mesh::{SeamTable, SourceMesh};
pub use pool::{CharacterPool, CharacterRecord, PoolEntry};
pub use skeleton::{Skeleton, Transform};
