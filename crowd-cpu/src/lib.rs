pub mod skin;
pub mod raster;
