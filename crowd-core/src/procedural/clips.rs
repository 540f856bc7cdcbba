//! Authoring looping clips from poses of the cycle phase: keyframed LINEAR rotation channels per
//! joint and a root translation, raised wherever a foot would otherwise sink below the ground.

use super::skin::Skin;
use crate::anim::pose::Poser;
use crate::anim::skin::blend_matrices;
use crate::clip::{Channel, ChannelTarget, Clip, Interpolation};
use crate::skeleton::{Skeleton, Transform};
use glam::{Mat4, Quat, Vec3};

/// A joint of a procedural skeleton: its name, parent and rest position (model space). Rest rotations
/// are identity, so model space is the skeleton's rest global space and a joint's inverse bind matrix
/// is a translation by minus its position.
#[derive(Clone, Debug)]
pub(crate) struct JointDef {
    /// Name.
    pub name: &'static str,
    /// Parent joint.
    pub parent: Option<usize>,
    /// Rest position.
    pub pos: Vec3,
}

/// The skeleton of `joints`, parents listed before children.
pub(crate) fn skeleton(joints: &[JointDef]) -> Skeleton {
    Skeleton {
        names: joints.iter().map(|j| j.name.to_string()).collect(),
        parents: joints.iter().map(|j| j.parent.map(|p| p as u32)).collect(),
        rest: joints
            .iter()
            .map(|j| Transform {
                translation: j.pos - j.parent.map_or(Vec3::ZERO, |p| joints[p].pos),
                ..Transform::IDENTITY
            })
            .collect(),
        inverse_bind: joints
            .iter()
            .map(|j| Mat4::from_translation(-j.pos))
            .collect(),
        root_parent: vec![Mat4::IDENTITY; joints.len()],
    }
}

/// A point of the sole (or paw) that may touch the ground, with its skin.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Contact {
    /// Rest position.
    pub pos: Vec3,
    /// Its skin.
    pub skin: Skin,
}

/// Timing of a clip: its name, its duration (one cycle) and its number of key intervals.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Timing {
    /// Clip name.
    pub name: &'static str,
    /// Seconds per cycle.
    pub duration: f32,
    /// Key intervals; the clip has `keys + 1` keys, the last equal to the first so it loops.
    pub keys: usize,
}

/// A looping clip: at each key, `pose(phase)` gives every joint's local rotation (relative to rest)
/// and a vertical offset of the root `root`; the root is raised further wherever one of `contacts`
/// would be below the ground, so no foot ever sinks into it.
pub(crate) fn author(
    timing: Timing,
    skeleton: &Skeleton,
    root: usize,
    contacts: &[Contact],
    pose: impl Fn(f32) -> (Vec<Quat>, f32),
) -> Clip {
    let keys = timing.keys.max(2);
    let poses = (0..keys).map(|k| pose(k as f32 / keys as f32)).collect();
    author_keys(timing, skeleton, root, contacts, poses)
}

/// As [`author`] with the poses of keys `0..timing.keys` given; the last key repeats the first, so
/// the clip loops.
pub(crate) fn author_keys(
    timing: Timing,
    skeleton: &Skeleton,
    root: usize,
    contacts: &[Contact],
    poses: Vec<(Vec<Quat>, f32)>,
) -> Clip {
    let n = skeleton.joint_count();
    let keys = poses.len().max(1);
    let times: Vec<f32> = (0..=keys)
        .map(|k| timing.duration * k as f32 / keys as f32)
        .collect();
    let mut rotations: Vec<Vec<Quat>> = vec![Vec::with_capacity(keys + 1); n];
    let mut root_t = Vec::with_capacity(keys + 1);
    let mut poser = Poser::new(skeleton);
    let mut mats: Vec<Mat4> = Vec::with_capacity(n);
    for k in 0..=keys {
        let (rot, dy) = &poses[k % keys];
        let mut local = locals(skeleton, rot);
        if let Some(r) = local.get_mut(root) {
            r.translation.y += dy;
        }
        poser.skinning_from_locals(&local, &mut mats);
        let lowest = contacts
            .iter()
            .map(|c| {
                blend_matrices(&mats, c.skin.joints.map(u32::from), c.skin.weights)
                    .transform_point3(c.pos)
                    .y
            })
            .fold(f32::INFINITY, f32::min);
        let raise = if lowest.is_finite() {
            (-lowest).max(0.0)
        } else {
            0.0
        };
        root_t.push(local[root].translation + Vec3::Y * raise);
        for (j, q) in local.iter().enumerate() {
            // Keep neighbouring keys in one hemisphere so interpolation takes the short way.
            let mut q = q.rotation;
            if let Some(prev) = rotations[j].last() {
                if prev.dot(q) < 0.0 {
                    q = -q;
                }
            }
            rotations[j].push(q);
        }
    }
    let mut channels = Vec::new();
    for (j, qs) in rotations.into_iter().enumerate() {
        let rest = skeleton.rest[j].rotation;
        if qs.iter().all(|q| q.dot(rest).abs() > 1.0 - 1e-7) {
            continue;
        }
        channels.push(Channel {
            joint: j as u32,
            target: ChannelTarget::Rotation,
            interpolation: Interpolation::Linear,
            times: times.clone(),
            values: qs.iter().map(|q| q.to_array()).collect(),
        });
    }
    channels.push(Channel {
        joint: root as u32,
        target: ChannelTarget::Translation,
        interpolation: Interpolation::Linear,
        times: times.clone(),
        values: root_t.iter().map(|t| [t.x, t.y, t.z, 0.0]).collect(),
    });
    Clip {
        name: timing.name.to_string(),
        duration: timing.duration,
        channels,
        looping: true,
    }
}

/// The local transforms of a pose: the rest transforms turned by `rot` (one rotation per joint,
/// missing ones identity).
pub(crate) fn locals(skeleton: &Skeleton, rot: &[Quat]) -> Vec<Transform> {
    skeleton
        .rest
        .iter()
        .enumerate()
        .map(|(j, r)| Transform {
            rotation: (r.rotation * rot.get(j).copied().unwrap_or(Quat::IDENTITY)).normalize(),
            ..*r
        })
        .collect()
}

/// Rest position of joint `j` in model space.
pub(crate) fn rest_position(skeleton: &Skeleton, j: usize) -> Vec3 {
    skeleton.inverse_bind[j].inverse().w_axis.truncate()
}

/// Rotation about +X by `a` radians (for a limb hanging down, positive swings it backwards).
pub(crate) fn rx(a: f32) -> Quat {
    Quat::from_rotation_x(a)
}

/// Rotation about +Y by `a` radians.
pub(crate) fn ry(a: f32) -> Quat {
    Quat::from_rotation_y(a)
}

/// Rotation about +Z by `a` radians.
pub(crate) fn rz(a: f32) -> Quat {
    Quat::from_rotation_z(a)
}
