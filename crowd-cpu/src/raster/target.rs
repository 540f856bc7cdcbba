//! The images a draw writes: colour (RGBA8, sRGB-encoded, as an `Rgba8UnormSrgb` target stores it),
//! depth (f32 with Depth32Float semantics: cleared to 1, test Less) and instance ids (u32, see
//! `crowd_core::shading`: the slot, `GROUND_ID` or `EMPTY_ID`). Rows run top to bottom.

use super::shade::encode_pixel;
use super::RasterError;
use crowd_core::shading::{Lighting, EMPTY_ID, GROUND_ID};

/// The largest width or height a target may have (wgpu's `max_texture_dimension_2d` on most GPUs).
pub const MAX_TARGET_SIZE: u32 = 16384;

/// A target's images, borrowed for a draw.
pub(crate) struct TargetBuffers<'a> {
    pub color: &'a mut [[u8; 4]],
    pub depth: &'a mut [f32],
    pub ids: &'a mut [u32],
    pub order: &'a mut [u32],
}

/// Colour, depth and id images of one size.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderTarget {
    width: u32,
    height: u32,
    color: Vec<[u8; 4]>,
    depth: Vec<f32>,
    ids: Vec<u32>,
    /// Per pixel, the draw-order rank of the fragment that holds it (see `tiles::ORDER_CLEAR`):
    /// decides exact depth ties when instances are drawn out of order.
    order: Vec<u32>,
}

impl RenderTarget {
    /// A target of `width` by `height` pixels, cleared to black, depth 1 and no ids. Both sizes must be
    /// in `1..=MAX_TARGET_SIZE`.
    pub fn new(width: u32, height: u32) -> Result<RenderTarget, RasterError> {
        if !(1..=MAX_TARGET_SIZE).contains(&width) || !(1..=MAX_TARGET_SIZE).contains(&height) {
            return Err(RasterError::TargetSize { width, height });
        }
        let n = width as usize * height as usize;
        Ok(RenderTarget {
            width,
            height,
            color: vec![[0, 0, 0, 255]; n],
            depth: vec![1.0; n],
            ids: vec![EMPTY_ID; n],
            order: vec![super::tiles::ORDER_CLEAR; n],
        })
    }

    /// Clears colour to `linear_rgb` (sRGB-encoded on the way; alpha is always 255, the target is
    /// opaque), depth to 1 and ids to `EMPTY_ID`.
    pub fn clear(&mut self, linear_rgb: [f32; 4]) {
        let c = encode_pixel([linear_rgb[0], linear_rgb[1], linear_rgb[2], 1.0]);
        self.color.fill(c);
        self.depth.fill(1.0);
        self.ids.fill(EMPTY_ID);
        self.order.fill(super::tiles::ORDER_CLEAR);
    }

    /// Clears to the lighting's clear colour (see [`RenderTarget::clear`]).
    pub fn clear_to(&mut self, lighting: &Lighting) {
        self.clear(lighting.clear_color);
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Colour pixels, row-major from the top, sRGB-encoded RGBA8.
    pub fn color(&self) -> &[[u8; 4]] {
        &self.color
    }

    /// Colour as bytes (`width * height * 4`).
    pub fn color_bytes(&self) -> &[u8] {
        bytemuck::cast_slice(&self.color)
    }

    /// Depth values z/w in [0, 1], 1 where nothing was drawn.
    pub fn depth(&self) -> &[f32] {
        &self.depth
    }

    /// Instance ids: the slot of the instance owning the pixel, `GROUND_ID` or `EMPTY_ID`.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// The colour of pixel (x, y), if inside.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 4]> {
        (x < self.width && y < self.height).then(|| self.color[(y * self.width + x) as usize])
    }

    /// The id of pixel (x, y), if inside.
    pub fn id(&self, x: u32, y: u32) -> Option<u32> {
        (x < self.width && y < self.height).then(|| self.ids[(y * self.width + x) as usize])
    }

    /// Pixels covered by a character (id below `GROUND_ID`).
    pub fn covered_pixels(&self) -> u64 {
        self.ids.iter().filter(|&&i| i < GROUND_ID).count() as u64
    }

    /// The three images as mutable slices (colour, depth, ids), for the rasterizer.
    pub(crate) fn buffers_mut(&mut self) -> TargetBuffers<'_> {
        TargetBuffers {
            color: &mut self.color,
            depth: &mut self.depth,
            ids: &mut self.ids,
            order: &mut self.order,
        }
    }

    /// The depth image for a person (see [`depth_rgba8`]).
    pub fn depth_rgba8(&self) -> Vec<u8> {
        depth_rgba8(&self.depth)
    }

    /// The id image for a person (see [`ids_rgba8`]).
    pub fn ids_rgba8(&self) -> Vec<u8> {
        ids_rgba8(&self.ids)
    }
}

/// A depth image (any backend's, row-major) for a person: near is bright, the drawn depth range
/// stretched over 255..=32, nothing drawn (depth 1) is black. Row-major RGBA8.
pub fn depth_rgba8(depth: &[f32]) -> Vec<u8> {
    let drawn = || depth.iter().copied().filter(|&d| d < 1.0);
    let lo = drawn().fold(f32::INFINITY, f32::min);
    let hi = drawn().fold(f32::NEG_INFINITY, f32::max);
    let span = (hi - lo).max(f32::MIN_POSITIVE);
    depth
        .iter()
        .flat_map(|&d| {
            let v = if d < 1.0 {
                (255.0 - 223.0 * (d - lo) / span).round() as u8
            } else {
                0
            };
            [v, v, v, 255]
        })
        .collect()
}

/// An id image (plan slots, [`GROUND_ID`], [`EMPTY_ID`]; any backend's) for a person: each slot a
/// colour of its own (a hash), ground dark grey, nothing black. Row-major RGBA8.
pub fn ids_rgba8(ids: &[u32]) -> Vec<u8> {
    ids.iter()
        .flat_map(|&id| match id {
            EMPTY_ID => [0, 0, 0, 255],
            GROUND_ID => [48, 48, 48, 255],
            s => {
                let h = s.wrapping_add(1).wrapping_mul(0x9E37_79B9);
                [
                    64 | (h >> 24) as u8,
                    64 | (h >> 16) as u8,
                    64 | (h >> 8) as u8,
                    255,
                ]
            }
        })
        .collect()
}
