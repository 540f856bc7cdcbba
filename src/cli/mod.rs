//! One module per subcommand; each has `Args` (clap) and `run`.

pub mod bench;
pub mod inspect;
pub mod lod;
pub mod pose;
pub mod render;
pub mod render_gpu;
pub mod scene_args;
pub mod validate;
