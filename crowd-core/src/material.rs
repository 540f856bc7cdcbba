//! Materials: base colour, an optional base-colour texture and the double-sided flag.

/// How texture coordinates outside [0, 1] are mapped (glTF sampler wrap modes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum WrapMode {
    /// Tile.
    #[default]
    Repeat,
    /// Clamp to the edge texel.
    ClampToEdge,
    /// Tile, mirroring every other repeat.
    MirroredRepeat,
}

/// An RGBA8 image in sRGB encoding, base level only.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// `width * height * 4` bytes, rows top to bottom, sRGB-encoded colour, linear alpha.
    pub rgba8: Vec<u8>,
    /// Wrap mode along U.
    pub wrap_u: WrapMode,
    /// Wrap mode along V.
    pub wrap_v: WrapMode,
}

/// A character's surface description.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name from the file, or `material_N`.
    pub name: String,
    /// Linear RGBA base colour factor.
    pub base_color: [f32; 4],
    /// Base-colour texture, multiplied by `base_color`.
    pub texture: Option<Texture>,
    /// Whether back faces are drawn too.
    pub double_sided: bool,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".into(),
            base_color: [0.8, 0.8, 0.8, 1.0],
            texture: None,
            double_sided: false,
        }
    }
}

/// The size every texture gets in a texture array: the largest width and the largest height among
/// `textures`, each capped at `max_dim` (at least 1x1).
pub fn common_size(textures: &[Texture], max_dim: u32) -> (u32, u32) {
    let w = textures.iter().map(|t| t.width).max().unwrap_or(1);
    let h = textures.iter().map(|t| t.height).max().unwrap_or(1);
    (w.clamp(1, max_dim.max(1)), h.clamp(1, max_dim.max(1)))
}

/// The textures resized to one common size ([`common_size`]) for a texture array, so that one draw
/// samples every character's texture: a texture already of that size is copied unchanged; another
/// is resampled bilinearly (texel centres at +0.5, its own wrap modes, in linear light: decoded from
/// sRGB, blended, encoded and rounded). The GPU backend uploads these; the CPU rasterizer samples
/// the same list to agree with it. A texture whose bytes do not match its size becomes opaque white.
pub fn resize_to_common(textures: &[Texture], max_dim: u32) -> Vec<Texture> {
    let (w, h) = common_size(textures, max_dim);
    textures.iter().map(|t| resize(t, w, h)).collect()
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

fn wrap_index(i: i64, size: i64, mode: WrapMode) -> usize {
    let j = match mode {
        WrapMode::ClampToEdge => i.clamp(0, size - 1),
        WrapMode::MirroredRepeat => {
            let a = i.rem_euclid(2 * size) - size;
            let mirror = if a >= 0 { a } else { -(1 + a) };
            size - 1 - mirror
        }
        WrapMode::Repeat => i.rem_euclid(size),
    };
    j as usize
}

fn resize(t: &Texture, w: u32, h: u32) -> Texture {
    let valid = t.width > 0 && t.height > 0 && t.rgba8.len() == (t.width * t.height * 4) as usize;
    if !valid {
        return Texture {
            width: w,
            height: h,
            rgba8: vec![255; (w * h * 4) as usize],
            wrap_u: t.wrap_u,
            wrap_v: t.wrap_v,
        };
    }
    if t.width == w && t.height == h {
        return t.clone();
    }
    let lut: Vec<f32> = (0..256).map(|i| srgb_to_linear(i as f32 / 255.0)).collect();
    let (sw, sh) = (t.width as i64, t.height as i64);
    let mut out = Vec::with_capacity((w * h * 4) as usize);
    for y in 0..h {
        for x in 0..w {
            let sx = (x as f32 + 0.5) / w as f32 * t.width as f32 - 0.5;
            let sy = (y as f32 + 0.5) / h as f32 * t.height as f32 - 0.5;
            let (fx, fy) = (sx.floor(), sy.floor());
            let (ax, ay) = (sx - fx, sy - fy);
            let xs = [
                wrap_index(fx as i64, sw, t.wrap_u),
                wrap_index(fx as i64 + 1, sw, t.wrap_u),
            ];
            let ys = [
                wrap_index(fy as i64, sh, t.wrap_v),
                wrap_index(fy as i64 + 1, sh, t.wrap_v),
            ];
            for ch in 0..4 {
                let texel = |xi: usize, yi: usize| {
                    let b = t.rgba8[(yi * t.width as usize + xi) * 4 + ch];
                    if ch == 3 {
                        b as f32 / 255.0
                    } else {
                        lut[b as usize]
                    }
                };
                let top = texel(xs[0], ys[0]) * (1.0 - ax) + texel(xs[1], ys[0]) * ax;
                let bottom = texel(xs[0], ys[1]) * (1.0 - ax) + texel(xs[1], ys[1]) * ax;
                let v = (top * (1.0 - ay) + bottom * ay).clamp(0.0, 1.0);
                let e = if ch == 3 { v } else { linear_to_srgb(v) };
                out.push((e * 255.0 + 0.5) as u8);
            }
        }
    }
    Texture {
        width: w,
        height: h,
        rgba8: out,
        wrap_u: t.wrap_u,
        wrap_v: t.wrap_v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tex(w: u32, h: u32, v: u8) -> Texture {
        Texture {
            width: w,
            height: h,
            rgba8: vec![v; (w * h * 4) as usize],
            wrap_u: WrapMode::Repeat,
            wrap_v: WrapMode::ClampToEdge,
        }
    }

    #[test]
    fn common_size_keeps_equal_textures_and_resizes_others() {
        let a = tex(4, 2, 10);
        let b = tex(2, 8, 200);
        assert_eq!(common_size(&[a.clone(), b.clone()], 16384), (4, 8));
        let r = resize_to_common(&[a.clone(), b], 16384);
        assert!(r.iter().all(|t| t.width == 4 && t.height == 8));
        // a constant texture stays constant
        assert!(
            r[0].rgba8.iter().all(|&x| x == 10),
            "{:?}",
            &r[0].rgba8[..8]
        );
        assert!(r[1].rgba8.iter().all(|&x| x == 200));
        assert_eq!(resize_to_common(std::slice::from_ref(&a), 16384), vec![a]);
        assert_eq!(common_size(&[], 16384), (1, 1));
        assert_eq!(common_size(&[tex(9000, 3, 0)], 8192), (8192, 3));
    }
}
