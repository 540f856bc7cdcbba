//! Asset import: a character file (glTF 2.0 `.glb`/`.gltf`, Wavefront `.obj`) to a validated
//! [`Character`].
//!
//! Every importer turns its file into triangle corners and hands them to
//! [`crate::seam::rebuild`], so all characters leave here with one position, normal, UV, material
//! and skin per vertex, and a seam table. Problems the importer can fix (weights that do not sum to 1,
//! missing normals, lines mixed with triangles) are fixed and counted in [`Character::warnings`]; anything
//! else is an error naming the file and the object. No input makes this module panic: the importers
//! check what they read, and [`load`] turns a panic inside a third-party parser into an error as a last
//! line of defence.

pub mod gltf;
pub mod obj;

use std::path::Path;

use glam::Vec3;

use crate::character::Character;
use crate::error::{CoreError, Result};
use crate::material::{Texture, WrapMode};
use crate::validate::validate;

/// Loads the character in `path`, choosing the importer by extension (`.glb`, `.gltf`, `.obj`, any
/// case), and checks it with [`validate`]. Errors name the file.
pub fn load(path: &Path) -> Result<Character> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let import: fn(&Path) -> Result<Character> = match ext.as_deref() {
        Some("glb") | Some("gltf") => self::gltf::load,
        Some("obj") => self::obj::load,
        _ => {
            return Err(CoreError::format(
                path,
                format!(
                    "unsupported file type {}: crowd imports .glb, .gltf and .obj",
                    ext.map(|e| format!("'.{e}'"))
                        .unwrap_or_else(|| "(no extension)".into())
                ),
            ))
        }
    };
    let character = guard(path, || import(path))?;
    validate(&character).map_err(|e| in_file(e, path))?;
    Ok(character)
}

/// Problems an importer fixed, as the warning lines that end up in [`Character::warnings`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ImportReport {
    warnings: Vec<String>,
}

impl ImportReport {
    /// An empty report.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records one warning.
    pub fn warn(&mut self, message: impl Into<String>) {
        self.warnings.push(message.into());
    }

    /// Records `message(count)` when `count > 0`: the form every counted fix takes, e.g.
    /// `"renormalized skin weights of 210 vertices"`.
    pub fn warn_count(&mut self, count: usize, message: impl FnOnce(usize) -> String) {
        if count > 0 {
            self.warnings.push(message(count));
        }
    }

    /// The warnings so far.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The warnings, for [`Character::warnings`].
    pub fn into_warnings(self) -> Vec<String> {
        self.warnings
    }
}

/// Re-labels a validation error with the file it came from.
fn in_file(e: CoreError, path: &Path) -> CoreError {
    let context = path.display().to_string();
    match e {
        CoreError::Invalid { what, .. } => CoreError::Invalid { context, what },
        CoreError::Limit { what, limit, .. } => CoreError::Limit {
            context,
            what,
            limit,
        },
        other => other,
    }
}

/// Runs an importer, turning a panic (a bug in a parser we call) into a format error for the file.
fn guard(path: &Path, f: impl FnOnce() -> Result<Character>) -> Result<Character> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(CoreError::format(
                path,
                format!("malformed file: a parser panicked ({msg})"),
            ))
        }
    }
}

/// The unit normal of a counter-clockwise triangle, `None` when it has no area.
pub(crate) fn face_normal(a: Vec3, b: Vec3, c: Vec3) -> Option<Vec3> {
    let n = (b - a).cross(c - a);
    let len = n.length();
    (len.is_finite() && len > f32::MIN_POSITIVE).then(|| n / len)
}

/// Decodes an encoded image (PNG or JPEG, told apart by content) to RGBA8.
pub(crate) fn decode_texture(
    bytes: &[u8],
    wrap_u: WrapMode,
    wrap_v: WrapMode,
) -> std::result::Result<Texture, String> {
    let img = image::load_from_memory(bytes).map_err(|e| e.to_string())?;
    let rgba = img.to_rgba8();
    let (width, height) = rgba.dimensions();
    if width == 0 || height == 0 {
        return Err("the image is empty".into());
    }
    Ok(Texture {
        width,
        height,
        rgba8: rgba.into_raw(),
        wrap_u,
        wrap_v,
    })
}

/// The file stem, as the character's name.
pub(crate) fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "character".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_counts_only_nonzero() {
        let mut r = ImportReport::new();
        r.warn_count(0, |n| format!("{n} things"));
        r.warn_count(3, |n| format!("{n} things"));
        assert_eq!(r.warnings(), &["3 things".to_string()]);
    }

    #[test]
    fn unknown_extension_is_a_clear_error() {
        let e = load(Path::new("model.fbx")).unwrap_err().to_string();
        assert!(e.contains("model.fbx") && e.contains(".fbx"), "{e}");
    }

    #[test]
    fn degenerate_face_has_no_normal() {
        assert!(face_normal(Vec3::ZERO, Vec3::X, Vec3::X * 2.0).is_none());
        assert_eq!(face_normal(Vec3::ZERO, Vec3::X, Vec3::Y), Some(Vec3::Z));
    }
}
