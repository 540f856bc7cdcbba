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
