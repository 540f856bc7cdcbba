pub mod placeholder {}
pub mod raster;
