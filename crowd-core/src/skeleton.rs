//! Joint hierarchy of a character.

use glam::{Mat4, Quat, Vec3};

/// Translation, rotation and scale of a joint relative to its parent (glTF's TRS).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Translation.
    pub translation: Vec3,
    /// Unit rotation.
    pub rotation: Quat,
    /// Per-axis scale (glTF allows it to be non-uniform).
    pub scale: Vec3,
}

impl Default for Transform {
    fn default() -> Self {
        Transform::IDENTITY
    }
}

impl Transform {
    /// No translation, rotation or scale.
    pub const IDENTITY: Transform = Transform {
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
        scale: Vec3::ONE,
    };

    /// The matrix `T * R * S`.
    pub fn matrix(&self) -> Mat4 {
        Mat4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }

    /// Decomposes an affine matrix (no shear).
    pub fn from_matrix(m: Mat4) -> Self {
        let (scale, rotation, translation) = m.to_scale_rotation_translation();
        Transform {
            translation,
            rotation,
            scale,
        }
    }
}

/// A character's skeleton, joints in the file's order (a parent may come after its child).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Skeleton {
    /// Joint names (generated as `joint_N` where the file has none).
    pub names: Vec<String>,
    /// Parent joint of each joint, `None` for a root.
    pub parents: Vec<Option<u32>>,
    /// Rest (bind-time) local transform of each joint; animation channels replace its parts.
    pub rest: Vec<Transform>,
    /// Inverse bind matrix of each joint (model space to joint space).
    pub inverse_bind: Vec<Mat4>,
    /// For a root joint, the global transform of its ancestor nodes that are not joints (glTF: the
    /// scene's root space); identity for the others.
    pub root_parent: Vec<Mat4>,
}

impl Skeleton {
    /// Number of joints.
    pub fn joint_count(&self) -> usize {
        self.parents.len()
    }

    /// A one-joint skeleton whose joint is the identity: a static character.
    pub fn single() -> Self {
        Skeleton {
            names: vec!["root".into()],
            parents: vec![None],
            rest: vec![Transform::IDENTITY],
            inverse_bind: vec![Mat4::IDENTITY],
            root_parent: vec![Mat4::IDENTITY],
        }
    }
}
