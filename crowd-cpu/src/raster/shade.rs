//! Shading of the visible pixels (DESIGN.md "Conventions"): one directional light, Lambert plus
//! ambient, base colour from the material's colour or texture times the instance tint, sRGB output.
//!
//! The rasterizer resolves visibility first and shades each pixel once, from the triangle that won
//! its depth test; the result is what a GPU writes, since its last surviving fragment is that one.
//!
//! Per pixel, with screen-space barycentrics `l_i` (from the integer edge functions at the pixel
//! centre) and the vertices' `1/w_i`: `b_i = (l_i / w_i) / sum_j (l_j / w_j)` (perspective-correct),
//! normal = `normalize(sum b_i n_i)`, negated on a back face of a double-sided material (lit from
//! behind, as glTF asks); for a flat-shaded triangle (or where the blended normal is zero) the
//! geometric normal `normalize(cross(p1 - p0, p2 - p0))` turned to face the eye (the camera sits at
//! the origin of the camera-relative positions: negated when `dot(n, p0) > 0`), which is what the GPU
//! gets from `cross(dpdx(p), dpdy(p))`; uv = `sum b_i uv_i`.
//! Colour = `base * (ambient + sun * max(dot(n, sun_dir), 0))`, encoded to sRGB and rounded to the
//! nearest 8-bit value (exactly: by comparison with the 255 decision thresholds); alpha is 255 (the
//! crowd is opaque; alpha is neither blended nor tested).
//!
//! Texture sampling, the way a wgpu sampler with `mag_filter = min_filter = Linear` and the material's
//! address modes samples an `Rgba8UnormSrgb` texture's base level: texels are decoded from sRGB to
//! linear first; texel centres lie at +0.5 (`x = u * width - 0.5`, likewise y from v, v = 0 at the top
//! row); the four texels `floor(x) + {0, 1}` by `floor(y) + {0, 1}` are wrapped per axis as Vulkan does
//! (repeat: modulo; clamp to edge: clamp; mirrored repeat: `(size - 1) - mirror((i mod 2 size) - size)`)
//! and blended with weights `fract(x)`, `fract(y)` in f32 (hardware uses 8-bit weights; the difference
//! is below 1/255 except between extreme texels).

use super::setup::{EXTRA, FRONT};
use super::tiles::{LOCAL_BITS, NO_TRIANGLE};
use super::{Chunk, TintMode};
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
        srgb_encode8(c[0]),
        srgb_encode8(c[1]),
        srgb_encode8(c[2]),
        unorm8(c[3]),
    ]
}

/// Decision thresholds of the sRGB encoding: byte b (>= 1) is the nearest for linear values from
/// `thresholds[b] = decode((b - 0.5) / 255)` (computed in f64) up to the next; and, for a quick start,
/// the byte at each of 4096 equal steps of [0, 1].
struct SrgbEncoder {
    /// `thresholds[256]` is infinite so that a step past 255 never happens.
    thresholds: [f32; 257],
    start: [u8; SRGB_STEPS + 1],
}

/// Steps of the start table: fine enough that the byte at a step and the answer differ by at most 2
/// (the encoding is steepest at 0: 12.92 * 255 bytes per unit, under one byte per step).
const SRGB_STEPS: usize = 4096;

static SRGB_ENCODER: LazyLock<SrgbEncoder> = LazyLock::new(|| {
    let decode = |c: f64| {
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    let mut thresholds = [f32::INFINITY; 257];
    thresholds[0] = 0.0;
    for (b, t) in thresholds.iter_mut().enumerate().take(256).skip(1) {
        *t = decode((b as f64 - 0.5) / 255.0) as f32;
    }
    let mut start = [0u8; SRGB_STEPS + 1];
    let mut b = 0usize;
    for (i, s) in start.iter_mut().enumerate() {
        let c = i as f32 / SRGB_STEPS as f32;
        while c >= thresholds[b + 1] {
            b += 1;
        }
        *s = b as u8;
    }
    SrgbEncoder { thresholds, start }
});

/// A linear value to its nearest 8-bit sRGB code: `round(255 * srgb_encode(c))` computed exactly
/// (clamped to [0, 1]; NaN gives 0). Equals `unorm8(srgb_encode(c))` except where f32 rounding in
/// `powf` puts that within a hair of a half step.
#[inline]
pub fn srgb_encode8(c: f32) -> u8 {
    let e = &*SRGB_ENCODER;
    let c = if c > 0.0 { c.min(1.0) } else { 0.0 };
    let mut b = e.start[(c * SRGB_STEPS as f32) as usize] as usize;
    // Two branch-free steps (see SRGB_STEPS).
    b += usize::from(c >= e.thresholds[b + 1]);
    b += usize::from(c >= e.thresholds[b + 1]);
    b as u8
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
    /// The draw's chunks of setup triangles (indexed by the visibility buffer).
    pub chunks: &'a [Chunk],
    /// The frame's vertices.
    pub frame: &'a [FrameVertex],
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
    /// The colour and id of pixel (px, py), covered by triangle `t` (a visibility value).
    pub fn shade(&self, t: u32, px: i64, py: i64) -> ([u8; 4], u32) {
        let chunk = &self.chunks[(t >> LOCAL_BITS) as usize];
        let tri = &chunk.tris[(t & ((1 << LOCAL_BITS) - 1)) as usize];
        let edges = tri.edges();
        let mut q = [0.0f32; 3];
        for i in 0..3 {
            q[i] = edges[i].at_pixel(px, py) as f32 * tri.inv_area * tri.inv_w[i];
        }
        let s = q[0] + q[1] + q[2];
        let b = if s > 0.0 {
            let r = 1.0 / s;
            [q[0] * r, q[1] * r, q[2] * r]
        } else {
            [1.0 / 3.0; 3]
        };
        let v = tri.v.map(|r| {
            if r & EXTRA != 0 {
                &chunk.extra[(r & !EXTRA) as usize]
            } else {
                &self.frame[r as usize]
            }
        });
        let uv =
            Vec2::from(v[0].uv) * b[0] + Vec2::from(v[1].uv) * b[1] + Vec2::from(v[2].uv) * b[2];
        // The geometric normal, facing the eye at the origin.
        let face_normal = || {
            let p = v.map(|v| Vec3::from(v.position));
            let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
            if n.dot(p[0]) > 0.0 {
                -n
            } else {
                n
            }
        };
        let n = if tri.flags & VERTEX_FLAT != 0 {
            face_normal()
        } else {
            match (Vec3::from(v[0].normal) * b[0]
                + Vec3::from(v[1].normal) * b[1]
                + Vec3::from(v[2].normal) * b[2])
                .try_normalize()
            {
                Some(n) if tri.flags & FRONT != 0 => n,
                Some(n) => -n,
                None => face_normal(),
            }
        };
        let l = &self.lighting;
        let (base, id) = if tri.flags & VERTEX_GROUND != 0 {
            let parity = (uv.x.floor() + uv.y.floor()).rem_euclid(2.0);
            let c = if parity < 0.5 {
                l.ground_color_a
            } else {
                l.ground_color_b
            };
            (Vec3::new(c[0], c[1], c[2]), GROUND_ID)
        } else {
            (self.base_color(tri.material, tri.slot, uv), tri.slot)
        };
        let sun = Vec3::from_slice(&l.sun_direction[..3]);
        let lambert = n.dot(sun).max(0.0);
        let light =
            Vec3::from_slice(&l.ambient[..3]) + Vec3::from_slice(&l.sun_color[..3]) * lambert;
        let c = base * light;
        (encode_pixel([c.x, c.y, c.z, 1.0]), id)
    }

    fn base_color(&self, material: u32, slot: u32, uv: Vec2) -> Vec3 {
        let tint = Vec4::from(self.tints[slot as usize]);
        if self.tint_mode == TintMode::Replace {
            return tint.truncate();
        }
        let m = &self.materials[material as usize];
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
        let w = width as usize;
        for (row, ((vis, color), ids)) in vis
            .chunks_exact(w)
            .zip(color.chunks_exact_mut(w))
            .zip(ids.chunks_exact_mut(w))
            .enumerate()
        {
            let py = y0 as i64 + row as i64;
            for (px, &t) in vis.iter().enumerate() {
                if t == NO_TRIANGLE {
                    continue;
                }
                let (c, id) = self.shade(t, px as i64, py);
                color[px] = c;
                ids[px] = id;
                if id == GROUND_ID {
                    ground += 1;
                } else {
                    crowd += 1;
                }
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

    #[test]
    fn the_table_encoder_rounds_like_the_formula() {
        let mut differ = 0;
        for i in 0..=200_000 {
            let c = i as f32 / 200_000.0;
            let (a, b) = (srgb_encode8(c), unorm8(srgb_encode(c)));
            if a != b {
                // Only where the exact value is within a hair of a half step.
                let exact = {
                    let c = c as f64;
                    if c <= 0.0031308 {
                        12.92 * c
                    } else {
                        1.055 * c.powf(1.0 / 2.4) - 0.055
                    }
                } * 255.0;
                assert!(
                    (exact - exact.floor() - 0.5).abs() < 1e-4,
                    "{c}: {a} vs {b}"
                );
                differ += 1;
            }
        }
        assert!(differ < 20, "{differ}");
        // The start table is fine enough for two steps.
        let e = &*SRGB_ENCODER;
        for i in 0..SRGB_STEPS {
            let lo = e.start[i] as usize;
            let hi = e.start[i + 1] as usize;
            assert!(hi - lo <= 1, "step {i}: {lo}..{hi}");
        }
        assert_eq!(
            (
                srgb_encode8(-1.0),
                srgb_encode8(f32::NAN),
                srgb_encode8(7.0)
            ),
            (0, 0, 255)
        );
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
