pub mod frame;
pub mod raster;
mod simd;
pub mod skin;
