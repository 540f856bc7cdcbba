//! Shading of the visible pixels (DESIGN.md "Conventions"): one directional light, Lambert plus
//! ambient, base colour from the material's colour or texture times the instance tint, sRGB output.
//!
//! The rasterizer resolves visibility first and shades each pixel once, from the triangle that won
//! its depth test; the result is what a GPU writes, since its last surviving fragment is that one.
//!
//! Per pixel, with screen-space barycentrics `l_i` (from the integer edge functions at the pixel
//! centre) and the vertices' `1/w_i`: `b_i = (l_i / w_i) / sum_j (l_j / w_j)` (perspective-correct),
//! normal = `normalize(sum b_i n_i)` or, for a flat-shaded triangle, its geometric normal; a back face
//! of a double-sided material is lit from behind (its normal negated, as glTF asks); uv = `sum b_i uv_i`.
//! Colour = `base * (ambient + sun * max(dot(n, sun_dir), 0))`, encoded to sRGB and rounded to 8 bits;
//! alpha is 255 (the crowd is opaque; alpha is neither blended nor tested).
//!
//! Texture sampling, the way a wgpu sampler with `mag_filter = min_filter = Linear` and the material's
//! address modes samples an `Rgba8UnormSrgb` texture's base level: texels are decoded from sRGB to
//! linear first; texel centres lie at +0.5 (`x = u * width - 0.5`, likewise y from v, v = 0 at the top
//! row); the four texels `floor(x) + {0, 1}` by `floor(y) + {0, 1}` are wrapped per axis as Vulkan does
//! (repeat: modulo; clamp to edge: clamp; mirrored repeat: `(size - 1) - mirror((i mod 2 size) - size)`)
//! and blended with weights `fract(x)`, `fract(y)` in f32 (hardware uses 8-bit weights; the difference
//! is below 1/255 except between extreme texels).

use super::setup::{Face, SetupTri, EXTRA};
use super::tiles::NO_TRIANGLE;
use super::TintMode;
use crowd_core::frame::FrameVertex;
use crowd_core::material::Texture;
use crowd_core::pool::MaterialRecord;
use crowd_core::shading::{Lighting, GROUND_ID, VERTEX_FLAT, VERTEX_GROUND};
use glam::{Vec2, Vec3, Vec4};
use std::sync::LazyLock;

/// sRGB encoding of a linear value in [0, 1] (IEC 61966-2-1).
#[inline]
pub fn srgb_encode(c: f32) -> f32 {
    if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB decoding of an encoded value in [0, 1].
#[inline]
pub fn srgb_decode(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// A value in [0, 1] to 8 bits, rounding to nearest (a GPU's float-to-unorm conversion).
#[inline]
pub fn unorm8(c: f32) -> u8 {
    // NaN clamps to 0 through `as`.
    (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// A linear RGBA colour to the 8-bit sRGB pixel a `Rgba8UnormSrgb` target stores (alpha linear).
#[inline]
pub fn encode_pixel(c: [f32; 4]) -> [u8; 4] {
    [
        unorm8(srgb_encode(c[0].clamp(0.0, 1.0))),
        unorm8(srgb_encode(c[1].clamp(0.0, 1.0))),
        unorm8(srgb_encode(c[2].clamp(0.0, 1.0))),
        unorm8(c[3]),
    ]
}

static SRGB_TO_LINEAR: LazyLock<[f32; 256]> =
    LazyLock::new(|| std::array::from_fn(|i| srgb_decode(i as f32 / 255.0)));

/// Wrap codes of [`MaterialRecord`]: 0 repeat, 1 clamp to edge, 2 mirrored repeat (others: repeat).
#[inline]
fn wrap(i: i64, size: i64, mode: u32) -> usize {
    let j = match mode {
        1 => i.clamp(0, size - 1),
        2 => {
            let a = i.rem_euclid(2 * size) - size;
            let mirror = if a >= 0 { a } else { -(1 + a) };
            size - 1 - mirror
        }
        _ => i.rem_euclid(size),
    };
    j as usize
}

/// Bilinear sample of `tex` at `uv` (see the module comment), linear RGBA. The texture must have
/// `width * height * 4` bytes and a non-zero size (checked when the draw starts).
pub fn sample_bilinear(tex: &Texture, wrap_u: u32, wrap_v: u32, uv: Vec2) -> Vec4 {
    let (w, h) = (tex.width as i64, tex.height as i64);
    let x = uv.x * tex.width as f32 - 0.5;
    let y = uv.y * tex.height as f32 - 0.5;
    let (fx, fy) = (x.floor(), y.floor());
    let (ax, ay) = (x - fx, y - fy);
    // Saturating casts: a huge or NaN coordinate lands on some texel instead of overflowing.
    let (ix, iy) = (fx as i64, fy as i64);
    let xs = [wrap(ix, w, wrap_u), wrap(ix.saturating_add(1), w, wrap_u)];
    let ys = [wrap(iy, h, wrap_v), wrap(iy.saturating_add(1), h, wrap_v)];
    let lut = &*SRGB_TO_LINEAR;
    let texel = |x: usize, y: usize| {
        let o = (y * tex.width as usize + x) * 4;
        let p = &tex.rgba8[o..o + 4];
        Vec4::new(
            lut[p[0] as usize],
            lut[p[1] as usize],
            lut[p[2] as usize],
            p[3] as f32 / 255.0,
        )
    };
    let top = texel(xs[0], ys[0]) * (1.0 - ax) + texel(xs[1], ys[0]) * ax;
    let bottom = texel(xs[0], ys[1]) * (1.0 - ax) + texel(xs[1], ys[1]) * ax;
    top * (1.0 - ay) + bottom * ay
}

/// Everything the shading of one draw reads.
pub struct ShadeContext<'a> {
    /// Setup triangles (indexed by the visibility buffer).
    pub tris: &'a [SetupTri],
    /// Their faces.
    pub faces: &'a [Face],
    /// The frame's vertices.
    pub frame: &'a [FrameVertex],
    /// Extra vertices (ground, clipping).
    pub extra: &'a [FrameVertex],
    /// Materials.
    pub materials: &'a [MaterialRecord],
    /// Textures.
    pub textures: &'a [Texture],
    /// Per-slot tints.
    pub tints: &'a [[f32; 4]],
    /// How tints apply.
    pub tint_mode: TintMode,
    /// The light (sun direction normalised).
    pub lighting: Lighting,
}

impl ShadeContext<'_> {
    #[inline]
    fn vertex(&self, r: u32) -> &FrameVertex {
        if r & EXTRA != 0 {
            &self.extra[(r & !EXTRA) as usize]
        } else {
            &self.frame[r as usize]
        }
    }

    /// The colour and id of pixel (px, py), covered by setup triangle `t`.
    pub fn shade(&self, t: u32, px: i64, py: i64) -> ([u8; 4], u32) {
        let tri = &self.tris[t as usize];
        let face = &self.faces[tri.face as usize];
        let edges = tri.edges();
        let mut q = [0.0f32; 3];
        for i in 0..3 {
            q[i] = edges[i].at_pixel(px, py) as f32 * tri.inv_area * tri.inv_w[i];
        }
        let s = q[0] + q[1] + q[2];
        let b = if s > 0.0 {
            [q[0] / s, q[1] / s, q[2] / s]
        } else {
            [1.0 / 3.0; 3]
        };
        let v = tri.v.map(|r| self.vertex(r));
        let uv =
            Vec2::from(v[0].uv) * b[0] + Vec2::from(v[1].uv) * b[1] + Vec2::from(v[2].uv) * b[2];
        let face_normal = Vec3::from(face.normal);
        let mut n = if face.flags & VERTEX_FLAT != 0 {
            face_normal
        } else {
            (Vec3::from(v[0].normal) * b[0]
                + Vec3::from(v[1].normal) * b[1]
                + Vec3::from(v[2].normal) * b[2])
                .try_normalize()
                .unwrap_or(face_normal)
        };
        if tri.front == 0 {
            n = -n;
        }
        let l = &self.lighting;
        let (base, id) = if face.flags & VERTEX_GROUND != 0 {
            let parity = (uv.x.floor() + uv.y.floor()).rem_euclid(2.0);
            let c = if parity < 0.5 {
                l.ground_color_a
            } else {
                l.ground_color_b
            };
            (Vec3::new(c[0], c[1], c[2]), GROUND_ID)
        } else {
            (self.base_color(face, uv), face.slot)
        };
        let sun = Vec3::from_slice(&l.sun_direction[..3]);
        let lambert = n.dot(sun).max(0.0);
        let light =
            Vec3::from_slice(&l.ambient[..3]) + Vec3::from_slice(&l.sun_color[..3]) * lambert;
        let c = base * light;
        (encode_pixel([c.x, c.y, c.z, 1.0]), id)
    }

    fn base_color(&self, face: &Face, uv: Vec2) -> Vec3 {
        let tint = Vec4::from(self.tints[face.slot as usize]);
        if self.tint_mode == TintMode::Replace {
            return tint.truncate();
        }
        let m = &self.materials[face.material as usize];
        let mut c = Vec4::from(m.base_color);
        if m.texture_layer >= 0 {
            let tex = &self.textures[m.texture_layer as usize];
            c *= sample_bilinear(tex, m.wrap_u, m.wrap_v, uv);
        }
        (c * tint).truncate()
    }

    /// Shades the band starting at row `y0`: every pixel whose visibility names a triangle gets its
    /// colour and id. Returns (pixels covered by characters, pixels of ground).
    pub fn shade_band(
        &self,
        y0: u32,
        width: u32,
        vis: &[u32],
        color: &mut [[u8; 4]],
        ids: &mut [u32],
    ) -> (u64, u64) {
        let (mut crowd, mut ground) = (0, 0);
        for (i, &t) in vis.iter().enumerate() {
            if t == NO_TRIANGLE {
                continue;
            }
            let px = (i % width as usize) as i64;
            let py = (y0 as usize + i / width as usize) as i64;
            let (c, id) = self.shade(t, px, py);
            color[i] = c;
            ids[i] = id;
            if id == GROUND_ID {
                ground += 1;
            } else {
                crowd += 1;
            }
        }
        (crowd, ground)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crowd_core::material::WrapMode;

    #[test]
    fn srgb_round_trips_every_byte() {
        for i in 0..=255u8 {
            assert_eq!(unorm8(srgb_encode(srgb_decode(i as f32 / 255.0))), i);
        }
    }

    fn tex(w: u32, h: u32) -> Texture {
        Texture {
            width: w,
            height: h,
            rgba8: (0..w * h)
                .flat_map(|i| [(i * 30) as u8, 0, 0, 255])
                .collect(),
            wrap_u: WrapMode::Repeat,
            wrap_v: WrapMode::Repeat,
        }
    }

    #[test]
    fn texel_centres_sample_exactly() {
        let t = tex(4, 2);
        for y in 0..2 {
            for x in 0..4 {
                let uv = Vec2::new((x as f32 + 0.5) / 4.0, (y as f32 + 0.5) / 2.0);
                let s = sample_bilinear(&t, 0, 0, uv);
                let want = srgb_decode(((y * 4 + x) * 30) as f32 / 255.0);
                assert!((s.x - want).abs() < 1e-6, "texel {x},{y}");
            }
        }
    }

    #[test]
    fn wrap_modes_follow_vulkan() {
        // Repeat, clamp, mirrored repeat on a size-4 axis.
        let r: Vec<usize> = (-5..9).map(|i| wrap(i, 4, 0)).collect();
        assert_eq!(r, [3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0]);
        let c: Vec<usize> = (-2..6).map(|i| wrap(i, 4, 1)).collect();
        assert_eq!(c, [0, 0, 0, 1, 2, 3, 3, 3]);
        let m: Vec<usize> = (-5..9).map(|i| wrap(i, 4, 2)).collect();
        assert_eq!(m, [3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0]);
        // Halfway between the last and first texel: repeat blends them, clamp holds the last.
        let t = tex(4, 1);
        let a = sample_bilinear(&t, 0, 1, Vec2::new(1.0, 0.5)).x;
        let want = 0.5 * (srgb_decode(90.0 / 255.0) + srgb_decode(0.0));
        assert!((a - want).abs() < 1e-6);
        let b = sample_bilinear(&t, 1, 1, Vec2::new(1.0, 0.5)).x;
        assert!((b - srgb_decode(90.0 / 255.0)).abs() < 1e-6);
    }
}
