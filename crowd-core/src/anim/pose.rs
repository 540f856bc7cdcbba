//! From local joint transforms to model (global) matrices and skinning matrices.
//!
//! - Joints may be listed in any order (a parent after its child): [`Poser::new`] orders them once,
//!   parents first. A joint whose parent index is out of range or itself, or whose ancestry loops, is
//!   treated as a root (never a panic; `validate` reports such skeletons as errors).
//! - A root's global transform is `Skeleton::root_parent[j] * local` (glTF: the joints' non-joint
//!   ancestor nodes, so the result is in the scene's root space); a child's is `parent * local`.
//! - Skinning matrix = global * inverse bind (glTF "Skins"; the skinned mesh node's own transform is
//!   ignored, as the spec says).
//! - Precision: the chain is composed in `f64` and each skinning matrix is rounded to `f32` once, so a
//!   skeleton far from the origin (global and inverse bind translations of 1,000 m that cancel) keeps
//!   its matrices exact to `f32` rounding instead of losing digits in every product.

use crate::clip::Clip;
use crate::skeleton::{Skeleton, Transform};
use glam::{DMat4, DQuat, DVec3, Mat4};

/// The `f64` matrix `T * R * S` of a local transform.
pub fn transform_dmat4(t: &Transform) -> DMat4 {
    DMat4::from_scale_rotation_translation(
        t.scale.as_dvec3(),
        DQuat::from_xyzw(
            t.rotation.x as f64,
            t.rotation.y as f64,
            t.rotation.z as f64,
            t.rotation.w as f64,
        ),
        t.translation.as_dvec3(),
    )
}

/// Evaluates poses of one skeleton: the joint order is computed once, scratch buffers are reused.
#[derive(Clone, Debug)]
pub struct Poser<'a> {
    skeleton: &'a Skeleton,
    /// Joints with every parent before its children.
    order: Vec<u32>,
    /// Parent used for each joint (`None` for roots and for joints with a broken ancestry).
    parent: Vec<Option<u32>>,
    locals: Vec<Transform>,
    globals: Vec<DMat4>,
}

impl<'a> Poser<'a> {
    /// Orders the joints of `skeleton` parents first.
    pub fn new(skeleton: &'a Skeleton) -> Self {
        let n = skeleton.joint_count();
        let raw = |j: usize| -> Option<usize> {
            skeleton.parents[j]
                .map(|p| p as usize)
                .filter(|&p| p < n && p != j)
        };
        // Depth of each joint by walking up; a walk longer than n steps is a cycle.
        let mut depth = vec![0usize; n];
        let mut parent = vec![None; n];
        for j in 0..n {
            let (mut k, mut steps) = (j, 0usize);
            while let Some(p) = raw(k) {
                k = p;
                steps += 1;
                if steps > n {
                    break;
                }
            }
            if steps <= n {
                depth[j] = steps;
                parent[j] = raw(j).map(|p| p as u32);
            }
        }
        let mut order: Vec<u32> = (0..n as u32).collect();
        // A parent's depth is its child's minus one, so sorting by depth puts parents first.
        order.sort_by_key(|&j| depth[j as usize]);
        Poser {
            skeleton,
            order,
            parent,
            locals: Vec::with_capacity(n),
            globals: vec![DMat4::IDENTITY; n],
        }
    }

    /// The skeleton.
    pub fn skeleton(&self) -> &'a Skeleton {
        self.skeleton
    }

    /// Joint indices with every parent before its children.
    pub fn order(&self) -> &[u32] {
        &self.order
    }

    /// The global (model-space) matrix of every joint for the given local transforms (one per joint;
    /// missing ones are the identity).
    pub fn globals(&mut self, locals: &[Transform]) -> &[DMat4] {
        let s = self.skeleton;
        for &j in &self.order {
            let j = j as usize;
            let local = transform_dmat4(locals.get(j).unwrap_or(&Transform::IDENTITY));
            self.globals[j] = match self.parent[j] {
                Some(p) => self.globals[p as usize] * local,
                None => {
                    s.root_parent
                        .get(j)
                        .copied()
                        .unwrap_or(Mat4::IDENTITY)
                        .as_dmat4()
                        * local
                }
            };
        }
        &self.globals
    }

    /// The global matrices at playback time `time` of `clip` (the rest pose for `None`).
    pub fn sample_globals(&mut self, clip: Option<&Clip>, time: f32) -> &[DMat4] {
        let t = clip.map_or(0.0, |c| super::sample::clip_time(c, time));
        self.globals_at_clip_time(clip, t)
    }

    /// The global matrices at clip time `t` of `clip`, not wrapped (see
    /// [`super::sample::sample_at_clip_time_into`]).
    pub fn globals_at_clip_time(&mut self, clip: Option<&Clip>, t: f32) -> &[DMat4] {
        let mut locals = std::mem::take(&mut self.locals);
        match clip {
            Some(c) => super::sample::sample_at_clip_time_into(self.skeleton, c, t, &mut locals),
            None => {
                locals.clear();
                locals.extend_from_slice(&self.skeleton.rest);
            }
        }
        self.globals(&locals);
        self.locals = locals;
        &self.globals
    }

    /// The skinning matrices (global * inverse bind) at `time` of `clip`, the rest pose for `None`,
    /// in `f64`.
    pub fn skinning_f64(&mut self, clip: Option<&Clip>, time: f32, out: &mut Vec<DMat4>) {
        self.sample_globals(clip, time);
        out.clear();
        let ib = &self.skeleton.inverse_bind;
        out.extend(
            self.globals
                .iter()
                .enumerate()
                .map(|(j, g)| *g * ib.get(j).copied().unwrap_or(Mat4::IDENTITY).as_dmat4()),
        );
    }

    /// The skinning matrices (global * inverse bind) at `time` of `clip`, the rest pose for `None`.
    pub fn skinning(&mut self, clip: Option<&Clip>, time: f32, out: &mut Vec<Mat4>) {
        let t = clip.map_or(0.0, |c| super::sample::clip_time(c, time));
        self.skinning_at_clip_time(clip, t, out);
    }

    /// As [`Poser::skinning`] at clip time `t`, not wrapped.
    pub fn skinning_at_clip_time(&mut self, clip: Option<&Clip>, t: f32, out: &mut Vec<Mat4>) {
        self.globals_at_clip_time(clip, t);
        out.clear();
        let ib = &self.skeleton.inverse_bind;
        out.extend(self.globals.iter().enumerate().map(|(j, g)| {
            (*g * ib.get(j).copied().unwrap_or(Mat4::IDENTITY).as_dmat4()).as_mat4()
        }));
    }
}

impl Poser<'_> {
    /// The skinning matrices for arbitrary local transforms (one per joint), into `out`.
    pub fn skinning_from_locals(&mut self, locals: &[Transform], out: &mut Vec<Mat4>) {
        self.globals(locals);
        out.clear();
        let ib = &self.skeleton.inverse_bind;
        out.extend(self.globals.iter().enumerate().map(|(j, g)| {
            (*g * ib.get(j).copied().unwrap_or(Mat4::IDENTITY).as_dmat4()).as_mat4()
        }));
    }
}

/// The global matrix of every joint for `locals`, in `f64` (see [`Poser::globals`]).
pub fn global_matrices(skeleton: &Skeleton, locals: &[Transform]) -> Vec<DMat4> {
    Poser::new(skeleton).globals(locals).to_vec()
}

/// The skinning matrices of `skeleton` at playback time `time` of `clip`, sampled exactly, into `out`.
/// For many calls on one skeleton keep a [`Poser`] instead (it orders the joints once).
pub fn skinning_matrices(skeleton: &Skeleton, clip: &Clip, time: f32, out: &mut Vec<Mat4>) {
    Poser::new(skeleton).skinning(Some(clip), time, out);
}

/// The skinning matrices of the rest pose (every joint at its rest transform), into `out`. When the
/// rest pose is the bind pose these are identities.
pub fn rest_skinning_matrices(skeleton: &Skeleton, out: &mut Vec<Mat4>) {
    Poser::new(skeleton).skinning(None, 0.0, out);
}

/// The global transform each joint must have for its skinning matrix to be the identity: the
/// inverse of its inverse bind matrix (for tests and tools).
pub fn bind_globals(skeleton: &Skeleton) -> Vec<DMat4> {
    skeleton
        .inverse_bind
        .iter()
        .map(|ib| ib.as_dmat4().inverse())
        .collect()
}

/// The translation of an `f64` matrix (for tools that print joint positions).
pub fn translation_of(m: &DMat4) -> DVec3 {
    m.w_axis.truncate()
}
