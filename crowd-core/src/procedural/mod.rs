//! Procedural characters, the built-in default that needs no files: a humanoid, a child (the humanoid
//! with other proportions) and a quadruped, each at any detail from a few hundred to a couple of
//! hundred thousand triangles, with idle, walk and run clips.
//!
//! Every character is one closed surface of smooth tubes around its bones (see `body.rs`), skinned
//! with smooth weights across the joints (at most four influences, normalized), with UVs along the
//! tubes (so it has real UV seams, tied by the mesh's seam table) and a few untextured light-coloured
//! materials. Model space: metres, Y up, facing +Z, standing on y = 0; the skeleton's rest rotations
//! are identity, so model space is its rest global space. Clips are keyframed LINEAR channels, looping;
//! [`gait`] measures the ground speed of each so that the crowd can move an instance at the speed its
//! feet show.

mod body;
mod clips;
mod gait;
mod humanoid;
mod locomotion;
mod quadruped;
mod skin;
mod surface;
mod tube;

pub use gait::{gait, gait_of, Gait};

use crate::character::Character;
use crate::error::{CoreError, Result};
use crate::material::Material;
use body::{Body, BodySpec};
use clips::{Contact, JointDef};
use glam::Vec3;
use std::fmt;
use std::str::FromStr;

/// Fewest triangles a procedural character may be asked for.
pub const MIN_DETAIL: u32 = 400;
/// Most triangles a procedural character may be asked for.
pub const MAX_DETAIL: u32 = 200_000;
/// The detail of the default crowd's characters.
pub const DEFAULT_DETAIL: u32 = 5_000;
/// How far the triangle count may be from the detail asked for, as a fraction of it (the generator
/// usually lands within 2%).
pub const DETAIL_TOLERANCE: f32 = 0.2;

/// Which built-in character to generate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ProceduralKind {
    /// An adult humanoid, 1.81 m, 22 joints.
    Humanoid,
    /// A large dog, 19 joints.
    Quadruped,
    /// A child: the humanoid at about 1.25 m, stockier, with a larger head.
    Child,
}

impl ProceduralKind {
    /// Every kind.
    pub const ALL: [ProceduralKind; 3] = [
        ProceduralKind::Humanoid,
        ProceduralKind::Quadruped,
        ProceduralKind::Child,
    ];

    /// The name `FromStr` reads and the character is called.
    pub fn name(self) -> &'static str {
        match self {
            ProceduralKind::Humanoid => "humanoid",
            ProceduralKind::Quadruped => "quadruped",
            ProceduralKind::Child => "child",
        }
    }
}

impl fmt::Display for ProceduralKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ProceduralKind {
    type Err = CoreError;

    /// Reads `humanoid`, `quadruped` or `child` (case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        let lower = s.trim().to_ascii_lowercase();
        ProceduralKind::ALL
            .into_iter()
            .find(|k| k.name() == lower)
            .ok_or_else(|| {
                CoreError::invalid(
                    "procedural kind",
                    format!("unknown kind '{s}'; expected humanoid, quadruped or child"),
                )
            })
    }
}

/// Generates a character of `kind` with about `detail` triangles (within [`DETAIL_TOLERANCE`]).
/// Fails when `detail` is outside [`MIN_DETAIL`]..=[`MAX_DETAIL`].
pub fn generate(kind: ProceduralKind, detail: u32) -> Result<Character> {
    match kind {
        ProceduralKind::Humanoid => humanoid(detail),
        ProceduralKind::Quadruped => quadruped(detail),
        ProceduralKind::Child => child(detail),
    }
}

/// The adult humanoid with about `detail` triangles.
pub fn humanoid(detail: u32) -> Result<Character> {
    humanoid_with("humanoid", &humanoid::ADULT, detail)
}

/// The child with about `detail` triangles.
pub fn child(detail: u32) -> Result<Character> {
    humanoid_with("child", &humanoid::CHILD, detail)
}

/// The quadruped with about `detail` triangles.
pub fn quadruped(detail: u32) -> Result<Character> {
    let (spec, joints) = quadruped::spec();
    assemble(
        "quadruped",
        spec,
        joints,
        quadruped::materials(),
        detail,
        quadruped::clips,
    )
}

fn humanoid_with(name: &str, pr: &humanoid::Proportions, detail: u32) -> Result<Character> {
    let (spec, joints) = humanoid::spec(pr);
    assemble(name, spec, joints, humanoid::materials(), detail, |s, c| {
        humanoid::clips(pr, s, c)
    })
}

/// Height below which a rest-pose point counts as touching the ground when clips are authored.
const CONTACT_HEIGHT: f32 = 0.012;

fn assemble(
    name: &str,
    spec: BodySpec,
    mut joints: Vec<JointDef>,
    materials: Vec<Material>,
    detail: u32,
    make_clips: impl FnOnce(&crate::skeleton::Skeleton, &[Contact]) -> Vec<crate::clip::Clip>,
) -> Result<Character> {
    if !(MIN_DETAIL..=MAX_DETAIL).contains(&detail) {
        return Err(CoreError::invalid(
            name,
            format!("detail {detail} is outside {MIN_DETAIL}..={MAX_DETAIL} triangles"),
        ));
    }
    let body = Body::new(spec)?;
    let plan = body.plan_for(name, detail)?;
    let mut surf = body.build(&plan)?;
    // Stand exactly on y = 0: the lowest ring vertex depends on the resolution by a millimetre or two.
    let floor = surf
        .points
        .iter()
        .map(|p| p.y)
        .fold(f32::INFINITY, f32::min);
    let shift = Vec3::Y * -floor;
    surf.translate(shift);
    for j in &mut joints {
        j.pos += shift;
    }
    let skeleton = clips::skeleton(&joints);
    let contacts: Vec<Contact> = surf
        .points
        .iter()
        .zip(&surf.skins)
        .filter(|(p, _)| p.y < CONTACT_HEIGHT)
        .map(|(p, s)| Contact { pos: *p, skin: *s })
        .collect();
    let clips = make_clips(&skeleton, &contacts);
    let source_vertices = surf.points.len();
    let mesh = surf.into_mesh()?;
    let c = Character {
        name: name.to_string(),
        mesh,
        skeleton,
        clips,
        materials,
        warnings: Vec::new(),
        source_vertices,
    };
    crate::validate::validate(&c)?;
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_count_what_builds_make() {
        for (spec, _) in [humanoid::spec(&humanoid::ADULT), quadruped::spec()] {
            let body = Body::new(spec).unwrap();
            for cols in [8, 12, 32, 60] {
                for alpha in [0.5, 1.0, 1.9] {
                    let Some(plan) = body.plan(cols, alpha * 0.85 / cols as f32) else {
                        continue;
                    };
                    let surf = body.build(&plan).unwrap();
                    assert_eq!(
                        surf.faces.len(),
                        plan.triangles,
                        "{cols} columns, alpha {alpha}"
                    );
                }
            }
        }
    }

    #[test]
    fn kinds_parse_and_print() {
        for k in ProceduralKind::ALL {
            assert_eq!(k.name().parse::<ProceduralKind>().unwrap(), k);
            assert_eq!(k.to_string(), k.name());
        }
        assert_eq!(
            "Humanoid".parse::<ProceduralKind>().unwrap(),
            ProceduralKind::Humanoid
        );
        let e = "robot".parse::<ProceduralKind>().unwrap_err().to_string();
        assert!(e.contains("robot") && e.contains("humanoid"), "{e}");
    }

    #[test]
    fn detail_out_of_range_is_an_error() {
        assert!(humanoid(10).is_err());
        assert!(quadruped(MAX_DETAIL + 1).is_err());
    }
}
