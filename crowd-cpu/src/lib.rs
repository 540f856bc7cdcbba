pub mod skin;
pub mod raster;
pub mod frame;
