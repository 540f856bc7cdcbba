//! PNG files of the images, through tiny-skia's encoder (a crowd-cpu dependency already).
//!
//! tiny-skia holds premultiplied pixels; every image the rasterizer makes is opaque (alpha 255), for
//! which premultiplied and straight are the same bytes, so encoding and decoding are exact.

use super::target::RenderTarget;
use super::RasterError;
use std::path::Path;
use tiny_skia::{IntSize, Pixmap};

/// Encodes straight RGBA8 (`width * height * 4` bytes, rows from the top) as PNG. Pixels that are not
/// opaque are premultiplied first (tiny-skia's format), which is exact only for opaque ones.
pub fn encode_png(width: u32, height: u32, rgba: &[u8]) -> Result<Vec<u8>, RasterError> {
    let size = IntSize::from_wh(width, height).ok_or(RasterError::TargetSize { width, height })?;
    if rgba.len() != width as usize * height as usize * 4 {
        return Err(RasterError::Png(format!(
            "{} bytes for a {width}x{height} RGBA8 image",
            rgba.len()
        )));
    }
    let mut data = rgba.to_vec();
    for p in data.chunks_exact_mut(4) {
        if p[3] != 255 {
            let a = p[3] as u32;
            for c in &mut p[..3] {
                *c = ((*c as u32 * a + 127) / 255) as u8;
            }
        }
    }
    let pixmap = Pixmap::from_vec(data, size)
        .ok_or_else(|| RasterError::Png(format!("cannot make a {width}x{height} pixmap")))?;
    pixmap
        .encode_png()
        .map_err(|e| RasterError::Png(e.to_string()))
}

/// Decodes a PNG into (width, height, straight RGBA8). Exact for opaque images.
pub fn decode_png(bytes: &[u8]) -> Result<(u32, u32, Vec<u8>), RasterError> {
    let pixmap = Pixmap::decode_png(bytes).map_err(|e| RasterError::Png(e.to_string()))?;
    let (w, h) = (pixmap.width(), pixmap.height());
    let data = pixmap
        .pixels()
        .iter()
        .flat_map(|p| {
            let c = p.demultiply();
            [c.red(), c.green(), c.blue(), c.alpha()]
        })
        .collect();
    Ok((w, h, data))
}

/// Writes straight RGBA8 as a PNG file.
pub fn save_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<(), RasterError> {
    let bytes = encode_png(width, height, rgba)?;
    std::fs::write(path, bytes).map_err(|source| RasterError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a PNG file into (width, height, straight RGBA8).
pub fn load_png(path: &Path) -> Result<(u32, u32, Vec<u8>), RasterError> {
    let bytes = std::fs::read(path).map_err(|source| RasterError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode_png(&bytes).map_err(|e| match e {
        RasterError::Png(what) => RasterError::Png(format!("{}: {what}", path.display())),
        e => e,
    })
}

impl RenderTarget {
    /// The colour image as PNG bytes.
    pub fn encode_png(&self) -> Result<Vec<u8>, RasterError> {
        encode_png(self.width(), self.height(), self.color_bytes())
    }

    /// Writes the colour image to `path` as PNG.
    pub fn save_png(&self, path: &Path) -> Result<(), RasterError> {
        save_png(path, self.width(), self.height(), self.color_bytes())
    }

    /// Writes the depth image for a person (see [`RenderTarget::depth_rgba8`]) to `path` as PNG.
    pub fn save_depth_png(&self, path: &Path) -> Result<(), RasterError> {
        save_png(path, self.width(), self.height(), &self.depth_rgba8())
    }

    /// Writes the id image for a person (see [`RenderTarget::ids_rgba8`]) to `path` as PNG.
    pub fn save_ids_png(&self, path: &Path) -> Result<(), RasterError> {
        save_png(path, self.width(), self.height(), &self.ids_rgba8())
    }
}
